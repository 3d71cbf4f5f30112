"""Tests of the Cosserat-rod tendon robot against closed forms, the PCC model and finite
differences."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from ptczd_cosim.errors import ModelError
from ptczd_cosim.plants import cdr_cosserat as cc
from ptczd_cosim.plants.cdr import CdrParams, build_cdr
from ptczd_cosim.plants.routing import TendonRouting
from ptczd_cosim.scenarios import COSSERAT_PHI0

PRM = cc.CdrCosseratParams()
NO_LOAD = np.zeros(len(cc.LOAD_NAMES))

#: No load, no gravity: the Cosserat strains are constant on each segment, so the only
#: difference from the PCC arcs is the RK4 error of the fixed-step integration along s. It
#: falls at fourth order (measured at [4,0,0,0,2,0] N: 8.4e-8 m with 8 steps per sub-interval,
#: 5.3e-9 with 16, 3.4e-10 with 32); the bounds below hold with a factor ~2.5 or more.
PCC_TOL = {8: 2e-7, 16: 2e-8, 32: 1e-9}
#: Two paths to the same discrete solution (tip force vs point force at the tip, tensions from
#: the displacement mode fed back): they agree to the solver's residual, ~1e-12 m.
SAME_SOLUTION_TOL = 1e-9
#: Central differences with step 1e-3 N (1e-6 m): truncation ~ step^2 |r'''| ~ 1e-8 relative,
#: solver noise ~ residual / step ~ 1e-12 relative (measured 2.9e-8 for tensions, 1.1e-9 for
#: displacements); 1e-6 bounds both with a factor of ~30.
FD_REL_TOL = 1e-6
#: The second derivative along a direction against central differences of the IFT Jacobian
#: (step 1e-3 N): truncation ~ step^2 |r''''| ~ 1e-7 relative (measured 1.4e-8); 1e-5 bounds it.
CURVATURE_REL_TOL = 1e-5
#: Cantilever closed forms hold for small deflections: with delta / L ~ 5e-4 the geometric
#: non-linearity is ~ (delta / L)^2 ~ 3e-7 relative, shear adds F L / (G A) / delta ~ 3e-6,
#: RK4 on the fixed grid ~ 1e-9; 1e-4 relative covers them.
CANTILEVER_REL_TOL = 1e-4
#: Doubling a 1 mN load on the bent robot doubles the deflection to within the quadratic term
#: of the load-deflection curve (about 0.7 % for an axial load at 4 N, 10x less than at 10 mN,
#: where the softening of the compressed, bent rod reaches 7 %); "roughly" is checked at 5 %.
DOUBLING_REL_TOL = 0.05


def _tendon_lengths(tau, loads=NO_LOAD, prm=PRM):
    model = cc.build_cosserat(prm)
    r, _, w0, res = model.tension_solution(tau, loads)
    out = model.shoot(w0, tau, loads)
    straight = prm.robot.routing.straight_tendon_lengths()
    return r, straight + np.asarray(out[3], dtype=float).ravel(), res


@pytest.mark.parametrize(
    "tau, steps",
    [([2, 0, 0, 0, 1, 0], 8), ([4, 0, 0, 0, 2, 0], 8), ([0.5, 1.5, 0, 0.3, 0, 2.0], 8),
     ([0, 0, 0, 0, 0, 0], 8), pytest.param([4, 0, 0, 0, 2, 0], 32, marks=pytest.mark.slow)],
)
def test_no_load_tip_equals_pcc_with_the_same_tendon_lengths(tau, steps):
    tau = np.asarray(tau, dtype=float)
    prm = cc.CdrCosseratParams(steps_per_interval=steps)
    r, ell, res = _tendon_lengths(tau, prm=prm)
    assert res < cc.RESIDUAL_TOL
    # The common mode of each segment's tendon lengths is the (compressed) backbone length the
    # inextensible PCC model needs; the rest are the tendon displacements it takes.
    seg1 = ell[:3].mean()
    seg2 = ell[3:].mean() - seg1
    pcc = build_cdr(CdrParams(routing=TendonRouting(segment_lengths=(seg1, seg2))))
    straight = np.array([seg1] * 3 + [seg1 + seg2] * 3)
    r_pcc = np.asarray(pcc.kinematics(straight - ell), dtype=float).ravel()
    assert np.max(np.abs(r - r_pcc)) < PCC_TOL[steps]


@pytest.mark.parametrize(
    "tau, loads",
    [
        ([2, 0, 0, 0, 1, 0], [0, 0, -0.1, 0, 0, 0, 0.2, 0, 0, 0]),
        ([4, 0, 0, 0, 2, 0], [0.1, 0, 0, 0, 0.05, 0, 0.3, 0, 0, -0.2]),
        ([1, 2, 0, 0, 0, 3], [0, 0.05, 0, -0.1, 0, 0, 0.07, 0.1, 0, 0]),
    ],
)
def test_shooting_residual_below_1e9(tau, loads):
    model = cc.build_cosserat(PRM)
    _, _, w0, res = model.tension_solution(tau, loads)
    assert res < cc.RESIDUAL_TOL
    g = np.asarray(model.residual_tension(w0, np.r_[tau, loads]), dtype=float)
    assert np.max(np.abs(g)) < cc.RESIDUAL_TOL


@pytest.mark.parametrize("mode", ["tension", pytest.param("displacement", marks=pytest.mark.slow)])
def test_ift_jacobian_matches_central_differences(mode):
    model = cc.build_cosserat(PRM)
    loads = np.array([0.02, 0, -0.05, 0, 0.03, 0, 0.25, 0, 0, -0.1])
    if mode == "tension":
        a, step, nz = np.array([2.0, 0.3, 0, 0.2, 1.0, 0]), 1e-3, 6
        fn, value = model.tip_tension, model.solution_tension
    else:
        a, step, nz = np.array([2e-3, -1e-3, -1e-3, 0, 1e-3, -5e-4]), 1e-6, 12
        fn, value = model.tip_displacement, model.solution_displacement
    r, jac, z, res, _, _ = fn(a, loads, np.zeros(nz), np.zeros(6))
    assert float(res) < cc.RESIDUAL_TOL
    jac = np.asarray(jac, dtype=float)
    cols = []
    for e in np.eye(6):
        rp = np.asarray(value(a + step * e, loads, z)[0], dtype=float).ravel()
        rm = np.asarray(value(a - step * e, loads, z)[0], dtype=float).ravel()
        cols.append((rp - rm) / (2 * step))
    jac_fd = np.column_stack(cols)
    assert np.max(np.abs(jac - jac_fd)) < FD_REL_TOL * np.max(np.abs(jac))


def test_second_derivative_along_a_direction_matches_differences_of_the_jacobian():
    model = cc.build_cosserat(PRM)
    a, d, h = np.array([2.0, 0, 0, 0, 1.0, 0]), np.array([1.0, -0.5, 0, 0.3, 0.2, 0]), 1e-3
    r, jac, z, res, curv, _ = model.tip_tension(a, NO_LOAD, np.zeros(6), d)
    jp = np.asarray(model.tip_tension(a + h * d, NO_LOAD, z, d)[1], dtype=float)
    jm = np.asarray(model.tip_tension(a - h * d, NO_LOAD, z, d)[1], dtype=float)
    fd = (jp - jm) @ d / (2 * h)
    curv = np.asarray(curv, dtype=float).ravel()
    assert np.max(np.abs(curv - fd)) < CURVATURE_REL_TOL * np.max(np.abs(curv))


def _cantilever_bending_stiffness():
    return PRM.stiffness()[1][0]


@pytest.mark.parametrize("direction", [(1, 0, 0), (0, -1, 0)])
def test_small_tip_force_on_straight_rod_matches_cantilever(direction):
    f = 1e-4 * np.asarray(direction, dtype=float)
    r = cc.tip_position(np.zeros(6), f)
    expected = f * PRM.length**3 / (3 * _cantilever_bending_stiffness())
    lateral = r[:2]
    assert np.allclose(lateral, expected[:2], rtol=CANTILEVER_REL_TOL, atol=1e-12)


def test_small_distributed_load_matches_cantilever():
    model = cc.build_cosserat(PRM)
    q = 1e-3  # N/m along +x
    loads = NO_LOAD.copy()
    loads[7] = q
    r = model.tension_solution(np.zeros(6), loads)[0]
    expected = q * PRM.length**4 / (8 * _cantilever_bending_stiffness())
    assert r[0] == pytest.approx(expected, rel=CANTILEVER_REL_TOL)


@pytest.mark.parametrize("tau", [[2, 0, 0, 0, 1, 0], [4, 0, 0, 0, 2, 0]])
@pytest.mark.parametrize("direction", [(0, 0, -1), (1, 0, 0), (0, 1, 0)])
def test_tip_load_deflects_along_the_load_and_doubling_doubles(tau, direction):
    unit = np.asarray(direction, dtype=float)
    r0 = cc.tip_position(tau)
    d1 = cc.tip_position(tau, 1e-3 * unit) - r0
    d2 = cc.tip_position(tau, 2e-3 * unit) - r0
    assert d1 @ unit > 0.0
    assert d2 @ unit > 0.0
    assert np.linalg.norm(d2 - 2 * d1) < DOUBLING_REL_TOL * np.linalg.norm(2 * d1)


def test_point_force_at_the_tip_equals_tip_force_and_at_the_base_does_nothing():
    # a point force at s = L splits the last segment differently from a tip force (one
    # sub-interval instead of two), so the grids differ: compare on a fine grid
    prm = cc.CdrCosseratParams(steps_per_interval=16)
    model = cc.build_cosserat(prm)
    tau = np.array([2.0, 0, 0, 0, 1.0, 0])
    f = np.array([0.05, -0.02, -0.03])
    tip_loaded = cc.tip_position(tau, f, prm)
    pushed = NO_LOAD.copy()
    pushed[3:6], pushed[6] = f, PRM.length
    at_tip = model.tension_solution(tau, pushed)[0]
    pushed[6] = 0.0
    at_base = model.tension_solution(tau, pushed)[0]
    assert np.max(np.abs(at_tip - tip_loaded)) < PCC_TOL[16]
    assert np.max(np.abs(at_base - cc.tip_position(tau, params=prm))) < PCC_TOL[16]


def test_displacement_mode_tensions_reproduce_the_tip_in_tension_mode():
    model = cc.build_cosserat(PRM)
    q = np.array([2e-3, -1e-3, -1e-3, 0, 1e-3, -5e-4])
    loads = np.array([0, 0.02, 0, 0, 0, 0, 0.2, 0, 0, 0])
    r, z, res = model.solution_displacement(q, loads, np.zeros(12))
    assert float(res) < cc.RESIDUAL_TOL
    tau = np.asarray(z, dtype=float).ravel()[6:]
    assert np.all(tau > 0.0)
    r_t = model.tension_solution(tau, loads)[0]
    assert np.max(np.abs(np.asarray(r, dtype=float).ravel() - r_t)) < SAME_SOLUTION_TOL


@pytest.mark.parametrize(
    "tensions", [[-1e-3, 0, 0, 0, 0, 0], [0, 0, 0, 0, -2, 0], [0, 0, math.nan, 0, 0, 0], [1, 2]]
)
def test_bad_tensions_raise(tensions):
    with pytest.raises(ValueError, match="tension"):
        cc.tip_position(tensions)


def test_bad_tip_force_raises():
    with pytest.raises(ValueError, match="tip_force"):
        cc.tip_position(np.zeros(6), (0.0, math.inf, 0.0))


def test_non_convergence_raises_with_the_residual():
    # one inner Newton step cannot recover the strains to 1e-9: no solve can converge, and the
    # load continuation must give up with the residual rather than return a shape
    prm = cc.CdrCosseratParams(inner_iterations=1, newton_max_iter=2)
    with pytest.raises(ModelError, match="residual"):
        cc.tip_position([4, 0, 0, 0, 2, 0], (0.05, 0, -0.05), prm)


def test_bad_parameters_raise():
    with pytest.raises(ValueError, match="poisson_ratio"):
        cc.CdrCosseratParams(poisson_ratio=0.7)
    with pytest.raises(ValueError, match="CdrParams"):
        cc.CdrCosseratParams(robot=TendonRouting())
    with pytest.raises(ValueError, match="s_push"):
        cc.build_cosserat(PRM).tension_solution(np.zeros(6), [0] * 6 + [0.5] + [0] * 3)


#: Large deflection against the planar elastica solved independently (scipy, inextensible,
#: unshearable Euler-Bernoulli rod): shear and extension of the Cosserat rod change the tip by
#: F / (G A) ~ 2e-6 relative, RK4 on 8 steps ~ 1e-7; measured 5.7e-6 at F L^2 / EI = 1 and
#: 6.5e-6 at 4.7, which 2e-5 relative bounds.
ELASTICA_REL_TOL = 2e-5


def _elastica_tip(force: float, length: float, ei: float) -> np.ndarray:
    """Tip (x, z) of a cantilever along z with a tip force along +x: EI theta'' = -F cos theta,
    theta(0) = 0, theta'(L) = 0, solved by shooting on theta'(0) with scipy."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    def rhs(_s, y):
        return [math.sin(y[2]), math.cos(y[2]), y[3], -force / ei * math.cos(y[2])]

    def end(k0):
        sol = solve_ivp(rhs, (0, length), [0, 0, 0, k0], rtol=1e-12, atol=1e-14)
        return sol.y[:, -1]

    k0 = brentq(lambda k: end(k)[3], 0.0, 10 * force * length / ei, xtol=1e-14)
    x, z, _, _ = end(k0)
    return np.array([x, z])


