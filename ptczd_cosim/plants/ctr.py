"""The concentric tube robot (CTR): torsionally rigid, constant-curvature sections.

Tubes are listed inner to outer, ``i = 1..N``. Tube ``i`` has length ``L_i``, a straight
proximal part and a precurved distal part of length ``Lc_i`` with precurvature ``kappa_i``
(1/m), bending stiffness ``E_i I_i``. Its base is rotated by ``alpha_i`` (rad) and translated by
``beta_i`` (m, ``beta_i <= 0``: the base lies behind the constraint plane at arc length 0), so it
occupies arc lengths ``[beta_i, beta_i + L_i]`` and is precurved on
``[beta_i + L_i - Lc_i, beta_i + L_i]``; the part at negative arc length is held straight by the
actuation unit.

Torsionally rigid model (Webster, Romano and Cowan, "Mechanics of precurved-tube continuum
robots", IEEE T-RO 25(1), 2009, sec. IV; Webster and Jones 2010, sec. 3.1.3): every tube keeps
its base angle ``alpha_i`` along its length, and where several tubes overlap they bend together
with the stiffness-weighted curvature

.. math::

    u(s) = \\frac{\\sum_{i \\in P(s)} E_i I_i \\, \\kappa_i(s) (\\cos\\alpha_i, \\sin\\alpha_i)}
                {\\sum_{i \\in P(s)} E_i I_i},

with ``P(s)`` the tubes present at ``s`` and ``kappa_i(s)`` their precurvature there (0 on the
straight part); a tube at angle ``alpha_i`` bends toward ``(cos alpha_i, sin alpha_i, 0)`` of
the twist-free backbone frame (``u`` is a bending direction times curvature, the angular rate
of the frame being ``(-u_y, u_x, 0)``).

``u`` is constant between consecutive transition points (the tube ends and the starts of the
precurved parts), so the backbone is a chain of circular arcs
(:func:`~ptczd_cosim.plants.arcs.arc_chain`). The transition points are ordered with a min/max
sorting network and each section's tube set is read at its midpoint, so the model is one CasADi
expression, differentiable almost everywhere (it has kinks where two transitions cross,
as the physics does) and code-generatable.

The actuators are ``phi = (alpha_1..alpha_N, beta_1..beta_N)``. Admissible actuation
(tubes inner to outer): ``beta_1 <= beta_2 <= ... <= beta_N <= 0`` and
``L_N + beta_N <= ... <= L_2 + beta_2 <= L_1 + beta_1``. :meth:`PlantModel.check_actuators`
raises :class:`~ptczd_cosim.errors.ModelError` naming the broken inequality, and the block's
``status`` reports it for the *actual* tube positions during a run; since the position loops
overshoot a command step by about 15 %, commands should keep a margin from these bounds.

Default tube set: lengths 431, 332, 174 mm; precurved lengths 103, 113, 134 mm; Young's moduli
64.4, 52.5, 47.2 GPa; second moments of area 0.0601, 0.3267, 0.8432e-12 m^4; precurvatures 21.3,
13.1, 3.5 1/m: the three-tube set of Grassmann, Modes and Burgner-Kahrs, "Learning the forward
and inverse kinematics of a 6-DOF concentric tube continuum robot in SE(3)", IEEE/RSJ IROS 2018.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .actuators import (
    DEFAULT_LOOP_SPEC,
    SMALL_DC_MOTOR,
    LoopSpec,
    MotorParams,
    Transmission,
    make_actuator,
)
from .arcs import arc_chain
from .model import PlantModel, as_tuple, check_finite, check_positive, plant_model
from .plant_block import DEFAULT_SUBSTEPS, assemble_plant_block

__all__ = [
    "CtrParams",
    "TUBE_ROTATION",
    "TUBE_TRANSLATION",
    "build_ctr",
    "ctr_kinematics",
    "ctr_actuators",
    "ctr_constraints",
    "ctr_constraint_messages",
    "sort_network",
]

#: Tube rotation stage: 16:1 gearing (gearhead plus belt) onto a tube carrier with about
#: 2e-5 kg m^2 of inertia (a 30 mm aluminium pulley with collet); 0.16 N m at the tube.
TUBE_ROTATION = Transmission(kind="rotary", gear_ratio=16.0, load_inertia=2e-5)
#: Tube translation stage: 4:1 gearing onto a lead screw with 2 mm lead moving a 0.3 kg
#: carriage (with the rotation stage on it); up to 126 N of thrust.
TUBE_TRANSLATION = Transmission(kind="lead_screw", gear_ratio=4.0, screw_lead=2e-3,
                                load_inertia=0.3)

#: Rotation range of each tube for validating initial positions, rad (two turns either way).
ALPHA_RANGE = 4.0 * math.pi


@dataclass(frozen=True)
class CtrParams:
    """Tube set and actuation of a concentric tube robot (tubes inner to outer).

    Parameters
    ----------
    lengths : tuple of float
        Overall tube lengths ``L_i``, m.
    curved_lengths : tuple of float
        Lengths of the precurved distal parts ``Lc_i`` (0 < Lc_i <= L_i), m.
    youngs_moduli : tuple of float
        ``E_i``, Pa.
    second_moments : tuple of float
        Second moments of area ``I_i``, m^4.
    precurvatures : tuple of float
        ``kappa_i`` of the precurved parts, 1/m (finite; sign flips the bending direction).
    phi_home : tuple of float or None
        Initial ``(alpha_1..alpha_N [rad], beta_1..beta_N [m])``; None: all tubes at angle 0,
        the outer tube's base at -10 mm and each inner tube's end 50 mm beyond the end of the
        next outer tube (``beta = (-167, -118, -10) mm`` for the default set, every precurved
        part outside).
    n_points_per_section : int
        Backbone points per constant-curvature section (there are ``2N`` sections).
    n_substeps : int
        RK4 steps per communication step.
    motor : MotorParams
        Motor of every stage.
    rotation, translation : Transmission
        Rotation and translation stages.
    loop_spec : LoopSpec
        Position-loop design of every stage.
    """

    lengths: tuple[float, ...] = (431e-3, 332e-3, 174e-3)
    curved_lengths: tuple[float, ...] = (103e-3, 113e-3, 134e-3)
    youngs_moduli: tuple[float, ...] = (64.4e9, 52.5e9, 47.2e9)
    second_moments: tuple[float, ...] = (0.0601e-12, 0.3267e-12, 0.8432e-12)
    precurvatures: tuple[float, ...] = (21.3, 13.1, 3.5)
    phi_home: tuple[float, ...] | None = None
    n_points_per_section: int = 8
    n_substeps: int = DEFAULT_SUBSTEPS
    motor: MotorParams = SMALL_DC_MOTOR
    rotation: Transmission = TUBE_ROTATION
    translation: Transmission = TUBE_TRANSLATION
    loop_spec: LoopSpec = DEFAULT_LOOP_SPEC

    def __post_init__(self) -> None:
        n = len(self.lengths)
        if n < 1:
            raise ValueError("lengths is empty; expected at least one tube")
        for name in ("curved_lengths", "youngs_moduli", "second_moments", "precurvatures"):
            as_tuple(name, getattr(self, name), n)
        for i in range(n):
            length = check_positive(f"lengths[{i}]", self.lengths[i], "m")
            lc = check_positive(f"curved_lengths[{i}]", self.curved_lengths[i], "m")
            if lc > length:
                raise ValueError(
                    f"curved_lengths[{i}] = {lc} m exceeds lengths[{i}] = {length} m; expected "
                    "0 < curved length <= tube length"
                )
            check_positive(f"youngs_moduli[{i}]", self.youngs_moduli[i], "Pa")
            check_positive(f"second_moments[{i}]", self.second_moments[i], "m^4")
            check_finite(f"precurvatures[{i}]", self.precurvatures[i], "1/m")
        if self.phi_home is not None:
            for i, v in enumerate(as_tuple("phi_home", self.phi_home, 2 * n)):
                check_finite(f"phi_home[{i}]", v, "rad or m")
        if int(self.n_points_per_section) != self.n_points_per_section or \
                self.n_points_per_section < 1:
            raise ValueError(
                f"n_points_per_section = {self.n_points_per_section!r}; expected an integer >= 1"
            )

    @property
    def n_tubes(self) -> int:
        return len(self.lengths)

    def default_home(self) -> tuple[float, ...]:
        """``phi_home`` or the default initial actuation (see the class docstring)."""
        if self.phi_home is not None:
            return tuple(float(v) for v in self.phi_home)
        n = self.n_tubes
        betas = [-10e-3] * n
        for i in reversed(range(n - 1)):
            betas[i] = min(betas[i + 1], betas[i + 1] + self.lengths[i + 1] + 50e-3
                           - self.lengths[i])
        return (0.0,) * n + tuple(betas)


def sort_network(values: list) -> list:
    """Ascending order of CasADi scalars by an odd-even transposition network of fmin/fmax."""
    v = list(values)
    n = len(v)
    for rnd in range(n):
        for i in range(rnd % 2, n - 1, 2):
            lo, hi = ca.fmin(v[i], v[i + 1]), ca.fmax(v[i], v[i + 1])
            v[i], v[i + 1] = lo, hi
    return v


def _sections(params: CtrParams, phi):
    """Lengths and curvature vectors of the 2N constant-curvature sections, base to tip."""
    n = params.n_tubes
    alpha, beta = phi[:n], phi[n:2 * n]
    ends = [ca.fmax(0, beta[i] + params.lengths[i]) for i in range(n)]
    curve_starts = [ca.fmax(0, beta[i] + params.lengths[i] - params.curved_lengths[i])
                    for i in range(n)]
    points = sort_network([0 * beta[0], *curve_starts, *ends])
    stiffness = [params.youngs_moduli[i] * params.second_moments[i] for i in range(n)]
    sections = []
    for j in range(len(points) - 1):
        length = points[j + 1] - points[j]
        mid = 0.5 * (points[j] + points[j + 1])
        num_x, num_y, den = 0, 0, 0
        for i in range(n):
            present = ca.if_else(mid < ends[i], 1, 0)
            curved = present * ca.if_else(mid > curve_starts[i], 1, 0)
            den = den + stiffness[i] * present
            weight = stiffness[i] * params.precurvatures[i] * curved
            num_x = num_x + weight * ca.cos(alpha[i])
            num_y = num_y + weight * ca.sin(alpha[i])
        # an empty (zero-length) section past the last tube end has no tube; any curvature will
        # do there, 0 avoids 0/0
        safe_den = ca.if_else(den > 0, den, 1)
        sections.append((length, num_x / safe_den, num_y / safe_den))
    return sections


def ctr_kinematics(params: CtrParams, phi, n_points: int | None = None):
    """Tip position (3x1, m), or with ``n_points`` per section the backbone (3 x K), for ``phi``."""
    arcs = ((u_x, u_y, length) for length, u_x, u_y in _sections(params, phi))
    return arc_chain(arcs, n_points)


def ctr_constraint_messages(n: int) -> tuple[str, ...]:
    """One message per entry of :func:`ctr_constraints`."""
    msgs = [f"tube bases must satisfy beta_{i + 1} <= beta_{i + 2} (inner behind outer)"
            for i in range(n - 1)]
    msgs.append(f"the outer tube base must satisfy beta_{n} <= 0 (behind the constraint plane)")
    msgs += [f"tube ends must satisfy L_{i + 2} + beta_{i + 2} <= L_{i + 1} + beta_{i + 1} "
             "(inner tube extends beyond outer)" for i in range(n - 1)]
    return tuple(msgs)


def ctr_constraints(params: CtrParams, phi):
    """``g(phi)``, admissible when every entry is >= 0 (order of
    :func:`ctr_constraint_messages`), m."""
    n = params.n_tubes
    beta = phi[n:2 * n]
    ends = [beta[i] + params.lengths[i] for i in range(n)]
    g = [beta[i + 1] - beta[i] for i in range(n - 1)]
    g.append(-beta[n - 1])
    g += [ends[i] - ends[i + 1] for i in range(n - 1)]
    return ca.vertcat(*g)


def ctr_actuators(params: CtrParams) -> tuple[list[str], list[str], list]:
    """Names, descriptions and channels of the rotation and translation stages (the order of
    ``phi``), shared by every CTR model of this tube set."""
    n = params.n_tubes
    names, descriptions, actuators = [], [], []
    for i in range(n):
        nm, desc = f"alpha_{i + 1}", f"base rotation of tube {i + 1} (inner to outer), rad"
        names.append(nm)
        descriptions.append(desc)
        actuators.append(make_actuator(nm, desc, params.rotation, -ALPHA_RANGE, ALPHA_RANGE,
                                       params.motor, params.loop_spec))
    for i in range(n):
        nm = f"beta_{i + 1}"
        desc = f"base translation of tube {i + 1} (inner to outer), m, <= 0"
        names.append(nm)
        descriptions.append(desc)
        actuators.append(make_actuator(nm, desc, params.translation, -params.lengths[i], 0.0,
                                       params.motor, params.loop_spec))
    return names, descriptions, actuators


def build_ctr(params: CtrParams | None = None) -> PlantModel:
    """The CTR plant: kinematics, exact Jacobian, backbone and the ``ctr_plant`` block.

    Parameters
    ----------
    params : CtrParams or None
        None: the default three-tube set (see the module docstring).

    Raises
    ------
    ModelError
        The initial actuation violates the actuation constraints.
    """
    params = CtrParams() if params is None else params
    n = params.n_tubes
    phi = ca.SX.sym("phi", 2 * n)
    kin = ca.Function("ctr_kinematics", [phi], [ctr_kinematics(params, phi)], ["phi"], ["r_a"])
    jac = ca.Function("ctr_jacobian", [phi], [ca.jacobian(kin(phi), phi)], ["phi"], ["J"])
    backbone = ca.Function(
        "ctr_backbone", [phi], [ctr_kinematics(params, phi, params.n_points_per_section)],
        ["phi"], ["points"],
    )
    constraint = ca.Function("ctr_constraints", [phi], [ctr_constraints(params, phi)],
                             ["phi"], ["g"])
    messages = ctr_constraint_messages(n)

    names, descriptions, actuators = ctr_actuators(params)
    home = params.default_home()
    model_meta = {
        "robot": "ctr", "params": repr(params),
        "source": "Grassmann, Modes and Burgner-Kahrs, IROS 2018 (default tube set)",
    }
    block = assemble_plant_block(
        "ctr_plant",
        f"{n}-tube concentric tube robot (torsionally rigid constant-curvature model) with "
        "DC-motor PID rotation and translation stages",
        kin, actuators, home, params.n_substeps, constraint, messages, model_meta,
    )
    model = plant_model("ctr", kin, jac, backbone, block, names, descriptions, actuators, home,
                        params, constraint, messages)
    model.check_actuators(np.asarray(home))
    return model
