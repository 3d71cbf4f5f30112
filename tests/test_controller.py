"""The PTCZD controller block in closed loop with a known linear plant."""

import subprocess
import sys

import numpy as np
import pytest
from support.closed_loop import (
    A_TRUE,
    B_QUAD,
    H_STEP,
    R0,
    closed_loop,
    linear_plant,
    quadratic_plant,
)
from support.closed_loop import col as _col

from ptczd_cosim.controllers import ControllerParams, build_controller, probing_duration
from ptczd_cosim.controllers.ptczd import STATUS_MESSAGES
from ptczd_cosim.errors import ModelError

SETTLE = 0.01  # probing hold time, s: the linear plant settles at once
# After 1.05 t_c the continuous-time error is exactly 0; what remains is the sampled-data
# residual of the reference prediction, O(h^3 |r_d'''|), and the RK4 residual near e = 0,
# both far below 1e-8 m (10 nm, four decades below the 0.1 mm position noise of the noisy
# studies, ``scenarios.noise_parameters``).
E_AFTER = 1e-8
# epsilon = r_a_dot - J_A phi_dot relative to |r_a_dot|: J_A(0) is exact to rounding
# (|r| eps / Delta-phi ~ 1e-12) and the estimator must keep it so.
EPS_REL = 1e-8
# ... plus the rounding floor of the product J_A phi_dot (|A| |phi_dot| eps, below 1e-14 m/s here)
EPS_ABS = 1e-14

_linear_plant = linear_plant
_quadratic_plant = quadratic_plant


def _closed_loop(params: ControllerParams, task: str, t_end: float, plant=_linear_plant):
    """The PTCZD block in the shared closed-loop harness (tests/support/closed_loop.py)."""
    t_ctrl = params.t_probe + probing_duration(params.n, params.probe_settle)
    return closed_loop(build_controller(params=params), t_ctrl, task, t_end, plant)


@pytest.mark.parametrize("task", ["tracking", "point"])
@pytest.mark.parametrize("t_conv", [0.5, 1.0, 5.0])
def test_closed_loop_linear_plant_converges_by_t_conv(t_conv, task):
    # excite = 0: the IK and estimator laws alone (the excitation at rest moves the tip by
    # design, tests/test_estimator.py)
    params = ControllerParams(t_conv=t_conv, nu_s=1 / t_conv, probe_settle=SETTLE,
                              phi0=0.0, probe_delta=1e-4, excite=0.0)
    tau, y, u, names = _closed_loop(params, task, t_end=1.2 * t_conv + 1.0)
    e = np.linalg.norm(u[:, 0:3] - u[:, 6:9], axis=1)
    ctrl = tau >= 0
    assert e[ctrl][0] > 1e-3, "the task must start away from the initial tip position"
    after = tau >= 1.05 * t_conv
    assert e[after].max() <= E_AFTER
    # J_A phi_dot matches r_dot (the estimator error of eq. 12)
    eps = np.linalg.norm(_col(names, y, "epsilon"), axis=1)
    r_dot = np.linalg.norm(u[:, 9:12], axis=1)
    assert np.all(eps[ctrl] <= EPS_REL * r_dot[ctrl] + EPS_ABS)
    # the probed J_A(0) is the plant's matrix
    JA = _col(names, y, "J_A")[ctrl][0].reshape(3, 6)
    np.testing.assert_allclose(JA, A_TRUE, rtol=0, atol=1e-10)
    # before t_c the error has not yet been zero: convergence is not trivially instantaneous
    assert e[ctrl & (tau < 0.5 * t_conv)].min() > E_AFTER


def test_rest_after_convergence_stays_finite_and_bounded():
    params = ControllerParams(t_conv=1.0, nu_s=1.0, probe_settle=SETTLE, excite=0.0)
    tau, y, u, names = _closed_loop(params, "point", t_end=31.0)
    assert np.all(np.isfinite(y))
    rest = tau >= 1.0
    e = np.linalg.norm(u[:, 0:3] - u[:, 6:9], axis=1)
    assert e[rest].max() <= E_AFTER
    JA = _col(names, y, "J_A")[rest]
    # the phi_dot_min guard keeps the estimate from drifting as phi_dot -> 0 (3e-10 seen with
    # the default; 4e-8 with the guard at 1e-12): 1e-8 is well below the plant's |A| ~ 0.05
    assert np.abs(JA - A_TRUE.ravel()).max() <= 1e-8
    phi = _col(names, y, "phi")[rest]
    assert np.ptp(phi, axis=0).max() <= 1e-6  # at rest: the command does not drift


def test_phase_and_probing_schedule():
    params = ControllerParams(probe_settle=SETTLE, t_probe=0.02)
    blk = build_controller(params=params)
    n_steps = int(round((0.02 + probing_duration(6, SETTLE) + 0.01) / H_STEP))
    u = np.tile(np.r_[np.zeros(6), R0, np.zeros(6 + 18)], (n_steps, 1))
    t, y, _ = blk.simulate(u, H_STEP, n_steps)
    phase = y[:, blk.output_names.index("phase")]
    t_ctrl = 0.02 + 13 * SETTLE
    assert np.all(phase[t < t_ctrl - 1e-12] == 0)
    assert np.all(phase[t > t_ctrl + H_STEP * 1.5] == 1)
    phi = y[:, :6]
    # probe i is held during segment 2i-1, from t_probe + (2i-1) T on (its first step after the
    # block has seen that time)
    for i in range(6):
        seg_mid = 0.02 + (2 * i + 1.5) * SETTLE
        k = int(round(seg_mid / H_STEP))
        expect = np.zeros(6)
        expect[i] = 1e-4
        np.testing.assert_array_equal(phi[k], expect)


