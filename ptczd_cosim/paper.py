"""The paper's Section IV reproduced: every study as co-simulations of the project's FMUs.

``ptczd-cosim paper --out DIR`` (:func:`run_paper`) runs

* the scenarios of :data:`~ptczd_cosim.scenarios.PAPER_SCENARIOS` (CDR Lissajous, CTR circle,
  CTR and CDR point-to-point, and the pneumatic robot's Lissajous and point-to-point tasks, the
  paper's named future work) with our controller, noise-free, with a table of the three robots
  side by side (:func:`robots_table_lines`);
* Table I (:mod:`ptczd_cosim.table1`): the CDR Lissajous task with ours, the paper's PTCZD
  (single-sample probe), OZND and AKF, each tuned by one procedure on calibration seeds and
  reported noise-free (one deterministic run) and noise-polluted
  (:func:`~ptczd_cosim.scenarios.noise_parameters`, 30 seeds, paired tests against ours),
  plus one noise-free and one noisy single run of each for the figures;
* the sweep of t_c in {0.5, 1, 2, 5} s on the CDR Lissajous task;
* the noise Monte Carlo (:mod:`ptczd_cosim.montecarlo`, 200 seeds per sweep);
* every method at equal speed and convergence against the initial error
  (:mod:`ptczd_cosim.equal_time`: ``pareto.csv``, ``table1_equal_time.csv``,
  ``predefined_time.csv``);
* the generality of point-to-point motion with the estimator on: :data:`POINT_COUNT` seeded
  random targets 15-30 mm from the start tip on each of the CTR and the CDR (``ctr_point``,
  ``cdr_point`` with the target overridden; reachability checked by
  :func:`~ptczd_cosim.scenarios.point_targets`), t_c = 5 s;

from the SSP systems in ``models/`` through the co-simulation master -- what a run needs to
know of its scenario (start of control, t_c, actuator units, push window) is read from the SSD
(:class:`~ptczd_cosim.ssp.ScenarioInfo`) -- and writes
``DIR/table1.csv``, ``DIR/tuning.csv``, ``DIR/montecarlo.csv``, ``DIR/convergence.csv``
(with, per scenario, the fraction of control steps in which the estimator applied its update
and the Jacobian error at the start and end), ``DIR/point_targets.csv``,
``DIR/runs.csv`` (every single run's metrics), figures in
``DIR/figures/`` (PNG and PDF) and ``DIR/report.md``. A finished run is reused when its inputs
(the scenario's SSD and SSV bytes, every FMU's source hash, the overrides, the package version)
are unchanged: its metrics live in ``DIR/runs/<key>.json`` under the hash of those inputs, and
its recorded signals (for figures) in ``DIR/runs/<key>.npz``
(:class:`~ptczd_cosim.study.RunStore`, atomic writes); a scenario's figures are reused with it
while its signals and the code are unchanged (``DIR/figures/.stamps/``).

On two cores the job is bound by the runs' CPU time, and its order keeps both cores busy: the
FMUs Table I uses are built first; the others (the Cosserat plant's compile alone takes a core
for a minute and a half) compile while Table I and the Monte Carlo run, which do not use them,
and are waited for before the single runs. Every sweep of the job runs on one Dask cluster of
``workers`` processes, and the scenarios' figures are drawn in as many processes.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ._io import atomic_write, write_csv
from ._version import __version__
from .ssp import ScenarioInfo
from .study import (
    ESTIMATOR_SIGNAL,
    METRIC_SIGNALS,
    RunStore,
    digest,
    jacobian_signals,
    models_dir,
    result_metrics,
    system_inputs,
)

__all__ = ["PaperRun", "paper_runs", "run_paper", "RunOutcome", "T_CONV_SWEEP", "record_names",
           "ROBOTS_SIDE_BY_SIDE", "robots_table_lines", "POINT_COUNT", "POINT_SEEDS"]

T_CONV_SWEEP = (0.5, 1.0, 2.0, 5.0)
#: random point-to-point targets per robot (the generality study)
POINT_COUNT = 20
#: seed of the random targets of each robot's point-to-point system
POINT_SEEDS = {"ctr_point": 1, "cdr_point": 2}


@dataclass(frozen=True)
class PaperRun:
    """One co-simulation of the study.

    Attributes
    ----------
    key : str
        File-name-safe identifier, e.g. ``table1-oznd-noisy-s3``.
    scenario : str
        Name of the system in ``models/``.
    overrides : mapping
        ``component.variable`` -> value applied on top of the system's parameter set.
    t_conv : float
        The controller's predefined convergence time in this run, s.
    keep_signals : bool
        Save the recorded signals (for figures); metrics are always saved.
    group : str
        ``"scenario"``, ``"table1"``, ``"sweep"`` or ``"point"``.
    labels : mapping
        Facts for the tables (method, noise, seed).
    """

    key: str
    scenario: str
    overrides: Mapping[str, float] = field(default_factory=dict)
    t_conv: float = 1.0
    keep_signals: bool = False
    group: str = "scenario"
    labels: Mapping[str, object] = field(default_factory=dict)


def paper_runs(stop_time: float | None = None, models: str | Path | None = None,
               table1_gains: Mapping[tuple[str, str], Mapping[str, float]] | None = None,
               noisy_seed: float = 1.0, point_count: int = POINT_COUNT) -> list[PaperRun]:
    """Every single run of the study (``stop_time`` shortens all of them, for tests); the
    scenarios' t_c are read from their SSDs in ``models`` (default
    :func:`~ptczd_cosim.study.models_dir`). Table I's statistics come from the sweeps of
    :mod:`ptczd_cosim.table1`; here each method runs once noise-free and once with the noise
    seed ``noisy_seed``, with its chosen gains (``table1_gains[(method, noise)]``; default the
    SSD's), for the figures and the Jacobian table. ``point_count`` random targets per robot
    (:data:`POINT_SEEDS`) run on the point-to-point systems (group ``"point"``).
    """
    from .scenarios import (
        COMPLIANT_SCENARIOS,
        PAPER_SCENARIOS,
        ROBUSTNESS_SCENARIOS,
        noise_parameters,
        point_targets,
    )
    from .table1 import load_table1

    folder = models_dir() if models is None else Path(models)
    gains = dict(table1_gains or {})
    methods = load_table1(folder / "table1.toml").methods
    runs = []
    for name in (*PAPER_SCENARIOS, *ROBUSTNESS_SCENARIOS, *COMPLIANT_SCENARIOS):
        info = ScenarioInfo.from_ssd(folder / f"{name}.ssd")
        runs.append(PaperRun(name, name, {}, info.t_conv, True, "scenario",
                             {"method": "ours", "noise": "free"}))
    for spec in methods:
        method, name, own = spec.name, spec.system, dict(spec.fixed)
        runs.append(PaperRun(f"table1-{method}-free", name,
                             {**own, **gains.get((method, "free"), {})}, 1.0, True, "table1",
                             {"method": method, "noise": "free", "seed": 0}))
        runs.append(PaperRun(f"table1-{method}-noisy-s1", name,
                             {**own, **noise_parameters(seed=noisy_seed),
                              **gains.get((method, "noisy"), {})}, 1.0, True, "table1",
                             {"method": method, "noise": "noisy", "seed": noisy_seed}))
    for t_c in T_CONV_SWEEP:
        # nu_s >= 1/t_c (Sec. III-D); below 1 1/s the estimator of eq. (15) is too slow for
        # the motor loops' accelerations and diverges (seen at t_c = 2 and 5 s with 1/t_c)
        runs.append(PaperRun(f"sweep-tc{t_c:g}", "cdr_lissajous",
                             {"controller.t_conv": t_c, "controller.nu_s": max(1.0, 1.0 / t_c)},
                             t_c,
                             True, "sweep", {"method": "ours", "noise": "free"}))
    for name, seed in POINT_SEEDS.items():
        info = ScenarioInfo.from_ssd(folder / f"{name}.ssd")
        for k, target in enumerate(point_targets(info.robot, point_count, seed)):
            runs.append(PaperRun(
                f"point-{info.robot}-{k + 1:02d}", name,
                {f"reference.center[{i + 1}]": c for i, c in enumerate(target)}, info.t_conv,
                False, "point", {"method": "ours", "noise": "free", "robot": info.robot,
                                 "target": list(target)}))
    if stop_time is not None:
        runs = [PaperRun(r.key, r.scenario, r.overrides, r.t_conv, r.keep_signals, r.group,
                         {**r.labels, "stop_time": stop_time}) for r in runs]
    return runs


@dataclass(frozen=True)
class RunOutcome:
    """Metrics of one finished run (lengths m, times s) and where its files are."""

    key: str
    scenario: str
    group: str
    labels: Mapping[str, object]
    t_conv_design: float
    status: str
    reason: str | None
    e0: float
    e_rmse: float
    e_max: float
    t_conv: float
    jacobian_error_median: float
    phases: Mapping[str, float]
    input_hash: str
    wall_seconds: float
    reused: bool
    signals: str | None
    estimator_active_fraction: float = math.nan
    jacobian_rel_err_start: float = math.nan
    jacobian_rel_err_end: float = math.nan


def _system(run: PaperRun, models_dir: Path, fmu_dir: Path):
    """The run's system (FMUs from ``fmu_dir``) and the hash of everything that determines its
    result (see the module docstring)."""
    structure, files, fmus = system_inputs(models_dir / f"{run.scenario}.ssd", fmu_dir)
    return structure, digest({"files": files, "fmus": fmus, "overrides": dict(run.overrides),
                              "labels": dict(run.labels), "version": __version__})


def _signals(res, names):
    return {n: np.asarray(res.data[n]) for n in names if n in res.data.dtype.names}


def record_names(n: int = 6) -> list[str]:
    """The variables every paper run records (for its metrics and figures): r_d, r_a (m), the
    plant's and the controller's actuator positions, the exact Jacobian J and its estimate J_A
    (eq. 15), and the controller's phase (probing or control)."""
    names = [*METRIC_SIGNALS]
    names += [f"plant.phi[{i}]" for i in range(1, n + 1)]
    names += [f"controller.phi[{i}]" for i in range(1, n + 1)]
    j_names, ja_names = jacobian_signals(n)
    names += [*j_names, *ja_names]
    names += ["controller.phase", ESTIMATOR_SIGNAL]
    return names


def _execute(run: PaperRun, models_dir: Path, fmu_dir: Path, store: RunStore) -> RunOutcome:
    from .master import simulate

    ssd = models_dir / f"{run.scenario}.ssd"
    structure, key = _system(run, models_dir, fmu_dir)
    info = ScenarioInfo.from_structure(structure)
    old = store.load(run.key, key)
    if old is not None and (not run.keep_signals or old.get("signals")):
        return RunOutcome(**{**old, "reused": True})
    t0 = time.perf_counter()
    stop = run.labels.get("stop_time")
    res = simulate(structure, stop_time=stop, base=ssd.parent, parameters=dict(run.overrides),
                   record=record_names())
    wall = time.perf_counter() - t0
    tau = res.time - info.t_control
    nan = float("nan")
    e0 = rmse = emax = tconv = jerr = active = j_start = j_end = nan
    phases: Mapping[str, float] = {}
    if res.completed and tau[-1] > run.t_conv:
        m = result_metrics(res, info.t_control, run.t_conv, info.actuator_scale,
                           info.push_window)
        e0, rmse, emax, tconv = m.e0, m.e_rmse, m.e_max, m.t_conv
        jerr, phases = m.jacobian_error_median, m.phases
        active, j_start, j_end = (m.estimator_active_fraction, m.jacobian_rel_err_start,
                                  m.jacobian_rel_err_end)
    npz = store.path(run.key, "npz")
    outcome = RunOutcome(
        run.key, run.scenario, run.group, dict(run.labels), run.t_conv, res.status, res.reason,
        e0, rmse, emax, tconv, jerr, dict(phases), key, round(wall, 3), False,
        npz.name if run.keep_signals else None, active, j_start, j_end)
    write_npz = None
    if run.keep_signals:
        sig = _signals(res, ["time", *record_names()])

        def write_npz(p):
            np.savez_compressed(p, **sig)

    store.save(run.key, asdict(outcome), write_npz)
    return outcome


def _fmt(v: float) -> str:
    return "n/a" if not math.isfinite(v) else f"{v:.2e}"


def _write_csv(path: Path, header: Sequence[str], rows: Sequence[Sequence[object]]) -> None:
    write_csv(path, header, rows)


#: Table I of Tan, Yu and Huang (steady-state tracking error of the CDR task), m
PAPER_TABLE1 = {("akf", "free"): (1.2e-3, 2.4e-3), ("akf", "noisy"): (4.8e-3, 4.9e-3),
                ("oznd", "free"): (1.5e-3, 4.4e-3), ("oznd", "noisy"): (2.3e-3, 5.0e-3),
                ("ours", "free"): (1.0e-4, 5.1e-4), ("ours", "noisy"): (5.0e-4, 8.5e-4),
                ("ours-paper-probe", "free"): (1.0e-4, 5.1e-4),
                ("ours-paper-probe", "noisy"): (5.0e-4, 8.5e-4)}


def run_paper(out_dir: str | Path, models_dir: str | Path | None = None,
              fmu_dir: str | Path = "fmus", seeds: int | None = None, figures: bool = True,
              stop_time: float | None = None, progress: bool = True,
              monte_carlo: bool = True, mc_samples: int | None = None,
              mc_isolation_samples: int | None = None, workers: int = 2,
              calibration_seeds: int | None = None,
              point_count: int = POINT_COUNT) -> list[RunOutcome]:
    """Run the whole study into ``out_dir`` (see the module docstring); returns every single
    run's outcome.

    FMUs missing from ``fmu_dir`` are built first, and the runs take their FMUs from there
    (whatever folder the SSDs' sources name). Table I (:func:`ptczd_cosim.table1.run_table1`)
    tunes every method on its calibration seeds and reports it on ``seeds`` seeds (default:
    ``models/table1.toml``'s; ``calibration_seeds`` likewise). With ``monte_carlo`` the noise
    sweeps of :mod:`ptczd_cosim.montecarlo` run too (``mc_samples`` / ``mc_isolation_samples``
    seeds instead of the specs' 200 / 40). ``workers`` processes run the independent runs in
    parallel (0 or 1: one after another in this process; the results are the same bit for bit).
    ``point_count`` random point-to-point targets run per robot (:func:`paper_runs`).
    """
    from .fmu.build import build_all, start_build
    from .ssp import read_ssd
    from .study import models_dir as package_models
    from .table1 import load_table1, replace_seeds, run_table1

    if seeds is not None and not (isinstance(seeds, int) and seeds >= 1):
        raise ValueError(f"seeds = {seeds!r}; expected an integer >= 1")
    if not (isinstance(workers, int) and workers >= 0):
        raise ValueError(f"workers = {workers!r}; expected an integer >= 0")
    out = Path(out_dir)
    store = RunStore(out / "runs", id_field="input_hash", npz_field="signals")
    models_dir = package_models() if models_dir is None else Path(models_dir)
    fmu_dir = Path(fmu_dir)
    t1_spec = load_table1(models_dir / "table1.toml")
    t1_spec = replace_seeds(t1_spec, calibration_seeds or t1_spec.calibration[0],
                            seeds or t1_spec.reported[0])
    t1_systems = {m.system for m in t1_spec.methods}
    systems = {*t1_systems, *(r.scenario for r in paper_runs(
        stop_time, models_dir, point_count=point_count))}

    def fmus_of(names) -> list[str]:
        return sorted({Path(c.source).stem for name in names
                       for c in read_ssd(models_dir / f"{name}.ssd").components})

    # Table I's FMUs first; the others (the Cosserat plant's compile takes a minute or two on
    # one core) compile while Table I and the Monte Carlo run, and are waited for before the
    # single runs, which use them. The studies co-simulate: the Co-Simulation interface is all
    # they need.
    first = fmus_of(t1_systems)
    later_names = [name for name in fmus_of(systems) if name not in first]
    bar = _FmuBar(progress)
    bar.open(len(first), "FMUs of Table I (cached)")
    try:
        build_all(first, fmu_dir, model_exchange=False, progress=bar.done)
    finally:
        bar.close()
    t_start = time.perf_counter()
    later = start_build(later_names, fmu_dir, model_exchange=False, progress=bar.done)
    with contextlib.ExitStack() as stack:
        # one Dask cluster for every sweep of the job (a cluster per sweep cost its start and
        # the loading of the systems again, 47 times); closed before the report's figures
        client = None
        if workers > 1:
            from .sweep.cluster import cluster_client

            client = stack.enter_context(cluster_client(workers, None))
        # Table I, then the Monte Carlo (neither uses the FMUs still compiling), then the
        # single runs: the compiles have both to finish
        try:
            table1 = run_table1(out, models_dir, fmu_dir, t1_spec, stop_time=stop_time,
                                workers=workers, progress=progress, client=client)
            wall = time.perf_counter() - t_start
            mc_rows = []
            if monte_carlo:
                from .montecarlo import ISOLATION_SAMPLES, run_monte_carlo

                mc_rows = run_monte_carlo(
                    out, models_dir, fmu_dir, samples=mc_samples,
                    isolation_samples=ISOLATION_SAMPLES if mc_isolation_samples is None
                    else mc_isolation_samples, stop_time=stop_time, workers=workers,
                    progress=progress, client=client)
                table = [r.csv_row() for r in mc_rows]
                _write_csv(out / "montecarlo.csv", list(table[0]),
                           [[v if not isinstance(v, float) else f"{v:.6e}" for v in row.values()]
                            for row in table])
        finally:
            bar.open(len(later_names) - bar.count,
                     "other FMUs (compiled while Table I and the Monte Carlo ran)")
            try:
                later.wait()
            finally:
                bar.close()
        t_runs = time.perf_counter()
        gains = {(m.name, n): {**m.fixed, **table1.best[(m.name, n)]}
                 for m in t1_spec.methods for n in ("free", "noisy")}
        runs = paper_runs(stop_time, models_dir, gains, table1.seeds[0], point_count)
        outcomes = _execute_all(runs, models_dir, fmu_dir, store, workers, progress)
        wall += time.perf_counter() - t_runs  # Table I's and the single runs' wall time

        cols = ["key", "scenario", "group", "status", "t_conv_design", "e0", "e_rmse", "e_max",
                "t_conv", "jacobian_error_median", "wall_seconds", "reused", "input_hash"]
        _write_csv(out / "runs.csv", cols, [[getattr(o, c) for c in cols] for o in outcomes])
        _write_table1(out, table1)
        conv = [o for o in outcomes if o.group in ("scenario", "sweep")]
        est_cols = ["estimator_active_fraction", "jacobian_rel_err_start", "jacobian_rel_err_end"]
        _write_csv(out / "convergence.csv", ["scenario", "t_c", "t_conv", *est_cols],
                   [[o.key, o.t_conv_design, o.t_conv, *(getattr(o, c) for c in est_cols)]
                    for o in conv])
        points = [o for o in outcomes if o.group == "point"]
        _write_csv(out / "point_targets.csv",
                   ["robot", "target", "distance_m", "t_c", "t_conv", "status", *est_cols],
                   [[o.labels["robot"], " ".join(f"{c:.6f}" for c in o.labels["target"]),
                     f"{o.e0:.6f}", o.t_conv_design, o.t_conv, o.status,
                     *(getattr(o, c) for c in est_cols)] for o in points])
        from .equal_time import run_equal_time
        from .equal_time_report import report_lines as equal_time_lines

        equal = run_equal_time(out, models_dir, fmu_dir, t1_spec, table1, stop_time=stop_time,
                               workers=workers, progress=progress, figures=figures,
                               client=client)
    total = time.perf_counter() - t_start
    figs: dict[str, list[str]] = {}
    if figures:
        from . import plotting

        extra = {"table1": lambda: plotting.table1_figures(out, table1)}
        if mc_rows:
            extra["montecarlo"] = lambda: plotting.monte_carlo_figure(out, mc_rows)
        figs = plotting.paper_figures(out, outcomes, {
            o.scenario: ScenarioInfo.from_ssd(models_dir / f"{o.scenario}.ssd")
            for o in outcomes}, workers=workers, extra=extra)
    _write_report(out, outcomes, table1, conv, figs, (wall, total), models_dir, fmu_dir,
                  mc_rows, workers, points, equal_time_lines(equal, table1, PAPER_TABLE1))
    return outcomes


class _FmuBar:
    """A progress bar of the FMUs as they are done, shown only while it is open (between the
    two parts of the build, Table I's own bars are on the screen); ``count`` done while it
    was closed."""

    def __init__(self, progress: bool) -> None:
        self.progress, self.bar, self.count = progress, None, 0

    def open(self, total: int, desc: str) -> None:
        self.count = 0
        if self.progress and total > 0:
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="fmu")

    def done(self, res) -> None:
        if self.bar is None:
            self.count += 1
            return
        self.bar.set_postfix_str(res.name)
        self.bar.update()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        self.bar, self.count = None, 0


