"""The PCC cable-driven robot: closed-form arcs, finite-difference Jacobian, straight limit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from support.jacobians import fd_jacobian, rel_jac_error

from ptczd_cosim.plants.cdr import CdrParams, build_cdr
from ptczd_cosim.plants.routing import TendonRouting

#: Central differences with step FD_STEP (m of tendon) on a map whose third derivative is of
#: order l (1/d)^3 ~ 4e5 m^-2 have truncation ~ FD_STEP^2 * 4e5 / 6 ~ 7e-8 and round-off
#: ~ eps * 0.4 m / FD_STEP ~ 1e-10, against Jacobian entries of order 10: well below the
#: relative 1e-6 of JAC_RTOL.
FD_STEP = 1e-6
#: Relative Jacobian agreement (max-abs error over max-abs entry): 1e-6, far above the
#: central-difference error above and far below what a wrong derivative term gives.
JAC_RTOL = 1e-6
#: Closed-form tip agreement: both paths are a handful of trig evaluations and 3x3 products on
#: positions of 0.4 m, so they agree to a few ulp (1e-16 * 0.4 m); 1e-12 m leaves four decades.
TIP_ATOL = 1e-12

RNG_SEED = 20260312


@pytest.fixture(scope="module")
def cdr():
    return build_cdr()


def random_tendons(rng, params: CdrParams, scale: float) -> np.ndarray:
    """Tendon displacements bending each segment up to ``scale`` rad."""
    out = []
    for j, angles in enumerate(params.routing.tendon_angles):
        out.extend(rng.uniform(-1, 1, len(angles)) * params.routing.pitch_radii[j] * scale)
    return np.array(out)


# ----------------------------------------------------------------- an independent PCC evaluation
def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def arc_homogeneous(kappa: float, phi_dir: float, length: float) -> np.ndarray:
    """Webster and Jones 2010, eq. (3): T = Rz(phi) [Ry(theta), p_in_plane] Rz(-phi)."""
    theta = kappa * length
    if kappa == 0.0:
        p = np.array([0.0, 0.0, length])
    else:
        p = np.array([(1 - math.cos(theta)) / kappa, 0.0, math.sin(theta) / kappa])
    t = np.eye(4)
    t[:3, :3] = rot_z(phi_dir) @ rot_y(theta) @ rot_z(-phi_dir)
    t[:3, 3] = rot_z(phi_dir) @ p
    return t


def pcc_tip_closed_form(params: CdrParams, q: np.ndarray) -> np.ndarray:
    """Curvatures from the tendon-length equations by least squares, then arcs composed."""
    n_seg = params.n_segments
    # unknowns: (k_x, k_y) of every segment; one equation per tendon
    rows, rhs, offset = [], [], 0
    for j, angles in enumerate(params.routing.tendon_angles):
        for a in angles:
            row = np.zeros(2 * n_seg)
            for i in range(j + 1):
                row[2 * i:2 * i + 2] = (params.routing.pitch_radii[j]
                                        * params.routing.segment_lengths[i]
                                        * np.array([math.cos(a), math.sin(a)]))
            rows.append(row)
            rhs.append(q[offset])
            offset += 1
    # segment-by-segment least squares equals the block-triangular solve done by the model;
    # solve segment j's block after substituting the proximal curvatures
    a_all, b_all = np.array(rows), np.array(rhs)
    k = np.zeros(2 * n_seg)
    offset = 0
    for j, angles in enumerate(params.routing.tendon_angles):
        m = len(angles)
        a_blk = a_all[offset:offset + m]
        b_blk = b_all[offset:offset + m] - a_blk[:, :2 * j] @ k[:2 * j]
        k[2 * j:2 * j + 2] = np.linalg.lstsq(a_blk[:, 2 * j:2 * j + 2], b_blk, rcond=None)[0]
        offset += m
    t = np.eye(4)
    for j in range(n_seg):
        kx, ky = k[2 * j], k[2 * j + 1]
        t = t @ arc_homogeneous(math.hypot(kx, ky), math.atan2(ky, kx),
                                params.routing.segment_lengths[j])
    return t[:3, 3]


# ----------------------------------------------------------------- tests
def test_default_geometry_is_rao_benchmark(cdr):
    p = cdr.params
    assert p.routing.segment_lengths == (0.2, 0.2)
    assert p.routing.pitch_radii == (0.01, 0.01)
    for angles in p.routing.tendon_angles:
        assert np.allclose(np.degrees(angles), [90, -30, 210])
    assert cdr.block.name == "cdr_plant"
    assert cdr.n_actuators == 6


def test_straight_configuration_is_along_z(cdr):
    assert np.allclose(np.asarray(cdr.kinematics(np.zeros(6))).ravel(), [0, 0, 0.4], atol=1e-15)


@pytest.mark.parametrize("scale", [0.3, 1.0, 1.5])
def test_tip_matches_closed_form_arcs(cdr, scale):
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(20):
        q = random_tendons(rng, cdr.params, scale)
        tip = np.asarray(cdr.kinematics(q)).ravel()
        assert np.max(np.abs(tip - pcc_tip_closed_form(cdr.params, q))) < TIP_ATOL


def test_three_segments_with_four_tendons_match_closed_form():
    angles4 = tuple(math.radians(a) for a in (0, 90, 180, 270))
    angles3 = tuple(math.radians(a) for a in (30, 150, 270))
    params = CdrParams(routing=TendonRouting(segment_lengths=(0.1, 0.15, 0.12),
                                             pitch_radii=(0.012, 0.01, 0.008),
                                             tendon_angles=(angles4, angles3, angles4)))
    model = build_cdr(params)
    rng = np.random.default_rng(RNG_SEED + 1)
    for _ in range(10):
        q = random_tendons(rng, params, 1.0)
        tip = np.asarray(model.kinematics(q)).ravel()
        assert np.max(np.abs(tip - pcc_tip_closed_form(params, q))) < TIP_ATOL


def test_jacobian_matches_finite_differences(cdr):
    rng = np.random.default_rng(RNG_SEED + 2)
    worst = 0.0
    for _ in range(30):
        q = random_tendons(rng, cdr.params, 1.2)
        j_ad = np.asarray(cdr.jacobian(q))
        worst = max(worst, rel_jac_error(j_ad, fd_jacobian(cdr.kinematics, q, FD_STEP)))
    assert worst < JAC_RTOL


def test_jacobian_at_straight_configuration(cdr):
    q = np.zeros(6)
    j_ad = np.asarray(cdr.jacobian(q))
    assert np.all(np.isfinite(j_ad))
    assert rel_jac_error(j_ad, fd_jacobian(cdr.kinematics, q, FD_STEP)) < JAC_RTOL
    # small-deflection closed form at the straight configuration: tendon j of segment 1 sets
    # k_1 = A^+ e_j / (d l1); the distal tendons, held, keep l1 k_1 + l2 k_2 = 0, so the tip
    # moves laterally by l1^2 / 2 k_1 + l1 l2 k_1 + l2^2 / 2 k_2 = (l1^2 + l1 l2) / 2 k_1
    l1, l2 = cdr.params.routing.segment_lengths
    d = cdr.params.routing.pitch_radii[0]
    a_mat = np.array([[math.cos(a), math.sin(a)] for a in cdr.params.routing.tendon_angles[0]])
    expect = (l1**2 + l1 * l2) / 2 * np.linalg.pinv(a_mat) / (d * l1)
    assert np.allclose(j_ad[:2, :3], expect, rtol=1e-12, atol=1e-12)
    assert np.allclose(j_ad[2], 0.0, atol=1e-12)


@pytest.mark.parametrize("tiny", [1e-300, 1e-200, 1e-100, 1e-30, 1e-12, 1e-8, 1e-5])
def test_no_nan_near_straight(cdr, tiny):
    rng = np.random.default_rng(RNG_SEED + 3)
    q = rng.uniform(-1, 1, 6) * tiny
    tip = np.asarray(cdr.kinematics(q)).ravel()
    j_ad = np.asarray(cdr.jacobian(q))
    assert np.all(np.isfinite(tip)) and np.all(np.isfinite(j_ad))
    # continuous at the straight configuration
    j0 = np.asarray(cdr.jacobian(np.zeros(6)))
    assert np.max(np.abs(j_ad - j0)) < 1e3 * tiny + 1e-12
    # the block's outputs (second derivatives through r_a_ddot) are finite there too
    b = cdr.block
    x = np.zeros(b.n_state)
    x[:6] = q
    x[6:12] = rng.uniform(-1, 1, 6) * 1e-2
    x[24:30] = rng.uniform(-1, 1, 6) * 1e-3
    y = np.asarray(b.output(0.0, x, np.zeros(6), q)).ravel()
    assert np.all(np.isfinite(y))


def test_common_mode_tendon_motion_does_not_move_tip(cdr):
    rng = np.random.default_rng(RNG_SEED + 4)
    q = random_tendons(rng, cdr.params, 1.0)
    shifted = q + np.r_[np.full(3, 1e-3), np.full(3, -2e-3)]
    # three tendons at 120 deg: the common mode is in the null space of A^T
    assert np.allclose(np.asarray(cdr.kinematics(q)), np.asarray(cdr.kinematics(shifted)),
                       atol=1e-15)


def test_backbone_ends_at_tip(cdr):
    rng = np.random.default_rng(RNG_SEED + 5)
    q = random_tendons(rng, cdr.params, 1.0)
    pts = np.asarray(cdr.backbone(q))
    assert pts.shape == (3, 2 * cdr.params.n_backbone_points + 1)
    assert np.allclose(pts[:, 0], 0.0)
    assert np.allclose(pts[:, -1], np.asarray(cdr.kinematics(q)).ravel(), atol=1e-15)
    # inextensible backbone: the polyline is never longer than the robot
    assert np.sum(np.linalg.norm(np.diff(pts, axis=1), axis=0)) <= 0.4 + 1e-12


@pytest.mark.parametrize(
    "cls, kwargs, match",
    [
        (TendonRouting, {"segment_lengths": (0.2, -0.1)}, "segment_lengths"),
        (TendonRouting, {"segment_lengths": ()}, "segment_lengths"),
        (TendonRouting, {"pitch_radii": (0.01, 0.0)}, "pitch_radii"),
        (TendonRouting, {"pitch_radii": (0.01,)}, "pitch_radii"),
        (TendonRouting, {"tendon_angles": ((0.0, math.pi), (0.0, 1.0, 2.0))}, "cannot bend"),
        (TendonRouting, {"tendon_angles": ((0.0, float("nan"), 2.0), (0.0, 1.0, 2.0))},
         "tendon_angles"),
        (TendonRouting, {"tendon_angles": ((0.0, 1.0, 2.0),)}, "tendon_angles"),
        (CdrParams, {"max_bend_angle": 4.0}, "max_bend_angle"),
        (CdrParams, {"phi_home": (0.0,) * 5}, "phi_home"),
        (CdrParams, {"routing": (0.2, 0.2)}, "TendonRouting"),
    ],
)
def test_bad_parameters_raise(cls, kwargs, match):
    with pytest.raises(ValueError, match=match):
        cls(**kwargs)


def test_routing_offsets_segments_and_masks():
    routing = TendonRouting(segment_lengths=(0.1, 0.3), pitch_radii=(0.01, 0.02),
                            tendon_angles=((0.0, math.pi / 2), (0.0, math.pi / 2, math.pi)))
    assert routing.tendon_segments == (1, 1, 2, 2, 2)
    assert routing.length == pytest.approx(0.4, abs=1e-15)
    r = routing.offsets()
    # distal tendons at the second segment's radius, all in the plane of the cross-section
    assert np.allclose(r[:, 2], [0.02, 0, 0], atol=1e-15)
    assert np.allclose(r[:, 1], [0, 0.01, 0], atol=1e-15)
    assert np.all(r[2] == 0)
    assert np.array_equal(routing.active(0), [1, 1, 1, 1, 1])
    assert np.array_equal(routing.active(1), [0, 0, 1, 1, 1])
    assert np.allclose(routing.straight_tendon_lengths(), [0.1, 0.1, 0.4, 0.4, 0.4],
                       atol=1e-15)
