"""Short versions of the paper's studies: convergence before t_c, identical plant and noise for
the three methods, and a report whose numbers come from the result files."""

import csv
import json
import math
import re

import numpy as np
import pytest

from ptczd_cosim import paper
from ptczd_cosim.ssp import read_ssd

#: one worker sets the short study up and runs all of its tests (tests/conftest.py)
pytestmark = pytest.mark.xdist_group("paper")

# 3 s of task time after the 1.3 s probing phase: enough for t_c = 1 s and the t_c = 0.5 s
# sweep point; the t_c = 2, 5 s points and the 5 s point-to-point task end before their t_c and
# report no steady state (NaN), which the test checks too
STOP = 4.3
#: reported noise seeds of Table I in the short study (calibration: 1)
SEEDS = 3


@pytest.fixture(scope="module")
def study(tmp_path_factory, project_models, fmu_dir):
    out = tmp_path_factory.mktemp("paper")
    outcomes = paper.run_paper(out, project_models, fmu_dir, seeds=SEEDS, figures=True,
                               stop_time=STOP, progress=False, mc_samples=2,
                               mc_isolation_samples=1, workers=2, calibration_seeds=1,
                               point_count=1)
    return out, {o.key: o for o in outcomes}


def test_ours_converges_before_t_conv(study):
    _, runs = study
    for key in ("cdr_lissajous", "ctr_circle", "sweep-tc0.5", "table1-ours-free"):
        o = runs[key]
        assert o.status == "completed", o.reason
        assert o.t_conv <= 1.1 * o.t_conv_design, (key, o.t_conv)
        assert o.e_rmse < 1e-5, (key, o.e_rmse)


def test_three_methods_see_identical_plant_and_noise(study, project_models):
    _, runs = study
    a, b = runs["table1-ours-noisy-s1"], runs["table1-oznd-noisy-s1"]
    ours = read_ssd(project_models / f"{a.scenario}.ssd").parameter_values()
    oznd = read_ssd(project_models / f"{b.scenario}.ssd").parameter_values()
    ours.pop("controller"), oznd.pop("controller")
    assert ours == oznd
    # and the runs apply the same noise overrides (same seed, same sensor settings)
    keys = [r for r in paper.paper_runs(models=project_models, point_count=0)
            if r.key in (a.key, b.key)]
    sensor = [{k: v for k, v in r.overrides.items() if not k.startswith("controller.")}
              for r in keys]
    assert sensor[0] == sensor[1] and "sensor.seed" in sensor[0]


def _sweep_metrics(folder):
    recs = [json.loads(p.read_text()) for p in sorted((folder / "runs").glob("*.json"))]
    return sorted(recs, key=lambda r: r["index"])


def test_report_numbers_come_from_result_files(study):
    """Table I's numbers are the statistics of its sweeps' records (a second path to them),
    and the report prints them."""
    from ptczd_cosim.table1 import load_table1

    out, runs = study
    report = (out / "report.md").read_text()
    with open(out / "table1.csv") as fh:
        rows = list(csv.DictReader(fh))
    methods = [m.name for m in load_table1(paper.models_dir() / "table1.toml").methods]
    assert [(r["method"], r["noise"]) for r in rows] == [
        (m, n) for n in ("free", "noisy") for m in methods]
    for r in rows:
        recs = _sweep_metrics(out / "table1" / f"{r['method']}-{r['noise']}")
        vals = [x["metrics"]["e_rmse"] for x in recs if x["status"] == "completed"]
        assert int(r["n_runs"]) == len(vals) == (1 if r["noise"] == "free" else SEEDS)
        assert float(r["e_rmse_m"]) == pytest.approx(np.mean(vals), rel=1e-6)  # %.6e
        assert f"{float(r['e_rmse_m']):.2e}" in report
        assert (r["wilcoxon_p"] == "") == (r["method"] == "ours" or r["noise"] == "free")
    with open(out / "convergence.csv") as fh:
        for row in csv.DictReader(fh):
            meta = json.loads((out / "runs" / f"{row['scenario']}.json").read_text())
            for key in ("t_conv", "estimator_active_fraction", "jacobian_rel_err_start",
                        "jacobian_rel_err_end"):
                assert str(meta[key]) == row[key] or (
                    math.isnan(float(row[key])) and meta[key] in ("nan", None)), (row, key)
    with open(out / "point_targets.csv") as fh:
        points = list(csv.DictReader(fh))
    assert sorted(r["robot"] for r in points) == ["cdr", "ctr"]
    for r in points:  # e(0) is the distance to the target; NaN when the run ends before t_c
        dist = float(r["distance_m"])
        assert math.isnan(dist) or 0.015 <= dist <= 0.03
    for link in re.findall(r"\]\((figures/[^)]+)\)", report):
        assert (out / link).stat().st_size > 0


