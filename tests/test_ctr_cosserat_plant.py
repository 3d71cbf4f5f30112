"""The compliant CTR's plant block and FMU: its outputs against a separate solve of the model,
its home without a snap, folds reported through the status, the FMU against the block."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from ptczd_cosim.errors import ModelError
from ptczd_cosim.plants import ctr_cosserat as cc
from ptczd_cosim.plants.ctr import CtrParams, build_ctr

warnings.filterwarnings("ignore", category=FutureWarning, module="casadi")

#: the compliant scenarios' start (inside the stable region)
PHI0 = (0.0, -2.0, 2.3, -0.18, -0.17, -0.06)
H = 0.01  #: the compliant scenarios' communication step, s
#: a separate solve (continuation from the untwisted robot, then Newton to 1e-12 1/m) and the
#: block's warm-started Newton reach the same root; the tip differs by the solver tolerance
#: times the conditioning, far below 1e-10 m
SAME_ROOT_TOL = 1e-10


@pytest.fixture(scope="module")
def plant():
    return cc.build_ctr_cosserat()


def _inputs(block, values):
    """The block's default inputs with ``values`` (name -> value) set."""
    return np.array([values.get(name, start)
                     for name, start in zip(block.input_names, block.default_inputs(),
                                            strict=True)])


def _vec(y, names, base, n):
    return np.array([y[names.index(f"{base}[{i + 1}]")] for i in range(n)])


def test_block_outputs_are_a_separate_solve_of_the_model(plant):
    """Motors stepped towards a new command under a tip force: at every step the block's tip
    and Jacobian are those of a fresh solve at the block's actuator positions and force."""
    block, model = plant.block, cc.build_ctr_cosserat_model()
    cmd = np.array(PHI0) + [0.05, -0.04, 0.03, 2e-3, 1e-3, -1e-3]
    force = (0.02, -0.01, 0.01)
    u = _inputs(block, {**{f"phi_cmd[{i + 1}]": v for i, v in enumerate(cmd)},
                        **{f"f_tip[{i + 1}]": f for i, f in enumerate(force)}})
    _, ys, _ = block.simulate(np.tile(u, (4, 1)), H, 4, {f"phi0[{i + 1}]": v
                                                          for i, v in enumerate(PHI0)})
    names = block.output_names
    for k, y in enumerate(ys):
        phi = _vec(y, names, "phi", 6)
        f = np.zeros(3) if k == 0 else np.asarray(force)  # the force acts from the first step
        sol = model.solution(phi, f)
        assert np.linalg.norm(_vec(y, names, "r_a", 3) - sol.r_tip) < SAME_ROOT_TOL
        jac = np.array([[y[names.index(f"J[{i + 1},{j + 1}]")] for j in range(6)]
                        for i in range(3)])
        assert np.max(np.abs(jac - sol.jacobian)) < 1e-8  # same root, same linearisation
        assert y[names.index("rcond")] == pytest.approx(sol.rcond, rel=1e-6)
        assert y[names.index("residual")] < cc.RESIDUAL_TOL
        phi_dot = _vec(y, names, "phi_dot", 6)
        assert np.allclose(_vec(y, names, "r_a_dot", 3), jac @ phi_dot, rtol=1e-12, atol=1e-15)
    assert np.max(np.abs(_vec(ys[-1], names, "phi", 6) - PHI0)) > 1e-4  # the motors moved


def test_home_is_the_untwisted_branch_without_a_snap(plant):
    """At the home configuration (tubes aligned) the continued branch is the untwisted robot,
    whose tip is the rigid model's (no torsion when the tubes bend in one plane), found
    without a fold or a jump (status 0)."""
    block = plant.block
    home = plant.phi_home
    assert home[:3] == (0.0, 0.0, 0.0)
    _, ys, _ = block.simulate(None, H, 2)  # raises with the status message on a snap
    names = block.output_names
    # RK4 with 16 steps per section against the rigid model's exact arcs, ~1e-7 m
    assert np.linalg.norm(_vec(ys[-1], names, "r_a", 3) - build_ctr().tip(home)) < 1e-6
    assert ys[-1][names.index("rcond")] > cc.FOLD_RCOND


