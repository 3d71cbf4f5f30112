"""The co-simulation master: SSP systems of FMI 2.0 and FMI 3.0 Co-Simulation FMUs on a fixed
step.

* :func:`simulate` -- run a system (``.ssp``, ``.ssd`` or a
  :class:`~ptczd_cosim.ssp.SystemStructure`);
* :mod:`.simulation` -- :class:`Master`, a system loaded once: instances, plan and clock
  (initialise, step, advance to a time, run with parameters);
* :mod:`.options` -- the options of a run and its time grid;
* :mod:`.system` -- a system structure resolved against its FMUs;
* :mod:`.plan` -- dependency graph, Gauss-Seidel order, algebraic loops, the list of FMI calls;
* :mod:`.pyrunner` -- the Python engine executing the plan (the reference);
* :mod:`.fastpath` -- the compiled runner executing the same plan in C;
* :mod:`.layout` -- the runner's binary interface (C header and ctypes structure);
* :mod:`.status` -- named FMI statuses and the record of a stop;
* :mod:`.description` -- what the master reads from an FMU's model description;
* :mod:`.instances` -- FMU instances (the shared library through ctypes), FMI 2.0 or 3.0;
* :mod:`.unpack` -- an FMU extracted for loading;
* :mod:`.wiring` -- a system structure from FMUs wired by port names.

Submodules load on first use (importing this package does no work).
"""

from __future__ import annotations

from .._lazy import lazy_exports

__all__ = [
    "simulate",
    "Master",
    "SimulationOptions",
    "FmiStatus",
    "StepFailure",
    "load_system",
    "build_plan",
    "algebraic_loops",
    "gauss_seidel_order",
    "compose",
    "CLOSED_LOOP_WIRING",
]

_LAZY = {
    "simulate": "ptczd_cosim.master.simulation",
    "Master": "ptczd_cosim.master.simulation",
    "SimulationOptions": "ptczd_cosim.master.options",
    "FmiStatus": "ptczd_cosim.master.status",
    "StepFailure": "ptczd_cosim.master.status",
    "load_system": "ptczd_cosim.master.system",
    "build_plan": "ptczd_cosim.master.plan",
    "algebraic_loops": "ptczd_cosim.master.plan",
    "gauss_seidel_order": "ptczd_cosim.master.plan",
    "compose": "ptczd_cosim.master.wiring",
    "CLOSED_LOOP_WIRING": "ptczd_cosim.master.wiring",
}


__getattr__, __dir__ = lazy_exports(__name__, _LAZY)
