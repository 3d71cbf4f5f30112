"""The controller under measurement noise, judged by Monte Carlo over many seeds.

Two sweeps of the CDR Lissajous task (``models/sweeps/``), 200 noise seeds each:

* ``cdr_noise_table1``: the noise of Table I (white position noise of 0.1 mm standard deviation,
  time-varying level, rates through the 30 rad/s differentiators);
* ``cdr_noise_10um_exact``: 10 um position noise, exact rates and accelerations from the plant;

each with our controller as the scenarios configure it (J_A(0) probed with the tip position
averaged over the end of each hold, ``probe_window``) and with the paper's single-sample probe
(``probe_window = 0``). Beside them, 40-seed runs at the Table I noise that each remove one
suspected path of the noise into a blow-up (:data:`ISOLATION`): with the estimator frozen at
J_A(0), with the differentiators bypassed, with a raised ``pinv(phi_dot)`` guard, and with a
probe increment ten times larger.

:func:`run_monte_carlo` runs them as sweeps (resumable, one folder each under
``DIR/montecarlo/``) and returns one :class:`MonteCarloRow` per sweep: quantiles of the
steady-state e_RMSE and e_max, the largest e_max / e_RMSE of a run, completed runs. The paper
job (:mod:`ptczd_cosim.paper`) writes them to ``DIR/montecarlo.csv`` and report.md.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["MonteCarloRow", "SWEEPS", "VARIANTS", "ISOLATION", "run_monte_carlo", "QUANTILES"]

#: the 200-seed sweeps: spec name, label, bound on every run's e_max (m)
SWEEPS = (
    ("cdr_noise_table1", "Table I noise: 0.1 mm, differentiators", 2e-3),
    ("cdr_noise_10um_exact", "10 um, exact rates", 1e-4),
)
#: controller variants of the 200-seed sweeps: name -> parameter overrides
VARIANTS: Mapping[str, Mapping[str, float]] = {
    "ours": {},
    "ours-paper-probe": {"controller.probe_window": 0.0},
}
#: one-path isolation runs at the Table I noise, all with the paper's single-sample probe:
#: name -> (what is removed, overrides)
ISOLATION: Mapping[str, tuple[str, Mapping[str, float]]] = {
    "estimator-frozen": ("estimator off: J_A stays the probed J_A(0)",
                         {"controller.phi_dot_min": 1e3}),
    "exact-rates": ("differentiators bypassed: exact rates and accelerations",
                    {"sensor.differentiator": 0.0, "enc_a.differentiator": 0.0,
                     "enc_b.differentiator": 0.0}),
    "pinv-guard": ("pinv(phi_dot) = 0 below 1 mm/s (about 10 % of the task's peak rate)",
                   {"controller.phi_dot_min": 1e-3}),
    "probe-x10": ("probe increment 1 mm instead of 0.1 mm",
                  {f"controller.probe_delta[{i}]": 1e-3 for i in range(1, 7)}),
}
#: seeds of each isolation run
ISOLATION_SAMPLES = 40
#: the quantiles reported
QUANTILES = (0.5, 0.9, 0.99, 1.0)


@dataclass(frozen=True)
class MonteCarloRow:
    """Statistics of one sweep (lengths m).

    ``e_rmse_q`` and ``e_max_q`` are the :data:`QUANTILES` of the completed runs' steady-state
    e_RMSE and e_max; ``max_ratio`` the largest e_max / e_RMSE of a run; ``bound`` the e_max
    every run must stay below (NaN: none), ``within`` how many completed runs do.
    """

    sweep: str
    variant: str
    label: str
    runs: int
    completed: int
    e_rmse_mean: float
    e_max_mean: float
    e_rmse_q: tuple[float, ...]
    e_max_q: tuple[float, ...]
    max_ratio: float
    bound: float
    within: int
    folder: str
    e_rmse_runs: tuple[float, ...] = ()  #: every completed run's e_RMSE
    e_max_runs: tuple[float, ...] = ()  #: every completed run's e_max
    seconds: float = 0.0  #: the runs' own run times, summed (s)

    def csv_row(self) -> dict[str, object]:
        out = {"sweep": self.sweep, "variant": self.variant, "runs": self.runs,
               "completed": self.completed, "e_rmse_mean_m": self.e_rmse_mean,
               "e_max_mean_m": self.e_max_mean}
        for q, a, b in zip(QUANTILES, self.e_rmse_q, self.e_max_q, strict=True):
            out[f"e_rmse_q{q:g}_m"] = a
            out[f"e_max_q{q:g}_m"] = b
        out.update({"max_e_max_over_e_rmse": self.max_ratio, "e_max_bound_m": self.bound,
                    "within_bound": self.within})
        return out


def _row(sweep: str, variant: str, label: str, bound: float, res, folder: Path) -> MonteCarloRow:
    rmse, emax = res.metric("e_rmse"), res.metric("e_max")
    ok = np.array([r is not None and r["status"] == "completed" for r in res.records])
    ok &= np.isfinite(rmse) & np.isfinite(emax)
    r, m = rmse[ok], emax[ok]
    nan = float("nan")
    quant = (lambda a: tuple(float(v) for v in np.quantile(a, QUANTILES))) if ok.any() else (
        lambda a: tuple(nan for _ in QUANTILES))
    return MonteCarloRow(
        sweep=sweep, variant=variant, label=label, runs=len(res.records),
        completed=int(ok.sum()),
        e_rmse_mean=float(r.mean()) if ok.any() else nan,
        e_max_mean=float(m.mean()) if ok.any() else nan,
        e_rmse_q=quant(r), e_max_q=quant(m),
        max_ratio=float(np.max(m / r)) if ok.any() else nan,
        bound=bound, within=int(np.sum(m <= bound)) if math.isfinite(bound) else int(ok.sum()),
        folder=str(folder), e_rmse_runs=tuple(float(v) for v in r),
        e_max_runs=tuple(float(v) for v in m),
        seconds=sum(float(x.get("seconds") or 0.0) for x in res.records if x))


def run_monte_carlo(out: str | Path, models: str | Path, fmu_dir: str | Path | None = None,
                    samples: int | None = None, isolation_samples: int = ISOLATION_SAMPLES,
                    stop_time: float | None = None, workers: int = 2,
                    progress: bool = False, client=None) -> list[MonteCarloRow]:
    """Run the Monte Carlo sweeps into ``out/montecarlo/`` (see the module docstring).

    Parameters
    ----------
    out : path-like
        The study folder; each sweep writes ``out/montecarlo/<sweep>-<variant>/``.
    models : path-like
        Folder of the scenario files and of ``sweeps/*.toml``.
    fmu_dir : path-like, optional
        Folder of the FMUs (by file name).
    samples : int, optional
        Seeds of the main sweeps (default: the specs' 200); ``isolation_samples`` those of
        the isolation runs.
    stop_time : float, optional
        Shorter runs (tests), s.
    workers : int
        Processes of the sweeps' local Dask cluster (0: this process).
    progress : bool
        Progress bars.
    client : distributed.Client, optional
        A Dask client every sweep runs on (the paper job's one cluster) instead.

    Returns
    -------
    list of MonteCarloRow
        The main sweeps (every variant), then the isolation runs.
    """
    from .sweep import load_spec, run_sweep

    out, models = Path(out), Path(models)
    jobs = []
    for name, label, bound in SWEEPS:
        base = load_spec(models / "sweeps" / f"{name}.toml")
        for variant, extra in VARIANTS.items():
            jobs.append((name, variant, label, bound, base, extra, samples))
    base = load_spec(models / "sweeps" / "cdr_noise_table1.toml")
    for variant, (label, extra) in ISOLATION.items():
        jobs.append(("cdr_noise_table1", variant, label, SWEEPS[0][2], base,
                     {**VARIANTS["ours-paper-probe"], **extra}, isolation_samples))
    rows = []
    for name, variant, label, bound, spec, extra, n in jobs:
        spec = dataclasses.replace(
            spec, models_dir=models, fmu_dir=fmu_dir, fixed={**spec.fixed, **extra},
            samples=spec.samples if n is None else int(n),
            stop_time=spec.stop_time if stop_time is None else stop_time,
            name=f"{spec.name}: {variant}")
        folder = out / "montecarlo" / f"{name}-{variant}"
        folder.mkdir(parents=True, exist_ok=True)
        res = run_sweep(spec, folder, workers=workers, client=client, progress=progress)
        rows.append(_row(name, variant, label, bound, res, folder))
    return rows
