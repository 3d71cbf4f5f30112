"""Every method at equal speed, and convergence against the initial error.

Table I ranks methods whose IK gains make them converge at different speeds, and a faster
method has a lower noise floor here. This module compares them at equal speed and tests the
property that names our method (Theorem 1: convergence "in predefined time t_c" from any
initial error), on the compiled fast path through the sweeps of :mod:`ptczd_cosim.sweep` (one
cluster for all of them, metrics only). Every method keeps the gains other than its IK speed
that Table I tuned for it (:func:`ptczd_cosim.table1.run_table1`) in each noise case: the
noise-free runs (t_conv) take its noise-free choice, the noise-polluted ones its noisy choice
(the AKF's measurement variance is 1e-12 m^2 noise-free and 2e-8 m^2 under noise; with the
latter and no noise its filter keeps a tracking error above the 1e-3 e(0) band).

1. **Speed-accuracy fronts** (:data:`FRONT_VALUES`): each method's IK speed (ours t_c, OZND
   gamma_c, AKF ``gain``) over 6 values spanning a decade; per value the noise-free measured
   t_conv and, over Table I's reported noise seeds, the steady-state e_RMSE and e_max, the
   steady state being task time >= :data:`FRONT_STEADY_FROM` for every point (after the
   slowest point's t_conv, so that no transient enters), runs :data:`FRONT_TASK_END` long.
2. **Table I at equal convergence time**: each baseline's IK gain found by :func:`match_gain`
   (bisection in log gain on the noise-free Table I run) so that its t_conv is within
   :data:`MATCH_TOL` of ours; then the same reported seeds, Table I's steady state and
   statistics (:func:`~ptczd_cosim.table1.statistics`, paired Wilcoxon test against ours,
   whose runs are Table I's own).
3. **Convergence against the initial error**: the CDR and CTR point-to-point tasks
   (``cdr_point``, ``ctr_point`` and their ``_oznd`` / ``_akf`` systems) to targets at the
   distances :data:`START_ERRORS` (2e-4 to 3e-2 m, inside the workspace:
   :func:`~ptczd_cosim.scenarios.start_error_targets`), every method at its gains of item 2
   (ours t_c = Table I's 1 s), t_conv measured to 1e-3 e(0) and to 10 um
   (:data:`~ptczd_cosim.metrics.CONVERGED_ABS`). The excitation at rest is off here: its tip
   amplitude is ``excite e(0)``, 15 um at 30 mm, which would hide the absolute band.

:func:`run_equal_time` runs them into ``DIR/equal_time/`` and writes ``DIR/pareto.csv``,
``DIR/table1_equal_time.csv``, ``DIR/predefined_time.csv`` and the figures;
:func:`ptczd_cosim.equal_time_report.report_lines` is the paper report's section.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ModelError

__all__ = ["METHODS", "IK_GAIN", "FRONT_VALUES", "FRONT_STEADY_FROM", "FRONT_TASK_END",
           "MATCH_TOL", "MATCH_AIM", "MATCH_PROBES", "START_ERRORS", "START_ERROR_SEEDS",
           "POINT_TASK_END",
           "PARETO_COLUMNS", "EQUAL_TIME_COLUMNS", "PREDEFINED_COLUMNS", "match_gain",
           "FrontPoint", "EqualTimeRow", "StartErrorRun", "EqualTimeResult", "run_equal_time",
           "write_tables"]

#: the methods compared (names of ``models/table1.toml``)
METHODS = ("ours", "oznd", "akf")
#: each method's IK speed: ours t_c (s, eq. 20 with eq. 9), OZND gamma_c (1/s), AKF K_c (1/s)
IK_GAIN = {"ours": "controller.t_conv", "oznd": "controller.gamma_c", "akf": "controller.gain"}
#: the front's values of each IK speed: 6 per method, a decade each
FRONT_VALUES: Mapping[str, tuple[float, ...]] = {
    "ours": (0.4, 0.63, 1.0, 1.6, 2.5, 4.0),
    "oznd": (4.0, 6.3, 10.0, 16.0, 25.0, 40.0),
    "akf": (4.0, 6.3, 10.0, 16.0, 25.0, 40.0),
}
#: start of the front's steady state, task time (s): after the slowest point's noise-free
#: t_conv (measured: ours at t_c = 4 s 2.78 s, OZND at 4 1/s 1.72 s, AKF at 4 1/s 3.28 s)
FRONT_STEADY_FROM = 3.5
#: task time at which the front's runs end, s (a 3 s window of the 10 s Lissajous period)
FRONT_TASK_END = 6.5
#: the equal-time condition: ``abs(t_conv / t_conv_ours - 1) <= MATCH_TOL``
MATCH_TOL = 0.02
#: where the bisection stops (half the tolerance: the matched gain keeps a margin)
MATCH_AIM = 0.01
#: gains measured per bisection round (a constant, so that the gains found, and the runs'
#: identities, do not depend on the number of worker processes)
MATCH_PROBES = 2
#: initial errors of the point-to-point runs, m: 20 log-spaced values over 2.2 decades (the
#: measured e(0), after probing, differs from the distance by up to 4 % at 0.2 mm)
START_ERRORS = tuple(float(d) for d in np.geomspace(2e-4, 3e-2, 20))
#: seed of each robot's target directions (:func:`~ptczd_cosim.scenarios.start_error_targets`)
START_ERROR_SEEDS = {"cdr": 3, "ctr": 4}
#: task time at which the point-to-point runs end, s (three times Table I's t_c)
POINT_TASK_END = 3.0

PARETO_COLUMNS = ("method", "gain", "value", "t_conv_s", "n_seeds", "e_rmse_median_m",
                  "e_rmse_iqr_m", "e_max_median_m")
EQUAL_TIME_COLUMNS = ("method", "gains", "t_conv_s", "n_runs", "e_rmse_m", "e_max_m",
                      "e_rmse_median_m", "wilcoxon_p")
PREDEFINED_COLUMNS = ("robot", "method", "e0_m", "t_c_s", "t_conv_rel_s", "t_conv_abs_s")


def match_gain(measure: Callable[[Sequence[float]], Sequence[float]], target: float,
               low: float, high: float, aim: float = MATCH_AIM, tol: float = MATCH_TOL,
               probes: int = 2, rounds: int = 10) -> tuple[float, float, list[tuple]]:
    """The gain whose convergence time is ``target`` (s), by bisection in log gain.

    ``measure(gains)`` returns the measured t_conv (s) of each gain; t_conv falls as the gain
    rises, and ``t(low) >= target >= t(high)`` (inf: not converged within the run, slower than
    any finite time). Each round measures ``probes`` gains spaced
    evenly in log between the bracket's ends (``probes = 1``: plain bisection; 2 use two
    workers at once and shrink the bracket three times), keeps the sub-bracket that holds the
    target and stops when a measured t_conv is within ``aim`` of it.

    Returns
    -------
    gain, t_conv : float
        The measured gain closest to the target and its t_conv (within ``tol``).
    tried : list of (gain, t_conv)
        Every measurement, in order.

    Raises
    ------
    ModelError
        A measurement that is NaN (a run that stopped), or no gain within ``tol`` after
        ``rounds`` rounds.
    """
    if not (0 < low < high and math.isfinite(high)):
        raise ValueError(f"bracket ({low}, {high}); expected 0 < low < high")
    if not (math.isfinite(target) and target > 0):
        raise ValueError(f"target = {target} s; expected a finite time > 0 s")
    if not (isinstance(probes, int) and probes >= 1):
        raise ValueError(f"probes = {probes!r}; expected an integer >= 1")
    tried: list[tuple[float, float]] = []
    for _ in range(rounds):
        gains = [float(g) for g in np.geomspace(low, high, probes + 2)[1:-1]]
        times = [float(t) for t in measure(gains)]
        bad = [g for g, t in zip(gains, times, strict=True) if math.isnan(t)]
        if bad:
            raise ModelError(f"match_gain: no t_conv at gain {bad[0]:g} (the run stopped); "
                             "expected a convergence time (inf: not within the run)")
        tried += list(zip(gains, times, strict=True))
        if min(abs(t / target - 1) for t in times) <= aim:
            break
        for g, t in zip(gains, times, strict=True):
            if t > target:
                low = g
            elif high > g:
                high = g
                break
    gain, t = min(tried, key=lambda p: abs(p[1] / target - 1))
    if abs(t / target - 1) > tol:
        raise ModelError(f"match_gain: closest t_conv {t:.4g} s (gain {gain:.4g}) after "
                         f"{len(tried)} runs; expected within {tol:.0%} of {target:.4g} s")
    return gain, t, tried


@dataclass(frozen=True)
class FrontPoint:
    """One point of a method's speed-accuracy front (lengths m, times s)."""

    method: str
    gain: str
    value: float
    t_conv: float  #: noise-free measured t_conv
    e_rmse: tuple[float, ...]  #: per reported seed (NaN: the run stopped)
    e_max: tuple[float, ...]

    def row(self) -> dict[str, object]:
        r, m = np.asarray(self.e_rmse, float), np.asarray(self.e_max, float)
        ok = np.isfinite(r) & np.isfinite(m)
        nan = math.nan
        q75, q25 = np.percentile(r[ok], [75, 25]) if ok.any() else (nan, nan)
        return {"method": self.method, "gain": self.gain, "value": self.value,
                "t_conv_s": self.t_conv, "n_seeds": int(ok.sum()),
                "e_rmse_median_m": float(np.median(r[ok])) if ok.any() else nan,
                "e_rmse_iqr_m": float(q75 - q25),
                "e_max_median_m": float(np.median(m[ok])) if ok.any() else nan}