def _execute_one(args) -> RunOutcome:
    return _execute(*args)


def _execute_all(runs: Sequence[PaperRun], models_dir: Path, fmu_dir: Path, store: RunStore,
                 workers: int, progress: bool) -> list[RunOutcome]:
    """Every run, in ``workers`` processes (spawned: no state of this process is inherited)
    when more than one, else here; outcomes in the order of ``runs``."""
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(runs), desc="paper runs", unit="run")
    jobs = [(run, models_dir, fmu_dir, store) for run in runs]
    try:
        if workers > 1 and len(runs) > 1:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")
                                     ) as pool:
                outcomes = []
                for o in pool.map(_execute_one, jobs):
                    outcomes.append(o)
                    if bar is not None:
                        bar.set_postfix_str(o.key)
                        bar.update(1)
                return outcomes
        outcomes = []
        for job in jobs:
            outcomes.append(_execute_one(job))
            if bar is not None:
                bar.set_postfix_str(job[0].key)
                bar.update(1)
        return outcomes
    finally:
        if bar is not None:
            bar.close()


def _write_table1(out: Path, table1) -> None:
    """``table1.csv`` (one row per method and noise case) and ``tuning.csv`` (every tuning
    run with its gains)."""
    cols = ["method", "noise", "n_runs", "n_failed", "e_rmse_m", "e_max_m", "e_rmse_median_m",
            "e_max_median_m", "e_rmse_iqr_m", "wilcoxon_p", "gains"]

    def num(v):
        return "" if isinstance(v, float) and math.isnan(v) else (
            f"{v:.6e}" if isinstance(v, float) else v)

    _write_csv(out / "table1.csv", cols, [
        [num(r[c]) if c != "gains" else json.dumps(r["gains"], sort_keys=True) for c in cols]
        for r in table1.rows])
    gain_cols = sorted({k for r in table1.tuning for k in r
                        if k not in ("method", "noise", "setting", "seed", "status", "e_rmse_m",
                                     "e_max_m")})
    tcols = ["method", "noise", "setting", "seed", "status", "e_rmse_m", "e_max_m", *gain_cols]
    _write_csv(out / "tuning.csv", tcols,
               [[num(r.get(c, "")) for c in tcols] for r in table1.tuning])


