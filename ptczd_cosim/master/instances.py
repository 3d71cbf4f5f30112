"""FMI 2.0 and FMI 3.0 Co-Simulation instances: the FMU's shared library loaded with ctypes.

An :class:`FmuInstance` unpacks its FMU (:mod:`.unpack`), loads the shared library of the
platform (``binaries/<platform>/<modelIdentifier>.<ext>``), binds the FMI functions the master
calls with their C prototypes and instantiates the Co-Simulation interface. It is a context
manager: the instance is terminated and freed, the library unloaded and the unpacked folder
released in ``finally``.

The engines call an instance through :meth:`FmuInstance.calls`: ``get_real``, ``set_real``,
``do_step``, ``get_state``, ``set_state`` and ``free_state`` with the argument lists of FMI 2.0
(``fmi2GetReal(c, vr, n, values)``, ``fmi2DoStep(c, t, h, noSetPrior)``, ...); for an FMI 3.0
FMU they forward to ``fmi3GetFloat64``, ``fmi3DoStep`` and the rest (same status numbers). The
lifecycle calls (:meth:`FmuInstance.initialize`, :meth:`FmuInstance.reset`,
:meth:`FmuInstance.do_step`) raise :class:`~ptczd_cosim.errors.FmiCallError` naming the function
and its status when an FMU answers worse than ``fmi2Warning``.

The FMU's log messages are kept in :attr:`FmuInstance.messages`; the memory callbacks of FMI 2.0
are the C library's ``calloc`` and ``free`` themselves (no Python in between).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import platform
import sys
from collections.abc import Mapping
from pathlib import Path

from ..errors import FmiCallError, FmuError
from .description import FmuInfo
from .status import FmiStatus, status_name
from .unpack import unpacked

__all__ = ["FmuInstance", "FMI_FUNCTIONS", "binary_folder"]

#: call -> FMI function of each version (FMI 2.0 argument lists; see :meth:`FmuInstance.calls`)
FMI_FUNCTIONS = {
    "2.0": {"get_real": "fmi2GetReal", "set_real": "fmi2SetReal", "do_step": "fmi2DoStep",
            "get_state": "fmi2GetFMUstate", "set_state": "fmi2SetFMUstate",
            "free_state": "fmi2FreeFMUstate"},
    "3.0": {"get_real": "fmi3GetFloat64", "set_real": "fmi3SetFloat64", "do_step": "fmi3DoStep",
            "get_state": "fmi3GetFMUState", "set_state": "fmi3SetFMUState",
            "free_state": "fmi3FreeFMUState"},
}

_P = ctypes.c_void_p
_INT, _BOOL, _DBL, _SIZE = ctypes.c_int, ctypes.c_bool, ctypes.c_double, ctypes.c_size_t
_VR, _VALUES = ctypes.POINTER(ctypes.c_uint), ctypes.POINTER(ctypes.c_double)
_STATE = ctypes.POINTER(ctypes.c_void_p)

#: FMI 2.0 ``fmi2CallbackLogger`` (the variadic arguments are not read: our loggers take the
#: message as it is) and the memory callbacks
_Logger2 = ctypes.CFUNCTYPE(None, _P, ctypes.c_char_p, _INT, ctypes.c_char_p, ctypes.c_char_p)
_Alloc = ctypes.CFUNCTYPE(_P, _SIZE, _SIZE)
_Free = ctypes.CFUNCTYPE(None, _P)
#: FMI 3.0 ``fmi3LogMessageCallback``
_Logger3 = ctypes.CFUNCTYPE(None, _P, _INT, ctypes.c_char_p, ctypes.c_char_p)


class _Callbacks2(ctypes.Structure):
    """``fmi2CallbackFunctions``."""

    _fields_ = [("logger", _Logger2), ("allocateMemory", _Alloc), ("freeMemory", _Free),
                ("stepFinished", _P), ("componentEnvironment", _P)]


#: name -> (result type, argument types) of every function the master calls
_PROTOTYPES = {
    "2.0": {
        "fmi2Instantiate": (_P, [ctypes.c_char_p, _INT, ctypes.c_char_p, ctypes.c_char_p,
                                 ctypes.POINTER(_Callbacks2), _INT, _INT]),
        "fmi2FreeInstance": (None, [_P]),
        "fmi2SetupExperiment": (_INT, [_P, _INT, _DBL, _DBL, _INT, _DBL]),
        "fmi2EnterInitializationMode": (_INT, [_P]),
        "fmi2ExitInitializationMode": (_INT, [_P]),
        "fmi2Terminate": (_INT, [_P]),
        "fmi2Reset": (_INT, [_P]),
        "fmi2GetReal": (_INT, [_P, _VR, _SIZE, _VALUES]),
        "fmi2SetReal": (_INT, [_P, _VR, _SIZE, _VALUES]),
        "fmi2DoStep": (_INT, [_P, _DBL, _DBL, _INT]),
        "fmi2GetFMUstate": (_INT, [_P, _STATE]),
        "fmi2SetFMUstate": (_INT, [_P, _P]),
        "fmi2FreeFMUstate": (_INT, [_P, _STATE]),
    },
    "3.0": {
        "fmi3InstantiateCoSimulation": (_P, [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p,
                                             _BOOL, _BOOL, _BOOL, _BOOL, _VR, _SIZE, _P,
                                             _Logger3, _P]),
        "fmi3FreeInstance": (None, [_P]),
        "fmi3EnterInitializationMode": (_INT, [_P, _BOOL, _DBL, _DBL, _BOOL, _DBL]),
        "fmi3ExitInitializationMode": (_INT, [_P]),
        "fmi3Terminate": (_INT, [_P]),
        "fmi3Reset": (_INT, [_P]),
        "fmi3GetFloat64": (_INT, [_P, _VR, _SIZE, _VALUES, _SIZE]),
        "fmi3SetFloat64": (_INT, [_P, _VR, _SIZE, _VALUES, _SIZE]),
        "fmi3DoStep": (_INT, [_P, _DBL, _DBL, _BOOL, ctypes.POINTER(_BOOL),
                              ctypes.POINTER(_BOOL), ctypes.POINTER(_BOOL), _VALUES]),
        "fmi3GetFMUState": (_INT, [_P, _STATE]),
        "fmi3SetFMUState": (_INT, [_P, _P]),
        "fmi3FreeFMUState": (_INT, [_P, _STATE]),
    },
}

#: functions an FMU may leave out (only asked for when the run retries failed steps)
_OPTIONAL = frozenset(n for v in FMI_FUNCTIONS.values()
                      for k, n in v.items() if k in ("get_state", "set_state", "free_state"))


def binary_folder(fmi_version: str) -> tuple[str, str]:
    """The folder under ``binaries/`` holding this platform's shared library, and the library's
    file ending (FMI 2.0: ``linux64``, ``darwin64``, ``win64``; FMI 3.0: ``x86_64-linux``,
    ``aarch64-darwin``, ...)."""
    if sys.platform.startswith("linux"):
        system, ext = "linux", ".so"
    elif sys.platform == "darwin":
        system, ext = "darwin", ".dylib"
    elif sys.platform.startswith("win"):
        system, ext = "windows", ".dll"
    else:
        raise FmuError(f"platform {sys.platform!r}: the master loads FMUs on Linux, macOS and "
                       "Windows")
    bits64 = sys.maxsize > 2**32
    if fmi_version == "2.0":
        return ("win" if system == "windows" else system) + ("64" if bits64 else "32"), ext
    machine = platform.machine().lower()
    arch = {"amd64": "x86_64", "x86_64": "x86_64", "arm64": "aarch64", "aarch64": "aarch64",
            "i386": "x86", "i686": "x86", "x86": "x86"}.get(machine, machine)
    return f"{arch}-{system}", ext


def _c_memory() -> tuple[int, int]:
    """Addresses of the C library's ``calloc`` and ``free``."""
    libc = ctypes.cdll.msvcrt if sys.platform.startswith("win") else ctypes.CDLL(None)
    return (ctypes.cast(libc.calloc, _P).value, ctypes.cast(libc.free, _P).value)


