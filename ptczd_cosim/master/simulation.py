"""The co-simulation master: :class:`Master` owns the instances, the plan and the clock.

A :class:`Master` loads a system (an ``.ssp``, an ``.ssd`` or a
:class:`~ptczd_cosim.ssp.SystemStructure`) once: it reads every FMU's model description, builds
the stepping :class:`~.plan.Plan` and instantiates every component. Each run then starts with
:meth:`Master.initialize` (``fmi2Reset`` of an instance used before, the SSD's parameter bindings
and the run's values, initialisation, the settling pass at ``t0``), goes on by :meth:`Master.step`
or :meth:`Master.advance_to`, and ends in :meth:`Master.result`; :meth:`Master.run` does all of
it. A run after a reset gives the same numbers, bit for bit, as one on fresh instances.
:func:`simulate` is one run on a master of its own.

The plan is executed in Python (:class:`~.pyrunner.PythonRunner`, the reference) or in the
compiled runner (:class:`~.fastpath.FastRunner`), which performs the same FMI calls and
floating-point operations and therefore gives the same numbers bit for bit.

The clock is an integer step counter: the communication point ``j`` is ``t_j = t0 + j*h``; a
component with rate ``r`` steps from ``t_j`` with ``r*h`` whenever ``j % r == 0``.

A component that returns ``fmi2Discard``, ``fmi2Error`` or ``fmi2Fatal`` (or raises) stops the
run cleanly: the result holds every completed communication point and says where and why it
stopped. With ``retry=n`` a failed ``doStep`` is first repeated from the FMU state saved before it
(``fmi2GetFMUstate``/``fmi2SetFMUstate``) as ``2, 4, ..., 2**n`` equal sub-steps.
"""

from __future__ import annotations

import contextlib
import os
import platform
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from .._version import __version__
from ..errors import ResourceError, SimulationError
from ..results import SimulationResult
from ..ssp import SystemStructure, open_system
from .fastpath import FastRunner, want_fast
from .instances import FmuInstance
from .options import RunSetup, SimulationOptions, grid_steps
from .plan import build_plan
from .pyrunner import PythonRunner
from .status import StepFailure, make_failure
from .system import System, load_system

__all__ = ["Master", "simulate", "record_points", "progress_callback", "check_recording_fits",
           "available_memory", "MEMORY_SHARE"]


def record_points(n_steps: int, every: int) -> int:
    """Recorded points of a run of ``n_steps`` that records every ``every``-th point, the first
    and the last."""
    return n_steps // every + 1 + (1 if n_steps % every else 0)


#: share of the available memory a run's recording may take (the rest is for everything else)
MEMORY_SHARE = 0.5


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux ``MemAvailable``; else the free
    physical pages), or None when the system does not say."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_recording_fits(points: int, n_vars: int, available: int | None = None) -> float:
    """Bytes a recording of ``points`` rows of time and ``n_vars`` variables takes; raises
    :class:`~ptczd_cosim.errors.ResourceError` before the run when that exceeds
    :data:`MEMORY_SHARE` of the available memory (``available`` bytes, default
    :func:`available_memory`)."""
    need = float(points) * (1 + int(n_vars)) * 8
    available = available_memory() if available is None else available
    if available is not None and need > MEMORY_SHARE * available:
        raise ResourceError(
            f"the recording of {points:.4g} points x {1 + n_vars} values needs {_size(need)}, "
            "more "
            f"than {MEMORY_SHARE:.0%} of the {_size(available)} of memory available; record "
            "every K-th point (--record-every K), fewer variables (--record) or a shorter run"
        )
    return need


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} TiB"


def progress_callback(progress: bool | Callable[[int, int], None], total: int):
    """A ``(done) -> None`` updater (or None) and a closer for the requested progress display."""
    if progress is True:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="step", unit_scale=True, leave=False)
        last = [0]

        def update(done: int) -> None:
            bar.update(done - last[0])
            last[0] = done

        return update, bar.close
    if callable(progress):
        return (lambda done: progress(done, total)), (lambda: None)
    return None, (lambda: None)


