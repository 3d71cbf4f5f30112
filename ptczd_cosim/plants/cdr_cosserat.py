"""Cable-driven continuum robot as a Cosserat rod with tendons, quasi-static, under external loads.

The mechanics-based counterpart of the piecewise-constant-curvature robot of
:mod:`ptczd_cosim.plants.cdr`: the backbone is a Cosserat rod (bending, torsion, shear and
extension) loaded by frictionless tendons routed parallel to it, by a point force at the tip, a
point force at any arc length and a uniform distributed force (the weight of the backbone and of
its disks). It follows the tendon model of Rucker and Webster 2011 (IEEE T-RO 27(6),
"Statics and dynamics of continuum robots with general tendon routing and external loading").

Notes
-----
**Kinematics and constitutive law** (Rucker and Webster 2011, eq. 1-4). With the arc length
:math:`s` of the stress-free backbone, the position :math:`p(s)`, the orientation
:math:`R(s)` and the body-frame strains :math:`v` (shear, extension) and :math:`u` (curvature,
torsion),

.. math::

    p' = R v, \\qquad R' = R\\,[u]_\\times, \\qquad
    n_{rod} = R K_{se} (v - e_3), \\qquad m_{rod} = R K_{bt} u,

with :math:`K_{se} = \\mathrm{diag}(GA, GA, EA)` and :math:`K_{bt} = \\mathrm{diag}(EI, EI, GJ)`,
:math:`G = E / (2 (1 + \\nu))`, :math:`A = \\pi r^2`, :math:`I = \\pi r^4 / 4`, :math:`J = 2 I`.
Tendon :math:`i` runs at the body-frame offset :math:`r_i = d (\\cos\\theta_i, \\sin\\theta_i, 0)`;
its path is :math:`p_i = p + R r_i` with tangent
:math:`t_i = R (v + u \\times r_i) / |v + u \\times r_i|` (eq. 6 with :math:`r_i' = 0`).

**Equilibrium.** Cut the robot at :math:`s` and take as free body everything distal of the cut,
rod *and* tendons. A tendon that runs past the cut carries its tension :math:`\\tau_i` across it
along :math:`t_i`, so the force and moment (about :math:`p(s)`) that the external loads distal of
the cut transmit through the section are

.. math::

    N = n_{rod} + \\sum_{i\\ \\mathrm{active}} \\tau_i t_i, \\qquad
    M = m_{rod} + \\sum_{i\\ \\mathrm{active}} (R r_i) \\times \\tau_i t_i,

and they obey the equilibrium of a rod that carries only the external loads,
:math:`N' = -f`, :math:`M' = -p' \\times N` (:math:`f`: distributed external force per unit
length). In the body frame, with :math:`w(v, u) = R^T [N; M]`,

.. math::

    \\frac{\\partial w}{\\partial (v, u)} \\begin{bmatrix} v' \\\\ u' \\end{bmatrix} =
    \\begin{bmatrix} -u \\times n_b - R^T f \\\\ -u \\times m_b - v \\times n_b \\end{bmatrix},
    \\qquad w = [n_b; m_b].

The matrix :math:`\\partial w / \\partial (v, u)` is the one of Rucker and Webster's eq. (13)
(:math:`K_{se} + A`, :math:`G`, :math:`B`, :math:`K_{bt} + H` there); here it is obtained by
algorithmic differentiation of :math:`w`, so the equation is written once. The tendon loads on the
rod (their distributed force and the point force and moment at each termination, eq. 7-12 and
17-18 of the paper) are the same physics, accounted for by the combined wrench: at a termination
or a point force, :math:`N` and :math:`M` are continuous (or jump by the point force), and the
strains on the far side are found from :math:`w(v^+, u^+) = w(v^-, u^-) - [R^T F; 0]`, which
includes the point force of the kink a running tendon makes where the curvature jumps.

**Boundary conditions.** At the base :math:`p = 0`, :math:`R = I` and the base wrench
:math:`w(0)` is unknown; at the tip, :math:`w(L) = [R^T F_{tip}; 0]`.

**Solution.** Shooting on the six components of :math:`w(0)`: a fixed-step fourth-order
Runge-Kutta integrator along :math:`s` (:attr:`CdrCosseratParams.steps_per_interval` steps on
each of the two sub-intervals of every segment, split at the point force when it acts there,
else in the middle) gives the tip residual; CasADi's ``fast_newton`` root finder (which CasADi
generates as C) drives it to zero, warm-started from the previous solution. Inside, the strains
at the start of each sub-interval are recovered from :math:`w` by
:attr:`CdrCosseratParams.inner_iterations` Newton steps from the straight-rod guess; their
residual is part of the reported residual. The tip Jacobian with respect to the actuator inputs
follows from the implicit function theorem at the solution, :math:`J = r_a - r_z
(\\partial g/\\partial z)^{-1} \\partial g/\\partial a`, with every partial derivative by
CasADi's algorithmic differentiation (not finite differences; see :func:`_implicit_tip`).
The RK4 error of the tip falls at fourth order: about 1.6e-6 m at the default 8 steps against
32 steps for the six tension and tip-force cases of ``benchmarks/cosserat_solve.py``, 8e-8 m
without external load.

**Displacement input.** Tendon :math:`i` is an elastic string of stiffness :math:`k` pulled in by
:math:`q_i` at the motor; its tension is :math:`\\tau_i = k\\,\\mathrm{smax}(q_i - (\\ell_{i,0} -
\\ell_i))` where :math:`\\ell_i = \\int |v + u \\times r_i| ds` is its path length along the
robot (integrated as the elongation :math:`\\ell_i - \\ell_{i,0}`, from
:math:`|t| - 1 = (|t|^2 - 1) / (|t| + 1)`, to keep its precision), :math:`\\ell_{i,0}` the length
on the straight unloaded robot and
:math:`\\mathrm{smax}(x) = (x + \\sqrt{x^2 + \\delta^2}) / 2 > 0` a smooth maximum of width
:math:`\\delta` (:attr:`CdrCosseratParams.slack_width`), so a slack tendon carries (almost) no
tension and never pushes. The tensions join :math:`w(0)` as unknowns of the root finder.

**No load, straight routing.** With no external load, :math:`N = M = 0` on the whole robot and
:math:`w(v, u) = 0` does not depend on :math:`s`: every segment is an arc of constant strain.
Without torsion and shear (the solution for tendons in the plane of the cross-section) it is a
circular arc of length :math:`L_j v_z` whose tendon lengths are exactly those of the
constant-curvature model with that length, which the tests use.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..blocks.base import Variable, vector_variables
from ..errors import ModelError
from .actuators import actuator_acceleration
from .arcs import skew
from .cdr import CdrParams, tendon_actuators
from .model import PlantModel, check_finite, check_positive, derivative_directions, plant_model
from .plant_block import (
    SolvedKinematics,
    assemble_plant_block,
    plant_output_variables,
    plant_output_vector,
)

__all__ = [
    "CdrCosseratParams",
    "CosseratModel",
    "build_cosserat",
    "build_cdr_cosserat",
    "solved_rod",
    "STATUS_MESSAGES",
    "G0",
    "tip_position",
    "LOAD_NAMES",
    "RESIDUAL_TOL",
    "CONTINUATION_MAX_SOLVES",
    "CHORD_MAX_STEPS",
    "RELIN_PHI",
    "RELIN_LOAD",
]

#: Names (and order) of the load vector taken by the model functions: tip force (N, base frame),
#: point force (N, base frame), its arc length (m) and the distributed force per unit length
#: (N/m, base frame, uniform along the robot).
LOAD_NAMES = (
    "f_tip_x", "f_tip_y", "f_tip_z",
    "f_push_x", "f_push_y", "f_push_z",
    "s_push",
    "f_dist_x", "f_dist_y", "f_dist_z",
)
_N_LOADS = len(LOAD_NAMES)

#: Largest admissible residual of a solution: the 2-norm of the tip wrench residual (N and N m)
#: and of the tendon-tension residual (N), plus the 2-norms of the inner strain recoveries (N and
#: N m); sums and 2-norms propagate NaN, so a diverged solve never passes. The Newton
#: iteration stops at :attr:`CdrCosseratParams.newton_tol` (1e-12; the round-off floor of the
#: residual is ~1e-15 for wrenches of order 1 N), so 1e-9 only trips when Newton failed.
RESIDUAL_TOL = 1e-9
#: Most Newton solves the load continuation of :meth:`CosseratModel.solve` tries.
CONTINUATION_MAX_SOLVES = 60
#: Most chord steps (Newton steps with the Jacobian of the last linearisation) the plant block
#: takes in one update before it solves with exact Jacobians and linearises anew.
CHORD_MAX_STEPS = 4
#: Default of the plant block's ``relin_phi`` (m): actuator motion after which the rod is
#: linearised anew (see :func:`solved_rod`).
RELIN_PHI = 2e-5
#: Default of the plant block's ``relin_load`` (N): load change after which the rod is
#: linearised anew.
RELIN_LOAD = 1e-3

_E3 = ca.DM([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class CdrCosseratParams:
    """Geometry, material and solver settings of the Cosserat-rod tendon robot.

    The defaults are the benchmark robot of Rao, Peyron, Fichera and Burgner-Kahrs 2021 (Frontiers
    in Robotics and AI 8:630245, "How to model tendon-driven continuum robots and benchmark
    modelling performance"): a nitinol backbone, E = 54 GPa, Poisson ratio 0.3, radius 0.7 mm, two
    segments of 0.2 m, tendons at a pitch radius of 10 mm, at 90, -30 and 210 degrees; tendons 1-3
    end at the first segment, 4-6 at the second. Densities, disk masses and the tendon stiffness
    are not given there; their defaults are stated assumptions.

    Parameters
    ----------
    robot : CdrParams
        Tendon routing (segment lengths: the stress-free lengths; pitch radii; tendon angles)
        and tendon actuators: the parameter set of the PCC robot
        (:class:`~ptczd_cosim.plants.cdr.CdrParams`), so both models describe one robot.
    youngs_modulus : float
        Young's modulus E of the backbone, Pa.
    poisson_ratio : float
        Poisson ratio nu (shear modulus G = E / (2 (1 + nu))), in (-1, 0.5].
    backbone_radius : float
        Radius r of the solid backbone, m.
    linear_density : float
        Mass per unit length of the backbone, kg/m. Default: nitinol, 6450 kg/m^3, times the
        cross-section (assumption; the benchmark paper gives no density).
    disk_mass : float
        Mass of one spacer disk, kg (default 1 g: an assumption).
    disk_spacing : float
        Distance between spacer disks, m (default 20 mm: an assumption). The disks' weight
        enters as a distributed load of ``disk_mass / disk_spacing`` per unit length.
    tendon_stiffness : float
        Axial stiffness k of each tendon between motor and termination, N/m (default 1.6e4:
        a 0.25 mm stainless-steel wire, E = 193 GPa, 0.6 m long; an assumption).
    slack_width : float
        Width delta of the smooth maximum that keeps tensions >= 0 in displacement mode, m.
    steps_per_interval : int
        Runge-Kutta steps on each of the 2 sub-intervals of every segment (split at the point
        force; the step length is the sub-interval length divided by this number).
    inner_iterations : int
        Newton steps that recover the strains from the wrench at each sub-interval start.
    newton_max_iter : int
        Iteration limit of the shooting root finder.
    newton_tol : float
        Residual (inf-norm, N and N m) at which the root finder stops.
    """

    robot: CdrParams = field(default=CdrParams())
    youngs_modulus: float = 54e9
    poisson_ratio: float = 0.3
    backbone_radius: float = 0.7e-3
    linear_density: float = 6450.0 * math.pi * 0.7e-3**2
    disk_mass: float = 1e-3
    disk_spacing: float = 0.02
    tendon_stiffness: float = 1.6e4
    slack_width: float = 1e-6
    steps_per_interval: int = 8
    inner_iterations: int = 4
    newton_max_iter: int = 30
    newton_tol: float = 1e-12

    def __post_init__(self) -> None:
        if not isinstance(self.robot, CdrParams):
            raise ValueError(f"robot = {self.robot!r}; expected a CdrParams")
        check_positive("youngs_modulus", self.youngs_modulus, "Pa")
        nu = check_finite("poisson_ratio", self.poisson_ratio, "")
        if not -1.0 < nu <= 0.5:
            raise ValueError(f"poisson_ratio = {nu}; expected a value in (-1, 0.5]")
        check_positive("backbone_radius", self.backbone_radius, "m")
        if self.linear_density < 0 or not math.isfinite(self.linear_density):
            raise ValueError(f"linear_density = {self.linear_density}; expected >= 0 kg/m")
        if self.disk_mass < 0 or not math.isfinite(self.disk_mass):
            raise ValueError(f"disk_mass = {self.disk_mass}; expected >= 0 kg")
        check_positive("disk_spacing", self.disk_spacing, "m")
        check_positive("tendon_stiffness", self.tendon_stiffness, "N/m")
        check_positive("slack_width", self.slack_width, "m")
        for name, lo in (("steps_per_interval", 1), ("inner_iterations", 1),
                         ("newton_max_iter", 1)):
            value = getattr(self, name)
            if int(value) != value or value < lo:
                raise ValueError(f"{name} = {value!r}; expected an integer >= {lo}")
        check_positive("newton_tol", self.newton_tol, "")

    # ------------------------------------------------------------------ derived quantities
    @property
    def n_tendons(self) -> int:
        return self.robot.n_tendons

    @property
    def length(self) -> float:
        """Total stress-free length, m."""
        return self.robot.routing.length

    @property
    def mass_per_length(self) -> float:
        """Backbone plus smeared disks, kg/m (the distributed load is this times gravity)."""
        return self.linear_density + self.disk_mass / self.disk_spacing

    def stiffness(self) -> tuple[np.ndarray, np.ndarray]:
        """Diagonals of ``K_se`` (N: GA, GA, EA) and ``K_bt`` (N m^2: EI, EI, GJ)."""
        e, r = self.youngs_modulus, self.backbone_radius
        g = e / (2.0 * (1.0 + self.poisson_ratio))
        area, inertia = math.pi * r**2, math.pi * r**4 / 4.0
        return (np.array([g * area, g * area, e * area]),
                np.array([e * inertia, e * inertia, 2.0 * g * inertia]))


@dataclass(frozen=True)
class CosseratModel:
    """The CasADi functions of the Cosserat-rod robot (from :func:`build_cosserat`).

    With ``n`` tendons, the load vector ``loads`` (10) ordered as :data:`LOAD_NAMES`, the
    tension-mode unknown ``w0`` (6: base wrench in N and N m) and the displacement-mode unknown
    ``z = [w0; tau]`` (6 + n):

    Parameters
    ----------
    params : CdrCosseratParams
        The parameters the functions were built from.
    wrench : casadi.Function
        ``(v - e3, u, tau) -> w`` (6): body-frame combined wrench of rod and tendons ``tau``.
    shoot : casadi.Function
        ``(w0, tau, loads) -> (tip_residual (6), inner_residual, r_tip (3), ell (n),
        points (3 x K))``: one integration from base to tip; ``ell`` are the tendon elongations
        (path length minus the length on the straight, unloaded robot, m), ``points`` the
        backbone (m), ``inner_residual`` the largest strain-recovery residual.
    residual_tension, residual_displacement : casadi.Function
        ``(w0, [tau; loads]) -> g (6)`` and ``(z, [q; loads]) -> g (6 + n)``.
    solve_tension, solve_displacement : casadi.Function
        ``fast_newton`` root finders ``(guess, theta) -> solution`` of those residuals.
    tip_tension : casadi.Function
        ``(tau, loads, w0_guess, tau_dot) -> (r_tip (3), J (3 x n), w0, residual, curvature
        (3), dz_da (6 x n))``: tip position (m), its Jacobian with respect to the tensions
        (m/N, implicit function theorem), the solution, its residual (compare with
        :data:`RESIDUAL_TOL`), the second derivative of the tip along ``tau_dot``
        (``d/dt(J) tau_dot`` when the tensions move at ``tau_dot``), m/s^2 per (N/s)^2, and
        the sensitivity of the solution to the inputs (a predictor for the next warm start).
    tip_displacement : casadi.Function
        ``(q, loads, z_guess, q_dot) -> (r_tip, J, z, residual, curvature, dz_dq)`` for tendon
        displacements ``q`` (m); ``J`` in m/m, ``z[6:]`` are the tendon tensions (N).
    solution_tension, solution_displacement : casadi.Function
        ``(tau or q, loads, guess) -> (r_tip, z, residual)``: the same without derivatives.
    backbone_tension, backbone_displacement : casadi.Function
        ``(tau or q, loads, guess) -> points (3 x K)``, m.
    linearise_displacement : casadi.Function
        ``(z, q, loads, q_dot) -> (r_tip, J, residual, curvature, dz_dq, g_z_inv,
        r_z_g_z_inv)``: what ``tip_displacement`` returns, at a given solution ``z`` (no
        solve), the inverse of the residual's Jacobian ``dg/dz`` there (6 + n square) and
        ``(dr/dz) (dg/dz)^-1`` (3 x (6 + n)).
    curvature_displacement : casadi.Function
        ``(z, q, loads, q_dot, dz_dq, r_z_g_z_inv) -> curvature``: the second directional
        derivative of the tip along ``q_dot`` at ``z`` with the first-order terms given.
    evaluate_displacement : casadi.Function
        ``(z, q, loads) -> (g, r_tip, residual)``: the residual ``g`` (6 + n), the tip (m) and
        the residual norm at ``z``, one integration and no derivative.
    """

    params: CdrCosseratParams
    wrench: ca.Function
    shoot: ca.Function
    residual_tension: ca.Function
    residual_displacement: ca.Function
    solve_tension: ca.Function
    solve_displacement: ca.Function
    tip_tension: ca.Function
    tip_displacement: ca.Function
    solution_tension: ca.Function
    solution_displacement: ca.Function
    backbone_tension: ca.Function
    backbone_displacement: ca.Function
    linearise_displacement: ca.Function
    evaluate_displacement: ca.Function
    curvature_displacement: ca.Function

    def tension_solution(
        self,
        tensions: Sequence[float],
        loads: Sequence[float],
        guess: Sequence[float] | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Solve for checked tensions and loads; return ``(r_tip, J, w0, residual)``.

        Raises
        ------
        ValueError
            A tension is negative or non-finite, or a load is out of range.
        ModelError
            The shooting did not converge (the message gives the residual).
        """
        tau = _check_tensions(tensions, self.params.n_tendons)
        lv = _check_loads(loads, self.params.length)
        _, w0, _ = self.solve("tension", tau, lv, guess)
        r, jac, sol, res, _, _ = self.tip_tension(tau, lv, w0, np.zeros_like(tau))
        res = float(res)
        _raise_unconverged(res, self.params, tau, lv)
        return (np.asarray(r, dtype=float).ravel(), np.asarray(jac, dtype=float),
                np.asarray(sol, dtype=float).ravel(), res)

    def solve(
        self,
        mode: str,
        inputs: Sequence[float],
        loads: Sequence[float],
        guess: Sequence[float] | None = None,
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Solve from Python, with load continuation when the direct Newton solve fails.

        Parameters
        ----------
        mode : {"tension", "displacement"}
            What ``inputs`` are: tensions (N) or tendon displacements (m).
        inputs, loads : sequence of float
            Actuator inputs and the load vector (:data:`LOAD_NAMES`), not checked here.
        guess : sequence of float or None
            Initial guess of the unknowns (zeros when None).

        Returns
        -------
        r_tip (3,), z, residual
            Tip position (m), the solution and its residual (2-norm, N and N m).

        Notes
        -----
        Newton from the straight rod can diverge under large loads (e.g. a tip force with
        F L^2 / EI > 1). Then the solution is continued along the path of a loading process:
        the actuator inputs rise from 0 to their values with no external load, then the loads
        (not ``s_push``) rise from 0 to theirs; the path parameter (0 to 2) moves in steps that
        grow by 1.5 after a success (up to 0.25) and halve after a failure (at most
        :data:`CONTINUATION_MAX_SOLVES` solves), each warm-started from the last solution.
        Beyond the buckling load (an axial tip force above pi^2 EI / (4 L^2), 0.16 N for the
        straight default robot) there are several equilibria; the one found depends on that
        path (or, in the plant block, on the warm start). Stability is not checked.

        Raises
        ------
        ModelError
            No converged solution (the message gives the residual).
        """
        if mode not in ("tension", "displacement"):
            raise ValueError(f"mode = {mode!r}; expected 'tension' or 'displacement'")
        fun = self.solution_tension if mode == "tension" else self.solution_displacement
        nz = 6 if mode == "tension" else 6 + self.params.n_tendons
        a = np.asarray(inputs, dtype=float).ravel()
        lv = np.asarray(loads, dtype=float).ravel()
        z0 = np.zeros(nz) if guess is None else np.asarray(guess, dtype=float).ravel()

        def attempt(mu, z):
            scaled = lv * max(mu - 1.0, 0.0)
            scaled[6] = lv[6]
            r, zz, res = fun(a * min(mu, 1.0), scaled, z)
            return (np.asarray(r, dtype=float).ravel(), np.asarray(zz, dtype=float).ravel(),
                    float(res))

        r, z, res = attempt(2.0, z0)
        if res <= RESIDUAL_TOL:
            return r, z, res
        lam, step, z, solves = 0.0, 0.125, np.zeros(nz), 1
        while lam < 2.0 and solves < CONTINUATION_MAX_SOLVES:
            trial = min(2.0, lam + step)
            r_t, z_t, res_t = attempt(trial, z)
            solves += 1
            if res_t <= RESIDUAL_TOL:
                lam, z, step, r, res = trial, z_t, min(step * 1.5, 0.25), r_t, res_t
            else:
                step /= 2
        if lam < 2.0:
            _raise_unconverged(res_t, self.params, a, lv)
        return r, z, res


def _check_tensions(tensions: Sequence[float], n: int) -> np.ndarray:
    tau = np.asarray(tensions, dtype=float).ravel()
    if tau.size != n:
        raise ValueError(f"tensions has {tau.size} entries; expected {n} (one per tendon, N)")
    bad = [i + 1 for i, t in enumerate(tau) if not (math.isfinite(t) and t >= 0.0)]
    if bad:
        raise ValueError(
            f"tensions = {tau.tolist()} N: tendon(s) {bad} not in [0, inf); a tendon can only pull"
        )
    return tau


def _check_loads(loads: Sequence[float], length: float) -> np.ndarray:
    lv = np.asarray(loads, dtype=float).ravel()
    if lv.size != _N_LOADS:
        raise ValueError(f"loads has {lv.size} entries; expected {_N_LOADS}: {LOAD_NAMES}")
    if not np.all(np.isfinite(lv)):
        raise ValueError(f"loads = {lv.tolist()} contains a non-finite entry")
    if not 0.0 <= lv[6] <= length:
        raise ValueError(f"s_push = {lv[6]} m; expected a value in [0, {length}] m")
    return lv


def _tendon_moment_arms(routing: ca.DM) -> np.ndarray:
    """Columns ``r_i x e_3``: the moment of a unit tension along the straight backbone, m."""
    r = np.asarray(routing, dtype=float)
    return np.cross(r.T, np.array([0.0, 0.0, 1.0])).T


def _smooth_max(x, width):
    """(x + sqrt(x^2 + width^2)) / 2: positive, C-infinity, within width/2 of max(x, 0)."""
    return 0.5 * (x + ca.sqrt(x**2 + width**2))


def build_cosserat(params: CdrCosseratParams | None = None) -> CosseratModel:
    """Build the CasADi functions of the Cosserat-rod tendon robot (see the module notes).

    Parameters
    ----------
    params : CdrCosseratParams or None
        Robot and solver parameters; the benchmark robot when None.
    """
    prm = CdrCosseratParams() if params is None else params
    return _build(prm)


#: the derivative directions CasADi bundles into one function of the rod
#: (:func:`~ptczd_cosim.plants.model.derivative_directions`): the shooting's Jacobians by 12
#: directions as 12 calls of one direction's derivative give the same numbers from 40 % of the
#: C (5 MB instead of 13 MB of Co-Simulation code, 17 MB instead of 48 MB of Model Exchange)
DERIVATIVE_DIRECTIONS = 1


@functools.lru_cache(maxsize=8)
def _build(prm: CdrCosseratParams) -> CosseratModel:
    with derivative_directions(DERIVATIVE_DIRECTIONS):
        return _build_functions(prm)


def _build_functions(prm: CdrCosseratParams) -> CosseratModel:
    n = prm.n_tendons
    k_se_np, k_bt_np = prm.stiffness()
    k_se, k_bt = ca.DM(k_se_np), ca.DM(k_bt_np)
    geometry = prm.robot.routing
    routing = ca.DM(geometry.offsets())

    # --- combined body-frame wrench w(v, u; tau) of rod and tendons (written once) ----------
    # the strain state is v - e3 (not v), so that K_se (v - e3) keeps its precision
    v, u, tau = ca.SX.sym("v_minus_e3", 3), ca.SX.sym("u", 3), ca.SX.sym("tau", n)
    n_b, m_b = k_se * v, k_bt * u
    stretch, elongation = [], []
    for i in range(n):
        ri = routing[:, i]
        tangent = _E3 + v + ca.cross(u, ri)
        stretch.append(ca.norm_2(tangent))
        # |t| - 1 from the small quantities, (|t|^2 - 1) / (|t| + 1), keeps its precision
        small = v + ca.cross(u, ri)
        elongation.append((2 * small[2] + ca.sumsqr(small)) / (stretch[-1] + 1))
        t_i = tangent / stretch[-1]
        n_b = n_b + tau[i] * t_i
        m_b = m_b + tau[i] * ca.cross(ri, t_i)
    w = ca.vertcat(n_b, m_b)
    vu = ca.vertcat(v, u)
    dw = ca.jacobian(w, vu)
    wrench = ca.Function("cdr_cosserat_wrench", [v, u, tau], [w], ["v", "u", "tau"], ["w"])

    # --- strains from a wrench: Newton from the straight-rod guess -----------------------
    wfun = ca.Function("cdr_cosserat_wjac", [vu, tau], [w, dw])
    tau_m, w_target = ca.SX.sym("tau", n), ca.SX.sym("w_target", 6)
    x = ca.vertcat((w_target[:3] - ca.sum1(tau_m) * _E3) / k_se,
                   (w_target[3:] - ca.mtimes(ca.DM(_tendon_moment_arms(routing)), tau_m)) / k_bt)
    for _ in range(prm.inner_iterations):
        wx, dwx = wfun(x, tau_m)
        x = x - ca.solve(dwx, wx - w_target)
    strains = ca.Function(
        "cdr_cosserat_strains", [w_target, tau_m],
        [x, ca.norm_2(wfun(x, tau_m)[0] - w_target)],
    )

    # --- right-hand side along s and one RK4 step ----------------------------------------
    y = ca.SX.sym("y", 18 + n)  # p, R (column-major), v - e3, u, tendon elongations (n)
    mask, f_dist = ca.SX.sym("mask", n), ca.SX.sym("f_dist", 3)
    rot = ca.reshape(y[3:12], 3, 3)
    vy, uy = y[12:15], y[15:18]
    wy, dwy = wfun(y[12:18], tau)
    rhs_w = ca.vertcat(-ca.cross(uy, wy[:3]) - ca.mtimes(rot.T, f_dist),
                       -ca.cross(uy, wy[3:]) - ca.cross(_E3 + vy, wy[:3]))
    elongation_fun = ca.Function("elongation", [vu], [ca.vertcat(*elongation)])
    rhs_parts = ca.Function(
        "cdr_cosserat_rhs_parts", [y, tau, mask, f_dist],
        [ca.mtimes(rot, _E3 + vy), ca.reshape(ca.mtimes(rot, skew(uy)), 9, 1), dwy, rhs_w,
         mask * elongation_fun(y[12:18])],
    )
    ym, hm = ca.SX.sym("y", 18 + n), ca.SX.sym("h")
    maskm, fm = ca.SX.sym("mask", n), ca.SX.sym("f_dist", 3)
    parts = rhs_parts(ym, tau_m, maskm, fm)
    rhs = ca.Function(
        "cdr_cosserat_rhs", [ym, tau_m, maskm, fm],
        [ca.vertcat(parts[0], parts[1], ca.solve(parts[2], parts[3]), parts[4])],
    )
    k1 = rhs(ym, tau_m, maskm, fm)
    k2 = rhs(ym + hm / 2 * k1, tau_m, maskm, fm)
    k3 = rhs(ym + hm / 2 * k2, tau_m, maskm, fm)
    k4 = rhs(ym + hm * k3, tau_m, maskm, fm)
    rk4 = ca.Function(
        "cdr_cosserat_rk4", [ym, hm, tau_m, maskm, fm],
        [ym + hm / 6 * (k1 + 2 * k2 + 2 * k3 + k4)],
    )

    # --- shooting from base to tip ---------------------------------------------------------
    w0 = ca.MX.sym("w0", 6)
    tau_mx = ca.MX.sym("tau", n)
    loads = ca.MX.sym("loads", _N_LOADS)
    f_tip, f_push, s_push, f_d = loads[0:3], loads[3:6], loads[6], loads[7:10]
    p, rmat, ell = ca.MX.zeros(3), ca.MX.eye(3), ca.MX.zeros(n)
    wcur, inner = w0, ca.MX(0.0)
    points = [p]
    s_prev = 0.0
    for j, seg_len in enumerate(geometry.segment_lengths):
        s_end = s_prev + seg_len
        mask_j = ca.DM(geometry.active(j))
        tau_j = tau_mx * mask_j
        # split the segment at the point force when it acts on it, else in the middle
        here = (s_push <= s_end) if j == 0 else (s_push > s_prev) * (s_push <= s_end)
        s_cut = ca.if_else(here, ca.fmin(ca.fmax(s_push, s_prev), s_end), s_prev + seg_len / 2)
        for a, b, push in ((s_prev, s_cut, True), (s_cut, s_end, False)):
            hk = (b - a) / prm.steps_per_interval
            x0, res_in = strains(wcur, tau_j)
            inner = inner + res_in  # a sum, so that NaN propagates (fmax would drop it)
            yk = ca.vertcat(p, ca.reshape(rmat, 9, 1), x0, ell)
            for _ in range(prm.steps_per_interval):
                yk = rk4(yk, hk, tau_j, mask_j, f_d)
                points.append(yk[0:3])
            p, rmat, ell = yk[0:3], ca.reshape(yk[3:12], 3, 3), yk[18:]
            wcur = wrench(yk[12:15], yk[15:18], tau_j)
            if push:
                wcur = wcur - here * ca.vertcat(ca.mtimes(rmat.T, f_push), ca.MX.zeros(3))
        s_prev = s_end
    tip_res = wcur - ca.vertcat(ca.mtimes(rmat.T, f_tip), ca.MX.zeros(3))
    shoot = ca.Function(
        "cdr_cosserat_shoot", [w0, tau_mx, loads],
        [tip_res, inner, p, ell, ca.horzcat(*points)],
        ["w0", "tau", "loads"], ["tip_residual", "inner_residual", "r_tip", "ell", "points"],
    )

    # --- residuals and root finders --------------------------------------------------------
    # parts(z, a, loads) -> (g, r_tip, inner residual) from ONE integration, so that Newton's
    # Jacobian and the implicit-function Jacobian share the same derivative of `shoot`
    def parts_tension(w, a, ld):
        out = shoot(w, a, ld)
        return out[0], out[2], out[1]

    def parts_displacement(zz, a, ld):
        out = shoot(zz[:6], zz[6:], ld)
        law = prm.tendon_stiffness * _smooth_max(a + out[3], prm.slack_width)
        return ca.vertcat(out[0], zz[6:] - law), out[2], out[1]

    theta = ca.MX.sym("theta", n + _N_LOADS)
    z = ca.MX.sym("z", 6 + n)
    residual_tension = ca.Function(
        "cdr_cosserat_res_t", [w0, theta], [parts_tension(w0, theta[:n], theta[n:])[0]]
    )
    residual_displacement = ca.Function(
        "cdr_cosserat_res_q", [z, theta], [parts_displacement(z, theta[:n], theta[n:])[0]]
    )
    opts = {"abstol": prm.newton_tol, "abstolStep": 0.0, "max_iter": prm.newton_max_iter,
            "error_on_fail": False}
    solve_tension = ca.rootfinder("cdr_cosserat_newton_t", "fast_newton", residual_tension, opts)
    solve_displacement = ca.rootfinder(
        "cdr_cosserat_newton_q", "fast_newton", residual_displacement, opts
    )

    # --- tip, implicit-function Jacobian and residual -------------------------------------
    loads_m = ca.MX.sym("loads", _N_LOADS)
    tip_tension, solution_tension, _, _, _ = _implicit_tip(
        "cdr_cosserat_tip_t", solve_tension, parts_tension, 6, n, loads_m
    )
    (tip_displacement, solution_displacement, linearise_displacement, evaluate_displacement,
     curvature_displacement) = _implicit_tip(
        "cdr_cosserat_tip_q", solve_displacement, parts_displacement, 6 + n, n, loads_m)
    guess_t = ca.MX.sym("w0_guess", 6)
    sol_t = solve_tension(guess_t, ca.vertcat(tau_mx, loads))
    backbone_tension = ca.Function(
        "cdr_cosserat_backbone_t", [tau_mx, loads, guess_t], [shoot(sol_t, tau_mx, loads)[4]],
        ["tau", "loads", "w0_guess"], ["points"],
    )
    guess_q, q_s = ca.MX.sym("z_guess", 6 + n), ca.MX.sym("q", n)
    sol_q = solve_displacement(guess_q, ca.vertcat(q_s, loads))
    backbone_displacement = ca.Function(
        "cdr_cosserat_backbone_q", [q_s, loads, guess_q], [shoot(sol_q[:6], sol_q[6:], loads)[4]],
        ["q", "loads", "z_guess"], ["points"],
    )
    return CosseratModel(
        params=prm,
        wrench=wrench,
        shoot=shoot,
        residual_tension=residual_tension,
        residual_displacement=residual_displacement,
        solve_tension=solve_tension,
        solve_displacement=solve_displacement,
        tip_tension=tip_tension,
        tip_displacement=tip_displacement,
        solution_tension=solution_tension,
        solution_displacement=solution_displacement,
        backbone_tension=backbone_tension,
        backbone_displacement=backbone_displacement,
        linearise_displacement=linearise_displacement,
        evaluate_displacement=evaluate_displacement,
        curvature_displacement=curvature_displacement,
    )


def _implicit_tip(name, solver, parts, nz, na, loads):
    """``(a, loads, guess, a_dot) -> (r_tip, J, z, residual, curvature, dz_da)`` by the implicit
    function theorem on ``g(z, a, loads) = 0``, with ``(g, r_tip, inner) = parts(z, a, loads)``.

    ``J = r_a - r_z g_z^{-1} g_a`` and, along the direction ``a_dot``, the second derivative
    ``d^2 r / d eps^2`` of ``eps -> r(z(a + eps a_dot), a + eps a_dot)`` (the ``dJ/dt a_dot``
    term of the tip acceleration): with ``z' = dz/da a_dot`` held fixed,
    ``r'' = D^2 r[z', a_dot] + r_z z''`` and ``z'' = -g_z^{-1} D^2 g[z', a_dot]``.
    Also returns the same without derivatives: ``(a, loads, guess) -> (r_tip, z, residual)``.
    """
    z, a, guess, a_dot = (ca.MX.sym("z", nz), ca.MX.sym("a", na), ca.MX.sym("guess", nz),
                          ca.MX.sym("a_dot", na))
    g_sym, r_sym, inner_sym = parts(z, a, loads)
    f_all = ca.vertcat(g_sym, r_sym)
    f_z = ca.Function(f"{name}_gr", [z, a, loads], [f_all, inner_sym])
    jz = ca.Function(f"{name}_jz", [z, a, loads], [ca.jacobian(f_all, z), ca.jacobian(f_all, a)])

    # the linearisation at a given solution z (no solve): IFT Jacobian, its inverse factor and
    # the second directional derivative; `full` applies it at the root finder's solution
    vals, inner = f_z(z, a, loads)
    jac_z, jac_a = jz(z, a, loads)
    g_z, r_z = jac_z[:nz, :], jac_z[nz:, :]
    g_a, r_a = jac_a[:nz, :], jac_a[nz:, :]
    g_z_inv = ca.solve(g_z, ca.DM.eye(nz), "qr")
    dz_da = -ca.mtimes(g_z_inv, g_a)
    tip_jac = r_a + ca.mtimes(r_z, dz_da)
    res = ca.norm_2(vals[:nz]) + inner  # NaN-propagating, unlike fmax / norm_inf
    # second directional derivative along (z', a_dot)
    eps, dz = ca.MX.sym("eps"), ca.MX.sym("dz", nz)
    f_eps = f_z(z + eps * dz, a + eps * a_dot, loads)[0]
    d2 = ca.Function(f"{name}_d2", [eps, z, dz, a, a_dot, loads],
                     [ca.jacobian(ca.jacobian(f_eps, eps), eps)])
    # with z'' = -g_z^-1 D^2 g: r'' = D^2 r - (r_z g_z^-1) D^2 g, from dz_da and r_z g_z^-1
    dz_da_s, adj_s = ca.MX.sym("dz_da", nz, na), ca.MX.sym("r_z_g_z_inv", 3, nz)
    second_s = d2(0.0, z, ca.mtimes(dz_da_s, a_dot), a, a_dot, loads)
    curvature_given = ca.Function(
        name + "_curvature", [z, a, loads, a_dot, dz_da_s, adj_s],
        [second_s[nz:] - ca.mtimes(adj_s, second_s[:nz])],
        ["z", "a", "loads", "a_dot", "dz_da", "r_z_g_z_inv"], ["curvature"],
    )
    adjoint = ca.mtimes(r_z, g_z_inv)
    curvature = curvature_given(z, a, loads, a_dot, dz_da, adjoint)
    linearise = ca.Function(
        name + "_lin", [z, a, loads, a_dot],
        [vals[nz:], tip_jac, res, curvature, dz_da, g_z_inv, adjoint],
        ["z", "a", "loads", "a_dot"],
        ["r_tip", "J", "residual", "curvature", "dz_da", "g_z_inv", "r_z_g_z_inv"],
    )
    evaluate = ca.Function(
        name + "_eval", [z, a, loads], [vals[:nz], vals[nz:], res],
        ["z", "a", "loads"], ["g", "r_tip", "residual"],
    )
    sol = solver(guess, ca.vertcat(a, loads))
    r_sol, j_sol, res_sol, c_sol, s_sol, _, _ = linearise(sol, a, loads, a_dot)
    full = ca.Function(
        name, [a, loads, guess, a_dot], [r_sol, j_sol, sol, res_sol, c_sol, s_sol],
        ["a", "loads", "guess", "a_dot"], ["r_tip", "J", "z", "residual", "curvature", "dz_da"],
    )
    _, r_light, res_light = evaluate(sol, a, loads)
    light = ca.Function(
        name + "_value", [a, loads, guess], [r_light, sol, res_light],
        ["a", "loads", "guess"], ["r_tip", "z", "residual"],
    )
    return full, light, linearise, evaluate, curvature_given


def tip_position(
    tensions: Sequence[float],
    tip_force: Sequence[float] = (0.0, 0.0, 0.0),
    params: CdrCosseratParams | None = None,
) -> np.ndarray:
    """Tip position of the Cosserat-rod robot for given tendon tensions and tip force.

    Parameters
    ----------
    tensions : sequence of float
        Tension of each tendon, N (>= 0; tendons 1-3 end at the first segment, 4-6 at the second
        for the default robot).
    tip_force : sequence of 3 float
        Force on the tip in the base frame, N (z along the straight backbone, x towards 0 deg).
    params : CdrCosseratParams or None
        Robot parameters; the benchmark robot when None. No gravity.

    Returns
    -------
    numpy.ndarray (3,)
        Tip position in the base frame, m.

    Raises
    ------
    ValueError
        A tension is negative or not finite, or ``tip_force`` is not 3 finite numbers.
    ModelError
        The shooting did not converge; the message gives the residual.
    """
    model = build_cosserat(params)
    force = np.asarray(tip_force, dtype=float).ravel()
    if force.size != 3 or not np.all(np.isfinite(force)):
        raise ValueError(f"tip_force = {tip_force!r}; expected 3 finite numbers (N)")
    tau = _check_tensions(tensions, model.params.n_tendons)
    loads = np.zeros(_N_LOADS)
    loads[0:3] = force
    return model.solve("tension", tau, loads)[0]


def _raise_unconverged(res: float, prm: CdrCosseratParams, inputs, loads) -> None:
    if not res <= RESIDUAL_TOL:
        raise ModelError(
            f"Cosserat shooting did not converge for actuator inputs {np.asarray(inputs).tolist()}"
            f" and loads {np.asarray(loads).tolist()}: residual {res:.3g} > {RESIDUAL_TOL:g} "
            f"(N, N m) after at most {prm.newton_max_iter} Newton iterations"
        )


# ---------------------------------------------------------------------- the plant block
#: Status messages of the plant block, by the order of magnitude of the residual of the
#: shooting solved in the last update (the FMU answers fmi2Error with the message).
STATUS_MESSAGES = (
    "Cosserat shooting did not converge: residual in (1e-9, 1e-6] (N, N m)",
    "Cosserat shooting did not converge: residual in (1e-6, 1e-3] (N, N m)",
    "Cosserat shooting did not converge: residual > 1e-3 (N, N m) or not a number",
)

#: Standard gravity, m/s^2 (the default gravity vector is -G0 e_z: the robot points up).
G0 = 9.80665


def _status_code(res):
    """0 below :data:`RESIDUAL_TOL`, else 1..3 by decade (NaN gives 3)."""
    return ca.if_else(res <= RESIDUAL_TOL, 0,
                      ca.if_else(res <= 1e-6, 1, ca.if_else(res <= 1e-3, 2, 3)))


def build_cdr_cosserat(params: CdrCosseratParams | None = None) -> PlantModel:
    """The Cosserat-rod CDR plant: kinematics, IFT Jacobian, backbone and the
    ``cdr_cosserat_plant`` block.

    Parameters
    ----------
    params : CdrCosseratParams or None
        Rod, tendon and solver parameters (None: the benchmark robot). The tendon actuators (DC
        motor, spool, PID; ranges, home position, RK4 sub-steps) are those of the PCC robot of
        the same :attr:`CdrCosseratParams.robot` (:func:`~ptczd_cosim.plants.cdr.tendon_actuators`).

    Returns
    -------
    PlantModel
        ``kinematics``, ``jacobian`` and ``backbone`` take the tendon displacements (m) with no
        external load; ``block`` is the co-simulation block described below.

    Notes
    -----
    The block is assembled by :func:`~ptczd_cosim.plants.plant_block.assemble_plant_block`
    with the rod as :class:`~ptczd_cosim.plants.plant_block.SolvedKinematics`
    (:func:`solved_rod`), so it has the ports of the PCC plant (``phi_cmd[1..n]`` in;
    ``r_a``, ``r_a_dot``, ``r_a_ddot``, ``phi``, ``J``, ``phi_dot``, ``phi_ddot`` out) plus load
    inputs ``f_tip[1..3]`` (N, base frame), ``f_push[1..3]`` (N, base frame, at the arc length
    given by the parameter ``s_push``), ``gravity`` (0 or 1: switches the weight of backbone
    and disks on) and ``m_load`` (kg, a mass hung from the tip: ``m_load g`` is added to the
    tip force), and outputs ``tau[1..n]`` (tendon tensions, N) and ``residual`` (of the
    shooting, N and N m). Parameters:
    ``phi0[1..n]``, ``s_push`` (m), ``g[1..3]`` (gravity in the base frame, m/s^2; default
    ``(0, 0, -9.80665)``), ``mu`` (mass per unit length of backbone and disks, kg/m).

    State: the actuator states of :mod:`~ptczd_cosim.plants.actuators`, the shooting solution
    ``z = [w0; tau]``, the last linearisation of the rod (see below) and the outputs. The
    update advances the actuators by RK4 (as the PCC plant does), then solves the rod at the
    new actuator state under the loads held over the step, from the predictor
    ``z + dz/dphi (phi_new - phi_old)``, and stores the outputs; ``output`` and ``status`` only
    read the state (no direct feedthrough). So the outputs at ``t_k`` are the equilibrium at
    the actuator state of ``t_k`` under the loads of the step that ended at ``t_k`` (at
    ``t_0``: the unloaded robot): a load acts one communication step after it is set.
    ``status`` reports a residual above :data:`RESIDUAL_TOL` (by decade,
    :data:`STATUS_MESSAGES`), so the FMU answers fmi2Error and
    :meth:`~ptczd_cosim.blocks.base.Block.simulate` raises; the value is the ``residual`` output
    (a diverged solve is stored as 1e300, and the state keeps its last good values, so that
    the error comes from ``status`` with its message rather than from a non-finite state).

    **Linearisation.** A linearisation of the rod is the implicit-function theorem at a
    solution: ``J = d r_a / d phi``, ``dz/dphi``, the inverse of ``dg/dz`` and the second
    directional derivative of the tip along ``phi_dot`` (CasADi AD, see
    :func:`_implicit_tip`); it costs about ten integrations of the rod, a Newton step with
    exact Jacobians as much. While the actuators stay within ``relin_phi`` (m, largest
    component) and the load vector within ``relin_load`` (N) of those of the last
    linearisation, the update solves by chord steps, Newton steps with the stored
    ``(dg/dz)^-1`` (one integration each, at most :data:`CHORD_MAX_STEPS`, stopping at
    :attr:`CdrCosseratParams.newton_tol`), and keeps the linearisation; otherwise, or when the
    chord steps do not reach :data:`RESIDUAL_TOL`, it solves by Newton with exact Jacobians and
    linearises anew. Either way ``r_a`` and the tensions are the equilibrium to the same
    residual tolerance; ``J`` is the one of the last linearisation, which is within
    ``relin_phi`` and ``relin_load`` of the present state (``relin_phi = 0``: a new
    linearisation in every step, the exact derivatives of every step).

    The rod is quasi-static: its shape follows the actuators and the loads instantaneously.
    ``r_a_dot = J phi_dot`` and ``r_a_ddot = J phi_ddot + c`` with ``phi_dot``, ``phi_ddot``
    from the motor model of the present step, ``J`` from the last linearisation and ``c`` the
    second directional derivative ``(d/d phi [J phi_dot]) phi_dot`` along the present
    ``phi_dot`` at the present solution (about three integrations), with the first-order terms
    ``dz/dphi`` and ``(dr/dz) (dg/dz)^-1`` of the last linearisation; with the parameter
    ``rate_curvature = 0``, ``c`` is that of the last linearisation (along its ``phi_dot``),
    which saves those integrations but is wrong by up to the whole term once the motors change
    speed: only for loops that do not use ``r_a_ddot`` (a sensor that differentiates the
    measured position). The loads are inputs
    held over a step; their rates are taken as zero (a step in a load moves ``r_a`` but not
    ``r_a_dot``).

    **Model Exchange.** The block's continuous-time form (the FMUs' Model Exchange interface,
    event-free) has the actuator states as its continuous states: their derivative is the
    actuators' right-hand side, the one the update's RK4 step integrates, which the rod does
    not act on (the drives follow their commands whatever the tendon tensions; no rod state
    enters it). The outputs are solved in the output evaluation: Newton with exact Jacobians
    (the root finder of the update's last resort) from the kept solution continued to the
    present actuator positions, at the present actuator state and loads (so a load acts at
    once, where Co-Simulation sees it one step late), and the implicit-function linearisation
    there: ``J``, ``r_a_dot``, ``r_a_ddot`` are those of the present state, as with
    ``relin_phi = 0`` and ``rate_curvature = 1`` in Co-Simulation (``relin_phi``,
    ``relin_load`` and ``rate_curvature`` do not act). The solution is kept in the state after
    the actuators as the warm start of the next evaluation (it changes the outputs by no more
    than the solver's tolerance); a solve that fails keeps the last solution and answers Error
    with the status message, as in Co-Simulation. The directional derivatives of the
    derivatives and outputs by the actuator states and inputs are CasADi's forward mode through
    the root finder (implicit-function theorem) and the linearisation, exact; the
    ``residual`` output, zero in exact arithmetic, is a diagnostic without derivatives. One
    model structure serves both interfaces, so the outputs are declared to depend on the load
    inputs (which, in Co-Simulation, act one step later).
    """

    prm = CdrCosseratParams() if params is None else params
    with derivative_directions(DERIVATIVE_DIRECTIONS):
        return _plant(prm)


def _plant(prm: CdrCosseratParams) -> PlantModel:
    model = build_cosserat(prm)
    names, descriptions, acts, home = tendon_actuators(prm.robot)
    n = prm.n_tendons
    q = ca.MX.sym("phi", n)
    zero_loads = ca.DM.zeros(_N_LOADS)
    zero_guess = ca.DM.zeros(6 + n)
    # unloaded robot from the straight guess; NaN (never a wrong shape) when Newton fails
    r_q, jac_q, _, res_q, _, _ = model.tip_displacement(q, zero_loads, zero_guess,
                                                        ca.DM.zeros(n))
    ok = res_q <= RESIDUAL_TOL
    kin = ca.Function("cdr_cosserat_kinematics", [q], [ca.if_else(ok, r_q, np.nan)],
                      ["phi"], ["r_a"])
    jacf = ca.Function("cdr_cosserat_jacobian", [q], [ca.if_else(ok, jac_q, np.nan)],
                       ["phi"], ["J"])
    points = model.backbone_displacement(q, zero_loads, zero_guess)
    backbone = ca.Function("cdr_cosserat_backbone", [q], [ca.if_else(ok, points, np.nan)],
                           ["phi"], ["points"])
    block = assemble_plant_block(
        "cdr_cosserat_plant",
        f"{prm.robot.n_segments}-segment tendon-driven continuum robot, quasi-static "
        "Cosserat rod (Rucker and Webster 2011) with elastic tendons, external loads and "
        "DC-motor PID tendon actuators",
        kin, acts, home, prm.robot.n_substeps,
        metadata={
            "robot": "cdr_cosserat",
            "params": repr(prm),
            "source": "Rucker and Webster 2011, IEEE T-RO 27(6) (model); Rao et al. 2021, "
                      "Front. Robot. AI (default geometry and material)",
        },
        solved=solved_rod(model, acts, home),
    )
    return plant_model("cdr_cosserat", kin, jacf, backbone, block, names, descriptions, acts,
                       home, prm)


def solved_rod(model: CosseratModel, actuators: Sequence,
               phi_home: Sequence[float]) -> SolvedKinematics:
    """The rod solved in every update of the ``cdr_cosserat_plant`` block (see
    :func:`build_cdr_cosserat`), for :func:`~ptczd_cosim.plants.plant_block.assemble_plant_block`.

    Parameters
    ----------
    model : CosseratModel
        The rod's functions (displacement mode).
    actuators : sequence of Actuator
        The tendon actuators, one per tendon.
    phi_home : sequence of float
        Initial tendon displacements, m.

    Notes
    -----
    State after the actuators (``5 n``): the solution ``z = [w0; tau]`` (``6 + n``); of the
    last linearisation, the sensitivity ``dz/dphi`` (column-major, ``(6 + n) n``), the inverse
    of ``dg/dz`` (column-major, ``(6 + n)^2``), the actuator positions (``n``), the load vector
    (:data:`LOAD_NAMES`), ``(dr/dz) (dg/dz)^-1`` (column-major, ``3 (6 + n)``) and the
    second-derivative term of ``r_a_ddot`` (3); the outputs.
    Inputs after ``phi_cmd``: ``f_tip`` (3), ``f_push`` (3), ``gravity``, ``m_load``;
    parameters after ``phi0``: ``s_push``, ``g`` (3), ``mu``, ``relin_phi`` (m),
    ``relin_load`` (N), ``rate_curvature`` (0 or 1).
    """
    prm = model.params
    acts, home = tuple(actuators), tuple(phi_home)
    n = prm.n_tendons
    nz = 6 + n
    nxa = 5 * n
    # r_a, r_a_dot and r_a_ddot precede phi, then J (row-major), in the outputs
    phi_at, jac_at = 9, 9 + n
    ny = 9 + 6 * n + n + 1

    def outputs_of(xa, r_a, jac, curv, z_sol, res):
        phi_dot = xa[n:2 * n]
        phi_ddot = actuator_acceleration(acts, xa)
        return plant_output_vector(r_a, ca.mtimes(jac, phi_dot),
                                   ca.mtimes(jac, phi_ddot) + curv, xa[:n], jac, phi_dot,
                                   phi_ddot, z_sol[6:], res)

    # the exact solve and linearisation: Newton from the guess, then the implicit-function
    # theorem at the solution (J, dz/dphi, (dg/dz)^-1 and the second derivative along phi_dot)
    xs, ls, gs = ca.MX.sym("xa", nxa), ca.MX.sym("loads", _N_LOADS), ca.MX.sym("guess", nz)
    z_f = model.solve_displacement(gs, ca.vertcat(xs[:n], ls))
    r_f, jac_f, res_f, curv_f, dz_f, ginv_f, adj_f = model.linearise_displacement(
        z_f, xs[:n], ls, xs[n:2 * n])
    exact = ca.Function(
        "cdr_cosserat_exact", [xs, ls, gs],
        [outputs_of(xs, r_f, jac_f, curv_f, z_f, res_f), z_f, ca.reshape(dz_f, nz * n, 1),
         ca.reshape(ginv_f, nz * nz, 1), ca.vertcat(ca.reshape(adj_f, 3 * nz, 1), curv_f)],
    )
    # the chord iteration: Newton steps with (dg/dz)^-1 of the last linearisation, each one
    # integration of the rod; a step is taken only while the residual is above newton_tol
    zc, gc, ginv_s = ca.MX.sym("z", nz), ca.MX.sym("g", nz), ca.MX.sym("g_z_inv", nz * nz)
    qc, rc, resc = ca.MX.sym("q", n), ca.MX.sym("r_tip", 3), ca.MX.sym("residual")
    z_step = zc - ca.mtimes(ca.reshape(ginv_s, nz, nz), gc)
    g_step, r_step, res_step = model.evaluate_displacement(z_step, qc, ls)
    args = [zc, gc, rc, resc, ginv_s, qc, ls]
    chord = ca.Function.if_else(
        "cdr_cosserat_chord",
        ca.Function("cdr_cosserat_chord_step", args, [z_step, g_step, r_step, res_step]),
        ca.Function("cdr_cosserat_chord_done", args, [zc, gc, rc, resc]),
    )

    # state layout: actuators, warm start z, its sensitivity dz/dphi (column-major),
    # (dg/dz)^-1 (column-major), the actuators and loads of the last linearisation, its
    # second-derivative term, outputs
    o_z = nxa
    o_s = o_z + nz
    o_g = o_s + nz * n
    o_pr = o_g + nz * nz
    o_lr = o_pr + n
    o_c = o_lr + _N_LOADS
    o_y = o_c + 3 * nz + 3

    zt, qt, lt, vt = (ca.MX.sym("z", nz), ca.MX.sym("q", n), ca.MX.sym("loads", _N_LOADS),
                      ca.MX.sym("q_dot", n))
    st, ct = ca.MX.sym("s", nz * n), ca.MX.sym("lin", 3 * nz + 3)
    curvature_term = ca.Function.if_else(
        "cdr_cosserat_curvature_term",
        ca.Function("cdr_cosserat_curvature_now", [zt, qt, lt, vt, st, ct], [
            model.curvature_displacement(zt, qt, lt, vt, ca.reshape(st, nz, n),
                                         ca.reshape(ct[:3 * nz], 3, nz))]),
        ca.Function("cdr_cosserat_curvature_held", [zt, qt, lt, vt, st, ct], [ct[3 * nz:]]),
    )

    def init(xa0, p):
        loads0 = ca.DM.zeros(_N_LOADS)
        y0, z0, s0, g0, c0 = exact(xa0, loads0, ca.DM.zeros(nz))
        return z0, s0, g0, xa0[:n], loads0, c0, y0

    def loads_of(u, p):
        """The load vector (LOAD_NAMES) from the block's inputs and parameters."""
        f_tip, f_push, grav, m_load = u[n:n + 3], u[n + 3:n + 6], u[n + 6], u[n + 7]
        s_push, g_vec, mu = p[n], p[n + 1:n + 4], p[n + 4]
        return ca.vertcat(f_tip + m_load * g_vec, f_push, s_push, grav * mu * g_vec)

    def predictor(x, phi_new):
        """First-order continuation of the kept solution to the actuator positions phi_new."""
        guess, sens, y_prev = x[o_z:o_s], x[o_s:o_g], x[o_y:]
        phi_prev = y_prev[phi_at:phi_at + n]
        return guess + ca.mtimes(ca.reshape(sens, nz, n), phi_new - phi_prev)

    def kept_if_solved(x, y_new, parts_new):
        """The new state after the actuators when the solve converged; else the last outputs,
        warm start and linearisation, with the residual (NaN included) stored as a finite
        number above the tolerance for `status`, so that the error comes from `status` with its
        message rather than from a non-finite state."""
        y_prev = x[o_y:]
        ok = y_new[-1] <= RESIDUAL_TOL
        stored_res = ca.if_else(y_new[-1] <= 1e300, y_new[-1], 1e300)
        y_next = ca.vertcat(ca.if_else(ok, y_new[:-1], y_prev[:-1]), stored_res)
        old = (x[o_z:o_s], x[o_s:o_g], x[o_g:o_pr], x[o_pr:o_lr], x[o_lr:o_c], x[o_c:o_y])
        return (*(ca.if_else(ok, a, b) for a, b in zip(parts_new, old, strict=True)), y_next)

    def continuous(x, u, p):
        # Model Exchange: Newton with exact Jacobians from the predictor of the kept solution,
        # at the present actuator state and loads, and a new linearisation there; the
        # residual, zero in exact arithmetic, is a diagnostic without derivatives (that of a
        # 2-norm at ~0 is 0/0)
        loads = loads_of(u, p)
        xa = x[:nxa]
        y_e, z_e, s_e, g_e, c_e = exact(xa, loads, predictor(x, xa[:n]))
        y_kept = kept_if_solved(x, y_e, (z_e, s_e, g_e, xa[:n], loads, c_e))
        y = y_kept[-1]
        return ca.vertcat(y[:-1], ca.stop_diff(y[-1], 1)), y_kept

    def update(x, u, p, xa_next):
        relin_phi, relin_load, every_step = p[n + 5], p[n + 6], p[n + 7]
        loads = loads_of(u, p)
        sens, ginv = x[o_s:o_g], x[o_g:o_pr]
        phi_ref, loads_ref, lin_ref, y_prev = x[o_pr:o_lr], x[o_lr:o_c], x[o_c:o_y], x[o_y:]
        phi_new = xa_next[:n]
        predicted = predictor(x, phi_new)

        # keep the last linearisation while the actuators and the loads stay near it
        near = ca.logic_and(ca.norm_inf(phi_new - phi_ref) <= relin_phi,
                            ca.norm_inf(loads - loads_ref) <= relin_load)
        g_p, r_p, res_p = model.evaluate_displacement(predicted, phi_new, loads)
        z_k, g_k, r_k, res_k = predicted, g_p, r_p, res_p
        for _ in range(CHORD_MAX_STEPS):
            go = ca.norm_inf(g_k) > prm.newton_tol
            z_k, g_k, r_k, res_k = chord(go, z_k, g_k, r_k, res_k, ginv, phi_new, loads)
        solved = res_k <= RESIDUAL_TOL
        kept = ca.logic_and(near, solved)
        jac_ref = ca.reshape(y_prev[jac_at:jac_at + 3 * n], n, 3).T
        # the second-derivative term along the present phi_dot, with the kept first-order terms
        # (rate_curvature = 1), or the term of the last linearisation (0)
        curv_k = curvature_term(every_step, z_k, phi_new, loads, xa_next[n:2 * n], sens, lin_ref)
        y_kept = outputs_of(xa_next, r_k, jac_ref, curv_k, z_k, res_k)

        # else a new linearisation at the chord iterate and, if it has not converged, chord steps
        # with it; Newton with exact Jacobians from there when those fail too (only evaluated then)
        xk, lk, zk, gk, rk = (ca.MX.sym("xa", nxa), ca.MX.sym("loads", _N_LOADS),
                              ca.MX.sym("z", nz), ca.MX.sym("g", nz), ca.MX.sym("r", 3))
        resk, yk, sk, ik, pk, ck = (ca.MX.sym("residual"), ca.MX.sym("y", ny),
                                    ca.MX.sym("s", nz * n), ca.MX.sym("g_z_inv", nz * nz),
                                    ca.MX.sym("p", n), ca.MX.sym("c", 3 * nz + 3))
        args = [xk, lk, zk, gk, rk, resk, yk, sk, ik, pk, ck]
        keep = ca.Function("cdr_cosserat_keep", args, [yk, zk, sk, ik, pk, lk, ck])
        _, jac_l, _, curv_l, dz_l, ginv_l, adj_l = model.linearise_displacement(
            zk, xk[:n], lk, xk[n:2 * n])
        ginv_l = ca.reshape(ginv_l, nz * nz, 1)
        z2, g2, r2, res2 = zk, gk, rk, resk
        for _ in range(CHORD_MAX_STEPS):
            z2, g2, r2, res2 = chord(ca.norm_inf(g2) > prm.newton_tol, z2, g2, r2, res2, ginv_l,
                                     xk[:n], lk)
        lin_args = [xk, lk, zk, z2, r2, res2, jac_l, curv_l, ca.reshape(dz_l, nz * n, 1), ginv_l,
                    ca.reshape(adj_l, 3 * nz, 1)]
        lin_syms = [ca.MX.sym(f"a{i}", a.sparsity()) for i, a in enumerate(lin_args)]
        xq, lq, zq, z2q, r2q, res2q, jq, cq, sq, iq, aq = lin_syms
        accept = ca.Function(
            "cdr_cosserat_accept", lin_syms,
            [outputs_of(xq, r2q, jq, cq, z2q, res2q), z2q, sq, iq, xq[:n], lq,
             ca.vertcat(aq, cq)])
        y_e, z_e, s_e, g_e, c_e = exact(xq, lq, zq)
        resolve = ca.Function("cdr_cosserat_resolve", lin_syms,
                              [y_e, z_e, s_e, g_e, xq[:n], lq, c_e])
        finish = ca.Function.if_else("cdr_cosserat_finish", accept, resolve)
        relinearise = ca.Function("cdr_cosserat_relinearise", args,
                                  list(finish(res2 <= RESIDUAL_TOL, *lin_args)))
        pick = ca.Function.if_else("cdr_cosserat_pick", keep, relinearise)
        # a new linearisation starts from the chord iterate unless it went astray (NaN included)
        better = res_k <= res_p
        start = [ca.if_else(better, a, b) for a, b in ((z_k, predicted), (g_k, g_p), (r_k, r_p),
                                                       (res_k, res_p))]
        y_new, z_new, s_new, g_new, p_new, l_new, c_new = pick(
            kept, xa_next, loads, *start, y_kept, sens, ginv, phi_ref, lin_ref)

        # a failed solve keeps the state finite (kept_if_solved)
        return kept_if_solved(x, y_new, (z_new, s_new, g_new, p_new, l_new, c_new))

    inputs = (
        *vector_variables("f_tip", 3, "N", "external force on the tip, base frame"),
        *vector_variables("f_push", 3, "N", "external point force at s_push, base frame"),
        Variable("gravity", "1", "1: weight of backbone and disks on, 0: off", 0.0, 0.0, 1.0),
        Variable("m_load", "kg", "mass hung from the tip (adds m_load g to the tip force)",
                 0.0, 0.0, None),
    )
    parameters = (
        Variable("s_push", "m", "arc length at which f_push acts", prm.length / 2, 0.0,
                 prm.length),
        *vector_variables("g", 3, "m/s2", "gravity in the base frame", (0.0, 0.0, -G0)),
        Variable("mu", "kg/m", "mass per unit length of backbone and disks",
                 prm.mass_per_length, 0.0, None),
        Variable("relin_phi", "m", "actuator motion (largest component) since the last "
                 "linearisation of the rod above which it is linearised anew (0: every step)",
                 RELIN_PHI, 0.0, None),
        Variable("relin_load", "N", "load change (largest component of the load vector) "
                 "since the last linearisation above which it is linearised anew",
                 RELIN_LOAD, 0.0, None),
        Variable("rate_curvature", "1", "1: the second-derivative term of r_a_ddot along the "
                 "present phi_dot in every step; 0: that of the last linearisation (cheaper; "
                 "for loops whose sensor differentiates r_a)", 1.0, 0.0, 1.0),
    )
    outputs = (
        *vector_variables("tau", n, "N", "tendon tension"),
        Variable("residual", "1", "residual of the Cosserat shooting (N and N m, 2-norm)", 0.0),
    )
    zname = [f"w0[{i + 1}]" for i in range(6)] + [f"tau_guess[{i + 1}]" for i in range(n)]
    sname = [f"dz_dphi[{i + 1},{j + 1}]" for j in range(n) for i in range(nz)]
    gname = [f"g_z_inv[{i + 1},{j + 1}]" for j in range(nz) for i in range(nz)]
    refname = ([f"phi_lin[{i + 1}]" for i in range(n)]
               + [f"loads_lin.{name}" for name in LOAD_NAMES]
               + [f"r_z_g_z_inv[{i + 1},{j + 1}]" for j in range(nz) for i in range(3)]
               + [f"curvature_lin[{i + 1}]" for i in range(3)])
    yname = [f"y.{v.name}" for v in (*plant_output_variables(acts, home), *outputs)]
    if len(yname) != ny:
        raise ModelError(f"cdr_cosserat_plant: {len(yname)} outputs; the state holds {ny}")
    return SolvedKinematics(
        inputs=inputs,
        parameters=parameters,
        outputs=outputs,
        state_names=(*zname, *sname, *gname, *refname, *yname),
        init=init,
        update=update,
        output=lambda x: x[o_y:],
        status=lambda x: _status_code(x[-1]),
        status_messages=STATUS_MESSAGES,
        continuous=continuous,
        metadata={
            "feedthrough": "none in Co-Simulation: the outputs are solved in the update and "
                           "kept in the state; Model Exchange solves them at the present "
                           "actuator state and loads",
            "rates": "r_a_dot = J phi_dot; r_a_ddot = J phi_ddot + second directional "
                     "derivative along phi_dot (by AD of the implicit tip map, at the present "
                     "solution); J and the first-order terms from the last linearisation, "
                     "within relin_phi and relin_load of the present state; load rates taken "
                     "as zero",
        },
    )
