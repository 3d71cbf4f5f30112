"""The binary interface between the master and its compiled runner, defined once.

:data:`RUNNER_FIELDS` lists the fields of the runner's struct in order, each with its C type;
from it come both the C header that ``runner.c`` includes (:func:`c_header`, written into the
build folder when the runner is compiled) and the ctypes structure the master fills
(:class:`RunnerStruct`). The operation codes of a plan (:class:`OpKind`), the kinds of failure
the runner reports (:class:`FailKind`) and the FMI statuses (:class:`~.status.FmiStatus`) go into
the same header as C constants, so no number is written twice.
"""

from __future__ import annotations

import ctypes
import enum
from dataclasses import dataclass

from .status import FmiStatus

__all__ = [
    "OpKind",
    "FailKind",
    "FAIL_FUNCTIONS",
    "Field",
    "RUNNER_FIELDS",
    "HEADER_NAME",
    "RunnerStruct",
    "c_header",
]

#: File name under which :func:`c_header` is written next to the runner's source at build time.
HEADER_NAME = "ptczd_master_layout.h"


class OpKind(enum.IntEnum):
    """Kind of one operation of a plan (``Plan.op_kind``)."""

    GET = 0
    SET = 1
    STEP = 2
    ITER_BEGIN = 3
    ITER_END = 4


class FailKind(enum.IntEnum):
    """What the runner was doing when a run stopped (``fail_kind``)."""

    GET_REAL = 0
    SET_REAL = 1
    DO_STEP = 2
    GET_STATE = 5
    SET_STATE = 6
    NO_CONVERGENCE = 7
    PLAN = 8


#: The name a stop reports for each :class:`FailKind`.
FAIL_FUNCTIONS = {
    FailKind.GET_REAL: "fmi2GetReal",
    FailKind.SET_REAL: "fmi2SetReal",
    FailKind.DO_STEP: "fmi2DoStep",
    FailKind.GET_STATE: "fmi2GetFMUstate",
    FailKind.SET_STATE: "fmi2SetFMUstate",
    FailKind.NO_CONVERGENCE: "fixed-point iteration",
    FailKind.PLAN: "plan",
}


@dataclass(frozen=True)
class Field:
    """One field of the runner's struct.

    Parameters
    ----------
    name : str
        C and ctypes field name.
    c_type : str
        ``"long long"``, ``"double"`` or a pointer type (``"double *"``, ``"void **"``, ...).
    doc : str
        What it holds (a comment in the header).
    """

    name: str
    c_type: str
    doc: str = ""

    def __post_init__(self) -> None:
        if not (self.c_type in _SCALARS or self.c_type.endswith("*")):
            raise ValueError(
                f"field {self.name}: C type {self.c_type!r}; expected one of "
                f"{sorted(_SCALARS)} or a pointer"
            )

    @property
    def ctype(self) -> type:
        """The ctypes type of the field (every pointer is a ``c_void_p``)."""
        return ctypes.c_void_p if self.c_type.endswith("*") else _SCALARS[self.c_type]

    def declaration(self) -> str:
        sep = "" if self.c_type.endswith("*") else " "
        comment = f"  /* {self.doc} */" if self.doc else ""
        return f"    {self.c_type}{sep}{self.name};{comment}"


_SCALARS = {"long long": ctypes.c_longlong, "double": ctypes.c_double}

