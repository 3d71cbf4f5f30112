"""Argument checks shared by every module: one wording for every "bad value" error."""

from __future__ import annotations

import importlib.util
import math

from .errors import PtczdError

__all__ = ["check_positive", "check_finite", "require_extra"]


def check_positive(name: str, value: float, unit: str) -> float:
    """Return ``value`` as float or raise ``ValueError`` unless it is finite and > 0."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}; expected a finite number > 0 {unit}") from None
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} = {value!r}; expected a finite number > 0 {unit}")
    return v


def check_finite(name: str, value: float, unit: str) -> float:
    """Return ``value`` as float or raise ``ValueError`` unless it is finite."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}; expected a finite number {unit}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} = {value!r}; expected a finite number {unit}")
    return v


def require_extra(extra: str, purpose: str, *modules: str) -> None:
    """Raise :class:`~.errors.PtczdError` (exit status 3: the work cannot be carried out here)
    naming the missing ``modules``, ``purpose`` and the extra that installs them
    (``pip install 'ptczd-cosim[extra]'``) unless every one of ``modules`` is importable."""
    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        raise PtczdError(f"{purpose} needs {', '.join(missing)}, not installed here; install "
                         f"it with: pip install 'ptczd-cosim[{extra}]'")
