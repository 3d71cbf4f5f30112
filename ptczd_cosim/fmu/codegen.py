"""C sources of an FMU: the CasADi-generated block functions and the wrapper configuration.

:func:`generate_sources` turns a :class:`~ptczd_cosim.blocks.base.Block` into the text of every file
the FMU's ``sources/`` folder holds. Nothing is compiled here. The source hash covers these
texts, ``modelDescription.xml``, the options with the compiler flags and the compiler version;
it is what the build cache compares, and the FMU's GUID is derived from it.

The generated functions are ``<id>_init``, ``<id>_output``, ``<id>_update`` and, when they
exist, ``<id>_status``, ``<id>_jac`` (dense ``d output / d u``, for the directional derivatives
of Co-Simulation) and, for a block with a continuous-time form (``Block.derivative``, Model
Exchange), ``<id>_deriv`` (``dx_c/dt`` of the continuous states ``x_c``, the leading
``Block.n_continuous`` entries of the state), ``<id>_me_output`` (for a block with
``Block.continuous_output``: the outputs solved at the present ``(x_c, u)`` and the state that
keeps the solution) and ``<id>_me_fwd`` (``J s``, the forward product of
CasADi's algorithmic differentiation with ``J = d [dx_c/dt; y] / d [x_c; u]``; no dense Jacobian,
whose code would grow with every output's second derivatives);
CasADi's internal symbols carry the ``<id>_`` prefix too, and all of them are hidden in the
binary.

The CasADi C (:class:`ModelCode`, :func:`generate_model`) is generated once per block and shared
by the FMI 2.0 and the FMI 3.0 sources (:func:`generate_sources` with ``fmi_version``): the two
differ in the wrapper (``fmi2_wrapper.c`` or ``fmi3_wrapper.c``, both on the shared
``fmu_core.h``), the standard headers and the model description.
"""

from __future__ import annotations

import hashlib
import math
import shutil
import subprocess
import uuid
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources

import casadi as ca
import numpy as np

from ..blocks.base import Block, Variable
from ..errors import ExportError
from .model_description import model_description_xml
from .model_description3 import build_description_xml, model_description3_xml

__all__ = [
    "ExportOptions",
    "Sources",
    "ModelCode",
    "ContinuousStructure",
    "generate_model",
    "generate_sources",
    "FMI_VERSIONS",
    "CORE_HEADER",
    "compiler_version",
    "WRAPPER_FILE",
    "MODEL_FILE",
    "MODEL_ME_FILE",
    "MODEL_HEADER",
    "CONFIG_HEADER",
    "FMI_HEADERS",
]

WRAPPER_FILE = "fmi2_wrapper.c"
MODEL_FILE = "model.c"
#: the Model Exchange derivative products (``me_fwd``), compiled apart and without
#: optimisation: their code is one to three times the size of the rest (the kinematics' second
#: and third derivatives) and not on any stepping or integration path
MODEL_ME_FILE = "model_me.c"
MODEL_HEADER = "model.h"
CONFIG_HEADER = "fmu_config.h"
#: the logic both wrappers share (block state, stepping, serialisation, logging)
CORE_HEADER = "fmu_core.h"
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")

#: FMI version -> (wrapper file in the FMU, its template in this package, standard headers)
FMI_VERSIONS: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "2.0": (WRAPPER_FILE, "wrapper.c", FMI_HEADERS),
    "3.0": ("fmi3_wrapper.c", "wrapper3.c",
            ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")),
}
#: FMI 3.0 build description of the sources (``sources/buildDescription.xml``)
BUILD_DESCRIPTION = "buildDescription.xml"

#: the gcc optimisation levels an FMU's code may be compiled at
OPTIMISATION_LEVELS = ("-O0", "-O1", "-O2", "-O3", "-Os")

#: Namespace for the GUID, which is derived from the source hash (same sources -> same GUID).
_GUID_NAMESPACE = uuid.UUID("6f1c2d64-5b0e-4a55-9a53-0a7f3c1e9d21")
_GUID_PLACEHOLDER = "{00000000-0000-0000-0000-000000000000}"


