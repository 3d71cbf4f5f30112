"""Sensor block: the generator against integer arithmetic and Park and Miller's check value,
the noise statistics and modulation, the differentiators against python-control."""

from __future__ import annotations

import math

import casadi as ca
import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ptczd_cosim.blocks.sensor import (
    LCG_MODULUS,
    UNIFORMS_PER_STEP,
    SensorParams,
    build_sensor,
    differentiator_model,
    differentiator_transition,
    lcg_next,
    standard_normals,
)
from ptczd_cosim.errors import ModelError

#: Park and Miller (1988), Commun. ACM 31(10), p. 1195: from seed 1 the 10 000th value of the
#: minimal standard generator is 1043618065.
PARK_MILLER_CHECK = 1043618065
#: 4 standard errors of a sample mean / variance of N standard normals (the run is seeded, so
#: the check is deterministic; 4 SE keeps it from depending on a lucky seed)
N_SIGMA = 4.0
#: numpy and CasADi's VM evaluate the same libm functions in the same order
RTOL_SAME_OPS = 1e-14
#: scipy's expm (Pade) vs the closed form of expm for a nilpotent shift
RTOL_EXPM = 1e-12
#: 0.06 m/s amplitude x (3 rad/s x 2 ms)^2 / 24 ~ 1e-7 m/s: the hold's gain, left out above
ATOL_HOLD = 1e-6


def _int_lcg(s: int) -> int:
    return (16807 * s) % 2147483647


def test_lcg_is_exact_and_meets_the_park_miller_check():
    s = ca.SX.sym("s")
    step = ca.Function("step", [s], [lcg_next(s)])
    v_double, v_int = 1.0, 1
    for _ in range(10_000):
        v_double = float(step(v_double))
        v_int = _int_lcg(v_int)
        assert v_double == v_int
    assert v_int == PARK_MILLER_CHECK


@settings(max_examples=2000, deadline=None)
@given(st.integers(min_value=1, max_value=2147483646))
def test_lcg_step_is_the_integer_remainder_everywhere(seed):
    """Over the generator's whole state range, and at its ends, one step is Python's exact
    integer ``(16807 s) mod (2^31 - 1)`` and ``fmod``'s double (the form the FMUs used before)."""
    s = ca.SX.sym("s")
    step = ca.Function("step", [s], [lcg_next(s)])
    for v in (seed, 1, 2147483646, 127773, 127773 * 16807 % 2147483647):
        assert float(step(float(v))) == _int_lcg(v) == math.fmod(16807.0 * v, 2147483647.0)


def test_block_state_carries_the_generator():
    """After k steps the block's generator state is the (10 k)-th Park-Miller value."""
    block = build_sensor(SensorParams(seed=4711))
    _, _, x = block.simulate(None, 1e-3, 7)
    s = 4711
    for k in range(8):
        assert x[k, 0] == s
        for _ in range(UNIFORMS_PER_STEP):
            s = _int_lcg(s)


def test_box_muller_against_python():
    s = ca.SX.sym("s")
    f = ca.Function("normals", [s], list(standard_normals(s)))
    n, s_next = (np.asarray(v, dtype=float).ravel() for v in f(123.0))
    state, v = 123, []
    for _ in range(UNIFORMS_PER_STEP):
        state = _int_lcg(state)
        v.append(state / 2147483647)
    ref = []
    for j in range(0, UNIFORMS_PER_STEP, 2):
        rad = math.sqrt(-2 * math.log(v[j]))
        ref += [rad * math.cos(2 * math.pi * v[j + 1]), rad * math.sin(2 * math.pi * v[j + 1])]
    np.testing.assert_allclose(n, ref[:9], rtol=RTOL_SAME_OPS)
    assert s_next[0] == state


def _run(params: SensorParams, u: np.ndarray, h: float = 1e-3):
    block = build_sensor(params)
    return block.simulate(u[:-1] if len(u) > 1 else u, h, len(u) - 1)


def test_noise_statistics():
    n = 3000
    u = np.zeros((n + 1, 9))
    _, y, _ = _run(SensorParams(sigma_r=1.0, sigma_r_dot=1.0, sigma_r_ddot=1.0, seed=2024), u)
    z = y.ravel()
    se_mean, se_var = 1 / math.sqrt(z.size), math.sqrt(2 / z.size)
    assert abs(z.mean()) < N_SIGMA * se_mean
    assert abs(z.var() - 1) < N_SIGMA * se_var
    # no correlation between consecutive samples of one channel
    c = np.corrcoef(y[:-1, 0], y[1:, 0])[0, 1]
    assert abs(c) < N_SIGMA / math.sqrt(n)


def test_zero_noise_is_the_identity_and_seeds_matter():
    rng = np.random.default_rng(0)
    u = rng.normal(size=(21, 9))
    _, y, _ = _run(SensorParams(), u)
    np.testing.assert_array_equal(y, np.vstack([u[:-1], u[-2]]))
    noisy = SensorParams(sigma_r=1e-3, sigma_r_dot=1e-3, sigma_r_ddot=1e-3)
    _, y1, _ = _run(noisy, u)
    _, y2, _ = _run(noisy, u)
    _, y3, _ = _run(SensorParams(sigma_r=1e-3, sigma_r_dot=1e-3, sigma_r_ddot=1e-3, seed=2), u)
    np.testing.assert_array_equal(y1, y2)
    assert np.all(y1 != y3)