def test_only_error_outputs_are_direct_feedthrough():
    blk = build_controller()
    ft = blk.feedthrough()
    names = blk.output_names
    direct = {names[i] for i in np.flatnonzero(ft.any(axis=1))}
    assert direct == {f"e[{i}]" for i in (1, 2, 3)} | {f"epsilon[{i}]" for i in (1, 2, 3)}


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"p": 0.5}, r"p = 0.5; expected 0.5 < p < 1"),
        ({"p": 1.0}, r"p = 1.0"),
        ({"t_conv": 0.0}, r"t_conv = 0.0; expected a finite number > 0 s"),
        ({"t_conv": 2.0, "nu_s": 0.4}, r"nu_s = 0.4; expected nu_s >= 1/t_conv = 0.5"),
        ({"probe_delta": [1e-4, 0, 1e-4, 1e-4, 1e-4, 1e-4]}, r"probe_delta"),
        ({"probe_settle": -1.0}, r"probe_settle = -1.0"),
        ({"phi_min": 1.0, "phi_max": 0.0}, r"phi_min = 1.0 exceeds phi_max = 0.0"),
        ({"phi_dot_max": 0.0}, r"phi_dot_max = 0.0"),
        ({"damping_max": -1.0}, r"damping_max = -1.0"),
        ({"phi0": [0.0, float("nan"), 0, 0, 0, 0]}, r"phi0"),
        ({"n": 0}, r"n = 0"),
        ({"excite": 1.0}, r"excite = 1.0; expected 0 <= excite < 1"),
        ({"excite": -1e-4}, r"excite = -0.0001"),
        ({"excite_freq": 0.0}, r"excite_freq = 0.0; expected a finite frequency > 0 Hz"),
    ],
)
def test_bad_parameters_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ControllerParams(**kwargs)


def test_bad_inputs_and_tuned_parameters_are_reported_by_status():
    blk = build_controller()
    with pytest.raises(ModelError, match="an input is NaN or Inf"):
        u = np.zeros((2, len(blk.inputs)))
        u[1, 4] = np.nan
        blk.simulate(u, H_STEP, 2)
    p = blk.parameter_vector()
    x0 = blk.init(p)
    p_bad = blk.parameter_vector({"t_conv": 2.0, "nu_s": 0.1})  # in range, but nu_s < 1/t_c
    assert int(blk.status(0, x0, np.zeros(len(blk.inputs)), p_bad)) == STATUS_MESSAGES.index(
        "nu_s must be >= 1/t_conv (Sec. III-D)") + 1
    with pytest.raises(ValueError, match="no parameter 'gain'"):
        blk.parameter_vector({"gain": 1.0})


def test_dimensions_are_build_options():
    blk = build_controller(m=2, n=3, params=ControllerParams(m=2, n=3))
    assert len(blk.inputs) == 5 * 2 + 3 * 3  # five task-space signals, three actuator ones
    assert "J_A[2,3]" in blk.output_names
    with pytest.raises(ValueError, match="params are for m=3, n=6"):
        build_controller(m=2, n=3, params=ControllerParams())


def test_estimator_follows_a_changing_jacobian():
    params = ControllerParams(t_conv=1.0, nu_s=1.0, probe_settle=SETTLE)
    tau, y, u, names = _closed_loop(params, "tracking", t_end=6.0, plant=_quadratic_plant)
    late = tau >= 1.05
    phi, phi_dot = _col(names, y, "phi")[late], _col(names, y, "phi_dot")[late]
    JA0 = _col(names, y, "J_A")[tau >= 0][0].reshape(3, 6)
    frozen = np.array([np.linalg.norm((JA0 - (A_TRUE + B_QUAD * f)) @ v)
                       for f, v in zip(phi, phi_dot, strict=True)])
    estimated = np.linalg.norm(_col(names, y, "epsilon")[late], axis=1)
    # along the motion the estimate must be at least 10x better than the probed J_A(0)
    assert np.median(estimated) <= 0.1 * np.median(frozen)
    # and the tracking error stays small although the model changed (1.8e-8 m seen)
    e = np.linalg.norm(u[:, 0:3] - u[:, 6:9], axis=1)
    assert e[late].max() <= 1e-6


def test_controllers_import_neither_fmpy_nor_matplotlib():
    """The controllers are symbolic core: loading all three methods pulls in no FMU or plotting
    library (a fresh interpreter, so that other tests' imports do not count)."""
    code = ("import sys\n"
            "from ptczd_cosim.controllers import build_akf, build_controller, build_oznd\n"
            "print(sorted(m for m in ('fmpy', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
