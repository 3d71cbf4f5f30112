"""Parameter sweeps and Monte Carlo studies of a scenario, in-process or on a Dask cluster.

A :class:`SweepSpec` names a scenario (``models/<scenario>.ssd`` with its parameter set, the
source of truth) and the parameters to vary:

* ``grid``: axes of values; every combination is run (a Cartesian product, in axis order);
* ``random``: parameters drawn from a :class:`Sample` distribution (uniform, normal, or integers
  such as noise seeds), ``samples`` draws from ``numpy.random.default_rng(seed)``. The draws are
  made once and combined with every grid point, so draw ``k`` is the same at every grid point
  (common random numbers: differences between grid points are not masked by sampling noise);
* ``fixed``: values set in every run;
* ``derived``: values computed from the others by an arithmetic expression, such as
  ``"controller.nu_s" = "1 / controller.t_conv"`` (Tan, Yu and Huang, Sec. III-D, set the
  estimator's speed of eq. 15 to ``nu_s >= 1/t_c``).

Each run is identified by a hash of everything that determines its result: the bytes of the
SSD and its SSV files, each FMU's source hash from the build manifest (its file's SHA-256 when
the manifest has no entry), the parameter values, the stop time, the recorded variables and the
metric settings. Its results go to ``<out>/runs/<run_id>.json`` (status, error, metrics,
parameters) and, with ``output = "npz"``, ``<out>/runs/<run_id>.npz`` (the recorded signals);
every file is written to a temporary name and moved into place with :func:`os.replace`, the
JSON last, so a run counts as done exactly when its JSON exists. Running the same sweep into the
same folder again skips the runs that are done (an interrupted sweep resumes); failed runs are
recorded with their error and not repeated. ``<out>/summary.csv`` (and ``summary.parquet`` when
pyarrow is installed) lists every run with its swept values and metrics.

Execution: ``workers=0`` runs in this process; otherwise on a Dask ``LocalCluster`` of
``workers`` single-threaded processes (the default), or on the existing cluster at
``scheduler``. Each worker loads a system's FMUs once (:class:`~ptczd_cosim.master.simulation.
Master`, cached by the SSD path and FMU hashes) and resets them between runs. With an
external cluster the SSD and FMU paths must exist on the workers as on the client.
"""

from __future__ import annotations

import ast
import contextlib
import csv
import hashlib
import itertools
import json
import math
import operator
import os
import re
import time
import tomllib
import traceback
from collections import OrderedDict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._io import atomic_write
from .errors import PtczdError

__all__ = [
    "Sample",
    "SweepSpec",
    "RunSpec",
    "SweepResult",
    "load_spec",
    "plan_runs",
    "run_sweep",
    "read_records",
    "plot_summary",
    "evaluate_expression",
    "METRICS",
    "DISTRIBUTIONS",
    "DEFAULT_MODELS_DIR",
]

#: metrics of a run, as in :class:`~ptczd_cosim.metrics.TrackingMetrics` (m, m, m, s, s)
METRICS = ("e0", "e_rmse", "e_max", "t_conv", "t_conv_design")
#: distributions of :class:`Sample` and the names of their two numbers
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "integers": ("low", "high")}
#: the repository's ``models/`` folder (scenario files)
DEFAULT_MODELS_DIR = Path(__file__).resolve().parents[1] / "models"
#: recorded for the metrics: reference and actual tip positions
METRIC_SIGNALS = tuple(f"reference.r_d[{i}]" for i in (1, 2, 3)) + tuple(
    f"plant.r_a[{i}]" for i in (1, 2, 3)
)
#: version of the run-identity recipe and of the run files (changing either changes every id)
RUN_FORMAT = 1
_OUTPUTS = ("npz", "metrics")
#: loaded systems (masters) a worker keeps (least recently used ones are closed)
CACHE_SIZE = 4
_PLUGIN_NAME = "ptczd-cosim-loaded-systems"


