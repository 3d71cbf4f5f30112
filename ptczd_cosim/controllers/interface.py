"""The block interface every controller of the package shares, and its one assembly.

A controller here is model-free: it sees only the reference, the measured tip position and its
first two time derivatives, the measured actuator signals and its own commands, and it is one
discrete-time :class:`~ptczd_cosim.blocks.base.Block` with an explicit state, written once in
CasADi. What differs between the methods (PTCZD of the paper, OZND, AKF) is a typed
:class:`Method`: its parameters, its Jacobian estimator, the gain and feedback term of its IK law,
its own state and status checks. :func:`assemble` builds the block of any method around the
pieces below; :mod:`ptczd_cosim.controllers.ptczd`, :mod:`~ptczd_cosim.controllers.oznd` and
:mod:`~ptczd_cosim.controllers.akf` are the three methods.

Phases
------
1. **Probing** (Sec. III-D, J_A(0)). From ``t_probe`` the block holds ``phi0`` for ``probe_settle``
   seconds and records the tip position; then for each actuator ``i`` it commands
   ``phi0 + probe_delta[i] e_i`` for ``probe_settle`` seconds, records the tip position, divides
   the displacement from the last rest position by ``probe_delta[i]`` (column ``i`` of J_A(0)),
   restores ``phi0`` and waits ``probe_settle`` again. A "recorded" tip position is the mean of
   the samples in the last ``probe_window`` fraction of the hold, the sample at its end included
   (``probe_window = 0``: that one sample, as Sec. III-D describes the measurement). Under
   measurement noise of standard deviation sigma a single sample makes column ``i`` wrong by
   about ``sqrt(2) sigma / probe_delta[i]``; averaging N samples divides that by ``sqrt(N)``.
   Segment ``j`` of the schedule covers
   ``[t_probe + j T, t_probe + (j+1) T)`` with ``T = probe_settle``; the segment is read from the
   time argument, never from an accumulated clock, and a time within half a step of a boundary
   counts as on it (importers' clocks differ in their last digits). The first step (from the
   start time) reads no input: the first rest position is recorded at the end of segment 0,
   so what the inputs hold before the first exchange does not matter. Control starts at
   ``t_probe + (2 n + 1) T`` (:func:`probing_duration`).
2. **Control**. At the first control step the method's IK gain ``nu_c`` is fixed from the error
   at that instant (for PTCZD the convergence speed of eq. 21); thereafter each step of length
   ``h`` does:

   a. *Estimator*: the method's update of J_A from the data of this instant
      (:attr:`Method.estimator`). The actuator position, rate and acceleration it sees
      (:attr:`StepContext.phi_e` ...) are, with ``actuator_feedback = 0`` (the paper's
      idealisation), the block's own command, command rate (the previous step's final rate of
      the IK law, an output) and its backward difference over the previous step; with
      ``actuator_feedback = 1`` the measured actuator inputs ``phi_a``, ``phi_a_dot``,
      ``phi_a_ddot`` (encoders). Motor position loops lag their commands by a few milliseconds;
      fed with its own commands, an estimator reads that lag as a Jacobian error, so on a plant
      with real actuators the measured signals are the ones to use. The zeroing-dynamics
      estimator of eq. (15) and of the OZND is :func:`znd_estimator`.
   b. *IK solver* (the structure of eq. 20), classical RK4 in ``substeps`` sub-steps on the
      predicted error ``e(s) = r_d + r_d_dot s + r_d_ddot s^2 / 2 - (r_a + J_A (phi(s) - phi_k))``,
      ``0 <= s <= h``, with the freshly updated ``J_A``: the sampled-data version of
      ``phi_dot = pinv(J_A) (r_d_dot + F(e))`` with the method's feedback term ``F``
      (:attr:`Method.feedback`; ``nu_c H(e)`` for eq. 20). ``r_d_ddot`` is the backward
      difference of the sampled reference rate (0 on the first control step).
   c. *Outputs*: ``phi`` (after the actuator-limit guard), ``phi_dot`` = the IK law at the end of
      the step, ``phi_ddot`` its backward difference, ``J_A``, ``e = r_d - r_a`` (eq. 16),
      ``epsilon = r_a_dot - J_A phi_dot`` (eq. 12), ``phase``, ``nu_c`` and
      ``estimator_active`` (1 when the step applied the estimator's update law, 0 when a guard
      held J_A: the per-step record of whether the estimator was on).

Under measurement noise
-----------------------
What carries tip-position noise into bursts and divergence, found by one run per suspected
path (the CDR Lissajous task at the Table I noise: 0.1 mm white noise of time-varying level,
rates through the 30 rad/s differentiators; 40 seeds each, ``ptczd_cosim.montecarlo``, whose
numbers the paper job's report.md prints). These runs were made with the former,
instantaneous-acceleration form of eq. (15) (:func:`znd_estimator`); with the sampled-data
form of the PTCZD block (:func:`sampled_znd_estimator`) the single-sample probe completes all
200 seeds of the 10 um, exact-rate sweep, of which 18 diverged before):

* **The probe (the cause).** A single-sample probe of a 0.1 mm tendon increment under 0.1 mm
  noise makes each column of J_A(0) wrong by 10-30 % (||J_A(0) - J||_F / ||J||_F about 0.35).
  The estimator corrects J_A only along the directions the task excites (the update of
  eq. 15 is rank one, along ``phi_dot``, which the IK keeps in the row space of J_A); the
  stale error elsewhere lets the smallest singular value of J_A fall (2.4 to 0.03 within
  0.2 s on one seed, the true Jacobian's stays near 3.7), ``pinv(J_A)`` then multiplies the
  IK rate seventy-fold and the tip bursts by millimetres. Probing with a ten times larger
  increment, or averaging the tip over the end of each hold (``probe_window``), removes the
  bursts on every seed with the estimator of eq. (15) unchanged.
* **The estimator carries it, the IK does not.** With the estimator frozen at J_A(0) no run
  bursts (e_max below 2.1 e_RMSE), but the stale J_A(0) leaves a floor of about 0.7 mm: the
  IK's activation, whose slope grows as ``|e|^(2p-2)`` near 0, turns the noise into a
  bounded wobble, not into bursts.
* **The pinv(phi_dot) guard** at about 10 % of the task's peak rate barely changes the tail:
  the task's rates rarely come near zero.
* **The differentiators mitigate, they do not cause**: with the plant's exact rates and the
  same 0.1 mm position noise every seed diverges with the single-sample probe (and most with
  the averaged one): the IK passes the noise of e into ``phi_dot``, whose unfiltered changes
  the sampled eq. (15) amplifies. The 30 rad/s filters, applied alike to tip and encoder
  rates, keep that out of the estimator. (A sampled-data form of the estimator that decays the
  a-priori error along the current ``phi_dot``, a non-expansive projection, survives that case
  on all seeds but loses a factor 17 of noise-free accuracy; it is not the default.)
* The backward difference ``phi_ddot`` of the command rate is not on this path: the scenarios
  feed the estimator the measured actuator rates (``actuator_feedback = 1``).

Guards (named parameters; with the defaults none is active in the paper's scenarios, so the
paper's behaviour is recovered):

* ``phi_dot_min``: pseudo-inverse of ``phi_dot`` in eq. (15) taken as 0 below this norm
  (:func:`znd_estimator`, :func:`sampled_znd_estimator`); the AKF skips its measurement update
  below ``phi_dot_min h``. The PTCZD block's estimator (:func:`sampled_znd_estimator`) damps
  ``pinv(phi_dot)`` relative to the motion's peak rate instead and needs no gate: its default
  is 0, so it stays on through the rest of a point-to-point task.
* ``excite``, ``excite_freq``: not a guard but the excitation at rest (:func:`_excitation`):
  while the reference is at rest the command carries one small sine per actuator, so that the
  estimator keeps learning every column of J once the motion has stopped (a tracking reference
  never turns it on).
* ``manip_min``, ``damping_max``: damped least squares for a near-singular ``J_A`` in the IK law
  (Nakamura and Hanafusa's variable damping): with manipulability ``w = sqrt(det(J_A J_A^T))``,
  ``pinv(J_A) = J_A^T (J_A J_A^T + lambda^2 I)^-1`` with
  ``lambda = damping_max (1 - w / manip_min)`` for ``w < manip_min`` and 0 otherwise.
* ``phi_min[i]``, ``phi_max[i]``: actuator position limits (commands are clipped);
  ``phi_dot_max[i]``: rate limits (the rate vector of the IK law is scaled down uniformly,
  keeping its direction).

Status: ``status(t, x, u, p)`` is the 1-based index into :attr:`Block.status_messages` of the
first failing check (0 if none): an input that is not finite, then the method's own checks,
then the shared parameters (:func:`status_messages`).

The default stop time of every controller block is ``probing_duration + t_conv + 1 s``, with
the PTCZD block's t_c or the t_c the baselines' gains are designed for
(:func:`~ptczd_cosim.controllers.gains.design_gains`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np

from ..blocks.base import Block, Variable, above, below, matrix_variables, vector_variables
from .gains import DEFAULT_SIGMA_R, DEFAULT_STEP, DEFAULT_T_CONV, design_gains

__all__ = [
    "SharedParams",
    "Probing",
    "StepContext",
    "Method",
    "Estimator",
    "assemble",
    "znd_estimator",
    "sampled_znd_estimator",
    "sampled_znd_state",
    "probing_duration",
    "status_messages",
]

#: status messages of the checks every controller on this interface makes (first and last)
_STATUS_HEAD = ("an input is NaN or Inf",)
_STATUS_TAIL = (
    "every probe_delta[i] must be non-zero",
    "probe_settle must be > 0 s",
    "phi_min[i] must not exceed phi_max[i], and phi_dot_max[i] must be > 0",
    "the guard parameters phi_dot_min, manip_min, damping_max must be >= 0",
    "probe_window must satisfy 0 <= probe_window < 1",
    "excite must satisfy 0 <= excite < 1 and excite_freq must be > 0 Hz",
)


def status_messages(own: Sequence[str]) -> tuple[str, ...]:
    """The status messages of a controller block, in the order of its status codes 1, 2, ...

    Parameters
    ----------
    own : sequence of str
        Messages of the method's own checks (:attr:`Method.messages`).

    Returns
    -------
    tuple of str
        The input check first, then ``own``, then the checks of the shared parameters.
    """
    return (*_STATUS_HEAD, *own, *_STATUS_TAIL)


def probing_duration(n: int, probe_settle: float) -> float:
    """Length of the J_A(0) probing phase (Sec. III-D) for ``n`` actuators.

    Parameters
    ----------
    n : int
        Number of actuators.
    probe_settle : float
        Hold time of each probing segment, s.

    Returns
    -------
    float
        ``(2 n + 1) probe_settle``, s: one rest segment, then a probe and a rest per actuator.
    """
    return (2 * n + 1) * probe_settle


def _vec(value: float | Sequence[float], n: int, name: str) -> tuple[float, ...]:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,))
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} = {value!r}; expected {n} finite numbers")
    return tuple(float(a) for a in arr)


@dataclass(frozen=True)
class SharedParams:
    """The probing and guard parameters of every controller on this block interface, and the
    convergence time that sets its default stop time.

    A method's parameters subclass this one, add their own fields, and override
    :meth:`_check_own` and :meth:`own_variables`; :data:`design_key` names the entry of
    :func:`~ptczd_cosim.controllers.gains.design_gains` that holds its gains.

    Parameters
    ----------
    n, m : int
        Number of actuators and task-space dimension.
    phi0 : sequence of float
        Initial actuator command (actuator units) held before and between probes.
    probe_delta : sequence of float
        Probing increments Delta-phi_i (actuator units), non-zero.
    probe_settle : float
        Time in s each probing segment is held before its measurement.
    t_probe : float
        Time in s at which probing starts.
    phi_dot_min : float
        Guard: ``|phi_dot|`` below which ``pinv(phi_dot)`` is 0 (actuator units/s).
    manip_min, damping_max : float
        Guard: manipulability threshold and the largest damping of the DLS inverse.
    phi_min, phi_max : sequence of float
        Actuator position limits (actuator units).
    phi_dot_max : sequence of float
        Actuator rate limits (actuator units/s), > 0.
    probe_window : float
        Fraction of each probing hold, at its end, over which the recorded tip position is
        averaged, 0 <= probe_window < 1 (0: the single sample at the end of the hold).
    excite : float
        Excitation at rest, 0 <= excite < 1: while the reference is at rest, one sine per
        actuator whose tip displacement through J_A is ``excite |e(0)| / n`` (``e(0)``: the
        error at the first control step), so that eq. (15) learns every column of J, not only
        the direction of the motion (:func:`_excitation`); 0 switches it off (the default
        here, so that the baselines run their published laws; the PTCZD block's default is
        5e-4).
    excite_freq : float
        Lowest frequency of the excitation in Hz (> 0; the others up to twice it), at most
        ``1 / (16 h)``; keep it within the actuators' bandwidth.
    actuator_feedback : int
        0: the estimator takes the block's own command rate and acceleration as the actuators'
        (the paper's idealisation, exact when the actuators follow the commands without lag);
        1: it takes the measured actuator signals ``phi_a``, ``phi_a_dot``, ``phi_a_ddot``
        (encoders; needed with real motor loops, whose lag the estimator would otherwise read
        as a Jacobian error).
    t_conv : float
        Convergence time t_c in s (> 0): the PTCZD block's predefined time of eq. (21) (a
        block parameter there); for the baselines the t_c their gains are designed for
        (:func:`~ptczd_cosim.controllers.gains.design_gains`), which sets only the block's
        default stop time ``probing_duration + t_conv + 1 s``.
    """

    #: key of the method's gains in ``design_gains()`` (set by each method's subclass)
    design_key: ClassVar[str] = ""

    n: int = 6
    m: int = 3
    phi0: float | Sequence[float] = 0.0
    probe_delta: float | Sequence[float] = 1e-4
    probe_settle: float = 0.05
    t_probe: float = 0.0
    phi_dot_min: float = 1e-9
    manip_min: float = 1e-9
    damping_max: float = 1e-3
    phi_min: float | Sequence[float] = -1e6
    phi_max: float | Sequence[float] = 1e6
    phi_dot_max: float | Sequence[float] = 1e6
    actuator_feedback: int = 0
    t_conv: float = DEFAULT_T_CONV
    probe_window: float = 0.2
    excite: float = 0.0
    excite_freq: float = 10.0

    def __post_init__(self) -> None:
        _check_dimensions(self)
        if not (math.isfinite(self.t_conv) and self.t_conv > 0):
            raise ValueError(f"t_conv = {self.t_conv!r}; expected a finite number > 0 s")
        self._check_own()
        _check_probing_and_guards(self)

    @classmethod
    def designed(cls, t_conv: float = DEFAULT_T_CONV, h: float = DEFAULT_STEP,
                 sigma_r: float = DEFAULT_SIGMA_R, **fields):
        """A method's parameters with the gains of the one design procedure.

        Parameters
        ----------
        t_conv : float
            Convergence time t_c in s (> 0); also the parameters' ``t_conv``.
        h : float
            Control period in s (> 0).
        sigma_r : float
            Standard deviation of the tip-position measurement noise in m (> 0).
        **fields
            The other fields (probing, guards, dimensions, build options).

        Returns
        -------
        SharedParams
            An instance of the method's class with the gains that
            :func:`~ptczd_cosim.controllers.gains.design_gains` gives for ``t_conv``, ``h`` and
            ``sigma_r`` (its entry :data:`design_key`).
        """
        if not cls.design_key:
            raise TypeError(f"{cls.__name__} has no gains; call designed() on a method's "
                            "parameters (ControllerParams, OzndParams, AkfParams)")
        gains = design_gains(t_conv, h, sigma_r)[cls.design_key]
        return cls(**{**gains, "t_conv": float(t_conv), **fields})

    def _check_own(self) -> None:
        """The method's own checks (overridden)."""

    def own_variables(self) -> tuple[Variable, ...]:
        """The method's own parameter variables (overridden)."""
        return ()

    def variables(self) -> tuple[Variable, ...]:
        """The block's parameter variables: the method's own, then the shared ones, with these
        values as start values."""
        return (*self.own_variables(), *_probing_and_guard_variables(self))