#: the robots of the side-by-side table: one per actuation physics (the Cosserat CDR is the
#: tendon robot again, under loads)
ROBOTS_SIDE_BY_SIDE = ("cdr", "ctr", "pcr")


def robots_table_lines(outcomes, models_dir: Path) -> list[str]:
    """The report's table of the three robots side by side under the one controller: every
    single scenario run of :data:`ROBOTS_SIDE_BY_SIDE`, with t_conv / t_c, the steady-state
    e_RMSE (task time >= t_c) and the median Jacobian error ||J_A - J||_F / ||J||_F."""
    from .plants.registry import robot

    rows = []
    for o in outcomes:
        if o.group != "scenario":
            continue
        name = ScenarioInfo.from_ssd(models_dir / f"{o.scenario}.ssd").robot
        if name in ROBOTS_SIDE_BY_SIDE:
            rows.append((ROBOTS_SIDE_BY_SIDE.index(name), name, o))
    if not rows:
        return []
    lines = ["", "## Three robots side by side", "",
             "The same controller (eq. 15, 20, probing of J_A(0)), only its sizes and parameters "
             "differing, on three actuation physics: tendons pulled by motor loops (CDR), tubes "
             "rotated and translated by motor loops (CTR), chambers filled through valves, with "
             "a shape that lags its equilibrium (PCR).", "",
             "| robot | run | t_c (s) | t_conv / t_c | e_RMSE after t_c (m) | median Jacobian "
             "error |", "|---|---|---|---|---|---|"]
    for _, name, o in sorted(rows, key=lambda r: r[0]):
        ratio = o.t_conv / o.t_conv_design if math.isfinite(o.t_conv) else float("inf")
        lines.append(f"| {name}: {robot(name).description} | {o.key} | {o.t_conv_design:g} | "
                     f"{ratio:.3f} | {_fmt(o.e_rmse)} | {_fmt(o.jacobian_error_median)} |")
    return lines


