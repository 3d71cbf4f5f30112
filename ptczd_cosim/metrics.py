"""Error and convergence metrics of a tracking or point-to-point run.

Definitions (used for Table I and the convergence table of the paper's studies):

* ``e_norm(t) = ||r_d(t) - r_a(t)||``, the Euclidean tracking error, m;
* steady state: the samples with task time ``tau >= t_conv`` (the predefined convergence time);
  ``e_rmse = sqrt(mean(e_norm^2))`` and ``e_max = max(e_norm)`` over them (Table I of Tan, Yu
  and Huang reports these "at the steady state");
* measured convergence time: the first task time after which ``e_norm`` stays below
  ``rel * e_norm(0)`` (``rel = 1e-3`` by default) until the end of the run; to an absolute
  band, the same with the level ``band`` (m; :data:`CONVERGED_ABS` = 10 um by default);
* Jacobian error: ``||J_A - J||_F / ||J||_F`` per sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "TrackingMetrics",
    "error_norm",
    "steady_state",
    "convergence_time",
    "jacobian_error",
    "tracking_metrics",
]

#: Relative error level that defines the measured convergence time.
CONVERGED_REL = 1e-3
#: Absolute error level of the convergence time to a fixed band, m (10 um: a tenth of the
#: Table I noise's standard deviation, far above the noise-free runs' floors)
CONVERGED_ABS = 1e-5


def _as_2d(name: str, a) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"{name} has shape {arr.shape}; expected (samples, components)")
    return arr


def error_norm(r_d, r_a) -> np.ndarray:
    """``||r_d - r_a||`` per sample (rows are samples), m."""
    a, b = _as_2d("r_d", r_d), _as_2d("r_a", r_a)
    if a.shape != b.shape:
        raise ValueError(f"r_d has shape {a.shape} and r_a {b.shape}; expected equal shapes")
    return np.linalg.norm(a - b, axis=1)


def _check_time(tau: np.ndarray, values: np.ndarray) -> None:
    if tau.ndim != 1 or tau.shape[0] != values.shape[0]:
        raise ValueError(f"time has shape {tau.shape}; expected ({values.shape[0]},)")
    if not np.all(np.isfinite(values)):
        raise ValueError("the error signal contains NaN or Inf; the run did not complete")


def steady_state(tau, e_norm, t_from: float) -> tuple[float, float]:
    """``(e_rmse, e_max)`` over the samples with ``tau >= t_from`` (m)."""
    tau, e = np.asarray(tau, float), np.asarray(e_norm, float)
    _check_time(tau, e)
    sel = tau >= t_from - 1e-12 * max(1.0, abs(t_from))
    if not np.any(sel):
        raise ValueError(f"no sample at or after t = {t_from} s (last is {tau[-1]} s)")
    return float(np.sqrt(np.mean(e[sel] ** 2))), float(np.max(e[sel]))


def convergence_time(tau, e_norm, rel: float = CONVERGED_REL,
                     band: float | None = None) -> float:
    """First task time (s) after which ``e_norm <= rel * e_norm(tau=0)`` holds to the end, or
    ``e_norm <= band`` (m) when ``band`` is given (then ``rel`` is not used).

    ``tau = 0`` is the first sample with ``tau >= 0``; returns ``inf`` if the error is above the
    level at the last sample.
    """
    tau, e = np.asarray(tau, float), np.asarray(e_norm, float)
    _check_time(tau, e)
    if not (0 < rel < 1):
        raise ValueError(f"rel = {rel}; expected 0 < rel < 1")
    if band is not None and not (math.isfinite(band) and band > 0):
        raise ValueError(f"band = {band} m; expected a finite level > 0 m")
    start = np.flatnonzero(tau >= 0)
    if start.size == 0:
        raise ValueError("no sample at task time >= 0")
    i0 = start[0]
    level = rel * e[i0] if band is None else band
    above = np.flatnonzero(e[i0:] > level)
    if above.size == 0:
        return float(tau[i0])
    last = i0 + above[-1]
    if last == len(e) - 1:
        return math.inf
    return float(tau[last + 1])


def jacobian_error(J_A, J) -> np.ndarray:
    """Relative Frobenius error ``||J_A - J||_F / ||J||_F`` per sample (rows: row-major m*n)."""
    a, b = _as_2d("J_A", J_A), _as_2d("J", J)
    if a.shape != b.shape:
        raise ValueError(f"J_A has shape {a.shape} and J {b.shape}; expected equal shapes")
    return np.linalg.norm(a - b, axis=1) / np.linalg.norm(b, axis=1)


@dataclass(frozen=True)
class TrackingMetrics:
    """Metrics of one run (see the module docstring); lengths in m, times in s."""

    e0: float
    e_rmse: float
    e_max: float
    t_conv: float
    t_conv_design: float
    t_conv_abs: float = math.nan  #: convergence time to the band :data:`CONVERGED_ABS`, s


def tracking_metrics(tau, r_d, r_a, t_conv_design: float) -> TrackingMetrics:
    """All metrics of a run from the task time and the reference and actual tip positions."""
    e = error_norm(r_d, r_a)
    tau = np.asarray(tau, float)
    rmse, emax = steady_state(tau, e, t_conv_design)
    i0 = int(np.flatnonzero(tau >= 0)[0])
    return TrackingMetrics(float(e[i0]), rmse, emax, convergence_time(tau, e),
                           float(t_conv_design), convergence_time(tau, e, band=CONVERGED_ABS))