def test_large_tip_force_matches_the_elastica():
    ei = _cantilever_bending_stiffness()
    force = ei / PRM.length**2  # F L^2 / EI = 1: a deflection of ~0.3 L
    r = cc.tip_position(np.zeros(6), (force, 0.0, 0.0))
    expected = _elastica_tip(force, PRM.length, ei)
    assert abs(r[1]) < 1e-12
    assert np.allclose(r[[0, 2]], expected, rtol=ELASTICA_REL_TOL, atol=0)


def test_diverged_newton_is_never_accepted_and_continuation_finds_the_elastica():
    # F L^2 / EI = 4.7: Newton from the straight rod diverges (NaN); the residual must say so
    ei = _cantilever_bending_stiffness()
    force = 0.3
    loads = NO_LOAD.copy()
    loads[0] = force
    model = cc.build_cosserat(PRM)
    res = float(model.solution_tension(np.zeros(6), loads, np.zeros(6))[2])
    assert not res <= cc.RESIDUAL_TOL
    r = cc.tip_position(np.zeros(6), (force, 0.0, 0.0))
    expected = _elastica_tip(force, PRM.length, ei)
    assert np.allclose(r[[0, 2]], expected, rtol=ELASTICA_REL_TOL, atol=0)


# ---------------------------------------------------------------------- the plant block
#: Output and direct evaluation solve the same equations from different warm starts; they agree
#: to the Newton tolerance times the solution's sensitivity (~1e-12 m).
WIRING_TOL = 1e-9