def _check_dimensions(par) -> None:
    """Raise ``ValueError`` unless ``par.m`` and ``par.n`` are integers >= 1."""
    if not (isinstance(par.m, int) and par.m >= 1):
        raise ValueError(f"m = {par.m!r}; expected an integer >= 1 (task-space dimension)")
    if not (isinstance(par.n, int) and par.n >= 1):
        raise ValueError(f"n = {par.n!r}; expected an integer >= 1 (number of actuators)")


def _check_probing_and_guards(par) -> None:
    """Validate the probing (``phi0``, ``probe_delta``, ``probe_settle``, ``t_probe``) and guard
    (``phi_dot_min``, ``manip_min``, ``damping_max``, limits) fields shared by every controller
    on this block interface; raise ``ValueError`` naming the first bad value."""
    if not (math.isfinite(par.probe_settle) and par.probe_settle > 0):
        raise ValueError(f"probe_settle = {par.probe_settle!r}; expected a finite number > 0 s")
    for name in ("phi_dot_min", "manip_min", "damping_max"):
        v = getattr(par, name)
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{name} = {v!r}; expected a finite number >= 0")
    if not (math.isfinite(par.probe_window) and 0 <= par.probe_window < 1):
        raise ValueError(f"probe_window = {par.probe_window!r}; expected 0 <= probe_window < 1 "
                         "(a fraction of the probing hold)")
    if not (math.isfinite(par.excite) and 0 <= par.excite < 1):
        raise ValueError(f"excite = {par.excite!r}; expected 0 <= excite < 1 (a fraction of the "
                         "initial task error)")
    if not (math.isfinite(par.excite_freq) and par.excite_freq > 0):
        raise ValueError(f"excite_freq = {par.excite_freq!r}; expected a finite frequency > 0 Hz")
    if not math.isfinite(par.t_probe):
        raise ValueError(f"t_probe = {par.t_probe!r}; expected a finite time in s")
    deltas = _vec(par.probe_delta, par.n, "probe_delta")
    if any(d == 0 for d in deltas):
        raise ValueError(f"probe_delta = {par.probe_delta!r}; expected non-zero increments")
    lo, hi = _vec(par.phi_min, par.n, "phi_min"), _vec(par.phi_max, par.n, "phi_max")
    if any(a > b for a, b in zip(lo, hi, strict=True)):
        raise ValueError(f"phi_min = {par.phi_min!r} exceeds phi_max = {par.phi_max!r}")
    if any(v <= 0 for v in _vec(par.phi_dot_max, par.n, "phi_dot_max")):
        raise ValueError(f"phi_dot_max = {par.phi_dot_max!r}; expected rates > 0")
    _vec(par.phi0, par.n, "phi0")
    if par.actuator_feedback not in (0, 1):
        raise ValueError(
            f"actuator_feedback = {par.actuator_feedback!r}; expected 0 (own commands) or 1 "
            "(measured actuator signals)"
        )


