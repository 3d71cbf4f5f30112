"""Where the compliant concentric tube robot is stable: folds, the two-tube closed form and a
stability map over the actuator space.

A configuration of the compliant CTR (:mod:`ptczd_cosim.plants.ctr_cosserat`) is *snap-free*
along a motion when the equilibrium continued along it never reaches a fold (the
boundary-condition Jacobian stays regular, its determinant keeps its sign and Newton never
leaves the first-order prediction of the branch): :func:`follow_branch`. For two tubes the
fold has a closed form (:func:`two_tube_critical_length`). :func:`stability_map` follows the
branch over a full turn of tube 1 relative to tubes 2 and 3 at each translation of a grid, the
map of ``docs/guide/ctr_torsion.rst``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ModelError
from .ctr_cosserat import (
    FOLD_RCOND,
    JUMP_TOL,
    RESIDUAL_TOL,
    CtrCosseratModel,
    _vector,
    branch_distance,
)
from .model import check_positive

__all__ = ["BranchScan", "follow_branch", "two_tube_critical_length", "StabilityMap",
           "stability_map", "rotation_sweep", "equilibria", "MULTISTART_GUESSES",
           "DISTINCT_TIP", "REFINEMENTS"]

#: Newton starts of :func:`equilibria`: seeded normal guesses of the torque unknowns
#: (standard deviation 0.6, i.e. twist rates up to ~30 1/m in the soft inner tube), base
#: moments zero
MULTISTART_GUESSES = 24
#: two equilibria are distinct when their tips are farther apart than this, m
DISTINCT_TIP = 1e-6


@dataclass(frozen=True)
class BranchScan:
    """The equilibrium branch followed along a path of actuations (:func:`follow_branch`).

    Attributes
    ----------
    holds : bool
        Every point solved on the continued branch (no jump, no sign change of ``det g_z``)
        with ``rcond >= FOLD_RCOND``: the path stays away from folds.
    r_tip : numpy.ndarray (K, 3)
        Tip along the path, m (NaN after a failed solve).
    rcond : numpy.ndarray (K,)
        Fold measure at every point.
    det_g_z : numpy.ndarray (K,)
        Determinant of the boundary-condition Jacobian at every point.
    first_fold : int or None
        Index of the first point where the branch folded (a jump, a sign change or
        ``rcond < FOLD_RCOND``), None when it held.
    detail : str
        One line for the record.
    """

    holds: bool
    r_tip: np.ndarray
    rcond: np.ndarray
    det_g_z: np.ndarray
    first_fold: int | None
    detail: str


#: Halvings of a step whose solution left the prediction before it counts as a jump
#: (:func:`follow_branch`): a steep but smooth branch is followed in up to 16 sub-steps, a snap
#: stays a jump however short the step
REFINEMENTS = 4


def _continued(model, f, z, phi_prev, dz_dphi, phi, depth):
    """Newton from the prediction at ``phi``; on a jump the step is halved (``depth`` times).
    Returns ``(z, linearisation, continued)``."""
    pred = z + dz_dphi @ (phi - phi_prev)
    z_new = np.asarray(model.solve(pred, np.r_[phi, f]), dtype=float).ravel()
    lin = model.linearise(z_new, phi, f)
    ok = (float(lin[3]) <= RESIDUAL_TOL
          and float(branch_distance(model.params, z_new - pred)) <= JUMP_TOL)
    if ok or depth == 0:
        return z_new, lin, ok
    mid = 0.5 * (phi_prev + phi)
    z_mid, lin_mid, ok_mid = _continued(model, f, z, phi_prev, dz_dphi, mid, depth - 1)
    if not ok_mid:
        return z_mid, lin_mid, False
    return _continued(model, f, z_mid, mid, np.asarray(lin_mid[2], dtype=float), phi,
                      depth - 1)


def follow_branch(model: CtrCosseratModel, phis, tip_force: Sequence[float] = (0.0, 0.0, 0.0),
                  guess: Sequence[float] | None = None) -> BranchScan:
    """Follow the equilibrium from ``phis[0]`` along the path ``phis`` (K x 2 N) as the plant
    block does: Newton from the first-order prediction ``z + dz/dphi (phi_k - phi_{k-1})``; a
    step whose solution is more than :data:`JUMP_TOL` (in
    :func:`~ptczd_cosim.plants.ctr_cosserat.branch_distance`) from the prediction is halved up
    to :data:`REFINEMENTS` times; a point counts as a fold when the jump remains, ``det g_z``
    changes sign or ``rcond < FOLD_RCOND``.
    """
    phis = np.atleast_2d(np.asarray(phis, dtype=float))
    f = _vector("tip_force", tip_force, 3, "N")
    first = model.solution(phis[0], f, guess)
    z, phi_prev, det_prev = first.z, phis[0], None
    dz_dphi = np.asarray(model.linearise(z, phis[0], f)[2], dtype=float)
    tips, rconds, dets, fold = [], [], [], None
    for k, phi in enumerate(phis):
        z_new, lin, continued = _continued(model, f, z, phi_prev, dz_dphi, phi, REFINEMENTS)
        r, _, dz, res, rcond, det, _ = lin
        res, rcond, det = float(res), float(rcond), float(det)
        flipped = det_prev is not None and np.sign(det) != np.sign(det_prev)
        if fold is None and (not continued or flipped or rcond < FOLD_RCOND):
            fold = k
        tips.append(np.asarray(r, dtype=float).ravel() if res <= RESIDUAL_TOL
                    else np.full(3, np.nan))
        rconds.append(rcond)
        dets.append(det)
        if res <= RESIDUAL_TOL:
            z, phi_prev, det_prev, dz_dphi = z_new, phi, det, np.asarray(dz, dtype=float)
    rc = np.asarray(rconds)
    detail = (f"{len(phis)} points: smallest rcond {np.nanmin(rc):.3g}, "
              + ("no fold" if fold is None else f"fold at point {fold}"))
    return BranchScan(fold is None, np.asarray(tips), rc, np.asarray(dets), fold, detail)


def two_tube_critical_length(k1: float, k2: float, kappa1: float, kappa2: float, gj1: float,
                             gj2: float, transmission1: float = 0.0,
                             transmission2: float = 0.0) -> float:
    """Overlap length (m) at which two fully overlapping constant-curvature tubes bifurcate.

    Two tubes precurved over the same length ``L`` from the constraint plane to their common
    end, with straight transmissions of ``l_1``, ``l_2`` (m) behind the plane. Their relative
    twist obeys ``theta'' = c sin(theta)`` with
    ``c = k_1 k_2 kappa_1 kappa_2 / (k_1 + k_2) (1 / G_1 J_1 + 1 / G_2 J_2)``,
    ``theta'(L) = 0`` and ``theta(0) - l_e theta'(0) = alpha_2 - alpha_1`` with
    ``l_e = (l_1 G_2 J_2 + l_2 G_1 J_1) / (G_1 J_1 + G_2 J_2)``. The equilibrium at
    ``alpha_2 - alpha_1 = pi`` loses stability (the branch folds) at the first root of

    .. math:: \\lambda \\tan\\lambda = L / l_e, \\qquad \\lambda = L \\sqrt{c},

    that is ``tan(lambda) = 1 / (l_e sqrt(c))``, ``lambda = pi / 2`` without transmission
    (Dupont et al. 2010, sec. IV; the same form with transmission in Gilbert, Hendrick and
    Webster, "Elastic stability of concentric tube robots: a stability measure and design
    test", IEEE T-RO 32(1), 2016). Lengths are in m, stiffnesses in N m^2, curvatures in 1/m.
    With transmission the transmissions are taken fixed while ``L`` varies (pass the ones of
    the configuration and solve again if they depend on ``L``).
    """
    for name, v in (("k1", k1), ("k2", k2), ("gj1", gj1), ("gj2", gj2)):
        check_positive(name, v, "N m^2")
    c = k1 * k2 * kappa1 * kappa2 / (k1 + k2) * (1.0 / gj1 + 1.0 / gj2)
    if not c > 0:
        raise ValueError(f"kappa1 * kappa2 = {kappa1 * kappa2}; expected > 0 (tubes that bend "
                         "against each other at alpha_2 - alpha_1 = pi)")
    le = (transmission1 * gj2 + transmission2 * gj1) / (gj1 + gj2)
    if le < 0:
        raise ValueError(f"transmission lengths {transmission1}, {transmission2} m; expected >= 0")
    # lambda tan(lambda) = L / l_e with L = lambda / sqrt(c) is tan(lambda) = 1 / (l_e sqrt(c))
    root_c = math.sqrt(c)
    return math.atan2(1.0, le * root_c) / root_c


def equilibria(model: CtrCosseratModel, phi: Sequence[float],
               tip_force: Sequence[float] = (0.0, 0.0, 0.0),
               guesses: int = MULTISTART_GUESSES, seed: int = 0) -> np.ndarray:
    """The distinct equilibria Newton finds at ``phi`` from seeded guesses (multi-start): their
    tips, m, shape (K, 3). More than one: the equilibrium is not unique there."""
    n = model.params.n_tubes
    a = _vector("phi", phi, 2 * n, "rad and m")
    f = _vector("tip_force", tip_force, 3, "N")
    g = np.random.default_rng(seed).normal(scale=0.6, size=(guesses, n + 2))
    g[:, n:] = 0.0
    tips: list[np.ndarray] = []
    for guess in g:
        r, _, _, res, _, _ = model.tip(a, f, guess)
        if float(res) <= RESIDUAL_TOL:
            r = np.asarray(r, dtype=float).ravel()
            if all(np.linalg.norm(r - q) > DISTINCT_TIP for q in tips):
                tips.append(r)
    return np.asarray(tips).reshape(-1, 3)


def rotation_sweep(phi: Sequence[float], n_tubes: int, samples: int = 73) -> np.ndarray:
    """Actuations that turn tube 1 once around (``alpha_1 + [0, 2 pi]``), the rest fixed."""
    phi = np.asarray(phi, dtype=float)
    out = np.repeat(phi[None, :], samples, axis=0)
    out[:, 0] = phi[0] + np.linspace(0.0, 2 * math.pi, samples)
    return out


@dataclass(frozen=True)
class StabilityMap:
    """Snap-free translations of the compliant CTR (:func:`stability_map`).

    Attributes
    ----------
    overlap : numpy.ndarray (I,)
        Overlap of the precurved parts of tubes 1 and 2, m (the grid's first axis).
    beta_3 : numpy.ndarray (J,)
        Translation of tube 3, m (the second axis).
    stable : numpy.ndarray (I, J) of bool
        The branch held over a full turn of tube 1 (no fold, :func:`follow_branch`).
    min_rcond : numpy.ndarray (I, J)
        Smallest fold measure over that turn.
    spread : tuple of float
        ``alpha_2, alpha_3`` of the map, rad.
    n_equilibria : numpy.ndarray (I, J) of int
        Most distinct equilibria :func:`equilibria` finds at four rotations of tube 1 (0,
        pi/2, pi, 3 pi/2); 1: unique there (0: inadmissible).
    """

    overlap: np.ndarray
    beta_3: np.ndarray
    stable: np.ndarray
    min_rcond: np.ndarray
    spread: tuple[float, float]
    n_equilibria: np.ndarray


def stability_map(model: CtrCosseratModel, overlaps: Sequence[float], beta_3s: Sequence[float],
                  beta_1: float = -0.16, spread: tuple[float, float] = (0.0, 0.0),
                  samples: int = 37) -> StabilityMap:
    """Follow the branch over a full turn of tube 1 at every point of a translation grid, and
    count the equilibria there (:func:`equilibria` at four rotations of tube 1).

    Tube 1's base stays at ``beta_1`` (m); tube 2 is placed so that its end lies ``overlap``
    (m) beyond the start of tube 1's precurved part (the overlap of the two precurved parts),
    tube 3 at each ``beta_3``; ``alpha_2, alpha_3 = spread``. Points whose translations are
    inadmissible (:func:`~ptczd_cosim.plants.ctr.ctr_constraints`) are marked unstable with
    ``min_rcond`` NaN.
    """
    from .ctr import ctr_constraints

    tubes = model.params.tubes
    lengths, curved = tubes.lengths, tubes.curved_lengths
    overlaps, beta_3s = np.asarray(overlaps, float), np.asarray(beta_3s, float)
    stable = np.zeros((overlaps.size, beta_3s.size), dtype=bool)
    rcond = np.full(stable.shape, np.nan)
    count = np.zeros(stable.shape, dtype=int)
    for i, ov in enumerate(overlaps):
        start_1 = beta_1 + lengths[0] - curved[0]
        beta_2 = start_1 + ov - lengths[1]
        for j, b3 in enumerate(beta_3s):
            phi = np.array([0.0, *spread, beta_1, beta_2, b3])
            if np.min(np.asarray(ctr_constraints(tubes, phi))) < 0:
                continue
            try:
                scan = follow_branch(model, rotation_sweep(phi, 3, samples))
            except ModelError:  # no solution at the start: not snap-free
                continue
            stable[i, j] = scan.holds
            rcond[i, j] = float(np.nanmin(scan.rcond))
            count[i, j] = max(len(equilibria(model, phi + [a, 0, 0, 0, 0, 0]))
                              for a in (0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi))
    return StabilityMap(overlaps, beta_3s, stable, rcond, tuple(float(v) for v in spread),
                        count)
