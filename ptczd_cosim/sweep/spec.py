"""Sweep specs: what to run (:class:`SweepSpec`, :class:`Sample`), read from TOML or JSON.

See :mod:`ptczd_cosim.sweep` for the meaning of grid, random, fixed and derived parameters.
"""

from __future__ import annotations

import itertools
import json
import math
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..study import METRIC_SIGNALS, models_dir

__all__ = [
    "Sample",
    "SweepSpec",
    "spec_from_mapping",
    "load_spec",
    "check_name",
    "METRICS",
    "DISTRIBUTIONS",
    "DEFAULT_MODELS_DIR",
    "OUTPUTS",
]

#: metrics of a run, as in :class:`~ptczd_cosim.study.RunMetrics` (m, m, m, s, s, s)
METRICS = ("e0", "e_rmse", "e_max", "t_conv", "t_conv_design", "t_conv_abs")
#: distributions of :class:`Sample` and the names of their two numbers
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "integers": ("low", "high")}
#: the package's scenario files (:func:`ptczd_cosim.study.models_dir`)
DEFAULT_MODELS_DIR = models_dir()
#: what a run keeps: the recorded signals as NPZ and the JSON record, or the record alone
OUTPUTS = ("npz", "metrics")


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


def check_name(what: str, name: str) -> None:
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
    cases : sequence of mapping
        Explicit points, each ``component.variable`` -> value, all with the same names (values
        that vary together, such as the three coordinates of a target); every case is combined
        with every grid point (cases vary slowest).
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
    t_conv : str, float or None
        Parameter holding the design convergence time (start of the steady state, s); read per
        run, so sweeping it works. A number: the start of the steady state itself (s), the same
        in every run. None: the scenario's t_c from its SSD
        (:attr:`~ptczd_cosim.ssp.ScenarioInfo.t_conv`; for controllers without a t_c
        parameter, such as the baselines). The task's time 0 (start of control, s) is the scenario's
        ``t_control`` (:class:`~ptczd_cosim.ssp.ScenarioInfo`).
    models_dir : path-like, optional
        Folder of the scenario files (default: the package's ``models/``).
    fmu_dir : path-like, optional
        Folder of the FMUs, found there by file name (``ptczd-cosim build`` writes them to
        ``fmus/``); default: where the SSD's components point.
    name : str
        Label of the study.
    """

    scenario: str
    grid: Mapping[str, Sequence[float]] = field(default_factory=dict)
    cases: Sequence[Mapping[str, float]] = ()
    random: Mapping[str, Sample] = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    fixed: Mapping[str, float] = field(default_factory=dict)
    derived: Mapping[str, str] = field(default_factory=dict)
    stop_time: float | None = None
    output: str = "npz"
    record: Sequence[str] = ()
    t_conv: str | float | None = "controller.t_conv"
    models_dir: str | Path | None = None
    fmu_dir: str | Path | None = None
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
        object.__setattr__(self, "cases", tuple(
            {k: float(v) for k, v in c.items()} for c in self.cases))
        case_names = list(self.cases[0]) if self.cases else []
        for c in self.cases:
            if list(c) != case_names or not case_names:
                raise ValueError(f"cases: {list(c)} after {case_names}; expected the same "
                                 "non-empty names in every case")
            bad = [v for v in c.values() if not math.isfinite(v)]
            if bad:
                raise ValueError(f"cases: values {bad}; expected finite numbers")
        seen: dict[str, str] = {}
        for what, names in (
            ("cases", case_names),
            ("grid", self.grid),
            ("random", self.random),
            ("fixed", self.fixed),
            ("derived", self.derived),
        ):
            for n in names:
                check_name(f"{what} parameter", n)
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
        if self.output not in OUTPUTS:
            raise ValueError(f"output {self.output!r}; expected one of {OUTPUTS}")
        if isinstance(self.t_conv, (int, float)):
            if not (math.isfinite(self.t_conv) and self.t_conv >= 0):
                raise ValueError(f"t_conv = {self.t_conv} s; expected a parameter name or a "
                                 "finite start of the steady state >= 0 s")
            object.__setattr__(self, "t_conv", float(self.t_conv))
        for n in (*self.record, *((self.t_conv,) if isinstance(self.t_conv, str) else ())):
            check_name("variable", n)

    @property
    def system_path(self) -> Path:
        """The scenario's SSD file."""
        root = DEFAULT_MODELS_DIR if self.models_dir is None else Path(self.models_dir)
        return (root / f"{self.scenario}.ssd").resolve()

    @property
    def swept(self) -> tuple[str, ...]:
        """Names that vary or are computed: cases, grid, random, derived (the summary's
        columns)."""
        return (*(self.cases[0] if self.cases else ()), *self.grid, *self.random, *self.derived)

    @property
    def recorded(self) -> tuple[str, ...]:
        return METRIC_SIGNALS + tuple(n for n in self.record if n not in METRIC_SIGNALS)

    def points(self) -> list[dict[str, float]]:
        """The swept values of every run (cases x grid x draws), before derived values."""
        grid = list(itertools.product(*self.grid.values())) if self.grid else [()]
        rng = np.random.default_rng(int(self.seed))
        draws = {n: s.draw(rng, int(self.samples)) for n, s in self.random.items()}
        out = []
        for case, g in itertools.product(self.cases or ({},), grid):
            base = {**case, **dict(zip(self.grid, g, strict=True))}
            for k in range(max(1, int(self.samples))):
                out.append({**base, **{n: float(d[k]) for n, d in draws.items()}})
        return out

    def to_dict(self) -> dict[str, object]:
        """JSON form (what :func:`load_spec` reads back)."""
        return {
            "scenario": self.scenario,
            "name": self.name,
            "grid": {k: list(v) for k, v in self.grid.items()},
            **({"cases": [dict(c) for c in self.cases]} if self.cases else {}),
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
            "metrics": {"t_conv": self.t_conv},
            "models_dir": None if self.models_dir is None else str(self.models_dir),
            "fmu_dir": None if self.fmu_dir is None else str(self.fmu_dir),
        }


_SPEC_KEYS = {
    "scenario",
    "name",
    "grid",
    "cases",
    "random",
    "fixed",
    "derived",
    "stop_time",
    "output",
    "record",
    "metrics",
    "models_dir",
    "fmu_dir",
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
    bad = sorted(set(metrics) - {"t_conv"})
    if bad:
        raise ValueError(f"sweep spec [metrics]: unknown keys {bad}; expected t_conv (task time "
                         "0 is the scenario's t_control, read from its SSD)")
    models_dir, fmu_dir = data.get("models_dir"), data.get("fmu_dir")
    if models_dir is not None and base is not None:
        models_dir = Path(base) / str(models_dir)
    if fmu_dir is not None and base is not None:
        fmu_dir = Path(base) / str(fmu_dir)
    return SweepSpec(
        scenario=str(data["scenario"]),
        name=str(data.get("name", "")),
        grid=dict(data.get("grid") or {}),
        cases=tuple(dict(c) for c in data.get("cases") or ()),
        random={n: Sample.from_mapping(m) for n, m in dict(rnd.get("parameters") or {}).items()},
        samples=int(rnd.get("samples", 0)),
        seed=int(rnd.get("seed", 0)),
        fixed=dict(data.get("fixed") or {}),
        derived=dict(data.get("derived") or {}),
        stop_time=None if data.get("stop_time") is None else float(data["stop_time"]),
        output=str(data.get("output", "npz")),
        record=tuple(data.get("record") or ()),
        t_conv=str(metrics.get("t_conv", "controller.t_conv")),
        models_dir=models_dir,
        fmu_dir=fmu_dir,
    )


def load_spec(path: str | Path) -> SweepSpec:
    """Read a sweep spec from a TOML (``.toml``) or JSON (``.json``) file.

    ``models_dir``, when given, is relative to the spec's folder.
    """
    from ..errors import InputError

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such sweep spec")
    if path.suffix not in (".toml", ".json"):
        raise InputError(f"{path}: expected a .toml or .json sweep spec")
    try:
        if path.suffix == ".toml":
            with open(path, "rb") as f:
                data = tomllib.load(f)
        else:
            data = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(data, dict):
            raise ValueError("expected a table (mapping) at the top level")
        return spec_from_mapping(data, base=path.parent)
    except (ValueError, TypeError, KeyError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: {' '.join(str(exc).split())}") from None


