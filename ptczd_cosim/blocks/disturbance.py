"""The disturbance block: a force pulse, for pushing a robot's body during a run.

The paper's robustness test pushes the CDR with a bottle for 25 s < t < 30 s (Sec. IV-B-4,
Fig. 17). This block outputs the force of such a push as a function of time alone:

.. math::

    f(t) = F \\, w(t), \\qquad
    w(t) = \\begin{cases}
        0 & t \\le t_{on} \\\\
        \\tfrac12 (1 - \\cos(\\pi (t - t_{on}) / t_r)) & t_{on} < t < t_{on} + t_r \\\\
        1 & t_{on} + t_r \\le t \\le t_{off} - t_r \\\\
        \\tfrac12 (1 - \\cos(\\pi (t_{off} - t) / t_r)) & t_{off} - t_r < t < t_{off} \\\\
        0 & t \\ge t_{off}
    \\end{cases}

with raised-cosine ramps of length ``t_r`` (a hand does not push as a step), so the quasi-static
plant it drives sees a continuous load.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from .base import Block, Variable, vector_variables

__all__ = ["DisturbanceParams", "build_disturbance", "pulse_weight"]


@dataclass(frozen=True)
class DisturbanceParams:
    """Start values of the disturbance block's (tunable) parameters.

    Parameters
    ----------
    force : tuple of 3 float
        Force F at full strength, N (base frame).
    t_on, t_off : float
        Start and end of the push, s.
    t_ramp : float
        Length of each raised-cosine ramp, s (> 0, at most half the push).
    """

    force: tuple[float, float, float] = (0.0, 0.0, 0.0)
    t_on: float = 25.0
    t_off: float = 30.0
    t_ramp: float = 0.5

    def __post_init__(self) -> None:
        if len(self.force) != 3 or not all(math.isfinite(float(f)) for f in self.force):
            raise ValueError(f"force = {self.force!r}; expected 3 finite numbers in N")
        for name in ("t_on", "t_off", "t_ramp"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} = {getattr(self, name)!r}; expected a finite time in s")
        if not self.t_off > self.t_on:
            raise ValueError(f"t_off = {self.t_off} s; expected > t_on = {self.t_on} s")
        if not (0 < self.t_ramp <= (self.t_off - self.t_on) / 2):
            raise ValueError(
                f"t_ramp = {self.t_ramp} s; expected 0 < t_ramp <= (t_off - t_on)/2 = "
                f"{(self.t_off - self.t_on) / 2} s"
            )


def pulse_weight(t, t_on, t_off, t_ramp):
    """The weight ``w(t)`` of the module docstring (any CasADi type or float)."""
    up = ca.fmin(ca.fmax((t - t_on) / t_ramp, 0), 1)
    down = ca.fmin(ca.fmax((t_off - t) / t_ramp, 0), 1)
    ramp = ca.fmin(up, down)
    return 0.5 * (1 - ca.cos(math.pi * ramp))


def build_disturbance(params: DisturbanceParams | None = None) -> Block:
    """The disturbance block ``disturbance``: output ``f[1..3]`` (N), a force pulse.

    Parameters
    ----------
    params : DisturbanceParams, optional
        Start values of the parameters (all tunable in the FMU).
    """
    d = params or DisturbanceParams()
    parameters = (
        *vector_variables("force", 3, "N", "force at full strength (base frame)", d.force),
        Variable("t_on", "s", "start of the push", d.t_on),
        Variable("t_off", "s", "end of the push", d.t_off),
        Variable("t_ramp", "s", "length of each raised-cosine ramp", d.t_ramp, min=0.0),
    )
    t, h = ca.SX.sym("t"), ca.SX.sym("h")
    x, u = ca.SX.sym("x", 0), ca.SX.sym("u", 0)
    p = ca.SX.sym("p", len(parameters))
    force, t_on, t_off, t_ramp = p[0:3], p[3], p[4], p[5]
    y = force * pulse_weight(t, t_on, t_off, t_ramp)
    ok = ca.logic_and(t_ramp > 0, t_off - t_on >= 2 * t_ramp)
    return Block(
        name="disturbance",
        description="Force pulse with raised-cosine ramps (a push on the robot's body)",
        inputs=(),
        outputs=vector_variables("f", 3, "N", "disturbance force (base frame)"),
        parameters=parameters,
        state_names=(),
        init=ca.Function("init", [p], [ca.SX(0, 1)]),
        output=ca.Function("output", [t, x, u, p], [y]),
        update=ca.Function("update", [t, h, x, u, p], [ca.SX(0, 1)]),
        status=ca.Function("status", [t, x, u, p], [ca.if_else(ok, 0, 1)]),
        status_messages=("t_ramp must be > 0 and at most (t_off - t_on) / 2",),
        default_step=1e-3,
        default_stop=40.0,
        metadata={"params": d},
    )
