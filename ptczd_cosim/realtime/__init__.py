"""Real-time runs: pacing against the monotonic clock, parts of a system stepped from outside,
and a system split in two parts joined with a one-step transport delay.

* :mod:`.clock`: :class:`~.clock.Pacer` (absolute deadlines), :class:`~.clock.PeriodLog`,
  :func:`~.clock.request_rt_priority` (``SCHED_FIFO``, ``mlockall``);
* :mod:`.paced`: :func:`~.paced.run_paced`, a :class:`~ptczd_cosim.master.Master` run paced in
  real time (``ptczd-cosim run --realtime``);
* :mod:`.part`: :class:`~.part.Part`, some components of a system with their crossing
  connections given and read between steps;
* :mod:`.split`: :func:`~.split.run_split`, the two-part co-simulation that is the reference
  of the two-process loop over DDS (:mod:`ptczd_cosim.ros`).
"""

from .clock import Pacer, PeriodLog, RtPriority, request_rt_priority
from .paced import run_paced
from .part import Part, sub_structure
from .split import run_split

__all__ = ["Pacer", "PeriodLog", "RtPriority", "request_rt_priority", "run_paced", "Part",
           "sub_structure", "run_split"]
