"""The package's exceptions: one base class and a subclass per layer, each with the exit status
the command line reports for it.

Exit statuses of ``ptczd-cosim`` (the same for every subcommand):

=====  ==========================================================================================
0      success
1      a simulation failed (stopped before its end) or a checked claim is false
2      bad usage or input: an argument, a file, an element or a value is not what is expected
3      a check could not be carried out (verification undecided, a build or a write failed), or
       an internal error
=====  ==========================================================================================
"""

from __future__ import annotations

import errno

__all__ = [
    "EXIT_OK",
    "EXIT_FAILED",
    "EXIT_INPUT",
    "EXIT_NOT_CARRIED_OUT",
    "PtczdError",
    "InputError",
    "ResourceError",
    "ModelError",
    "ExportError",
    "FmuError",
    "FmiCallError",
    "SimulationError",
    "SystemInputError",
    "AlgebraicLoopError",
    "VerificationError",
    "exit_code",
    "one_line",
]

#: success
EXIT_OK = 0
#: a simulation failed or a checked claim is false
EXIT_FAILED = 1
#: bad usage or input
EXIT_INPUT = 2
#: a check could not be carried out, or an internal error
EXIT_NOT_CARRIED_OUT = 3


class PtczdError(Exception):
    """Base class of every error raised on purpose by ptczd-cosim."""

    #: exit status of the command line for this error
    exit_code = EXIT_NOT_CARRIED_OUT


class InputError(PtczdError, ValueError):
    """An argument, a file, an element or a value is not what is expected (it names which and
    what was expected). A :class:`ValueError`, as every bad argument of the package."""

    exit_code = EXIT_INPUT


class ResourceError(InputError):
    """A run would need more memory or disk than there is (estimated before it starts)."""


class ModelError(PtczdError):
    """A model (plant, controller, block) is ill-defined or was driven outside its domain."""

    exit_code = EXIT_INPUT


class ExportError(PtczdError):
    """Generating, compiling or packing an FMU or SSP failed."""


class FmuError(PtczdError):
    """An FMU could not be loaded or does not have what is asked of it (a variable, a type, a
    causality, a binary matching its model description)."""

    exit_code = EXIT_INPUT


class FmiCallError(FmuError):
    """An FMI function answered worse than ``fmi2Warning`` (``fmi2Discard``, ``fmi2Error``,
    ``fmi2Fatal``).

    Attributes
    ----------
    function : str
        The FMI function (``"fmi2SetReal"``).
    status : int
        The status it returned.
    """

    def __init__(self, function: str, status: int, message: str) -> None:
        super().__init__(message)
        self.function = function
        self.status = status


class SimulationError(PtczdError):
    """A co-simulation could not be set up or stopped before its end."""

    exit_code = EXIT_FAILED


class SystemInputError(InputError, SimulationError):
    """A system description (``.ssd``, ``.ssv``, ``.ssp``) is malformed, or disagrees with the
    FMUs it names; the message names the file and the element."""

    exit_code = EXIT_INPUT


class AlgebraicLoopError(SimulationError):
    """A system has an algebraic loop (a cycle of direct feedthrough through connections)."""

    exit_code = EXIT_INPUT


class VerificationError(PtczdError):
    """A verification could not be carried out (not: a claim that was checked and is false)."""

    exit_code = EXIT_NOT_CARRIED_OUT


#: operating-system errors that mean a path given by the user is wrong (input), not a fault
_INPUT_ERRNOS = frozenset({errno.ENOENT, errno.ENOTDIR, errno.EISDIR, errno.EEXIST,
                           errno.EACCES, errno.EPERM, errno.ENAMETOOLONG, errno.EROFS})


def exit_code(exc: BaseException) -> int:
    """The command line's exit status for ``exc`` (table in the module docstring).

    :class:`PtczdError` carries its own; a :class:`ValueError` is bad input (the package raises
    it for bad arguments, naming the value and the allowed range); an :class:`OSError` on a
    path the user named (missing, not a folder, no permission) is bad input, any other
    (disk full, file-size limit) a write that could not be carried out; anything else is an
    internal error.
    """
    if isinstance(exc, PtczdError):
        return int(exc.exit_code)
    if isinstance(exc, ValueError):
        return EXIT_INPUT
    if isinstance(exc, OSError):
        return EXIT_INPUT if exc.errno in _INPUT_ERRNOS else EXIT_NOT_CARRIED_OUT
    return EXIT_NOT_CARRIED_OUT


def one_line(exc: BaseException) -> str:
    """``str(exc)`` on one line (line breaks joined by "; "), with the type name for an error
    the package does not raise on purpose."""
    text = "; ".join(s.strip() for s in str(exc).splitlines() if s.strip())
    if isinstance(exc, OSError) and exc.filename is not None and str(exc.filename) not in text:
        text = f"{exc.filename}: {text}"
    if isinstance(exc, (PtczdError, ValueError, OSError)):
        return text or type(exc).__name__
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
