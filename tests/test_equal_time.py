"""The equal-speed comparison and the predefined-time test (:mod:`ptczd_cosim.equal_time`): the
bisection against the linear ZND's closed form, the convergence time to an absolute band, the
sweeps' explicit cases, the start-error targets inside the workspace, and a short study's
tables."""

import csv
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from ptczd_cosim import equal_time, metrics, scenarios
from ptczd_cosim.equal_time_report import report_lines
from ptczd_cosim.errors import ModelError
from ptczd_cosim.sweep import SweepSpec

REPO = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------------------ bisection
#: step of the test plant, s
H = 1e-4


def linear_znd_t_conv(gammas, horizon: float) -> list[float]:
    """Measured t_conv (to 1e-3 e(0)) of the linear ZND e' = -gamma e (the OZND's zeroing
    dynamics with the linear activation), integrated by explicit Euler with step H."""
    k = np.arange(int(round(horizon / H)) + 1)
    return [metrics.convergence_time(k * H, 0.03 * (1 - g * H) ** k) for g in gammas]


@pytest.mark.parametrize("probes", [1, 2, 3])
@pytest.mark.parametrize("target", [0.35, 0.7, 2.0])
def test_bisection_finds_the_linear_znd_gain_of_the_closed_form(target, probes):
    runs = []

    def measure(gammas):
        runs.append(len(gammas))
        return linear_znd_t_conv(gammas, 3 * target)

    gamma, t, tried = equal_time.match_gain(measure, target, 0.5, 200.0, probes=probes)
    closed = math.log(1 / metrics.CONVERGED_REL) / target  # t = ln(1/band) / gamma
    # the search stops within MATCH_AIM of the target in t, hence in gamma (t ~ 1/gamma); the
    # test plant's Euler step adds gamma H / 2 <= 1e-3 relative and the sampling H / t <= 3e-4
    assert abs(t / target - 1) <= equal_time.MATCH_AIM
    assert abs(gamma / closed - 1) <= equal_time.MATCH_AIM + 1.5e-3
    assert len(tried) == sum(runs) and all(n == probes for n in runs)
    # bisection shrinks the log-bracket (ratio 400) by probes + 1 per round; 1 % needs
    # log(400 / 1.01..) / log(probes + 1) rounds or fewer
    assert len(runs) <= math.ceil(math.log(math.log(400) / math.log(1.01))
                                  / math.log(probes + 1)) + 1


def test_bisection_reports_a_target_outside_its_bracket():
    with pytest.raises(ModelError, match="expected within 2% of 10 s"):
        equal_time.match_gain(lambda g: linear_znd_t_conv(g, 3.0), 10.0, 5.0, 50.0, rounds=4)
    with pytest.raises(ValueError, match="bracket"):
        equal_time.match_gain(lambda g: g, 1.0, 5.0, 1.0)
    with pytest.raises(ModelError, match="the run stopped"):
        equal_time.match_gain(lambda g: [math.nan for _ in g], 1.0, 1.0, 10.0)
    # inf (not converged within the run) is slower than the target: the search moves up
    gamma, _, _ = equal_time.match_gain(lambda g: linear_znd_t_conv(g, 0.5), 0.3, 0.1, 100.0)
    assert gamma == pytest.approx(math.log(1000) / 0.3, rel=0.012)


def test_convergence_time_to_an_absolute_band_against_the_exponential():
    gamma, e0 = 8.0, 0.02
    tau = np.arange(0, 3.0, 1e-4)
    e = e0 * np.exp(-gamma * tau)
    for band in (1e-5, 1e-4):
        # the first sample at or below the band: within one sample of ln(e0 / band) / gamma
        assert metrics.convergence_time(tau, e, band=band) == pytest.approx(
            math.log(e0 / band) / gamma, abs=1e-4)
    m = metrics.tracking_metrics(tau, e[:, None], np.zeros((tau.size, 1)), 1.0)
    assert m.t_conv_abs == pytest.approx(math.log(e0 / metrics.CONVERGED_ABS) / gamma, abs=1e-4)
    with pytest.raises(ValueError, match="band = -1"):
        metrics.convergence_time(tau, e, band=-1.0)