def test_finished_runs_are_reused(study, project_models, fmu_dir):
    out, runs = study
    again = paper.run_paper(out, project_models, fmu_dir, seeds=SEEDS, figures=True,
                            stop_time=STOP, progress=False, mc_samples=2,
                            mc_isolation_samples=1, workers=0, calibration_seeds=1,
                            point_count=1)
    assert all(o.reused for o in again)
    assert {o.key: o.e_rmse for o in again} == pytest.approx({k: o.e_rmse for k, o in runs.items()},
                                                            nan_ok=True)


def test_paper_runs_read_t_conv_from_the_ssds(project_models):
    runs = {r.key: r for r in paper.paper_runs(models=project_models, point_count=1)}
    assert runs["ctr_point"].t_conv == 5.0 and runs["cdr_load"].t_conv == 5.0
    assert runs["cdr_lissajous"].t_conv == 1.0


def test_reused_signals_are_the_recorded_ones(study):
    """The NPZ of a run holds the paper's recorded signals, one sample per base step."""
    out, runs = study
    d = np.load(out / "runs" / runs["cdr_lissajous"].signals)
    assert set(d.files) == {"time", *paper.record_names()}
    assert d["time"][-1] == pytest.approx(STOP, abs=1e-12)  # exact grid t_k = k h


def test_monte_carlo_table_and_report(study):
    """Every sweep and variant of the Monte Carlo has a row whose numbers are the sweep's own
    summary (a second path to the same numbers), and the report prints them."""
    from ptczd_cosim import montecarlo

    out, _ = study
    with open(out / "montecarlo.csv") as f:
        rows = list(csv.DictReader(f))
    want = [(s, v) for s, _, _ in montecarlo.SWEEPS for v in montecarlo.VARIANTS]
    want += [("cdr_noise_table1", v) for v in montecarlo.ISOLATION]
    assert [(r["sweep"], r["variant"]) for r in rows] == want
    for r in rows:
        with open(out / "montecarlo" / f"{r['sweep']}-{r['variant']}" / "summary.csv") as f:
            runs = list(csv.DictReader(f))
        done = [float(x["e_max"]) for x in runs if x["status"] == "completed" and x["e_max"]]
        assert int(r["runs"]) == len(runs) and int(r["completed"]) == len(done)
        if done:
            assert float(r["e_max_q1_m"]) == pytest.approx(max(done), rel=1e-6)  # %.6e
    report = (out / "report.md").read_text()
    assert "## Under measurement noise: Monte Carlo over seeds" in report
    assert (out / "figures" / "montecarlo-e-max.png").exists()


def test_tuning_reports_the_best_setting_of_each_grid(study):
    """The gains in table1.csv are the grid point with the lowest mean e_RMSE in tuning.csv
    (ties by e_max), for every method and noise case."""
    out, _ = study
    with open(out / "tuning.csv") as fh:
        tuning = list(csv.DictReader(fh))
    with open(out / "table1.csv") as fh:
        table = {(r["method"], r["noise"]): json.loads(r["gains"]) for r in csv.DictReader(fh)}
    for (method, noise), gains in table.items():
        sel = [t for t in tuning if t["method"] == method and t["noise"] == noise]
        by = {}
        for t in sel:
            by.setdefault(t["setting"], []).append(t)
        assert len(by) >= 5  # at least five settings per method
        def score(ts):
            r = [float(t["e_rmse_m"] or "nan") for t in ts]
            m = [float(t["e_max_m"] or "nan") for t in ts]
            return (np.mean(r) if np.all(np.isfinite(r)) else np.inf,
                    np.mean(m) if np.all(np.isfinite(m)) else np.inf)
        best = min(by, key=lambda k: score(by[k]))
        assert {k: float(by[best][0][k]) for k in gains} == pytest.approx(gains, rel=1e-6)


def test_table1_single_runs_match_their_sweep(study):
    """The noise-free single run of each method (figures, Jacobians) is the reported sweep's
    run: same system, same gains, same numbers."""
    out, runs = study
    for key, o in runs.items():
        if o.group == "table1" and o.labels["noise"] == "free":
            rec = _sweep_metrics(out / "table1" / f"{o.labels['method']}-free")[0]
            assert o.e_rmse == rec["metrics"]["e_rmse"], key


def test_report_sets_the_three_robots_side_by_side(study):
    """One row per single scenario run of the CDR, the CTR and the PCR, in that order, with
    the numbers of runs.csv (the PCR's runs end in probing in this short study: n/a)."""
    out, runs = study
    report = (out / "report.md").read_text()
    section = report.split("## Three robots side by side", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| ") and "---" not in line
            and not line.startswith("| robot")]
    keys = [r.split(" | ")[1] for r in rows]
    assert keys == ["cdr_lissajous", "cdr_point", "ctr_circle", "ctr_point", "pcr_lissajous",
                    "pcr_point"]
    def fmt(v):
        return "n/a" if not math.isfinite(v) else f"{v:.2e}"

    for row, key in zip(rows, keys, strict=True):
        o = runs[key]
        assert row.endswith(f"| {fmt(o.e_rmse)} | {fmt(o.jacobian_error_median)} |"), row