def _unload(lib: ctypes.CDLL) -> None:
    """Unload a shared library loaded by :class:`ctypes.CDLL` (``dlclose``/``FreeLibrary``)."""
    import _ctypes

    if sys.platform.startswith("win"):
        _ctypes.FreeLibrary(lib._handle)
    else:
        _ctypes.dlclose(lib._handle)


class FmuInstance:
    """One FMU instance (a context manager).

    Parameters
    ----------
    name : str
        Instance name.
    info : FmuInfo
        The FMU's description.

    Attributes
    ----------
    messages : list of str
        The FMU's log messages, ``"[status] text"``.
    library : ctypes.CDLL or None
        The FMU's shared library while the instance lives.
    """

    def __init__(self, name: str, info: FmuInfo) -> None:
        self.name = name
        self.info = info
        self.messages: list[str] = []
        self.library: ctypes.CDLL | None = None
        self._functions: dict[str, object] = {}
        self._component: int | None = None
        self._stack: contextlib.ExitStack | None = None
        self._keep: list[object] = []  # callbacks the FMU holds pointers to
        self._initialized = False

    # ------------------------------------------------------------------ lifecycle
    @property
    def fmi3(self) -> bool:
        """Whether the FMU is an FMI 3.0 FMU."""
        return self.info.fmi_version == "3.0"

    @property
    def live(self) -> bool:
        """Whether the instance exists (between entering and leaving the context)."""
        return self._component is not None

    def __enter__(self) -> FmuInstance:
        try:
            self._stack = contextlib.ExitStack()
            root = self._stack.enter_context(unpacked(self.info, f"ptczd_{self.name}_"))
            self._load(root)
            self._instantiate(root)
        except FmuError as exc:
            self._cleanup()
            log = f"; FMU log: {self.messages[-1]}" if self.messages else ""
            raise FmuError(f"{self.info.path.name}: cannot instantiate {self.name!r}: "
                           f"{' '.join(str(exc).split())}{log}") from exc
        except BaseException:
            self._cleanup()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self._cleanup()

    def _load(self, root: Path) -> None:
        folder, ext = binary_folder(self.info.fmi_version)
        lib = root / "binaries" / folder / f"{self.info.model_identifier}{ext}"
        if not lib.is_file():
            have = sorted(p.name for p in (root / "binaries").glob("*")) if (
                root / "binaries").is_dir() else []
            raise FmuError(f"no shared library binaries/{folder}/{lib.name} for this platform "
                           f"(binaries for: {have or 'none'})")
        try:
            self.library = ctypes.CDLL(str(lib))
        except OSError as exc:
            raise FmuError(f"cannot load binaries/{folder}/{lib.name}: {exc}") from None
        for fname, (restype, argtypes) in _PROTOTYPES[self.info.fmi_version].items():
            try:
                f = getattr(self.library, fname)
            except AttributeError:
                if fname in _OPTIONAL:
                    continue
                raise FmuError(f"binaries/{folder}/{lib.name} does not export {fname}"
                               ) from None
            f.restype, f.argtypes = restype, argtypes
            self._functions[fname] = f

    def _instantiate(self, root: Path) -> None:
        name = self.name.encode("utf-8")
        guid = self.info.guid.encode("utf-8")
        if self.fmi3:
            logger = _Logger3(self._log3)
            self._keep.append(logger)
            resources = (str(root / "resources") + os.sep).encode("utf-8")
            c = self._functions["fmi3InstantiateCoSimulation"](
                name, guid, resources, False, False, False, False, None, 0, None, logger, None)
        else:
            calloc, free = _c_memory()
            cb = _Callbacks2(_Logger2(self._log2), _Alloc(calloc), _Free(free), None, None)
            self._keep.append(cb)
            resources = (root / "resources").as_uri().encode("utf-8")
            c = self._functions["fmi2Instantiate"](name, 1, guid, resources, ctypes.byref(cb),
                                                   0, 0)  # fmi2CoSimulation, invisible, no log
        if not c:
            raise FmuError(f"{'fmi3InstantiateCoSimulation' if self.fmi3 else 'fmi2Instantiate'}"
                           " returned NULL")
        self._component = c

    def _cleanup(self) -> None:
        try:
            if self._component is not None:
                if self._initialized:
                    terminate = "fmi3Terminate" if self.fmi3 else "fmi2Terminate"
                    self._functions[terminate](self._component)  # may refuse: freed anyway
                free = "fmi3FreeInstance" if self.fmi3 else "fmi2FreeInstance"
                self._functions[free](self._component)
        finally:
            self._component = None
            self._initialized = False
            self._functions = {}
            try:
                if self.library is not None:
                    _unload(self.library)
            finally:
                self.library = None
                self._keep.clear()
                if self._stack is not None:
                    stack, self._stack = self._stack, None
                    stack.close()

    def _log(self, status: int, message: bytes | None) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        if not self.fmi3:  # FMI 2.0 messages double their '%'
            text = text.replace("%%", "%")
        self.messages.append(f"[{status_name(status)}] {text}")

    def _log2(self, env, instance, status, category, message) -> None:  # noqa: ARG002
        self._log(status, message)

    def _log3(self, env, status, category, message) -> None:  # noqa: ARG002
        self._log(status, message)

    def _check(self, function: str, status: int) -> None:
        if status > FmiStatus.WARNING:
            raise FmiCallError(function, status,
                               f"{self.name}: {function} returned {status_name(status)}")

    def _call(self, function: str, *args) -> None:
        self._check(function, self._functions[function](self._component, *args))

    def initialize(
        self, start_time: float, stop_time: float, parameters: Mapping[str, float]
    ) -> None:
        """Set up the experiment, apply parameter and start values, initialise.

        Raises
        ------
        FmiCallError
            When an FMI call answers worse than ``fmi2Warning`` (the FMU's log says why).
        """
        vrs, values = [], []
        for name, value in parameters.items():
            vrs.append(self.info.settable(name).value_reference)
            values.append(float(value))
        n = len(vrs)
        vr_array, value_array = (ctypes.c_uint * n)(*vrs), (ctypes.c_double * n)(*values)
        t0, stop = float(start_time), float(stop_time)
        if self.fmi3:
            # FMI 3.0: the experiment is set up by entering initialisation mode
            if n:
                self._call("fmi3SetFloat64", vr_array, n, value_array, n)
            self._initialized = True
            self._call("fmi3EnterInitializationMode", False, 0.0, t0, True, stop)
            self._call("fmi3ExitInitializationMode")
        else:
            self._call("fmi2SetupExperiment", 0, 0.0, t0, 1, stop)
            self._initialized = True
            if n:
                self._call("fmi2SetReal", vr_array, n, value_array)
            self._call("fmi2EnterInitializationMode")
            self._call("fmi2ExitInitializationMode")

    @property
    def initialized(self) -> bool:
        """Whether the experiment has been set up (``fmi2SetupExperiment`` called since the
        instance was created or reset)."""
        return self._initialized

    def reset(self) -> None:
        """Return to the state right after instantiation (``fmi2Reset``/``fmi3Reset``) and forget
        the log, so that :meth:`initialize` starts a new run."""
        self.messages.clear()
        if self._initialized:
            self._call("fmi3Reset" if self.fmi3 else "fmi2Reset")
            self._initialized = False

    def do_step(self, t: float, h: float) -> None:
        """One ``doStep`` from ``t`` over ``h`` s (:class:`FmiCallError` when it fails)."""
        f = self.calls()["do_step"]
        self._check(FMI_FUNCTIONS[self.info.fmi_version]["do_step"],
                    f(self._component, float(t), float(h), 1))

    def last_message(self) -> str:
        """The FMU's last log message."""
        return self.messages[-1] if self.messages else "(the FMU logged no message)"

    # ------------------------------------------------------------------ raw access
    def calls(self) -> dict[str, object]:
        """``get_real``, ``set_real``, ``do_step``, ``get_state``, ``set_state`` and
        ``free_state`` with FMI 2.0 argument lists (``do_step(c, t, h, no_set_prior)``), as
        callables on the component pointer; for FMI 3.0 they forward to the fmi3 functions.
        The state functions are left out when the library does not export them."""
        f = {k: self.function(n) for k, n in FMI_FUNCTIONS[self.info.fmi_version].items()
             if n in self._functions or k not in ("get_state", "set_state", "free_state")}
        if not self.fmi3:
            return f
        get, set_, step = f["get_real"], f["set_real"], f["do_step"]
        flags = [ctypes.c_bool() for _ in range(3)]
        last = ctypes.c_double()
        refs = [ctypes.byref(b) for b in flags] + [ctypes.byref(last)]
        return {
            **f,
            "get_real": lambda c, vr, n, values: get(c, vr, n, values, n),
            "set_real": lambda c, vr, n, values: set_(c, vr, n, values, n),
            "do_step": lambda c, t, h, no_set_prior: step(c, t, h, no_set_prior, *refs),
        }

    def function(self, name: str):
        """The ctypes function ``name`` of the FMU's shared library, with its C prototype."""
        try:
            return self._functions[name]
        except KeyError:
            if not self.live:
                raise FmuError(f"{self.name}: the instance is not live") from None
            raise FmuError(f"{self.info.path.name}: the shared library does not export "
                           f"{name}") from None

    def address(self, name: str) -> int:
        """The address of the FMI function ``name`` (for the compiled runner); 0 for a state
        function the library does not export (called only by runs that retry steps, which
        need an FMU that declares them)."""
        if name in _OPTIONAL and self.live and name not in self._functions:
            return 0
        return ctypes.cast(self.function(name), ctypes.c_void_p).value

    @property
    def component(self) -> int:
        """The instance pointer (``fmi2Component``/``fmi3Instance``) as an integer."""
        if self._component is None:
            raise FmuError(f"{self.name}: the instance is not live")
        return int(self._component)