# ------------------------------------------------------------------------------ sweep cases
def test_sweep_cases_vary_together_and_combine_with_the_grid():
    cases = ({"reference.center[1]": 1.0, "reference.center[2]": 2.0},
             {"reference.center[1]": 3.0, "reference.center[2]": 4.0})
    spec = SweepSpec("cdr_point", grid={"controller.nu_s": (1.0, 2.0)}, cases=cases,
                     t_conv=1.5)
    assert spec.points() == [{**c, "controller.nu_s": g} for c in cases for g in (1.0, 2.0)]
    assert spec.swept == ("reference.center[1]", "reference.center[2]", "controller.nu_s")
    assert spec.t_conv == 1.5 and spec.to_dict()["cases"] == [dict(c) for c in cases]
    with pytest.raises(ValueError, match="expected the same non-empty names"):
        SweepSpec("cdr_point", cases=({"a.b": 1.0}, {"a.c": 1.0}))
    with pytest.raises(ValueError, match="given in cases and in grid"):
        SweepSpec("cdr_point", grid={"a.b": (1.0,)}, cases=({"a.b": 1.0},))
    with pytest.raises(ValueError, match="start of the steady state"):
        SweepSpec("cdr_point", t_conv=math.inf)


# ------------------------------------------------------------------------------ start errors
@pytest.mark.parametrize("robot", ["cdr", "ctr"])
def test_start_error_targets_lie_at_their_distances_inside_the_workspace(robot):
    from scipy.optimize import least_squares

    from ptczd_cosim.plants import registry

    distances = (equal_time.START_ERRORS[0], 3e-3, equal_time.START_ERRORS[-1])
    targets = scenarios.start_error_targets(robot, distances, seed=equal_time.START_ERROR_SEEDS[
        robot])
    model = registry.build_robot(robot)
    phi0 = np.array({"cdr": scenarios.CDR_PHI0, "ctr": scenarios.CTR_PHI0}[robot])
    r0 = np.asarray(model.tip(phi0), float).ravel()
    lo, hi = np.array(model.actuator_lower), np.array(model.actuator_upper)
    for d, target in zip(distances, targets, strict=True):
        assert np.linalg.norm(np.asarray(target) - r0) == pytest.approx(d, rel=1e-12)
        # independent of check_path's Newton steps: a bounded least-squares IK from the start
        # finds actuator positions inside the limits that reach the target to 1e-9 m
        sol = least_squares(lambda phi, target=target: np.asarray(model.kinematics(phi),
                                                                  float).ravel()
                            - np.asarray(target), phi0, bounds=(lo, hi), xtol=1e-15,
                            ftol=1e-15, gtol=1e-15)
        assert np.linalg.norm(sol.fun) <= 1e-9
        assert np.all(sol.x >= lo) and np.all(sol.x <= hi)
        if model.constraint is not None:
            assert np.all(np.asarray(model.constraint(sol.x), float) >= -1e-9)


def test_start_error_targets_report_a_distance_outside_the_workspace():
    with pytest.raises(ModelError, match="no reachable target 2 m"):
        scenarios.start_error_targets("ctr", (2.0,), max_draws=5)
    with pytest.raises(ValueError, match="expected finite distances > 0 m"):
        scenarios.start_error_targets("ctr", (0.0,))


def test_the_study_spans_what_the_issue_asks():
    for m in equal_time.METHODS:
        v = equal_time.FRONT_VALUES[m]
        assert len(v) >= 6 and max(v) / min(v) >= 10 - 1e-9
    d = equal_time.START_ERRORS
    assert len(d) >= 20 and max(d) / min(d) >= 100


