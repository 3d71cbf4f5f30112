"""The compiled fast path: ``runner.c`` built with gcc (cached), driven through ctypes.

The runner receives the FMUs' function pointers (``fmi2GetReal``, ``fmi2SetReal``,
``fmi2DoStep``, ``fmi2Get/SetFMUstate``, as :mod:`ptczd_cosim.master.instances` loaded them),
the connection table and the plan, and runs the fixed-step loop in C. Instances are created,
initialised and freed by :mod:`ptczd_cosim.master.instances`. The struct it reads is laid out by
:mod:`ptczd_cosim.master.layout`, whose header is written next to the source at build time. The
shared object is cached under ``$XDG_CACHE_HOME/ptczd-cosim/master`` by the hash of its source,
header, flags and compiler version; an unchanged runner is never rebuilt, and the compiler's
version is asked once per compiler file (so a run with a built runner starts no process). An
FMI 3.0 component is called through ``fmi3_adapter.c`` (the FMI 2.0 argument lists over its fmi3
functions).
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .._io import atomic_write, atomic_write_text
from ..errors import ExportError
from .instances import FMI_FUNCTIONS
from .layout import FAIL_FUNCTIONS, HEADER_NAME, FailKind, RunnerStruct, c_header
from .options import RunSetup

__all__ = [
    "build_library",
    "build_runner",
    "runner_function",
    "compiler_available",
    "want_fast",
    "FastRunner",
    "RUNNER_SOURCE",
    "ADAPTER_SOURCE",
    "CFLAGS",
    "Fmi3Record",
]

RUNNER_SOURCE = Path(__file__).with_name("runner.c")
ADAPTER_SOURCE = Path(__file__).with_name("fmi3_adapter.c")

#: the adapter's functions, in the order of the runner's function tables
_ADAPTER_CALLS = ("get_real", "set_real", "do_step", "get_state", "set_state")


class Fmi3Record(ctypes.Structure):
    """``pt_fmi3`` of ``fmi3_adapter.c``: an FMI 3.0 instance and its functions."""

    _fields_ = [("instance", ctypes.c_void_p), *((f"f_{n}", ctypes.c_void_p)
                                                   for n in _ADAPTER_CALLS)]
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


def _compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "gcc"))


def compiler_available() -> bool:
    """Whether a C compiler (``$CC``, else gcc) is on the path."""
    return _compiler() is not None


def _cache_dir() -> Path:
    root = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(root) / "ptczd-cosim" / "master"


def _compiler_version(cc: str) -> str:
    """``cc --version``, remembered in the cache under the identity of the compiler's file (its
    real path, size and modification time: an upgraded compiler is a new file), so that a run
    whose runner is built already starts no process."""
    real = os.path.realpath(cc)
    st = os.stat(real)
    identity = f"{real}\0{st.st_size}\0{st.st_mtime_ns}".encode()
    stamp = _cache_dir() / f"compiler-{hashlib.sha256(identity).hexdigest()[:16]}.txt"
    try:
        return stamp.read_text(encoding="utf-8")
    except OSError:
        pass
    import subprocess

    version = subprocess.run([cc, "--version"], check=True, capture_output=True, text=True).stdout
    stamp.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(stamp, version)
    return version


def build_library(source: Path, stem: str) -> Path:
    """Compile a C file that includes the runner's layout header into a shared object.

    Parameters
    ----------
    source : Path
        The C source.
    stem : str
        File name prefix of the cached shared object.

    Returns
    -------
    Path
        ``<cache>/<stem>-<key>.so``, reused when the source, the header, the flags and the
        compiler are unchanged.
    """
    cc = _compiler()
    if cc is None:
        raise ExportError("the fast path needs a C compiler (gcc, or $CC); none found")
    version = _compiler_version(cc)
    code = Path(source).read_bytes()
    header = c_header().encode()
    key = hashlib.sha256(
        code + b"\0" + header + "\0".join(CFLAGS).encode() + version.encode()
    ).hexdigest()[:16]
    out = _cache_dir() / f"{stem}-{key}.so"
    if out.exists():
        return out
    import subprocess

    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / HEADER_NAME).write_bytes(header)
        so = Path(tmp) / f"{stem}.so"
        proc = subprocess.run(
            [cc, *CFLAGS, f"-I{tmp}", str(source), "-o", str(so), "-lm"],
            capture_output=True,
            text=True,
        )
        if proc.returncode:
            raise ExportError(f"compiling {Path(source).name} failed:\n{proc.stderr}")
        atomic_write(out, lambda partial: shutil.copy2(so, partial), mode=0o755)
    manifest = {
        "source_sha256": hashlib.sha256(code).hexdigest(),
        "header_sha256": hashlib.sha256(header).hexdigest(),
        "cflags": list(CFLAGS),
        "compiler": version.splitlines()[0] if version else cc,
    }
    atomic_write_text(out.with_suffix(".json"), json.dumps(manifest, indent=1))
    return out


@functools.lru_cache(maxsize=1)
def build_runner() -> Path:
    """Compile ``runner.c`` once (cached by source and header hash, flags, compiler version)."""
    return build_library(RUNNER_SOURCE, "runner")


def want_fast(fast: bool | str) -> bool:
    """Resolve the ``fast`` option: True, False, or ``"auto"`` (the fast path when a compiler
    is found and the runner builds)."""
    if fast == "auto":
        if not compiler_available():
            return False
        try:
            build_runner()
        except (ExportError, OSError):
            return False
        return True
    if fast not in (True, False):
        raise ValueError(f"fast = {fast!r}; expected True, False or 'auto'")
    return bool(fast)


@functools.lru_cache(maxsize=1)
def _library() -> ctypes.CDLL:
    lib = ctypes.CDLL(str(build_runner()))
    lib.ptczd_master_init.argtypes = [ctypes.POINTER(RunnerStruct)]
    lib.ptczd_master_run.argtypes = [
        ctypes.POINTER(RunnerStruct),
        ctypes.c_longlong,
        ctypes.c_longlong,
        ctypes.c_longlong,
    ]
    for f in (lib.ptczd_master_init, lib.ptczd_master_run):
        f.restype = ctypes.c_int
    return lib


@functools.lru_cache(maxsize=1)
def _adapter_library() -> ctypes.CDLL:
    """The FMI 3.0 adapter (compiled once, cached like the runner; loaded for the process)."""
    return ctypes.CDLL(str(build_library(ADAPTER_SOURCE, "fmi3_adapter")))


def runner_function() -> int:
    """The address of ``ptczd_master_run`` (``int (pt_runner *, long long j_begin, long long
    j_end, long long n_steps)``), for C code that steps a :class:`FastRunner`."""
    return ctypes.cast(_library().ptczd_master_run, ctypes.c_void_p).value


def _adapter() -> dict[str, int]:
    """Addresses of the FMI 3.0 adapter's functions."""
    lib = _adapter_library()
    return {n: ctypes.cast(getattr(lib, f"pt_fmi3_{n}"), ctypes.c_void_p).value
            for n in _ADAPTER_CALLS}