@pytest.fixture(scope="module")
def plant():
    return cc.build_cdr_cosserat()


def _inputs(block, **values):
    u = block.default_inputs()
    index = {name: i for i, name in enumerate(block.input_names)}
    for key, val in values.items():
        u[index[key]] = val
    return u


def test_block_outputs_are_the_model_with_the_loads_of_the_inputs(plant):
    block = plant.block
    u = _inputs(block, **{"phi_cmd[1]": 2e-3, "phi_cmd[2]": -1e-3, "phi_cmd[3]": -1e-3,
                          "phi_cmd[5]": 1e-3, "f_tip[1]": 0.02, "f_push[2]": -0.03,
                          "gravity": 1.0, "m_load": 2e-3})
    # a new linearisation in every step: the outputs are then the model's at the present state
    # (the kept linearisation's accuracy is tested apart, below)
    _, ys, xs = block.simulate(np.tile(u, (2, 1)), 1e-3, 2, parameters={"relin_phi": 0.0})
    p = block.default_parameters()
    pi = {name: i for i, name in enumerate(block.parameter_names)}
    g = p[[pi["g[1]"], pi["g[2]"], pi["g[3]"]]]
    loads = np.r_[[0.02, 0, 0] + 2e-3 * g, [0, -0.03, 0], p[pi["s_push"]], p[pi["mu"]] * g]
    x = xs[-1]
    phi, phi_dot = x[:6], x[6:12]
    model = cc.build_cosserat()
    r, jac, z, res, _, _ = model.tip_displacement(phi, loads, np.zeros(12), phi_dot)
    jac = np.asarray(jac, dtype=float)
    names = block.output_names
    y = dict(zip(names, ys[-1], strict=True))
    assert float(res) < cc.RESIDUAL_TOL and y["residual"] < cc.RESIDUAL_TOL
    assert np.max(np.abs([y[f"r_a[{i + 1}]"] - float(r[i]) for i in range(3)])) < WIRING_TOL
    r_a_dot = np.array([y[f"r_a_dot[{i + 1}]"] for i in range(3)])
    assert np.allclose(r_a_dot, jac @ phi_dot, rtol=1e-9, atol=1e-15)
    j_out = np.array([[y[f"J[{i + 1},{k + 1}]"] for k in range(6)] for i in range(3)])
    assert np.allclose(j_out, jac, rtol=1e-7, atol=1e-12)
    tau = np.array([y[f"tau[{i + 1}]"] for i in range(6)])
    assert np.allclose(tau, np.asarray(z, dtype=float).ravel()[6:], rtol=1e-9, atol=1e-9)
    assert np.all(tau > 0)