class Master:
    """A co-simulation system loaded once and run any number of times (a context manager).

    Parameters
    ----------
    system : path-like or SystemStructure
        An ``.ssp`` archive, an ``.ssd`` file (FMUs where its ``source`` attributes point), or a
        :class:`~ptczd_cosim.ssp.SystemStructure` whose sources are relative to ``base``.
    base : path-like, optional
        Folder of a structure's sources (only with a :class:`~ptczd_cosim.ssp.SystemStructure`).
    stop_time : float, optional
        End time in s of a run that gives none (default: the SSD's default experiment).
    step : float, optional
        Base communication step in s (default: the SSD's default experiment annotation).
    start_time : float, optional
        Start time in s (default: the SSD's default experiment, else 0).
    algorithm : {"gauss-seidel", "jacobi"}, optional
        Coupling scheme (default: the SSD's, else Gauss-Seidel); Jacobi reads the outputs right
        after the steps, as fmpy and libcosim do (:mod:`.plan`).
    rates : mapping, optional
        Component -> step every ``rate`` base steps (overrides the SSD).
    record : sequence of str, optional
        ``component.variable`` to record (default: every Real output).
    record_every : int
        Record every ``record_every``-th communication point (and the last one).
    iterate : bool
        Solve algebraic loops by fixed-point sweeps (else they are an error).
    atol, rtol : float
        Convergence test of the sweeps: every loop input changes by at most
        ``atol + rtol * |value|`` in one sweep.
    max_iterations : int
        Sweeps before a loop counts as not converged (the run stops).
    retry : int
        Retry a failed ``doStep`` from the saved FMU state with up to ``2**retry`` sub-steps.
    order : sequence of str, optional
        Gauss-Seidel order by component name (default: from the dependencies).
    fast : bool or "auto"
        Run the compiled fast path (True), the Python engine (False), or the fast path when it
        can be built and the Python engine otherwise ("auto", the default).

    Attributes
    ----------
    options : SimulationOptions
        The options fixed at loading (with the SSD's defaults resolved).
    system : System
        The system resolved against its FMUs.
    plan : Plan
        The stepping plan.
    instances : list of FmuInstance
        One instance per component, in the structure's order.
    runs : int
        Runs initialised since loading.
    stop_time, parameters
        End time in s and parameter values (component -> variable -> value) of the current run.

    Notes
    -----
    Loading (``with Master(...) as m``) opens the system, reads the FMUs, builds the plan and
    instantiates every component; leaving the block frees the instances (also after an
    exception). Everything but the parameter values and the stop time is fixed when the
    system is loaded.
    """

    def __init__(
        self,
        system: str | Path | SystemStructure,
        *,
        base: str | Path | None = None,
        stop_time: float | None = None,
        step: float | None = None,
        start_time: float | None = None,
        algorithm: str | None = None,
        rates: Mapping[str, int] | None = None,
        record: Sequence[str] | None = None,
        record_every: int = 1,
        iterate: bool = False,
        atol: float = 1e-12,
        rtol: float = 1e-12,
        max_iterations: int = 100,
        retry: int = 0,
        order: Sequence[str] | None = None,
        fast: bool | str = "auto",
    ) -> None:
        if isinstance(system, SystemStructure) and base is None:
            raise ValueError(
                "a SystemStructure needs base= (the folder its sources are relative to)"
            )
        self._source = system
        self._base = base
        self._stop_time = stop_time
        self._step = step
        self._start_time = start_time
        self._algorithm = algorithm
        self._rates = dict(rates or {})
        self._record = None if record is None else tuple(record)
        self._record_every = int(record_every)
        self._iterate = iterate
        self._atol, self._rtol = atol, rtol
        self._max_iterations = int(max_iterations)
        self._retry = int(retry)
        self._order = None if order is None else tuple(order)
        self._fast = fast
        self._stack: contextlib.ExitStack | None = None
        self._runner: PythonRunner | FastRunner | None = None
        self._failure: StepFailure | None = None
        self._last_values: np.ndarray | None = None
        self._j = self._n_steps = self._n_rows = 0
        self.runs = 0

    # ------------------------------------------------------------------ loading
    def __enter__(self) -> Master:
        stack = contextlib.ExitStack()
        try:
            self._load(stack)
        except BaseException:
            stack.close()
            raise
        self._stack = stack
        return self

    def _load(self, stack: contextlib.ExitStack) -> None:
        if isinstance(self._source, SystemStructure):
            structure, root = self._source, Path(self._base)
            self.label = structure.name
        else:
            structure, root = stack.enter_context(open_system(self._source))
            self.label = str(self._source)
        de = structure.default_experiment
        t0 = de.start_time if self._start_time is None else float(self._start_time)
        stop = de.stop_time if self._stop_time is None else self._stop_time
        h = de.step if self._step is None else self._step
        if h is None:
            raise ValueError("no step given and the system has no default communication step")
        self.options = SimulationOptions(
            step=float(h),
            start_time=t0,
            algorithm=self._algorithm or de.algorithm or "gauss-seidel",
            rates=self._rates,
            record=self._record,
            record_every=self._record_every,
            iterate=self._iterate,
            atol=self._atol,
            rtol=self._rtol,
            max_iterations=self._max_iterations,
            retry=self._retry,
            order=self._order,
        )
        #: end time in s of a run that gives none (None: each run must give one)
        self.default_stop = None if stop is None else float(stop)
        if self._stop_time is not None:  # a stop time given now is checked before loading
            self.options.n_steps(self.default_stop)
        opts = self.options
        sysm = load_system(structure, root, opts.rates, opts.record)
        order_idx = None
        if opts.order is not None:
            missing = sorted(set(sysm.names) ^ set(opts.order))
            if missing or len(opts.order) != len(sysm.names):
                raise ValueError(
                    f"order {list(opts.order)}: expected each of {list(sysm.names)} once"
                )
            order_idx = [sysm.names.index(n) for n in opts.order]
        plan = build_plan(sysm.ports, sysm.links, opts.algorithm, order_idx, opts.iterate)
        if opts.retry:
            for info, name in zip(sysm.infos, sysm.names, strict=True):
                if not info.can_get_set_state:
                    raise SimulationError(
                        f"retry needs fmi2GetFMUstate, which {name} does not support"
                    )
        self.system: System = sysm
        self.plan = plan
        self.rec_slots = np.array([plan.slot(n) for n in sysm.record], dtype=np.int64)
        self.use_fast = want_fast(self._fast)
        self.instances = [
            stack.enter_context(FmuInstance(name, info))
            for name, info in zip(sysm.names, sysm.infos, strict=True)
        ]
        # runs before the instances are freed
        stack.callback(self._free_runner)

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Free every instance (idempotent)."""
        if self._stack is not None:
            stack, self._stack = self._stack, None
            stack.close()

    def _require_loaded(self) -> None:
        if self._stack is None:
            raise SimulationError("the system is not loaded (use the master as a context manager)")

    def _free_runner(self) -> None:
        if self._runner is not None:
            runner, self._runner = self._runner, None
            self._last_values = np.array(runner.v, dtype=np.float64)
            runner.free_states()

    @property
    def fmu_hashes(self) -> dict[str, str]:
        """Component -> SHA-256 of its FMU file."""
        return {n: i.sha256 for n, i in zip(self.system.names, self.system.infos, strict=True)}

    @property
    def engine(self) -> str:
        """``"fast"`` (the compiled runner) or ``"python"``."""
        return "fast" if self.use_fast else "python"

    # ------------------------------------------------------------------ the clock
    @property
    def point(self) -> int:
        """The current communication point ``j`` of the run."""
        return self._j

    @property
    def time(self) -> float:
        """``t_j = t0 + j*h`` in s."""
        return self.options.start_time + self._j * self.options.step

    @property
    def failure(self) -> StepFailure | None:
        """Where and why the current run stopped (None while it goes on or once completed)."""
        return self._failure

    @property
    def done(self) -> bool:
        """Whether the current run reached its stop time or stopped."""
        return self._failure is not None or self._j == self._n_steps

    # ------------------------------------------------------------------ a run
    def initialize(
        self, parameters: Mapping[str, float] | None = None, stop_time: float | None = None
    ) -> StepFailure | None:
        """Start a run: reset the instances used before, apply the values, initialise, settle.

        Parameters
        ----------
        parameters : mapping, optional
            ``component.variable`` -> value, applied after the SSD's parameter bindings (values
            of earlier runs do not carry over).
        stop_time : float, optional
            End time in s (default: the one given when loading, else the SSD's).

        Returns
        -------
        StepFailure or None
            Why the run could not start (it then has no recorded point), or None.
        """
        self._require_loaded()
        opts = self.options
        stop = self.default_stop if stop_time is None else stop_time
        if stop is None:
            raise ValueError("no stop_time given and the system has no default stop time")
        n_steps = opts.n_steps(float(stop))
        values = self.system.parameter_values(parameters)
        self._free_runner()
        self.runs += 1
        self.stop_time = float(stop)
        self.parameters = values
        self._n_steps = n_steps
        self._j = self._n_rows = 0
        self._failure = None
        capacity = record_points(n_steps, opts.record_every)
        check_recording_fits(capacity, len(self.system.record))
        # the runners write rows of doubles straight into the result: a structured array of
        # float64 fields has the layout of a 2-D float64 array
        self._data = np.zeros(
            capacity,
            dtype=[("time", np.float64)] + [(n, np.float64) for n in self.system.record],
        )
        rows = self._data.view(np.float64).reshape(capacity, 1 + len(self.system.record))
        t0 = opts.start_time
        refused = self.system.out_of_range(values)
        if refused is not None:  # refused as the FMU would refuse it, before any FMI call
            self._failure = StepFailure(refused[0], "initialisation", "refused", t0, 0,
                                        refused[1])
            return self._failure
        for inst in self.instances:
            try:
                inst.reset()
                inst.initialize(t0, self.stop_time, values.get(inst.name, {}))
            except Exception as exc:  # FmiCallError for a failed FMI call, or an FMU's own
                self._failure = StepFailure(
                    inst.name,
                    "initialisation",
                    "failed",
                    t0,
                    0,
                    f"{exc}; FMU log: {inst.last_message()}",
                )
                return self._failure
        runner_type = FastRunner if self.use_fast else PythonRunner
        self._runner = runner_type(RunSetup(self.plan, self.instances, opts, self.rec_slots, rows))
        stopped = self._runner.init()
        self._n_rows = self._runner.n_rows
        if stopped:
            self._stopped()
        return self._failure

    def _stopped(self) -> None:
        comp, function, status, point = self._runner.failure()
        t = self.options.start_time + point * self.options.step
        self._failure = make_failure(
            self.plan.loops, self.instances, comp, function, status, t, point
        )
        self._free_runner()

    def _advance(self, j_end: int) -> bool:
        if self._runner is None or self.done:
            raise SimulationError(
                "no run is going on (call initialize() first; a run that stopped or reached its "
                "stop time cannot go on)"
            )
        if not self._j < j_end <= self._n_steps:
            raise ValueError(
                f"communication point {j_end}; expected {self._j + 1} .. {self._n_steps}"
            )
        return self.ran(j_end, self._runner.run(self._j, j_end, self._n_steps))

    def ran(self, j_end: int, stopped: bool) -> bool:
        """Take note that the engine ran to point ``j_end`` (or stopped there, ``stopped``),
        called by :meth:`step` and by C code that steps the compiled runner itself
        (:meth:`compiled_runner`); False if the run stopped."""
        self._n_rows = self._runner.n_rows
        if stopped:
            self._stopped()
            self._j = self._failure.point
            return False
        self._j = j_end
        if self._j == self._n_steps:
            self._free_runner()
        return True

    def compiled_runner(self):
        """The running compiled engine, for C code that steps it without Python in between:
        a :class:`~.fastpath.FastRunner` whose ``struct`` goes to ``ptczd_master_run``
        (:func:`~.fastpath.runner_function`). After stepping it, call :meth:`ran`.

        Raises
        ------
        SimulationError
            Without a run going on in the compiled engine (``fast=False`` or no compiler).
        """
        if not isinstance(self._runner, FastRunner):
            raise SimulationError("no run is going on in the compiled engine (initialize() "
                                  "first, with fast=True or 'auto' and a C compiler)")
        return self._runner

    def slot_values(self, slots: np.ndarray) -> np.ndarray:
        """The current values of the plan's slots ``slots`` (indices of
        :meth:`~.plan.Plan.slot`) in the running engine: the outputs at :attr:`time`, for a
        caller that steps the run and exchanges values between steps."""
        if self._runner is None:
            if self._last_values is None:
                raise SimulationError("no run yet (call initialize() first)")
            return self._last_values[slots]  # the values the run ended with
        return np.asarray(self._runner.v, dtype=np.float64)[slots]

    def step(self) -> bool:
        """One communication step, ``t_j -> t_{j+1}``; False if the run stopped."""
        return self._advance(self._j + 1)

    def advance_to(self, time: float) -> bool:
        """Step to the communication point at ``time`` (s); False if the run stopped."""
        n = grid_steps(self.options.start_time, float(time), self.options.step)
        return self._advance(n)

    def result(self) -> SimulationResult:
        """The current run's result: completed, stopped (with the reason), or, while it goes
        on, the points recorded so far (status ``"completed"`` up to :attr:`time`)."""
        self._require_loaded()
        if self.runs == 0:
            raise SimulationError("no run yet (call initialize() or run() first)")
        n_rows = self._n_rows
        data = self._data
        data = data[:n_rows] if n_rows == len(data) else data[:n_rows].copy()
        opts, sysm = self.options, self.system
        metadata = {
            "system": self.label,
            "algorithm": opts.algorithm,
            "step": opts.step,
            "start_time": opts.start_time,
            "stop_time": self.stop_time,
            "n_steps": self._n_steps,
            "rates": {p.name: p.rate for p in sysm.ports},
            "order": [sysm.names[c] for c in self.plan.order],
            "engine": self.engine,
            "iterate": opts.iterate,
            "retry": opts.retry,
            "record_every": opts.record_every,
            "parameters": self.parameters,
            "fmus": {
                n: {"source": c.source, "sha256": i.sha256}
                for n, c, i in zip(sysm.names, sysm.structure.components, sysm.infos, strict=True)
            },
            "calls_per_step": self.plan.calls_per_step(),
            "versions": {
                "ptczd_cosim": __version__,
                "python": platform.python_version(),
                "numpy": np.__version__,
            },
        }
        units = sysm.units()
        if self._failure is None:
            return SimulationResult(
                data=data,
                units=units,
                metadata=metadata,
                status="completed",
                stop_time=float(data["time"][-1]),
            )
        return SimulationResult(
            data=data,
            units=units,
            metadata=metadata,
            status="stopped",
            reason=self._failure.reason(),
            stop_time=self._failure.time,
        )

    def run(
        self,
        parameters: Mapping[str, float] | None = None,
        stop_time: float | None = None,
        progress: bool | Callable[[int, int], None] = False,
    ) -> SimulationResult:
        """A whole run: :meth:`initialize`, step to the stop time, :meth:`result`.

        Parameters
        ----------
        parameters : mapping, optional
            ``component.variable`` -> value, applied after the SSD's parameter bindings.
        stop_time : float, optional
            End time in s (default: the one given when loading, else the SSD's).
        progress : bool or callable
            Show a tqdm progress bar (True) or call ``progress(done, total)`` now and then.

        Returns
        -------
        SimulationResult
            Status ``"completed"``, or ``"stopped"`` with the reason and every completed point.
        """
        if self.initialize(parameters, stop_time) is None:
            n_steps = self._n_steps
            update, close = progress_callback(progress, n_steps)
            chunk = n_steps if update is None else max(1, n_steps // 100)
            try:
                while not self.done:
                    if not self._advance(min(n_steps, self._j + chunk)):
                        break
                    if update is not None:
                        update(self._j)
            finally:
                self._free_runner()
                close()
        return self.result()


def simulate(
    system: str | Path | SystemStructure,
    stop_time: float | None = None,
    step: float | None = None,
    *,
    base: str | Path | None = None,
    start_time: float | None = None,
    algorithm: str | None = None,
    rates: Mapping[str, int] | None = None,
    record: Sequence[str] | None = None,
    record_every: int = 1,
    parameters: Mapping[str, float] | None = None,
    iterate: bool = False,
    atol: float = 1e-12,
    rtol: float = 1e-12,
    max_iterations: int = 100,
    retry: int = 0,
    order: Sequence[str] | None = None,
    fast: bool | str = "auto",
    progress: bool | Callable[[int, int], None] = False,
) -> SimulationResult:
    """Co-simulate an SSP system of FMI 2.0 Co-Simulation FMUs on a fixed communication step.

    One run of a :class:`Master` of its own; the parameters are those of :class:`Master` and
    of :meth:`Master.run`.

    Parameters
    ----------
    system : path-like or SystemStructure
        An ``.ssp`` archive, an ``.ssd`` file, or a structure whose sources are relative to
        ``base``.
    stop_time : float, optional
        End time in s (default: the SSD's default experiment).
    step : float, optional
        Base communication step in s (default: the SSD's default experiment annotation).
    parameters : mapping, optional
        ``component.variable`` -> value, applied after the SSD's parameter bindings.
    fast : bool or "auto"
        Compiled fast path, Python engine, or the fast path when it can be built. Both give the
        same numbers bit for bit.
    progress : bool or callable
        Show a tqdm progress bar (True) or call ``progress(done, total)`` now and then.

    Returns
    -------
    SimulationResult
        Status ``"completed"``, or ``"stopped"`` with the reason and every completed point.
    """
    master = Master(
        system,
        base=base,
        stop_time=stop_time,
        step=step,
        start_time=start_time,
        algorithm=algorithm,
        rates=rates,
        record=record,
        record_every=record_every,
        iterate=iterate,
        atol=atol,
        rtol=rtol,
        max_iterations=max_iterations,
        retry=retry,
        order=order,
        fast=fast,
    )
    with master:
        return master.run(parameters, progress=progress)
