"""Checks shared by the plant tests: central-difference Jacobians and their relative error."""

from __future__ import annotations

import numpy as np

__all__ = ["fd_jacobian", "rel_jac_error"]


def fd_jacobian(f, phi: np.ndarray, step: float) -> np.ndarray:
    """Central differences of ``f`` (phi -> 3-vector) at ``phi``, one column per entry."""
    cols = []
    for i in range(phi.size):
        e = np.zeros_like(phi)
        e[i] = step
        cols.append((np.asarray(f(phi + e)).ravel() - np.asarray(f(phi - e)).ravel()) / (2 * step))
    return np.column_stack(cols)


def rel_jac_error(j_ad: np.ndarray, j_fd: np.ndarray) -> float:
    """max |J_ad - J_fd| over max |J_ad| (entries near zero are judged on the matrix scale)."""
    return float(np.max(np.abs(j_ad - j_fd)) / np.max(np.abs(j_ad)))
