"""The comparison controllers (OZND, AKF): same interface as the PTCZD block, convergence on a
known linear plant at the designed rate, exact probing kept, a positive-definite AKF covariance,
parameter checks, the estimators compared on a plant with a changing Jacobian, and the FMUs
against the CasADi blocks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from support.closed_loop import (
    A_TRUE,
    B_QUAD,
    H_STEP,
    closed_loop,
    col,
    linear_plant,
    quadratic_plant,
)

from ptczd_cosim.controllers import (
    AkfParams,
    ControllerParams,
    OzndParams,
    SharedParams,
    build_akf,
    build_controller,
    build_oznd,
    design_gains,
    probing_duration,
)
from ptczd_cosim.controllers.gains import REDUCTION
from ptczd_cosim.fmu.build import ensure_fmu

SETTLE = 0.01  # probing hold time, s: the linear plant settles at once
T_CTRL = probing_duration(6, SETTLE)
# Measured decay rate of ||e|| (and ||e(t_c)|| / ||e(0)||) against the design K = ln(1000)/t_c
# (and 1e-3). Point task: e' = -K e exactly up to RK4 with K dt = 7e-4 per sub-step (local error
# (K dt)^5 / 120 ~ 1e-18) and the log-linear fit of a pure exponential: 1e-6 relative leaves
# room for rounding only (1e-12 seen).
RTOL_POINT = 1e-6
# Tracking: the error also carries the sampled-data residual of the reference prediction
# (the floor reached after 3 s, 6e-9 m), against ||e(t_c)|| = 2.4e-5 m: 2.5e-4, so 1e-3.
RTOL_TRACK = 1e-3
# J_A equals A to rounding after exact probing (|r| eps / Delta-phi ~ 1e-12, as in
# tests/test_controller.py) and neither estimator may move it on a linear plant.
JA_ATOL = 1e-10
#: FMU vs CasADi: same operations in the same order; differences are last-bit libm rounding
#: (the bound of tests/test_fmu_export.py)
RTOL_FMU = 1e-12


def _blocks():
    return {
        "oznd": build_oznd(params=OzndParams(probe_settle=SETTLE)),
        "akf": build_akf(params=AkfParams(probe_settle=SETTLE)),
    }


@pytest.fixture(scope="module")
def blocks():
    return _blocks()


def _err(u):
    return np.linalg.norm(u[:, 0:3] - u[:, 6:9], axis=1)


# ---------------------------------------------------------------------------------- gains


@pytest.mark.parametrize("t_conv", [0.5, 1.0, 5.0])
def test_design_gains_follow_the_t_conv_rule(t_conv):
    g = design_gains(t_conv, h=1e-3)
    # e(t) = e(0) exp(-K t) is down to 1e-3 at t_c; the fading weight b^k is 1e-3 after t_c
    for k in (g["oznd"]["gamma_c"], g["oznd"]["gamma_s"], g["akf"]["gain"]):
        assert math.isclose(math.exp(-k * t_conv), REDUCTION, rel_tol=1e-12)
    assert math.isclose(g["akf"]["fading"] ** round(t_conv / 1e-3), REDUCTION, rel_tol=1e-9)
    # PTCZD: nu_s = 1/t_c is the smallest estimator speed the paper allows (Sec. III-D)
    ControllerParams(t_conv=t_conv, nu_s=g["ptczd"]["nu_s"])
    with pytest.raises(ValueError, match="nu_s"):
        ControllerParams(t_conv=t_conv, nu_s=0.999 * g["ptczd"]["nu_s"])


def test_block_defaults_are_the_designed_gains():
    g = design_gains()
    o, a = build_oznd(), build_akf()
    po = dict(zip(o.parameter_names, o.default_parameters(), strict=True))
    pa = dict(zip(a.parameter_names, a.default_parameters(), strict=True))
    assert {k: po[k] for k in g["oznd"]} == g["oznd"]
    assert {k: pa[k] for k in g["akf"]} == g["akf"]
    assert ControllerParams().t_conv == g["ptczd"]["t_conv"]


@pytest.mark.parametrize("cls", [ControllerParams, OzndParams, AkfParams])
@pytest.mark.parametrize("t_conv", [0.5, 2.5])
def test_designed_parameters_carry_the_designed_gains(cls, t_conv):
    par = cls.designed(t_conv, h=2e-3, probe_settle=SETTLE)
    g = design_gains(t_conv, h=2e-3)[cls.design_key]
    assert {k: getattr(par, k) for k in g} == g
    assert (par.t_conv, par.probe_settle) == (t_conv, SETTLE)


def test_designed_needs_a_method():
    with pytest.raises(TypeError, match="SharedParams has no gains"):
        SharedParams.designed(1.0)


@pytest.mark.parametrize("build, cls", [(build_controller, ControllerParams),
                                        (build_oznd, OzndParams), (build_akf, AkfParams)])
def test_one_default_stop_rule_for_every_method(build, cls):
    """Probing, then the (design) convergence time, then 1 s: the same rule for every block."""
    for t_conv in (1.0, 2.5):
        blk = build(params=cls.designed(t_conv, probe_settle=SETTLE))
        assert blk.default_stop == probing_duration(6, SETTLE) + t_conv + 1.0


@pytest.mark.parametrize("kwargs", [{"t_conv": 0.0}, {"h": -1e-3}, {"sigma_r": float("nan")}])
def test_design_gains_rejects_bad_input(kwargs):
    name = next(iter(kwargs))
    with pytest.raises(ValueError, match=rf"{name} = "):
        design_gains(**kwargs)


# ---------------------------------------------------------------------------------- interface


@pytest.mark.parametrize("method", ["oznd", "akf"])
def test_same_interface_as_the_ptczd_controller(blocks, method):
    ours = build_controller(params=ControllerParams(probe_settle=SETTLE))
    blk = blocks[method]
    assert blk.name == f"{method}_controller"
    assert blk.input_names == ours.input_names
    assert blk.output_names == ours.output_names
    assert [v.unit for v in blk.outputs] == [v.unit for v in ours.outputs]
    # PTCZD's own parameters, its guard default (its damped estimator needs no gate: 0) and
    # its excitation at rest (on; the baselines keep their published laws: off)
    own = ("p", "t_conv", "nu_s", "mu_rel", "phi_dot_min", "excite")
    shared = {v.name: v.start for v in ours.parameters if v.name not in own}
    assert "phi_dot_min" in {v.name for v in blk.parameters}
    mine = {v.name: v.start for v in blk.parameters}
    assert mine["excite"] == 0.0
    assert {k: mine[k] for k in shared} == shared
    np.testing.assert_array_equal(blk.feedthrough(), ours.feedthrough())
    assert blk.status_messages[0] == ours.status_messages[0]
    assert blk.status_messages[-4:] == ours.status_messages[-4:]


@pytest.mark.parametrize("method", ["oznd", "akf"])
def test_probing_phase_is_the_ptczd_one(blocks, method):
    """Open-loop probing on the linear plant: commands and J_A(0) equal the PTCZD block's."""
    ours = build_controller(params=ControllerParams(probe_settle=SETTLE))
    outs = []
    for blk in (ours, blocks[method]):
        _, y, _, names = closed_loop(blk, T_CTRL, "point", 0.0, plant=linear_plant)
        outs.append((y, names))
    (y0, names), (y1, _) = outs
    probing = col(names, y0, "phi")
    np.testing.assert_array_equal(col(names, y1, "phi"), probing)
    np.testing.assert_array_equal(col(names, y1, "J_A"), col(names, y0, "J_A"))
    np.testing.assert_array_equal(y1[:, names.index("phase")], 0)


