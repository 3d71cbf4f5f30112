"""The cable-driven continuum robot (CDR): piecewise constant curvature from tendon displacements.

Kinematics after Webster and Jones, "Design and kinematic modeling of constant curvature
continuum robots: a review", IJRR 29(13), 2010, sec. 3.1.1 (tendon-driven robots), with an
inextensible backbone and straight tendon routing. Segment ``j`` (length ``l_j``) bends with a
constant curvature vector ``k_j = kappa_j (cos phi_j, sin phi_j)`` in the local, twist-free frame
at its base. A tendon at pitch radius ``d`` and angle ``sigma`` (in that frame) that passes
through segments ``1..j`` and ends at the tip of segment ``j`` is shortened by

.. math::

    q = d \\sum_{i \\le j} l_i \\, (k_{i,x} \\cos\\sigma + k_{i,y} \\sin\\sigma)

(Webster and Jones 2010, eq. 19: :math:`\\Delta l = -l\\kappa d \\cos(\\sigma - \\phi)` per
segment; a distal tendon runs straight through the proximal segments and picks up their
bending). The actuators are the tendon displacements ``q`` (m, positive = pulled). With three or
more tendons per segment the map ``k -> q`` has more equations than unknowns; the model takes
the least-squares curvature, i.e. ``sum_{i<=j} l_i k_i = A_j^+ q_j / d_j`` with
``A_j = [cos sigma, sin sigma]`` of the segment's tendons, so the common-mode part of a
segment's tendon displacements (which an inextensible backbone cannot follow) has no effect.
The tip frame is the product of the arcs of :func:`~ptczd_cosim.plants.arcs.arc_chain`, smooth
at the straight configuration.

Default parameters: the two-segment benchmark robot of Rao et al. 2021 (see
:class:`~ptczd_cosim.plants.routing.TendonRouting`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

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
from .routing import TendonRouting, routing_matrix

__all__ = [
    "CdrParams",
    "TENDON_SPOOL",
    "build_cdr",
    "cdr_kinematics",
    "segment_curvatures",
    "tendon_actuators",
]

#: Tendon spool: 29:1 planetary gearhead and a 5 mm spool, so the motor's 10 mNm limit pulls
#: a tendon with up to 58 N (the benchmark robot uses tensions of a few N, Rao et al. 2021) and
#: 1 mm of tendon is 5.8 motor revolutions (fine resolution for mm-scale displacements).
#: Tendon and spool inertia are negligible next to the rotor's.
TENDON_SPOOL = Transmission(kind="spool", gear_ratio=29.0, spool_radius=5e-3)

@dataclass(frozen=True)
class CdrParams:
    """Tendon routing and tendon actuators of a multi-segment tendon-driven robot.

    The same parameter set describes the robot for the PCC model here and for the Cosserat rod
    of :mod:`~ptczd_cosim.plants.cdr_cosserat`.

    Parameters
    ----------
    routing : TendonRouting
        Segments, pitch radii and tendon angles (m, rad).
    max_bend_angle : float
        Largest bending angle per segment (rad) used for the actuator ranges: the tendons of
        segment ``j`` may move by ``d_j * j * max_bend_angle``.
    phi_home : tuple of float or None
        Initial tendon displacements (m), segment by segment; None: straight (all zero).
    n_backbone_points : int
        Points per segment in :attr:`PlantModel.backbone` (plus the base point).
    n_substeps : int
        RK4 steps per communication step.
    motor : MotorParams
        Motor of every tendon.
    transmission : Transmission
        Spool and gearing of every tendon.
    loop_spec : LoopSpec
        Position-loop design of every tendon.
    """

    routing: TendonRouting = field(default=TendonRouting())
    max_bend_angle: float = math.pi / 2
    phi_home: tuple[float, ...] | None = None
    n_backbone_points: int = 20
    n_substeps: int = DEFAULT_SUBSTEPS
    motor: MotorParams = SMALL_DC_MOTOR
    transmission: Transmission = field(default=TENDON_SPOOL)
    loop_spec: LoopSpec = DEFAULT_LOOP_SPEC

    def __post_init__(self) -> None:
        if not isinstance(self.routing, TendonRouting):
            raise ValueError(f"routing = {self.routing!r}; expected a TendonRouting")
        mba = check_positive("max_bend_angle", self.max_bend_angle, "rad")
        if mba > math.pi:
            raise ValueError(f"max_bend_angle = {mba}; expected 0 < max_bend_angle <= pi rad")
        if self.phi_home is not None:
            home = as_tuple("phi_home", self.phi_home, self.n_tendons)
            for i, v in enumerate(home):
                check_finite(f"phi_home[{i}]", v, "m")
        if int(self.n_backbone_points) != self.n_backbone_points or self.n_backbone_points < 1:
            raise ValueError(
                f"n_backbone_points = {self.n_backbone_points!r}; expected an integer >= 1"
            )

    @property
    def n_segments(self) -> int:
        return self.routing.n_segments

    @property
    def n_tendons(self) -> int:
        return self.routing.n_tendons


def segment_curvatures(params: CdrParams, phi) -> list:
    """Curvature vectors ``k_j`` (2x1, 1/m) of every segment from tendon displacements ``phi``.

    ``sum_{i<=j} l_i k_i = A_j^+ q_j / d_j`` (least squares, see the module docstring).
    """
    routing = params.routing
    out, offset, bent = [], 0, 0
    for j, angles in enumerate(routing.tendon_angles):
        m = len(angles)
        q_j = phi[offset:offset + m]
        offset += m
        a_pinv = ca.DM(np.linalg.pinv(routing_matrix(angles)))
        total = ca.mtimes(a_pinv, q_j) / routing.pitch_radii[j]  # sum_{i<=j} l_i k_i
        l_j = routing.segment_lengths[j]
        out.append((total - bent) / l_j)
        bent = total
    return out


def cdr_kinematics(params: CdrParams, phi, n_points: int | None = None):
    """Tip position (3x1, m), or with ``n_points`` the backbone points (3 x K), for ``phi``."""
    curvatures = segment_curvatures(params, phi)
    arcs = ((k_j[0], k_j[1], l_j)
            for k_j, l_j in zip(curvatures, params.routing.segment_lengths, strict=True))
    return arc_chain(arcs, n_points)


def tendon_actuators(params: CdrParams) -> tuple[tuple[str, ...], tuple[str, ...], tuple,
                                                  tuple[float, ...]]:
    """Names, descriptions, actuator channels and home positions of the robot's tendons.

    One DC-motor PID spool per tendon (m, positive when pulled), numbered segment by segment;
    the tendons of segment ``j`` (one-based) range over ``+-d_j j max_bend_angle``. Shared by
    the PCC and the Cosserat plants.
    """
    routing = params.routing
    names, descriptions, actuators = [], [], []
    for j, angles in enumerate(routing.tendon_angles):
        limit = routing.pitch_radii[j] * (j + 1) * params.max_bend_angle
        for k, a in enumerate(angles):
            nm = f"tendon {j + 1}.{k + 1}"
            desc = (f"displacement of tendon {k + 1} of segment {j + 1} at "
                    f"{math.degrees(a):.6g} deg, m, positive when pulled")
            names.append(nm)
            descriptions.append(desc)
            actuators.append(make_actuator(nm, desc, params.transmission, -limit, limit,
                                           params.motor, params.loop_spec))
    n = params.n_tendons
    home = tuple(params.phi_home) if params.phi_home is not None else (0.0,) * n
    return tuple(names), tuple(descriptions), tuple(actuators), home


def build_cdr(params: CdrParams | None = None) -> PlantModel:
    """The CDR plant: kinematics, exact Jacobian, backbone and the ``cdr_plant`` block.

    Parameters
    ----------
    params : CdrParams or None
        None: the benchmark robot of Rao et al. 2021 (see the module docstring), straight.
    """
    params = CdrParams() if params is None else params
    n = params.n_tendons
    phi = ca.SX.sym("phi", n)
    kin = ca.Function("cdr_kinematics", [phi], [cdr_kinematics(params, phi)], ["phi"], ["r_a"])
    jac = ca.Function(
        "cdr_jacobian", [phi], [ca.jacobian(kin(phi), phi)], ["phi"], ["J"]
    )
    backbone = ca.Function(
        "cdr_backbone", [phi], [cdr_kinematics(params, phi, params.n_backbone_points)],
        ["phi"], ["points"],
    )
    names, descriptions, actuators, home = tendon_actuators(params)
    block = assemble_plant_block(
        "cdr_plant",
        f"{params.n_segments}-segment tendon-driven continuum robot (PCC, Webster and Jones "
        "2010) with DC-motor PID tendon actuators",
        kin, actuators, home, params.n_substeps,
        metadata={"robot": "cdr", "params": repr(params),
                  "source": "Rao et al. 2021, Front. Robot. AI 7:630245 (default geometry)"},
    )
    return plant_model("cdr", kin, jac, backbone, block, names, descriptions, actuators, home,
                       params)