def _probing_and_guard_variables(par) -> tuple[Variable, ...]:
    """Parameter variables of the probing phase and the guards, in the order of
    :func:`_probing_and_guard_sizes`."""
    n = par.n
    return (
        *vector_variables("phi0", n, "", "initial actuator command", par.phi0),
        *vector_variables("probe_delta", n, "", "probing increment Delta-phi_i (Sec. III-D)",
                          par.probe_delta),
        Variable("probe_settle", "s", "hold time of each probing segment",
                 par.probe_settle, above(0.0)),
        Variable("t_probe", "s", "time at which probing starts", par.t_probe),
        Variable("probe_window", "1", "fraction of each probing hold (at its end) over which "
                 "the tip position is averaged; 0: one sample", par.probe_window, 0.0,
                 below(1.0)),
        Variable("phi_dot_min", "", "guard: |phi_dot| below which pinv(phi_dot) = 0 (eq. 15)",
                 par.phi_dot_min, 0.0),
        Variable("manip_min", "", "guard: manipulability below which eq. (20) is damped",
                 par.manip_min, 0.0),
        Variable("damping_max", "", "guard: largest damping of the DLS inverse in eq. (20)",
                 par.damping_max, 0.0),
        *vector_variables("phi_min", n, "", "actuator lower limit", par.phi_min),
        *vector_variables("phi_max", n, "", "actuator upper limit", par.phi_max),
        *vector_variables("phi_dot_max", n, "", "actuator rate limit", par.phi_dot_max),
        Variable("actuator_feedback", "1", "1: the estimator uses the measured actuator signals "
                 "phi_a, phi_a_dot, phi_a_ddot; 0: the block's own commands",
                 float(par.actuator_feedback), 0.0, 1.0),
        Variable("excite", "1", "excitation at rest: tip amplitude per actuator as a fraction "
                 "of the initial error over n; 0: off", par.excite, 0.0, below(1.0)),
        Variable("excite_freq", "Hz", "lowest frequency of the excitation at rest",
                 par.excite_freq, above(0.0)),
    )


