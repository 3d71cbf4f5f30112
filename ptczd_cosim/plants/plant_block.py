"""Actuators plus kinematics as one co-simulation :class:`~ptczd_cosim.blocks.base.Block`.

:func:`assemble_plant_block` takes any kinematics ``phi -> r_a`` (a ``casadi.Function``) and a
set of :class:`~ptczd_cosim.plants.actuators.Actuator` channels and returns the plant block
used by the CDR, the CTR and any other robot model:

* state: the actuator states (see :func:`~ptczd_cosim.plants.actuators.actuator_state_names`);
* input: ``phi_cmd[1..n]``, the actuator commands (zero-order hold over a step);
* parameters: ``phi0[1..n]``, the initial actuator positions (motors at rest there);
* outputs, all functions of the state alone (no direct feedthrough; the motor torque is a
  state, see :mod:`~ptczd_cosim.plants.actuators`):

  - ``r_a = F(phi)`` (eq. 10 of Tan, Yu and Huang), m;
  - ``r_a_dot = J(phi) phi_dot`` (eq. 11), m/s;
  - ``r_a_ddot = J(phi) phi_ddot + (d/d phi [J(phi) phi_dot]) phi_dot``, the exact time
    derivative of eq. (11), with ``phi_ddot`` from the motor model and the second term by
    CasADi's forward AD (``jtimes``), m/s2;
  - ``phi`` (actual actuator positions) and ``J[i,j]`` (row-major);
  - ``phi_dot``, ``phi_ddot``: the actuators' actual rate and acceleration (what encoders and
    their differentiation give), from the motor model.

The update integrates the actuator ODE with the classical fourth-order Runge-Kutta method over
the communication step ``h`` in ``n_substeps`` equal internal steps of ``h / n_substeps``; the
loop is unrolled into the CasADi graph, so one plant step is one code-generatable function.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict

import casadi as ca
import numpy as np

from ..blocks.base import Block, Variable, matrix_variables, vector_variables
from ._types import CONSTRAINT_TOL
from .actuators import (
    Actuator,
    actuator_acceleration,
    actuator_dynamics,
    actuator_initial_state,
    actuator_state_names,
    loop_performance,
)

__all__ = [
    "DEFAULT_SUBSTEPS",
    "RK4_STABILITY_RADIUS",
    "assemble_plant_block",
    "rk4_step",
    "plant_outputs",
]

#: Internal RK4 steps per communication step: 0.1 ms at the 1 ms step of the paper's
#: simulations, i.e. h_sub * |lambda_max| ~ 0.5 for the fastest actuator mode (the drive's
#: current loop, 1 / 0.2 ms), well inside RK4's stability region and accurate there.
DEFAULT_SUBSTEPS = 10

#: |h lambda| below which classical RK4 is stable for every eigenvalue direction of the
#: actuator dynamics (the stability region reaches 2.785 on the negative real axis and 2.83 on
#: the imaginary axis; 2.5 is inside it for all arguments in the left half-plane used here).
RK4_STABILITY_RADIUS = 2.5


def rk4_step(f: ca.Function, x, u, h, n_substeps: int):
    """``n_substeps`` classical RK4 steps of ``dx/dt = f(x, u)`` over ``h`` (u held)."""
    if int(n_substeps) != n_substeps or n_substeps < 1:
        raise ValueError(f"n_substeps = {n_substeps!r}; expected an integer >= 1")
    dt = h / int(n_substeps)
    for _ in range(int(n_substeps)):
        k1 = f(x, u)
        k2 = f(x + dt / 2 * k1, u)
        k3 = f(x + dt / 2 * k2, u)
        k4 = f(x + dt * k3, u)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def plant_outputs(kinematics: ca.Function, actuators: Sequence[Actuator], x):
    """``(r_a, r_a_dot, r_a_ddot, phi, J)`` from the actuator state ``x`` (CasADi SX or MX)."""
    n = len(actuators)
    phi = x[:n]
    phi_dot = x[n:2 * n]
    phi_ddot = actuator_acceleration(actuators, x)
    r_a = kinematics(phi)
    jac = ca.jacobian(r_a, phi)
    r_a_dot = ca.mtimes(jac, phi_dot)
    r_a_ddot = ca.mtimes(jac, phi_ddot) + ca.jtimes(r_a_dot, phi, phi_dot)
    return r_a, r_a_dot, r_a_ddot, phi, jac


def _symbols(kinematics: ca.Function, n: int):
    """SX when the kinematics can be evaluated on SX (faster, flat C), else MX."""
    try:
        kinematics(ca.SX.sym("probe", n))
    except (RuntimeError, NotImplementedError):
        return ca.MX
    return ca.SX


def _status_code(g, tol: float):
    """0 when every ``g_k >= -tol``, else ``k + 1`` for the first violated ``g_k``."""
    code = 0
    for k in reversed(range(g.numel())):
        code = ca.if_else(g[k] < -tol, k + 1, code)
    return code


def assemble_plant_block(
    name: str,
    description: str,
    kinematics: ca.Function,
    actuators: Sequence[Actuator],
    phi_home: Sequence[float],
    n_substeps: int = DEFAULT_SUBSTEPS,
    constraint: ca.Function | None = None,
    constraint_messages: Sequence[str] = (),
    metadata: Mapping[str, object] | None = None,
) -> Block:
    """The plant block of a robot with kinematics ``phi -> r_a`` driven by ``actuators``.

    Parameters
    ----------
    name : str
        Block name (C identifier), e.g. ``"cdr_plant"``.
    description : str
        One line for the FMU.
    kinematics : casadi.Function
        ``phi (n) -> r_a (3)``, m. Must be differentiable twice by CasADi (for ``r_a_ddot``)
        and, for FMU export, code-generatable.
    actuators : sequence of Actuator
        One channel per element of ``phi``, in order.
    phi_home : sequence of float
        Start values of the ``phi0[i]`` parameters (initial actuator positions), actuator units.
    n_substeps : int
        RK4 steps per communication step (internal step ``h / n_substeps``).
    constraint : casadi.Function or None
        ``phi -> g``; the block's ``status`` reports the first ``g_k < -CONSTRAINT_TOL`` at the
        actual actuator positions.
    constraint_messages : sequence of str
        Message for each ``g_k``.
    metadata : Mapping or None
        Extra facts for the record (parameter sources); the block adds the actuator data, loop
        performance, ``n_substeps`` and the largest stable communication step.
    """
    actuators = tuple(actuators)
    n = len(actuators)
    if kinematics.n_in() != 1 or kinematics.numel_in(0) != n or kinematics.numel_out(0) != 3:
        raise ValueError(
            f"{name}: kinematics must map phi ({n}) -> r_a (3); it has inputs "
            f"{[kinematics.numel_in(i) for i in range(kinematics.n_in())]} and first output "
            f"{kinematics.numel_out(0)}"
        )
    phi_home = tuple(float(v) for v in phi_home)
    if len(phi_home) != n:
        raise ValueError(f"{name}: phi_home has {len(phi_home)} entries; expected {n}")
    if int(n_substeps) != n_substeps or n_substeps < 1:
        raise ValueError(f"{name}: n_substeps = {n_substeps!r}; expected an integer >= 1")
    messages = tuple(constraint_messages)
    if constraint is not None and constraint.numel_out(0) != len(messages):
        raise ValueError(
            f"{name}: {constraint.numel_out(0)} constraints but {len(messages)} messages"
        )
    for a, v in zip(actuators, phi_home, strict=True):
        if not a.lower <= v <= a.upper:
            raise ValueError(
                f"{name}: phi_home for {a.name} = {v} {a.unit}; expected within "
                f"[{a.lower}, {a.upper}] {a.unit}"
            )

    sym = _symbols(kinematics, n)
    nx = 5 * n
    t, h = sym.sym("t"), sym.sym("h")
    x = sym.sym("x", nx)
    u = sym.sym("u", n)
    p = sym.sym("p", n)

    xs, us = sym.sym("x", nx), sym.sym("u", n)
    rhs = ca.Function(f"{name}_rhs", [xs, us], [actuator_dynamics(actuators, xs, us)])
    r_a, r_a_dot, r_a_ddot, phi, jac = plant_outputs(kinematics, actuators, x)
    # the actuators' measured rate and acceleration (encoder signals), for controllers whose
    # estimator takes the actuators' actual motion rather than their own commands
    y = ca.vertcat(r_a, r_a_dot, r_a_ddot, phi, ca.reshape(jac.T, 3 * n, 1), x[n:2 * n],
                   actuator_acceleration(actuators, x))

    init = ca.Function(f"{name}_init", [p], [actuator_initial_state(p)], ["p"], ["x0"])
    output = ca.Function(f"{name}_output", [t, x, u, p], [y], ["t", "x", "u", "p"], ["y"])
    update = ca.Function(
        f"{name}_update", [t, h, x, u, p], [rk4_step(rhs, x, u, h, n_substeps)],
        ["t", "h", "x", "u", "p"], ["x_next"],
    )
    status = None
    if constraint is not None:
        status = ca.Function(
            f"{name}_status", [t, x, u, p], [_status_code(constraint(x[:n]), CONSTRAINT_TOL)],
            ["t", "x", "u", "p"], ["code"],
        )

    units = [a.unit for a in actuators]
    inputs = tuple(
        Variable(f"phi_cmd[{i + 1}]", units[i], f"command of {a.name} ({a.description})",
                 phi_home[i])
        for i, a in enumerate(actuators)
    )
    parameters = tuple(
        Variable(f"phi0[{i + 1}]", units[i], f"initial position of {a.name} ({a.description})",
                 phi_home[i], a.lower, a.upper)
        for i, a in enumerate(actuators)
    )
    jac_unit = units[0] if len(set(units)) == 1 else ""
    outputs = (
        *vector_variables("r_a", 3, "m", "tip position r_a (eq. 10)"),
        *vector_variables("r_a_dot", 3, "m/s", "tip velocity J phi_dot (eq. 11)"),
        *vector_variables("r_a_ddot", 3, "m/s2", "tip acceleration, exact from the state"),
        *(Variable(f"phi[{i + 1}]", units[i], f"actual position of {a.name}", phi_home[i])
          for i, a in enumerate(actuators)),
        *matrix_variables(
            "J", 3, n, f"m/{jac_unit}" if jac_unit == "rad" else ("1" if jac_unit == "m" else ""),
            "exact Jacobian d r_a / d phi (eq. 11)",
        ),
        *(Variable(f"phi_dot[{i + 1}]", f"{units[i]}/s", f"actual rate of {a.name}", 0.0)
          for i, a in enumerate(actuators)),
        *(Variable(f"phi_ddot[{i + 1}]", f"{units[i]}/s2", f"actual acceleration of {a.name}",
                   0.0) for i, a in enumerate(actuators)),
    )

    # fastest mode of the linearised actuator dynamics at rest -> largest stable step
    a_mat = np.asarray(ca.Function("a", [xs, us], [ca.jacobian(rhs(xs, us), xs)])(
        np.zeros(nx), np.zeros(n)), dtype=float)
    lam_max = float(np.max(np.abs(np.linalg.eigvals(a_mat))))
    meta = dict(metadata or {})
    meta.update(
        n_substeps=int(n_substeps),
        internal_step_at_default=1e-3 / int(n_substeps),
        fastest_actuator_mode=lam_max,
        max_stable_step=RK4_STABILITY_RADIUS * int(n_substeps) / lam_max,
        actuators=tuple(
            {"name": a.name, "unit": a.unit, "motor": asdict(a.motor),
             "transmission": asdict(a.transmission), "gains": asdict(a.gains),
             "spec": asdict(a.spec) if a.spec else None}
            for a in actuators
        ),
        loop_performance={a.name: asdict(loop_performance(a)) for a in _distinct(actuators)},
        feedthrough="none: every output is a function of the state",
    )
    return Block(
        name=name,
        description=description,
        inputs=inputs,
        outputs=outputs,
        parameters=parameters,
        state_names=actuator_state_names(n),
        init=init,
        output=output,
        update=update,
        status=status,
        status_messages=messages,
        default_step=1e-3,
        default_stop=10.0,
        metadata=meta,
    )


def _distinct(actuators: Sequence[Actuator]) -> tuple[Actuator, ...]:
    """One actuator per distinct (motor, transmission, gains) combination."""
    seen, out = set(), []
    for a in actuators:
        key = (a.motor, a.transmission, a.gains)
        if key not in seen:
            seen.add(key)
            out.append(a)
    return tuple(out)
