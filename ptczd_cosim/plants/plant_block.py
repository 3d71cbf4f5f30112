"""Actuators plus kinematics as one co-simulation :class:`~ptczd_cosim.blocks.base.Block`.

:func:`assemble_plant_block` takes any kinematics ``phi -> r_a`` (a ``casadi.Function``) and a
set of :class:`~ptczd_cosim.plants.actuators.Actuator` channels and returns the plant block
used by the CDR, the CTR, the Cosserat CDR and any other robot model:

* state: the actuator states (see :func:`~ptczd_cosim.plants.actuators.actuator_state_names`),
  then ``hold_phi0``;
* input: ``phi_cmd[1..n]``, the actuator commands (zero-order hold over a step);
* parameters: ``phi0[1..n]``, the initial actuator positions (motors at rest there);
* the drives hold ``phi0`` over the first communication step after initialisation and follow
  ``phi_cmd`` from the second on (state ``hold_phi0``, 1 until the first step). What an input
  holds before the first exchange is the importer's choice, not the connected output's:
  ``fmpy.ssp.simulation.simulate_ssp`` sets every connected input to 0 for the first step
  (a 1 ms pull of every tendon to 0 that upsets the J_A(0) probe), while libcosim and this
  package's master set it to the controller's command at ``t0``, which is ``phi0``. With the
  hold the plant's motion is the same under every convention;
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
The same right-hand side (:func:`~ptczd_cosim.plants.actuators.actuator_dynamics`) is the
block's ``derivative``, its continuous-time form, which the FMUs export as Model Exchange: the
Co-Simulation step is the RK4 discretisation of the Model Exchange ODE.

A robot whose tip is not a closed-form function of ``phi`` but the solution of equations (a
quasi-static rod under loads) describes that solution by a :class:`SolvedKinematics`: its
extra ports and state, how the update solves it after the actuator step and how the outputs are
read from the state. The block keeps the ports, actuator state, integration and record of every
other plant. With :attr:`SolvedKinematics.continuous` (how the outputs are solved at the
present actuator state and inputs), the block's continuous-time form has the actuator states
as its continuous states (the leading entries of its state) and the same right-hand side; the
rest of the state keeps the last solution as the next solve's warm start.

A robot whose shape is dynamic (the pneumatic robot's segments bend with inertia and damping)
describes its configuration ``q`` by :class:`ShapeDynamics`: ``q`` lags its quasi-static
equilibrium ``q_eq(phi)`` as a damped second-order system and the tip is a function of ``q``;
``q`` and ``q_dot`` join the state and are integrated with the actuators in the same RK4 step.
The actuator channels of a plant are of one :class:`~ptczd_cosim.plants.actuators.ActuatorFamily`
(motors, pressure loops), whose state layout and rates the block takes from the channels.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass

import casadi as ca
import numpy as np

from ..blocks.base import Block, Variable, matrix_variables, vector_variables
from .actuators import Actuator, actuator_family, loop_performance
from .model import CONSTRAINT_TOL

__all__ = [
    "DEFAULT_SUBSTEPS",
    "RK4_STABILITY_RADIUS",
    "SolvedKinematics",
    "ShapeDynamics",
    "assemble_plant_block",
    "rk4_step",
    "plant_outputs",
    "plant_output_vector",
    "plant_output_variables",
]

#: Internal RK4 steps per communication step: 0.1 ms at the 1 ms step of the paper's
#: simulations, i.e. ``h_sub * |lambda_max| ~ 0.5`` for the fastest actuator mode (the drive's
#: current loop, 1 / 0.2 ms), well inside RK4's stability region and accurate there.
DEFAULT_SUBSTEPS = 10

#: ``|h lambda|`` below which classical RK4 is stable for every eigenvalue direction of the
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
    family = actuator_family(actuators)
    phi = x[:n]
    phi_dot = family.rate(actuators, x)
    phi_ddot = family.acceleration(actuators, x)
    r_a = kinematics(phi)
    jac = ca.jacobian(r_a, phi)
    r_a_dot = ca.mtimes(jac, phi_dot)
    r_a_ddot = ca.mtimes(jac, phi_ddot) + ca.jtimes(r_a_dot, phi, phi_dot)
    return r_a, r_a_dot, r_a_ddot, phi, jac


def plant_output_vector(r_a, r_a_dot, r_a_ddot, phi, jac, phi_dot, phi_ddot, *extra):
    """The output vector of a plant block, in the order of its output ports.

    ``r_a`` (3, m), ``r_a_dot`` (3, m/s), ``r_a_ddot`` (3, m/s2), ``phi`` (n), the Jacobian
    ``jac`` (3 x n, stored row-major as ``J[i,j]``), ``phi_dot`` (n), ``phi_ddot`` (n), then the
    ``extra`` outputs of a :class:`SolvedKinematics`.
    """
    n = phi.numel()
    return ca.vertcat(r_a, r_a_dot, r_a_ddot, phi, ca.reshape(jac.T, 3 * n, 1), phi_dot,
                      phi_ddot, *extra)


def plant_output_variables(actuators: Sequence[Actuator],
                           phi_home: Sequence[float]) -> tuple[Variable, ...]:
    """The output ports of a plant block, in the order of :func:`plant_output_vector`.

    ``r_a`` (m), ``r_a_dot`` (m/s), ``r_a_ddot`` (m/s2), ``phi``, ``J`` (row-major),
    ``phi_dot`` and ``phi_ddot`` (actuator units), with ``phi_home`` as the start of ``phi``.
    """
    n = len(actuators)
    units = [a.unit for a in actuators]
    jac_unit = units[0] if len(set(units)) == 1 else ""
    return (
        *vector_variables("r_a", 3, "m", "tip position r_a (eq. 10)"),
        *vector_variables("r_a_dot", 3, "m/s", "tip velocity J phi_dot (eq. 11)"),
        *vector_variables("r_a_ddot", 3, "m/s2", "tip acceleration, exact from the state"),
        *(Variable(f"phi[{i + 1}]", units[i], f"actual position of {a.name}", phi_home[i])
          for i, a in enumerate(actuators)),
        *matrix_variables(
            "J", 3, n, "1" if jac_unit == "m" else (f"m/{jac_unit}" if jac_unit else ""),
            "exact Jacobian d r_a / d phi (eq. 11)",
        ),
        *(Variable(f"phi_dot[{i + 1}]", f"{units[i]}/s", f"actual rate of {a.name}", 0.0)
          for i, a in enumerate(actuators)),
        *(Variable(f"phi_ddot[{i + 1}]", f"{units[i]}/s2", f"actual acceleration of {a.name}",
                   0.0) for i, a in enumerate(actuators)),
    )


@dataclass(frozen=True)
class SolvedKinematics:
    """Kinematics solved in the update and carried in the state, for :func:`assemble_plant_block`.

    The block's state is the actuator state (``5 n``) followed by :attr:`state_names` (and the
    block's own last entry, ``hold_phi0``, which the callables do not see); its
    inputs, parameters and outputs are those of every plant block followed by :attr:`inputs`,
    :attr:`parameters` and :attr:`outputs`. The callables take CasADi MX expressions of the
    block's whole state ``x``, input ``u`` and parameter vector ``p``.

    Parameters
    ----------
    inputs, parameters, outputs : tuple of Variable
        The ports after the plant's own (``phi_cmd``; ``phi0``; ``r_a`` .. ``phi_ddot``).
    state_names : tuple of str
        The state after the actuator state.
    init : callable
        ``(xa0, p) -> parts``: the state after the actuator state ``xa0`` at rest at ``phi0``,
        as a sequence of column vectors.
    update : callable
        ``(x, u, p, xa_next) -> parts``: the state after the new actuator state ``xa_next``
        (the RK4 step of the actuators over the communication step).
    output : callable
        ``x -> y``: every output (see :func:`plant_output_vector`) read from the state.
    status : callable
        ``x -> code``: 0, or ``k`` for the ``k``-th of :attr:`status_messages`.
    status_messages : tuple of str
        One message per non-zero status code.
    metadata : Mapping
        Facts for the record, added after the block's own.
    continuous : callable or None
        ``(x, u, p) -> (y, parts)``: the outputs of the continuous-time form (Model Exchange),
        solved at the actuator state ``x[:5 n]`` and the present inputs, and the state after the
        actuator state as :attr:`update` lays it out (the solution kept as the next warm start).
        The actuator states are then the block's continuous states; None: Co-Simulation only.
    """

    inputs: tuple
    parameters: tuple
    outputs: tuple
    state_names: tuple[str, ...]
    init: Callable
    update: Callable
    output: Callable
    status: Callable
    status_messages: tuple[str, ...]
    metadata: Mapping[str, object]
    continuous: Callable | None = None


@dataclass(frozen=True)
class ShapeDynamics:
    r"""A configuration ``q`` that lags its quasi-static equilibrium, for
    :func:`assemble_plant_block`.

    .. math::

        \ddot q_k = \omega_k^2 (q_{eq,k}(\phi) - q_k) - 2 \zeta_k \omega_k \dot q_k,
        \qquad r_a = S(q),

    one damped mode per coordinate; at rest ``q = q_eq(phi)``, so ``r_a = S(q_eq(phi))`` is the
    quasi-static kinematics the block's ``kinematics`` argument must equal. The outputs
    ``r_a_dot = (dS/dq) q_dot`` and ``r_a_ddot`` are exact functions of the state; ``J`` is the
    quasi-static Jacobian ``d S(q_eq(phi)) / d phi`` at the actual actuator positions (eq. 11).

    Parameters
    ----------
    equilibrium : casadi.Function
        ``phi (n) -> q_eq (n_q)``, the quasi-static mechanics.
    shape : casadi.Function
        ``q (n_q) -> r_a (3)``, m.
    natural_frequency : tuple of float
        ``omega_k`` of every coordinate, rad/s.
    damping_ratio : tuple of float
        ``zeta_k`` of every coordinate (> 0).
    names : tuple of str
        Names of the coordinates (state names ``q_<name>``, ``q_dot_<name>``: structured
        names, as FMI requires of the exported state variables).
    """

    equilibrium: ca.Function
    shape: ca.Function
    natural_frequency: tuple[float, ...]
    damping_ratio: tuple[float, ...]
    names: tuple[str, ...]

    def __post_init__(self) -> None:
        n_q = self.equilibrium.numel_out(0)
        if self.shape.numel_in(0) != n_q or self.shape.numel_out(0) != 3:
            raise ValueError(f"shape must map q ({n_q}) -> r_a (3)")
        for label, values in (("natural_frequency", self.natural_frequency),
                              ("damping_ratio", self.damping_ratio), ("names", self.names)):
            if len(values) != n_q:
                raise ValueError(f"{label} has {len(values)} entries; expected {n_q}")
        for v in (*self.natural_frequency, *self.damping_ratio):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"natural frequencies and damping ratios must be > 0; got {v!r}")

    @property
    def n_q(self) -> int:
        return self.equilibrium.numel_out(0)

    def state_names(self) -> tuple[str, ...]:
        return (*(f"q_{c}" for c in self.names), *(f"q_dot_{c}" for c in self.names))

    def acceleration(self, phi, q, q_dot):
        """``q_ddot`` of the docstring's equation."""
        w = ca.DM(list(self.natural_frequency))
        z = ca.DM(list(self.damping_ratio))
        return w * w * (self.equilibrium(phi) - q) - 2.0 * z * w * q_dot