def _probing_and_guard_sizes(n: int) -> dict[str, int]:
    """Sizes of the shared parameters, in vector order."""
    return {"phi0": n, "probe_delta": n, "probe_settle": 1, "t_probe": 1, "probe_window": 1,
            "phi_dot_min": 1,
            "manip_min": 1, "damping_max": 1, "phi_min": n, "phi_max": n, "phi_dot_max": n,
            "actuator_feedback": 1, "excite": 1, "excite_freq": 1}


def _unpack(vec, sizes: dict[str, int]) -> dict[str, object]:
    out, k = {}, 0
    for name, size in sizes.items():
        out[name] = vec[k : k + size]
        k += size
    return out


def _dls_pinv(J, manip_min, damping_max):
    """Pseudo-inverse of ``J`` (m x n) with the variable-damping guard (see module docstring)."""
    m, n = J.shape
    G = J @ J.T if m <= n else J.T @ J
    k = G.shape[0]
    w = ca.sqrt(ca.fmax(ca.det(G), 0))
    lam = ca.if_else(w < manip_min, damping_max * (1 - w / ca.fmax(manip_min, 1e-300)), 0)
    Gd = G + lam**2 * ca.SX.eye(k)
    return J.T @ ca.solve(Gd, ca.SX.eye(k)) if m <= n else ca.solve(Gd, J.T)


# ------------------------------------------------------------------------------------------
# ports, state, probing, IK step, status

def _input_sizes(m: int, n: int) -> dict[str, int]:
    return {"r_d": m, "r_d_dot": m, "r_a": m, "r_a_dot": m, "r_a_ddot": m,
            "phi_a": n, "phi_a_dot": n, "phi_a_ddot": n}


def _actuator_signals(U, P, phi, phi_dot, phi_ddot):
    """What the estimator takes as the actuators' position, rate and acceleration: the measured
    ``phi_a``, ``phi_a_dot``, ``phi_a_ddot`` when ``actuator_feedback`` is 1, else the block's
    own command ``phi``, ``phi_dot``, ``phi_ddot`` (the paper's idealisation)."""
    measured = P["actuator_feedback"] == 1
    return (ca.if_else(measured, U["phi_a"], phi),
            ca.if_else(measured, U["phi_a_dot"], phi_dot),
            ca.if_else(measured, U["phi_a_ddot"], phi_ddot))


def _base_state_sizes(m: int, n: int) -> dict[str, int]:
    """State entries of every controller on this interface, in vector order (a controller may
    append its own)."""
    return {"phi": n, "phi_dot": n, "phi_ddot": n, "J_A": m * n, "r_rest": m,
            "seg": 1, "nu_c": 1, "r_d_dot_prev": m, "h_prev": 1, "r_sum": m, "n_sum": 1,
            "updated": 1, "exc_amp": 1}


def _base_x0(P, m: int, n: int):
    """Initial values of the entries of :func:`_base_state_sizes` (before probing)."""
    return ca.vertcat(P["phi0"], ca.DM.zeros(2 * n + m * n + m), -1, 0, ca.DM.zeros(m), 0,
                      ca.DM.zeros(m), 0, 0, 0)


def _state_names(x_sizes: dict[str, int]) -> tuple[str, ...]:
    return tuple(
        f"{name}[{i + 1}]" if size > 1 else name for name, size in x_sizes.items()
        for i in range(size)
    )


def _n_segments(n: int) -> int:
    """Number of probing segments; segment ``2 n + 1`` is control."""
    return 2 * n + 1


def _output_vector(X, U, P, J_A, n: int):
    """The outputs ``phi, phi_dot, phi_ddot, J_A, e, epsilon, phase, nu_c, estimator_active``
    from the state (``epsilon`` with the actuator rate the estimator uses)."""
    e = U["r_d"] - U["r_a"]
    _, phi_dot_e, _ = _actuator_signals(U, P, X["phi"], X["phi_dot"], X["phi_ddot"])
    eps = U["r_a_dot"] - J_A @ phi_dot_e
    phase = ca.if_else(X["seg"] >= _n_segments(n), 1, 0)
    return ca.vertcat(X["phi"], X["phi_dot"], X["phi_ddot"], X["J_A"], e, eps, phase, X["nu_c"],
                      X["updated"])


@dataclass(frozen=True)
class Probing:
    """Symbolic results of one step of the probing bookkeeping (module docstring, phase 1),
    handed to a method's estimator in :attr:`StepContext.probing`."""

    seg_new: ca.SX  #: segment index after this step (time-based, advancing by at most one)
    r_rest: ca.SX  #: tip position at the end of the last rest segment
    J_probe: ca.SX  #: J_A with the column of a probe that just ended filled in
    probe_cmd: ca.SX  #: the actuator command of the probing schedule
    starting: ca.SX  #: 1 on the first control step
    controlling: ca.SX  #: 1 from the first control step on
    r_sum: ca.SX  #: sum of the tip samples of the current averaging window after this step
    n_sum: ca.SX  #: their number


def _probing_step(t, h, X, U, P, J_A, m: int, n: int) -> Probing:
    """The J_A(0) probing schedule (module docstring, phase 1) for the step from ``t`` to
    ``t + h``.

    A time within half a step of a segment or window boundary counts as on it: importers pass
    ``t`` as ``t0 + k h`` (this package), as a sum of ``k`` steps (fmpy, whose rounding grows
    with ``k``) or from an integer nanosecond clock (libcosim, whose ``h`` varies in its last
    digits), and each must see the same sample as the first of a segment.
    """
    n_seg = _n_segments(n)
    half = 0.5 * h
    # the segment that the time says; it advances by at most one per step, so that every
    # probe is measured even when a step is longer than probe_settle
    raw = ca.floor((t - P["t_probe"] + half) / P["probe_settle"])
    seg_new = ca.fmin(ca.fmin(ca.fmax(raw, -1), n_seg), X["seg"] + 1)
    crossed = seg_new > X["seg"]
    old = X["seg"]
    # the recorded position: mean over the window at the end of the hold, this (boundary)
    # sample included; with an empty window exactly the sample, (0 + r_a) / 1
    r_meas = (X["r_sum"] + U["r_a"]) / (X["n_sum"] + 1)
    window_start = (P["t_probe"] + (old + 1 - P["probe_window"]) * P["probe_settle"]
                    - half)
    in_window = ca.logic_and(old >= 0, t >= window_start)
    r_sum = ca.if_else(crossed, ca.DM.zeros(m), ca.if_else(in_window, X["r_sum"] + U["r_a"],
                                                            X["r_sum"]))
    n_sum = ca.if_else(crossed, 0, ca.if_else(in_window, X["n_sum"] + 1, X["n_sum"]))
    ended_rest = ca.logic_and(crossed, ca.logic_and(old >= 0, ca.fmod(old, 2) == 0))
    ended_probe = ca.logic_and(crossed, ca.fmod(old, 2) == 1)
    r_rest = ca.if_else(ended_rest, r_meas, X["r_rest"])
    i_probe = (old - 1) / 2  # actuator (0-based) whose probe just ended
    onehot = ca.vertcat(*[ca.if_else(ca.logic_and(ended_probe, i_probe == i), 1, 0)
                          for i in range(n)])
    J_probe = (J_A * ca.repmat(1 - onehot.T, m, 1)
               + (r_meas - X["r_rest"]) @ (onehot / P["probe_delta"]).T)
    i_now = (seg_new - 1) / 2
    probe_cmd = P["phi0"] + ca.vertcat(*[
        ca.if_else(ca.logic_and(ca.fmod(seg_new, 2) == 1, i_now == i), P["probe_delta"][i], 0)
        for i in range(n)])
    starting = ca.logic_and(X["seg"] < n_seg, seg_new >= n_seg)
    controlling = seg_new >= n_seg
    return Probing(seg_new, r_rest, J_probe, probe_cmd, starting, controlling, r_sum, n_sum)


