"""The sensor block: additive measurement noise and optional low-pass differentiators.

The paper measures the end-effector position with a tracker and estimates its velocity and
acceleration with low-pass filters (Section V-A); its comparison (Table I) adds time-varying
noise. This block models both:

* **Noise.** CasADi has no random numbers, so the block carries its own generator in its state:
  the Park–Miller "minimal standard" Lehmer generator ``s <- 16807 s mod (2^31 - 1)``
  (Park and Miller, Commun. ACM 31(10):1192–1201, 1988). Every product is below 2^53, so
  the remainder is computed exactly in doubles (:func:`lcg_next`), and the FMU, CasADi and a
  Python integer reference give the same sequence bit for bit. Ten uniforms per step become
  nine standard normals by the Box–Muller transform. The standard deviation may vary slowly in time:
  ``sigma(t) = sigma (1 + depth sin(omega_mod t))`` ("time-varying noise").
* **Differentiators.** With ``differentiator = 1`` the rate and acceleration outputs come from
  a critically damped third-order low-pass filter of the *measured* position (triple pole at
  ``-omega_f``), ``H_k(s) = s^k omega_f^3 / (s + omega_f)^3`` for ``k = 0, 1, 2``;
  :func:`differentiator_model` gives it as a python-control state-space model. The block
  advances it by its exact zero-order-hold discretisation for any step ``h`` (closed form,
  see :func:`differentiator_transition`), so a variable communication step needs no re-design.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from .base import Block, Variable, vector_variables

__all__ = [
    "LCG_MULTIPLIER",
    "LCG_MODULUS",
    "UNIFORMS_PER_STEP",
    "SensorParams",
    "build_sensor",
    "lcg_next",
    "standard_normals",
    "differentiator_transition",
    "differentiator_model",
]

#: Park and Miller (1988), the "minimal standard" multiplier and modulus 2^31 - 1.
LCG_MULTIPLIER = 16807.0
LCG_MODULUS = 2147483647.0
#: uniforms drawn per communication step (five Box–Muller pairs give the nine normals needed)
UNIFORMS_PER_STEP = 10
_N_AXES = 3


@dataclass(frozen=True)
class SensorParams:
    """Start values of the sensor block's (tunable) parameters.

    Parameters
    ----------
    seed : int
        Generator seed in ``[1, 2^31 - 2]``.
    sigma_r, sigma_r_dot, sigma_r_ddot : float
        Noise standard deviations of position (m), rate (m/s) and acceleration (m/s2).
    noise_depth : float
        Relative depth of the slow sinusoidal modulation of the noise level, in [0, 1].
    noise_omega : float
        Angular frequency of that modulation, rad/s.
    differentiator : int
        0: rate and acceleration are the noisy inputs; 1: they come from the low-pass
        differentiator of the measured position.
    omega_f : float
        Differentiator bandwidth (the triple pole), rad/s.
    default_step, default_stop : float
        The FMU's default communication step and stop time, s.
    """

    seed: int = 12345
    sigma_r: float = 0.0
    sigma_r_dot: float = 0.0
    sigma_r_ddot: float = 0.0
    noise_depth: float = 0.0
    noise_omega: float = 0.0
    differentiator: int = 0
    omega_f: float = 50.0
    default_step: float = 1e-3
    default_stop: float = 10.0

    def __post_init__(self) -> None:
        if not (isinstance(self.seed, int) and 1 <= self.seed <= LCG_MODULUS - 1):
            raise ValueError(f"seed = {self.seed!r}; expected an integer in [1, 2147483646]")
        for name in ("sigma_r", "sigma_r_dot", "sigma_r_ddot", "noise_omega"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} = {v}; expected a finite value >= 0")
        if not 0 <= self.noise_depth <= 1:
            raise ValueError(f"noise_depth = {self.noise_depth}; expected a value in [0, 1]")
        if self.differentiator not in (0, 1):
            raise ValueError(f"differentiator = {self.differentiator!r}; expected 0 or 1")
        if not (math.isfinite(self.omega_f) and self.omega_f > 0):
            raise ValueError(f"omega_f = {self.omega_f}; expected a finite value > 0 rad/s")
        if not (self.default_step > 0 and self.default_stop > 0):
            raise ValueError("default_step and default_stop must be > 0 s")


def lcg_next(s):
    """One Park–Miller step ``16807 s mod (2^31 - 1)`` (exact in doubles; any CasADi type).

    For an integer ``0 <= s < m = 2^31 - 1``, ``x = 16807 s`` and ``q m`` are integers below
    2^53, so ``x - q m`` is exact, and ``q = floor(x / m)`` is the true quotient: ``x / m`` is
    at least ``1 / m`` (about 2^-31) from the next integer up, while the rounding of a quotient
    below 2^15 moves it by at most 2^-39. So this is the value ``fmod(x, m)`` gives, bit for
    bit, without glibc's fmod, whose bit-by-bit reduction was 8 % of a Monte Carlo run's CPU.
    """
    x = LCG_MULTIPLIER * s
    return x - ca.floor(x / LCG_MODULUS) * LCG_MODULUS


def standard_normals(s):
    """Nine standard normal numbers from the generator state ``s``, and the next state.

    Returns ``(n, s_next)`` with ``n`` a 9-vector (Box–Muller on ``UNIFORMS_PER_STEP``
    uniforms ``v_i = s_i / (2^31 - 1)`` in (0, 1)) and ``s_next`` the state after them.
    """
    v = []
    for _ in range(UNIFORMS_PER_STEP):
        s = lcg_next(s)
        v.append(s / LCG_MODULUS)
    n = []
    for j in range(0, UNIFORMS_PER_STEP, 2):
        rad = ca.sqrt(-2 * ca.log(v[j]))
        n += [rad * ca.cos(2 * math.pi * v[j + 1]), rad * ca.sin(2 * math.pi * v[j + 1])]
    return ca.vertcat(*n[: 3 * _N_AXES]), s


def differentiator_transition(omega_f, h):
    """Exact transition matrix ``Phi = expm(A h)`` of the differentiator (any CasADi type).

    Notes
    -----
    ``A`` is the companion matrix of ``(s + w)^3``, ``w = omega_f``; with ``N = A + w I``,
    ``N^3 = 0`` (Cayley–Hamilton), so ``expm(A h) = exp(-w h) (I + N h + N^2 h^2 / 2)``.
    The filter state ``z = (position, rate, acceleration)`` with the input ``u`` held over the
    step obeys ``z_next = (u, 0, 0) + Phi (z - (u, 0, 0))``, since ``(u, 0, 0)`` is the
    equilibrium for a constant input.
    """
    w = omega_f
    a = ca.vertcat(
        ca.horzcat(0, 1, 0),
        ca.horzcat(0, 0, 1),
        ca.horzcat(-w**3, -3 * w**2, -3 * w),
    )
    nil = a + w * ca.DM.eye(3)
    return ca.exp(-w * h) * (ca.DM.eye(3) + nil * h + ca.mtimes(nil, nil) * (h**2 / 2))


def differentiator_model(omega_f: float):
    """The differentiator as a python-control ``StateSpace`` (continuous time).

    Input: position; outputs: filtered position, rate and acceleration
    (``H_k(s) = s^k w^3 / (s + w)^3``, ``k = 0, 1, 2``, ``w = omega_f`` in rad/s).
    """
    import control  # the core does not need it at import time

    if not (math.isfinite(omega_f) and omega_f > 0):
        raise ValueError(f"omega_f = {omega_f}; expected a finite value > 0 rad/s")
    w = float(omega_f)
    a = [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-(w**3), -3 * w**2, -3 * w]]
    b = [[0.0], [0.0], [w**3]]
    sys = control.ss(a, b, [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]], [[0.0], [0.0], [0.0]])
    return sys


def _parameters(d: SensorParams) -> tuple[Variable, ...]:
    return (
        Variable("seed", "1", "noise generator seed (Park-Miller, integer)", float(d.seed),
                 min=1.0, max=LCG_MODULUS - 1),
        Variable("sigma_r", "m", "position noise standard deviation", d.sigma_r, min=0.0),
        Variable("sigma_r_dot", "m/s", "velocity noise standard deviation", d.sigma_r_dot,
                 min=0.0),
        Variable("sigma_r_ddot", "m/s2", "acceleration noise standard deviation",
                 d.sigma_r_ddot, min=0.0),
        Variable("noise_depth", "1", "relative depth of the noise-level modulation",
                 d.noise_depth, min=0.0, max=1.0),
        Variable("noise_omega", "rad/s", "angular frequency of the noise-level modulation",
                 d.noise_omega, min=0.0),
        Variable("differentiator", "1", "0: noisy rate/acceleration inputs; 1: low-pass "
                 "differentiators of the measured position", float(d.differentiator),
                 min=0.0, max=1.0),
        Variable("omega_f", "rad/s", "differentiator bandwidth (triple pole)", d.omega_f,
                 min=1e-6),
    )


def build_sensor(params: SensorParams | None = None) -> Block:
    """The sensor block ``sensor``: ``r, r_dot, r_ddot`` in, ``r_m, r_m_dot, r_m_ddot`` out.

    State: the generator state, the differentiator state (position, rate, acceleration per axis,
    axis-major) and a flag that is 0 until the first step, when the filter starts at rest at
    the first measurement.

    Parameters
    ----------
    params : SensorParams, optional
        Start values of the parameters (all tunable in the FMU).
    """
    d = params or SensorParams()
    parameters = _parameters(d)
    n_z = 3 * _N_AXES
    t, h = ca.SX.sym("t"), ca.SX.sym("h")
    x = ca.SX.sym("x", 1 + n_z + 1)
    u = ca.SX.sym("u", 9)
    p = ca.SX.sym("p", len(parameters))
    at = {v.name: p[i] for i, v in enumerate(parameters)}
    seed, diff_on, omega_f = at["seed"], at["differentiator"], at["omega_f"]
    s, z, primed = x[0], ca.reshape(x[1:1 + n_z], 3, _N_AXES), x[1 + n_z]
    r, r_dot, r_ddot = u[0:3], u[3:6], u[6:9]

    normals, s_next = standard_normals(s)
    level = 1 + at["noise_depth"] * ca.sin(at["noise_omega"] * t)
    r_m = r + level * at["sigma_r"] * normals[0:3]
    noisy_rate = r_dot + level * at["sigma_r_dot"] * normals[3:6]
    noisy_acc = r_ddot + level * at["sigma_r_ddot"] * normals[6:9]
    filtering = diff_on == 1
    y = ca.vertcat(
        r_m,
        ca.if_else(filtering, z[1, :].T, noisy_rate),
        ca.if_else(filtering, z[2, :].T, noisy_acc),
    )

    rest = ca.vertcat(r_m.T, ca.SX.zeros(2, _N_AXES))  # equilibrium for the held input
    z_from = ca.if_else(primed == 1, z, rest)
    z_next = rest + ca.mtimes(differentiator_transition(omega_f, h), z_from - rest)
    x_next = ca.vertcat(s_next, ca.reshape(z_next, n_z, 1), 1)

    x0 = ca.vertcat(ca.floor(seed), ca.SX.zeros(n_z), 0)
    ok = ca.logic_and(ca.logic_or(diff_on == 0, diff_on == 1), ca.floor(seed) == seed)
    state_names = ("lcg_state",
                   *(f"z_{q}[{i + 1}]" for i in range(_N_AXES)
                     for q in ("position", "rate", "acceleration")),
                   "filter_started")
    return Block(
        name="sensor",
        description="Measurement: additive (optionally time-varying) Gaussian noise from a "
        "seeded Park-Miller generator; optional low-pass differentiators for rate and "
        "acceleration",
        inputs=(
            *vector_variables("r", 3, "m", "true position"),
            *vector_variables("r_dot", 3, "m/s", "true velocity"),
            *vector_variables("r_ddot", 3, "m/s2", "true acceleration"),
        ),
        outputs=(
            *vector_variables("r_m", 3, "m", "measured position"),
            *vector_variables("r_m_dot", 3, "m/s", "measured or estimated velocity"),
            *vector_variables("r_m_ddot", 3, "m/s2", "measured or estimated acceleration"),
        ),
        parameters=parameters,
        state_names=state_names,
        init=ca.Function("init", [p], [x0]),
        output=ca.Function("output", [t, x, u, p], [y]),
        update=ca.Function("update", [t, h, x, u, p], [x_next]),
        status=ca.Function("status", [t, x, u, p], [ca.if_else(ok, 0, 1)]),
        status_messages=("differentiator must be 0 or 1 and seed an integer",),
        default_step=d.default_step,
        default_stop=d.default_stop,
        metadata={"params": d},
    )