# ---------------------------------------------------------------------------------- linear plant


@pytest.mark.parametrize("task, rtol", [("point", RTOL_POINT), ("tracking", RTOL_TRACK)])
@pytest.mark.parametrize("method", ["oznd", "akf"])
def test_linear_plant_decays_at_the_designed_rate(blocks, method, task, rtol):
    blk = blocks[method]
    gain = design_gains()[method]["gamma_c" if method == "oznd" else "gain"]
    tau, y, u, names = closed_loop(blk, T_CTRL, task, 3.0, plant=linear_plant)
    e = _err(u)
    ctrl = tau >= 0
    e0 = e[ctrl][0]
    assert e0 > 1e-3, "the task must start away from the initial tip position"
    # rate of log ||e|| over [0.1, 1.5] s, where ||e|| >= 2e-5 m
    window = (tau >= 0.1) & (tau <= 1.5)
    rate = -np.polyfit(tau[window], np.log(e[window]), 1)[0]
    print(f"\n{method} {task}: measured decay rate {rate:.10g} 1/s, designed {gain:.10g} 1/s, "
          f"relative difference {rate / gain - 1:.2e}")
    assert rate == pytest.approx(gain, rel=rtol)
    k_tc = int(np.flatnonzero(np.isclose(tau, 1.0))[0])
    assert e[k_tc] / e0 == pytest.approx(REDUCTION, rel=rtol)
    # the estimate stays the probed plant matrix throughout
    JA = col(names, y, "J_A")[ctrl]
    assert np.abs(JA - A_TRUE.ravel()).max() <= JA_ATOL
    # nu_c reports the constant gain in control, 0 while probing
    nu = y[:, names.index("nu_c")]
    np.testing.assert_array_equal(nu[~ctrl], 0)
    np.testing.assert_array_equal(nu[ctrl][1:], gain)