# ---------------------------------------------------------------------------------- spec
@dataclass(frozen=True)
class Sample:
    """A random parameter: ``uniform(low, high)``, ``normal(mean, std)`` or ``integers(low,
    high)`` (both ends included, e.g. noise seeds)."""

    distribution: str
    a: float
    b: float

    def __post_init__(self) -> None:
        if self.distribution not in DISTRIBUTIONS:
            raise ValueError(
                f"distribution {self.distribution!r}; expected one of {sorted(DISTRIBUTIONS)}"
            )
        lo, hi = DISTRIBUTIONS[self.distribution]
        for name, v in ((lo, self.a), (hi, self.b)):
            if not math.isfinite(float(v)):
                raise ValueError(f"{self.distribution}: {name} = {v}; expected a finite number")
        if self.distribution == "normal":
            if not self.b > 0:
                raise ValueError(f"normal: std = {self.b}; expected > 0")
        elif not self.a < self.b:
            raise ValueError(
                f"{self.distribution}: low = {self.a}, high = {self.b}; expected low < high"
            )
        if self.distribution == "integers" and (self.a != int(self.a) or self.b != int(self.b)):
            raise ValueError(f"integers: low = {self.a}, high = {self.b}; expected whole numbers")

    @classmethod
    def from_mapping(cls, m: Mapping[str, object]) -> Sample:
        """From ``{"distribution": "normal", "mean": 0.0, "std": 1.0}`` (a TOML/JSON table)."""
        dist = m.get("distribution")
        if dist not in DISTRIBUTIONS:
            raise ValueError(f"distribution {dist!r}; expected one of {sorted(DISTRIBUTIONS)}")
        names = DISTRIBUTIONS[dist]
        extra = sorted(set(m) - {"distribution", *names})
        missing = [n for n in names if n not in m]
        if extra or missing:
            raise ValueError(
                f"{dist}: expected keys {list(names)}; missing {missing}, unknown {extra}"
            )
        return cls(str(dist), float(m[names[0]]), float(m[names[1]]))

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        if self.distribution == "uniform":
            return rng.uniform(self.a, self.b, n)
        if self.distribution == "normal":
            return rng.normal(self.a, self.b, n)
        return rng.integers(int(self.a), int(self.b), size=n, endpoint=True).astype(float)


def _check_name(what: str, name: str) -> None:
    comp, _, var = name.partition(".")
    if not comp or not var:
        raise ValueError(f"{what} {name!r}: expected 'component.variable'")