def _write_report(out: Path, outcomes, table1, conv, figs, walls, models_dir: Path,
                  fmu_dir: Path, mc_rows=(), workers: int = 1, points=(),
                  equal_lines=()) -> None:
    import casadi
    import fmpy

    from .fmu.build import MANIFEST
    from .report_compliant import compliant_ctr_lines

    wall, total = walls
    single = sum(o.wall_seconds for o in outcomes if not o.reused)
    run_sum = single + table1.seconds + sum(r.seconds for r in mc_rows)
    lines = ["# ptczd-cosim: the paper's studies", "",
             "Reproduction of Section IV of Tan, Yu and Huang, *Predefined-Time Convergent Motion "
             "Control for Heterogeneous Continuum Robots*, as FMI 2.0 co-simulations of the "
             "project's FMUs (SSP systems in `models/`). Every number below is read from the "
             "result files (`runs/`, `tuning/`, `table1/`, `montecarlo/`; `runs.csv`, "
             "`tuning.csv`, `table1.csv`, `montecarlo.csv` list them).", "",
             f"ptczd-cosim {__version__}, CasADi {casadi.__version__}, FMPy {fmpy.__version__}; "
             f"{workers} worker process(es): wall time {total:.1f} s for the whole call "
             f"({wall:.1f} s for Table I and the single runs), against {run_sum:.1f} s of the "
             f"runs' own times summed (single runs {single:.1f} s, Table I's sweeps "
             f"{table1.seconds:.1f} s, the Monte Carlo {sum(r.seconds for r in mc_rows):.1f} s; "
             f"runs done by earlier calls are reused and count 0 here).", ""]
    lines += _table1_lines(table1)
    lines += list(equal_lines)
    failed = [o for o in outcomes if o.status != "completed"]
    if mc_rows:
        lines += _monte_carlo_lines(mc_rows)
    lines += ["", "## Convergence time against t_c", "",
              "Measured t_conv: the first task time after which ||e|| stays below "
              "1e-3 ||e(0)|| to the end of the run.", "",
              "Estimator on: fraction of the control steps in which eq. (15) applied its update; "
              "Jacobian error ||J_A - J||_F / ||J||_F in the controller's actuator units at the "
              "first control step and at the end.", "",
              "| run | t_c (s) | t_conv (s) | t_conv / t_c | e(0) (m) | e_RMSE after t_c (m) | "
              "estimator on | J error start / end |",
              "|---|---|---|---|---|---|---|---|"]
    for o in conv:
        ratio = o.t_conv / o.t_conv_design if math.isfinite(o.t_conv) else float("inf")
        lines.append(f"| {o.key} | {o.t_conv_design:g} | {o.t_conv:.3f} | {ratio:.3f} | "
                     f"{_fmt(o.e0)} | {_fmt(o.e_rmse)} | {o.estimator_active_fraction:.3f} | "
                     f"{_fmt(o.jacobian_rel_err_start)} / {_fmt(o.jacobian_rel_err_end)} |")
    lines += robots_table_lines(outcomes, models_dir)
    lines += compliant_ctr_lines(outcomes, models_dir, out / "runs")
    lines += _point_lines(points)
    lines += ["", "## Jacobian estimation", "",
              "Median over the task of ||J_A - J||_F / ||J||_F against the plant's exact "
              "Jacobian (CasADi AD):", "", "| run | median relative error |", "|---|---|"]
    for o in outcomes:
        if o.group == "table1" and o.labels.get("seed") in (0, 1):
            lines.append(f"| {o.key} | {_fmt(o.jacobian_error_median)} |")
    pushed = [o for o in outcomes if o.phases]
    if pushed:
        lines += ["", "## Push on the body (robustness, Sec. IV-B-4)", "",
                  "Largest ||e|| before the push (t_c <= t < 25 s), during it (25-30 s) and "
                  "after it has had t_c to recover (t >= 30 s + t_c):", "",
                  "| run | before (m) | during (m) | after (m) |", "|---|---|---|---|"]
        for o in pushed:
            ph = o.phases
            lines.append(f"| {o.key} | {_fmt(ph['before_max'])} | {_fmt(ph['during_max'])} | "
                         f"{_fmt(ph['after_max'])} |")
    if failed:
        lines += ["", "## Runs that stopped", ""]
        lines += [f"- {o.key}: {o.reason}" for o in failed]
    if figs:
        lines += ["", "## Figures", ""]
        for key, files in figs.items():
            lines.append(f"- {key}: " + ", ".join(f"[{Path(f).name}]({f})" for f in files))
    lines += ["", "## Runs", "", "| key | system | overrides | status | input hash |",
              "|---|---|---|---|---|"]
    from .ssp import read_ssd

    for o in outcomes:
        over = {k: v for k, v in o.labels.items() if k not in ("method", "noise")}
        lines.append(f"| {o.key} | `models/{o.scenario}.ssd` | {over or ''} | {o.status} | "
                     f"`{o.input_hash[:12]}` |")
    lines += ["", "## Parameters of each system", ""]
    for name in sorted({o.scenario for o in outcomes}):
        structure = read_ssd(models_dir / f"{name}.ssd")
        sc = ScenarioInfo.from_structure(structure)
        params = {f"{c}.{k}": v for c, vs in structure.parameter_values().items()
                  for k, v in vs.items()}
        lines += [f"### {name}", "", sc.description, "",
                  f"Probing ends (task t = 0) at {sc.t_control:g} s; run length "
                  f"{sc.stop_time:g} s; base step {sc.step:g} s; rates {dict(sc.rates) or 1}.",
                  "", "<details><summary>parameter set</summary>", "", "```"]
        lines += [f"{k} = {v:.10g}" for k, v in sorted(params.items())]
        lines += ["```", "</details>", ""]
    manifest = fmu_dir / MANIFEST
    if manifest.exists():
        data = json.loads(manifest.read_text())
        lines += ["## FMUs", "", "| FMU | source hash | GUID | compiler |", "|---|---|---|---|"]
        for name, entry in sorted(data.items()):
            lines.append(f"| {name} | `{str(entry.get('source_hash', ''))[:12]}` | "
                         f"`{entry.get('guid', '')}` | {entry.get('compiler', '')} |")
    atomic_write(out / "report.md", lambda p: Path(p).write_text("\n".join(lines) + "\n"),
                  ".md")


