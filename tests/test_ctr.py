"""The torsionally rigid constant-curvature CTR: planar limit, frame ODE, Jacobian, constraints."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from support.jacobians import fd_jacobian, rel_jac_error

from ptczd_cosim.errors import ModelError
from ptczd_cosim.plants.ctr import CtrParams, build_ctr, ctr_constraint_messages

#: Central-difference step (rad for alpha, m for beta). Third derivatives are of order
#: L kappa^3 ~ 0.3 m * 21^3 ~ 3e3, so truncation ~ FD_STEP^2 * 3e3 / 6 ~ 5e-10 and round-off
#: ~ eps * 0.3 m / FD_STEP ~ 1e-10, against Jacobian entries of order 0.1 to 1.
FD_STEP = 1e-6
#: Relative Jacobian agreement (max-abs error over max-abs entry): 1e-6, far above the
#: central-difference error above and far below what a wrong derivative term gives.
JAC_RTOL = 1e-6
#: Planar closed form vs the CasADi chain of 3D arcs: a few ulp of 0.3 m positions.
PLANAR_ATOL = 1e-12
#: The frame ODE integrated by DOP853 at rtol = atol = 1e-13 over six sections (restarted at
#: every section boundary) reproduces the arcs to about 1e-12 m; 1e-10 m leaves a margin.
ODE_ATOL = 1e-10
#: Transition points closer than this (m) are avoided when sampling, so that a central
#: difference never straddles a kink of the piecewise model.
KINK_CLEARANCE = 1e-4

RNG_SEED = 77


@pytest.fixture(scope="module")
def ctr():
    return build_ctr()


def transition_points(params: CtrParams, phi: np.ndarray) -> np.ndarray:
    n = params.n_tubes
    beta = phi[n:]
    ends = beta + np.array(params.lengths)
    starts = ends - np.array(params.curved_lengths)
    return np.concatenate([np.maximum(starts, 0.0), np.maximum(ends, 0.0)])


def random_admissible(rng, params: CtrParams) -> np.ndarray:
    """Uniform angles; translations with every precurved part at least partly outside and no
    two transition points within KINK_CLEARANCE."""
    lengths = np.array(params.lengths)
    while True:
        alpha = rng.uniform(-math.pi, math.pi, 3)
        b3 = rng.uniform(-0.1, -0.005)
        # inner tube ends 5..60 mm beyond the next outer tube's end, base behind it
        e3 = b3 + lengths[2]
        e2 = e3 + rng.uniform(0.005, 0.06)
        e1 = e2 + rng.uniform(0.005, 0.06)
        beta = np.array([e1 - lengths[0], e2 - lengths[1], b3])
        if not (beta[0] <= beta[1] <= beta[2] <= 0):
            continue
        phi = np.concatenate([alpha, beta])
        pts = np.sort(np.concatenate([[0.0], transition_points(params, phi)]))
        if np.min(np.diff(pts)) > KINK_CLEARANCE:
            return phi


def sections_numpy(params: CtrParams, phi: np.ndarray):
    """(length, u_x, u_y) of each section, evaluated independently with numpy."""
    n = params.n_tubes
    alpha, beta = phi[:n], phi[n:]
    ends = beta + np.array(params.lengths)
    starts = ends - np.array(params.curved_lengths)
    ei = np.array(params.youngs_moduli) * np.array(params.second_moments)
    pts = np.unique(np.clip(np.concatenate([[0.0], starts, ends]), 0.0, None))
    out = []
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        s = 0.5 * (a + b)
        present = s < ends
        curved = present & (s > starts)
        u = np.zeros(2)
        for i in range(n):
            if curved[i]:
                u += ei[i] * params.precurvatures[i] * np.array([math.cos(alpha[i]),
                                                                 math.sin(alpha[i])])
        out.append((b - a, *(u / np.sum(ei[present]))))
    return out


def planar_tip(params: CtrParams, phi: np.ndarray) -> np.ndarray:
    """All alpha equal: planar arcs in the plane at angle alpha, turtle-style."""
    alpha = phi[0]
    x = z = heading = 0.0  # heading measured from the z axis toward the bending direction
    for length, u_x, u_y in sections_numpy(params, phi):
        kappa = u_x * math.cos(alpha) + u_y * math.sin(alpha)  # signed, in the plane
        if kappa == 0.0:
            x += length * math.sin(heading)
            z += length * math.cos(heading)
        else:
            x += (math.cos(heading) - math.cos(heading + kappa * length)) / kappa
            z += (math.sin(heading + kappa * length) - math.sin(heading)) / kappa
        heading += kappa * length
    return np.array([x * math.cos(alpha), x * math.sin(alpha), z])


def ode_tip(params: CtrParams, phi: np.ndarray) -> np.ndarray:
    """p' = R e_z, R' = R [w]_x section by section (DOP853). The model's curvature vector
    (u_x, u_y) is the direction the backbone bends toward, so the angular rate of the frame is
    w = (-u_y, u_x, 0)."""

    def hat(w):
        return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])

    y = np.concatenate([np.zeros(3), np.eye(3).ravel()])
    for length, u_x, u_y in sections_numpy(params, phi):
        if length == 0.0:
            continue
        uhat = hat([-u_y, u_x, 0.0])

        def rhs(_s, yy, uhat=uhat):
            r = yy[3:].reshape(3, 3)
            return np.concatenate([r[:, 2], (r @ uhat).ravel()])

        sol = solve_ivp(rhs, (0.0, length), y, method="DOP853", rtol=1e-13, atol=1e-13)
        y = sol.y[:, -1]
    return y[:3]


# ----------------------------------------------------------------- tests
def test_default_tube_set(ctr):
    p = ctr.params
    assert np.allclose(p.lengths, [0.431, 0.332, 0.174])
    assert np.allclose(p.curved_lengths, [0.103, 0.113, 0.134])
    assert np.allclose(p.youngs_moduli, [64.4e9, 52.5e9, 47.2e9])
    assert np.allclose(p.second_moments, [0.0601e-12, 0.3267e-12, 0.8432e-12])
    assert np.allclose(p.precurvatures, [21.3, 13.1, 3.5])
    assert ctr.block.name == "ctr_plant"
    assert ctr.actuator_names == ("alpha_1", "alpha_2", "alpha_3", "beta_1", "beta_2", "beta_3")
    assert ctr.actuator_units == ("rad",) * 3 + ("m",) * 3


@pytest.mark.parametrize("alpha", [0.0, 0.7, -2.5])
def test_aligned_tubes_are_planar_arcs_with_weighted_curvature(ctr, alpha):
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(10):
        phi = random_admissible(rng, ctr.params)
        phi[:3] = alpha
        tip = np.asarray(ctr.kinematics(phi)).ravel()
        assert np.max(np.abs(tip - planar_tip(ctr.params, phi))) < PLANAR_ATOL
        # the plane contains the z axis and the direction alpha
        normal = np.array([-math.sin(alpha), math.cos(alpha), 0.0])
        assert abs(tip @ normal) < PLANAR_ATOL


def test_general_configuration_matches_frame_ode(ctr):
    rng = np.random.default_rng(RNG_SEED + 1)
    for _ in range(5):
        phi = random_admissible(rng, ctr.params)
        tip = np.asarray(ctr.kinematics(phi)).ravel()
        assert np.max(np.abs(tip - ode_tip(ctr.params, phi))) < ODE_ATOL


def test_jacobian_matches_finite_differences(ctr):
    rng = np.random.default_rng(RNG_SEED + 2)
    worst = 0.0
    for _ in range(30):
        phi = random_admissible(rng, ctr.params)
        j_ad = np.asarray(ctr.jacobian(phi))
        j_fd = fd_jacobian(ctr.kinematics, phi, FD_STEP)
        worst = max(worst, rel_jac_error(j_ad, j_fd))
    assert worst < JAC_RTOL


def test_straight_configuration_jacobian():
    # two equal tubes of opposite precurvature cancel where they overlap: with the outer tube's
    # curved part over the inner one's and alpha equal, the robot is straight there
    params = CtrParams(lengths=(0.3, 0.2), curved_lengths=(0.05, 0.05),
                       youngs_moduli=(50e9, 50e9), second_moments=(1e-13, 1e-13),
                       precurvatures=(10.0, -10.0))
    model = build_ctr(params)
    phi = np.array([0.3, 0.3, -0.1, -0.0])  # both tube ends at 0.2 m: fully overlapping
    tip = np.asarray(model.kinematics(phi)).ravel()
    assert np.allclose(tip, [0, 0, 0.2], atol=1e-15)
    # perturbing beta_1 would cross a transition; check the rotations by finite differences
    j_ad = np.asarray(model.jacobian(phi))
    assert np.all(np.isfinite(j_ad))
    f = model.kinematics
    for i in (0, 1):
        e = np.zeros(4)
        e[i] = FD_STEP
        col = (np.asarray(f(phi + e)).ravel() - np.asarray(f(phi - e)).ravel()) / (2 * FD_STEP)
        assert np.max(np.abs(j_ad[:, i] - col)) < JAC_RTOL * max(1.0, np.max(np.abs(col)))


def test_backbone_ends_at_tip(ctr):
    phi = np.asarray(ctr.phi_home)
    pts = np.asarray(ctr.backbone(phi))
    assert np.allclose(pts[:, 0], 0.0)
    assert np.allclose(pts[:, -1], np.asarray(ctr.kinematics(phi)).ravel(), atol=1e-15)


def test_constraint_messages_name_the_inequalities():
    msgs = ctr_constraint_messages(3)
    assert msgs[0].startswith("tube bases must satisfy beta_1 <= beta_2")
    assert "beta_3 <= 0" in msgs[2]
    assert "L_2 + beta_2 <= L_1 + beta_1" in msgs[3]
    assert "L_3 + beta_3 <= L_2 + beta_2" in msgs[4]


@pytest.mark.parametrize(
    "beta, which",
    [
        ((-0.100, -0.118, -0.010), 0),
        ((-0.167, -0.005, -0.010), 1),
        ((-0.167, -0.118, 0.002), 2),
        ((-0.200, -0.170, -0.010), 4),
        ((-0.230, -0.118, -0.010), 3),
    ],
)
def test_violation_reports_the_broken_inequality(ctr, beta, which):
    phi = np.r_[0.0, 0.0, 0.0, beta]
    g = np.asarray(ctr.constraint(phi)).ravel()
    assert g[which] < 0
    with pytest.raises(ModelError) as err:
        ctr.check_actuators(phi)
    first = int(np.argmax(g < 0))
    assert ctr.constraint_messages[first] in str(err.value)


def test_block_status_rejects_inadmissible_start(ctr):
    with pytest.raises(ModelError, match="beta_1 <= beta_2"):
        ctr.block.simulate(None, 1e-3, 2, parameters={"phi0[4]": -0.100})


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"lengths": (0.4, -0.3, 0.17)}, "lengths"),
        ({"curved_lengths": (0.5, 0.1, 0.1)}, "exceeds"),
        ({"youngs_moduli": (1e9, 0.0, 1e9)}, "youngs_moduli"),
        ({"second_moments": (1e-13, 1e-13)}, "second_moments"),
        ({"precurvatures": (1.0, float("inf"), 2.0)}, "precurvatures"),
    ],
)
def test_bad_parameters_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CtrParams(**kwargs)


def test_bad_home_raises():
    with pytest.raises(ModelError, match="must satisfy"):
        build_ctr(CtrParams(phi_home=(0, 0, 0, -0.1, -0.2, -0.01)))
