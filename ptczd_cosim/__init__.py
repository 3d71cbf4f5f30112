"""ptczd-cosim: predefined-time convergent zeroing-dynamics control of continuum robots, as
FMI 2.0 co-simulation.

The package follows Tan, Yu and Huang, *Predefined-Time Convergent Motion Control for
Heterogeneous Continuum Robots*. Importing it does no work: submodules load on first use.
"""

from __future__ import annotations

from ._lazy import lazy_exports
from ._version import __version__

__all__ = [
    "__version__",
    "activation",
    "convergence_speed",
    "settling_time",
    "exact_trajectory",
    "Block",
    "Variable",
    "PtczdError",
]

_LAZY = {
    "activation": "ptczd_cosim.ptczd",
    "convergence_speed": "ptczd_cosim.ptczd",
    "settling_time": "ptczd_cosim.ptczd",
    "exact_trajectory": "ptczd_cosim.ptczd",
    "Block": "ptczd_cosim.blocks.base",
    "Variable": "ptczd_cosim.blocks.base",
    "PtczdError": "ptczd_cosim.errors",
}


__getattr__, __dir__ = lazy_exports(__name__, _LAZY)
