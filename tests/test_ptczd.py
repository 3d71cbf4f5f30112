"""The PTCZD core (eq. 2, 8, 21) against independent evaluations."""

import casadi as ca
import mpmath
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from ptczd_cosim import ptczd

# Relative error allowed between the double-precision activation and a 50-digit evaluation of
# the same formula: exp() of arguments up to ~66 (|z| = 3) amplifies the rounding of its argument
# by the argument itself, 66 * 2.2e-16 ~ 1.5e-14, so 1e-13 leaves a factor ~7 of margin.
ACTIVATION_RTOL = 1e-13
# The adaptive integration is asked for rtol 1e-10; over the trajectory the global error may grow
# to a few hundred local errors, so it must follow the exact solution to 1e-8 relative.
IVP_RTOL = 1e-10
TRAJECTORY_RTOL = 1e-8
# Convergence at t_c: eq. (8) with nu set from t_c gives t_s = t_c exactly; |t_reach - t_c| <=
# 1e-6 t_c is a hundred times the detection error below and far above the integrator's 1e-10.
# Reaching is detected at |xi| <= 1e-40, from where the exact remaining time is
# 1 - exp(-(1e-80)^0.1) ~ 1e-8 t_c for p = 0.9.
REACH_RTOL = 1e-6
REACHED = 1e-40

P = 0.9
XI0 = [s * v for v in (1e-6, 1e-3, 0.1, 0.5, 1.0, 2.0, 3.0) for s in (1, -1)]
T_CONV = [0.1, 1.0, 5.0]


def reference_activation(z: float, p: float) -> float:
    """Eq. (2) transcribed again, evaluated with 50 significant digits."""
    with mpmath.workdps(50):
        z, p = mpmath.mpf(z), mpmath.mpf(p)
        if z == 0:
            return 0.0
        a = abs(z)
        num = mpmath.exp(a ** (2 - 2 * p) + a ** (2 + 2 * p)) * a ** (2 * p - 1) * mpmath.sign(z)
        return float(num / (2 * (1 - p + (1 + p) * a ** (4 * p))))


@pytest.mark.parametrize("p", [0.51, 0.7, 0.9, 0.99])
def test_activation_matches_independent_evaluation(p):
    z = np.concatenate(
        [-np.logspace(-12, np.log10(3), 300), [0.0], np.logspace(-12, np.log10(3), 300)]
    )
    got = ptczd.activation(z, p)
    want = np.array([reference_activation(v, p) for v in z])
    nz = want != 0
    assert np.all(got[~nz] == 0)
    np.testing.assert_allclose(got[nz], want[nz], rtol=ACTIVATION_RTOL, atol=0)


def test_activation_zero_and_finite_in_generated_code():
    z, p = ca.SX.sym("z"), ca.SX.sym("p")
    f = ca.Function("H", [z, p], [ptczd.activation(z, p)])
    assert float(f(0.0, 0.9)) == 0.0
    # the same expression compiled from generated C
    import os
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("ptczd_h.c", {"with_header": False})
        cg.add(f)
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            cg.generate()
            subprocess.run(
                ["gcc", "-O2", "-shared", "-fPIC", "ptczd_h.c", "-o", "h.so", "-lm"], check=True
            )
            fc = ca.external("H", os.path.join(tmp, "h.so"))
        finally:
            os.chdir(cwd)
        for v in [0.0, -0.0, 1e-300, -1e-300, 1e-12, 0.5, 3.0, -3.0]:
            out = float(fc(v, 0.9))
            assert np.isfinite(out)
            assert out == pytest.approx(reference_activation(v, 0.9), rel=ACTIVATION_RTOL, abs=0)


@given(st.floats(-3, 3, allow_nan=False), st.floats(0.501, 0.999))
def test_activation_odd_with_sign_of_z(z, p):
    hz = ptczd.activation(z, p)
    assert ptczd.activation(-z, p) == -hz
    assert np.sign(hz) == np.sign(z)


def test_activation_symbolic_types():
    for sym in (ca.SX, ca.MX):
        z = sym.sym("z", 3)
        f = ca.Function("f", [z], [ptczd.activation(z, 0.9)])
        np.testing.assert_allclose(
            np.asarray(f([0.1, -0.2, 0.0])).ravel(),
            ptczd.activation([0.1, -0.2, 0.0], 0.9),
            rtol=1e-15,
        )


def _grid():
    """Every t_c of T_CONV against every xi0 of XI0 (tiny to large, both signs); t_c = 1 s with
    a few negative starts runs by default, the rest is slow
    (a Radau integration to 1e-40 takes ~3 s; t_c only rescales time)."""
    for t_conv in T_CONV:
        for xi0 in XI0:
            fast = t_conv == 1.0 and (xi0 > 0 or xi0 in (-1e-3, -3.0))
            yield pytest.param(xi0, t_conv, marks=() if fast else pytest.mark.slow)


