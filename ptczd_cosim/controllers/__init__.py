"""Model-free controllers on one block interface: the paper's PTCZD controller and the two
comparison methods of its Sec. IV-A-4.

:mod:`~ptczd_cosim.controllers.interface` holds what they share (parameters of the probing
phase and guards, ports, the J_A(0) probing phase, the sampled-data IK step, status checks, the
typed :class:`~ptczd_cosim.controllers.interface.Method` and the one
:func:`~ptczd_cosim.controllers.interface.assemble` that builds a
:class:`~ptczd_cosim.blocks.base.Block`); one module per method describes it:
``build_controller`` (PTCZD, eq. 2, 15, 20, 21), ``build_oznd`` (original zeroing
neurodynamics, Tan et al. 2021) and ``build_akf`` (adaptive Kalman filter, Li et al. 2018). Their
gains come from :func:`design_gains`, the one procedure used for all three methods. Importing
this package does no work; the submodules load on first use.
"""

from __future__ import annotations

from .._lazy import lazy_exports

__all__ = [
    "SharedParams",
    "Method",
    "StepContext",
    "assemble",
    "probing_duration",
    "ControllerParams",
    "build_controller",
    "OzndParams",
    "build_oznd",
    "AkfParams",
    "build_akf",
    "design_gains",
]

_LAZY = {
    "SharedParams": "ptczd_cosim.controllers.interface",
    "Method": "ptczd_cosim.controllers.interface",
    "StepContext": "ptczd_cosim.controllers.interface",
    "assemble": "ptczd_cosim.controllers.interface",
    "probing_duration": "ptczd_cosim.controllers.interface",
    "ControllerParams": "ptczd_cosim.controllers.ptczd",
    "build_controller": "ptczd_cosim.controllers.ptczd",
    "OzndParams": "ptczd_cosim.controllers.oznd",
    "build_oznd": "ptczd_cosim.controllers.oznd",
    "AkfParams": "ptczd_cosim.controllers.akf",
    "build_akf": "ptczd_cosim.controllers.akf",
    "design_gains": "ptczd_cosim.controllers.gains",
}


__getattr__, __dir__ = lazy_exports(__name__, _LAZY)