#: The runner's struct, field by field (its order is the memory layout).
RUNNER_FIELDS: tuple[Field, ...] = (
    # components
    Field("n_comp", "long long", "number of components"),
    Field("comp", "void **", "fmi2Component of each component"),
    Field("get_real", "void **", "fmi2GetReal of each component"),
    Field("set_real", "void **", "fmi2SetReal of each component"),
    Field("do_step", "void **", "fmi2DoStep of each component"),
    Field("get_state", "void **", "fmi2GetFMUstate of each component"),
    Field("set_state", "void **", "fmi2SetFMUstate of each component"),
    Field("state", "void **", "one saved state per component (NULL until first saved)"),
    Field("rates", "long long *", "rate of each component"),
    # value buffer and connection table
    Field("n_slots", "long long", "size of the value buffer"),
    Field("v", "double *", "value buffer"),
    Field("src", "long long *", "slot each input slot is set from"),
    Field("factor", "double *", "factor of each input slot"),
    Field("offset", "double *", "offset of each input slot"),
    Field("has_tf", "long long *", "1 where factor and offset apply"),
    # plan
    Field("op_kind", "long long *", "OpKind of each op"),
    Field("op_comp", "long long *", "component of each op (ITER_END: its ITER_BEGIN)"),
    Field("op_start", "long long *", "first entry of each op in op_slots"),
    Field("op_count", "long long *", "number of entries of each op"),
    Field("op_slots", "long long *", "slots of the ops"),
    Field("op_vr", "unsigned int *", "value reference of each op_slots entry"),
    Field("plan_start", "long long *", "first op of each plan"),
    Field("plan_count", "long long *", "number of ops of each plan"),
    Field("n_phases", "long long", "period of the activity pattern"),
    Field("scratch", "double *", "at least max(op_count) doubles"),
    Field("iter_prev", "double *", "previous sweep of each ITER_BEGIN (indexed by op_start)"),
    Field("iter_count", "long long *", "one per op"),
    # clock and options
    Field("t0", "double", "start time in s"),
    Field("h", "double", "base communication step in s"),
    Field("retry", "long long", "halvings of a failed doStep"),
    Field("max_iter", "long long", "sweeps of an algebraic loop"),
    Field("atol", "double", "absolute tolerance of the sweeps"),
    Field("rtol", "double", "relative tolerance of the sweeps"),
    # recording
    Field("record_every", "long long", "record every k-th point"),
    Field("n_rec", "long long", "number of recorded slots"),
    Field("rec_slots", "long long *", "recorded slots"),
    Field("rows", "double *", "capacity x (1 + n_rec)"),
    Field("last", "double *", "1 + n_rec: the last completed point (for a stop off the grid)"),
    Field("n_rows", "long long", "rows written"),
    # failure report
    Field("fail_comp", "long long", "component, -1 for the master"),
    Field("fail_kind", "long long", "FailKind"),
    Field("fail_status", "long long", "fmi2Status of the failed call, -1 for none"),
    Field("fail_point", "long long", "communication point of the failed transition"),
)


class RunnerStruct(ctypes.Structure):
    """The runner's struct as ctypes sees it (made from :data:`RUNNER_FIELDS`)."""

    _fields_ = [(f.name, f.ctype) for f in RUNNER_FIELDS]


def c_header() -> str:
    """The C header of the runner's interface: FMI function types, the constants of
    :class:`~.status.FmiStatus`, :class:`OpKind` and :class:`FailKind`, and the struct
    ``pt_runner`` laid out as :data:`RUNNER_FIELDS`."""
    guard = HEADER_NAME.upper().replace(".", "_")

    def enum_block(prefix: str, members: type[enum.IntEnum]) -> str:
        body = ", ".join(f"{prefix}{m.name} = {int(m)}" for m in members)
        return f"enum {{ {body} }};"

    lines = [
        "/* Generated by ptczd_cosim.master.layout.c_header(): do not edit. */",
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        "#include <stddef.h>",
        "",
        "typedef int (*pt_get_real)(void *, const unsigned int *, size_t, double *);",
        "typedef int (*pt_set_real)(void *, const unsigned int *, size_t, const double *);",
        "typedef int (*pt_do_step)(void *, double, double, int);",
        "typedef int (*pt_get_state)(void *, void **);",
        "typedef int (*pt_set_state)(void *, void *);",
        "",
        enum_block("PT_FMI_", FmiStatus),
        enum_block("OP_", OpKind),
        enum_block("FAIL_", FailKind),
        "",
        "typedef struct {",
        *(f.declaration() for f in RUNNER_FIELDS),
        "} pt_runner;",
        "",
        f"#endif /* {guard} */",
        "",
    ]
    return "\n".join(lines)
