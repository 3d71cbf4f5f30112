"""Reference trajectories r_d(t) for the task space: fixed point, circle, Lissajous curve.

The paper's tasks (Section IV-A): the CDR tracks a Lissajous path, the CTR a circular path,
and a point-to-point task drives the CTR to a fixed point. The paper gives no path sizes, so
the defaults below are placeholders that a scenario overrides through the parameters.

Each path is written once as a CasADi expression of the path time ``tau``; the rate and the
acceleration are its CasADi derivatives. The path starts at ``t = t_start`` (the path's
``tau = 0``); before that the block holds the start point with zero rate and acceleration, so
that the task begins when the controller's probing phase has ended.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from .base import Block, Variable, vector_variables

__all__ = ["PATH_FIXED", "PATH_CIRCLE", "PATH_LISSAJOUS", "ReferenceParams", "build_reference",
           "path_position"]

PATH_FIXED = 0
PATH_CIRCLE = 1
PATH_LISSAJOUS = 2
_PATH_NAMES = {PATH_FIXED: "fixed point", PATH_CIRCLE: "circle", PATH_LISSAJOUS: "Lissajous"}


@dataclass(frozen=True)
class ReferenceParams:
    """Start values of the reference block's (tunable) parameters.

    Parameters
    ----------
    path : int
        0 fixed point, 1 circle, 2 Lissajous curve.
    center : tuple of 3 float
        Fixed point, circle centre or Lissajous centre, m.
    t_start : float
        Time at which the path starts (path time 0), s; before it the start point is held.
    circle_radius : float
        Circle radius, m.
    circle_omega : float
        Angular rate along the circle, rad/s.
    circle_tilt : float
        Rotation of the circle's plane about the x axis (0: the xy plane), rad.
    circle_phase : float
        Angle on the circle at the start, rad (0: ``center + radius * e_x``).
    lissajous_amplitude, lissajous_omega, lissajous_phase : tuple of 3 float
        Per axis ``i``: ``r_i = c_i + a_i sin(omega_i tau + psi_i)``; m, rad/s, rad.
    default_step, default_stop : float
        The FMU's default communication step and stop time, s.
    """

    path: int = PATH_LISSAJOUS
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    t_start: float = 0.0
    circle_radius: float = 0.02
    circle_omega: float = 2 * math.pi / 10.0
    circle_tilt: float = 0.0
    circle_phase: float = 0.0
    lissajous_amplitude: tuple[float, float, float] = (0.02, 0.02, 0.0)
    lissajous_omega: tuple[float, float, float] = (2 * math.pi / 10.0, 4 * math.pi / 10.0, 0.0)
    lissajous_phase: tuple[float, float, float] = (math.pi / 2, 0.0, 0.0)
    default_step: float = 1e-3
    default_stop: float = 10.0

    def __post_init__(self) -> None:
        if self.path not in _PATH_NAMES:
            raise ValueError(f"path = {self.path!r}; expected one of {_PATH_NAMES}")
        for name in ("center", "lissajous_amplitude", "lissajous_omega", "lissajous_phase"):
            value = getattr(self, name)
            if len(value) != 3 or not all(math.isfinite(float(v)) for v in value):
                raise ValueError(f"{name} = {value!r}; expected 3 finite numbers")
        if not (self.circle_radius >= 0 and math.isfinite(self.circle_radius)):
            raise ValueError(
                f"circle_radius = {self.circle_radius}; expected a finite value >= 0 m"
            )
        if any(a < 0 for a in self.lissajous_amplitude):
            raise ValueError(f"lissajous_amplitude = {self.lissajous_amplitude}; expected >= 0 m")
        for name in ("t_start", "circle_omega", "circle_tilt", "circle_phase"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} = {getattr(self, name)}; expected a finite number")
        if not (self.default_step > 0 and self.default_stop > 0):
            raise ValueError("default_step and default_stop must be > 0 s")


def _parameters(d: ReferenceParams) -> tuple[Variable, ...]:
    return (
        Variable("path", "1", "path type: 0 fixed point, 1 circle, 2 Lissajous", float(d.path),
                 min=0.0, max=2.0),
        *vector_variables("center", 3, "m", "fixed point / circle centre / Lissajous centre",
                          d.center),
        Variable("t_start", "s", "start of the path (path time 0); the start point is held "
                 "before it", d.t_start),
        Variable("circle_radius", "m", "circle radius", d.circle_radius, min=0.0),
        Variable("circle_omega", "rad/s", "angular rate along the circle", d.circle_omega),
        Variable("circle_tilt", "rad", "rotation of the circle plane about the x axis",
                 d.circle_tilt),
        Variable("circle_phase", "rad", "circle angle at the start of the path", d.circle_phase),
        *_with_min(vector_variables("lissajous_amplitude", 3, "m", "Lissajous amplitude",
                                    d.lissajous_amplitude), 0.0),
        *vector_variables("lissajous_omega", 3, "rad/s", "Lissajous angular frequency",
                          d.lissajous_omega),
        *vector_variables("lissajous_phase", 3, "rad", "Lissajous phase", d.lissajous_phase),
    )


def _with_min(variables: tuple[Variable, ...], lo: float) -> tuple[Variable, ...]:
    return tuple(Variable(v.name, v.unit, v.description, v.start, min=lo) for v in variables)


def _layout(variables: tuple[Variable, ...]) -> dict[str, int | slice]:
    """Base name -> index (scalar) or slice (vector) in the parameter vector."""
    at: dict[str, list[int]] = {}
    for i, v in enumerate(variables):
        at.setdefault(v.name.split("[")[0], []).append(i)
    return {k: (ix[0] if len(ix) == 1 and "[" not in variables[ix[0]].name
                else slice(ix[0], ix[-1] + 1)) for k, ix in at.items()}


_AT = _layout(_parameters(ReferenceParams()))


def path_position(tau, p):
    """Position on the path at path time ``tau`` (s) for the parameter vector ``p`` (m).

    Works for any CasADi type (SX, MX, DM). ``p`` is ordered as the block's parameters.

    Notes
    -----
    Circle: ``r = c + R (cos(theta) e1 + sin(theta) e2)``, ``theta = omega tau + phase``,
    ``e1 = (1, 0, 0)``, ``e2 = (0, cos(tilt), sin(tilt))``.
    Lissajous: ``r_i = c_i + a_i sin(omega_i tau + psi_i)``.
    """
    path, c = p[_AT["path"]], p[_AT["center"]]
    radius, omega = p[_AT["circle_radius"]], p[_AT["circle_omega"]]
    tilt, phase = p[_AT["circle_tilt"]], p[_AT["circle_phase"]]
    amp, om = p[_AT["lissajous_amplitude"]], p[_AT["lissajous_omega"]]
    psi = p[_AT["lissajous_phase"]]
    theta = omega * tau + phase
    e1 = ca.vertcat(1, 0, 0)
    e2 = ca.vertcat(0, ca.cos(tilt), ca.sin(tilt))
    circle = c + radius * (ca.cos(theta) * e1 + ca.sin(theta) * e2)
    lissajous = c + amp * ca.sin(om * tau + psi)
    return ca.if_else(path == PATH_CIRCLE, circle, ca.if_else(path == PATH_LISSAJOUS, lissajous, c))


def build_reference(params: ReferenceParams | None = None) -> Block:
    """The reference block ``reference``: outputs ``r_d``, ``r_d_dot``, ``r_d_ddot``.

    Parameters
    ----------
    params : ReferenceParams, optional
        Start values of the parameters (all tunable in the FMU).

    Returns
    -------
    Block
        No inputs, no state; ``status`` reports a ``path`` that is not 0, 1 or 2.
    """
    d = params or ReferenceParams()
    parameters = _parameters(d)
    t, h = ca.SX.sym("t"), ca.SX.sym("h")
    x, u = ca.SX.sym("x", 0), ca.SX.sym("u", 0)
    p = ca.SX.sym("p", len(parameters))
    tau = ca.SX.sym("tau")
    r = path_position(tau, p)
    r_dot = ca.jacobian(r, tau)
    r_ddot = ca.jacobian(r_dot, tau)
    t_start = p[_AT["t_start"]]
    moving = t >= t_start
    tau_t = ca.fmax(t - t_start, 0)
    hold = ca.if_else(moving, 1, 0)
    y = ca.substitute(ca.vertcat(r, hold * r_dot, hold * r_ddot), tau, tau_t)
    kind = p[_AT["path"]]
    valid = ca.logic_or(kind == PATH_FIXED,
                        ca.logic_or(kind == PATH_CIRCLE, kind == PATH_LISSAJOUS))
    return Block(
        name="reference",
        description="Reference path r_d(t) (fixed point, circle or Lissajous curve) with its "
        "rate and acceleration; the start point is held before t_start",
        inputs=(),
        outputs=(
            *vector_variables("r_d", 3, "m", "reference position r_d"),
            *vector_variables("r_d_dot", 3, "m/s", "reference velocity dr_d/dt"),
            *vector_variables("r_d_ddot", 3, "m/s2", "reference acceleration d2r_d/dt2"),
        ),
        parameters=parameters,
        state_names=(),
        init=ca.Function("init", [p], [ca.SX(0, 1)]),
        output=ca.Function("output", [t, x, u, p], [y]),
        update=ca.Function("update", [t, h, x, u, p], [ca.SX(0, 1)]),
        status=ca.Function("status", [t, x, u, p], [ca.if_else(valid, 0, 1)]),
        status_messages=("path must be 0 (fixed point), 1 (circle) or 2 (Lissajous)",),
        default_step=d.default_step,
        default_stop=d.default_stop,
        metadata={"params": d},
    )