@dataclass(frozen=True)
class ExportOptions:
    """How an FMU is generated and compiled.

    Parameters
    ----------
    expand : bool
        Expand MX functions to SX before code generation (flat, faster C); falls back to MX
        when a function cannot be expanded.
    optimisation : str
        gcc optimisation flag of the model code and the wrapper, e.g. ``"-O2"`` (``"-O1"``
        compiles large models faster).
    compiler : str
        The C compiler command.
    time_tolerance : float
        Relative tolerance (to ``max(1, |t|)``) with which ``fmi2DoStep`` accepts a
        ``currentCommunicationPoint`` that differs from the FMU's own time.
    me_optimisation : str
        gcc optimisation flag of the Model Exchange derivative products (``model_me.c``),
        which are on no stepping path.
    model_exchange : bool
        Export the Model Exchange interface of a block with a continuous-time form (False:
        Co-Simulation only, which is all a co-simulation needs; the code of the Model
        Exchange derivative products is then neither generated nor compiled).
    """

    expand: bool = True
    optimisation: str = "-O2"
    compiler: str = "gcc"
    time_tolerance: float = 1e-9
    me_optimisation: str = "-O0"
    model_exchange: bool = True

    def __post_init__(self) -> None:
        for name in ("optimisation", "me_optimisation"):
            if getattr(self, name) not in OPTIMISATION_LEVELS:
                raise ValueError(f"{name} = {getattr(self, name)!r}; expected one of "
                                 f"{', '.join(OPTIMISATION_LEVELS)}")
        if not (0 < self.time_tolerance < 1e-3):
            raise ValueError(f"time_tolerance = {self.time_tolerance}; expected in (0, 1e-3)")

    def cflags(self, c_file: str | None = None) -> list[str]:
        """Flags of the compilation of ``c_file`` (default: the model code; the wrapper adds
        ``-Werror``)."""
        level = self.me_optimisation if c_file == MODEL_ME_FILE else self.optimisation
        # -ffp-contract=off: no fused multiply-add, so the binary computes what CasADi's
        # virtual machine computes, operation by operation
        return ["-std=c99", level, "-fPIC", "-fvisibility=hidden",
                "-ffp-contract=off", "-Wall", "-Wextra", "-Wno-unused-parameter"]

    def as_dict(self) -> dict[str, object]:
        return {
            "expand": self.expand,
            "optimisation": self.optimisation,
            "compiler": self.compiler,
            "cflags": self.cflags(),
            "time_tolerance": self.time_tolerance,
            "me_optimisation": self.me_optimisation,
            "model_exchange": self.model_exchange,
        }


@dataclass(frozen=True)
class Sources:
    """The generated sources of one FMU.

    Attributes
    ----------
    model_identifier : str
        The block name (FMU ``modelIdentifier``, binary name and C symbol prefix).
    files : Mapping[str, str]
        File name -> text, for ``sources/`` (the wrapper, CasADi model, headers).
    source_hash : str
        SHA-256 over the files, the options and the compiler version (hex).
    guid : str
        ``{uuid}`` derived from ``source_hash``.
    feedthrough : numpy.ndarray of bool, shape (n_outputs, n_inputs)
        Output -> input direct dependencies (CasADi sparsity of ``d output / d u``).
    initial_dependencies : numpy.ndarray of bool, shape (n_outputs, n_inputs + n_parameters)
        Dependencies of the initial outputs ``output(t0, init(p), u, p)`` on ``[u; p]``.
    tunable : numpy.ndarray of bool, shape (n_parameters,)
        Parameters that act after initialisation (``variability="tunable"``); the others
        only set the initial state (``"fixed"``).
    options : ExportOptions
    fmi_version : str
        ``"2.0"`` or ``"3.0"``.
    continuous : ContinuousStructure or None
        The dependency patterns of the Model Exchange interface (None: Co-Simulation only).
    """

    model_identifier: str
    files: Mapping[str, str]
    source_hash: str
    guid: str
    feedthrough: object
    initial_dependencies: object
    tunable: object
    options: ExportOptions
    fmi_version: str = "2.0"
    continuous: ContinuousStructure | None = None

    @property
    def wrapper_file(self) -> str:
        """The wrapper's file name in ``sources/``."""
        return FMI_VERSIONS[self.fmi_version][0]

    def c_files(self) -> tuple[str, ...]:
        """The C files to compile, in order."""
        me = (MODEL_ME_FILE,) if self.continuous is not None else ()
        return (MODEL_FILE, *me, self.wrapper_file)

    def model_description(self, block: Block) -> str:
        """``modelDescription.xml`` of ``block`` with these sources' GUID, dependency patterns,
        tunable mask and C files (:func:`.model_description.model_description_xml`, or
        :func:`.model_description3.model_description3_xml` for FMI 3.0)."""
        if self.fmi_version == "3.0":
            return model_description3_xml(
                block, instantiation_token=self.guid, feedthrough=self.feedthrough,
                initial_dependencies=self.initial_dependencies, tunable=self.tunable,
                continuous=self.continuous,
            )
        return model_description_xml(
            block,
            guid=self.guid,
            feedthrough=self.feedthrough,
            initial_dependencies=self.initial_dependencies,
            tunable=self.tunable,
            source_files=self.c_files(),
            continuous=self.continuous,
        )


