"""Blocks: the :class:`Block` description every component of a system is (ports, parameters
and a discrete-time step written in CasADi), and the small blocks that systems need besides
plants and controllers:

* :func:`build_reference` -- reference paths (fixed point, circle, Lissajous) with ``t_start``;
* :func:`build_sensor` -- measurement noise (seeded, deterministic) and low-pass
  differentiators.

Submodules load on first use.
"""

from __future__ import annotations

from .._lazy import lazy_exports

__all__ = ["Block", "Variable", "build_reference", "ReferenceParams", "build_sensor",
           "SensorParams", "build_disturbance", "DisturbanceParams"]

_LAZY = {
    "Block": "ptczd_cosim.blocks.base",
    "Variable": "ptczd_cosim.blocks.base",
    "build_reference": "ptczd_cosim.blocks.reference",
    "ReferenceParams": "ptczd_cosim.blocks.reference",
    "build_sensor": "ptczd_cosim.blocks.sensor",
    "SensorParams": "ptczd_cosim.blocks.sensor",
    "build_disturbance": "ptczd_cosim.blocks.disturbance",
    "DisturbanceParams": "ptczd_cosim.blocks.disturbance",
}


__getattr__, __dir__ = lazy_exports(__name__, _LAZY)
