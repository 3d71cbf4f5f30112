"""The Python engine: executes a :class:`~.plan.Plan` through the FMUs' ctypes functions
(:meth:`~.instances.FmuInstance.calls`).

It is the reference of the compiled runner (``runner.c``): the same FMI calls and the same
floating-point operations in the same order, behind the same interface (``init``, ``run``,
``failure``, ``free_states``, ``n_rows``), so both give the same numbers bit for bit.
"""

from __future__ import annotations

import ctypes

from .layout import FAIL_FUNCTIONS, FailKind, OpKind
from .options import RunSetup
from .status import FmiStatus

__all__ = ["PythonRunner"]


class _Stop(Exception):
    def __init__(self, comp: int, function: str, status: int) -> None:
        self.comp, self.function, self.status = comp, function, status


_WARNING = FmiStatus.WARNING
_GET, _SET, _STEP, _ITER_BEGIN, _ITER_END = OpKind


def _failed(status: int) -> bool:
    """A status that stops the run (worse than ``fmi2Warning``)."""
    return status > _WARNING


class PythonRunner:
    """Executes a plan with one FMI call per batched op, writing recorded points into the rows
    of ``setup`` (:class:`~.options.RunSetup`)."""

    def __init__(self, setup: RunSetup) -> None:
        plan, instances, opts = setup.plan, setup.instances, setup.options
        self.plan, self.inst, self.opts = plan, instances, opts
        self.t0, self.h = opts.start_time, opts.step
        self.rows = setup.rows
        self.n_rows = 0
        self.v = [0.0] * plan.n_slots
        self.rec_slots = [int(s) for s in setup.rec_slots]
        self.last: list[float] | None = None
        self.stop: tuple[int, str, int, int] | None = None
        n = len(instances)
        # FMI 2.0 argument lists for either version (FmuInstance.calls)
        self.calls = [i.calls() for i in instances]
        self.get = [f["get_real"] for f in self.calls]
        self.set = [f["set_real"] for f in self.calls]
        self.step = [f["do_step"] for f in self.calls]
        self.comp = [ctypes.c_void_p(i.component) for i in instances]
        self.states = [ctypes.c_void_p() for _ in range(n)]
        self.have_state = [False] * n
        self.ops = []
        for k in range(len(plan.op_kind)):
            s, c = int(plan.op_start[k]), int(plan.op_count[k])
            slots = [int(x) for x in plan.op_slots[s : s + c]]
            vr = (ctypes.c_uint * max(c, 1))(*[int(plan.slot_vr[x]) for x in slots])
            val = (ctypes.c_double * max(c, 1))()
            self.ops.append((int(plan.op_kind[k]), int(plan.op_comp[k]), slots, vr, val, c))
        self.src = [int(x) for x in plan.src]
        self.factor = [float(x) for x in plan.factor]
        self.offset = [float(x) for x in plan.offset]
        self.has_tf = [bool(x) for x in plan.has_tf]
        self.rates = [int(r) for r in plan.rates]

    # ------------------------------------------------------------------ the runner interface
    def init(self) -> bool:
        """Initialise (plan 0) and record point 0; True if the run stopped."""
        self.n_rows = 0
        try:
            self.run_plan(0, 0)
        except _Stop as s:
            self.stop = (s.comp, s.function, s.status, 0)
            return True
        self.rows[0, 0] = self.t0
        self.rows[0, 1:] = self.record()
        self.n_rows = 1
        return False

    def run(self, j_begin: int, j_end: int, n_steps: int) -> bool:
        """Transitions ``j_begin .. j_end - 1`` of a run of ``n_steps``; True if it stopped (the
        last completed point is then recorded if it was off the recording grid)."""
        rows, every, t0, h = self.rows, self.opts.record_every, self.t0, self.h
        for j in range(j_begin, j_end):
            if every > 1:
                self.last = self.record()
            try:
                self.run_plan(1 + j % self.plan.n_phases, j)
            except _Stop as s:
                self.stop = (s.comp, s.function, s.status, j)
                if j % every:
                    rows[self.n_rows, 0] = t0 + j * h
                    rows[self.n_rows, 1:] = self.last
                    self.n_rows += 1
                return True
            if (j + 1) % every == 0 or j + 1 == n_steps:
                rows[self.n_rows, 0] = t0 + (j + 1) * h
                rows[self.n_rows, 1:] = self.record()
                self.n_rows += 1
        return False

    def failure(self) -> tuple[int, str, int, int]:
        """Component (-1: the master), function, status and point of the stop."""
        if self.stop is None:
            raise RuntimeError("the run has not stopped")
        return self.stop

    def free_states(self) -> None:
        """Free the FMU states saved for step retries."""
        for c, inst in enumerate(self.inst):
            if self.have_state[c] and inst.live:
                self.calls[c]["free_state"](self.comp[c], ctypes.byref(self.states[c]))
                self.have_state[c] = False

    # ------------------------------------------------------------------ execution
    def _do_step(self, c: int, t: float, hc: float) -> None:
        step = self.step[c]
        retry = self.opts.retry
        if retry:
            st = self.calls[c]["get_state"](self.comp[c], ctypes.byref(self.states[c]))
            if _failed(st):
                raise _Stop(c, FAIL_FUNCTIONS[FailKind.GET_STATE], st)
            self.have_state[c] = True
        st = step(self.comp[c], t, hc, 1)
        if not _failed(st):
            return
        if st in (FmiStatus.DISCARD, FmiStatus.ERROR) and retry:
            setstate = self.calls[c]["set_state"]
            for r in range(1, retry + 1):
                rs = setstate(self.comp[c], self.states[c])
                if _failed(rs):
                    raise _Stop(c, FAIL_FUNCTIONS[FailKind.SET_STATE], rs)
                m = 1 << r
                hs = hc / m
                for i in range(m):
                    st = step(self.comp[c], t + i * hs, hs, 1)
                    if _failed(st):
                        break
                if not _failed(st):
                    return
        raise _Stop(c, FAIL_FUNCTIONS[FailKind.DO_STEP], st)

    def run_plan(self, p: int, j: int) -> None:
        """Execute plan ``p`` as the transition from point ``j`` (``p = 0``: initialisation)."""
        v, ops = self.v, self.ops
        k = int(self.plan.plan_start[p])
        end = k + int(self.plan.plan_count[p])
        t = self.t0 + j * self.h
        iters: dict[int, tuple[int, list[float]]] = {}
        while k < end:
            kind, c, slots, vr, val, n = ops[k]
            if kind == _GET:
                st = self.get[c](self.comp[c], vr, n, val)
                if _failed(st):
                    raise _Stop(c, FAIL_FUNCTIONS[FailKind.GET_REAL], st)
                for q in range(n):
                    v[slots[q]] = val[q]
            elif kind == _SET:
                for q in range(n):
                    s = slots[q]
                    x = v[self.src[s]]
                    if self.has_tf[s]:
                        x = self.factor[s] * x + self.offset[s]
                    v[s] = x
                    val[q] = x
                st = self.set[c](self.comp[c], vr, n, val)
                if _failed(st):
                    raise _Stop(c, FAIL_FUNCTIONS[FailKind.SET_REAL], st)
            elif kind == _STEP:
                self._do_step(c, t, self.rates[c] * self.h)
            elif kind == _ITER_BEGIN:
                iters[k] = (0, [v[s] for s in slots])
            elif kind == _ITER_END:
                count, prev = iters[c]
                count += 1
                atol, rtol = self.opts.atol, self.opts.rtol
                converged = all(
                    abs(v[s] - prev[q]) <= atol + rtol * abs(v[s]) for q, s in enumerate(slots)
                )
                if not converged:
                    if count >= self.opts.max_iterations:
                        raise _Stop(-1, FAIL_FUNCTIONS[FailKind.NO_CONVERGENCE], -1)
                    iters[c] = (count, [v[s] for s in slots])
                    k = c + 1
                    continue
            k += 1

    def record(self) -> list[float]:
        """The recorded slots' current values."""
        v = self.v
        return [v[s] for s in self.rec_slots]
