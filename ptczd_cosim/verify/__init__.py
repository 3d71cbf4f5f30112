"""Symbolic identities and certified checks of the paper's convergence and stability claims.

* :mod:`.symbolic` -- sympy proofs of eq. (24), Theorem 1's integrand identity and the
  monotonicity of the settling time, on the project's own CasADi expressions;
* :mod:`.intervals` -- arb ball-arithmetic certificates of the sign of dH/dz (via h of eq. 25):
  sign sets with root enclosures, the monotonicity claim for (p, delta), the largest delta;
* :mod:`.routh` -- Routh-Hurwitz conditions of the linearised actuator PID loop;
* :mod:`.certificates` -- the :class:`Check` result type;
* :mod:`.cli` -- ``ptczd-cosim verify``.

Importing this package loads nothing heavy; sympy and python-flint load on first use.
"""

from __future__ import annotations

from .._lazy import lazy_exports

__all__ = ["Check", "CheckSuite", "run_all"]

_LAZY = {
    "Check": "ptczd_cosim.verify.certificates",
    "CheckSuite": "ptczd_cosim.verify.certificates",
    "run_all": "ptczd_cosim.verify.cli",
}


__getattr__, __dir__ = lazy_exports(__name__, _LAZY)
