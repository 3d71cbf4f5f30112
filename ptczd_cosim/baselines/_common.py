"""What the comparison controllers share with the PTCZD controller: the block interface, the
J_A(0) probing phase, the sampled-data IK step and the guards (all from
:mod:`ptczd_cosim.controller`), assembled into a :class:`~ptczd_cosim.blocks.base.Block` around a
method's own estimator and IK feedback law.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca

from ..blocks.base import Block
from ..controller import (
    _STATUS_HEAD,
    _STATUS_TAIL,
    SharedParams,
    _actuator_signals,
    _base_state_next,
    _base_state_sizes,
    _base_x0,
    _control_start,
    _ik_step,
    _input_sizes,
    _output_vector,
    _ports,
    _Probing,
    _probing_and_guard_sizes,
    _probing_step,
    _state_names,
    _status_function,
    _unpack,
    probing_duration,
)

__all__ = ["SharedParams", "StepContext", "Method", "assemble"]


@dataclass(frozen=True)
class StepContext:
    """Symbolic data of one control step handed to a method's estimator."""

    t: object  #: time at the start of the step, s
    h: object  #: step length, s
    dt: object  #: sub-step ``h / substeps``, s
    X: dict  #: state entries by name
    U: dict  #: inputs by name
    P: dict  #: parameters by name
    J_A: object  #: the stored estimate (m x n)
    probing: _Probing  #: the probing bookkeeping of this step
    phi_k: object  #: command at the start of the step
    phi_dot_k: object  #: command rate at the start of the step
    phi_ddot_k: object  #: command acceleration at the start of the step
    phi_e: object  #: actuator position the estimator uses (measured or commanded)
    phi_dot_e: object  #: actuator rate the estimator uses
    phi_ddot_e: object  #: actuator acceleration the estimator uses


@dataclass(frozen=True)
class Method:
    """What makes a controller on this interface: its name, parameters, state and laws.

    Attributes
    ----------
    name, description : str
        Block name and description.
    own_sizes : dict
        Sizes of the method's own parameters (in the order of ``own_variables``).
    extra_state : dict
        Sizes of the method's own state entries, appended to the shared ones.
    extra_x0 : callable
        ``extra_x0(P) -> SX`` initial values of ``extra_state``.
    estimator : callable
        ``estimator(ctx) -> (J_ctrl, extra_next)``: the estimate used by the IK step of this
        control step and the next values of ``extra_state``.
    gain : callable
        ``gain(P, e) -> SX``: the IK gain reported as ``nu_c``, fixed on the first control step.
    feedback : callable
        ``feedback(P, nu_c) -> (e -> SX)``: the IK feedback term of
        ``phi_dot = pinv(J_A) (r_d_dot + feedback(e))``.
    checks : callable
        ``checks(P) -> list of SX``: the method's own status conditions (1 means bad).
    messages : tuple of str
        Status messages of ``checks``.
    ik, estimator_ref, nu_c : str
        Descriptions of the command, of J_A and of the ``nu_c`` output.
    metadata : dict
        Extra facts for the block's metadata.
    """

    name: str
    description: str
    own_sizes: dict
    extra_state: dict
    extra_x0: Callable
    estimator: Callable
    gain: Callable
    feedback: Callable
    checks: Callable
    messages: tuple[str, ...]
    ik: str
    estimator_ref: str
    nu_c: str
    metadata: dict


def assemble(method: Method, params: SharedParams, m: int, n: int, substeps: int) -> Block:
    """The :class:`~ptczd_cosim.blocks.base.Block` of ``method`` on the PTCZD controller's interface:
    probing phase, then each step the method's estimator, then the shared IK step with the
    method's feedback law."""
    if (params.m, params.n) != (m, n):
        raise ValueError(f"params are for m={params.m}, n={params.n}; the block is m={m}, n={n}")
    if not (isinstance(substeps, int) and substeps >= 1):
        raise ValueError(f"substeps = {substeps!r}; expected an integer >= 1")
    pvars = params.variables()
    u_sizes = _input_sizes(m, n)
    x_sizes = {**_base_state_sizes(m, n), **method.extra_state}
    p_sizes = {**method.own_sizes, **_probing_and_guard_sizes(n)}
    nx, nu, npar = sum(x_sizes.values()), sum(u_sizes.values()), sum(p_sizes.values())
    if npar != len(pvars):
        raise AssertionError(f"{method.name}: {npar} parameter slots for {len(pvars)} variables")

    t, h = ca.SX.sym("t"), ca.SX.sym("h")
    x, u, par = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", npar)
    X, U, P = _unpack(x, x_sizes), _unpack(u, u_sizes), _unpack(par, p_sizes)
    J_A = ca.reshape(X["J_A"], n, m).T  # row-major storage

    output = ca.Function("output", [t, x, u, par], [_output_vector(X, U, P, J_A, n)],
                         ["t", "x", "u", "p"], ["y"])

    pr = _probing_step(t, X, U, P, J_A, m, n)
    e = U["r_d"] - U["r_a"]
    nu_c, phi_k, phi_dot_k, phi_ddot_k, rdd = _control_start(
        X, U, P, pr, method.gain(P, e), m, n)
    dt = h / substeps
    ctx = StepContext(t, h, dt, X, U, P, J_A, pr, phi_k, phi_dot_k, phi_ddot_k,
                      *_actuator_signals(U, P, X["phi"], phi_dot_k, phi_ddot_k))
    J_ctrl, extra_next = method.estimator(ctx)
    phi, phi_dot_next = _ik_step(U, P, J_ctrl, phi_k, rdd, method.feedback(P, nu_c), h, dt,
                                 substeps)
    x_next = ca.vertcat(
        _base_state_next(pr, X, U, h, phi, phi_dot_next, phi_dot_k, J_ctrl, nu_c, m, n),
        extra_next,
    )
    update = ca.Function("update", [t, h, x, u, par], [x_next], ["t", "h", "x", "u", "p"],
                         ["x_next"])
    init = ca.Function("init", [par], [ca.vertcat(_base_x0(P, m, n), method.extra_x0(P))],
                       ["p"], ["x0"])
    status = _status_function(t, x, u, par, P, n, method.checks(P))
    inputs, outputs = _ports(m, n, method.ik, method.estimator_ref, method.nu_c)
    return Block(
        name=method.name,
        description=method.description,
        inputs=inputs,
        outputs=outputs,
        parameters=pvars,
        state_names=_state_names(x_sizes),
        init=init,
        output=output,
        update=update,
        status=status,
        status_messages=(*_STATUS_HEAD, *method.messages, *_STATUS_TAIL),
        default_step=1e-3,
        default_stop=probing_duration(n, params.probe_settle) + 2.0,
        metadata={"m": m, "n": n, "substeps": substeps, **method.metadata},
    )
