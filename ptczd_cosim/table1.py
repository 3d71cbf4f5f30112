"""Table I of the paper made fair: one tuning procedure, many seeds, a paired test.

``models/table1.toml`` declares, for every method of the comparison (our PTCZD with the
averaged probe, the PTCZD with the paper's single-sample probe, OZND, AKF), the system it runs
and a grid over the gains it has, plus two seed sets: calibration and reported, disjoint. For
each method and noise case (noise-free; the Table I noise of
:func:`~ptczd_cosim.scenarios.noise_parameters`):

1. **tuning**: the grid is run on the calibration seeds (noise-free: once, the run is
   deterministic) as a sweep (:mod:`ptczd_cosim.sweep`, in parallel, resumable);
2. **selection** (:func:`select_best`): the setting with the lowest mean steady-state e_RMSE,
   ties broken by the lowest mean e_max; a run that stops counts as infinitely bad;
3. **report**: the chosen setting on the reported seeds (the same for every method), whose
   statistics (:func:`statistics`) are the row of Table I: mean, median and IQR of e_RMSE,
   mean and median of e_max and, against our method on the same seeds, the two-sided paired
   Wilcoxon signed-rank test of the per-seed e_RMSE (:func:`scipy.stats.wilcoxon`).

Noise-free, every method has one deterministic run, so its tuning run is its reported run: there
is no held-out data there, which ``table1.csv`` states by ``n_runs = 1``.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

__all__ = ["Table1Spec", "MethodSpec", "load_table1", "select_best", "statistics",
           "run_table1", "Table1Result", "NOISES", "REFERENCE_METHOD", "replace_seeds",
           "SEED_RANGE", "seed_sweep", "noise_overrides"]

#: the noise cases of Table I
NOISES = ("free", "noisy")
#: the method the others are tested against
REFERENCE_METHOD = "ours"
#: noise seeds are drawn from [low, high] (the sensor's generator takes 1 .. 2^31 - 2)
SEED_RANGE = (1000, 2147483646)


@dataclass(frozen=True)
class MethodSpec:
    """One method of the comparison: its system, fixed overrides and gain grid."""

    name: str
    system: str
    grid: Mapping[str, tuple[float, ...]]
    fixed: Mapping[str, float] = field(default_factory=dict)

    def settings(self) -> list[dict[str, float]]:
        """The grid points in the sweep's order (the first axis slowest)."""
        import itertools

        names = list(self.grid)
        return [dict(zip(names, v, strict=True))
                for v in itertools.product(*(self.grid[n] for n in names))]


@dataclass(frozen=True)
class Table1Spec:
    """What ``models/table1.toml`` declares (see the module docstring)."""

    methods: tuple[MethodSpec, ...]
    calibration: tuple[int, int]  #: (count, seed of the draw)
    reported: tuple[int, int]

    def __post_init__(self) -> None:
        names = [m.name for m in self.methods]
        if REFERENCE_METHOD not in names:
            raise ValueError(f"table1: methods {names}; expected one named {REFERENCE_METHOD!r}")
        for m in self.methods:
            if len(m.settings()) < 1:
                raise ValueError(f"table1: method {m.name!r} has an empty grid")
        for what, (count, _) in (("calibration", self.calibration),
                                 ("reported", self.reported)):
            if not (isinstance(count, int) and count >= 1):
                raise ValueError(f"table1: {what} count = {count!r}; expected an integer >= 1")

    def method(self, name: str) -> MethodSpec:
        for m in self.methods:
            if m.name == name:
                return m
        raise ValueError(f"table1: no method {name!r}; methods are "
                         f"{[m.name for m in self.methods]}")


