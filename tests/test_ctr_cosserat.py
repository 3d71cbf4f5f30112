"""The compliant (bending-torsion) CTR against closed forms, the rigid model, finite differences
and an independent collocation solution (``support/ctr_torsion_bvp.py``)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.optimize import brentq
from support.ctr_torsion_bvp import solve_compliant_ctr

from ptczd_cosim.errors import ModelError
from ptczd_cosim.plants.ctr import CtrParams, build_ctr
from ptczd_cosim.plants.ctr_cosserat import (
    CtrCosseratParams,
    build_ctr_cosserat_model,
    tip_position,
)
from ptczd_cosim.plants.ctr_stability import follow_branch, two_tube_critical_length

warnings.filterwarnings("ignore", category=FutureWarning, module="casadi")

#: configurations across the workspace (alpha rad, beta m) whose equilibrium is unique: the
#: precurved parts of tubes 1 and 2 overlap by 4 to 24 mm; each is checked by multi-start below
UNIQUE = (
    (-0.03, -2.354, -0.121, -0.155, -0.15, -0.038),
    (2.713, -1.609, -2.218, -0.16, -0.155, -0.027),
    (1.029, 2.365, 1.153, -0.135, -0.12, -0.018),
    (-0.811, -0.045, -0.309, -0.24, -0.22, -0.076),
    (0.108, -2.217, -2.009, -0.109, -0.106, -0.017),
    (-1.78, -2.473, 1.913, -0.157, -0.149, -0.045),
    (-0.451, 0.258, -2.358, -0.229, -0.218, -0.065),
    (-1.85, -1.998, -1.428, -0.229, -0.218, -0.076),
    (-1.59, -1.306, -0.491, -0.141, -0.129, -0.042),
    (-0.254, -1.011, 2.434, -0.204, -0.197, -0.069),
    (3.01, -1.215, -1.99, -0.186, -0.174, -0.028),
    (0.859, 0.289, 2.965, -0.21, -0.205, -0.075),
)
#: tip forces (N, base frame) on three of them
FORCES = {2: (0.03, -0.02, 0.01), 7: (0.03, -0.02, 0.01), 10: (-0.02, 0.03, -0.05)}
#: the issue's measure: compliant model and the independent solution within 0.1 mm; both
#: discretisations are far finer (RK4 error ~1e-6 m, collocation tolerance 1e-6)
INDEPENDENT_TOL = 1e-4


@pytest.fixture(scope="module")
def model():
    return build_ctr_cosserat_model()


def _stiff_params(factor=1e6):
    base = CtrCosseratParams()
    return CtrCosseratParams(torsional_stiffnesses=tuple(factor * g
                                                         for g in base.torsional_stiffness()))


@pytest.mark.parametrize("phi", [UNIQUE[0], UNIQUE[5], CtrParams().default_home(),
                                 (0.0, -2.001, 2.321, -0.235, -0.199, -0.1)])
def test_rigid_limit(phi):
    # G J raised 1e6 times: the twist is 1e-6 of the compliant one (radians of 1e-1 .. 1), and
    # the RK4 error of 16 steps per section is ~2e-7 m against the rigid model's exact arcs
    rigid = build_ctr().tip(phi)
    assert np.linalg.norm(tip_position(phi, params=_stiff_params()) - rigid) < 1e-6


def test_single_tube_free_shape():
    # one precurved tube alone carries no torsion: straight, then a circular arc of curvature
    # kappa towards (cos alpha, sin alpha); RK4 error of 16 steps on 1 rad of arc ~1e-8 m
    kappa, alpha, beta = 10.0, 0.7, -0.05
    tubes = CtrParams(lengths=(0.3,), curved_lengths=(0.1,), youngs_moduli=(60e9,),
                      second_moments=(0.1e-12,), precurvatures=(kappa,), phi_home=(0.0, -0.1))
    tip = tip_position((alpha, beta), params=CtrCosseratParams(tubes=tubes))
    straight, arc = 0.3 + beta - 0.1, 0.1
    lateral = (1 - math.cos(kappa * arc)) / kappa
    expected = (lateral * math.cos(alpha), lateral * math.sin(alpha),
                straight + math.sin(kappa * arc) / kappa)
    assert np.allclose(tip, expected, atol=1e-7, rtol=0)


@pytest.mark.parametrize("kappas, alphas", [((4.0, 4.0), (0.3, 0.3 + math.pi)),
                                            ((4.0, -4.0), (0.3, 0.3))])
def test_opposite_curvature_pair_cancels(kappas, alphas):
    # equal stiffness, opposite curvature, fully overlapped over 100 mm (below this pair's fold
    # length, checked): the pair is straight and untwisted; exact up to round-off
    tubes = CtrParams(lengths=(0.3, 0.2), curved_lengths=(0.1, 0.1), youngs_moduli=(60e9, 60e9),
                      second_moments=(0.2e-12, 0.2e-12), precurvatures=kappas,
                      phi_home=(0.0, 0.0, -0.2, -0.1))
    prm = CtrCosseratParams(tubes=tubes)
    tip = tip_position((*alphas, -0.2, -0.1), params=prm)
    k = 60e9 * 0.2e-12
    assert 0.1 < two_tube_critical_length(k, k, 4.0, 4.0, k / 1.3, k / 1.3, 0.1, 0.0)
    assert np.allclose(tip, (0.0, 0.0, 0.1), atol=1e-12, rtol=0)


@pytest.mark.parametrize("index", [0, 10])
def test_jacobian_against_central_differences(model, index):
    phi = np.array(UNIQUE[index])
    force = FORCES.get(index, (0.0, 0.0, 0.0))
    sol = model.solution(phi, force)
    fd = np.zeros((3, 6))
    for j in range(6):
        # 1e-6 rad or m: truncation ~1e-12 relative, round-off ~1e-16 / 1e-6 of 0.2 m
        d = np.zeros(6)
        d[j] = 1e-6
        fd[:, j] = (model.solution(phi + d, force, sol.z).r_tip
                    - model.solution(phi - d, force, sol.z).r_tip) / 2e-6
    # 1e-6 m/rad or m/m: the finite-difference error above, with margin
    assert np.max(np.abs(sol.jacobian - fd)) < 1e-6


def test_two_tube_fold_matches_closed_form():
    """Tubes 1 and 2 of the default set, precurved over the same length L from the constraint
    plane to their common end, straight transmissions 0.5 - L and 0.4 - L behind it, rotated
    pi apart: the solver's boundary-condition Jacobian at the symmetric (straight-bending,
    untwisted) equilibrium becomes singular at the closed-form bifurcation length."""
    d = CtrParams()
    tubes = CtrParams(lengths=(0.5, 0.4), curved_lengths=(0.3, 0.3),
                      youngs_moduli=d.youngs_moduli[:2], second_moments=d.second_moments[:2],
                      precurvatures=d.precurvatures[:2], phi_home=(0.0, 0.0, -0.49, -0.39))
    prm = CtrCosseratParams(tubes=tubes)
    model = build_ctr_cosserat_model(prm)
    k, gj = prm.bending_stiffness(), prm.torsional_stiffness()

    def phi(length, spread=math.pi):
        return np.array([0.0, spread, length - 0.5, length - 0.4])

    def det(length):
        g, g_z = model.bc_jacobian(np.zeros(4), phi(length), np.zeros(3))
        assert np.max(np.abs(np.asarray(g))) < 1e-12  # the symmetric equilibrium solves
        return float(np.linalg.det(np.asarray(g_z)))

    solver_fold = brentq(det, 1e-3, 3e-2, xtol=1e-12)
    closed = brentq(lambda L: L - two_tube_critical_length(
        k[0], k[1], d.precurvatures[0], d.precurvatures[1], gj[0], gj[1], 0.5 - L, 0.4 - L),
        1e-4, 0.1, xtol=1e-12)
    assert abs(solver_fold / closed - 1) < 0.02  # the 2 %
    # following the branch over a full relative turn: no fold below, a fold above
    below = follow_branch(model, [phi(0.9 * closed, a) for a in np.linspace(0, 2 * np.pi, 73)])
    above = follow_branch(model, [phi(1.2 * closed, a) for a in np.linspace(0, 2 * np.pi, 73)])
    assert below.holds and not above.holds


def test_no_transmission_threshold_is_pi_over_two():
    k1, k2, gj1, gj2 = 1.0, 2.0, 0.8, 1.5
    c = k1 * k2 * 3.0 * 5.0 / (k1 + k2) * (1 / gj1 + 1 / gj2)
    assert two_tube_critical_length(k1, k2, 3.0, 5.0, gj1, gj2) * math.sqrt(c) == \
        pytest.approx(math.pi / 2, rel=1e-12)


def _check_unique(model, phi, force):
    """Newton from 12 seeded guesses of the twist: every converged solution is the same."""
    sol = model.solution(phi, force)
    rng = np.random.default_rng(1)
    converged = 0
    for g in rng.normal(scale=0.6, size=(12, 5)):
        g[3:] = 0.0
        r, _, _, res, _, _ = model.tip(phi, force, g)
        if float(res) <= 1e-9:
            converged += 1
            assert np.linalg.norm(np.asarray(r).ravel() - sol.r_tip) < 1e-9
    assert converged >= 2
    return sol


def _against_independent(model, index):
    phi, force = UNIQUE[index], FORCES.get(index, (0.0, 0.0, 0.0))
    sol = _check_unique(model, phi, force)
    prm = model.params
    other = solve_compliant_ctr(prm.tubes, prm.torsional_stiffness(), phi, force, nodes=20,
                                tol=1e-6)
    assert np.linalg.norm(sol.r_tip - other) < INDEPENDENT_TOL


def test_against_independent_solution_one(model):
    _against_independent(model, 0)


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(UNIQUE)))
def test_against_independent_solution(model, index):
    _against_independent(model, index)


def test_bad_input():
    with pytest.raises(ValueError, match="tip_force"):
        tip_position(UNIQUE[0], (1.0, 2.0))
    with pytest.raises(ValueError, match="phi"):
        tip_position((0.0, 1.0))
    with pytest.raises(ModelError, match="beta_1 <= beta_2"):
        tip_position((0, 0, 0, -0.1, -0.2, -0.05))


@pytest.mark.parametrize("kwargs, match", [
    ({"poisson_ratio": 0.7}, r"poisson_ratio = 0.7; expected a value in \(-1, 0.5\]"),
    ({"poisson_ratio": -1.0}, r"poisson_ratio = -1.0; expected a value in \(-1, 0.5\]"),
    ({"poisson_ratio": float("nan")}, "poisson_ratio"),
    ({"torsional_stiffnesses": (1e-3, 0.0, 1e-2)}, r"torsional_stiffnesses\[1\]"),
    ({"torsional_stiffnesses": (1e-3, 1e-2, -1.0)}, r"torsional_stiffnesses\[2\]"),
    ({"torsional_stiffnesses": (1e-3, 1e-2)}, "expected 3"),
    ({"steps_per_section": 0}, "steps_per_section"),
])
def test_bad_torsion_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CtrCosseratParams(**kwargs)