def test_akf_point_task_error_decreases_and_estimate_stays_put(blocks):
    """Long point task: the error decreases monotonically until it reaches the rounding floor,
    then the tiny-Delta-phi guard skips the updates and the estimate does not drift."""
    tau, y, u, names, xs = closed_loop(blocks["akf"], T_CTRL, "point", 6.0, with_state=True)
    e = _err(u)
    ctrl = tau >= 0
    moving = ctrl & (e > 1e-12)
    assert np.all(np.diff(e[moving]) < 0)
    assert e[-1] <= 1e-11
    JA = col(names, y, "J_A")[ctrl]
    assert np.abs(JA - A_TRUE.ravel()).max() <= JA_ATOL
    # the guard engaged: the update counter stops once the commands stop changing
    k_meas = xs[:, list(blocks["akf"].state_names).index("k_meas")]
    assert k_meas[-1] < ctrl.sum() - 1
    assert k_meas[-1] == k_meas[-100]
    _assert_covariance_spd(blocks["akf"], xs[tau > H_STEP / 2])


def test_oznd_sign_bi_power_converges_faster_than_linear():
    lin = build_oznd(params=OzndParams(probe_settle=SETTLE))
    sbp = build_oznd(params=OzndParams(probe_settle=SETTLE, activation="sbp"))
    assert "sbp_r" in sbp.parameter_names and "sbp_r" not in lin.parameter_names
    res = {}
    for name, blk in (("linear", lin), ("sbp", sbp)):
        tau, y, u, names = closed_loop(blk, T_CTRL, "point", 1.0)
        res[name] = (tau, _err(u), col(names, y, "J_A"))
    tau, e_lin, _ = res["linear"]
    _, e_sbp, JA = res["sbp"]
    late = tau >= 0.5
    # for |e_i| < 0.25 m the sign-bi-power activation exceeds the linear one (r = 0.5)
    assert np.all(e_sbp[late] < e_lin[late])
    # the activation is not Lipschitz at 0: it turns a rounding-level eps ~ 1e-17 m/s into
    # gamma_s sqrt(eps) / 2 ~ 1e-8 m/s2 of update, divided by |phi_dot| -> 0; over 1 s the
    # estimate moves (5.6e-6 seen), which must stay below 1e-3 of the largest element of A
    assert np.abs(JA[tau >= 0] - A_TRUE.ravel()).max() <= 1e-3 * np.abs(A_TRUE).max()


# ---------------------------------------------------------------------------------- AKF covariance


