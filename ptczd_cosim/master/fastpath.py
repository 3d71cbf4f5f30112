"""The compiled fast path: ``runner.c`` built with gcc (cached), driven through ctypes.

The runner receives the FMUs' function pointers (``fmi2GetReal``, ``fmi2SetReal``,
``fmi2DoStep``, ``fmi2Get/SetFMUstate``, as loaded by fmpy), the connection table and the plan,
and runs the whole fixed-step loop in C. Instances are still created, initialised and freed by
:mod:`ptczd_cosim.master.instances` (fmpy). The shared object is cached under
``$XDG_CACHE_HOME/ptczd-cosim/master`` by the hash of its source, flags and compiler version;
an unchanged runner is never rebuilt.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import json
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .._io import atomic_write, atomic_write_text
from ..errors import ExportError
from .plan import Plan

__all__ = ["build_runner", "compiler_available", "run_fast", "run_floor", "RUNNER_SOURCE", "CFLAGS"]

RUNNER_SOURCE = Path(__file__).with_name("runner.c")
#: -ffp-contract=off keeps every multiply and add separately rounded, as in Python.
CFLAGS = (
    "-O2",
    "-fPIC",
    "-shared",
    "-std=c99",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-ffp-contract=off",
    "-fvisibility=hidden",
)
_FAIL_KINDS = {
    0: "fmi2GetReal",
    1: "fmi2SetReal",
    2: "fmi2DoStep",
    5: "fmi2GetFMUstate",
    6: "fmi2SetFMUstate",
    7: "fixed-point iteration",
    8: "plan",
}


def _compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "gcc"))


def compiler_available() -> bool:
    return _compiler() is not None


def _cache_dir() -> Path:
    root = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(root) / "ptczd-cosim" / "master"


@functools.lru_cache(maxsize=1)
def build_runner() -> Path:
    """Compile ``runner.c`` once (cached by source hash, flags and compiler version)."""
    cc = _compiler()
    if cc is None:
        raise ExportError("the fast path needs a C compiler (gcc, or $CC); none found")
    version = subprocess.run([cc, "--version"], check=True, capture_output=True, text=True).stdout
    source = RUNNER_SOURCE.read_bytes()
    key = hashlib.sha256(source + "\0".join(CFLAGS).encode() + version.encode()).hexdigest()[:16]
    out = _cache_dir() / f"runner-{key}.so"
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        so = Path(tmp) / "runner.so"
        proc = subprocess.run(
            [cc, *CFLAGS, str(RUNNER_SOURCE), "-o", str(so), "-lm"], capture_output=True, text=True
        )
        if proc.returncode:
            raise ExportError(f"compiling the fast path failed:\n{proc.stderr}")
        atomic_write(out, lambda partial: shutil.copy2(so, partial), mode=0o755)
    manifest = {
        "source_sha256": hashlib.sha256(source).hexdigest(),
        "cflags": list(CFLAGS),
        "compiler": version.splitlines()[0] if version else cc,
    }
    atomic_write_text(out.with_suffix(".json"), json.dumps(manifest, indent=1))
    return out


class _Runner(ctypes.Structure):
    P = ctypes.c_void_p
    _fields_ = [
        ("n_comp", ctypes.c_longlong),
        ("comp", P),
        ("get_real", P),
        ("set_real", P),
        ("do_step", P),
        ("get_state", P),
        ("set_state", P),
        ("state", P),
        ("rates", P),
        ("n_slots", ctypes.c_longlong),
        ("v", P),
        ("src", P),
        ("factor", P),
        ("offset", P),
        ("has_tf", P),
        ("op_kind", P),
        ("op_comp", P),
        ("op_start", P),
        ("op_count", P),
        ("op_slots", P),
        ("op_vr", P),
        ("plan_start", P),
        ("plan_count", P),
        ("n_phases", ctypes.c_longlong),
        ("scratch", P),
        ("iter_prev", P),
        ("iter_count", P),
        ("t0", ctypes.c_double),
        ("h", ctypes.c_double),
        ("retry", ctypes.c_longlong),
        ("max_iter", ctypes.c_longlong),
        ("atol", ctypes.c_double),
        ("rtol", ctypes.c_double),
        ("record_every", ctypes.c_longlong),
        ("n_rec", ctypes.c_longlong),
        ("rec_slots", P),
        ("rows", P),
        ("last", P),
        ("n_rows", ctypes.c_longlong),
        ("fail_comp", ctypes.c_longlong),
        ("fail_kind", ctypes.c_longlong),
        ("fail_status", ctypes.c_longlong),
        ("fail_point", ctypes.c_longlong),
    ]


@functools.lru_cache(maxsize=1)
def _library() -> ctypes.CDLL:
    lib = ctypes.CDLL(str(build_runner()))
    lib.ptczd_master_init.argtypes = [ctypes.POINTER(_Runner)]
    lib.ptczd_master_run.argtypes = [
        ctypes.POINTER(_Runner),
        ctypes.c_longlong,
        ctypes.c_longlong,
        ctypes.c_longlong,
    ]
    lib.ptczd_master_floor.argtypes = [ctypes.POINTER(_Runner), ctypes.c_longlong] + [
        ctypes.c_void_p
    ] * 8
    lib.ptczd_master_floor_ordered.argtypes = [ctypes.POINTER(_Runner), ctypes.c_longlong]
    for f in (
        lib.ptczd_master_init,
        lib.ptczd_master_run,
        lib.ptczd_master_floor,
        lib.ptczd_master_floor_ordered,
    ):
        f.restype = ctypes.c_int
    return lib


class _Setup:
    """The runner struct and the arrays it points into (kept alive together)."""

    def __init__(
        self,
        plan: Plan,
        instances: Sequence,
        t0: float,
        opts,
        rec_slots: np.ndarray,
        rows: np.ndarray,
    ) -> None:
        n = len(instances)
        self.keep: list[object] = []

        def arr(values, dtype) -> int:
            a = np.ascontiguousarray(values, dtype=dtype)
            self.keep.append(a)
            return a.ctypes.data

        def ptrs(values: list[int]) -> int:
            a = (ctypes.c_void_p * max(n, 1))(*values)
            self.keep.append(a)
            return ctypes.addressof(a)

        names = ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep", "fmi2GetFMUstate", "fmi2SetFMUstate")
        addr = {f: [i.address(f) for i in instances] for f in names}
        self.states = (ctypes.c_void_p * max(n, 1))()
        r = _Runner()
        r.n_comp = n
        r.comp = ptrs([i.component for i in instances])
        r.get_real, r.set_real, r.do_step = (ptrs(addr[f]) for f in names[:3])
        r.get_state, r.set_state = ptrs(addr[names[3]]), ptrs(addr[names[4]])
        r.state = ctypes.addressof(self.states)
        r.rates = arr(plan.rates, np.int64)
        r.n_slots = plan.n_slots
        self.v = np.zeros(max(plan.n_slots, 1))
        r.v = self.v.ctypes.data
        r.src, r.factor, r.offset = (
            arr(plan.src, np.int64),
            arr(plan.factor, float),
            arr(plan.offset, float),
        )
        r.has_tf = arr(plan.has_tf, np.int64)
        for f in (
            "op_kind",
            "op_comp",
            "op_start",
            "op_count",
            "op_slots",
            "plan_start",
            "plan_count",
        ):
            setattr(r, f, arr(getattr(plan, f), np.int64))
        r.op_vr = arr(plan.slot_vr[plan.op_slots] if len(plan.op_slots) else [0], np.uint32)
        r.n_phases = plan.n_phases
        width = int(max(plan.op_count.max(initial=0), plan.n_slots, 1))
        r.scratch = arr(np.zeros(width), float)
        r.iter_prev = arr(np.zeros(max(len(plan.op_slots), 1)), float)
        r.iter_count = arr(np.zeros(max(len(plan.op_kind), 1)), np.int64)
        r.t0, r.h = t0, opts.step
        r.retry, r.max_iter = opts.retry, opts.max_iterations
        r.atol, r.rtol = opts.atol, opts.rtol
        r.record_every = opts.record_every
        r.n_rec = len(rec_slots)
        r.rec_slots = arr(rec_slots if len(rec_slots) else [0], np.int64)
        if (
            rows.dtype != np.float64
            or not rows.flags.c_contiguous
            or rows.ndim != 2
            or rows.shape[1] != 1 + len(rec_slots)
        ):
            raise ValueError("rows must be a C-contiguous float64 array of 1 + n_recorded columns")
        self.rows = rows
        r.rows = rows.ctypes.data
        r.last = arr(np.zeros(1 + len(rec_slots)), float)
        self.r = r
        self.instances = instances

    def free_states(self) -> None:
        for c, inst in enumerate(self.instances):
            if self.states[c] and inst.fmu is not None:
                st = ctypes.c_void_p(self.states[c])
                inst.function("fmi2FreeFMUstate")(ctypes.c_void_p(inst.component), ctypes.byref(st))
                self.states[c] = None


def run_fast(
    plan: Plan,
    instances: Sequence,
    t0: float,
    opts,
    n_steps: int,
    rec_slots: np.ndarray,
    progress,
    rows: np.ndarray,
) -> tuple[int, object]:
    """Run the plan in C, writing the recorded points into ``rows`` (C-contiguous float64, one
    row of ``1 + len(rec_slots)`` per point); returns how many rows were written and the
    failure (or None)."""
    from .engine import make_failure, progress_callback

    lib = _library()
    setup = _Setup(plan, instances, t0, opts, rec_slots, rows)
    r = setup.r
    update, close = progress_callback(progress, n_steps)
    chunk = n_steps if update is None else max(1, n_steps // 100)
    try:
        if lib.ptczd_master_init(ctypes.byref(r)):
            return 0, _failure(plan, instances, r, t0, opts.step, make_failure)
        j = 0
        while j < n_steps:
            j_end = min(n_steps, j + chunk)
            if lib.ptczd_master_run(ctypes.byref(r), j, j_end, n_steps):
                return int(r.n_rows), _failure(plan, instances, r, t0, opts.step, make_failure)
            j = j_end
            if update is not None:
                update(j)
        return int(r.n_rows), None
    finally:
        setup.free_states()
        close()


def _failure(plan, instances, r, t0, h, make_failure):
    point = int(r.fail_point)
    return make_failure(
        plan,
        instances,
        int(r.fail_comp),
        _FAIL_KINDS.get(int(r.fail_kind), "?"),
        int(r.fail_status),
        t0 + point * h,
        point,
    )


def run_floor(
    plan: Plan, instances: Sequence, t0: float, opts, n_steps: int, ordered: bool = True
) -> None:
    """The benchmark floor in C (see ``runner.c``).

    ``ordered``: the plan's get/set/doStep calls in their dependency order as a straight loop
    (single-rate Jacobi plans without loop iteration), with no transformations, recording or
    checks. Otherwise the naive loop: per step one get of each component's connected outputs,
    one set of its connected inputs, then every doStep.

    Raises
    ------
    SimulationError
        If an FMU returns an error (for the naive loop, e.g. when copying feedthrough chains out
        of order makes the system diverge).
    """
    from ..errors import SimulationError

    if ordered and (plan.n_phases != 1 or (plan.op_kind >= 3).any()):
        raise ValueError("the ordered floor needs a single-rate plan without loop iteration")
    lib = _library()
    setup = _Setup(plan, instances, t0, opts, np.zeros(0, dtype=np.int64), np.zeros((1, 1)))
    n = len(instances)
    outs = [
        [
            s
            for s in range(plan.n_slots)
            if plan.slot_comp[s] == c and plan.src[s] < 0 and (plan.src == s).any()
        ]
        for c in range(n)
    ]
    ins = [
        [s for s in range(plan.n_slots) if plan.slot_comp[s] == c and plan.src[s] >= 0]
        for c in range(n)
    ]

    def table(groups):
        start = np.cumsum([0] + [len(g) for g in groups[:-1]]).astype(np.int64)
        count = np.array([len(g) for g in groups], dtype=np.int64)
        slots = np.array([s for g in groups for s in g] or [0], dtype=np.int64)
        vr = plan.slot_vr[slots].astype(np.uint32)
        setup.keep.extend([start, count, slots, vr])
        return [start.ctypes.data, count.ctypes.data, slots.ctypes.data, vr.ctypes.data]

    if ordered:
        failed = lib.ptczd_master_floor_ordered(ctypes.byref(setup.r), n_steps)
    else:
        failed = lib.ptczd_master_floor(ctypes.byref(setup.r), n_steps, *table(outs), *table(ins))
    if failed:
        raise SimulationError(
            "the floor loop stopped: "
            + "; ".join(f"{i.name}: {i.last_message()}" for i in instances if i.messages)
        )
