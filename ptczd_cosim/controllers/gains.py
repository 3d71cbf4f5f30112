"""One gain-design procedure for the three controllers compared in Sec. IV-A-4 of the paper.

:func:`design_gains` turns the user's convergence time ``t_conv`` (the paper's t_c) into the gains
of the PTCZD controller (:mod:`ptczd_cosim.controllers.ptczd`), of the OZND baseline
(:mod:`ptczd_cosim.controllers.oznd`) and of the AKF baseline (:mod:`ptczd_cosim.controllers.akf`),
by the same rule for each: *the nominal error of each loop is down to 1e-3 of its initial value
(or to zero) at t_c*. Its numbers for ``t_conv = 1 s`` are the blocks' default parameters;
``SharedParams.designed`` (:mod:`ptczd_cosim.controllers.interface`) builds any method's parameters
from it.
"""

from __future__ import annotations

import math

from .._checks import check_positive

__all__ = ["design_gains", "REDUCTION", "DEFAULT_T_CONV", "DEFAULT_STEP", "DEFAULT_SIGMA_R"]

#: the error reduction ||e(t_c)|| / ||e(0)|| that defines "converged" for an exponential law
REDUCTION = 1e-3
#: t_c of the paper's tracking tasks (Sec. IV-A-1), s; the blocks' defaults use it
DEFAULT_T_CONV = 1.0
#: control period of the paper's simulations (1 kHz), s
DEFAULT_STEP = 1e-3
#: standard deviation of the white measurement noise of the noise-polluted study, m (0.1 mm)
DEFAULT_SIGMA_R = 1e-4


def design_gains(
    t_conv: float = DEFAULT_T_CONV,
    h: float = DEFAULT_STEP,
    sigma_r: float = DEFAULT_SIGMA_R,
) -> dict[str, dict[str, float]]:
    """Gains of the PTCZD, OZND and AKF controllers for the convergence time ``t_conv``.

    Parameters
    ----------
    t_conv : float
        Desired convergence time t_c in s (> 0).
    h : float
        Control period in s (> 0); only the AKF's fading factor depends on it.
    sigma_r : float
        Standard deviation of the tip-position measurement noise in m (> 0); sets the AKF's
        measurement-noise variance (a property of the sensor, not a gain).

    Returns
    -------
    dict
        ``{"ptczd": {"t_conv", "nu_s"}, "oznd": {"gamma_c", "gamma_s"},
        "akf": {"gain", "fading", "r_meas", "q_rel"}}``, keyed by the blocks' parameter names,
        units 1/s for the gains, 1 for ``fading`` and ``q_rel``, m^2 for ``r_meas``.

    Notes
    -----
    The rule, applied to each loop with its nominal model (exact Jacobian, no noise, continuous
    time):

    * **IK (tracking error e = r_d - r_a, eq. 16).** PTCZD: ``e' = -nu_c H(e)`` with ``nu_c``
      from eq. (21) reaches exactly 0 at t_c (Theorem 1); its only input is ``t_conv``.
      OZND (linear activation) and AKF (pseudo-inverse law ``phi_dot = pinv(J)(r_d_dot + K e)``)
      both give ``e(t) = e(0) exp(-K t)``; ``||e(t_c)|| = 1e-3 ||e(0)||`` gives
      ``K = ln(1000) / t_c`` (6.91 1/s for t_c = 1 s), so ``gamma_c = gain = ln(1000) / t_c``.
    * **Estimator (estimation error eps = r_a_dot - J_A phi_dot, eq. 12).** PTCZD:
      ``eps' = -nu_s H(eps)`` settles at ``(1 - exp(-S(eps0^2))) / nu_s <= 1 / nu_s``, so the
      paper's choice ``nu_s = 1 / t_c`` (Sec. III-D) makes it zero by t_c from any eps(0).
      OZND: ``eps' = -gamma_s eps``, so ``gamma_s = ln(1000) / t_c`` for the same 1e-3 at t_c.
      AKF: a Kalman filter has no single speed constant; what sets how fast it follows a
      changing Jacobian is the process noise, which the filter adapts from its innovations
      (Sage-Husa) with the fading factor ``b``: an innovation enters the noise estimate with
      weight ``(1 - b) b^k`` after ``k`` steps. The same rule, "weight down to 1e-3 at t_c",
      gives ``b^(t_c / h) = 1e-3``, i.e. ``b = exp(-h ln(1000) / t_c)`` (0.9931 at 1 kHz,
      t_c = 1 s).
    * **AKF noise model.** ``r_meas``: the variance of the measured displacement over one
      period, the difference of two position samples, ``2 sigma_r^2``. ``q_rel``: a floor on
      the process noise, ``q_rel (1 - b) max|J_A(0)|^2`` per step and element, that keeps the
      filter from falling asleep when the adapted noise dies out (Sage-Husa estimates the noise
      from innovations that the filter itself shrinks). With ``q_rel = (1e-3)^2`` the floor
      alone lets the estimate wander by 1e-3 of the largest probed element over the noise
      memory ``1 / (1 - b)`` steps, the same 1e-3 as above; it is small against the adapted
      part and not tuned on any result.

    ``sigma_r`` matters for the AKF beyond noise: with a Jacobian that changes along the motion
    a larger ``r_meas`` makes the filter average over a longer stretch of the path, so its
    estimate lags. On the quadratic test plant of ``tests/support/closed_loop.py`` (tracking, 8 s)
    the AKF's tracking RMSE after 1.05 t_c was 1.5e-4 m with ``r_meas = 2e-8`` m^2 (0.1 mm),
    9.8e-5 m with 2e-12 and 2.5e-6 m with 2e-16; a noise-free study should therefore pass the
    ``sigma_r`` it assumes, and say which.
    """
    t_c = check_positive("t_conv", t_conv, "s")
    h = check_positive("h", h, "s")
    sigma_r = check_positive("sigma_r", sigma_r, "m")
    rate = math.log(1.0 / REDUCTION) / t_c
    fading = math.exp(-h * rate)
    r_meas = 2.0 * sigma_r**2
    return {
        "ptczd": {"t_conv": t_c, "nu_s": 1.0 / t_c},
        "oznd": {"gamma_c": rate, "gamma_s": rate},
        "akf": {"gain": rate, "fading": fading, "r_meas": r_meas, "q_rel": REDUCTION**2},
    }