def _point_lines(points) -> list[str]:
    """The report's section on the random point-to-point targets (``point_targets.csv``)."""
    if not points:
        return []
    lines = ["", "## Point-to-point motion to random targets, estimator on", "",
             "Seeded random targets 15-30 mm from the start tip, each checked reachable "
             "(`scenarios.point_targets`), t_c = 5 s, 10 s runs of `ctr_point` / `cdr_point` "
             "with the target overridden (every run in `point_targets.csv`). Reached: measured "
             "t_conv <= t_c. While the reference is at rest the controller adds one small "
             "sine per actuator (`excite`, `excite_freq`; tip displacement at most "
             "excite |e(0)|, half the convergence band by default), so that eq. (15) learns "
             "J_A in every direction, not only along the path.", "",
             "| robot | targets | reached by t_c | estimator on in >= 90 % of steps | both | "
             "t_conv median / max (s) | J error at the end, median / max |",
             "|---|---|---|---|---|---|---|"]
    for robot in sorted({o.labels["robot"] for o in points}):
        sel = [o for o in points if o.labels["robot"] == robot]
        reached = [math.isfinite(o.t_conv) and o.t_conv <= o.t_conv_design for o in sel]
        on = [o.estimator_active_fraction >= 0.9 for o in sel]
        tc = np.array([o.t_conv for o in sel], float)
        je = np.array([o.jacobian_rel_err_end for o in sel], float)
        lines.append(f"| {robot} | {len(sel)} | {sum(reached)} | {sum(on)} | "
                     f"{sum(a and b for a, b in zip(reached, on, strict=True))} | "
                     f"{_median(tc):.3f} / {np.max(tc):.3f} | "
                     f"{_fmt(_median(je))} / {_fmt(float(np.max(je)))} |")
    return lines


