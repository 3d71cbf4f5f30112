"""The runner's binary interface: the generated C header and the ctypes structure agree.

The check is independent of both generators: a C compiler reports ``offsetof`` and ``sizeof`` of
the struct and the values of the constants as it sees them in the header, and they are compared
with ctypes' offsets and the Python enums.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess

import pytest

from ptczd_cosim.master.fastpath import RUNNER_SOURCE
from ptczd_cosim.master.layout import (
    HEADER_NAME,
    RUNNER_FIELDS,
    FailKind,
    Field,
    OpKind,
    RunnerStruct,
    c_header,
)
from ptczd_cosim.master.status import FmiStatus, status_name

CONSTANTS = [("PT_FMI_", FmiStatus), ("OP_", OpKind), ("FAIL_", FailKind)]


@pytest.fixture(scope="module")
def compiled_layout(tmp_path_factory):
    """What the C compiler makes of the header: field -> (offset, size), the struct's size and
    every constant's value."""
    cc = shutil.which("gcc")
    # the project compiles every FMU and the fast path with gcc: without it this check, like
    # the rest of the suite, cannot be carried out, which is a failure, not a skip
    assert cc is not None, "gcc not found on PATH; the project needs a C compiler"
    d = tmp_path_factory.mktemp("layout")
    (d / HEADER_NAME).write_text(c_header())
    lines = [f'#include "{HEADER_NAME}"', "#include <stdio.h>", "int main(void) {"]
    for f in RUNNER_FIELDS:
        lines.append(
            f'    printf("field {f.name} %zu %zu\\n", offsetof(pt_runner, {f.name}), '
            f"sizeof(((pt_runner *)0)->{f.name}));"
        )
    lines.append('    printf("struct %zu\\n", sizeof(pt_runner));')
    for prefix, members in CONSTANTS:
        for m in members:
            lines.append(f'    printf("const {prefix}{m.name} %d\\n", (int){prefix}{m.name});')
    lines += ["    return 0;", "}"]
    (d / "probe.c").write_text("\n".join(lines) + "\n")
    exe = d / "probe"
    subprocess.run(
        [cc, "-std=c99", "-Wall", "-Werror", f"-I{d}", str(d / "probe.c"), "-o", str(exe)],
        check=True,
    )
    out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    fields, consts, size = {}, {}, None
    for line in out.splitlines():
        kind, *rest = line.split()
        if kind == "field":
            fields[rest[0]] = (int(rest[1]), int(rest[2]))
        elif kind == "const":
            consts[rest[0]] = int(rest[1])
        else:
            size = int(rest[0])
    return fields, consts, size


def test_ctypes_structure_has_the_c_layout(compiled_layout):
    fields, _, size = compiled_layout
    assert list(fields) == [f.name for f in RUNNER_FIELDS]
    for f in RUNNER_FIELDS:
        described = getattr(RunnerStruct, f.name)
        assert (described.offset, described.size) == fields[f.name], f.name
    assert ctypes.sizeof(RunnerStruct) == size


def test_header_constants_are_the_python_enums(compiled_layout):
    _, consts, _ = compiled_layout
    expected = {f"{p}{m.name}": int(m) for p, members in CONSTANTS for m in members}
    assert consts == expected


def test_runner_uses_the_generated_header_only():
    source = RUNNER_SOURCE.read_text()
    assert f'#include "{HEADER_NAME}"' in source
    # no second, hand-kept copy of the struct or of the constants
    assert "typedef struct" not in source and "enum {" not in source


def test_fields_reject_an_unknown_c_type():
    with pytest.raises(ValueError, match="C type 'float'"):
        Field("x", "float")


@pytest.mark.parametrize(
    "code, name",
    [
        (0, "fmi2OK"),
        (1, "fmi2Warning"),
        (2, "fmi2Discard"),
        (3, "fmi2Error"),
        (4, "fmi2Fatal"),
        (5, "fmi2Pending"),
        (6, "status 6"),
        (-1, "status -1"),
    ],
)
def test_status_names_follow_the_fmi_standard(code, name):
    # fmi2Status values of the FMI 2.0 standard (fmi2FunctionTypes.h)
    assert status_name(code) == name