class FastRunner:
    """Executes a plan in C, writing recorded points into the rows of ``setup``
    (:class:`~.options.RunSetup`); the interface of :class:`~.pyrunner.PythonRunner`.

    Attributes
    ----------
    struct : RunnerStruct
        The runner's struct, pointing into the arrays kept by :meth:`array`.
    """

    def __init__(self, setup: RunSetup) -> None:
        self.lib = _library()
        plan, instances, opts = setup.plan, setup.instances, setup.options
        rec_slots, rows, t0 = setup.rec_slots, setup.rows, opts.start_time
        n = len(instances)
        self.arrays: list[object] = []

        def ptrs(values: list[int]) -> int:
            a = (ctypes.c_void_p * max(n, 1))(*values)
            self.arrays.append(a)
            return ctypes.addressof(a)

        arr = self.array
        comps, addr = [], {f: [] for f in _ADAPTER_CALLS}
        for inst in instances:
            names = FMI_FUNCTIONS[inst.info.fmi_version]
            own = {f: inst.address(names[f]) for f in _ADAPTER_CALLS}
            if inst.info.fmi_version == "2.0":
                comps.append(inst.component)
                for f in _ADAPTER_CALLS:
                    addr[f].append(own[f])
                continue
            record = Fmi3Record(inst.component, *(own[f] for f in _ADAPTER_CALLS))
            self.arrays.append(record)
            comps.append(ctypes.addressof(record))
            for f, a in _adapter().items():
                addr[f].append(a)
        self.states = (ctypes.c_void_p * max(n, 1))()
        r = RunnerStruct()
        r.n_comp = n
        r.comp = ptrs(comps)
        r.get_real, r.set_real, r.do_step = (ptrs(addr[f]) for f in _ADAPTER_CALLS[:3])
        r.get_state, r.set_state = ptrs(addr["get_state"]), ptrs(addr["set_state"])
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
        self.struct = r
        self.instances = instances

    def array(self, values, dtype) -> int:
        """The address of ``values`` as a contiguous array of ``dtype``, kept alive here."""
        a = np.ascontiguousarray(values, dtype=dtype)
        self.arrays.append(a)
        return a.ctypes.data

    def free_states(self) -> None:
        """Free the FMU states saved for step retries."""
        for c, inst in enumerate(self.instances):
            if self.states[c] and inst.live:
                st = ctypes.c_void_p(self.states[c])
                inst.calls()["free_state"](ctypes.c_void_p(inst.component), ctypes.byref(st))
                self.states[c] = None

    @property
    def n_rows(self) -> int:
        """Rows of ``rows`` written so far."""
        return int(self.struct.n_rows)

    def init(self) -> bool:
        """Initialise (plan 0) and record point 0; True if the run stopped."""
        return bool(self.lib.ptczd_master_init(ctypes.byref(self.struct)))

    def run(self, j_begin: int, j_end: int, n_steps: int) -> bool:
        """Transitions ``j_begin .. j_end - 1`` of a run of ``n_steps``; True if it stopped."""
        return bool(self.lib.ptczd_master_run(ctypes.byref(self.struct), j_begin, j_end, n_steps))

    def failure(self) -> tuple[int, str, int, int]:
        """Component (-1: the master), function, status and point of the stop."""
        r = self.struct
        try:
            function = FAIL_FUNCTIONS[FailKind(int(r.fail_kind))]
        except ValueError:
            function = "?"
        return int(r.fail_comp), function, int(r.fail_status), int(r.fail_point)