@dataclass(frozen=True)
class SweepSpec:
    """What to run (see the module docstring).

    Parameters
    ----------
    scenario : str
        Scenario name: the system is ``<models_dir>/<scenario>.ssd``.
    grid : mapping
        ``component.variable`` -> sequence of values (SI units of the variable).
    random : mapping
        ``component.variable`` -> :class:`Sample`.
    samples : int
        Number of random draws (>= 1 when ``random`` is given, else 0).
    seed : int
        Seed of ``numpy.random.default_rng`` for the draws.
    fixed : mapping
        ``component.variable`` -> value in every run.
    derived : mapping
        ``component.variable`` -> expression of other parameters (evaluated in order; see
        :func:`evaluate_expression`).
    stop_time : float, optional
        End time of every run in s (default: the system's default experiment).
    output : {"npz", "metrics"}
        Per run: the recorded signals as NPZ plus the JSON record, or the JSON record alone.
    record : sequence of str
        Variables recorded besides the metric signals (``reference.r_d``, ``plant.r_a``).
    t_control, t_conv : str
        Parameters holding the start of the task (the metrics' task time 0, s) and the design
        convergence time (start of the steady state, s); read per run, so sweeping them works.
    models_dir : path, optional
        Folder of the scenario files (default: the repository's ``models/``).
    name : str
        Label of the study.
    """

    scenario: str
    grid: Mapping[str, Sequence[float]] = field(default_factory=dict)
    random: Mapping[str, Sample] = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    fixed: Mapping[str, float] = field(default_factory=dict)
    derived: Mapping[str, str] = field(default_factory=dict)
    stop_time: float | None = None
    output: str = "npz"
    record: Sequence[str] = ()
    t_control: str = "reference.t_start"
    t_conv: str = "controller.t_conv"
    models_dir: str | Path | None = None
    name: str = ""

    def __post_init__(self) -> None:
        if not re.fullmatch(r"[A-Za-z0-9_.-]+", self.scenario or ""):
            raise ValueError(
                f"scenario {self.scenario!r}; expected a scenario name such as 'cdr_lissajous'"
            )
        object.__setattr__(
            self, "grid", {k: tuple(float(x) for x in v) for k, v in self.grid.items()}
        )
        object.__setattr__(self, "fixed", {k: float(v) for k, v in self.fixed.items()})
        object.__setattr__(self, "derived", {k: str(v) for k, v in self.derived.items()})
        object.__setattr__(self, "random", dict(self.random))
        object.__setattr__(self, "record", tuple(self.record))
        seen: dict[str, str] = {}
        for what, names in (
            ("grid", self.grid),
            ("random", self.random),
            ("fixed", self.fixed),
            ("derived", self.derived),
        ):
            for n in names:
                _check_name(f"{what} parameter", n)
                if n in seen:
                    raise ValueError(f"parameter {n!r} is given in {seen[n]} and in {what}")
                seen[n] = what
        for n, values in self.grid.items():
            if not values:
                raise ValueError(f"grid axis {n!r} has no values")
            bad = [v for v in values if not math.isfinite(v)]
            if bad:
                raise ValueError(f"grid axis {n!r}: values {bad}; expected finite numbers")
        for n, s in self.random.items():
            if not isinstance(s, Sample):
                raise ValueError(f"random parameter {n!r}: {s!r}; expected a Sample")
        for n, v in self.fixed.items():
            if not math.isfinite(v):
                raise ValueError(f"fixed parameter {n} = {v}; expected a finite number")
        if int(self.samples) != self.samples or self.samples < 0:
            raise ValueError(f"samples = {self.samples}; expected an integer >= 0")
        if self.random and self.samples < 1:
            raise ValueError(f"samples = {self.samples}; random parameters need samples >= 1")
        if not self.random and self.samples:
            raise ValueError(f"samples = {self.samples} but no random parameters are given")
        if int(self.seed) != self.seed or self.seed < 0:
            raise ValueError(f"seed = {self.seed}; expected an integer >= 0")
        if self.stop_time is not None and not (
            math.isfinite(self.stop_time) and self.stop_time > 0
        ):
            raise ValueError(f"stop_time = {self.stop_time} s; expected a finite time > 0")
        if self.output not in _OUTPUTS:
            raise ValueError(f"output {self.output!r}; expected one of {_OUTPUTS}")
        for n in (*self.record, self.t_control, self.t_conv):
            _check_name("variable", n)

    @property
    def system_path(self) -> Path:
        """The scenario's SSD file."""
        root = DEFAULT_MODELS_DIR if self.models_dir is None else Path(self.models_dir)
        return (root / f"{self.scenario}.ssd").resolve()

    @property
    def swept(self) -> tuple[str, ...]:
        """Names that vary or are computed: grid, random, derived (the summary's columns)."""
        return (*self.grid, *self.random, *self.derived)

    @property
    def recorded(self) -> tuple[str, ...]:
        return METRIC_SIGNALS + tuple(n for n in self.record if n not in METRIC_SIGNALS)

    def points(self) -> list[dict[str, float]]:
        """The swept values of every run (grid x draws), before derived values."""
        grid = list(itertools.product(*self.grid.values())) if self.grid else [()]
        rng = np.random.default_rng(int(self.seed))
        draws = {n: s.draw(rng, int(self.samples)) for n, s in self.random.items()}
        out = []
        for g in grid:
            base = dict(zip(self.grid, g, strict=True))
            for k in range(max(1, int(self.samples))):
                out.append({**base, **{n: float(d[k]) for n, d in draws.items()}})
        return out

    def to_dict(self) -> dict[str, object]:
        """JSON form (what :func:`load_spec` reads back)."""
        return {
            "scenario": self.scenario,
            "name": self.name,
            "grid": {k: list(v) for k, v in self.grid.items()},
            "random": {
                "samples": self.samples,
                "seed": self.seed,
                "parameters": {
                    n: {
                        "distribution": s.distribution,
                        **dict(zip(DISTRIBUTIONS[s.distribution], (s.a, s.b), strict=True)),
                    }
                    for n, s in self.random.items()
                },
            },
            "fixed": dict(self.fixed),
            "derived": dict(self.derived),
            "stop_time": self.stop_time,
            "output": self.output,
            "record": list(self.record),
            "metrics": {"t_control": self.t_control, "t_conv": self.t_conv},
            "models_dir": None if self.models_dir is None else str(self.models_dir),
        }


_SPEC_KEYS = {
    "scenario",
    "name",
    "grid",
    "random",
    "fixed",
    "derived",
    "stop_time",
    "output",
    "record",
    "metrics",
    "models_dir",
    "description",
}