def test_a_fold_is_reported_not_passed_off(plant):
    """Two tubes precurved over 1.2 times their closed-form fold length, tube 2 turned once
    around: the branch folds on the way and the block's status names it (the branch lost,
    a jump or a fold ahead), where 0.9 times that length turns smoothly."""
    from ptczd_cosim.plants.ctr_stability import two_tube_critical_length

    d = CtrParams()
    k = [d.youngs_moduli[i] * d.second_moments[i] for i in range(2)]
    gj = [v / 1.3 for v in k]
    # the fold length with the transmissions of this set (solved once by bisection)
    lo, hi = 1e-4, 0.1
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if mid < two_tube_critical_length(k[0], k[1], d.precurvatures[0], d.precurvatures[1],
                                          gj[0], gj[1], 0.5 - mid, 0.4 - mid):
            lo = mid
        else:
            hi = mid
    critical = lo

    def run(factor):
        length = factor * critical
        tubes = CtrParams(lengths=(0.5, 0.4), curved_lengths=(0.3, 0.3),
                          youngs_moduli=d.youngs_moduli[:2], second_moments=d.second_moments[:2],
                          precurvatures=d.precurvatures[:2],
                          phi_home=(0.0, 0.0, length - 0.5, length - 0.4), n_substeps=100)
        block = cc.build_ctr_cosserat(cc.CtrCosseratParams(tubes=tubes)).block
        steps = 170
        u = np.tile(block.default_inputs(), (steps, 1))
        # tube 2's command turned once around over 1.5 s; the motor loop follows it
        u[:, block.input_names.index("phi_cmd[2]")] = np.minimum(
            2 * math.pi, 2 * math.pi * H * np.arange(steps) / 1.5)
        return block, block.simulate(u, H, steps)[1]

    block, ys = run(0.9)  # no error: the branch holds over the whole turn
    turned = ys[-1][block.output_names.index("phi[2]")]
    assert turned > 2 * math.pi - 0.05, turned
    with pytest.raises(ModelError, match="snapped|near a fold|did not converge"):
        run(1.2)


# ---------------------------------------------------------------------- the FMU
#: FMU vs CasADi block: the same generated operations; Newton amplifies last-bit differences of
#: libm calls by the conditioning of the shooting, hence 1e-9 relative (as for the Cosserat CDR)
RTOL_FMU = 1e-9
N_FMU = 5


@pytest.fixture(scope="module")
def ctr_cosserat_fmu(fmu_dir):
    from ptczd_cosim.fmu.build import ensure_fmu

    return ensure_fmu("ctr_cosserat_plant", fmu_dir).path


def _fmu_run(path, block):
    """The FMU stepped in fmpy through a command step and a tip force from t = 2 h on, and
    the block stepped in Python through the same inputs: (FMU outputs, block outputs)."""
    from fmpy import simulate_fmu

    t = H * np.arange(N_FMU + 1)
    cmd = np.array(PHI0) + [0.05, -0.04, 0.03, 2e-3, 1e-3, -1e-3]
    u = np.tile(_inputs(block, {f"phi_cmd[{i + 1}]": v for i, v in enumerate(cmd)}),
                (N_FMU + 1, 1))
    u[2:, block.input_names.index("f_tip[2]")] = 0.02
    signals = np.zeros(N_FMU + 1, dtype=[("time", float)] + [(v, float) for v in
                                                             block.input_names])
    signals["time"] = t
    for j, v in enumerate(block.input_names):
        signals[v] = u[:, j]
    start = {f"phi0[{i + 1}]": v for i, v in enumerate(PHI0)}
    res = simulate_fmu(str(path), stop_time=N_FMU * H, output_interval=H, input=signals,
                       start_values=start)
    got = np.column_stack([res[v] for v in block.output_names])
    p = block.parameter_vector(start)
    x = np.asarray(block.init(p), dtype=float).ravel()
    ref = [np.asarray(block.output(0.0, x, u[0], p), dtype=float).ravel()]
    for k in range(N_FMU):
        x = np.asarray(block.update(t[k], H, x, u[k], p), dtype=float).ravel()
        ref.append(np.asarray(block.output(t[k + 1], x, u[k], p), dtype=float).ravel())
    return got, np.array(ref)