@dataclass(frozen=True)
class EqualTimeRow:
    """One method in Table I at equal convergence time: its gains per noise case (``"free"``,
    ``"noisy"``: Table I's choice with the IK speed matched), noise-free t_conv (s) and the
    statistics of :func:`~ptczd_cosim.table1.statistics` over the reported seeds."""

    method: str
    gains: Mapping[str, Mapping[str, float]]
    t_conv: float
    stats: Mapping[str, float]
    free_e_rmse: float = math.nan  #: the noise-free run's steady-state e_RMSE, m
    free_e_max: float = math.nan  #: and its e_max, m
    tried: tuple[tuple[float, float], ...] = ()  #: the bisection's (gain, t_conv)


@dataclass(frozen=True)
class StartErrorRun:
    """One point-to-point run from the initial error ``e0`` (m): its t_conv to 1e-3 e(0) and
    to 10 um (s; inf: not within the run), against the predefined time ``t_c`` (s)."""

    robot: str
    method: str
    distance: float
    e0: float
    t_c: float
    t_conv_rel: float
    t_conv_abs: float
    status: str


@dataclass(frozen=True)
class EqualTimeResult:
    """Everything the three studies measured (see the module docstring)."""

    front: tuple[FrontPoint, ...]
    table: tuple[EqualTimeRow, ...]
    predefined: tuple[StartErrorRun, ...]
    steady_from: float  #: the front's start of the steady state, task time (s)
    t_c: float  #: Table I's predefined time, ours' t_c in items 2 and 3 (s)
    wall_seconds: float  #: this study's wall time (s)
    run_seconds: float  #: its runs' own times, summed (s)
    figures: tuple[str, ...] = ()