def spec_from_mapping(data: Mapping[str, object], base: str | Path | None = None) -> SweepSpec:
    """A spec from a parsed TOML/JSON document (``models_dir`` relative to ``base``)."""
    unknown = sorted(set(data) - _SPEC_KEYS)
    if unknown:
        raise ValueError(
            f"sweep spec: unknown keys {unknown}; expected some of {sorted(_SPEC_KEYS)}"
        )
    if "scenario" not in data:
        raise ValueError("sweep spec: 'scenario' is required")
    rnd = dict(data.get("random") or {})
    bad = sorted(set(rnd) - {"samples", "seed", "parameters"})
    if bad:
        raise ValueError(
            f"sweep spec [random]: unknown keys {bad}; expected samples, seed, parameters"
        )
    metrics = dict(data.get("metrics") or {})
    bad = sorted(set(metrics) - {"t_control", "t_conv"})
    if bad:
        raise ValueError(f"sweep spec [metrics]: unknown keys {bad}; expected t_control, t_conv")
    models_dir = data.get("models_dir")
    if models_dir is not None and base is not None:
        models_dir = Path(base) / str(models_dir)
    return SweepSpec(
        scenario=str(data["scenario"]),
        name=str(data.get("name", "")),
        grid=dict(data.get("grid") or {}),
        random={n: Sample.from_mapping(m) for n, m in dict(rnd.get("parameters") or {}).items()},
        samples=int(rnd.get("samples", 0)),
        seed=int(rnd.get("seed", 0)),
        fixed=dict(data.get("fixed") or {}),
        derived=dict(data.get("derived") or {}),
        stop_time=None if data.get("stop_time") is None else float(data["stop_time"]),
        output=str(data.get("output", "npz")),
        record=tuple(data.get("record") or ()),
        t_control=str(metrics.get("t_control", "reference.t_start")),
        t_conv=str(metrics.get("t_conv", "controller.t_conv")),
        models_dir=models_dir,
    )


def load_spec(path: str | Path) -> SweepSpec:
    """Read a sweep spec from a TOML (``.toml``) or JSON (``.json``) file.

    ``models_dir``, when given, is relative to the spec's folder.
    """
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: no such sweep spec")
    if path.suffix == ".toml":
        with open(path, "rb") as f:
            data = tomllib.load(f)
    elif path.suffix == ".json":
        data = json.loads(path.read_text())
    else:
        raise ValueError(f"{path}: expected a .toml or .json sweep spec")
    return spec_from_mapping(data, base=path.parent)


# ---------------------------------------------------------------------------------- expressions
_PARAM = re.compile(r"(?<![\w.])[A-Za-z_]\w*(?:\.[A-Za-z_]\w*)+(?:\[\d+(?:,\d+)*\])?")
_BINOPS = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
}
_UNARY = {ast.USub: operator.neg, ast.UAdd: operator.pos}
_FUNCS = {
    "sqrt": math.sqrt,
    "exp": math.exp,
    "log": math.log,
    "sin": math.sin,
    "cos": math.cos,
    "tan": math.tan,
    "abs": abs,
    "min": min,
    "max": max,
}
_CONSTS = {"pi": math.pi}


def evaluate_expression(expr: str, values: Mapping[str, float]) -> float:
    """Evaluate an arithmetic expression of parameters.

    Parameters are written by name (``controller.t_conv``, ``plant.phi0[1]``); allowed are
    numbers, ``+ - * / **``, parentheses, ``pi`` and ``sqrt exp log sin cos tan abs min max``.

    Raises
    ------
    ValueError
        For another construct, an unknown parameter, or a result that is not finite.
    """
    names: dict[str, str] = {}

    def substitute(m: re.Match) -> str:
        key = f"_p{len(names)}"
        names[key] = m.group(0)
        return key

    try:
        tree = ast.parse(_PARAM.sub(substitute, expr), mode="eval")
    except SyntaxError as exc:
        raise ValueError(f"expression {expr!r}: {exc.msg}") from None

    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, int | float):
            return float(node.value)
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return _BINOPS[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
            return _UNARY[type(node.op)](ev(node.operand))
        if isinstance(node, ast.Name):
            if node.id in names:
                name = names[node.id]
                if name not in values:
                    raise ValueError(f"expression {expr!r}: no parameter {name!r}")
                return float(values[name])
            if node.id in _CONSTS:
                return _CONSTS[node.id]
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id in _FUNCS
            and not node.keywords
        ):
            return float(_FUNCS[node.func.id](*[ev(a) for a in node.args]))
        raise ValueError(
            f"expression {expr!r}: {ast.unparse(node)!r} is not allowed (numbers, parameters, "
            f"+ - * / **, pi and {sorted(_FUNCS)})"
        )

    try:
        value = ev(tree)
    except (ZeroDivisionError, OverflowError, TypeError) as exc:
        raise ValueError(f"expression {expr!r}: {exc}") from None
    if not math.isfinite(value):
        raise ValueError(f"expression {expr!r} = {value}; expected a finite number")
    return value