def _control_start(X, U, P, pr: Probing, nu_start, m: int, n: int):
    """The data a control step starts from: ``nu_c`` (``nu_start`` on the first control step,
    then held), ``phi``, ``phi_dot``, ``phi_ddot`` (``phi0`` and rest on the first step) and
    ``r_d_ddot`` (the backward difference of the sampled reference rate, 0 on the first step)."""
    starting = pr.starting
    nu_c = ca.if_else(starting, nu_start, X["nu_c"])
    phi_k = ca.if_else(starting, P["phi0"], X["phi"])
    phi_dot_k = ca.if_else(starting, ca.DM.zeros(n), X["phi_dot"])
    phi_ddot_k = ca.if_else(starting, ca.DM.zeros(n), X["phi_ddot"])
    rdd = ca.if_else(ca.logic_or(starting, X["h_prev"] <= 0), ca.DM.zeros(m),
                     (U["r_d_dot"] - X["r_d_dot_prev"]) / ca.fmax(X["h_prev"], 1e-300))
    return nu_c, phi_k, phi_dot_k, phi_ddot_k, rdd


def _ik_step(U, P, J_ctrl, phi_k, rdd, feedback, h, dt, substeps: int):
    """Sampled-data IK ``phi_dot = pinv(J) (r_d_dot + feedback(e))`` over one step (module
    docstring, 2b): classical RK4 on the predicted error, the DLS guard and the rate and
    position limits. ``feedback(e)`` is ``nu_c H(e)`` for eq. (20); ``dt = h / substeps`` is the
    caller's sub-step expression (shared with its estimator). Returns ``phi`` at the end of the
    step (clipped) and the rate there."""
    J_pinv = _dls_pinv(J_ctrl, P["manip_min"], P["damping_max"])

    def rate(s, phi):
        e_s = (U["r_d"] + U["r_d_dot"] * s + 0.5 * rdd * s**2
               - (U["r_a"] + J_ctrl @ (phi - phi_k)))
        v = J_pinv @ (U["r_d_dot"] + rdd * s + feedback(e_s))
        scale = ca.mmax(ca.fabs(v) / P["phi_dot_max"])
        return v / ca.fmax(1, scale)

    phi = phi_k
    for j in range(substeps):
        s = j * dt
        k1 = rate(s, phi)
        k2 = rate(s + dt / 2, phi + dt / 2 * k1)
        k3 = rate(s + dt / 2, phi + dt / 2 * k2)
        k4 = rate(s + dt, phi + dt * k3)
        phi = phi + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    phi = ca.fmin(ca.fmax(phi, P["phi_min"]), P["phi_max"])
    return phi, rate(h, phi)


def _base_state_next(pr: Probing, X, U, h, phi, phi_dot_next, phi_dot_k, J_ctrl, applied,
                     nu_c, exc_amp, m: int, n: int):
    """The entries of :func:`_base_state_sizes` after the step. ``updated`` (the output
    ``estimator_active``) is 1 after a control step, other than the first (which only loads
    the probed J_A(0)), in which the method's estimator ``applied`` its update law."""
    zeros_n = ca.DM.zeros(n)
    updated = ca.logic_and(ca.logic_and(pr.controlling, ca.logic_not(pr.starting)),
                           applied != 0)
    # the first control step starts the IK ODE from rest: its jump of phi_dot is the ODE's
    # initial condition, not an acceleration, so the backward difference starts on the next step
    phi_ddot_next = ca.if_else(pr.starting, zeros_n, (phi_dot_next - phi_dot_k) / h)
    return ca.vertcat(
        ca.if_else(pr.controlling, phi, pr.probe_cmd),
        ca.if_else(pr.controlling, phi_dot_next, zeros_n),
        ca.if_else(pr.controlling, phi_ddot_next, zeros_n),
        ca.reshape(ca.if_else(pr.controlling, J_ctrl, pr.J_probe).T, m * n, 1),
        pr.r_rest,
        ca.fmax(pr.seg_new, X["seg"]),
        ca.if_else(pr.controlling, nu_c, 0),
        U["r_d_dot"],
        ca.if_else(pr.controlling, h, 0),
        ca.if_else(pr.controlling, ca.DM.zeros(m), pr.r_sum),
        ca.if_else(pr.controlling, 0, pr.n_sum),
        ca.if_else(updated, 1, 0),
        ca.if_else(pr.controlling, exc_amp, 0),
    )


#: reference rate (m/s) at or below which the reference is at rest (the excitation's gate)
REST_RATE = 1e-9
#: fewest samples per period of the excitation's fastest component
EXCITE_SAMPLES = 8