class _Runner:
    """The sweeps of this study: one client, folders under ``out/equal_time/``, run times
    summed."""

    def __init__(self, out: Path, models: Path, fmu_dir, client, workers: int,
                 progress: bool) -> None:
        self.out, self.models, self.fmu_dir = out / "equal_time", models, fmu_dir
        self.client, self.workers, self.progress = client, workers, progress
        self.seconds = 0.0

    def __call__(self, method, folder: str, noisy: bool, seeds, stop_time, t_conv,
                 grid=None, fixed=None, cases=()):
        from .sweep import run_sweep
        from .table1 import seed_sweep

        spec = seed_sweep(method, noisy, grid or {}, fixed or {}, seeds, self.models,
                          self.fmu_dir, stop_time, f"equal time: {folder}", t_conv, cases)
        path = self.out / folder
        path.mkdir(parents=True, exist_ok=True)
        res = run_sweep(spec, path, workers=self.workers, client=self.client,
                        progress=self.progress)
        self.seconds += sum(float(r.get("seconds") or 0.0) for r in res.records if r)
        return res


def _tuned(table1, method: str, noise: str) -> dict[str, float]:
    """The gains Table I chose for ``method`` in the noise case ``noise``, without its IK
    speed."""
    return {k: v for k, v in table1.best[(method, noise)].items() if k != IK_GAIN[method]}


def _front_cases(method: str, values, tuned: Mapping[str, float]):
    """The front's runs of ``method``: one case per IK speed in ``values``, and the fixed
    gains. Ours' estimator speed is Table I's, raised to the paper's lower bound
    ``nu_s >= 1/t_c`` (Sec. III-D; the controller refuses a smaller one) at short t_c."""
    gain = IK_GAIN[method]
    if method != "ours":
        return tuple({gain: float(v)} for v in values), dict(tuned)
    nu_s = tuned.get("controller.nu_s", 1.0)
    fixed = {k: v for k, v in tuned.items() if k != "controller.nu_s"}
    return tuple({gain: float(v), "controller.nu_s": max(nu_s, 1.0 / v)} for v in values), fixed