# ---------------------------------------------------------------------------------- runs
@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep, everything a worker needs.

    ``parameters`` are the values applied on top of the SSD's bindings (fixed, swept, derived);
    ``swept`` the subset listed in the summary.
    """

    index: int
    run_id: str
    system: str
    fmu_key: str
    parameters: Mapping[str, float]
    swept: Mapping[str, float]
    stop_time: float | None
    record: tuple[str, ...]
    output: str
    t_control: str
    t_conv: str


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _system_inputs(ssd: Path):
    """The structure of a system, hashes of its SSD/SSV files, and its FMU hashes."""
    from .master.instances import file_sha256
    from .ssp import read_ssd

    if not ssd.exists():
        raise ValueError(f"{ssd}: no such scenario file (is the scenario name right?)")
    structure = read_ssd(ssd)
    files = {ssd.name: _sha256(ssd.read_bytes())}
    bindings = list(structure.parameter_bindings)
    for c in structure.components:
        bindings.extend(c.parameter_bindings)
    for b in bindings:
        if b.source:
            p = ssd.parent / b.source
            files[b.source] = _sha256(p.read_bytes())
    manifests: dict[Path, dict] = {}
    fmus = {}
    for c in structure.components:
        path = (ssd.parent / c.source).resolve()
        if path.parent not in manifests:
            m = path.parent / "manifest.json"
            manifests[path.parent] = json.loads(m.read_text()) if m.exists() else {}
        entry = manifests[path.parent].get(path.stem, {})
        if not path.exists():
            raise ValueError(f"{path}: no such FMU (run `ptczd-cosim build`)")
        fmus[c.name] = str(entry.get("source_hash") or file_sha256(path))
    return structure, files, fmus


def plan_runs(spec: SweepSpec) -> list[RunSpec]:
    """Every run of ``spec`` with its parameters, derived values and identity.

    Raises
    ------
    ValueError
        A parameter the system does not have (or cannot be set), a bad derived expression.
    """
    from .master.instances import read_fmu_info

    ssd = spec.system_path
    structure, files, fmus = _system_inputs(ssd)
    base = structure.parameter_values()
    infos = {c.name: read_fmu_info(ssd.parent / c.source) for c in structure.components}
    for n in (*spec.fixed, *spec.swept):
        comp, _, var = n.partition(".")
        if comp not in infos:
            raise ValueError(
                f"parameter {n!r}: no component {comp!r}; components are {sorted(infos)}"
            )
        infos[comp].settable(var)
    for n in (*spec.recorded, spec.t_control, spec.t_conv):
        comp, _, var = n.partition(".")
        if comp not in infos:
            raise ValueError(
                f"variable {n!r}: no component {comp!r}; components are {sorted(infos)}"
            )
        infos[comp].variable(var)
    flat = {f"{c}.{v}": x for c, vs in base.items() for v, x in vs.items()}
    fmu_key = _sha256(json.dumps(fmus, sort_keys=True).encode())[:16]
    common = {
        "format": RUN_FORMAT,
        "files": files,
        "fmus": fmus,
        "stop_time": None if spec.stop_time is None else repr(float(spec.stop_time)),
        "record": list(spec.recorded),
        "output": spec.output,
        "metrics": {"t_control": spec.t_control, "t_conv": spec.t_conv},
    }
    runs = []
    for index, point in enumerate(spec.points()):
        params = {**spec.fixed, **point}
        for n, expr in spec.derived.items():
            params[n] = evaluate_expression(expr, {**flat, **params})
        ident = {**common, "parameters": {k: repr(float(v)) for k, v in sorted(params.items())}}
        run_id = _sha256(json.dumps(ident, sort_keys=True).encode())[:20]
        runs.append(
            RunSpec(
                index=index,
                run_id=run_id,
                system=str(ssd),
                fmu_key=fmu_key,
                parameters=params,
                swept={n: params[n] for n in spec.swept},
                stop_time=spec.stop_time,
                record=spec.recorded,
                output=spec.output,
                t_control=spec.t_control,
                t_conv=spec.t_conv,
            )
        )
    ids = [r.run_id for r in runs]
    if len(set(ids)) != len(ids):
        dup = sorted({r.index for r in runs if ids.count(r.run_id) > 1})
        raise ValueError(
            f"runs {dup} have the same inputs (a grid axis repeats a value, or two "
            "draws coincide); each run must differ"
        )
    return runs


# ---------------------------------------------------------------------------------- workers
class SystemCache:
    """Loaded systems of one process, keyed by SSD path, FMU hashes and recorded variables.

    At most :data:`CACHE_SIZE` are kept (the least recently used is closed).
    """

    def __init__(self, size: int = CACHE_SIZE) -> None:
        self.size = int(size)
        self._systems: OrderedDict[tuple, object] = OrderedDict()

    def get(self, system: str, fmu_key: str, record: tuple[str, ...]):
        from .master.simulation import Master

        key = (system, fmu_key, record)
        if key in self._systems:
            self._systems.move_to_end(key)
            return self._systems[key]
        loaded = Master(system, record=record).__enter__()
        self._systems[key] = loaded
        while len(self._systems) > self.size:
            _, old = self._systems.popitem(last=False)
            old.close()
        return loaded

    def drop(self, system: str, fmu_key: str, record: tuple[str, ...]) -> None:
        loaded = self._systems.pop((system, fmu_key, record), None)
        if loaded is not None:
            loaded.close()

    def close(self) -> None:
        while self._systems:
            _, loaded = self._systems.popitem()
            loaded.close()


def _worker_plugin():
    from distributed import WorkerPlugin

    class LoadedSystemsPlugin(WorkerPlugin):
        """Holds a worker's :class:`SystemCache`; closes it when the worker stops."""

        name = _PLUGIN_NAME

        def setup(self, worker) -> None:
            self.cache = SystemCache()

        def teardown(self, worker) -> None:
            self.cache.close()

    return LoadedSystemsPlugin()


