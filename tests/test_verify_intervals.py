"""Ball-arithmetic certificates of ptczd_cosim.verify.intervals, re-checked independently.

Root enclosures are re-verified by evaluating h directly from eq. (25) (not through the
z^(2p) h term form the certificate uses) in arb at twice the precision, and located with
mpmath's root finder at 40 digits; counterexamples are re-evaluated with the double-precision
activation and with a 50-digit transcription of eq. (2).
"""

from fractions import Fraction

import mpmath
import numpy as np
import pytest
from flint import arb, fmpq
from hypothesis import given
from hypothesis import strategies as st

from ptczd_cosim import ptczd
from ptczd_cosim.errors import VerificationError
from ptczd_cosim.verify import intervals as iv

#: Precision of the re-checks, bits: twice the certificates' 128.
RECHECK_PREC = 256
#: Widest root enclosure accepted: 1e-10, each root located to 10 decimals of z (the
#: certificates aim at 1e-11, ``intervals.DEFAULT_ROOT_TOL``).
ROOT_WIDTH = Fraction(1, 10**10)
#: Digits of the mpmath root finder used to locate roots independently.
MP_DPS = 40


def h_mp(z, p):
    """h(z, p) of eq. (25), transcribed again, in mpmath."""
    d = (1 - p) * z ** (1 - 2 * p) + (1 + p) * z ** (1 + 2 * p)
    return 2 * d**2 - (1 - p) * (1 - 2 * p) * z ** (-2 * p) - (1 + p) * (1 + 2 * p) * z ** (2 * p)


def H_mp(z, p):
    """Eq. (2) for z > 0, transcribed again, in mpmath."""
    return (mpmath.exp(z ** (2 - 2 * p) + z ** (2 + 2 * p)) * z ** (2 * p - 1)
            / (2 * (1 - p + (1 + p) * z ** (4 * p))))


@pytest.fixture(scope="module")
def signs_09():
    return iv.sign_set(0.9, Fraction(3, 2))


@pytest.fixture(scope="module")
def best():
    return iv.largest_delta()


def _recheck_sign_set(s, p):
    """Every root enclosure: width, sign change of h (eq. 25) at 256 bits, mpmath root inside."""
    assert s.segments[0].sign > 0  # h -> +inf at 0+
    with iv.precision(RECHECK_PREC):
        for seg in s.segments:
            if seg.right_is_root:
                r = seg.right
                assert r.width <= ROOT_WIDTH
                left, right = iv.h_point(r.lo, p), iv.h_point(r.hi, p)
                assert (left > 0 and right < 0) if seg.sign > 0 else (left < 0 and right > 0)
    pm = mpmath.mpf(p.numerator) / p.denominator if isinstance(p, Fraction) else None
    if pm is not None:
        with mpmath.workdps(MP_DPS):
            for r in s.roots:
                x = mpmath.findroot(lambda z: h_mp(z, pm), (r.lo + r.hi) / 2)
                assert mpmath.mpf(r.lo.numerator) / r.lo.denominator <= x
                assert x <= mpmath.mpf(r.hi.numerator) / r.hi.denominator


def test_sign_set_p09_roots_recheck(signs_09):
    assert [s.sign for s in signs_09.segments] == [1, -1, 1]
    _recheck_sign_set(signs_09, Fraction(9, 10))


def test_sign_set_p09_signs_between_roots(signs_09):
    """h sampled at 40 digits inside each segment has the certified sign (a cross-check)."""
    with mpmath.workdps(MP_DPS):
        for seg in signs_09.segments:
            a, b = float(seg.left.hi), float(seg.right.lo)
            for z in np.linspace(a, b, 50)[1:-1]:
                assert mpmath.sign(h_mp(mpmath.mpf(z), mpmath.mpf(9) / 10)) == seg.sign


def test_near_zero_lower_bound():
    """g = z^(2p) h on [0, 1e-6] has a certified lower bound near g(0) = (1-p)(2p-1) > 0."""
    p = Fraction(9, 10)
    with iv.precision(128):
        co = iv._coefficients(iv._arb(p))
        enc = iv._g_interval(Fraction(0), Fraction(1, 10**6), co)
        g0 = (1 - p) * (2 * p - 1)
        assert enc > 0
        assert enc.contains(arb(fmpq(g0.numerator, g0.denominator)))


@pytest.mark.parametrize("p", [Fraction(51, 100), Fraction(7, 10), Fraction(97, 100)])
def test_sign_set_other_p(p):
    s = iv.sign_set(p, Fraction(3, 2))
    _recheck_sign_set(s, p)


def test_monotone_claim_paper_false_with_counterexample():
    r = iv.monotone_claim(0.9, 0.5)
    assert not r.holds
    z1, z2, _, _ = r.counterexample
    assert 0 < z1 < z2 < Fraction(1, 2)
    # re-evaluate the counterexample: doubles through CasADi, and 50-digit eq. (2)
    assert ptczd.activation(float(z1), 0.9) > ptczd.activation(float(z2), 0.9)
    with mpmath.workdps(50):
        p = mpmath.mpf(9) / 10
        assert H_mp(mpmath.mpf(z1.numerator) / z1.denominator, p) > \
            H_mp(mpmath.mpf(z2.numerator) / z2.denominator, p)