def _excitation(t, h, U, P, X, pr: Probing, J, n: int):
    """The excitation at rest over the step from ``t`` to ``t + h``: ``(dphi, rate, amp)``.

    Why: the update of eq. (15) is rank one, along ``phi_dot``, and the IK keeps ``phi_dot`` in
    the row space of J_A and, on a point-to-point task, nearly along one direction; as the
    robot moves, J changes in every direction (about 30 % of ``||J||_F`` on the CTR task), so
    at rest J_A is right along the path's direction and stale in the others. No update law can
    learn a direction the data do not contain: parameter estimates converge under persistent
    excitation only (Ioannou and Sun, *Robust Adaptive Control*, 1996), and an adaptive
    controller whose reference does not excite adds a small probing signal (Astrom and
    Wittenmark, *Adaptive Control*, 1995). So while the reference is at rest
    (``|r_d_dot| <= REST_RATE``) after the first control step, the block adds to its command

    ``dphi_i(t) = a_i sin(w_i t)``,
    ``a_i = min(excite |e(0)| / (n ||J_A e_i||), |probe_delta_i|)``,
    ``w_i = 2 pi f 2^(i/n)``, ``f = min(excite_freq, 1 / (16 h))``:

    one sine per actuator, at frequencies in ``[f, 2 f)`` whose ratios are irrational, so that
    ``phi_dot`` turns through every direction of the actuator space; the amplitude of each is
    the tip displacement ``excite |e(0)| / n`` through the estimate's own column (capped at
    ``|probe_delta_i|``, the move the probing already makes, so that an actuator whose column
    of J_A is 0 is not driven without bound), so the tip
    moves by at most ``excite |e(0)|`` (while J_A is close to J), below the convergence band
    ``1e-3 |e(0)|`` of :func:`~ptczd_cosim.metrics.convergence_time` for ``excite < 1e-3``
    (default 5e-4). Fast sines give rates well above the damping ``mu`` of ``pinv(phi_dot)``
    with a tip displacement that stays small; ``f`` must lie within the actuators' bandwidth
    (the plant's tip rate must follow ``J phi_dot``), and has at least 8 samples in the
    period of its fastest component. The IK sees the displacement as error and its
    finite-time feedback corrects what the estimate predicts of it; the estimator reads the
    measured (or commanded) rates, excitation included. A tracking reference, which excites
    by itself, never opens the gate: the block is then bit for bit the one without excitation.

    Measured (paper job, ``||J_A - J||_F / ||J||_F`` at the end of the run, without / with the
    default excitation): ``ctr_point`` 0.31 / 1.9e-4, ``cdr_point`` 0.046 / 6.0e-5, the probe
    at the start 0.033 / 0.043; t_conv unchanged within 0.03 s. On the pneumatic robot it does
    not help (``pcr_point`` 0.21 with and without, at 1 to 10 Hz): there the shape lags its
    equilibrium (a 4.1 Hz mode), so the tip rate is not ``J phi_dot`` at such frequencies.
    """
    e = U["r_d"] - U["r_a"]
    amp = ca.if_else(pr.starting, P["excite"] * ca.norm_2(e) / n, X["exc_amp"])
    rest = ca.logic_and(ca.dot(U["r_d_dot"], U["r_d_dot"]) <= REST_RATE**2,
                        ca.logic_and(pr.controlling, ca.logic_not(pr.starting)))
    col = ca.sqrt(ca.sum1(J * J)).T
    # the lowest frequency, at most 1 / (16 h): every component has >= 8 samples per period
    base = ca.fmin(P["excite_freq"], 1 / (EXCITE_SAMPLES * 2 * h))
    dphi, rate = [], []
    for i in range(n):
        w = 2 * math.pi * base * 2.0 ** (i / n)
        a = ca.fmin(amp / ca.fmax(col[i], 1e-300), ca.fabs(P["probe_delta"][i]))
        dphi.append(a * (ca.sin(w * (t + h)) - ca.sin(w * t)))
        rate.append(a * w * ca.cos(w * (t + h)))
    on = ca.if_else(rest, 1, 0)
    return on * ca.vertcat(*dphi), on * ca.vertcat(*rate), amp


def _any(conds):
    out = conds[0]
    for c in conds[1:]:
        out = ca.logic_or(out, c)
    return out


def _status_function(t, x, u, par, P, n: int, specific) -> ca.Function:
    """``status(t, x, u, p)``: the code of the first failing check among: an input is not
    finite, then ``specific`` (the controller's own checks), then the shared parameters (in the
    order of :func:`status_messages`)."""
    finite = _any([ca.logic_not(ca.fabs(u[i]) < ca.inf) for i in range(u.numel())])
    checks = [
        finite,
        *specific,
        _any([P["probe_delta"][i] == 0 for i in range(n)]),
        P["probe_settle"] <= 0,
        _any([ca.logic_or(P["phi_min"][i] > P["phi_max"][i], P["phi_dot_max"][i] <= 0)
              for i in range(n)]),
        _any([P["phi_dot_min"] < 0, P["manip_min"] < 0, P["damping_max"] < 0]),
        ca.logic_or(P["probe_window"] < 0, P["probe_window"] >= 1),
        _any([P["excite"] < 0, P["excite"] >= 1, P["excite_freq"] <= 0]),
    ]
    code = 0
    for k in reversed(range(len(checks))):
        code = ca.if_else(checks[k], k + 1, code)
    return ca.Function("status", [t, x, u, par], [code], ["t", "x", "u", "p"], ["code"])


def _ports(m: int, n: int, ik: str, estimator: str, nu_c: str):
    """Input and output variables of a controller on this interface; ``ik``, ``estimator`` and
    ``nu_c`` complete the descriptions of the commands, of J_A and of the ``nu_c`` output."""
    inputs = (
        *vector_variables("r_d", m, "m", "reference position r_d (eq. 16)"),
        *vector_variables("r_d_dot", m, "m/s", "reference velocity"),
        *vector_variables("r_a", m, "m", "measured tip position r_a"),
        *vector_variables("r_a_dot", m, "m/s", "measured tip velocity"),
        *vector_variables("r_a_ddot", m, "m/s2", "measured tip acceleration"),
        *vector_variables("phi_a", n, "", "measured actuator position (used when "
                          "actuator_feedback = 1)"),
        *vector_variables("phi_a_dot", n, "", "measured actuator rate (used when "
                          "actuator_feedback = 1)"),
        *vector_variables("phi_a_ddot", n, "", "measured actuator acceleration (used when "
                          "actuator_feedback = 1)"),
    )
    outputs = (
        *vector_variables("phi", n, "", f"actuator command phi ({ik})"),
        *vector_variables("phi_dot", n, "", f"actuator command rate ({ik})"),
        *vector_variables("phi_ddot", n, "", "actuator command acceleration (backward difference)"),
        *matrix_variables("J_A", m, n, "", f"estimated Jacobian J_A ({estimator})"),
        *vector_variables("e", m, "m", "tracking error e = r_d - r_a (eq. 16)"),
        *vector_variables("epsilon", m, "m/s", "estimator error (eq. 12)"),
        Variable("phase", "1", "0 while probing J_A(0), 1 in control", 0.0),
        Variable("nu_c", "1/s", nu_c, 0.0),
        Variable("estimator_active", "1", "1 when the estimator's update law was applied in "
                 "the last control step, 0 when a guard held J_A (or before control)", 0.0),
    )
    return inputs, outputs




# ------------------------------------------------------------------------------------------
# the method description and the one assembly

@dataclass(frozen=True)
class StepContext:
    """Symbolic data of one control step handed to a method's estimator."""

    t: ca.SX  #: time at the start of the step, s
    h: ca.SX  #: step length, s
    dt: ca.SX  #: sub-step ``h / substeps``, s
    X: Mapping[str, ca.SX]  #: state entries by name
    U: Mapping[str, ca.SX]  #: inputs by name
    P: Mapping[str, ca.SX]  #: parameters by name
    J_A: ca.SX  #: the stored estimate (m x n)
    probing: Probing  #: the probing bookkeeping of this step
    phi_k: ca.SX  #: command at the start of the step
    phi_dot_k: ca.SX  #: command rate at the start of the step
    phi_ddot_k: ca.SX  #: command acceleration at the start of the step
    phi_e: ca.SX  #: actuator position the estimator uses (measured or commanded)
    phi_dot_e: ca.SX  #: actuator rate the estimator uses
    phi_ddot_e: ca.SX  #: actuator acceleration the estimator uses
    m: int  #: task-space dimension
    n: int  #: number of actuators
    substeps: int  #: sub-steps per step


#: ``estimator(ctx) -> (J_ctrl, extra_next, applied)``
Estimator = Callable[[StepContext], tuple[ca.SX, ca.SX, ca.SX]]