def _worker_cache() -> SystemCache:
    from distributed import get_worker

    return get_worker().plugins[_PLUGIN_NAME].cache


def execute_run(run: RunSpec, cache: SystemCache | None = None) -> dict[str, object]:
    """Run one :class:`RunSpec` (in a Dask worker unless ``cache`` is given).

    Returns a record: ``status`` ("completed", "stopped": the co-simulation stopped early,
    "failed": an exception or the metrics could not be computed), ``error``, ``metrics``,
    ``result`` (the :class:`~ptczd_cosim.results.SimulationResult`, only for ``output="npz"``),
    ``seconds``, ``pid`` and ``worker_runs`` (runs of the loaded system so far).
    """
    from .metrics import tracking_metrics

    t_start = time.perf_counter()
    cache = _worker_cache() if cache is None else cache
    out: dict[str, object] = {
        "status": "failed",
        "error": None,
        "metrics": None,
        "result": None,
        "pid": os.getpid(),
        "worker_runs": 0,
    }
    try:
        loaded = cache.get(run.system, run.fmu_key, run.record)
        result = loaded.run(run.parameters, run.stop_time)
        out["worker_runs"] = loaded.runs
        if run.output == "npz":
            out["result"] = result
        if not result.completed:
            out["status"], out["error"] = "stopped", result.reason
        else:
            values = result.metadata["parameters"]
            t_control = _lookup(values, run.t_control)
            t_conv = _lookup(values, run.t_conv)
            tau = result.time - t_control
            r_d = result.signals([f"reference.r_d[{i}]" for i in (1, 2, 3)])
            r_a = result.signals([f"plant.r_a[{i}]" for i in (1, 2, 3)])
            try:
                m = tracking_metrics(tau, r_d, r_a, t_conv)
            except ValueError as exc:
                out["error"] = f"metrics: {exc}"
            else:
                out["status"] = "completed"
                out["metrics"] = {k: getattr(m, k) for k in METRICS}
    except Exception as exc:  # recorded with its traceback, the sweep goes on
        out["error"] = f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=8)}"
        cache.drop(run.system, run.fmu_key, run.record)
    out["seconds"] = time.perf_counter() - t_start
    return out


def _lookup(values: Mapping[str, Mapping[str, float]], name: str) -> float:
    comp, _, var = name.partition(".")
    try:
        return float(values[comp][var])
    except KeyError:
        raise PtczdError(
            f"metric setting: {name} has no value in the system's parameters"
        ) from None


# ---------------------------------------------------------------------------------- files


def _record_path(out: Path, run_id: str, ext: str) -> Path:
    return out / "runs" / f"{run_id}.{ext}"


def _done(out: Path, run: RunSpec) -> dict | None:
    """The stored record of ``run`` if it is complete, else None."""
    path = _record_path(out, run.run_id, "json")
    if not path.exists():
        return None
    try:
        rec = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if rec.get("run_id") != run.run_id:
        return None
    if rec.get("npz") and not (out / "runs" / rec["npz"]).exists():
        return None
    return rec