@dataclass(frozen=True)
class ContinuousStructure:
    """Dependency patterns of the Model Exchange interface of a block (CasADi sparsity).

    Attributes
    ----------
    state_names : tuple of str
        The continuous states ``x`` (the first ``n_x`` of the block state), in its order.
    derivative_dependencies : numpy.ndarray of bool, shape (n_x, n_x + n_u)
        ``d (dx/dt) / d [x; u]``.
    output_dependencies : numpy.ndarray of bool, shape (n_y, n_x + n_u)
        ``d y / d [x; u]`` of the Model Exchange outputs, with the Co-Simulation outputs'
        dependencies on the inputs added (one model structure serves both interfaces).
    initial_state_dependencies : numpy.ndarray of bool, shape (n_x, n_u + n_p)
        ``x0 = init(p)`` on ``[u; p]``.
    initial_derivative_dependencies : numpy.ndarray of bool, shape (n_x, n_u + n_p)
        ``dx/dt`` at ``(t0, init(p), u, p)`` on ``[u; p]``.
    """

    state_names: tuple[str, ...]
    derivative_dependencies: object
    output_dependencies: object
    initial_state_dependencies: object
    initial_derivative_dependencies: object


@dataclass(frozen=True)
class ModelCode:
    """The CasADi C of one block, shared by its FMI 2.0 and FMI 3.0 sources.

    Attributes
    ----------
    model_c, model_h, config : str
        ``model.c``, ``model.h`` and ``fmu_config.h`` (the GUID still a placeholder).
    model_me_c : str
        ``model_me.c``, the Model Exchange functions ("" without a continuous-time form).
    feedthrough, initial_dependencies, tunable, continuous
        As in :class:`Sources`.
    options : ExportOptions
    """

    model_identifier: str
    model_c: str
    model_h: str
    config: str
    model_me_c: str
    feedthrough: object
    initial_dependencies: object
    tunable: object
    continuous: ContinuousStructure | None
    options: ExportOptions


def compiler_version(compiler: str = "gcc") -> str:
    """First line of ``compiler --version`` (part of the source hash)."""
    exe = shutil.which(compiler)
    if exe is None:
        raise ExportError(f"C compiler {compiler!r} not found on PATH; install gcc")
    out = subprocess.run([exe, "--version"], check=True, capture_output=True, text=True)
    return out.stdout.splitlines()[0].strip()


def _dense_signature(f: ca.Function) -> list[ca.MX]:
    return [ca.MX.sym(f.name_in(i), f.numel_in(i), 1) for i in range(f.n_in())]


def _call_flat(f: ca.Function, args: list[ca.MX]) -> ca.MX:
    shaped = [ca.reshape(a, f.size1_in(i), f.size2_in(i)) for i, a in enumerate(args)]
    out = f.call(shaped)[0]
    return ca.densify(ca.reshape(out, out.numel(), 1))


