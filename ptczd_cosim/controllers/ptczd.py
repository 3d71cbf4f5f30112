"""The PTCZD controller of the paper: J_A(0) probing, state estimator (eq. 15), IK solver (eq. 20).

The paper's control system (Sec. III-B to III-D) as a
:class:`~ptczd_cosim.controllers.interface.Method`, assembled by
:func:`~ptczd_cosim.controllers.interface.assemble` into a :class:`~ptczd_cosim.blocks.base.Block`:
the probing phase, ports and guards of the shared interface, and

* **gain**: at the first control step the convergence speed ``nu_c`` is fixed from the error at
  that instant (eq. 21), so that ``e' = -nu_c H(e)`` reaches 0 by the predefined time ``t_conv``;
* **estimator** (eq. 15), explicit Euler in ``substeps`` sub-steps, data held at their sampled
  values: ``J_A += dt (r_a_ddot - J_A phi_ddot + nu_s H(r_a_dot - J_A phi_dot)) pinv(phi_dot)``
  with the PTCZD activation ``H`` of eq. (2), on sampled data: the accelerations are the
  difference quotients of the sampled rates and ``pinv(v) = v^T / (|v|^2 + mu^2)`` with
  ``mu = mu_rel`` times the peak ``|phi_dot|`` so far, so that it stays on through
  acceleration, deceleration and rest
  (:func:`~ptczd_cosim.controllers.interface.sampled_znd_estimator`, which derives both);
* **IK solver** (eq. 20), ``phi_dot = pinv(J_A) (r_d_dot + nu_c H(e))`` by classical RK4 on the
  predicted error. With ``J_A`` equal to the true Jacobian of a linear plant, ``e`` then follows
  eq. (17) up to the RK4 and reference-prediction errors, so it reaches zero by ``t_c``.

Python evaluates the block directly (:meth:`Block.simulate`, :meth:`Block.step`);
:mod:`ptczd_cosim.fmu` compiles the same functions to C.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import casadi as ca

from ..blocks.base import Block, Variable, above, below
from ..ptczd import activation, check_p, convergence_speed
from .interface import (
    Method,
    SharedParams,
    StepContext,
    assemble,
    sampled_znd_estimator,
    sampled_znd_state,
    status_messages,
)

__all__ = ["ControllerParams", "build_controller", "ptczd_method", "STATUS_MESSAGES", "COUPLED_MIN"]

_OWN_MESSAGES = (
    "p must satisfy 0.5 < p < 1 (eq. 2)",
    "t_conv must be > 0 s",
    "nu_s must be >= 1/t_conv (Sec. III-D)",
    "mu_rel must satisfy 0 <= mu_rel < 1",
)
def _coupled_min() -> float:
    """Smallest positive double m with ``m * DBL_MAX >= 1``: the least t_c (and nu_s) for which
    some finite nu_s (t_c) meets nu_s t_c >= 1 (Sec. III-D), so the declared minimum of each
    is a value the block accepts (with the other at DBL_MAX)."""
    m = 1.0 / sys.float_info.max
    while m * sys.float_info.max < 1.0:
        m = math.nextafter(m, math.inf)
    return m


#: declared minimum of t_conv and nu_s (:func:`_coupled_min`), about 5.6e-309
COUPLED_MIN = _coupled_min()

#: status messages of the PTCZD controller block, in the order of its status codes 1, 2, ...
STATUS_MESSAGES = status_messages(_OWN_MESSAGES)


@dataclass(frozen=True)
class ControllerParams(SharedParams):
    """Default values of the PTCZD controller's tunable parameters: those of
    :class:`~ptczd_cosim.controllers.interface.SharedParams` (whose ``t_conv`` is here the
    block parameter t_c of eq. 21) and

    Parameters
    ----------
    p : float
        PTCZD parameter, 0.5 < p < 1 (eq. 2); the paper uses 0.9.
    nu_s : float
        Estimator convergence speed in 1/s, >= 1/t_conv (Sec. III-D).
    mu_rel : float
        Damping of ``pinv(phi_dot)`` in eq. (15) relative to the peak ``|phi_dot|`` of the
        motion so far, 0 <= mu_rel < 1
        (:func:`~ptczd_cosim.controllers.interface.sampled_znd_estimator`).
    phi_dot_min : float
        As in :class:`~ptczd_cosim.controllers.interface.SharedParams`; 0 here (no gate): the
        damped inverse needs none.
    excite : float
        As in :class:`~ptczd_cosim.controllers.interface.SharedParams`; 5e-4 here: while the
        reference is at rest the block excites every actuator so that eq. (15) keeps learning
        all of J (tip displacement at most 5e-4 of the initial error).
    """

    design_key = "ptczd"

    p: float = 0.9
    nu_s: float = 1.0
    mu_rel: float = 0.01
    phi_dot_min: float = 0.0
    excite: float = 5e-4

    def _check_own(self) -> None:
        check_p(self.p)
        if not (math.isfinite(self.nu_s) and self.nu_s * self.t_conv >= 1.0):
            raise ValueError(
                f"nu_s = {self.nu_s!r}; expected nu_s >= 1/t_conv = {1 / self.t_conv:g} 1/s "
                "(Sec. III-D)"
            )
        if not (math.isfinite(self.mu_rel) and 0 <= self.mu_rel < 1):
            raise ValueError(f"mu_rel = {self.mu_rel!r}; expected 0 <= mu_rel < 1")

    def own_variables(self) -> tuple[Variable, ...]:
        return (
            Variable("p", "1", "PTCZD parameter p of eq. (2), 0.5 < p < 1", self.p,
                     above(0.5), below(1.0)),
            Variable("t_conv", "s", "predefined convergence time t_c > 0 (eq. 21); nu_s t_c >= 1",
                     self.t_conv, COUPLED_MIN),
            Variable("nu_s", "1/s", "estimator convergence speed nu_s >= 1/t_c (eq. 15)",
                     self.nu_s, COUPLED_MIN),
            Variable("mu_rel", "1", "damping of pinv(phi_dot) in eq. (15) relative to the peak "
                     "|phi_dot| so far", self.mu_rel, 0.0, below(1.0)),
        )


def ptczd_method(m: int = 3, n: int = 6) -> Method:
    """The PTCZD method on the shared controller interface.

    Parameters
    ----------
    m, n : int
        Task-space dimension and number of actuators (they size the estimator's state).

    Returns
    -------
    Method
        Gain ``nu_c`` of eq. (21) from the error at the first control step and ``t_conv``;
        estimator eq. (15) with ``nu_s H`` on sampled data
        (:func:`~ptczd_cosim.controllers.interface.sampled_znd_estimator`); IK feedback
        ``nu_c H(e)`` of eq. (20); the checks of ``p`` (eq. 2), ``t_conv``,
        ``nu_s >= 1/t_conv`` (Sec. III-D) and ``mu_rel``.
    """
    extra = sampled_znd_state(m, n)

    def estimator(ctx: StepContext):
        P = ctx.P
        return sampled_znd_estimator(ctx, lambda eps: P["nu_s"] * activation(eps, P["p"]),
                                     P["mu_rel"])

    def checks(P):
        return [ca.logic_or(P["p"] <= 0.5, P["p"] >= 1), P["t_conv"] <= 0,
                P["nu_s"] * P["t_conv"] < 1,
                ca.logic_or(P["mu_rel"] < 0, P["mu_rel"] >= 1)]

    return Method(
        name="ptczd_controller",
        description="PTCZD model-free controller: J_A(0) probing, estimator eq. (15), "
        "IK solver eq. (20), after Tan, Yu and Huang",
        own_sizes={"p": 1, "t_conv": 1, "nu_s": 1, "mu_rel": 1},
        extra_state=extra,
        extra_x0=lambda P: ca.DM.zeros(sum(extra.values())),
        estimator=estimator,
        gain=lambda P, e: convergence_speed(e, P["p"], P["t_conv"]),
        feedback=lambda P, nu_c: (lambda e: nu_c * activation(e, P["p"])),
        checks=checks,
        messages=_OWN_MESSAGES,
        ik="eq. 20",
        estimator_ref="eq. 15",
        nu_c="convergence speed nu_c of eq. (21), 0 before control",
        metadata={},
    )


def build_controller(
    m: int = 3, n: int = 6, params: ControllerParams | None = None, substeps: int = 10
) -> Block:
    """Build the PTCZD controller block (model-free; one block serves any robot with m, n).

    Parameters
    ----------
    m, n : int
        Task-space dimension and number of actuators.
    params : ControllerParams, optional
        Default parameter values (start values of the tunable parameters); ``m`` and ``n`` of
        ``params`` must match.
    substeps : int
        Sub-steps per communication step for the estimator (Euler) and the IK solver (RK4).

    Returns
    -------
    Block
        Named ``ptczd_controller``; ports as documented in
        :mod:`ptczd_cosim.controllers.interface`.
    """
    if params is None:
        params = ControllerParams(n=n, m=m)
    return assemble(ptczd_method(m, n), params, m, n, substeps)