def _bracket(points: Sequence[FrontPoint], target: float) -> tuple[float, float]:
    """Adjacent front values whose noise-free t_conv straddle ``target`` (gain rising)."""
    pts = sorted(points, key=lambda p: p.value)
    for a, b in zip(pts, pts[1:], strict=False):
        if a.t_conv >= target >= b.t_conv:
            return a.value, b.value
    raise ModelError(f"{pts[0].method}: the front's t_conv {[p.t_conv for p in pts]} s do not "
                     f"straddle ours {target:.4g} s; widen FRONT_VALUES")


def run_equal_time(out: str | Path, models: str | Path, fmu_dir, spec, table1, *,
                   front_values: Mapping[str, Sequence[float]] = FRONT_VALUES,
                   start_errors: Sequence[float] = START_ERRORS,
                   stop_time: float | None = None, workers: int = 2, progress: bool = False,
                   figures: bool = True, client=None) -> EqualTimeResult:
    """Run the three studies (module docstring) into ``out/equal_time/`` and write their
    tables (:func:`write_tables`) and, with ``figures``, figures into ``out/figures/``.

    Parameters
    ----------
    out, models, fmu_dir : path-like
        The paper's output folder, scenario files and FMUs.
    spec : Table1Spec
        Table I's methods and seed sets (the reported seeds are used).
    table1 : Table1Result
        Table I's outcome: the tuned gains and our per-seed errors under noise.
    front_values, start_errors : optional
        The front's IK speeds per method and the initial errors (m) (tests use fewer).
    stop_time : float, optional
        End every run there instead (s; short tests); the front's steady state then starts
        halfway through its task time if that is earlier than :data:`FRONT_STEADY_FROM`.
    workers : int
        Processes of the one Dask cluster (0: this process).
    client : distributed.Client, optional
        The Dask client to run on instead (the paper job's one cluster).
    """
    from .scenarios import start_error_targets
    from .ssp import ScenarioInfo
    from .sweep.cluster import cluster_client
    from .table1 import REFERENCE_METHOD, statistics

    t_start = time.perf_counter()
    out, models = Path(out), Path(models)
    methods = {m: spec.method(m) for m in METHODS}
    lissajous = ScenarioInfo.from_ssd(models / f"{methods['ours'].system}.ssd")
    t_c = lissajous.t_conv  # Table I's predefined time, s
    front_stop, steady = lissajous.t_control + FRONT_TASK_END, FRONT_STEADY_FROM
    if stop_time is not None:
        front_stop = min(front_stop, stop_time)
        steady = min(steady, (front_stop - lissajous.t_control) / 2)
    with contextlib.ExitStack() as stack:
        if client is None and workers > 0:
            client = stack.enter_context(cluster_client(workers, None))
        run = _Runner(out, models, fmu_dir, client, workers, progress)
        # 1. fronts
        front: list[FrontPoint] = []
        for name in METHODS:
            m, gain = methods[name], IK_GAIN[name]
            res = {}
            for noise in ("free", "noisy"):
                cases, fixed = _front_cases(name, front_values[name],
                                            _tuned(table1, name, noise))
                res[noise] = run(m, f"front/{name}-{noise}", noise == "noisy", spec.reported,
                                 front_stop, steady, fixed=fixed, cases=cases)
            free, noisy = res["free"], res["noisy"]
            n = spec.reported[0]
            r, e = noisy.metric("e_rmse"), noisy.metric("e_max")
            for i, v in enumerate(front_values[name]):
                front.append(FrontPoint(name, gain, float(v), float(free.metric("t_conv")[i]),
                                        tuple(r[i * n:(i + 1) * n]),
                                        tuple(e[i * n:(i + 1) * n])))
        # 2. Table I at equal convergence time
        ours_gains = {noise: {**methods["ours"].fixed, **table1.best[(REFERENCE_METHOD, noise)]}
                      for noise in ("free", "noisy")}
        ours_free = run(methods["ours"], "match/ours", False, spec.reported, stop_time, None,
                        fixed=table1.best[(REFERENCE_METHOD, "free")])
        target = float(ours_free.metric("t_conv")[0])
        ref_r, ref_m = table1.per_seed[(REFERENCE_METHOD, "noisy")]
        table = [EqualTimeRow("ours", ours_gains, target, statistics(ref_r, ref_m),
                              float(ours_free.metric("e_rmse")[0]),
                              float(ours_free.metric("e_max")[0]))]
        # noise-free gains of every method for the point-to-point runs (ours: Table I's t_c)
        matched: dict[str, dict[str, float]] = {
            "ours": {**ours_gains["free"], IK_GAIN["ours"]: t_c}}
        for name in METHODS[1:]:
            m, gain = methods[name], IK_GAIN[name]
            rounds = iter(range(1000))
            seen: dict[float, tuple[float, float]] = {}  # gain -> noise-free (e_RMSE, e_max)

            def measure(gains, m=m, name=name, gain=gain, rounds=rounds, seen=seen):
                res = run(m, f"match/{name}-{next(rounds)}", False, spec.reported, stop_time,
                          None, {gain: tuple(gains)}, _tuned(table1, name, "free"))
                for g, r, e in zip(gains, res.metric("e_rmse"), res.metric("e_max"),
                                   strict=True):
                    seen[g] = (float(r), float(e))
                return res.metric("t_conv")

            lo, hi = _bracket([p for p in front if p.method == name], target)
            g, t, tried = match_gain(measure, target, lo, hi, probes=MATCH_PROBES)
            gains = {noise: {**_tuned(table1, name, noise), gain: g}
                     for noise in ("free", "noisy")}
            rep = run(m, f"table1/{name}", True, spec.reported, stop_time, None,
                      fixed=gains["noisy"])
            st = statistics(rep.metric("e_rmse"), rep.metric("e_max"), ref_r)
            table.append(EqualTimeRow(name, {k: {**m.fixed, **v} for k, v in gains.items()},
                                      t, st, *seen[g], tuple(tried)))
            matched[name] = gains["free"]
        # 3. convergence against the initial error
        predefined: list[StartErrorRun] = []
        for robot, seed in START_ERROR_SEEDS.items():
            targets = start_error_targets(robot, tuple(float(d) for d in start_errors), seed)
            cases = tuple({f"reference.center[{i + 1}]": c for i, c in enumerate(tg)}
                          for tg in targets)
            for name in METHODS:
                system = f"{robot}_point" + ("" if name == "ours" else f"_{name}")
                point = ScenarioInfo.from_ssd(models / f"{system}.ssd")
                stop = point.t_control + POINT_TASK_END
                stop = stop if stop_time is None else min(stop, stop_time)
                m = dataclasses.replace(methods[name], system=system, grid={})
                res = run(m, f"predefined/{system}", False, spec.reported, stop,
                          min(t_c, (stop - point.t_control) / 2),
                          fixed={**matched[name], "controller.excite": 0.0}, cases=cases)
                for d, rec, e0, rel, ab in zip(start_errors, res.records, res.metric("e0"),
                                               res.metric("t_conv"), res.metric("t_conv_abs"),
                                               strict=True):
                    predefined.append(StartErrorRun(robot, name, float(d), float(e0), t_c,
                                                    float(rel), float(ab),
                                                    rec["status"] if rec else "not run"))
        seconds = run.seconds
    result = EqualTimeResult(tuple(front), tuple(table), tuple(predefined), steady, t_c,
                             time.perf_counter() - t_start, seconds)
    write_tables(out, result)
    if figures:
        from . import plotting

        files = plotting.equal_time_figures(out, result)
        result = dataclasses.replace(result, wall_seconds=time.perf_counter() - t_start,
                                     figures=tuple(files))
    return result


