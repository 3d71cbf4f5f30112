"""Symbolic identities of ptczd_cosim.verify.symbolic, re-checked by independent paths."""

from fractions import Fraction

import mpmath
import numpy as np
import pytest
import sympy as sp

from ptczd_cosim import ptczd
from ptczd_cosim.verify import symbolic
from ptczd_cosim.verify.bridge import sx_function, to_arb, to_sympy

# 40-digit numerical differentiation of the project's H (mpmath.diff, Richardson extrapolation)
# agrees with the exact derivative to far better than 1e-25 relative; 1e-25 keeps ample margin.
DIFF_RTOL = mpmath.mpf("1e-25")
# exp(-S(xi(t)^2)) from the double-precision exact trajectory is linear in t up to rounding of S
# (about 1e-15 times S, S <= 2 here) amplified by the Newton inversion: 1e-12 absolute is safe.
LINEAR_ATOL = 1e-12

Z_SAMPLES = ["0.01", "0.2", "0.34", "0.6", "1.3"]
P_SAMPLES = [Fraction(51, 100), Fraction(2, 3), Fraction(9, 10), Fraction(99, 100)]


def _mp_eval(expr, z, p):
    f = sp.lambdify(symbolic.sympy_symbols()[:2], expr, "mpmath")
    return f(z, p)


@pytest.mark.parametrize("p", P_SAMPLES)
def test_eq24_against_numerical_derivative(p):
    """dH/dz of the project's H by 40-digit numerical differentiation equals eq. (24)."""
    z_sym, p_sym, _, _ = symbolic.sympy_symbols()
    H = symbolic.project_activation(z_sym, p_sym)
    rhs = symbolic.paper_dH_eq24(z_sym, p_sym)
    with mpmath.workdps(40):
        pm = mpmath.mpf(p.numerator) / p.denominator
        for zs in Z_SAMPLES:
            z0 = mpmath.mpf(zs)
            d_num = mpmath.diff(lambda x: _mp_eval(H, x, pm), z0)
            d_eq = _mp_eval(rhs, z0, pm)
            assert abs(d_num - d_eq) <= DIFF_RTOL * abs(d_eq)


def test_bridge_sympy_and_arb_agree_with_casadi():
    """The bridge's sympy expression and arb ball both reproduce CasADi's own evaluation."""
    f = sx_function(ptczd.activation, 2)
    z_sym, p_sym, _, _ = symbolic.sympy_symbols()
    expr = to_sympy(f, [z_sym, p_sym])
    from flint import arb

    for z in (0.05, 0.4, 1.1):
        ref = float(f(z, 0.9))
        assert float(expr.subs({z_sym: sp.Float(z, 30), p_sym: sp.Float(0.9, 30)})) == \
            pytest.approx(ref, rel=1e-14)
        ball = to_arb(f, [arb(z), arb(0.9)])
        assert ball.contains(arb(ref)) or abs(float(ball.mid()) - ref) <= 1e-14 * abs(ref)


@pytest.mark.parametrize("check", [
    symbolic.check_eq2_transcription,
    lambda: symbolic.check_eq24(Fraction(9, 10)),
    lambda: symbolic.check_eq24(Fraction(2, 3)),
    lambda: symbolic.check_theorem1(Fraction(9, 10)),
    symbolic.check_settling_monotone,
    symbolic.check_zH_positive_symbolic,
])
def test_symbolic_checks_hold(check):
    c = check()
    assert c.holds, c.detail


def test_exp_minus_S_is_linear_along_exact_trajectory():
    """Second path to Theorem 1: exp(-S(xi(t)^2)) from the exact solution rises with slope nu."""
    p, t_c = 0.9, 1.0
    for xi0 in (0.3, -0.45):
        nu = ptczd.convergence_speed(xi0, p, t_c)
        t = np.linspace(0.0, 0.9 * t_c, 19)
        xi = ptczd.exact_trajectory(t, xi0, p, nu)
        s = np.asarray(ptczd.lyapunov_exponent_sum(xi, p))
        expected = np.exp(-ptczd.lyapunov_exponent_sum(xi0, p)) + nu * t
        np.testing.assert_allclose(np.exp(-s), expected, rtol=0, atol=LINEAR_ATOL)


def test_settling_time_increases_numerically():
    """Independent of sympy: t_s on a grid of |xi0| increases strictly, and is even."""
    xi = np.linspace(1e-3, 2.0, 400)
    t_s = ptczd.settling_time(xi, 0.9, 1.0)
    assert np.all(np.diff(t_s) > 0)
    np.testing.assert_array_equal(t_s, ptczd.settling_time(-xi, 0.9, 1.0))


# ----------------------------------------------------------------------------- false claims
def _wrong_H(z, p):
    """Eq. (2) with (1 + p) in the denominator replaced by (1 - p): a wrong activation."""
    az = sp.Abs(z)
    return (sp.exp(az ** (2 - 2 * p) + az ** (2 + 2 * p)) * az ** (2 * p - 1) * sp.sign(z)
            / (2 * (1 - p + (1 - p) * az ** (4 * p))))


def test_wrong_activation_fails_eq24_and_eq2(monkeypatch):
    monkeypatch.setattr(symbolic, "project_activation", _wrong_H)
    assert not symbolic.check_eq24(Fraction(9, 10)).holds
    assert not symbolic.check_eq2_transcription().holds
    assert not symbolic.check_theorem1(Fraction(9, 10)).holds


def test_negated_activation_fails_sign_check(monkeypatch):
    monkeypatch.setattr(symbolic, "project_activation", lambda z, p: -_wrong_H(z, p))
    assert not symbolic.check_zH_positive_symbolic().holds


def test_exact_rational_decision_detects_a_wrong_eq24():
    """The exact rational-p procedure says 'not zero' for eq. (24) with a wrong constant."""
    z, p, _, _ = symbolic.sympy_symbols()
    H = symbolic.project_activation(z, p)
    wrong = sp.diff(H, z) - 2 * symbolic.paper_dH_eq24(z, p)  # factor 2 too many
    s_arg = z ** (2 - 2 * p) + z ** (2 + 2 * p)
    assert not symbolic._is_zero_rational_p(wrong, z, p, sp.Rational(9, 10), s_arg)
    right = sp.diff(H, z) - symbolic.paper_dH_eq24(z, p)
    assert symbolic._is_zero_rational_p(right, z, p, sp.Rational(9, 10), s_arg)


@pytest.mark.parametrize("bad", [0.5, 1.0, 1.5, "x"])
def test_bad_p_raises(bad):
    with pytest.raises(ValueError, match="p ="):
        symbolic.check_eq24(bad)


def test_eq24_large_denominator_falls_back_to_reference_p():
    """A p with a large denominator is covered by the symbolic-p proof plus p = 9/10 exactly."""
    c = symbolic.check_eq24(Fraction(6407911436508, 10**13))
    assert c.holds
    assert c.data["p_exact"] == "9/10"