def _store(out: Path, run: RunSpec, res: Mapping[str, object]) -> dict:
    """Write a run's files (NPZ first, JSON last, each atomically); returns the JSON record."""
    npz = None
    result = res.get("result")
    if result is not None:
        path = _record_path(out, run.run_id, "npz")
        atomic_write(path, result.to_npz, suffix=".npz")
        npz = path.name
    rec = {
        "format": RUN_FORMAT,
        "run_id": run.run_id,
        "index": run.index,
        "system": run.system,
        "swept": dict(run.swept),
        "parameters": dict(run.parameters),
        "stop_time": run.stop_time,
        "status": res["status"],
        "error": res["error"],
        "metrics": res["metrics"],
        "npz": npz,
        "seconds": res.get("seconds"),
        "pid": res.get("pid"),
        "worker_runs": res.get("worker_runs"),
    }
    text = json.dumps(rec, indent=1, allow_nan=True)
    atomic_write(_record_path(out, run.run_id, "json"), lambda p: p.write_text(text))
    return rec


def read_records(out: str | Path, runs: Iterable[RunSpec]) -> list[dict | None]:
    """The stored record of each run (None where a run is not done)."""
    return [_done(Path(out), r) for r in runs]


def _write_summary(
    out: Path, spec: SweepSpec, runs: Sequence[RunSpec], records: Sequence[dict | None]
) -> Path:
    cols = ["index", "run_id", *spec.swept, "status", *METRICS, "error"]
    rows = []
    for run, rec in zip(runs, records, strict=True):
        row: dict[str, object] = {"index": run.index, "run_id": run.run_id, **run.swept}
        if rec is None:
            row.update(status="pending", error="")
        else:
            first_line = (rec["error"] or "").partition("\n")[0]
            row.update(status=rec["status"], error=first_line)
            row.update(rec["metrics"] or {})
        rows.append(row)

    def write_csv(p: Path) -> None:
        with open(p, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(cols)
            for row in rows:
                w.writerow(
                    [
                        repr(v) if isinstance(v, float) else ("" if v is None else v)
                        for v in (row.get(c) for c in cols)
                    ]
                )

    path = out / "summary.csv"
    atomic_write(path, write_csv)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return path
    table = pa.table({c: [row.get(c) for row in rows] for c in cols})
    atomic_write(out / "summary.parquet", lambda p: pq.write_table(table, p))
    return path


@dataclass(frozen=True)
class SweepResult:
    """The outcome of :func:`run_sweep`.

    ``records`` holds the stored record of every run in index order (None: not done, after
    ``limit``); ``executed`` how many were run by this call and ``skipped`` how many were done
    before it.
    """

    spec: SweepSpec
    out: Path
    runs: tuple[RunSpec, ...]
    records: tuple[dict | None, ...]
    executed: int
    skipped: int
    summary: Path

    @property
    def complete(self) -> bool:
        return all(r is not None for r in self.records)

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.records if r is not None and r["status"] != "completed"]

    def metric(self, name: str) -> np.ndarray:
        """One metric per run (NaN where a run failed or is not done)."""
        if name not in METRICS:
            raise ValueError(f"metric {name!r}; expected one of {METRICS}")
        return np.array(
            [
                np.nan if r is None or r["metrics"] is None else r["metrics"][name]
                for r in self.records
            ]
        )

    def values(self, name: str) -> np.ndarray:
        """A swept parameter's value per run."""
        if name not in self.spec.swept:
            raise ValueError(f"{name!r} is not swept; swept are {list(self.spec.swept)}")
        return np.array([r.swept[name] for r in self.runs])

    def plot(self, metric: str, against: str, path: str | Path) -> Path:
        """PNG of ``metric`` against the swept parameter ``against`` (see :func:`plot_summary`)."""
        return plot_summary(self, metric, against, path)


def plot_summary(result: SweepResult, metric: str, against: str, path: str | Path) -> Path:
    """Write a PNG of a metric of the completed runs against a swept parameter.

    Runs without a finite value (failed, or ``t_conv = inf``: not converged) are marked with a
    cross at the bottom of the axes; runs not done are left out and counted in the title. The x
    axis is logarithmic when the values are positive and span more than a decade.
    """
    from matplotlib.figure import Figure

    x, y = result.values(against), result.metric(metric)
    done = np.array([r is not None for r in result.records])
    ok = done & np.isfinite(y)
    bad = done & ~ok
    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.subplots()
    ax.plot(x[ok], y[ok], "o", ms=4, label="completed")
    if bad.any():
        ax.plot(
            x[bad],
            np.zeros(bad.sum()),
            "x",
            color="C3",
            label="failed / no value",
            transform=ax.get_xaxis_transform(),
            clip_on=False,
        )
        ax.legend()
    shown = x[done]
    if shown.size and (shown > 0).all() and shown.max() > 10 * shown.min():
        ax.set_xscale("log")
    unit = {"e0": "m", "e_rmse": "m", "e_max": "m", "t_conv": "s", "t_conv_design": "s"}[metric]
    ax.set_xlabel(against)
    ax.set_ylabel(f"{metric} ({unit})")
    ax.set_title(
        f"{result.spec.name or result.spec.scenario}\n{done.sum()} of {len(y)} runs done, "
        f"{bad.sum()} without a value",
        fontsize="medium",
    )
    ax.grid(True, alpha=0.3)
    path = Path(path)
    fig.savefig(path, dpi=120)
    return path