def _num(v) -> object:
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.6e}"
    return v


def write_tables(out: str | Path, result: EqualTimeResult) -> list[Path]:
    """``pareto.csv``, ``table1_equal_time.csv`` and ``predefined_time.csv`` in ``out``
    (columns :data:`PARETO_COLUMNS`, :data:`EQUAL_TIME_COLUMNS`, :data:`PREDEFINED_COLUMNS`)."""
    from ._io import write_csv

    out = Path(out)
    paths = [out / "pareto.csv", out / "table1_equal_time.csv", out / "predefined_time.csv"]
    write_csv(paths[0], PARETO_COLUMNS,
              [[_num(p.row()[c]) for c in PARETO_COLUMNS] for p in result.front])
    rows = []
    for r in result.table:
        vals = {"method": r.method,
                "gains": json.dumps({k: dict(v) for k, v in r.gains.items()}, sort_keys=True),
                "t_conv_s": r.t_conv, **r.stats}
        rows.append([_num(vals[c]) for c in EQUAL_TIME_COLUMNS])
    write_csv(paths[1], EQUAL_TIME_COLUMNS, rows)
    write_csv(paths[2], PREDEFINED_COLUMNS,
              [[p.robot, p.method, _num(p.e0), _num(p.t_c), _num(p.t_conv_rel),
                _num(p.t_conv_abs)] for p in result.predefined])
    return paths
