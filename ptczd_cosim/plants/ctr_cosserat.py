"""The concentric tube robot with torsion: the bending-torsion Cosserat model, under a tip force.

The tubes, their actuators and the base frame are those of the torsionally rigid model
(:mod:`ptczd_cosim.plants.ctr`, :class:`~ptczd_cosim.plants.ctr.CtrParams`, ``phi = (alpha_1..N,
beta_1..N)``); here every tube also twists, with torsional stiffness
``G_i J_i = E_i I_i / (1 + nu)`` (``J = 2 I``, ``G = E / (2 (1 + nu))``). This is the model of
Rucker, Jones and Webster, "A geometrically exact model for externally loaded concentric-tube
continuum robots", IEEE T-RO 26(5), 2010, and of Dupont, Lock, Itkowitz and Butler, "Design and
control of concentric-tube robots", IEEE T-RO 26(2), 2010 (frictionless tubes, no shear or
extension, no clearance). The one thing to know: for strongly curved, long overlaps the
equilibrium is not unique and the robot *snaps*; the solver monitors the Jacobian of its
boundary conditions, and the plant block's ``status`` names a fold or a branch jump
(:data:`STATUS_MESSAGES`) instead of passing it off as a smooth step.

Notes
-----
Frames and unknowns (derivation in ``docs/theory.rst``, section "Concentric tubes that twist").
The reference frame ``R(s)`` is the material frame of tube 1 (the innermost, which reaches the
tip); tube ``i`` is rotated by ``theta_i = psi_i - psi_1`` about the common tangent and has
precurvature ``u_i^* = (0, kappa_i, 0)`` in its own frame on its precurved part (so that at
``theta = alpha`` it bends towards ``(cos alpha_i, sin alpha_i, 0)``, the convention of the rigid
model). With ``k_i = E_i I_i`` and the total moment ``m`` (base frame), the bending curvature of
the tubes present at ``s`` is

.. math::

    u_{xy} = \\frac{(R^T m)_{xy} + \\sum_i k_i R_z(\\theta_i) u^*_{i,xy}}{\\sum_i k_i},

and along ``s >= 0``

.. math::

    p' = R e_3, \\quad R' = R [u]_\\times, \\quad m' = -(R e_3) \\times F, \\quad
    \\theta_i' = u_{iz} - u_{1z}, \\quad
    G_i J_i u_{iz}' = k_i (u_{ix} u^*_{iy} - u_{iy} u^*_{ix}),

with ``u = (u_xy, u_1z)``, ``u_i = R_z(theta_i)^T u`` and ``F`` the force on the tip (the
internal force is ``F`` along the whole robot). A tube's torsion equation holds where it is
present; beyond its distal end its ``u_iz`` is held. Behind the constraint plane
(``beta_i <= s < 0``) each tube is straight and twists as a shaft, so
``psi_i(0) = alpha_i - beta_i u_iz(0)``. Boundary conditions: ``p(0) = 0``,
``R(0) = R_z(psi_1(0))``; at every tube's distal end ``u_iz = 0`` (no torsional moment); at the
tip ``(R^T m)_xy = 0``. The unknowns ``z = (u_1z(0) .. u_Nz(0), m_x(0), m_y(0) / sum k)`` (all in
1/m) are found by shooting: the transition points (tube ends, starts of the precurved parts,
clipped at 0) are ordered by the rigid model's sorting network
(:func:`~ptczd_cosim.plants.ctr.sort_network`), each of the ``2 N`` sections is integrated by
:attr:`CtrCosseratParams.steps_per_section` classical RK4 steps (one step a ``casadi.Function``,
a section a ``mapaccum`` of it, so the expression graph and its C stay small), and CasADi's
Newton root finder drives the residual to zero. The tip Jacobian is the implicit function
theorem at the solution, ``J = r_phi - r_z g_z^{-1} g_phi``, every partial by CasADi AD.

**Folds.** At a fold of the equilibrium branch ``g_z`` is singular. The solver reports
``rcond = 1 / (|g_z|_F |g_z^{-1}|_F)`` (in (0, 1/n]) and the sign of ``det g_z``: a continued
branch keeps the sign; a sign change means the solution passed a fold.

**Rigid limit.** As ``G J -> inf``, ``u_iz -> 0`` and ``theta_i = alpha_i - alpha_1``: the
bending curvature is the stiffness-weighted sum of the rigid model; the tests check both tips
to 1e-6 m with ``G J`` raised 1e6 times.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import ModelError
from .ctr import CtrParams, sort_network
from .model import check_finite, check_positive

__all__ = [
    "CtrCosseratParams",
    "CtrCosseratModel",
    "CtrSolution",
    "build_ctr_cosserat_model",
    "tip_position",
    "RESIDUAL_TOL",
    "FOLD_RCOND",
    "JUMP_TOL",
    "two_tube_critical_length",
    "BranchScan",
    "follow_branch",
]

#: Largest admissible residual of a solution (inf-norm of the boundary conditions, 1/m). Newton
#: stops at :attr:`CtrCosseratParams.newton_tol` (1e-12); 1e-9 trips only when it failed.
RESIDUAL_TOL = 1e-9
#: ``rcond`` of the boundary-condition Jacobian below which an equilibrium counts as near a fold.
#: Away from folds it is 0.05 .. 0.2 on the default tube set; it falls to 0 linearly in the
#: distance to the fold, so 0.01 leaves a margin of about a tenth of the way there.
FOLD_RCOND = 1e-2
#: Largest change of the solution (inf-norm, 1/m of twist rate or base moment per stiffness)
#: between the first-order prediction from the last step and the converged solution that still
#: counts as the continued branch; a snap moves the twist rates by several 1/m.
JUMP_TOL = 0.5
#: Most Newton solves the continuation of :meth:`CtrCosseratModel.solution` tries.
CONTINUATION_MAX_SOLVES = 60


@dataclass(frozen=True)
class CtrCosseratParams:
    """Tube set, torsional stiffness and solver settings of the compliant CTR.

    Parameters
    ----------
    tubes : CtrParams
        Tube geometry, material, home position and actuators: those of the rigid model.
    poisson_ratio : float
        nu, in (-1, 0.5]: ``G_i J_i = E_i I_i / (1 + nu)`` (thin-walled or solid round tube).
    torsional_stiffnesses : tuple of float or None
        ``G_i J_i`` (N m^2) of each tube, overriding the Poisson-ratio rule when given.
    steps_per_section : int
        RK4 steps on each of the ``2 N`` sections.
    newton_max_iter : int
        Iteration limit of the shooting root finder.
    newton_tol : float
        Residual (inf-norm, 1/m) at which Newton stops.
    """

    tubes: CtrParams = field(default=CtrParams())
    poisson_ratio: float = 0.3
    torsional_stiffnesses: tuple[float, ...] | None = None
    steps_per_section: int = 16
    newton_max_iter: int = 30
    newton_tol: float = 1e-12

    def __post_init__(self) -> None:
        if not isinstance(self.tubes, CtrParams):
            raise ValueError(f"tubes = {self.tubes!r}; expected a CtrParams")
        nu = check_finite("poisson_ratio", self.poisson_ratio, "")
        if not -1.0 < nu <= 0.5:
            raise ValueError(f"poisson_ratio = {nu}; expected a value in (-1, 0.5]")
        if self.torsional_stiffnesses is not None:
            if len(self.torsional_stiffnesses) != self.tubes.n_tubes:
                raise ValueError(
                    f"torsional_stiffnesses has {len(self.torsional_stiffnesses)} entries; "
                    f"expected {self.tubes.n_tubes} (one per tube, N m^2)")
            for i, v in enumerate(self.torsional_stiffnesses):
                check_positive(f"torsional_stiffnesses[{i}]", v, "N m^2")
        for name in ("steps_per_section", "newton_max_iter"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ValueError(f"{name} = {value!r}; expected an integer >= 1")
        check_positive("newton_tol", self.newton_tol, "1/m")

    @property
    def n_tubes(self) -> int:
        return self.tubes.n_tubes

    def bending_stiffness(self) -> tuple[float, ...]:
        """``E_i I_i``, N m^2."""
        t = self.tubes
        return tuple(e * i for e, i in zip(t.youngs_moduli, t.second_moments, strict=True))

    def torsional_stiffness(self) -> tuple[float, ...]:
        """``G_i J_i``, N m^2."""
        if self.torsional_stiffnesses is not None:
            return tuple(float(v) for v in self.torsional_stiffnesses)
        return tuple(k / (1.0 + self.poisson_ratio) for k in self.bending_stiffness())


@dataclass(frozen=True)
class CtrSolution:
    """One equilibrium of the compliant CTR (from :meth:`CtrCosseratModel.solve`).

    Attributes
    ----------
    r_tip : numpy.ndarray (3,)
        Tip position, m.
    jacobian : numpy.ndarray (3, 2 N)
        ``d r_tip / d phi`` (implicit function theorem).
    z : numpy.ndarray (N + 2,)
        Twist rates at s = 0 (1/m) and the base bending moment over the total stiffness (1/m).
    residual : float
        Inf-norm of the boundary conditions, 1/m.
    rcond : float
        Reciprocal Frobenius condition number of the boundary-condition Jacobian.
    det_sign : float
        Sign of its determinant (+1 on the branch that starts at the straight, untwisted robot).
    """

    r_tip: np.ndarray
    jacobian: np.ndarray
    z: np.ndarray
    residual: float
    rcond: float
    det_sign: float


@dataclass(frozen=True)
class CtrCosseratModel:
    """The CasADi functions of the compliant CTR (from :func:`build_ctr_cosserat_model`).

    With ``N`` tubes, ``phi`` (``2 N``), the tip force ``f`` (3, N, base frame) and the
    unknowns ``z`` (``N + 2``):

    Parameters
    ----------
    params : CtrCosseratParams
        What the functions were built from.
    step : casadi.Function
        ``(y, q) -> y_next``: one RK4 step of the state ``y = (p, R, m, theta, u_z)``
        with ``q = (h, present (N), curved (N), f (3))``.
    shoot : casadi.Function
        ``(z, phi, f) -> (g (N + 2), r_tip (3), points (3 x K))``: one integration base to tip.
    solve : casadi.Function
        ``(guess, [phi; f]) -> z``: Newton (``fast_newton``) on ``g``.
    linearise : casadi.Function
        ``(z, phi, f) -> (r_tip, J, dz_dphi, residual, rcond, det_g_z)`` at a given ``z``.
    tip : casadi.Function
        ``(phi, f, guess) -> (r_tip, J, z, residual, rcond, det_g_z)``: solve, then linearise.
    bc_jacobian : casadi.Function
        ``(z, phi, f) -> (g, g_z)``: the boundary conditions and their Jacobian (no inverse,
        so also at a fold).
    """

    params: CtrCosseratParams
    step: ca.Function
    shoot: ca.Function
    solve: ca.Function
    linearise: ca.Function
    tip: ca.Function
    bc_jacobian: ca.Function

    def solution(self, phi: Sequence[float], tip_force: Sequence[float] = (0.0, 0.0, 0.0),
                 guess: Sequence[float] | None = None) -> CtrSolution:
        """The equilibrium reached by Newton from ``guess`` (zeros: the untwisted robot), with
        continuation when the direct solve fails.

        The continuation starts from the tubes aligned with tube 1 and no load (where the
        untwisted robot is the solution) and turns the angles ``alpha_i - alpha_1`` and the tip
        force up together, in steps that double after a success and halve after a failure,
        each warm-started from the last solution. Where the equilibrium is not unique, the one
        found depends on that path.

        Raises
        ------
        ValueError
            ``phi`` or ``tip_force`` of the wrong length or not finite.
        ModelError
            No converged solution (the message gives the residual).
        """
        n = self.params.n_tubes
        a = _vector("phi", phi, 2 * n, "rad and m")
        f = _vector("tip_force", tip_force, 3, "N")
        z0 = np.zeros(n + 2) if guess is None else _vector("guess", guess, n + 2, "1/m")

        def attempt(lam, z):
            a_l = a.copy()
            a_l[:n] = a[0] + lam * (a[:n] - a[0])
            r, jac, zz, res, rcond, det = self.tip(a_l, lam * f, z)
            return [np.asarray(r, dtype=float).ravel(), np.asarray(jac, dtype=float),
                    np.asarray(zz, dtype=float).ravel(), float(res), float(rcond), float(det)]

        out = attempt(1.0, z0)
        if not out[3] <= RESIDUAL_TOL:
            lam, step, z = 0.0, 0.125, np.zeros(n + 2)
            for _ in range(CONTINUATION_MAX_SOLVES):
                trial = min(1.0, lam + step)
                o = attempt(trial, z)
                if o[3] <= RESIDUAL_TOL:
                    lam, z, out, step = trial, o[2], o, min(2 * step, 0.25)
                    if lam >= 1.0:
                        break
                else:
                    out, step = o, step / 2
        r, jac, z, res, rcond, det = out
        if not res <= RESIDUAL_TOL:
            raise ModelError(
                f"compliant CTR: shooting did not converge for phi = {a.tolist()} and tip force "
                f"{f.tolist()} N: residual {res:.3g} > {RESIDUAL_TOL:g} (1/m) after at "
                f"most {self.params.newton_max_iter} Newton iterations")
        return CtrSolution(r, jac, z, res, rcond, float(np.sign(det)))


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


def follow_branch(model: CtrCosseratModel, phis, tip_force: Sequence[float] = (0.0, 0.0, 0.0),
                  guess: Sequence[float] | None = None) -> BranchScan:
    """Follow the equilibrium from ``phis[0]`` along the path ``phis`` (K x 2 N) as the plant
    block does: Newton from the first-order prediction ``z + dz/dphi (phi_k - phi_{k-1})``; a
    point counts as a fold when the converged solution is more than :data:`JUMP_TOL` from the
    prediction, ``det g_z`` changes sign or ``rcond < FOLD_RCOND``.
    """
    phis = np.atleast_2d(np.asarray(phis, dtype=float))
    f = _vector("tip_force", tip_force, 3, "N")
    first = model.solution(phis[0], f, guess)
    z, phi_prev, det_prev = first.z, phis[0], None
    _, _, dz_dphi, *_ = model.linearise(z, phis[0], f)
    dz_dphi = np.asarray(dz_dphi, dtype=float)
    tips, rconds, dets, fold = [], [], [], None
    for k, phi in enumerate(phis):
        pred = z + dz_dphi @ (phi - phi_prev)
        z_new = np.asarray(model.solve(pred, np.r_[phi, f]), dtype=float).ravel()
        r, _, dz, res, rcond, det = model.linearise(z_new, phi, f)
        res, rcond, det = float(res), float(rcond), float(det)
        jumped = not res <= RESIDUAL_TOL or np.max(np.abs(z_new - pred)) > JUMP_TOL
        flipped = det_prev is not None and np.sign(det) != np.sign(det_prev)
        if fold is None and (jumped or flipped or rcond < FOLD_RCOND):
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


def _vector(name: str, values, n: int, unit: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float).ravel()
    if arr.size != n or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} = {values!r}; expected {n} finite numbers ({unit})")
    return arr


def build_ctr_cosserat_model(params: CtrCosseratParams | None = None) -> CtrCosseratModel:
    """Build the CasADi functions of the compliant CTR (see the module notes)."""
    return _build(CtrCosseratParams() if params is None else params)


def _rhs(params: CtrCosseratParams):
    """``(y, present, curved, f) -> y'`` of the module notes, as an SX function."""
    n = params.n_tubes
    k = params.bending_stiffness()
    gj = params.torsional_stiffness()
    kappa = params.tubes.precurvatures
    y = ca.SX.sym("y", 15 + 2 * n)
    present, curved, f = ca.SX.sym("present", n), ca.SX.sym("curved", n), ca.SX.sym("f", 3)
    rot = ca.reshape(y[3:12], 3, 3)
    m, theta, uz = y[12:15], y[15:15 + n], y[15 + n:15 + 2 * n]
    mb = ca.mtimes(rot.T, m)
    den, num_x, num_y = 0, mb[0], mb[1]
    for i in range(n):
        den = den + present[i] * k[i]
        w = present[i] * curved[i] * k[i] * kappa[i]
        num_x = num_x - w * ca.sin(theta[i])
        num_y = num_y + w * ca.cos(theta[i])
    # no tube present (a zero-length section past the tip): any curvature will do, 0 avoids 0/0
    safe = ca.if_else(den > 0, den, 1)
    ux, uy = num_x / safe, num_y / safe
    u = ca.vertcat(ux, uy, uz[0])
    tangent = rot[:, 2]
    d_theta, d_uz = [], []
    for i in range(n):
        d_theta.append(present[i] * (uz[i] - uz[0]))
        # u_i = R_z(theta_i)^T u: its x component times the precurvature
        uix = ca.cos(theta[i]) * ux + ca.sin(theta[i]) * uy
        d_uz.append(present[i] * curved[i] * k[i] * kappa[i] / gj[i] * uix)
    dy = ca.vertcat(tangent, ca.reshape(ca.mtimes(rot, _skew(u)), 9, 1),
                    -ca.cross(tangent, f), *d_theta, *d_uz)
    return ca.Function("ctr_cosserat_rhs", [y, present, curved, f], [dy])