def _shape_outputs(shape: ShapeDynamics, kinematics: ca.Function, actuators, x, nx: int):
    """The plant outputs of a block with :class:`ShapeDynamics` from its state ``x``."""
    n = len(actuators)
    family = actuator_family(actuators)
    phi = x[:n]
    q, q_dot = x[nx:nx + shape.n_q], x[nx + shape.n_q:nx + 2 * shape.n_q]
    q_ddot = shape.acceleration(phi, q, q_dot)
    r_a = shape.shape(q)
    j_q = ca.jacobian(r_a, q)
    r_a_dot = ca.mtimes(j_q, q_dot)
    r_a_ddot = ca.mtimes(j_q, q_ddot) + ca.jtimes(r_a_dot, q, q_dot)
    jac = ca.jacobian(kinematics(phi), phi)
    return plant_output_vector(r_a, r_a_dot, r_a_ddot, phi, jac, family.rate(actuators, x),
                               family.acceleration(actuators, x))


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
    solved: SolvedKinematics | None = None,
    shape: ShapeDynamics | None = None,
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
    solved : SolvedKinematics or None
        None: the outputs are functions of the actuator state through ``kinematics``. Else the
        kinematics solved in the update (``kinematics`` then only describes the unloaded robot
        and is checked for its shape; no ``constraint``).
    shape : ShapeDynamics or None
        None: the tip follows the actuators quasi-statically. Else the configuration's
        dynamics (``kinematics`` must then be ``phi -> shape(equilibrium(phi))``); not with
        ``solved``.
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

    if solved is not None and constraint is not None:
        raise ValueError(f"{name}: a constraint status with solved kinematics is not supported")
    if solved is not None and shape is not None:
        raise ValueError(f"{name}: solved kinematics and shape dynamics are exclusive")

    family = actuator_family(actuators)
    sym = ca.MX if solved is not None else _symbols(kinematics, n)
    nx = family.n_states * n
    n_extra = (0, 0, 0) if solved is None else (
        len(solved.state_names), len(solved.inputs), len(solved.parameters))
    if shape is not None:
        n_extra = (2 * shape.n_q, 0, 0)
    t, h = sym.sym("t"), sym.sym("h")
    x_all = sym.sym("x", nx + n_extra[0] + 1)
    u = sym.sym("u", n + n_extra[1])
    p = sym.sym("p", n + n_extra[2])
    # the state without the last entry, hold_phi0 (module docstring): the command of this step
    x = x_all[:-1]
    cmd = ca.if_else(x_all[-1] == 1, p[:n], u[:n])

    xs, us = sym.sym("x", nx), sym.sym("u", n)
    rhs = ca.Function(f"{name}_rhs", [xs, us], [family.dynamics(actuators, xs, us)])
    if shape is not None:
        xw = sym.sym("x", nx + 2 * shape.n_q)
        q_dot = xw[nx + shape.n_q:]
        full = ca.Function(f"{name}_rhs_shape", [xw, us], [ca.vertcat(
            family.dynamics(actuators, xw[:nx], us), q_dot,
            shape.acceleration(xw[:n], xw[nx:nx + shape.n_q], q_dot))])
        y = _shape_outputs(shape, kinematics, actuators, x, nx)
        q0 = shape.equilibrium(p)
        x0 = ca.vertcat(family.initial_state(p), q0, type(q0).zeros(shape.n_q))
        x_next = rk4_step(full, x, cmd, h, n_substeps)
    elif solved is None:
        r_a, r_a_dot, r_a_ddot, phi, jac = plant_outputs(kinematics, actuators, x)
        # the actuators' measured rate and acceleration (encoder signals), for controllers whose
        # estimator takes the actuators' actual motion rather than their own commands
        y = plant_output_vector(r_a, r_a_dot, r_a_ddot, phi, jac, family.rate(actuators, x),
                                family.acceleration(actuators, x))
        x0 = family.initial_state(p)
        x_next = rk4_step(rhs, x, cmd, h, n_substeps)
    else:
        xa0 = family.initial_state(p[:n])
        x0 = ca.vertcat(xa0, *solved.init(xa0, p))
        xa_next = rk4_step(rhs, x[:nx], cmd, h, n_substeps)
        x_next = ca.vertcat(xa_next, *solved.update(x, u, p, xa_next))
        y = solved.output(x)
    x0, x_next = ca.vertcat(x0, 1), ca.vertcat(x_next, 0)

    init = ca.Function(f"{name}_init", [p], [x0], ["p"], ["x0"])
    output = ca.Function(f"{name}_output", [t, x_all, u, p], [y], ["t", "x", "u", "p"], ["y"])
    update = ca.Function(
        f"{name}_update", [t, h, x_all, u, p], [x_next], ["t", "h", "x", "u", "p"],
        ["x_next"],
    )
    # the continuous-time form that the update integrates (Model Exchange): every state of a
    # plant with closed-form kinematics is an actuator state or a shape state (the same
    # right-hand side the RK4 step integrates), and hold_phi0 is constant (a Model Exchange
    # importer integrates from phi_cmd; the hold belongs to the first communication step). A
    # solved rod adds algebraic states that have no time derivative: its continuous states are
    # the actuator states alone (the leading entries of the state), the rod is solved in the
    # output evaluation at the present actuator state and inputs (SolvedKinematics.continuous)
    # and the rest of the state keeps that solution as the next warm start
    derivative = continuous_output = None
    if solved is None:
        dx = rhs(x, u) if shape is None else full(x, u)
        derivative = ca.Function(f"{name}_derivative", [t, x_all, u, p],
                                 [ca.vertcat(dx, 0)], ["t", "x", "u", "p"], ["dx_dt"])
    elif solved.continuous is not None:
        derivative = ca.Function(f"{name}_derivative", [t, x_all, u, p], [rhs(x[:nx], u[:n])],
                                 ["t", "x", "u", "p"], ["dx_dt"])
        y_c, parts_c = solved.continuous(x, u, p)
        continuous_output = ca.Function(
            f"{name}_continuous_output", [t, x_all, u, p],
            [y_c, ca.vertcat(x[:nx], *parts_c, x_all[-1])], ["t", "x", "u", "p"],
            ["y", "x_kept"])
    status = None
    if constraint is not None:
        status = ca.Function(
            f"{name}_status", [t, x_all, u, p],
            [_status_code(constraint(x[:n]), CONSTRAINT_TOL)], ["t", "x", "u", "p"], ["code"],
        )
    elif solved is not None:
        status = ca.Function(f"{name}_status", [t, x_all, u, p], [solved.status(x)],
                             ["t", "x", "u", "p"], ["code"])
        messages = tuple(solved.status_messages)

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
    outputs = plant_output_variables(actuators, phi_home)
    state_names = family.state_names(n)
    if shape is not None:
        state_names = (*state_names, *shape.state_names())
    if solved is not None:
        inputs = (*inputs, *solved.inputs)
        parameters = (*parameters, *solved.parameters)
        outputs = (*outputs, *solved.outputs)
        state_names = (*state_names, *solved.state_names)
    state_names = (*state_names, "hold_phi0")

    # fastest mode of the linearised actuator dynamics at rest mid-range (inside every limit)
    # -> largest stable step
    phi_mid = [(a.lower + a.upper) / 2 for a in actuators]
    a_mat = np.asarray(ca.Function("a", [xs, us], [ca.jacobian(rhs(xs, us), xs)])(
        family.initial_state(phi_mid), phi_mid), dtype=float)
    lam_max = float(np.max(np.abs(np.linalg.eigvals(a_mat))))
    meta = dict(metadata or {})
    meta.update(
        n_substeps=int(n_substeps),
        internal_step_at_default=1e-3 / int(n_substeps),
        fastest_actuator_mode=lam_max,
        max_stable_step=RK4_STABILITY_RADIUS * int(n_substeps) / lam_max,
        actuators=tuple(family.record(a) for a in actuators),
        loop_performance={a.name: asdict(loop_performance(a)) for a in _distinct(actuators)},
        feedthrough="none: every output is a function of the state",
    )
    if solved is not None:
        meta.update(solved.metadata)
    if shape is not None:
        meta.update(shape_natural_frequency=tuple(shape.natural_frequency),
                    shape_damping_ratio=tuple(shape.damping_ratio))
    return Block(
        name=name,
        description=description,
        inputs=inputs,
        outputs=outputs,
        parameters=parameters,
        state_names=state_names,
        init=init,
        output=output,
        update=update,
        status=status,
        status_messages=messages,
        default_step=1e-3,
        default_stop=10.0,
        metadata=meta,
        derivative=derivative,
        continuous_output=continuous_output,
    )


def _distinct(actuators: Sequence[Actuator]) -> tuple[Actuator, ...]:
    """One actuator per distinct loop (the family's key: motor, transmission, gains, ...)."""
    seen, out = set(), []
    for a in actuators:
        key = a.family.key(a)
        if key not in seen:
            seen.add(key)
            out.append(a)
    return tuple(out)
