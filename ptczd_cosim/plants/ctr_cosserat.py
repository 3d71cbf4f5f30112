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
Frames and unknowns (the guide page is ``docs/guide/ctr_torsion.rst``).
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
    "build_ctr_cosserat",
    "branch_distance",
    "STATUS_MESSAGES",
    "CONTINUATION_MAX_SOLVES",
    "PLANT_SUBSTEPS",
]

#: Largest admissible residual of a solution (inf-norm of the boundary conditions, 1/m). Newton
#: stops at :attr:`CtrCosseratParams.newton_tol` (1e-12); 1e-9 trips only when it failed.
RESIDUAL_TOL = 1e-9
#: ``rcond`` of the boundary-condition Jacobian below which an equilibrium counts as near a fold.
#: Away from folds it is 0.05 .. 0.2 on the default tube set; it falls to 0 linearly in the
#: distance to the fold, so 0.01 leaves a margin of about a tenth of the way there.
FOLD_RCOND = 1e-2
#: Largest distance (:func:`branch_distance`: inf-norm of the twist rates ``u_iz(0)`` in 1/m
#: and of the base moment per total stiffness in 1/m) between the first-order prediction from
#: the last step and the converged solution that still counts as the continued branch; a snap
#: moves tube 1's twist rate by several 1/m, a 10 ms step of the plant by far less than 0.01.
JUMP_TOL = 0.5
#: RK4 steps of the motor loops per communication step of the default plant: at the compliant
#: scenarios' 10 ms step, 0.1 ms, the internal step of the rigid plant (10 steps at 1 ms)
PLANT_SUBSTEPS = 100
#: Most Newton solves the continuation of :meth:`CtrCosseratModel.solution` tries.
CONTINUATION_MAX_SOLVES = 60