# ------------------------------------------------------------------------------ a short study
@pytest.fixture(scope="module")
def short_study(tmp_path_factory, fmu_dir):
    """Table I with one setting per method and 2 seeds, then the equal-time study with 2
    values per front and 2 start errors, 2 s of task time, in this process."""
    from ptczd_cosim.fmu.build import ensure_fmu
    from ptczd_cosim.ssp import read_ssd
    from ptczd_cosim.table1 import MethodSpec, Table1Spec, load_table1, run_table1

    models = fmu_dir.parent / "models-equal-time"
    shutil.copytree(REPO / "models", models)
    systems = ["cdr_lissajous", "cdr_lissajous_oznd", "cdr_lissajous_akf", "cdr_point",
               "ctr_point", *(f"{r}_point_{m}" for r in ("cdr", "ctr") for m in ("oznd", "akf"))]
    for name in sorted({Path(c.source).stem for s in systems
                        for c in read_ssd(models / f"{s}.ssd").components}):
        ensure_fmu(name, fmu_dir)
    full = load_table1(models / "table1.toml")
    one = {"ours": {"controller.nu_s": (10.0,)},
           "oznd": {"controller.gamma_c": (20.0,), "controller.gamma_s": (100.0,)},
           "akf": {"controller.r_meas": (1e-12, 2e-8), "controller.q_rel": (1e-4,),
                   "controller.fading": (0.999,)}}
    spec = Table1Spec(tuple(MethodSpec(m, full.method(m).system, g, full.method(m).fixed)
                            for m, g in one.items()), (1, 1101), (2, 2202))
    stop = 1.3 + 2.0
    out = tmp_path_factory.mktemp("equal-time")
    table1 = run_table1(out, models, fmu_dir, spec, stop_time=stop, workers=0)
    fronts = {"ours": (0.5, 2.0), "oznd": (4.0, 30.0), "akf": (4.0, 30.0)}
    res = equal_time.run_equal_time(out, models, fmu_dir, spec, table1, front_values=fronts,
                                    start_errors=(1e-3, 1e-2), stop_time=stop, workers=0)
    return out, res, table1


def _read(path):
    with open(path, newline="") as fh:
        return list(csv.reader(fh))


def test_short_study_writes_the_tables_of_the_issue(short_study):
    out, res, table1 = short_study
    pareto = _read(out / "pareto.csv")
    assert tuple(pareto[0]) == equal_time.PARETO_COLUMNS
    assert [(r[0], float(r[2])) for r in pareto[1:]] == [
        (p.method, p.value) for p in res.front]
    assert all(int(r[4]) == 2 for r in pareto[1:])
    table = _read(out / "table1_equal_time.csv")
    assert tuple(table[0]) == equal_time.EQUAL_TIME_COLUMNS
    assert [r[0] for r in table[1:]] == list(equal_time.METHODS)
    t_ours = float(table[1][2])
    for row in table[2:]:
        assert abs(float(row[2]) / t_ours - 1) <= equal_time.MATCH_TOL
        gains = json.loads(row[1])
        assert gains["free"][equal_time.IK_GAIN[row[0]]] == gains["noisy"][
            equal_time.IK_GAIN[row[0]]] > 0
        assert 0 < float(row[7]) <= 1
    # ours' row is Table I's own noisy row (the same runs)
    t1 = next(r for r in table1.rows if r["method"] == "ours" and r["noise"] == "noisy")
    assert float(table[1][4]) == pytest.approx(t1["e_rmse_m"], rel=1e-6)
    pre = _read(out / "predefined_time.csv")
    assert tuple(pre[0]) == equal_time.PREDEFINED_COLUMNS
    assert len(pre) - 1 == 2 * len(equal_time.METHODS) * 2
    for r in pre[1:]:
        # e(0) is measured after probing: within 10 % of the target distance
        assert float(r[2]) == pytest.approx(1e-3 if float(r[2]) < 5e-3 else 1e-2, rel=0.1)
        assert float(r[4]) <= 2.0 and float(r[5]) <= 2.0
    assert (out / "figures" / "equal-time-front.png").exists()
    assert (out / "figures" / "predefined-time.png").exists()


def test_short_study_report_quotes_its_numbers(short_study):
    out, res, table1 = short_study
    text = "\n".join(report_lines(res, table1))
    assert "one order of magnitude smaller" in text and "in predefined time t_c" in text
    ours, oznd = res.table[0], res.table[1]
    ratio = oznd.stats["e_rmse_m"] / ours.stats["e_rmse_m"]
    assert f"oznd {ratio:.2g} times ours" in text
    assert f"{ours.t_conv:.3f}" in text
