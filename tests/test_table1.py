"""Table I's machinery: selection of the best setting, the paired test, the seed sets, and the
paper job's parallel runs against serial ones."""

import itertools
import math

import numpy as np
import pytest

from ptczd_cosim import paper
from ptczd_cosim.study import RunStore
from ptczd_cosim.table1 import (
    MethodSpec,
    Table1Spec,
    load_table1,
    run_table1,
    select_best,
    statistics,
)


def test_selection_takes_the_lowest_mean_e_rmse():
    settings = [{"g": 1.0}, {"g": 2.0}, {"g": 3.0}]
    e_rmse = [[3.0, 3.0], [1.0, 2.0], [2.0, 2.0]]  # means 3, 1.5, 2
    e_max = [[1.0, 1.0], [9.0, 9.0], [1.0, 1.0]]
    assert select_best(settings, e_rmse, e_max) == 1


def test_selection_breaks_ties_by_e_max_and_counts_a_stopped_run_as_infinite():
    settings = [{"g": 1.0}, {"g": 2.0}, {"g": 3.0}]
    e_rmse = [[1.0, math.nan], [2.0, 2.0], [2.0, 2.0]]  # the best mean, but a run stopped
    e_max = [[1.0, 1.0], [5.0, 5.0], [4.0, 4.0]]
    assert select_best(settings, e_rmse, e_max) == 2


def _exact_wilcoxon_p(x, y) -> float:
    """Two-sided p of the signed-rank statistic by enumerating all 2^n sign patterns (no ties,
    no zero differences): independent of scipy's implementation."""
    d = np.asarray(x) - np.asarray(y)
    ranks = np.argsort(np.argsort(np.abs(d))) + 1
    w_plus = ranks[d > 0].sum()
    n = len(d)
    total = n * (n + 1) / 2
    stat = min(w_plus, total - w_plus)
    count = sum(1 for signs in itertools.product((0, 1), repeat=n)
                if min(s := sum(r for r, b in zip(ranks, signs, strict=True) if b),
                       total - s) <= stat)
    return count / 2**n


@pytest.mark.parametrize("shift", [0.0, 0.3, 1.0])
def test_paired_test_against_an_exact_enumeration(shift):
    rng = np.random.default_rng(8)
    ref = rng.lognormal(size=10)
    other = ref * np.exp(shift + 0.5 * rng.normal(size=10))
    st = statistics(other, other * 2, reference=ref)
    assert st["wilcoxon_p"] == pytest.approx(_exact_wilcoxon_p(other, ref), rel=1e-12)


def test_statistics_of_runs_with_a_stopped_one():
    st = statistics([1.0, 2.0, math.nan, 4.0], [2.0, 3.0, math.nan, 5.0])
    assert (st["n_runs"], st["n_failed"]) == (3, 1)
    assert st["e_rmse_m"] == pytest.approx(7 / 3) and st["e_rmse_median_m"] == 2.0
    assert st["e_rmse_iqr_m"] == pytest.approx(1.5)  # numpy's linear percentiles of 1, 2, 4
    assert math.isnan(st["wilcoxon_p"])  # no reference


def test_calibration_and_reported_seeds_must_differ(tmp_path, project_models):
    spec = Table1Spec((MethodSpec("ours", "cdr_lissajous", {"controller.nu_s": (1.0,)}),),
                      calibration=(3, 7), reported=(3, 7))
    with pytest.raises(ValueError, match="overlap"):
        run_table1(tmp_path, project_models, spec=spec)


def test_the_projects_table1_declares_every_method_and_enough_settings(project_models):
    spec = load_table1(project_models / "table1.toml")
    assert {m.name for m in spec.methods} == {"ours", "ours-paper-probe", "oznd", "akf"}
    assert all(len(m.settings()) >= 5 for m in spec.methods)
    assert spec.reported[0] >= 30
    assert "controller.r_meas" in spec.method("akf").grid  # noise-free included


def test_malformed_table1_names_the_file(tmp_path):
    bad = tmp_path / "t.toml"
    bad.write_text("[seeds]\ncalibration = { count = 2, seed = 1 }\n")
    with pytest.raises(ValueError, match="t.toml"):
        load_table1(bad)


def test_parallel_runs_equal_serial_runs(tmp_path, project_models, fmu_dir):
    runs = [r for r in paper.paper_runs(stop_time=2.5, models=project_models)
            if r.key in ("cdr_lissajous", "table1-oznd-noisy-s1")]
    assert len(runs) == 2
    out = {}
    for workers in (0, 2):
        store = RunStore(tmp_path / f"w{workers}" / "runs", id_field="input_hash",
                         npz_field="signals")
        out[workers] = paper._execute_all(runs, project_models, fmu_dir, store, workers, False)
    for a, b in zip(out[0], out[2], strict=True):
        assert (a.key, a.status, a.e_rmse, a.e_max, a.t_conv) == (
            b.key, b.status, b.e_rmse, b.e_max, b.t_conv)
        za = np.load(tmp_path / "w0" / "runs" / a.signals)
        zb = np.load(tmp_path / "w2" / "runs" / b.signals)
        assert all(np.array_equal(za[k], zb[k]) for k in za.files)