def test_monotone_claim_true_and_false_either_side_of_first_root(signs_09):
    r1 = signs_09.roots[0]
    below = r1.lo - Fraction(1, 10**6)
    above = r1.hi + Fraction(1, 10**6)
    assert iv.monotone_claim(Fraction(9, 10), below).holds
    assert not iv.monotone_claim(Fraction(9, 10), above).holds
    assert iv.check_monotone_claim(0.9, 0.3).holds
    assert not iv.check_monotone_claim(0.9, 0.5).holds


def test_largest_delta_recheck(best):
    """delta* is the first root at p*, and p* is stationary: re-checked at 256 bits."""
    assert best.delta.width < Fraction(1, 10**30)
    assert best.p_star.width < Fraction(1, 10**30)
    pb_mid = (best.p_star.lo + best.p_star.hi) / 2
    d_mid = (best.delta.lo + best.delta.hi) / 2
    eps = Fraction(1, 10**12)
    with iv.precision(RECHECK_PREC):
        assert iv.h_point(d_mid - eps, pb_mid) > 0
        assert iv.h_point(d_mid + eps, pb_mid) < 0
        s = iv.sign_set(pb_mid, d_mid - eps)  # h > 0 on all of (0, delta* - eps]
        assert [seg.sign for seg in s.segments] == [1]
    # other p have h(delta*, p) < 0, i.e. a first root below delta* (mpmath at 40 digits)
    with mpmath.workdps(MP_DPS):
        d_star = mpmath.mpf(d_mid.numerator) / d_mid.denominator
        p_star = mpmath.mpf(pb_mid.numerator) / pb_mid.denominator
        for dp in ("-1e-4", "1e-4", "-0.1", "0.2", "0.35"):
            assert h_mp(d_star, p_star + mpmath.mpf(dp)) < 0


def test_largest_delta_scan_float(best):
    """A float scan of the first root over p never exceeds the certified delta*."""
    d_hi = float(best.delta.hi)
    for p in np.linspace(0.501, 0.999, 60):
        assert iv._float_funcs()[2](d_hi + 1e-9, float(p)) < 0


def test_paper_delta_any_p(best):
    assert not iv.check_paper_delta_any_p(Fraction(1, 2), best).holds
    assert iv.check_paper_delta_any_p(Fraction(2, 5), best).holds


def test_krawczyk_rejects_a_box_without_the_solution():
    _, _, contained = iv._krawczyk(Fraction(43, 100), Fraction(66, 100), Fraction(1, 1000),
                                   Fraction(1, 1000))
    assert not contained


def test_zH_balls_hold_and_detect_a_wrong_sign(monkeypatch):
    assert iv.check_zH_positive_balls().holds
    original = iv._H_ball
    monkeypatch.setattr(iv, "ZH_BALL_RANGE", (Fraction(1, 4), Fraction(1, 2)))
    monkeypatch.setattr(iv, "_H_ball", lambda z, p: -original(z, p))
    assert not iv.check_zH_positive_balls().holds


@pytest.mark.parametrize("kwargs, match", [
    ({"p": 0.5}, "p ="), ({"p": 1.2}, "p ="), ({"p": "abc"}, "p ="),
    ({"p": 0.9, "z_max": 0}, "z_max"), ({"p": 0.9, "root_tol": 0}, "root_tol"),
])
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        iv.sign_set(**kwargs)


def test_bad_delta():
    with pytest.raises(ValueError, match="delta"):
        iv.monotone_claim(0.9, -0.1)


def test_positive_certificate_refuses_a_negative_range():
    """Asked to certify h > 0 where h < 0 (p = 0.9, z in [1/3, 1/2]), it raises, never passes."""
    with iv.precision(64):
        co = iv._coefficients(iv._arb(Fraction(9, 10)))
        with pytest.raises(VerificationError):
            iv._classify_positive(Fraction(1, 3), Fraction(1, 2), co, 0, [])


@given(num=st.integers(min_value=501, max_value=999),
       delta_milli=st.integers(min_value=20, max_value=1400))
def test_monotone_claim_agrees_with_dense_sampling(num, delta_milli):
    """Property: the certified verdict agrees with 40-digit sampling of h on (0, delta), except
    within 1e-6 of a root (where sampling cannot decide)."""
    p, delta = Fraction(num, 1000), Fraction(delta_milli, 1000)
    r = iv.monotone_claim(p, delta)
    roots = [(float(x.lo), float(x.hi)) for x in r.signs.roots]
    with mpmath.workdps(MP_DPS):
        pm = mpmath.mpf(num) / 1000
        zs = np.linspace(1e-4, float(delta), 300)
        far = [z for z in zs if all(abs(z - a) > 1e-6 and abs(z - b) > 1e-6 for a, b in roots)]
        sampled_negative = any(h_mp(mpmath.mpf(z), pm) < 0 for z in far)
    if r.holds:
        assert not sampled_negative
    else:
        # the certified negative stretch starts at the first root, below delta; when it is
        # wider than the sampling step (delta/300 < 0.005) the samples must see it too
        assert roots and roots[0][1] < float(delta)
        if float(delta) - roots[0][1] > 0.01:
            assert sampled_negative


def test_configured_p_is_the_papers():
    from ptczd_cosim.verify.cli import PAPER_P, configured_p

    assert configured_p() == PAPER_P == Fraction(9, 10)