def _call_flat_all(f: ca.Function, args: list[ca.MX]) -> list[ca.MX]:
    """Every output of ``f`` at ``args``, each flat and dense."""
    shaped = [ca.reshape(a, f.size1_in(i), f.size2_in(i)) for i, a in enumerate(args)]
    return [ca.densify(ca.reshape(o, o.numel(), 1)) for o in f.call(shaped)]


def _named(name: str, args: list[ca.MX], out: ca.MX, names_in: list[str], name_out: str,
           expand: bool) -> ca.Function:
    return _named_all(name, args, [out], names_in, [name_out], expand)


def _named_all(name: str, args: list[ca.MX], outs: list[ca.MX], names_in: list[str],
               names_out: list[str], expand: bool) -> ca.Function:
    f = ca.Function(name, args, outs, names_in, names_out)
    if expand:
        try:
            f = f.expand()
        except RuntimeError:  # a function that holds a non-expandable node stays MX
            pass
    return f


def _block_functions(block: Block, expand: bool, model_exchange: bool = True):
    """The block's functions, renamed with the model prefix, flat and dense; plus the
    Jacobian of the outputs wrt the inputs, the dependency patterns and the tunable mask (and,
    with ``model_exchange``, the functions and patterns of the continuous-time form)."""
    pre = block.name
    p_init = _dense_signature(block.init)
    x0 = _call_flat(block.init, p_init)
    fns = [_named(f"{pre}_init", p_init, x0, ["p"], "x0", expand)]

    t, x, u, p = _dense_signature(block.output)
    y = _call_flat(block.output, [t, x, u, p])
    fns.append(_named(f"{pre}_output", [t, x, u, p], y, ["t", "x", "u", "p"], "y", expand))

    ua = _dense_signature(block.update)
    xn = _call_flat(block.update, ua)
    fns.append(_named(f"{pre}_update", ua, xn, ["t", "h", "x", "u", "p"], "x_next", expand))

    if block.status is not None:
        sa = _dense_signature(block.status)
        code = _call_flat(block.status, sa)
        fns.append(_named(f"{pre}_status", sa, code, ["t", "x", "u", "p"], "code", expand))

    nu, ny = len(block.inputs), len(block.outputs)
    if nu and ny:
        jac = ca.jacobian(y, u)
        feed = np.array(jac.sparsity(), dtype=bool)
        fns.append(_named(f"{pre}_jac", [t, x, u, p], ca.densify(jac), ["t", "x", "u", "p"],
                          "dy_du", expand))
    else:
        feed = np.zeros((ny, nu), dtype=bool)

    # initial outputs as a function of the knowns of initialisation mode: inputs and parameters
    x_init = _call_flat(block.init, [p])
    y0 = ca.substitute(y, x, x_init)
    known = ca.vertcat(u, p)
    init_dep = _pattern(y0, known)
    continuous = None
    if block.derivative is not None and model_exchange:
        # the continuous states x_c lead the state; the rest (held between evaluations) is a
        # second symbol, so that the Jacobian is taken with respect to x_c alone
        nxc = block.n_continuous
        xc = ca.MX.sym("x", nxc)
        xm = xc if nxc == block.n_state else ca.vertcat(xc, ca.MX.sym("x_held",
                                                                      block.n_state - nxc))
        dx = _call_flat(block.derivative, [t, xm, u, p])
        fns.append(_named(f"{pre}_deriv", [t, xm, u, p], dx, ["t", "x", "u", "p"], "dx_dt",
                          expand))
        if block.continuous_output is None:
            y_me = _call_flat(block.output, [t, xm, u, p])
        else:
            # outputs solved at the present (x_c, u), and the state kept for the next solve
            y_me, x_kept = _call_flat_all(block.continuous_output, [t, xm, u, p])
            fns.append(_named_all(f"{pre}_me_output", [t, xm, u, p], [y_me, x_kept],
                                  ["t", "x", "u", "p"], ["y", "x_kept"], expand))
            # one model structure serves both interfaces: the initial outputs may depend on
            # what either interface's outputs depend on
            y0_me = _call_flat_all(block.continuous_output, [t, x_init, u, p])[0]
            init_dep = init_dep | _pattern(y0_me, known)
        rows, cols = ca.vertcat(dx, y_me), ca.vertcat(xc, u)
        seed = type(rows).sym("seed", cols.numel())
        # forward mode only: the reverse sweep would add as much code again (for the CTR, 2.3 MB
        # of C over 0.9 MB); the wrapper forms J^T w from forward sweeps over the knowns
        fns.append(_named(f"{pre}_me_fwd", [t, xm, u, p, seed],
                          ca.densify(ca.jtimes(rows, cols, seed)),
                          ["t", "x", "u", "p", "seed"], "jac_seed", expand))
        # the outputs' dependencies on the inputs: those of either interface (the
        # Co-Simulation outputs of a solved rod see a load one step late, its Model Exchange
        # outputs at once)
        out_dep = _pattern(y_me, cols)
        out_dep[:, nxc:] |= feed
        continuous = ContinuousStructure(
            state_names=tuple(block.state_names[:nxc]),
            derivative_dependencies=_pattern(dx, cols),
            output_dependencies=out_dep,
            initial_state_dependencies=_pattern(x_init[:nxc], known),
            initial_derivative_dependencies=_pattern(
                _call_flat(block.derivative, [t, x_init, u, p]), known),
        )
    return fns, feed, init_dep, _tunable(block), continuous