@dataclass(frozen=True)
class CtrCosseratParams:
    """Tube set, torsional stiffness and solver settings of the compliant CTR.

    Parameters
    ----------
    tubes : CtrParams
        Tube geometry, material, home position and actuators: those of the rigid model, with
        :data:`PLANT_SUBSTEPS` motor RK4 steps per communication step (for the 10 ms step of
        the compliant scenarios).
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

    tubes: CtrParams = field(default=CtrParams(n_substeps=PLANT_SUBSTEPS))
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
        ``(z, phi, f) -> (r_tip, J, dz_dphi, residual, rcond, det_g_z, dz_df)`` at a given
        ``z``.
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


def branch_distance(params: CtrCosseratParams, dz):
    """Distance between two solutions ``z`` (difference ``dz``, any CasADi type or array) in
    physical units: the inf-norm of the twist rates ``u_iz(0) = z_i sum(k) / G_i J_i`` (1/m)
    and of the base moment per total stiffness (1/m), compared with :data:`JUMP_TOL`.

    The unknowns hold the tubes' torques per total bending stiffness; for the torsionally soft
    inner tube that is a twenty-fifth of its twist rate, so a snap that winds it up by several
    1/m would stay below the tolerance in the raw unknowns.
    """
    k_total = float(sum(params.bending_stiffness()))
    weights = [k_total / g for g in params.torsional_stiffness()] + [1.0, 1.0]
    return ca.norm_inf(ca.DM(weights) * dz)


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
                          [gr, ca.jacobian(gr, z), ca.jacobian(gr, ca.vertcat(phi, f))])
    vals, jz, jpf = jac_fun(z, phi, f)
    jp = jpf[:, :2 * n]
    nz = n + 2
    g_z, r_z, g_p, r_p = jz[:nz, :], jz[nz:, :], jp[:nz, :], jp[nz:, :]
    g_z_inv = ca.solve(g_z, ca.DM.eye(nz))
    dz_dphi = -ca.mtimes(g_z_inv, g_p)
    dz_df = -ca.mtimes(g_z_inv, jpf[:nz, 2 * n:])
    jac = r_p + ca.mtimes(r_z, dz_dphi)
    res = ca.norm_inf(vals[:nz])
    # NaN propagates through the sum of squares (norm_inf drops it in some CasADi versions)
    res = ca.if_else(ca.sumsqr(vals[:nz]) >= 0, res, np.inf)
    rcond = 1.0 / (ca.norm_fro(g_z) * ca.norm_fro(g_z_inv))
    det = ca.det(g_z)
    linearise = ca.Function("ctr_cosserat_linearise", [z, phi, f],
                            [vals[nz:], jac, dz_dphi, res, rcond, det, dz_df],
                            ["z", "phi", "f"],
                            ["r_tip", "J", "dz_dphi", "residual", "rcond", "det_g_z", "dz_df"])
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




# ---------------------------------------------------------------------- the plant block
#: Status messages of the ``ctr_cosserat_plant`` block (the FMU answers Error with them).
STATUS_MESSAGES = (
    "compliant CTR: the shooting did not converge (residual above 1e-9 1/m): the equilibrium "
    "followed may have vanished at a fold (the robot snaps); the last solution is kept",
    "compliant CTR snapped: the equilibrium jumped to another branch (Newton left the "
    "first-order prediction of the continued branch by more than jump_tol, or det(dg/dz) "
    "changed sign: a fold was passed)",
    "compliant CTR near a fold: rcond of the boundary-condition Jacobian below fold_rcond; "
    "the robot is about to snap",
)


def _status_of(res, jumped, flipped, rcond, fold_rcond):
    """0, or 1..3 of :data:`STATUS_MESSAGES` (NaN residual gives 1)."""
    return ca.if_else(res <= RESIDUAL_TOL,
                      ca.if_else(ca.logic_or(jumped, flipped), 2,
                                 ca.if_else(rcond < fold_rcond, 3, 0)), 1)


def build_ctr_cosserat(params: CtrCosseratParams | None = None):
    """The compliant CTR plant: unloaded kinematics, IFT Jacobian, backbone and the
    ``ctr_cosserat_plant`` block.

    Parameters
    ----------
    params : CtrCosseratParams or None
        Tube set, torsion and solver settings (None: the default set); the actuators (motor,
        stages, PID loops, ranges, RK4 sub-steps) are those of the rigid model of the same
        :attr:`CtrCosseratParams.tubes` (:func:`~ptczd_cosim.plants.ctr.ctr_actuators`).

    Returns
    -------
    PlantModel
        ``kinematics``, ``jacobian`` and ``backbone`` take ``phi`` with no load (solved from
        the untwisted robot by an 8-step continuation in the tubes' relative angles; NaN when
        that fails); ``block`` as below.

    Notes
    -----
    The block (:func:`~ptczd_cosim.plants.plant_block.assemble_plant_block` with
    :class:`~ptczd_cosim.plants.plant_block.SolvedKinematics`) has the rigid CTR plant's ports
    (``phi_cmd`` in; ``r_a``, ``r_a_dot``, ``r_a_ddot``, ``phi``, ``J``, ``phi_dot``,
    ``phi_ddot`` out), plus the input ``f_tip[1..3]`` (N, base frame) and the outputs
    ``rcond`` (fold measure) and ``residual``; parameters ``fold_rcond`` and ``jump_tol``.
    Each update advances the motors by RK4 (as the rigid plant does), then solves the rod at
    the new positions under the tip force held over the step: Newton from the first-order
    prediction ``z + dz/dphi dphi + dz/df df`` of the continued branch, and the
    implicit-function linearisation there (``J``, the sensitivities, ``rcond``,
    ``det g_z``). ``r_a_dot = J phi_dot``; ``r_a_ddot = J phi_ddot`` *without* the
    second-derivative term (the compliant scenarios' sensors differentiate the measured tip,
    so no loop reads it). ``status`` reports a failed solve, a jump to another branch (a snap)
    or a fold ahead (:data:`STATUS_MESSAGES`): the FMU answers Error, so a snap is never passed
    off as a smooth step. Co-Simulation only (no Model Exchange form).
    """
    from ..blocks.base import Variable, vector_variables
    from .actuators import actuator_acceleration
    from .ctr import ctr_actuators, ctr_constraint_messages, ctr_constraints
    from .model import plant_model
    from .plant_block import (
        SolvedKinematics,
        assemble_plant_block,
        plant_output_variables,
        plant_output_vector,
    )

    prm = CtrCosseratParams() if params is None else params
    model = build_ctr_cosserat_model(prm)
    n = prm.n_tubes
    na, nz = 2 * n, n + 2
    names, descriptions, acts = ctr_actuators(prm.tubes)
    home = prm.tubes.default_home()

    def continued(phi_sym, f_sym, z_start, steps=8):
        """Newton along the relative angles turned up from tube 1's in ``steps`` steps."""
        z_k = z_start
        for k in range(1, steps + 1):
            lam = k / steps
            phi_k = ca.vertcat(phi_sym[0] + lam * (phi_sym[:n] - phi_sym[0]), phi_sym[n:])
            z_k = model.solve(z_k, ca.vertcat(phi_k, lam * f_sym))
        return z_k

    q = ca.MX.sym("phi", na)
    zero_f = ca.DM.zeros(3)
    z_q = continued(q, zero_f, ca.DM.zeros(nz))
    r_q, jac_q, _, res_q, *_ = model.linearise(z_q, q, zero_f)
    ok = res_q <= RESIDUAL_TOL
    kin = ca.Function("ctr_cosserat_kinematics", [q], [ca.if_else(ok, r_q, np.nan)],
                      ["phi"], ["r_a"])
    jacf = ca.Function("ctr_cosserat_jacobian", [q], [ca.if_else(ok, jac_q, np.nan)],
                       ["phi"], ["J"])
    backbone = ca.Function("ctr_cosserat_backbone", [q],
                           [ca.if_else(ok, model.shoot(z_q, q, zero_f)[2], np.nan)],
                           ["phi"], ["points"])

    nxa = 5 * na
    ny = 9 + 6 * na + 2  # r_a, r_a_dot, r_a_ddot, phi, J, phi_dot, phi_ddot, rcond, res
    # state after the actuators: z, dz/dphi (column-major), dz/df, det g_z, f of the last
    # solve, status code, outputs
    o_z = nxa
    o_s = o_z + nz
    o_sf = o_s + nz * na
    o_d = o_sf + nz * 3
    o_f = o_d + 1
    o_c = o_f + 3
    o_y = o_c + 1

    def outputs_of(xa, r_a, jac, rcond, res):
        phi_dot = xa[na:2 * na]
        phi_ddot = actuator_acceleration(acts, xa)
        return plant_output_vector(r_a, ca.mtimes(jac, phi_dot), ca.mtimes(jac, phi_ddot),
                                   xa[:na], jac, phi_dot, phi_ddot, rcond, res)

    xs, fs, gs = ca.MX.sym("xa", nxa), ca.MX.sym("f", 3), ca.MX.sym("guess", nz)
    ys = ca.MX.sym("y_prev", ny)
    z_new = model.solve(gs, ca.vertcat(xs[:na], fs))
    r_n, jac_n, dz_n, res_n, rcond_n, det_n, dzf_n = model.linearise(z_new, xs[:na], fs)
    y_n = outputs_of(xs, r_n, jac_n, rcond_n, res_n)
    ok_n = res_n <= RESIDUAL_TOL
    # a failed solve keeps the last outputs (residual stored finite, for the status message)
    stored_res = ca.if_else(res_n <= 1e300, res_n, 1e300)
    y_kept = ca.vertcat(ca.if_else(ok_n, y_n[:-1], ys[:-1]), stored_res)
    solve_step = ca.Function(
        "ctr_cosserat_solve_step", [xs, fs, gs, ys],
        [y_kept, z_new, ca.reshape(dz_n, nz * na, 1), ca.reshape(dzf_n, nz * 3, 1), det_n,
         ok_n, rcond_n, res_n],
        ["xa", "f", "guess", "y_prev"],
        ["y", "z", "dz_dphi", "dz_df", "det_g_z", "ok", "rcond", "residual"])

    def init(xa0, p):
        z0 = continued(xa0[:na], zero_f, ca.DM.zeros(nz))
        y0, z0, s0, sf0, d0, ok0, rc0, res0 = solve_step(xa0, zero_f, z0, ca.DM.zeros(ny))
        code = _status_of(res0, 0, 0, rc0, p[na])
        return z0, s0, sf0, d0, zero_f, code, y0

    def update(x, u, p, xa_next):
        f_tip = u[na:na + 3]
        fold_rcond, jump_tol = p[na], p[na + 1]
        z, sens, sens_f = x[o_z:o_s], x[o_s:o_sf], x[o_sf:o_d]
        det_prev, f_prev, y_prev = x[o_d], x[o_f:o_c], x[o_y:]
        phi_prev = y_prev[9:9 + na]
        pred = (z + ca.mtimes(ca.reshape(sens, nz, na), xa_next[:na] - phi_prev)
                + ca.mtimes(ca.reshape(sens_f, nz, 3), f_tip - f_prev))
        y, z_n, s_n, sf_n, d_n, ok, rc, res = solve_step(xa_next, f_tip, pred, y_prev)
        jumped = branch_distance(prm, z_n - pred) > jump_tol
        flipped = ca.sign(d_n) != ca.sign(det_prev)
        code = _status_of(res, jumped, flipped, rc, fold_rcond)
        keep = [ca.if_else(ok, a, b) for a, b in ((z_n, z), (s_n, sens), (sf_n, sens_f),
                                                  (d_n, det_prev), (f_tip, f_prev))]
        return (*keep, code, y)

    inputs = vector_variables("f_tip", 3, "N", "external force on the tip, base frame")
    parameters = (
        Variable("fold_rcond", "1", "rcond of the boundary-condition Jacobian below which "
                 "the status reports a fold ahead", FOLD_RCOND, 0.0, 1.0),
        Variable("jump_tol", "1/m", "largest distance (inf-norm of the twist rates and base "
                 "moment per stiffness, branch_distance) of Newton's "
                 "solution from the continued branch's prediction not counted as a snap",
                 JUMP_TOL, 0.0, None),
    )
    outputs = (
        Variable("rcond", "1", "fold measure: reciprocal Frobenius condition number of the "
                 "boundary-condition Jacobian (0 at a fold)", 0.0),
        Variable("residual", "1/m", "residual of the shooting (inf-norm)", 0.0),
    )
    zname = ([f"tau0[{i + 1}]" for i in range(n)] + ["m0[1]", "m0[2]"])
    sname = [f"dz_dphi[{i + 1},{j + 1}]" for j in range(na) for i in range(nz)]
    fname = [f"dz_df[{i + 1},{j + 1}]" for j in range(3) for i in range(nz)]
    yname = [f"y.{v.name}" for v in (*plant_output_variables(acts, home), *outputs)]
    if len(yname) != ny:
        raise ModelError(f"ctr_cosserat_plant: {len(yname)} outputs; the state holds {ny}")
    solved = SolvedKinematics(
        inputs=inputs, parameters=parameters, outputs=outputs,
        state_names=(*zname, *sname, *fname, "det_g_z", "f_lin[1]", "f_lin[2]", "f_lin[3]",
                     "status_code", *yname),
        init=init, update=update, output=lambda x: x[o_y:],
        status=lambda x: x[o_c], status_messages=STATUS_MESSAGES,
        metadata={
            "feedthrough": "none: the outputs are solved in the update and kept in the state",
            "rates": "r_a_dot = J phi_dot; r_a_ddot = J phi_ddot without the second-derivative "
                     "term (the compliant scenarios differentiate the measured tip)",
        },
    )
    block = assemble_plant_block(
        "ctr_cosserat_plant",
        f"{n}-tube concentric tube robot, bending-torsion Cosserat model (Rucker, Jones and "
        "Webster 2010) under a tip force, snapping reported, with DC-motor PID rotation and "
        "translation stages",
        kin, acts, home, prm.tubes.n_substeps,
        metadata={"robot": "ctr_cosserat", "params": repr(prm),
                  "source": "Rucker, Jones and Webster 2010, IEEE T-RO 26(5); Dupont et al. "
                            "2010, IEEE T-RO 26(2) (model); Grassmann et al. 2018 (tubes)"},
        solved=solved,
    )
    return plant_model("ctr_cosserat", kin, jacf, backbone, block, names, descriptions, acts,
                       home, prm, ca.Function("ctr_cosserat_constraints", [q],
                                              [ctr_constraints(prm.tubes, q)]),
                       ctr_constraint_messages(n))