@pytest.mark.parametrize("xi0, t_conv", list(_grid()))
def test_integration_follows_exact_trajectory_and_settles_at_t_conv(xi0, t_conv):
    """Radau (rtol 1e-10, analytic Jacobian of the project's H by CasADi AD) against eq. (8).

    An explicit method (DOP853) at the same rtol misses 1e-8 by a factor 2: the solution ends
    like (t_s - t)^5, so a time shift dt of the numerical solution shows as a relative error
    5 dt / (t_s - t), which the implicit method keeps 1000 times smaller.
    """
    nu = ptczd.convergence_speed(xi0, P, t_conv)
    assert ptczd.settling_time(xi0, P, nu) == pytest.approx(t_conv, rel=1e-14)
    z = ca.SX.sym("z")
    h_fun = ca.Function("H", [z], [ptczd.activation(z, P)])
    dh_fun = ca.Function("dH", [z], [ca.jacobian(ptczd.activation(z, P), z)])
    # trial points of rejected steps may leave [-|xi0|, |xi0|], where the solution never goes;
    # clipping them to |z| <= 5 keeps H finite without changing the ODE on the solution
    clip = max(abs(xi0), 5.0)

    def rhs(_t, y):
        return [-nu * float(h_fun(np.clip(y[0], -clip, clip)))]

    def jac(_t, y):
        return [[-nu * float(dh_fun(np.clip(y[0], -clip, clip))) if y[0] != 0 else 0.0]]

    def reached(_t, y):
        return abs(y[0]) - REACHED

    reached.terminal = True
    first = min(1e-3 * abs(xi0) / (nu * abs(ptczd.activation(xi0, P))), 1e-3 * t_conv)
    sol = solve_ivp(
        rhs,
        (0, 2 * t_conv),
        [xi0],
        method="Radau",
        rtol=IVP_RTOL,
        atol=1e-300,
        jac=jac,
        first_step=first,
        events=reached,
    )
    assert sol.status == 1, sol.message
    t_reach = sol.t_events[0][0]
    assert abs(t_reach - t_conv) <= REACH_RTOL * t_conv
    keep = np.abs(sol.y[0]) > 1e-6
    exact = ptczd.exact_trajectory(sol.t[keep], xi0, P, nu)
    np.testing.assert_allclose(sol.y[0][keep], exact, rtol=TRAJECTORY_RTOL, atol=0)


def test_zero_stays_zero():
    nu = ptczd.convergence_speed(0.5, P, 1.0)
    sol = solve_ivp(lambda _t, y: -nu * ptczd.activation(y, P), (0, 2), [0.0], rtol=IVP_RTOL)
    assert np.all(sol.y == 0)
    assert np.all(ptczd.exact_trajectory(np.linspace(0, 2, 5), 0.0, P, nu) == 0)
    assert ptczd.settling_time(0.0, P, nu) == 0.0
    assert ptczd.convergence_speed(0.0, P, 1.0) == 0.0


def test_exact_trajectory_is_zero_after_settling_and_monotone_before():
    nu = ptczd.convergence_speed(0.3, P, 1.0)
    t = np.linspace(0, 1.5, 301)
    xi = ptczd.exact_trajectory(t, 0.3, P, nu)
    assert np.all(xi[t >= 1.0] == 0)
    assert np.all(np.diff(xi[t < 1.0]) < 0)
    assert xi[0] == pytest.approx(0.3, rel=1e-15)


@pytest.mark.parametrize("p", [0.51, 0.75, 0.9, 0.999])
@pytest.mark.parametrize("s", [1e-200, 1e-30, 1e-5, 0.3, 1.0, 7.0, 1e5, 1e150])
def test_s_inversion_full_precision(p, s):
    L = float(ptczd._invert_s(ca.DM(s), p))
    if L < np.finfo(float).tiny:  # the root is below the normal doubles: it must be 0 or tiny
        assert L ** (1 - p) <= s * (1 + 1e-12)
        return
    # a bracketing solver on the same equation, in 50-digit arithmetic
    with mpmath.workdps(50):
        ref = mpmath.findroot(
            lambda y: (
                mpmath.log(mpmath.e ** ((1 - p) * y) + mpmath.e ** ((1 + p) * y)) - mpmath.log(s)
            ),
            (mpmath.log(L) - 1, mpmath.log(L) + 1),
            solver="anderson",
        )
        ref_L = float(mpmath.e**ref)
    # Newton works on y = log L, whose rounding is eps |y|; that is the relative precision of L
    # a double-precision log-space method can have (4 eps for the remaining operations)
    assert L == pytest.approx(ref_L, rel=np.finfo(float).eps * (4 + abs(np.log(ref_L))))


def test_convergence_speed_vector_uses_largest_error():
    e0 = np.array([0.01, -0.2, 0.05])
    assert ptczd.convergence_speed(e0, P, 2.0) == ptczd.convergence_speed(0.2, P, 2.0)
    e = ca.SX.sym("e", 3)
    f = ca.Function("nu", [e], [ptczd.convergence_speed(e, P, 2.0)])
    assert float(f(e0)) == pytest.approx(ptczd.convergence_speed(0.2, P, 2.0), rel=1e-15)
    # every component settles no later than t_c with the shared speed (eq. 21)
    nu = ptczd.convergence_speed(e0, P, 2.0)
    assert np.all(ptczd.settling_time(e0, P, nu) <= 2.0 * (1 + 1e-15))


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: ptczd.activation(0.1, 0.5), r"p = 0.5; expected 0.5 < p < 1"),
        (lambda: ptczd.activation(0.1, 1.2), r"p = 1.2"),
        (lambda: ptczd.activation(float("nan"), 0.9), r"z contains nan"),
        (lambda: ptczd.activation([0.1, float("inf")], 0.9), r"z contains inf"),
        (
            lambda: ptczd.convergence_speed(0.1, 0.9, 0.0),
            r"t_conv = 0.0; expected a finite number > 0 s",
        ),
        (lambda: ptczd.convergence_speed(0.1, 0.9, -1), r"t_conv = -1"),
        (lambda: ptczd.convergence_speed(float("inf"), 0.9, 1), r"xi0 contains inf"),
        (lambda: ptczd.settling_time(0.1, 0.9, 0), r"nu = 0"),
        (lambda: ptczd.exact_trajectory(-1.0, 0.1, 0.9, 1.0), r"t contains -1.0"),
        (lambda: ptczd.exact_trajectory(1.0, 0.1, float("nan"), 1.0), r"p = nan"),
    ],
)
def test_bad_arguments_raise(call, match):
    with pytest.raises(ValueError, match=match):
        call()