# ---------------------------------------------------------------------------------- execution
def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    workers: int = 2,
    scheduler: str | None = None,
    client=None,
    limit: int | None = None,
    progress: bool = False,
) -> SweepResult:
    """Run every run of ``spec`` that is not yet done in ``out``; write the summary.

    Parameters
    ----------
    spec : SweepSpec
        The study.
    out : path
        Output folder (created; runs found complete there are skipped).
    workers : int
        Processes of the local Dask cluster; ``0`` runs in this process without Dask.
    scheduler : str, optional
        Address of an existing Dask scheduler (``workers`` is then ignored).
    client : distributed.Client, optional
        An existing client (overrides ``scheduler`` and ``workers``; not closed here).
    limit : int, optional
        Run at most this many of the pending runs (the rest stays pending).
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    SweepResult
    """
    if int(workers) != workers or workers < 0:
        raise ValueError(f"workers = {workers}; expected an integer >= 0")
    if limit is not None and (int(limit) != limit or limit < 0):
        raise ValueError(f"limit = {limit}; expected an integer >= 0")
    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    for stale in (out / "runs").glob(".*.tmp*"):
        stale.unlink()
    runs = plan_runs(spec)
    spec_text = json.dumps(spec.to_dict(), indent=1)
    atomic_write(out / "spec.json", lambda p: p.write_text(spec_text))
    records: list[dict | None] = read_records(out, runs)
    pending = [r for r, rec in zip(runs, records, strict=True) if rec is None]
    skipped = len(runs) - len(pending)
    if limit is not None:
        pending = pending[: int(limit)]
    position = {r.run_id: k for k, r in enumerate(runs)}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(pending), unit="run")

    def finish(run: RunSpec, res: Mapping[str, object]) -> None:
        records[position[run.run_id]] = _store(out, run, res)
        if bar is not None:
            bar.update(1)

    try:
        if pending and client is None and scheduler is None and workers == 0:
            cache = SystemCache()
            try:
                for run in pending:
                    finish(run, execute_run(run, cache))
            finally:
                cache.close()
        elif pending:
            with contextlib.ExitStack() as stack:
                if client is None:
                    client = stack.enter_context(_client(workers, scheduler))
                _run_distributed(client, pending, finish)
    finally:
        if bar is not None:
            bar.close()
        summary = _write_summary(out, spec, runs, records)
    return SweepResult(spec, out, tuple(runs), tuple(records), len(pending), skipped, summary)


@contextlib.contextmanager
def _client(workers: int, scheduler: str | None):
    from distributed import Client, LocalCluster

    if scheduler is not None:
        with Client(scheduler) as client:
            yield client
        return
    if workers < 1:
        raise ValueError(f"workers = {workers}; a local cluster needs >= 1")
    with (
        LocalCluster(
            n_workers=int(workers), threads_per_worker=1, processes=True, dashboard_address=":0"
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def prepare_client(client) -> None:
    """Install the loaded-system cache on every worker of ``client`` (idempotent)."""
    if not all(client.run(_has_plugin).values()):
        client.register_plugin(_worker_plugin(), name=_PLUGIN_NAME)


def _has_plugin(dask_worker) -> bool:
    return _PLUGIN_NAME in dask_worker.plugins


def _run_distributed(client, pending: Sequence[RunSpec], finish) -> None:
    from distributed import as_completed

    prepare_client(client)
    by_key = {}
    futures = []
    for run in pending:
        fut = client.submit(
            execute_run, run, key=f"ptczd-run-{run.run_id}-{time.time_ns()}", pure=False
        )
        by_key[fut.key] = run
        futures.append(fut)
    try:
        for fut in as_completed(futures):
            run = by_key[fut.key]
            try:
                res = fut.result()
            except Exception as exc:  # the worker died or the task could not run
                res = {
                    "status": "failed",
                    "error": f"{type(exc).__name__}: {exc}",
                    "metrics": None,
                    "result": None,
                }
            finish(run, res)
    finally:
        for fut in futures:
            fut.cancel()