def test_block_reports_non_convergence_through_status():
    block = cc.build_cdr_cosserat(cc.CdrCosseratParams(newton_max_iter=1)).block
    u = _inputs(block, **{"f_tip[1]": 0.5, "f_tip[3]": -0.5, "phi_cmd[1]": 3e-3})
    with pytest.raises(ModelError, match="did not converge"):
        block.simulate(np.tile(u, (1, 1)), 1e-3, 1)


# ---------------------------------------------------------------------- the FMU
#: FMU vs CasADi block: the same generated operations; the Newton iterations amplify last-bit
#: differences of libm calls by the conditioning of the shooting (~1e6), hence 1e-9 relative.
RTOL_FMU = 1e-9
H_FMU = 1e-3
N_FMU = 6


@pytest.mark.slow
def test_fmu_runs_in_fmpy_like_the_block_and_a_push_moves_the_tip(cosserat_fmu, plant):
    from fmpy import simulate_fmu

    block = plant.block
    t = H_FMU * np.arange(N_FMU + 1)
    u = np.tile(_inputs(block, **{"phi_cmd[1]": 2e-3, "phi_cmd[2]": -1e-3, "phi_cmd[3]": -1e-3,
                                  "phi_cmd[5]": 1e-3}), (N_FMU + 1, 1))
    push = block.input_names.index("f_push[1]")
    u[3:, push] = 0.05  # a push from t = 3 ms on (seen from the next output on)
    signals = np.zeros(N_FMU + 1, dtype=[("time", float)] + [(v, float) for v in
                                                                block.input_names])
    signals["time"] = t
    for j, v in enumerate(block.input_names):
        signals[v] = u[:, j]
    res = simulate_fmu(str(cosserat_fmu), stop_time=N_FMU * H_FMU, output_interval=H_FMU,
                       input=signals)
    got = np.column_stack([res[v] for v in block.output_names])
    p = block.default_parameters()
    x = np.asarray(block.init(p), dtype=float).ravel()
    ref = [np.asarray(block.output(0.0, x, u[0], p), dtype=float).ravel()]
    for k in range(N_FMU):
        x = np.asarray(block.update(t[k], t[k + 1] - t[k], x, u[k], p), dtype=float).ravel()
        ref.append(np.asarray(block.output(t[k + 1], x, u[k], p), dtype=float).ravel())
    ref = np.array(ref)
    assert np.all(np.isfinite(got))
    scale = np.maximum(np.abs(ref).max(axis=0), 1e-300)
    assert np.max(np.abs(got - ref) / scale) < RTOL_FMU
    i_x = block.output_names.index("r_a[1]")
    jump = got[4:, i_x] - got[3, i_x]
    assert np.all(jump > 0), "a push along +x moves the tip along +x"
    assert np.all(got[:, block.output_names.index("residual")] < cc.RESIDUAL_TOL)