def _assert_covariance_spd(blk, xs):
    names = list(blk.state_names)
    N = 18
    iP = names.index("P_cov[1]")
    iQ = names.index("Q_cov[1]")
    for x in xs[:: max(1, len(xs) // 200)]:
        P = x[iP:iP + N * N].reshape(N, N)
        Q = x[iQ:iQ + N * N].reshape(N, N)
        np.testing.assert_array_equal(P, P.T)  # symmetrised after every update
        np.linalg.cholesky(P)  # raises unless positive definite
        w = np.linalg.eigvalsh(0.5 * (Q + Q.T))
        # Q is a convex combination of outer products: PSD up to rounding of its largest entry
        assert w.min() >= -1e-12 * max(w.max(), np.finfo(float).tiny)


@pytest.fixture(scope="module")
def quadratic_runs():
    """Every method tracking on the plant with a changing Jacobian, 8 s of control."""
    ours = build_controller(params=ControllerParams(probe_settle=SETTLE))
    out = {}
    for name, blk in {"ours": ours, **_blocks()}.items():
        out[name] = closed_loop(blk, T_CTRL, "tracking", 8.0, plant=quadratic_plant,
                                with_state=True)
    return out


def test_akf_covariance_stays_symmetric_positive_definite(quadratic_runs):
    tau, _, _, _, xs = quadratic_runs["akf"]
    # from the state after the first control step (which sets P_0) on
    _assert_covariance_spd(build_akf(params=AkfParams(probe_settle=SETTLE)), xs[tau > H_STEP / 2])


def test_estimators_compared_on_a_changing_jacobian(quadratic_runs, record_property):
    """Reports (does not rank by assertion) the estimation error eps = r_a_dot - J_A phi_dot
    (eq. 12), the relative Frobenius error of J_A against the plant's A + B diag(phi) and the
    tracking error after 1.05 t_c; asserts only what every estimator must do: beat the frozen
    J_A(0) along the motion and keep tracking."""
    rows = {}
    for name, (tau, y, u, names, _) in quadratic_runs.items():
        late = tau >= 1.05
        phi, phi_dot = col(names, y, "phi")[late], col(names, y, "phi_dot")[late]
        JA = col(names, y, "J_A")[late].reshape(-1, 3, 6)
        J_true = A_TRUE[None] + B_QUAD[None] * phi[:, None, :]
        JA0 = col(names, y, "J_A")[tau >= 0][0].reshape(3, 6)
        frozen = np.linalg.norm(np.einsum("kij,kj->ki", JA0[None] - J_true, phi_dot), axis=1)
        eps = np.linalg.norm(col(names, y, "epsilon")[late], axis=1)
        fro = np.linalg.norm(JA - J_true, axis=(1, 2)) / np.linalg.norm(J_true, axis=(1, 2))
        e = _err(u)[late]
        rows[name] = (np.median(eps), np.median(fro), np.sqrt(np.mean(e**2)), e.max())
        assert np.all(np.isfinite(y))
        assert np.median(eps) < np.median(frozen), name
        assert e.max() < _err(u)[tau >= 0][0], name
    best = min(rows, key=lambda k: rows[k][0])
    lines = [f"{'method':6s} {'median eps m/s':>15s} {'median |dJ|/|J|':>16s} "
             f"{'e_rmse m':>10s} {'e_max m':>10s}"]
    lines += [f"{k:6s} {v[0]:15.3e} {v[1]:16.3e} {v[2]:10.3e} {v[3]:10.3e}"
              for k, v in rows.items()]
    lines.append(f"smallest epsilon: {best}")
    print("\n" + "\n".join(lines))
    record_property("estimator_comparison", "; ".join(lines))


# ---------------------------------------------------------------------------------- parameters


@pytest.mark.parametrize(
    "cls, kwargs, match",
    [
        (OzndParams, {"gamma_c": 0.0}, r"gamma_c = 0.0; expected a finite gain > 0"),
        (OzndParams, {"gamma_s": -1.0}, r"gamma_s = -1.0"),
        (OzndParams, {"gamma_c": float("inf")}, r"gamma_c = inf"),
        (OzndParams, {"activation": "tanh"}, r"activation = 'tanh'; expected one of"),
        (OzndParams, {"activation": "sbp", "sbp_r": 1.0}, r"sbp_r = 1.0; expected 0 < sbp_r < 1"),
        (OzndParams, {"probe_delta": 0.0}, r"probe_delta = 0.0"),
        (OzndParams, {"n": 0}, r"n = 0"),
        (OzndParams, {"t_conv": 0.0}, r"t_conv = 0.0; expected a finite number > 0 s"),
        (AkfParams, {"gain": 0.0}, r"gain = 0.0; expected a finite gain > 0"),
        (AkfParams, {"fading": 1.0}, r"fading = 1.0; expected 0 < fading < 1"),
        (AkfParams, {"fading": 0.0}, r"fading = 0.0"),
        (AkfParams, {"r_meas": 0.0}, r"r_meas = 0.0; expected a finite variance > 0"),
        (AkfParams, {"q_rel": -1e-6}, r"q_rel = -1e-06; expected a finite number >= 0"),
        (AkfParams, {"probe_settle": -1.0}, r"probe_settle = -1.0"),
        (AkfParams, {"t_conv": float("inf")}, r"t_conv = inf; expected a finite number > 0 s"),
        (AkfParams, {"phi_min": 1.0, "phi_max": 0.0}, r"phi_min = 1.0 exceeds phi_max = 0.0"),
    ],
)
def test_bad_parameters_raise(cls, kwargs, match):
    with pytest.raises(ValueError, match=match):
        cls(**kwargs)


@pytest.mark.parametrize(
    "method, name, value, message",
    [
        ("oznd", "gamma_s", 0.0, "gamma_s must be > 0 1/s"),
        ("akf", "fading", 1.0, "fading must satisfy 0 < fading < 1"),
        ("akf", "probe_settle", 0.0, "probe_settle must be > 0 s"),
    ],
)
def test_tuned_parameters_are_checked_by_status(blocks, method, name, value, message):
    blk = blocks[method]
    p = blk.default_parameters()
    p[blk.parameter_names.index(name)] = value
    code = int(blk.status(0.0, blk.init(p), np.zeros(len(blk.inputs)), p))
    assert blk.status_messages[code - 1] == message


def test_mismatched_dimensions_raise():
    with pytest.raises(ValueError, match="params are for m=3, n=6"):
        build_oznd(m=2, n=3, params=OzndParams())
    blk = build_akf(m=2, n=3, params=AkfParams(m=2, n=3))
    assert "J_A[2,3]" in blk.output_names and "P_cov[36]" in blk.state_names


# ---------------------------------------------------------------------------------- FMUs


@pytest.fixture(scope="session")
def baseline_fmus(fmu_dir):
    return {name: ensure_fmu(name, fmu_dir).path for name in ("oznd_controller", "akf_controller")}


def _casadi_like_fmpy(block, u_rows, h, p):
    """What fmpy's CS loop records, by stepping the CasADi functions: inputs at t_k = k h,
    doStep with fmpy's step size ``(k + 1) h - k h`` (which differs from ``h`` in the last bits),
    outputs at t_{k+1} with u_k still held. The FMU takes a step within 1e-6 of the one it last
    took as given as equal to it (the wrapper's STEP_TOLERANCE), so its integrators see the
    first step's ``h`` throughout: the same rule here."""
    x = np.asarray(block.init(p), dtype=float).ravel()
    ys = [np.asarray(block.output(0.0, x, u_rows[0], p), dtype=float).ravel()]
    h_taken = 0.0
    for k in range(len(u_rows) - 1):
        t_k, t_next = k * h, (k + 1) * h
        if not (h_taken > 0 and abs((t_next - t_k) - h_taken) <= 1e-6 * h_taken):
            h_taken = t_next - t_k
        x = np.asarray(block.update(t_k, h_taken, x, u_rows[k], p), dtype=float).ravel()
        ys.append(np.asarray(block.output(t_next, x, u_rows[k], p), dtype=float).ravel())
    return np.array(ys)


@pytest.mark.parametrize("method", ["oznd", "akf"])
def test_fmu_matches_the_python_block(baseline_fmus, method):
    """Inputs recorded from the closed loop on the quadratic plant (probing, then 0.1 s of
    tracking), replayed into the FMU by fmpy and into the CasADi block."""
    from fmpy import simulate_fmu

    name = f"{method}_controller"
    blk = build_oznd() if method == "oznd" else build_akf()
    start = {"probe_settle": 0.002}
    t_ctrl = probing_duration(6, 0.002)
    params = (OzndParams if method == "oznd" else AkfParams)(probe_settle=0.002)
    closed = build_oznd(params=params) if method == "oznd" else build_akf(params=params)
    _, _, u, _ = closed_loop(closed, t_ctrl, "tracking", 0.1, plant=quadratic_plant)
    n = len(u) - 1
    t = H_STEP * np.arange(n + 1)
    signals = np.zeros(n + 1, dtype=[("time", float)] + [(v, float) for v in blk.input_names])
    signals["time"] = t
    for j, v in enumerate(blk.input_names):
        signals[v] = u[:, j]
    res = simulate_fmu(str(baseline_fmus[name]), stop_time=n * H_STEP, output_interval=H_STEP,
                       input=signals, start_values=start)
    ref = _casadi_like_fmpy(blk, u, H_STEP, blk.parameter_vector(start))
    got = np.column_stack([res[v] for v in blk.output_names])
    np.testing.assert_array_equal(res["time"], t)
    assert np.all(np.isfinite(got))
    phase = got[:, blk.output_names.index("phase")]
    assert phase[0] == 0 and phase[-1] == 1, "the run must cover probing and control"
    scale = np.maximum(np.abs(ref).max(axis=0), np.finfo(float).tiny)
    err = np.abs(got - ref) / scale
    print(f"\n{name}: max relative FMU - CasADi difference {err.max():.2e} over {n} steps")
    assert err.max() <= RTOL_FMU
