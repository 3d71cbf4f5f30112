"""Comparison controllers of the paper's Sec. IV-A-4 on the PTCZD controller's block interface.

``build_oznd`` (original zeroing neurodynamics, Tan et al. 2021) and ``build_akf`` (adaptive
Kalman filter, Li et al. 2018) return :class:`~ptczd_cosim.blocks.base.Block` objects with the ports,
probing phase and guards of :func:`ptczd_cosim.controller.build_controller`; their gains come
from :func:`design_gains`, the one procedure used for all three methods. Importing this package
does no work; the submodules load on first use.
"""

from __future__ import annotations

from .._lazy import lazy_exports

__all__ = ["build_oznd", "OzndParams", "build_akf", "AkfParams", "design_gains"]

_LAZY = {
    "build_oznd": "ptczd_cosim.baselines.oznd",
    "OzndParams": "ptczd_cosim.baselines.oznd",
    "build_akf": "ptczd_cosim.baselines.akf",
    "AkfParams": "ptczd_cosim.baselines.akf",
    "design_gains": "ptczd_cosim.baselines.gains",
}


__getattr__, __dir__ = lazy_exports(__name__, _LAZY)