def _skew(w):
    return ca.vertcat(ca.horzcat(0, -w[2], w[1]), ca.horzcat(w[2], 0, -w[0]),
                      ca.horzcat(-w[1], w[0], 0))


@functools.lru_cache(maxsize=8)
def _build(prm: CtrCosseratParams) -> CtrCosseratModel:
    n = prm.n_tubes
    tubes = prm.tubes
    ny = 15 + 2 * n
    k_total = float(sum(prm.bending_stiffness()))

    # --- one RK4 step and one section (a mapaccum of steps) --------------------------------
    rhs = _rhs(prm)
    ys, qs = ca.SX.sym("y", ny), ca.SX.sym("q", 1 + 2 * n + 3)
    hs, pres, curv, fs = qs[0], qs[1:1 + n], qs[1 + n:1 + 2 * n], qs[1 + 2 * n:]
    k1 = rhs(ys, pres, curv, fs)
    k2 = rhs(ys + hs / 2 * k1, pres, curv, fs)
    k3 = rhs(ys + hs / 2 * k2, pres, curv, fs)
    k4 = rhs(ys + hs * k3, pres, curv, fs)
    step = ca.Function("ctr_cosserat_step", [ys, qs], [ys + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)],
                       ["y", "q"], ["y_next"])
    n_steps = int(prm.steps_per_section)
    section = step.mapaccum("ctr_cosserat_section", n_steps)

    # --- shooting from the base to the tip -----------------------------------------------
    z, phi, f = ca.MX.sym("z", n + 2), ca.MX.sym("phi", 2 * n), ca.MX.sym("f", 3)
    alpha, beta = phi[:n], phi[n:]
    ends = [ca.fmax(0, beta[i] + tubes.lengths[i]) for i in range(n)]
    starts = [ca.fmax(0, beta[i] + tubes.lengths[i] - tubes.curved_lengths[i]) for i in range(n)]
    points = sort_network([0 * beta[0], *starts, *ends])
    gj = prm.torsional_stiffness()
    # the unknowns are the tubes' torques and the base bending moment per total stiffness
    uz0 = ca.vertcat(*[z[i] * k_total / gj[i] for i in range(n)])
    psi0 = [alpha[i] - beta[i] * uz0[i] for i in range(n)]
    c1, s1 = ca.cos(psi0[0]), ca.sin(psi0[0])
    rot0 = ca.vertcat(ca.horzcat(c1, -s1, 0), ca.horzcat(s1, c1, 0), ca.horzcat(0, 0, 1))
    # base moment: bending part from the unknowns, torsional part the tubes' torques
    m0 = ca.mtimes(rot0, ca.vertcat(k_total * z[n], k_total * z[n + 1],
                                    sum(gj[i] * uz0[i] for i in range(n))))
    y = ca.vertcat(ca.MX.zeros(3), ca.reshape(rot0, 9, 1), m0,
                   ca.vertcat(*[psi0[i] - psi0[0] for i in range(n)]), uz0)
    backbone = [y[:3]]
    for j in range(len(points) - 1):
        length = points[j + 1] - points[j]
        mid = 0.5 * (points[j] + points[j + 1])
        present = ca.vertcat(*[ca.if_else(mid < ends[i], 1, 0) for i in range(n)])
        curved = ca.vertcat(*[present[i] * ca.if_else(mid > starts[i], 1, 0) for i in range(n)])
        q = ca.vertcat(length / n_steps, present, curved, f)
        traj = section(y, ca.repmat(q, 1, n_steps))
        backbone.append(traj[:3, :])
        y = traj[:, -1]
    rot_tip = ca.reshape(y[3:12], 3, 3)
    mb_tip = ca.mtimes(rot_tip.T, y[12:15])
    g = ca.vertcat(*[gj[i] / k_total * y[15 + n + i] for i in range(n)], mb_tip[:2] / k_total)
    r_tip = y[:3]
    shoot = ca.Function("ctr_cosserat_shoot", [z, phi, f], [g, r_tip, ca.horzcat(*backbone)],
                        ["z", "phi", "f"], ["g", "r_tip", "points"])

    # --- Newton and the implicit-function linearisation ----------------------------------
    theta = ca.MX.sym("theta", 2 * n + 3)
    residual = ca.Function("ctr_cosserat_residual", [z, theta],
                           [shoot(z, theta[:2 * n], theta[2 * n:])[0]])
    solve = ca.rootfinder("ctr_cosserat_newton", "fast_newton", residual,
                          {"abstol": prm.newton_tol, "abstolStep": 0.0,
                           "max_iter": prm.newton_max_iter, "error_on_fail": False})
    g_s, r_s, _ = shoot(z, phi, f)
    gr = ca.vertcat(g_s, r_s)
    jac_fun = ca.Function("ctr_cosserat_jac", [z, phi, f],
                          [gr, ca.jacobian(gr, z), ca.jacobian(gr, phi)])
    vals, jz, jp = jac_fun(z, phi, f)
    nz = n + 2
    g_z, r_z, g_p, r_p = jz[:nz, :], jz[nz:, :], jp[:nz, :], jp[nz:, :]
    g_z_inv = ca.solve(g_z, ca.DM.eye(nz))
    dz_dphi = -ca.mtimes(g_z_inv, g_p)
    jac = r_p + ca.mtimes(r_z, dz_dphi)
    res = ca.norm_inf(vals[:nz])
    # NaN propagates through the sum of squares (norm_inf drops it in some CasADi versions)
    res = ca.if_else(ca.sumsqr(vals[:nz]) >= 0, res, np.inf)
    rcond = 1.0 / (ca.norm_fro(g_z) * ca.norm_fro(g_z_inv))
    det = ca.det(g_z)
    linearise = ca.Function("ctr_cosserat_linearise", [z, phi, f],
                            [vals[nz:], jac, dz_dphi, res, rcond, det],
                            ["z", "phi", "f"],
                            ["r_tip", "J", "dz_dphi", "residual", "rcond", "det_g_z"])
    guess = ca.MX.sym("guess", nz)
    z_sol = solve(guess, ca.vertcat(phi, f))
    lin = linearise(z_sol, phi, f)
    tip = ca.Function("ctr_cosserat_tip", [phi, f, guess],
                      [lin[0], lin[1], z_sol, lin[3], lin[4], lin[5]],
                      ["phi", "f", "guess"], ["r_tip", "J", "z", "residual", "rcond", "det_g_z"])
    bc_jacobian = ca.Function("ctr_cosserat_bc_jacobian", [z, phi, f], [vals[:nz], g_z],
                              ["z", "phi", "f"], ["g", "g_z"])
    return CtrCosseratModel(prm, step, shoot, solve, linearise, tip, bc_jacobian)