def _median(values: np.ndarray) -> float:
    """Median of the values that are not NaN (NaN when there is none: a run that ended before
    its control phase has no such number)."""
    known = values[~np.isnan(values)]
    return float(np.median(known)) if known.size else math.nan


def _claim(ours: Mapping[str, float], others: Sequence[Mapping[str, float]], key: str) -> str:
    """Whether ours is "one order of magnitude smaller" than every other row in ``key``."""
    vals = [o[key] for o in others]
    if not (math.isfinite(ours[key]) and all(math.isfinite(v) for v in vals)):
        return "cannot be judged (a method has no steady state)"
    ratio = min(vals) / ours[key]
    verdict = "holds" if ratio >= 10 else "fails"
    return f"{verdict} (the best baseline is {ratio:.2g} times ours)"


def _table1_lines(table1) -> list[str]:
    """The report's Table I section (:mod:`ptczd_cosim.table1`)."""
    from .table1 import REFERENCE_METHOD

    rows = table1.rows
    lines = ["## Table I: steady-state tracking error of the CDR Lissajous task", "",
             "Steady state: task time >= t_c = 1 s. Noise-polluted: white position noise 0.1 mm "
             "with time-varying level, rates and accelerations of tip and actuators through the "
             "same low-pass differentiators (triple pole at 30 rad/s). Every method's gains were "
             "chosen by the same procedure (`models/table1.toml`): its declared grid on "
             "calibration seeds disjoint from the reported ones, the lowest mean e_RMSE (ties: "
             "e_max) winning (`tuning.csv`, `figures/table1-tuning.png`). Reported: mean over "
             f"the seeds (median, IQR); {len(table1.seeds)} seeds, the same for every method; "
             "p: two-sided paired Wilcoxon signed-rank test of the per-seed e_RMSE against "
             f"`{REFERENCE_METHOD}` (scipy.stats.wilcoxon).", "",
             "| method | noise | runs (failed) | e_RMSE mean (median, IQR) (m) | e_max mean "
             "(median) (m) | p vs ours | paper e_RMSE / e_max (m) | gains |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        pr, pm = PAPER_TABLE1.get((r["method"], r["noise"]), (math.nan, math.nan))
        p = "" if math.isnan(r["wilcoxon_p"]) else f"{r['wilcoxon_p']:.2g}"
        g = ", ".join(f"{k.split('.')[-1]} = {v:g}" for k, v in sorted(r["gains"].items()))
        lines.append(
            f"| {r['method']} | {r['noise']} | {r['n_runs']} ({r['n_failed']}) | "
            f"{_fmt(r['e_rmse_m'])} ({_fmt(r['e_rmse_median_m'])}, {_fmt(r['e_rmse_iqr_m'])})"
            f" | {_fmt(r['e_max_m'])} ({_fmt(r['e_max_median_m'])}) | {p} | "
            f"{pr:.1e} / {pm:.1e} | {g} |")
    lines += ["", "The paper's claim (\"the errors achieved by our method are one order of "
              "magnitude smaller than those achieved by existing two methods in both the "
              "noise-free and the noise-polluted cases\"), case by case, with our averaged-probe "
              "PTCZD (`ours`) against OZND and AKF:", ""]
    for noise in ("free", "noisy"):
        sel = {r["method"]: r for r in rows if r["noise"] == noise}
        others = [sel[m] for m in ("oznd", "akf") if m in sel]
        if REFERENCE_METHOD in sel and others:
            ours = sel[REFERENCE_METHOD]
            lines.append(f"- {noise}: e_RMSE {_claim(ours, others, 'e_rmse_m')}; e_max "
                         f"{_claim(ours, others, 'e_max_m')}.")
        if "ours-paper-probe" in sel and others:
            pp = sel["ours-paper-probe"]
            lines.append(f"- {noise}, the paper's PTCZD (single-sample probe): e_RMSE "
                         f"{_claim(pp, others, 'e_rmse_m')}; e_max "
                         f"{_claim(pp, others, 'e_max_m')}.")
    ranking = {}
    for noise in ("free", "noisy"):
        sel = sorted((r for r in rows if r["noise"] == noise and math.isfinite(r["e_rmse_m"])),
                     key=lambda r: r["e_rmse_m"])
        ranking[noise] = " < ".join(f"{r['method']} ({_fmt(r['e_rmse_m'])})" for r in sel)
    lines += ["", "Ranking by mean e_RMSE: noise-free " + ranking["free"] + "; noise-polluted "
              + ranking["noisy"] + ".", ""]
    return lines


def _monte_carlo_lines(rows) -> list[str]:
    """The report's section on the controller under noise (:mod:`ptczd_cosim.montecarlo`)."""
    from .montecarlo import QUANTILES

    qs = " / ".join(f"q{q:g}" for q in QUANTILES)
    lines = ["", "## Under measurement noise: Monte Carlo over seeds", "",
             "The CDR Lissajous task over many noise seeds (`models/sweeps/"
             "cdr_noise_table1.toml`, `cdr_noise_10um_exact.toml`; every run's metrics in "
             "`montecarlo/`, the table in `montecarlo.csv`, histograms in "
             "`figures/montecarlo-e-max.png`). `ours`: J_A(0) probed with the tip position "
             "averaged over the last 20 % of each hold (`probe_window = 0.2`); "
             "`ours-paper-probe`: the single sample at the end of the hold (Sec. III-D). "
             "Steady state: task time >= t_c = 1 s.", "",
             f"| sweep | variant | completed / runs | e_RMSE {qs} (m) | e_max {qs} (m) | "
             "max e_max / e_RMSE | e_max <= bound |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        within = (f"{r.within} / {r.completed} (<= {r.bound:g} m)" if math.isfinite(r.bound)
                  else "")
        lines.append(f"| {r.sweep} | {r.variant} | {r.completed} / {r.runs} | "
                     + " / ".join(_fmt(v) for v in r.e_rmse_q) + " | "
                     + " / ".join(_fmt(v) for v in r.e_max_q) + f" | {r.max_ratio:.2f} | "
                     f"{within} |")
    iso = [r for r in rows if r.variant not in ("ours", "ours-paper-probe")]
    if iso:
        lines += ["", "Isolation runs (Table I noise, single-sample probe, each removing one "
                  "path of the noise into a blow-up):", ""]
        lines += [f"- `{r.variant}` ({r.label}): {r.completed} of {r.runs} completed, "
                  f"{r.within} with e_max <= {r.bound:g} m, largest e_max "
                  f"{_fmt(r.e_max_q[-1])}, largest e_max / e_RMSE {r.max_ratio:.2f}."
                  for r in iso]
    return lines


# ------------------------------------------------------------------------------ CLI
def register(parser) -> None:
    parser.add_argument("--out", required=True, help="folder for the report, tables, figures")
    parser.add_argument("--models", default=None,
                        help="folder of the SSP systems (default: the package's models/)")
    parser.add_argument("--fmu-dir", default="fmus", help="folder of the FMUs (built if missing)")
    parser.add_argument("--seeds", type=int, default=None,
                        help="reported noise seeds of Table I (default: models/table1.toml's)")
    parser.add_argument("--stop-time", type=float, default=None,
                        help="shorten every run to this end time, s (for a quick look)")
    parser.add_argument("--no-figures", action="store_true", help="skip the figures")
    parser.add_argument("--no-monte-carlo", action="store_true",
                        help="skip the 200-seed noise sweeps (models/sweeps/cdr_noise_*.toml)")
    parser.add_argument("--mc-samples", type=int, default=None, metavar="N",
                        help="seeds of each Monte Carlo sweep (default: the specs' 200, 40 for the "
                        "isolation runs)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, metavar="N",
                        help="processes for the independent runs (0 or 1: one after another "
                        "in this process; default: all cores)")
    parser.add_argument("--point-targets", type=int, default=POINT_COUNT, metavar="N",
                        help="random point-to-point targets per robot (default "
                        f"{POINT_COUNT}; 0: none)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args) -> int:
    """Entry point of ``ptczd-cosim paper``: bad arguments raise
    :class:`~ptczd_cosim.errors.InputError` before any work (exit status 2)."""
    from ._io import check_output_dir
    from .errors import InputError

    if args.seeds is not None and args.seeds < 1:
        raise InputError(f"--seeds {args.seeds}: expected an integer >= 1")
    if args.workers < 0:
        raise InputError(f"--workers {args.workers}: expected an integer >= 0")
    if args.point_targets < 0:
        raise InputError(f"--point-targets {args.point_targets}: expected an integer >= 0")
    if args.stop_time is not None and not (math.isfinite(args.stop_time) and args.stop_time > 0):
        raise InputError(f"--stop-time {args.stop_time}: expected a finite time > 0 s")
    if args.mc_samples is not None and args.mc_samples < 1:
        raise InputError(f"--mc-samples {args.mc_samples}: expected an integer >= 1")
    models = models_dir() if args.models is None else Path(args.models)
    if not models.is_dir():
        raise InputError(f"--models {models}: no such folder")
    check_output_dir(args.out)
    check_output_dir(args.fmu_dir, "--fmu-dir")
    outcomes = run_paper(args.out, models, args.fmu_dir, args.seeds,
                         not args.no_figures, args.stop_time, not args.no_progress,
                         monte_carlo=not args.no_monte_carlo, mc_samples=args.mc_samples,
                         mc_isolation_samples=args.mc_samples, workers=args.workers,
                         point_count=args.point_targets)
    failed = [o for o in outcomes if o.status != "completed"]
    print(f"wrote {Path(args.out) / 'report.md'} ({len(outcomes)} runs, {len(failed)} stopped)")
    return 0