def load_table1(path: str | Path) -> Table1Spec:
    """Read a Table I description (``models/table1.toml``); raises ``ValueError`` naming the
    file and the bad entry."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"{path}: {exc}") from None
    try:
        methods = tuple(
            MethodSpec(name=str(n), system=str(m["system"]),
                       grid={k: tuple(float(x) for x in v) for k, v in m["grid"].items()},
                       fixed={k: float(v) for k, v in m.get("fixed", {}).items()})
            for n, m in data["methods"].items())
        seeds = data["seeds"]
        spec = Table1Spec(methods,
                          (int(seeds["calibration"]["count"]), int(seeds["calibration"]["seed"])),
                          (int(seeds["reported"]["count"]), int(seeds["reported"]["seed"])))
    except (KeyError, TypeError, AttributeError) as exc:
        raise ValueError(f"{path}: missing or malformed entry {exc}") from None
    return spec


def select_best(settings: Sequence[Mapping[str, float]], e_rmse: Sequence[Sequence[float]],
                e_max: Sequence[Sequence[float]]) -> int:
    """Index of the best setting: lowest mean e_RMSE over its runs, ties by lowest mean e_max.

    ``e_rmse[i]`` and ``e_max[i]`` are setting ``i``'s per-run values; a NaN or infinite value
    (a run that stopped or has no steady state) makes the setting's mean infinite.
    """
    if not settings or len(e_rmse) != len(settings) or len(e_max) != len(settings):
        raise ValueError("select_best: one list of runs per setting is needed")

    def mean(v) -> float:
        a = np.asarray(v, dtype=float)
        return float(a.mean()) if a.size and np.all(np.isfinite(a)) else math.inf

    keys = [(mean(r), mean(m), i) for i, (r, m) in enumerate(zip(e_rmse, e_max, strict=True))]
    return min(keys)[2]


def statistics(e_rmse: Sequence[float], e_max: Sequence[float],
               reference: Sequence[float] | None = None) -> dict[str, float]:
    """The Table I statistics of one method's runs (values per seed, NaN = stopped).

    Returns ``n_runs`` (completed), ``n_failed``, means, medians, the IQR of e_RMSE and
    ``wilcoxon_p``: the two-sided paired Wilcoxon signed-rank test of ``e_rmse`` against
    ``reference`` (same seeds, same order) over the seeds where both completed (NaN without a
    reference or with fewer than two pairs).
    """
    from scipy import stats

    r, m = np.asarray(e_rmse, float), np.asarray(e_max, float)
    ok = np.isfinite(r) & np.isfinite(m)
    nan = float("nan")
    out = {"n_runs": int(ok.sum()), "n_failed": int((~ok).sum()),
           "e_rmse_m": float(r[ok].mean()) if ok.any() else nan,
           "e_max_m": float(m[ok].mean()) if ok.any() else nan,
           "e_rmse_median_m": float(np.median(r[ok])) if ok.any() else nan,
           "e_max_median_m": float(np.median(m[ok])) if ok.any() else nan,
           "e_rmse_iqr_m": (float(np.subtract(*np.percentile(r[ok], [75, 25])))
                            if ok.any() else nan),
           "wilcoxon_p": nan}
    if reference is not None:
        ref = np.asarray(reference, float)
        pair = ok & np.isfinite(ref)
        if pair.sum() >= 2 and np.any(r[pair] != ref[pair]):
            out["wilcoxon_p"] = float(stats.wilcoxon(r[pair], ref[pair]).pvalue)
    return out


@dataclass(frozen=True)
class Table1Result:
    """Everything Table I reports: the tuning runs, the chosen settings and the rows."""

    tuning: tuple[dict, ...]  #: one row per tuning run (method, noise, setting, seed, metrics)
    best: Mapping[tuple[str, str], dict[str, float]]  #: (method, noise) -> chosen gains
    rows: tuple[dict, ...]  #: one row per (method, noise): statistics and gains
    per_seed: Mapping[tuple[str, str], tuple[tuple[float, ...], tuple[float, ...]]]
    seeds: tuple[float, ...]  #: the reported seeds (noise-polluted)
    seconds: float = 0.0  #: the sweeps' runs' own run times, summed (s)


def _draw(count: int, seed: int) -> list[float]:
    from .sweep import Sample

    return [float(s) for s in Sample("integers", *SEED_RANGE).draw(
        np.random.default_rng(seed), count)]


def noise_overrides() -> dict[str, float]:
    """The Table I noise (:func:`~ptczd_cosim.scenarios.noise_parameters`) without its seed,
    which the sweeps draw."""
    from .scenarios import noise_parameters

    return {k: v for k, v in noise_parameters().items() if k != "sensor.seed"}


def seed_sweep(method: MethodSpec, noisy: bool, grid, fixed, seeds: tuple[int, int],
               models: Path, fmu_dir, stop_time: float | None, name: str,
               t_conv: str | float | None = None, cases=()):
    """The sweep spec of ``method`` over ``grid`` (and ``cases``) with ``fixed`` on top of the
    method's own overrides: noise-polluted over ``seeds`` = (count, seed of the draw) of noise
    seeds (the same draws for every method and grid point), or once noise-free; metrics only;
    ``t_conv``: the start of the steady state (:class:`~ptczd_cosim.sweep.SweepSpec`; None:
    the scenario's t_c)."""
    from .sweep import Sample, SweepSpec

    return SweepSpec(
        scenario=method.system, grid=grid, cases=cases,
        random={"sensor.seed": Sample("integers", *SEED_RANGE)} if noisy else {},
        samples=seeds[0] if noisy else 0, seed=seeds[1] if noisy else 0,
        fixed={**method.fixed, **(noise_overrides() if noisy else {}), **fixed},
        output="metrics", t_conv=t_conv, models_dir=models, fmu_dir=fmu_dir,
        stop_time=stop_time, name=name)


def run_table1(out: str | Path, models: str | Path, fmu_dir: str | Path | None = None,
               spec: Table1Spec | None = None, stop_time: float | None = None,
               workers: int = 2, progress: bool = False, client=None) -> Table1Result:
    """Tune, select and report every method of ``spec`` (default ``models/table1.toml``) in
    both noise cases; the sweeps go to ``out/tuning/`` and ``out/table1/``. ``client``: a
    Dask client every sweep runs on (the paper job's one cluster) instead of a local cluster
    of ``workers`` processes per sweep."""
    from .sweep import run_sweep

    out, models = Path(out), Path(models)
    spec = load_table1(models / "table1.toml") if spec is None else spec
    calib, reported = _draw(*spec.calibration), _draw(*spec.reported)
    both = sorted(set(calib) & set(reported))
    if both:
        raise ValueError(f"table1: calibration and reported seeds overlap: {both}")
    tuning_rows, best, rows, per_seed = [], {}, [], {}
    seconds = 0.0

    def sweep(method: MethodSpec, noisy: bool, grid, fixed, seeds, folder):
        sp = seed_sweep(method, noisy, grid, fixed, seeds, models, fmu_dir, stop_time,
                        f"Table I {method.name} {'noisy' if noisy else 'free'}")
        folder.mkdir(parents=True, exist_ok=True)
        res = run_sweep(sp, folder, workers=workers, client=client, progress=progress)
        nonlocal seconds
        seconds += sum(float(r.get("seconds") or 0.0) for r in res.records if r)
        return res

    for noise_case in NOISES:
        noisy = noise_case == "noisy"
        for method in spec.methods:
            settings = method.settings()
            res = sweep(method, noisy, method.grid, {}, spec.calibration,
                        out / "tuning" / f"{method.name}-{noise_case}")
            per = spec.calibration[0] if noisy else 1
            e_rmse, e_max = res.metric("e_rmse"), res.metric("e_max")
            for k, rec in enumerate(res.records):
                i = k // per
                tuning_rows.append({
                    "method": method.name, "noise": noise_case, "setting": f"s{i}",
                    "seed": rec["parameters"].get("sensor.seed", "") if rec else "",
                    "status": rec["status"] if rec else "not run",
                    "e_rmse_m": e_rmse[k], "e_max_m": e_max[k],
                    **settings[i]})
            r = [e_rmse[i * per:(i + 1) * per] for i in range(len(settings))]
            m = [e_max[i * per:(i + 1) * per] for i in range(len(settings))]
            choice = settings[select_best(settings, r, m)]
            best[(method.name, noise_case)] = choice
            rep = sweep(method, noisy, {}, choice, spec.reported,
                        out / "table1" / f"{method.name}-{noise_case}")
            per_seed[(method.name, noise_case)] = (tuple(rep.metric("e_rmse")),
                                                   tuple(rep.metric("e_max")))
    for noise_case in NOISES:
        ref = per_seed[(REFERENCE_METHOD, noise_case)][0]
        for method in spec.methods:
            r, m = per_seed[(method.name, noise_case)]
            st = statistics(r, m, None if method.name == REFERENCE_METHOD else ref)
            rows.append({"method": method.name, "noise": noise_case, **st,
                         "gains": dict(best[(method.name, noise_case)])})
    return Table1Result(tuple(tuning_rows), best, tuple(rows), per_seed, tuple(reported),
                        seconds)


def replace_seeds(spec: Table1Spec, calibration: int, reported: int) -> Table1Spec:
    """``spec`` with other seed counts (shorter studies, tests)."""
    return replace(spec, calibration=(calibration, spec.calibration[1]),
                   reported=(reported, spec.reported[1]))