def tip_position(phi: Sequence[float], tip_force: Sequence[float] = (0.0, 0.0, 0.0),
                 params: CtrCosseratParams | None = None) -> np.ndarray:
    """Tip position of the compliant CTR, m, in the base frame of the rigid model.

    Parameters
    ----------
    phi : sequence of float
        ``(alpha_1..alpha_N [rad], beta_1..beta_N [m])``, the rigid model's actuators.
    tip_force : sequence of 3 float
        Force on the tip, N, base frame.
    params : CtrCosseratParams or None
        The default tube set when None.

    Returns
    -------
    numpy.ndarray (3,)
        The tip of the equilibrium Newton reaches from the untwisted robot (where the
        equilibrium is not unique, one of them; :meth:`CtrCosseratModel.solution` gives its
        fold measures).

    Raises
    ------
    ValueError
        ``phi`` or ``tip_force`` malformed.
    ModelError
        An inadmissible actuation (the rigid model's constraints), or no converged solution.
    """
    prm = CtrCosseratParams() if params is None else params
    _check_actuation(prm, phi)
    return build_ctr_cosserat_model(prm).solution(phi, tip_force).r_tip


def _check_actuation(prm: CtrCosseratParams, phi) -> np.ndarray:
    """``phi`` checked against the rigid model's actuation constraints (ModelError names one)."""
    from .ctr import ctr_constraint_messages, ctr_constraints

    n = prm.n_tubes
    a = _vector("phi", phi, 2 * n, "rad and m")
    g = np.asarray(ctr_constraints(prm.tubes, ca.DM(a)), dtype=float).ravel()
    for gi, msg in zip(g, ctr_constraint_messages(n), strict=True):
        if gi < -1e-9:
            raise ModelError(f"compliant CTR: {msg} (violated by {-gi:.3g} m); phi = {a.tolist()}")
    return a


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

    that is ``tan(lambda) = 1 / (l_e sqrt(c))``, ``lambda = pi / 2`` without transmission (Dupont et al. 2010, sec. IV; the same form
    with transmission in Gilbert, Hendrick and Webster, "Elastic stability of concentric tube
    robots: a stability measure and design test", IEEE T-RO 32(1), 2016). Lengths are in m,
    stiffnesses in N m^2, curvatures in 1/m. With transmission the transmissions are taken
    fixed while ``L`` varies (pass the ones of the configuration and solve again if they
    depend on ``L``).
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