def _pattern(f: ca.MX, wrt: ca.MX) -> np.ndarray:
    """Structural dependency of ``f`` on ``wrt`` (CasADi sparsity), shape (|f|, |wrt|)."""
    if f.numel() == 0 or wrt.numel() == 0:
        return np.zeros((f.numel(), wrt.numel()), dtype=bool)
    return np.array(ca.jacobian_sparsity(f, wrt), dtype=bool)


def _tunable(block: Block) -> np.ndarray:
    """Which parameters act after initialisation: those that ``output``, ``update`` or
    ``status`` depend on (structurally). The others only shape ``init(p)`` and are ``fixed``."""
    n_p = len(block.parameters)
    mask = np.zeros(n_p, dtype=bool)
    if n_p == 0:
        return mask
    for f, p_index in ((block.output, 3), (block.update, 4), (block.status, 3)):
        if f is None or f.numel_out(0) == 0:
            continue
        sp = np.array(f.sparsity_jac(p_index, 0), dtype=bool).reshape(f.numel_out(0), n_p)
        mask |= sp.any(axis=0)
    return mask


def _c_double(v: float) -> str:
    if math.isinf(v):
        return "INFINITY" if v > 0 else "-INFINITY"
    return repr(float(v))


def _c_array(ctype: str, name: str, values: list[str]) -> str:
    # one padding element: sizes match the wrapper's NX + 1 style arrays, and none is empty
    body = ", ".join([*values, "0"])
    return f"static const {ctype} {name}[{len(values) + 1}] = {{{body}}};\n"


def _c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _bounds(variables: tuple[Variable, ...]) -> tuple[list[str], list[str]]:
    lo = [_c_double(-math.inf if v.min is None else v.min) for v in variables]
    hi = [_c_double(math.inf if v.max is None else v.max) for v in variables]
    return lo, hi