def test_time_varying_noise_level():
    """Noise = (1 + depth sin(omega t)) x the unmodulated noise of the same seed."""
    u = np.zeros((501, 9))
    base = SensorParams(sigma_r=1.0, sigma_r_dot=2.0, sigma_r_ddot=3.0, seed=99)
    t, y0, _ = _run(base, u, h=0.01)
    mod = SensorParams(sigma_r=1.0, sigma_r_dot=2.0, sigma_r_ddot=3.0, seed=99, noise_depth=0.5,
                       noise_omega=0.8)
    _, y1, _ = _run(mod, u, h=0.01)
    level = 1 + 0.5 * np.sin(0.8 * t)
    np.testing.assert_allclose(y1, y0 * level[:, None], rtol=RTOL_SAME_OPS)


@pytest.mark.parametrize(("omega_f", "h"), [(50.0, 1e-3), (20.0, 0.01), (5.0, 0.3), (200.0, 2e-4)])
def test_transition_matrix_equals_python_control_c2d(omega_f, h):
    sysd = control.c2d(differentiator_model(omega_f), h, method="zoh")
    phi = np.asarray(differentiator_transition(omega_f, h), dtype=float)
    np.testing.assert_allclose(phi, sysd.A, rtol=RTOL_EXPM, atol=RTOL_EXPM * np.abs(sysd.A).max())
    # the block's update z+ = (u,0,0) + Phi (z - (u,0,0)) has input matrix (I - Phi) e1
    np.testing.assert_allclose((np.eye(3) - phi)[:, [0]], sysd.B, rtol=RTOL_EXPM,
                               atol=RTOL_EXPM * np.abs(sysd.B).max())


def test_differentiator_matches_discrete_python_control_response():
    """The block's rate and acceleration estimates equal python-control's discrete-time
    simulation of the c2d model, started at rest at the first measurement."""
    omega_f, h, n = 40.0, 2e-3, 600
    t = h * np.arange(n + 1)
    r1 = 0.1 + 0.02 * np.sin(3.0 * t) + 0.01 * t
    u = np.zeros((n + 1, 9))
    u[:, 0] = r1
    _, y, _ = _run(SensorParams(differentiator=1, omega_f=omega_f), u, h=h)
    sysd = control.c2d(differentiator_model(omega_f), h, method="zoh")
    resp = control.forced_response(sysd, T=t, U=r1, X0=[r1[0], 0.0, 0.0])
    z = np.asarray(resp.outputs)
    scale = np.abs(z).max(axis=1)
    np.testing.assert_allclose(y[:, 3], z[1], rtol=0, atol=1e-10 * scale[1])
    np.testing.assert_allclose(y[:, 6], z[2], rtol=0, atol=1e-10 * scale[2])
    # physically: after the transient the rate estimate is the true rate through H0(j w)
    # (gain (1 + (w/omega_f)^2)^(-3/2), phase -3 atan(w/omega_f)), delayed by the hold's h/2;
    # what is left is the hold's sinc gain, 1 - (w h)^2/24 ~ 1 - 1.5e-6
    w = 3.0
    gain, lag = (1 + (w / omega_f) ** 2) ** -1.5, 3 * math.atan(w / omega_f)
    late = t > 1.0
    expected = 0.01 + 0.06 * gain * np.cos(w * (t - h / 2) - lag)
    np.testing.assert_allclose(y[late, 3], expected[late], rtol=0, atol=ATOL_HOLD)


def test_differentiator_bandwidth_from_python_control():
    """|H0(j omega_f)| = 2^(-3/2) for the triple pole; |H1| = omega |H0|."""
    sys = differentiator_model(10.0)
    resp = control.frequency_response(sys, omega=np.array([0.1, 10.0]))
    assert np.array_equal(resp.omega, [0.1, 10.0])
    mag = np.abs(np.asarray(resp.complex)).reshape(3, 2)
    assert mag[0, 1] == pytest.approx(2 ** -1.5, rel=1e-12)
    assert mag[1, 0] == pytest.approx(0.1 * mag[0, 0], rel=1e-12)
    assert mag[2, 1] == pytest.approx(100.0 * mag[0, 1], rel=1e-12)


def test_constant_input_gives_zero_rate_estimate():
    u = np.tile([0.3, -0.1, 0.2, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0], (51, 1))
    _, y, x = _run(SensorParams(differentiator=1), u)
    np.testing.assert_array_equal(y[:, 3:9], 0.0)
    np.testing.assert_array_equal(x[1:, 1], 0.3)  # filter position starts at the measurement


def test_bad_parameters():
    block = build_sensor()
    with pytest.raises(ModelError, match="differentiator must be 0 or 1"):
        block.simulate(None, 1e-3, 2, parameters={"differentiator": 0.5})
    with pytest.raises(ModelError, match="seed an integer"):
        block.simulate(None, 1e-3, 2, parameters={"seed": 10.5})
    with pytest.raises(ValueError, match="seed"):
        SensorParams(seed=0)
    with pytest.raises(ValueError, match="noise_depth"):
        SensorParams(noise_depth=1.5)
    with pytest.raises(ValueError, match="omega_f"):
        differentiator_model(-1.0)
    with pytest.raises(ValueError, match="expected <= 2147483646"):
        block.parameter_vector({"seed": LCG_MODULUS})