def _scaled_error(got, ref):
    scale = np.maximum(np.abs(ref).max(axis=0), 1e-300)
    return float(np.max(np.abs(got - ref) / scale))


def test_fmu_runs_in_fmpy_like_the_casadi_block(ctr_cosserat_fmu, plant):
    block = plant.block
    got, ref = _fmu_run(ctr_cosserat_fmu, block)
    assert np.all(np.isfinite(got))
    assert _scaled_error(got, ref) < RTOL_FMU
    assert np.all(got[:, block.output_names.index("residual")] < cc.RESIDUAL_TOL)


@pytest.mark.slow
def test_fmi3_fmu_runs_like_the_casadi_block(fmu_dir, plant):
    """The FMI 3.0 Co-Simulation FMU of the same sources (its own compile, ~25 s)."""
    from ptczd_cosim.fmu.build import ensure_fmu

    path = ensure_fmu("ctr_cosserat_plant", fmu_dir, fmi_version="3.0").path
    got, ref = _fmu_run(path, plant.block)
    assert _scaled_error(got, ref) < RTOL_FMU


# ---------------------------------------------------------------------- the scenarios
@pytest.fixture(scope="module")
def compliant_models(fmu_dir):
    """The compliant scenarios' SSD/SSV files next to :func:`fmu_dir` with only the FMUs they
    use built (not the whole of ``models/``)."""
    import shutil
    from pathlib import Path

    from ptczd_cosim.fmu.build import ensure_fmu
    from ptczd_cosim.scenarios import COMPLIANT_SCENARIOS
    from ptczd_cosim.ssp import read_ssd

    repo = Path(__file__).resolve().parents[1] / "models"
    folder = fmu_dir.parent / "models_ctr_cosserat"
    folder.mkdir(exist_ok=True)
    for name in COMPLIANT_SCENARIOS:
        for suffix in (".ssd", ".ssv"):
            shutil.copy(repo / f"{name}{suffix}", folder)
        for comp in read_ssd(folder / f"{name}.ssd").components:
            ensure_fmu(Path(comp.source).stem, fmu_dir)
    return folder


@pytest.mark.parametrize("name", [
    "ctr_cosserat_point",
    pytest.param("ctr_cosserat_circle", marks=pytest.mark.slow),
    pytest.param("ctr_cosserat_load", marks=pytest.mark.slow),
])
def test_closed_loop_converges_by_t_conv_without_a_snap(compliant_models, name):
    """The whole task with the estimator on: it completes (a snap would stop it with the
    plant's status message) and the error stays below 1e-3 e(0) from before t_c on."""
    from ptczd_cosim import metrics
    from ptczd_cosim.master import simulate
    from ptczd_cosim.ssp import ScenarioInfo

    ssd = compliant_models / f"{name}.ssd"
    info = ScenarioInfo.from_ssd(ssd)
    res = simulate(ssd)
    assert res.completed, res.reason
    tau = res.time - info.t_control
    rd = np.stack([res[f"reference.r_d[{i}]"] for i in (1, 2, 3)], axis=1)
    ra = np.stack([res[f"plant.r_a[{i}]"] for i in (1, 2, 3)], axis=1)
    m = metrics.tracking_metrics(tau, rd, ra, info.t_conv)
    assert m.e0 > 0.01
    assert m.t_conv <= info.t_conv, m
    assert np.all(res["plant.rcond"] > cc.FOLD_RCOND)


@pytest.mark.parametrize("name", [
    "ctr_cosserat_load",
    pytest.param("ctr_cosserat_point", marks=pytest.mark.slow),
    pytest.param("ctr_cosserat_circle", marks=pytest.mark.slow),
])
def test_paths_and_targets_lie_in_the_stable_region(name):
    from ptczd_cosim import scenarios

    check = scenarios.check_path(scenarios.scenario(name))
    assert check.holds, check.detail
    assert "no fold" in check.detail