@dataclass(frozen=True)
class Method:
    """What makes a controller on this interface: its name, parameters, state and laws.

    Attributes
    ----------
    name, description : str
        Block name and description.
    own_sizes : mapping of str to int
        Sizes of the method's own parameters, in the order of its ``own_variables()``.
    extra_state : mapping of str to int
        Sizes of the method's own state entries, appended to the shared ones.
    extra_x0 : callable
        ``extra_x0(P) -> SX``: initial values of ``extra_state``.
    estimator : callable
        ``estimator(ctx: StepContext) -> (J_ctrl, extra_next, applied)``: the estimate the IK
        step of this control step uses, the next values of ``extra_state``, and 1 when the
        update law was applied in this step (0 when a guard held J_A), recorded as the
        block's output ``estimator_active``.
    gain : callable
        ``gain(P, e) -> SX``: the IK gain reported as ``nu_c``, fixed on the first control step
        from the error ``e = r_d - r_a`` (m) of that instant.
    feedback : callable
        ``feedback(P, nu_c) -> (e -> SX)``: the IK feedback term ``F`` of
        ``phi_dot = pinv(J_A) (r_d_dot + F(e))``.
    checks : callable
        ``checks(P) -> list of SX``: the method's own status conditions (1 means bad).
    messages : tuple of str
        Status messages of ``checks``, in their order.
    ik, estimator_ref, nu_c : str
        Descriptions of the command, of J_A and of the ``nu_c`` output.
    metadata : mapping
        Extra facts for the block's metadata.
    """

    name: str
    description: str
    own_sizes: Mapping[str, int]
    extra_state: Mapping[str, int]
    extra_x0: Callable[[Mapping[str, ca.SX]], ca.SX | ca.DM]
    estimator: Estimator
    gain: Callable[[Mapping[str, ca.SX], ca.SX], ca.SX]
    feedback: Callable[[Mapping[str, ca.SX], ca.SX], Callable[[ca.SX], ca.SX]]
    checks: Callable[[Mapping[str, ca.SX]], list]
    messages: tuple[str, ...]
    ik: str
    estimator_ref: str
    nu_c: str
    metadata: Mapping[str, object]


def znd_estimator(ctx: StepContext, feedback: Callable[[ca.SX], ca.SX]) -> tuple[ca.SX, ca.SX]:
    """Zeroing-dynamics Jacobian estimator over one control step (eq. 15 and the OZND's).

    Parameters
    ----------
    ctx : StepContext
        The step's symbolic data.
    feedback : callable
        ``feedback(eps)`` of the estimation error ``eps = r_a_dot - J_A phi_dot`` (m/s, eq. 12):
        ``nu_s H(eps)`` for eq. (15), ``gamma_s Phi(eps)`` for the OZND.

    Returns
    -------
    J_ctrl : SX
        The estimate the IK step uses: the probed J_A(0) on the first control step, else the
        estimate after ``substeps`` explicit Euler sub-steps of ``dt``.
    extra_next : DM
        No state of its own (0 x 1).
    applied : SX
        1 when ``|phi_dot| > phi_dot_min`` (the update was applied), else 0.

    Notes
    -----
    ``J_A' = (r_a_ddot - J_A phi_ddot + feedback(r_a_dot - J_A phi_dot)) pinv(phi_dot)``
    (eq. 15 with ``feedback = nu_s H``), data held at their sampled values,
    ``pinv(v) = v^T / |v|^2`` and, as the Moore-Penrose inverse of a zero vector, 0 when
    ``|v| <= phi_dot_min``: as ``phi_dot -> 0`` a finite-time activation turns rounding-level
    estimator errors into updates of order ``|eps|^(2p-1) / |phi_dot|``, so without the guard
    J_A drifts in the last instants of a point-to-point approach (the default 1e-9 actuator
    units/s keeps that drift near 1e-10).
    """
    U, P, phi_dot, phi_ddot = ctx.U, ctx.P, ctx.phi_dot_e, ctx.phi_ddot_e
    nrm2 = ca.dot(phi_dot, phi_dot)
    pinv_v = ca.if_else(nrm2 > P["phi_dot_min"] ** 2, phi_dot / ca.fmax(nrm2, 1e-300),
                        ca.DM.zeros(ctx.n)).T
    JA = ctx.probing.J_probe
    for _ in range(ctx.substeps):
        residual = U["r_a_ddot"] - JA @ phi_ddot + feedback(U["r_a_dot"] - JA @ phi_dot)
        JA = JA + ctx.dt * residual @ pinv_v
    applied = ca.if_else(nrm2 > P["phi_dot_min"] ** 2, 1, 0)
    return ca.if_else(ctx.probing.starting, ctx.probing.J_probe, JA), ca.DM.zeros(0, 1), applied


def sampled_znd_state(m: int, n: int) -> dict[str, int]:
    """Sizes of the own state of :func:`sampled_znd_estimator`: the rates of the previous
    sample (``est_phi_dot_prev``, ``est_r_a_dot_prev``) and the running peak ``est_peak`` of
    ``|phi_dot|`` since the start of control."""
    return {"est_phi_dot_prev": n, "est_r_a_dot_prev": m, "est_peak": 1}