def _config_header(block: Block, guid: str, fns: list[ca.Function], has_jac: bool,
                   tunable: np.ndarray, options: ExportOptions, has_me: bool) -> str:
    """``fmu_config.h``: the model-specific part of both wrappers (``has_me``: the Model
    Exchange interface is exported)."""
    sz = {
        "SZ_ARG": max(f.sz_arg() for f in fns),
        "SZ_RES": max(f.sz_res() for f in fns),
        "SZ_IW": max(f.sz_iw() for f in fns),
        "SZ_W": max(f.sz_w() for f in fns),
    }
    pre = block.name
    u_lo, u_hi = _bounds(block.inputs)
    p_lo, p_hi = _bounds(block.parameters)
    names = [_c_string(v.name) for v in (*block.inputs, *block.outputs, *block.parameters)]
    lines = [
        "/* Generated by ptczd-cosim: the model-specific part of the FMI wrappers. */\n",
        "#ifndef FMU_CONFIG_H\n#define FMU_CONFIG_H\n\n",
        f"#define MODEL_IDENTIFIER {_c_string(block.name)}\n",
        f"#define MODEL_GUID {_c_string(guid)}\n",
        f"#define NX {block.n_state}\n",
        f"#define NU {len(block.inputs)}\n",
        f"#define NY {len(block.outputs)}\n",
        f"#define NP {len(block.parameters)}\n",
        *(f"#define {k} {v}\n" for k, v in sz.items()),
        f"#define HAS_STATUS {int(block.status is not None)}\n",
        f"#define HAS_JAC {int(has_jac)}\n",
        f"#define TIME_TOLERANCE {_c_double(options.time_tolerance)}\n",
        f"#define FN_INIT {pre}_init\n",
        f"#define FN_OUTPUT {pre}_output\n",
        f"#define FN_UPDATE {pre}_update\n",
        f"#define FN_STATUS {pre}_status\n",
        f"#define FN_JAC {pre}_jac\n",
        # Model Exchange: the leading NXC states are continuous (Block.derivative); with
        # HAS_ME_OUTPUT its outputs come from FN_ME_OUTPUT, which also updates the other states
        f"#define HAS_ME {int(has_me)}\n",
        f"#define NXC {block.n_continuous if has_me else 0}\n",
        f"#define HAS_ME_OUTPUT {int(has_me and block.continuous_output is not None)}\n",
        f"#define FN_DERIV {pre}_deriv\n",
        f"#define FN_ME_OUTPUT {pre}_me_output\n",
        f"#define FN_ME_FWD {pre}_me_fwd\n\n",
        # nominal magnitude of each continuous state: 1 (the states carry no scale of their own)
        _c_array("double", "X_NOMINAL", ["1.0"] * (block.n_continuous if has_me else 0)),
        _c_array("double", "U_START", [_c_double(v.start) for v in block.inputs]),
        _c_array("double", "U_MIN", u_lo),
        _c_array("double", "U_MAX", u_hi),
        _c_array("double", "P_START", [_c_double(v.start) for v in block.parameters]),
        _c_array("double", "P_MIN", p_lo),
        _c_array("double", "P_MAX", p_hi),
        _c_array("int", "P_TUNABLE", [str(int(b)) for b in tunable]),
        _c_array("char *const", "VAR_NAMES", names),
        f"#define N_STATUS_MESSAGES {len(block.status_messages)}\n",
        _c_array("char *const", "STATUS_MESSAGES", [_c_string(s) for s in block.status_messages]),
        "\n#endif\n",
    ]
    return "".join(lines)


def _package_text(name: str) -> str:
    """The text of a wrapper template (this package) or of a standard FMI 2.0 or 3.0 header
    (taken from the FMI headers that FMPy, a dependency, installs; the project does not carry a
    copy)."""
    if name.startswith(("fmi2", "fmi3")):
        path = resources.files("fmpy") / "c-code" / name
    else:
        path = resources.files(__package__) / name
    return path.read_text(encoding="utf-8")


def generate_model(block: Block, options: ExportOptions | None = None) -> ModelCode:
    """Generate the CasADi C of ``block`` once (no compilation), for either FMI version
    (``block`` and ``options`` as for :func:`generate_sources`)."""
    options = options or ExportOptions()
    fns, feed, init_dep, tunable, continuous = _block_functions(block, options.expand,
                                                                options.model_exchange)
    has_jac = any(f.name() == f"{block.name}_jac" for f in fns)

    me_names = (f"{block.name}_me_fwd",)
    main = [f for f in fns if f.name() not in me_names]
    me = [f for f in fns if f.name() in me_names]
    config = _config_header(block, _GUID_PLACEHOLDER, fns, has_jac, tunable, options,
                            continuous is not None)
    return ModelCode(block.name, _casadi_c(MODEL_FILE, f"{block.name}_", main),
                     _model_header(fns), config,
                     _casadi_c(MODEL_ME_FILE, f"{block.name}_me_", me) if me else "",
                     feed, init_dep, tunable, continuous, options)