def test_block_has_the_pcc_plant_ports_and_actuators_of_the_same_robot(plant):
    """Both CDR plants are built from one CdrParams: the Cosserat block starts with every port
    of the PCC block (same names, units, starts) and drives the same actuators."""
    pcc = build_cdr(PRM.robot)
    n_in, n_par, n_out = (len(pcc.block.inputs), len(pcc.block.parameters),
                          len(pcc.block.outputs))
    assert plant.block.inputs[:n_in] == pcc.block.inputs
    assert plant.block.parameters[:n_par] == pcc.block.parameters
    assert plant.block.outputs[:n_out] == pcc.block.outputs
    assert plant.actuators == pcc.actuators
    assert plant.phi_home == pcc.phi_home
    assert [v.name for v in plant.block.outputs[n_out:]] == [
        *(f"tau[{i + 1}]" for i in range(PRM.n_tendons)), "residual"]


#: The unloaded, untensioned rod is straight: its tip is the sum of the segment lengths up to
#: the round-off of the RK4 sums along s (a few ulps of 0.5 m).
STRAIGHT_ATOL = 1e-12


def test_routing_changes_both_models_alike():
    """A longer second segment: the rod and its actuator ranges follow the one routing."""
    routing = TendonRouting(segment_lengths=(0.2, 0.3))
    prm = cc.CdrCosseratParams(robot=CdrParams(routing=routing))
    assert prm.length == 0.5
    r = cc.tip_position(np.zeros(6), params=prm)
    assert np.max(np.abs(r - [0, 0, 0.5])) < STRAIGHT_ATOL
    plant = cc.build_cdr_cosserat(prm)
    assert plant.actuators == build_cdr(prm.robot).actuators
    # the second segment's tendons may move by d * 2 * max_bend_angle on either side
    assert plant.actuator_upper[3] == pytest.approx(0.01 * 2 * math.pi / 2, rel=1e-15)