def sampled_znd_estimator(ctx: StepContext, feedback: Callable[[ca.SX], ca.SX],
                          mu_rel: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Eq. (15) on sampled data: accelerations as differences of the sampled rates, and the
    pseudo-inverse of ``phi_dot`` damped relative to the motion's own peak rate.

    Parameters
    ----------
    ctx : StepContext
        The step's symbolic data; its method carries :func:`sampled_znd_state` as own state.
    feedback : callable
        ``feedback(eps)`` of ``eps = r_a_dot - J_A phi_dot`` (m/s, eq. 12); ``nu_s H(eps)``
        for eq. (15).
    mu_rel : SX
        Damping ``mu`` of ``pinv(phi_dot)`` as a fraction of the peak ``|phi_dot|`` of the
        motion so far (1; the PTCZD block's default is 0.01: the update runs at half gain
        below 1 % of the peak rate).

    Returns
    -------
    J_ctrl : SX
        The probed J_A(0) on the first control step, else the estimate after ``substeps``
        explicit Euler sub-steps.
    extra_next : SX
        The next values of the :func:`sampled_znd_state` entries.
    applied : SX
        1 when the update law was applied (``|phi_dot| > phi_dot_min`` and ``phi_dot != 0``),
        else 0.

    Notes
    -----
    With ``v = phi_dot``, ``a = phi_ddot``, ``y = r_a_dot`` and ``E = J - J_A`` on a plant
    ``y = J v``, eq. (15) is ``J_A' = (y' - J_A a + nu_s H(eps)) pinv(v)``: it sets
    ``J_A' v`` so that ``eps = E v`` obeys ``eps' = -nu_s H(eps)``, *provided* ``a`` and
    ``y'`` are the derivatives of the ``v`` and ``y`` the estimator sees. Two things break
    that on sampled data.

    1. **Aliased accelerations.** The motors follow a zero-order-held command; within each
       period their acceleration swings about its mean, and its sample at the period's
       boundary is biased. On the CTR point-to-point task the sampled ``phi_ddot`` is about
       ``-30 phi_dot`` while ``Delta phi_dot / h`` is ten to thirty times smaller. The plant's
       ``r_a_ddot = J a + ...`` carries the same bias, so the data are consistent with each
       other but not with the rates: the term ``(y' - J_A a) pinv(v)`` then contributes
       ``d(E v)/dt = -(a . v / |v|^2) E v`` that no change of ``v`` cancels, a positive
       feedback of rate ``-a . v / |v|^2`` (about 30 1/s while the motion decelerates) on the
       error along ``v``. ``nu_s H`` must outrun it; with ``nu_s = 1 / t_c = 0.2 1/s``
       (Sec. III-D) it does not, and the CTR run diverges at 2 s. At the sampling rate the
       derivative of a sampled signal is its difference quotient (the ripple inside a period
       folds onto low frequencies: aliasing, Astrom and Wittenmark, *Computer-Controlled
       Systems*), so here ``a = (v_k - v_{k-1}) / h`` and ``y' = (y_k - y_{k-1}) / h``; the
       term is then the change of ``eps`` that the change of ``v`` caused over the last
       period (0 on the first control step, when the IK starts from rest). The price is a
       lag of half a period: negligible at 1 kHz (Table I and the CTR circle tracked as well
       or better), felt at 10 Hz, where the Cosserat push test's largest error after t_c grew
       from 27 to 49 mm (now at the release of the push).
    2. **Rest.** With ``pinv(v) = v^T / |v|^2`` the update along the unexcited directions is
       ``E (a_perp / |v|) h`` per period, the angle ``v`` turns in that period: as the motion
       comes to rest (``|v| -> 0``, ``a`` finite) that angle, and with it the per-step
       growth ``sqrt(1 + angle^2)`` of ``||E||``, is unbounded, and a finite-time activation
       turns rounding-level ``eps`` into updates of order ``|eps|^(2p-1) / |v|``. The
       normalised, regularised inverse ``pinv(v) = v^T / (|v|^2 + mu^2)`` of the normalised
       gradient and NLMS laws (Ioannou and Sun, *Robust Adaptive Control*, 1996: the
       normalisation ``m_s^2 = 1 + alpha phi^T phi`` of the gradient law; Haykin, *Adaptive
       Filter Theory*: the NLMS step ``mu / (delta + |u|^2)``) bounds the turn gain by
       ``|Delta v| / (2 mu)`` and the feedback term by ``nu_s H(|E| |v|) |v| / mu^2``, both
       -> 0 as ``v -> 0``: the update law stays on at rest and fades with the excitation.
       ``mu`` is tied to the excitation, ``mu = mu_rel max_{s <= t} |v(s)|``: scale-free in
       the actuator units and, with ``mu_rel = 0.01``, far below the rates of the motion
       itself (the gain ``|v|^2 / (|v|^2 + mu^2)`` is 0.99 at a tenth of the peak rate).
       The damping also scales the term of item 1, which must cancel the change of ``v``
       exactly: with ``mu_rel = 0.05`` (gain 0.8 at a tenth of the peak) the noise-free CDR
       Lissajous and CTR circle tasks (``nu_s = 1``) tracked 5 and 9 times worse than
       with 0.01, which tracks as well as no damping at all.

    ``phi_dot_min`` still gates the update (``pinv(v) = 0`` for ``|v| <= phi_dot_min``): a
    switch to freeze the estimator on purpose (0, no gate, is the PTCZD block's default).
    """
    X, U, P = ctx.X, ctx.U, ctx.P
    v, y = ctx.phi_dot_e, U["r_a_dot"]
    first = ctx.probing.starting
    dv = ca.if_else(first, ca.DM.zeros(ctx.n), v - X["est_phi_dot_prev"])
    dy = ca.if_else(first, ca.DM.zeros(ctx.m), y - X["est_r_a_dot_prev"])
    nrm2 = ca.dot(v, v)
    peak = ca.fmax(ca.if_else(first, 0, X["est_peak"]), ca.sqrt(nrm2))
    denom = nrm2 + (mu_rel * peak) ** 2
    applied = ca.logic_and(nrm2 > P["phi_dot_min"] ** 2, denom > 0)
    pinv_v = ca.if_else(applied, v / ca.fmax(denom, 1e-300), ca.DM.zeros(ctx.n)).T
    JA = ctx.J_A
    for _ in range(ctx.substeps):
        residual = (dy - JA @ dv) / ctx.h + feedback(y - JA @ v)
        JA = JA + ctx.dt * residual @ pinv_v
    ctrl = ctx.probing.controlling
    extra_next = ca.vertcat(ca.if_else(ctrl, v, ca.DM.zeros(ctx.n)),
                            ca.if_else(ctrl, y, ca.DM.zeros(ctx.m)),
                            ca.if_else(ctrl, peak, 0))
    return ca.if_else(first, ctx.probing.J_probe, JA), extra_next, ca.if_else(applied, 1, 0)


def assemble(method: Method, params: SharedParams, m: int, n: int, substeps: int) -> Block:
    """The :class:`~ptczd_cosim.blocks.base.Block` of a controller on this interface.

    Parameters
    ----------
    method : Method
        The method's description.
    params : SharedParams
        The method's parameters (start values of the block's tunable parameters);
        ``params.m`` and ``params.n`` must be ``m`` and ``n``.
    m, n : int
        Task-space dimension and number of actuators.
    substeps : int
        Sub-steps per communication step of the estimator and of the IK solver (RK4), >= 1.

    Returns
    -------
    Block
        Named ``method.name``: the probing phase, then each step the method's estimator and
        the shared IK step with the method's feedback law (module docstring). Default step
        1 ms, default stop ``probing_duration + t_conv + 1`` s.
    """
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

    pr = _probing_step(t, h, X, U, P, J_A, m, n)
    e = U["r_d"] - U["r_a"]
    nu_c, phi_k, phi_dot_k, phi_ddot_k, rdd = _control_start(
        X, U, P, pr, method.gain(P, e), m, n)
    dt = h / substeps
    ctx = StepContext(t, h, dt, X, U, P, J_A, pr, phi_k, phi_dot_k, phi_ddot_k,
                      *_actuator_signals(U, P, X["phi"], phi_dot_k, phi_ddot_k),
                      m=m, n=n, substeps=substeps)
    J_ctrl, extra_next, applied = method.estimator(ctx)
    phi, phi_dot_next = _ik_step(U, P, J_ctrl, phi_k, rdd, method.feedback(P, nu_c), h, dt,
                                 substeps)
    dphi, exc_rate, exc_amp = _excitation(t, h, U, P, X, pr, J_ctrl, n)
    phi = ca.fmin(ca.fmax(phi + dphi, P["phi_min"]), P["phi_max"])
    phi_dot_next = phi_dot_next + exc_rate
    x_next = ca.vertcat(
        _base_state_next(pr, X, U, h, phi, phi_dot_next, phi_dot_k, J_ctrl, applied, nu_c,
                         exc_amp, m, n),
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
        status_messages=status_messages(method.messages),
        default_step=1e-3,
        default_stop=probing_duration(n, params.probe_settle) + params.t_conv + 1.0,
        metadata={"m": m, "n": n, "substeps": substeps, **method.metadata},
    )