def _casadi_c(name: str, prefix: str, fns: list[ca.Function]) -> str:
    """CasADi's C of ``fns`` (internal symbols carry ``prefix``)."""
    gen = ca.CodeGenerator(name, {"with_header": True, "prefix": prefix,
                                  "casadi_real": "double", "casadi_int": "long long int"})
    for f in fns:
        gen.add(f)
    return gen.dump()


def generate_sources(block: Block, options: ExportOptions | None = None, *,
                     fmi_version: str = "2.0", model: ModelCode | None = None) -> Sources:
    """Generate every C source of the FMU of ``block`` (no compilation).

    Parameters
    ----------
    block : Block
        The block to export.
    options : ExportOptions, optional
        Generation and compiler options (default :class:`ExportOptions()`).
    fmi_version : {"2.0", "3.0"}
        The FMI version of the FMU.
    model : ModelCode, optional
        The block's CasADi C from :func:`generate_model` with the same options (generated
        here when not given), so that both versions are built from one generation.

    Returns
    -------
    Sources
        The file texts, the source hash, the GUID and the dependency patterns.
    """
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(f"fmi_version = {fmi_version!r}; expected one of {sorted(FMI_VERSIONS)}")
    if model is None:
        model = generate_model(block, options)
    elif model.model_identifier != block.name or (options is not None
                                                   and options != model.options):
        raise ValueError(f"model code is for {model.model_identifier!r} with {model.options}, "
                         f"not for block {block.name!r} with {options}")
    options = model.options
    wrapper_file, template, header_names = FMI_VERSIONS[fmi_version]
    wrapper = _package_text(template)
    core = _package_text(CORE_HEADER)
    headers = {h: _package_text(h) for h in header_names}
    extra = {}
    if fmi_version == "3.0":
        me = (MODEL_ME_FILE,) if model.continuous is not None else ()
        extra[BUILD_DESCRIPTION] = build_description_xml(block.name,
                                                         (MODEL_FILE, *me, wrapper_file))
    version = compiler_version(options.compiler)

    # everything that reaches the FMU, rendered with a placeholder for the GUID (which is
    # derived from the hash): the C sources, the options and compiler, modelDescription.xml
    provisional = Sources(block.name, {}, "", _GUID_PLACEHOLDER, model.feedthrough,
                          model.initial_dependencies, model.tunable, options, fmi_version,
                          model.continuous)
    xml0 = provisional.model_description(block)
    digest = hashlib.sha256()
    opts = repr(sorted(options.as_dict().items()))
    for part in (model.model_c, model.model_me_c, model.model_h, model.config, wrapper, core,
                 *headers.values(),
                 *extra.values(), opts, version, xml0):
        digest.update(part.encode("utf-8"))
        digest.update(b"\0")
    source_hash = digest.hexdigest()
    guid = "{" + str(uuid.uuid5(_GUID_NAMESPACE, source_hash)) + "}"
    config = model.config.replace(_GUID_PLACEHOLDER, guid)

    if model.model_me_c:
        extra[MODEL_ME_FILE] = model.model_me_c
    files = {MODEL_FILE: model.model_c, MODEL_HEADER: model.model_h, CONFIG_HEADER: config,
             wrapper_file: wrapper, CORE_HEADER: core, **headers, **extra}
    return Sources(block.name, files, source_hash, guid, model.feedthrough,
                   model.initial_dependencies, model.tunable, options, fmi_version,
                   model.continuous)


def _model_header(fns: list[ca.Function]) -> str:
    """Declarations of the generated functions (model.c and model_me.c), with a guard."""
    lines = [
        "/* Declarations of the CasADi-generated block functions (model.c, model_me.c). */\n",
        "#ifndef PTCZD_MODEL_H\n#define PTCZD_MODEL_H\n\n",
        "#ifndef casadi_real\n#define casadi_real double\n#endif\n",
        "#ifndef casadi_int\n#define casadi_int long long int\n#endif\n\n",
    ]
    for f in fns:
        lines.append(
            f"int {f.name()}(const casadi_real** arg, casadi_real** res, casadi_int* iw, "
            "casadi_real* w, int mem);\n"
        )
    lines.append("\n#endif\n")
    return "".join(lines)