@pytest.mark.slow
def test_fmu_answers_fmi2error_with_the_message_when_the_shooting_fails(cosserat_fmu, tmp_path):
    """A 20 N tip force (F L^2 / EI ~ 300) applied at once: Newton from the straight rod
    diverges, the next status is an error code and the FMU answers fmi2Error with its message."""
    import ctypes
    import ctypes.util

    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import (
        FMU2Slave,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    libc = ctypes.CDLL(ctypes.util.find_library("c"))
    libc.calloc.restype, libc.calloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t] * 2
    libc.free.argtypes = [ctypes.c_void_p]
    messages = []
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(
        lambda env, name, status, category, message: messages.append(message.decode()))
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(libc.calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(libc.free)

    unzipped = extract(str(cosserat_fmu), unzipdir=str(tmp_path / "fmu"))
    md = read_model_description(unzipped)
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bad")
    fmu.instantiate(callbacks=callbacks)
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.setReal([vrs["f_tip[1]"]], [20.0])
        fmu.doStep(0.0, 1e-3)
        with pytest.raises(FMICallException) as err:
            fmu.getReal([vrs["r_a[1]"]])
        assert err.value.status == 3  # fmi2Error
    finally:
        fmu.freeInstance()
    assert any("did not converge" in m for m in messages), messages


# ---------------------------------------------------------------------- kept linearisation
#: Chord steps and Newton solve the same equations to the same residual tolerance; the tip
#: compliance of the robot (~2 m/N at the tip, L^3 / (3 EI)) turns a residual of 1e-9 N into
#: ~2e-9 m, so the two tips agree to 1e-8 m.
CHORD_TIP_TOL = 1e-8
#: A kept Jacobian is that of a state within relin_phi (2e-5 m) of the present one; J varies by
#: ~4 % per mm of actuator motion here (measured: 5.7e-4 relative after 1.5e-5 m), so 2e-5 m
#: gives at most ~8e-4 relative; 2e-3 bounds it with margin.
KEPT_JACOBIAN_REL_TOL = 2e-3
#: A new linearisation is taken at the chord iterate, within the residual tolerance of the
#: Newton solution; the Jacobians then agree to ~1e-11 relative (measured 4e-12). The kept
#: acceleration errs like the kept Jacobian (measured 6.7e-4 after 1.5e-5 m).
FRESH_JACOBIAN_REL_TOL = 1e-9


def _run_block(block, u, p, n_steps, h):
    x = np.asarray(block.init(p), dtype=float).ravel()
    xs, ys = [], []
    for k in range(n_steps):
        x = np.asarray(block.update(k * h, h, x, u, p), dtype=float).ravel()
        xs.append(x)
        ys.append(np.asarray(block.output((k + 1) * h, x, u, p), dtype=float).ravel())
    return np.array(xs), np.array(ys)


def test_kept_linearisation_gives_the_equilibrium_of_a_new_one_in_every_step(plant):
    block = plant.block
    # from the tensioned start of the scenarios (every tendon taut), small commands
    phi0 = np.asarray(COSSERAT_PHI0)
    u = _inputs(block, **{f"phi_cmd[{i + 1}]": v for i, v in enumerate(phi0)})
    u[block.input_names.index("phi_cmd[1]")] += 4e-5
    u[block.input_names.index("phi_cmd[4]")] -= 2e-5
    u[block.input_names.index("f_push[1]")] = 0.02
    p = block.default_parameters()
    p[[block.parameter_names.index(f"phi0[{i + 1}]") for i in range(6)]] = phi0
    every = p.copy()
    every[block.parameter_names.index("relin_phi")] = 0.0
    xs, ys = _run_block(block, u, p, 8, 1e-3)
    _, ys_every = _run_block(block, u, every, 8, 1e-3)
    names = block.output_names
    lin = block.state_names.index("phi_lin[1]")
    kept = np.abs(xs[:, lin:lin + 6] - xs[:, :6]).max(axis=1) > 0
    assert kept.sum() >= 3, "the test must exercise steps that keep the linearisation"
    res = ys[:, names.index("residual")]
    assert np.all(res < cc.RESIDUAL_TOL)
    tip = [names.index(f"r_a[{i + 1}]") for i in range(3)]
    assert np.max(np.abs(ys[:, tip] - ys_every[:, tip])) < CHORD_TIP_TOL
    tau = [names.index(f"tau[{i + 1}]") for i in range(6)]
    assert np.allclose(ys[:, tau], ys_every[:, tau], rtol=1e-8, atol=1e-9)
    jac = [names.index(f"J[{i + 1},{k + 1}]") for i in range(3) for k in range(6)]
    err = np.abs(ys[:, jac] - ys_every[:, jac]).max(axis=1) / np.abs(ys_every[:, jac]).max()
    assert np.all(err[kept] < KEPT_JACOBIAN_REL_TOL)
    assert np.all(err[~kept] < FRESH_JACOBIAN_REL_TOL)
    assert np.max(err[kept]) > FRESH_JACOBIAN_REL_TOL, "kept steps hold an older Jacobian"
    # the acceleration takes the present phi_dot and phi_ddot, with the kept first-order terms
    acc = [names.index(f"r_a_ddot[{i + 1}]") for i in range(3)]
    diff = np.abs(ys[:, acc] - ys_every[:, acc]).max(axis=1)
    scale = np.abs(ys_every[:, acc]).max(axis=1)
    # the first step holds phi0 (at rest: both accelerations exactly 0)
    assert np.all(diff[scale == 0] == 0)
    assert np.all(diff[scale > 0] < KEPT_JACOBIAN_REL_TOL * scale[scale > 0])


# ---------------------------------------------------------------------- Model Exchange
def test_model_exchange_form_is_the_actuators_and_the_rod_solved_at_the_present_loads(plant):
    """The continuous states are the actuator states, whose derivative is the actuators' own
    right-hand side (the rod's tensions do not act back on the motors); the Model Exchange
    outputs are the rod solved at the present actuator state and loads (the Co-Simulation
    outputs see a load one step late), compared with the model solved from the straight rod."""
    from ptczd_cosim.plants.actuators import actuator_dynamics

    block = plant.block
    nxa = 5 * PRM.n_tendons
    assert block.n_continuous == nxa
    x_all = block.init(block.default_parameters())
    held = ca.MX.sym("held", block.n_state - nxa)
    xa_s, u_s = ca.MX.sym("xa", nxa), ca.MX.sym("u", len(block.inputs))
    p = block.default_parameters()
    dx = block.derivative(0.0, ca.vertcat(xa_s, held), u_s, p)
    assert ca.jacobian_sparsity(dx, held).nnz() == 0  # no feedback from the rod
    rng = np.random.default_rng(3)
    xa = np.asarray(x_all, dtype=float).ravel()[:nxa] + 1e-4 * rng.standard_normal(nxa)
    u = _inputs(block, **{"phi_cmd[1]": 2e-3, "phi_cmd[4]": -1e-3, "f_tip[1]": 0.02,
                          "f_push[2]": -0.03, "gravity": 1.0, "m_load": 2e-3})
    x = np.asarray(x_all, dtype=float).ravel().copy()
    x[:nxa] = xa
    np.testing.assert_array_equal(
        np.asarray(block.derivative(0.0, x, u, p), dtype=float).ravel(),
        np.asarray(actuator_dynamics(plant.actuators, ca.DM(xa), ca.DM(u[:6])),
                   dtype=float).ravel())

    y, x_kept = (np.asarray(v, dtype=float).ravel() for v in block.continuous_output(0.0, x, u, p))
    pi = {name: i for i, name in enumerate(block.parameter_names)}
    g = p[[pi["g[1]"], pi["g[2]"], pi["g[3]"]]]
    loads = np.r_[[0.02, 0, 0] + 2e-3 * g, [0, -0.03, 0], p[pi["s_push"]], p[pi["mu"]] * g]
    phi, phi_dot = xa[:6], xa[6:12]
    r, jac, z, res, _, _ = cc.build_cosserat().tip_displacement(phi, loads, np.zeros(12),
                                                                phi_dot)
    out = dict(zip(block.output_names, y, strict=True))
    assert float(res) < cc.RESIDUAL_TOL and out["residual"] < cc.RESIDUAL_TOL
    assert np.max(np.abs([out[f"r_a[{i + 1}]"] - float(r[i]) for i in range(3)])) < WIRING_TOL
    j_out = np.array([[out[f"J[{i + 1},{k + 1}]"] for k in range(6)] for i in range(3)])
    # the Jacobian of this very state (not a kept one): a fresh linearisation's agreement
    assert np.allclose(j_out, np.asarray(jac, dtype=float), rtol=FRESH_JACOBIAN_REL_TOL,
                       atol=1e-12)
    tau = np.array([out[f"tau[{i + 1}]"] for i in range(6)])
    assert np.allclose(tau, np.asarray(z, dtype=float).ravel()[6:], rtol=1e-9, atol=1e-9)
    # the kept state: the actuators unchanged, this solution as the next warm start
    np.testing.assert_array_equal(x_kept[:nxa], xa)
    z_at = block.state_names.index("w0[1]")
    assert np.allclose(x_kept[z_at:z_at + 12], np.asarray(z, dtype=float).ravel(), rtol=1e-9,
                       atol=1e-12)
    again = np.asarray(block.continuous_output(0.0, x_kept, u, p)[0], dtype=float).ravel()
    assert np.max(np.abs(again[:3] - y[:3])) < WIRING_TOL


def test_model_exchange_keeps_the_last_solution_when_the_solve_fails():
    """A solve that fails (one Newton iteration against a large tip force, as in the
    Co-Simulation test above) keeps the last solution and outputs and stores the residual, so
    that the status, which the FMU checks after the output evaluation, reports it."""
    block = cc.build_cdr_cosserat(cc.CdrCosseratParams(newton_max_iter=1)).block
    u = _inputs(block, **{"f_tip[1]": 0.5, "f_tip[3]": -0.5})
    p = block.default_parameters()
    x = np.asarray(block.init(p), dtype=float).ravel()
    x[0] += 3e-3  # tendon 1 pulled in by 3 mm
    y, x_kept = (np.asarray(v, dtype=float).ravel() for v in block.continuous_output(0.0, x, u, p))
    assert not y[-1] <= cc.RESIDUAL_TOL
    code = int(float(block.status(0.0, x_kept, u, p)))
    assert code >= 1 and "did not converge" in block.status_messages[code - 1]
    np.testing.assert_array_equal(x_kept[:-2], x[:-2])  # all but the residual and hold_phi0
    np.testing.assert_array_equal(y[:-1], x[-len(y) - 1:-2])  # the last outputs


def test_one_derivative_direction_at_a_time_gives_the_same_numbers_to_the_last_bit():
    """The rod's functions are built with CasADi bundling one derivative direction per function
    (``DERIVATIVE_DIRECTIONS``, for C a fraction of the size): the same rod built with CasADi's
    default bundle of up to 64 directions gives the same tip, Jacobian, solution and second
    derivative bit for bit, and the global option is restored after the build."""
    before = ca.GlobalOptions.getMaxNumDir()
    bounded = cc.build_cosserat(PRM)
    assert ca.GlobalOptions.getMaxNumDir() == before
    assert cc.DERIVATIVE_DIRECTIONS == 1
    with cc.derivative_directions(64):
        bundled = cc._build_functions(PRM)
    phi = np.array([2e-3, -1e-3, -1e-3, 1e-3, 0.0, 0.0])
    loads = np.r_[[0.02, 0.0, -0.01], [0.0, -0.03, 0.0], 0.1, [0.0, 0.0, -0.05]]
    phi_dot = np.array([1e-3, 0.0, -2e-3, 0.0, 5e-4, 0.0])
    got = bounded.tip_displacement(phi, loads, np.zeros(12), phi_dot)
    ref = bundled.tip_displacement(phi, loads, np.zeros(12), phi_dot)
    assert float(got[3]) < cc.RESIDUAL_TOL
    for a, b in zip(got, ref, strict=True):
        np.testing.assert_array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float))


@pytest.mark.parametrize("bad", [0, -1, 1.5, "1"])
def test_derivative_directions_rejects_what_is_not_a_positive_integer(bad):
    before = ca.GlobalOptions.getMaxNumDir()
    with pytest.raises(ValueError, match="expected an integer >= 1"):
        with cc.derivative_directions(bad):
            pass
    assert ca.GlobalOptions.getMaxNumDir() == before
