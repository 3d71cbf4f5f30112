"""What the master reads from an FMI 2.0 or 3.0 Co-Simulation FMU's ``modelDescription.xml``.

:func:`read_fmu_info` reads the description straight from the archive with the package's one XML
parser (:func:`ptczd_cosim._xml.parse_xml`: no DTD, no entities, no network) and keeps what
running needs: the model identifier and GUID (FMI 3.0: instantiation token), whether the FMU can
get and set its state, and each variable's value reference, type, causality, variability, unit,
range and start value, and the ``ModelStructure`` output dependencies.

The attributes mean what the standards say (FMI 2.0 section 2.2, FMI 3.0 section 2.4): an
absent ``causality`` is ``local``; an absent ``variability`` is ``continuous`` in FMI 2.0, and in
FMI 3.0 ``fixed`` for parameters, ``continuous`` for floats and ``discrete`` otherwise; a
``unit``, ``min`` or ``max`` a variable does not give is its declared type's. An FMU that breaks
them (an unknown type, an undefined declared type, a causality its variability does not allow, a
dependency on a variable that does not exist) is refused with :class:`~ptczd_cosim.errors.FmuError`
naming the file, the element and its line.
"""

from __future__ import annotations

import hashlib
import math
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from .._xml import parse_xml
from ..errors import FmuError

__all__ = ["FmuVariable", "FmuInfo", "read_fmu_info", "file_sha256", "REAL_TYPES",
           "FMI_VERSIONS"]

#: Variable types the master reads and writes: FMI 2.0 ``Real``, FMI 3.0 ``Float64``.
REAL_TYPES = ("Real", "Float64")

#: The FMI versions the master runs.
FMI_VERSIONS = ("2.0", "3.0")

#: FMI 2.0 type elements of a ``ScalarVariable``
_TYPES2 = frozenset({"Real", "Integer", "Boolean", "String", "Enumeration"})
#: FMI 3.0 variable elements
_TYPES3 = frozenset({"Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32",
                     "Int64", "UInt64", "Boolean", "String", "Binary", "Enumeration", "Clock"})
_FLOATS = frozenset({"Real", "Float32", "Float64"})
_RANGED = _FLOATS | {"Enumeration", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32",
                     "Int64", "UInt64", "Integer"}

#: variability -> the causalities it allows (FMI 2.0 Table 2.2.7; FMI 3.0 adds
#: structuralParameter)
_ALLOWED = {
    "constant": frozenset({"output", "local"}),
    "fixed": frozenset({"parameter", "calculatedParameter", "local", "structuralParameter"}),
    "tunable": frozenset({"parameter", "calculatedParameter", "local", "structuralParameter"}),
    "discrete": frozenset({"input", "output", "local"}),
    "continuous": frozenset({"input", "output", "local", "independent"}),
}


def file_sha256(path: str | Path) -> str:
    """SHA-256 (hex) of the file ``path``."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass(frozen=True)
class FmuVariable:
    """One model variable as the master sees it.

    Attributes
    ----------
    name : str
        Its name in the model description.
    value_reference : int
        Its value reference.
    type : str
        ``Real``, ``Integer``, ... (FMI 2.0) or ``Float64``, ``Int32``, ... (FMI 3.0).
    causality, variability : str
        As the standard defines them (defaults resolved).
    unit : str
        Its unit, or its declared type's ("" when neither gives one).
    min, max : float or None
        Its declared range (None: unbounded on that side).
    start : str or None
        Its start value as written.
    description : str
        Its description ("" when it has none).
    """

    name: str
    value_reference: int
    type: str
    causality: str
    variability: str
    unit: str = ""
    min: float | None = None
    max: float | None = None
    start: str | None = None
    description: str = ""


@dataclass(frozen=True)
class FmuInfo:
    """What the master reads from one FMU's model description.

    Attributes
    ----------
    path : Path
        The FMU file.
    model_identifier : str
        The Co-Simulation interface's ``modelIdentifier`` (the shared library's name).
    guid : str
        FMI 2.0 ``guid`` or FMI 3.0 ``instantiationToken``.
    fmi_version : str
        ``"2.0"`` or ``"3.0"``.
    variables : mapping
        Name -> :class:`FmuVariable`, in the order of the model description.
    depends : mapping
        Output name -> frozenset of the input names it depends on directly (all inputs when
        ``ModelStructure`` gives no ``dependencies`` attribute, as FMI 2.0 prescribes).
    can_get_set_state : bool
        Whether the FMU declares ``canGetAndSetFMUstate``.
    sha256 : str
        SHA-256 of the FMU file.
    """

    path: Path
    model_identifier: str
    guid: str
    fmi_version: str
    variables: Mapping[str, FmuVariable]
    depends: Mapping[str, frozenset[str]]
    can_get_set_state: bool
    sha256: str

    def variable(self, name: str) -> FmuVariable:
        """The variable ``name`` (:class:`~ptczd_cosim.errors.FmuError` if there is none)."""
        try:
            return self.variables[name]
        except KeyError:
            raise FmuError(f"{self.path.name}: no variable {name!r}") from None

    def settable(self, name: str) -> FmuVariable:
        """The variable ``name`` if a value may be given to it (a Real parameter or input)."""
        v = self.variable(name)
        if v.type not in REAL_TYPES:
            raise FmuError(f"{self.path.name}: {name} is {v.type}; only Real values can be set")
        if v.causality not in ("parameter", "input") or v.variability == "constant":
            raise FmuError(
                f"{self.path.name}: {name} has causality {v.causality!r} and variability "
                f"{v.variability!r}; only parameters and inputs can be given values"
            )
        return v

    def check_value(self, name: str, value: float) -> float:
        """``value`` for the settable variable ``name`` if it lies in the range the FMU declares
        (``min``/``max`` of its model description), else :class:`FmuError` naming both."""
        v = self.settable(name)
        lo = -math.inf if v.min is None else v.min
        hi = math.inf if v.max is None else v.max
        if not lo <= float(value) <= hi:
            raise FmuError(f"{self.path.name}: {name} = {value!r}; expected a value in "
                           f"[{lo!r}, {hi!r}] (the range its model description declares)")
        return float(value)

    def real_outputs(self) -> list[str]:
        """Names of the Real outputs, in the order of the model description."""
        return [
            n for n, v in self.variables.items()
            if v.causality == "output" and v.type in REAL_TYPES
        ]

    def unit(self, name: str) -> str:
        """The unit of the variable ``name`` ("" when it has none)."""
        return self.variable(name).unit


class _Reader:
    """Reads one model description; every error names the file and the element's line."""

    def __init__(self, path: Path, root) -> None:
        self.path = path
        self.root = root

    def fail(self, elem, text: str) -> FmuError:
        line = "" if elem is None else f" (line {elem.sourceline})"
        return FmuError(f"{self.path.name}: modelDescription.xml{line}: {text}")

    def number(self, elem, attr: str, kind=float):
        text = elem.get(attr)
        if text is None:
            return None
        try:
            value = kind(text)
        except ValueError:
            what = "an integer" if kind is int else "a number"
            raise self.fail(elem, f"{attr} = {text!r}; expected {what}") from None
        if kind is float and math.isnan(value):
            raise self.fail(elem, f"{attr} = {text!r}; expected a number")
        return value

    def type_definitions(self, fmi3: bool) -> dict[str, dict[str, object]]:
        """Declared type name -> its ``unit``, ``min`` and ``max``."""
        types: dict[str, dict[str, object]] = {}
        defs = self.root.find("TypeDefinitions")
        if defs is None:
            return types
        for t in defs:
            if not isinstance(t.tag, str):
                continue
            if fmi3:
                elem = t
            else:
                elem = next((c for c in t if isinstance(c.tag, str)), None)
                if elem is None:
                    raise self.fail(t, f"SimpleType {t.get('name')!r} has no type element")
            types[t.get("name")] = {"unit": elem.get("unit"),
                                    "min": self.number(elem, "min"),
                                    "max": self.number(elem, "max")}
        return types

    def variables(self, fmi3: bool) -> list[FmuVariable]:
        types = self.type_definitions(fmi3)
        container = self.root.find("ModelVariables")
        if container is None:
            raise self.fail(None, "no <ModelVariables>")
        out = []
        for elem in container:
            if not isinstance(elem.tag, str):  # a comment or processing instruction
                continue
            name = elem.get("name")
            if not name:
                raise self.fail(elem, "a variable without a name")
            if fmi3:
                if elem.tag not in _TYPES3:
                    raise self.fail(elem, f"{name}: unknown variable type <{elem.tag}>")
                value = elem
            else:
                if elem.tag != "ScalarVariable":
                    raise self.fail(elem, f"<{elem.tag}> in <ModelVariables>; expected "
                                          "<ScalarVariable>")
                value = next((c for c in elem if c.tag in _TYPES2), None)
                if value is None:
                    raise self.fail(elem, f"{name}: no type element (one of {sorted(_TYPES2)})")
            vr = self.number(elem, "valueReference", int)
            if vr is None or vr < 0:
                raise self.fail(elem, f"{name}: valueReference = {elem.get('valueReference')!r};"
                                      " expected an integer >= 0")
            kind = value.tag
            causality = elem.get("causality", "local")
            variability = elem.get("variability")
            if variability is None:
                if not fmi3:
                    variability = "continuous"
                elif causality in ("parameter", "calculatedParameter", "structuralParameter"):
                    variability = "fixed"
                else:
                    variability = "continuous" if kind in _FLOATS else "discrete"
            if causality not in _ALLOWED.get(variability, ()):
                raise self.fail(elem, f"{name}: causality {causality!r} with variability "
                                      f"{variability!r} (an illegal combination)")
            declared = value.get("declaredType")
            base: dict[str, object] = {}
            if declared is not None:
                if declared not in types:
                    raise self.fail(elem, f"{name}: declaredType {declared!r} is not defined "
                                          "in <TypeDefinitions>")
                base = types[declared]
            unit = lo = hi = None
            if kind in _FLOATS:
                unit = value.get("unit") or base.get("unit")
            if kind in _RANGED:
                lo = self.number(value, "min")
                hi = self.number(value, "max")
                lo = base.get("min") if lo is None else lo
                hi = base.get("max") if hi is None else hi
            start = value.get("start")
            if fmi3 and kind in ("Binary", "String"):
                first = elem.find("Start")
                start = None if first is None else first.get("value")
            fields = dict(value_reference=vr, type=kind, causality=causality,
                          variability=variability, unit=unit or "", min=lo, max=hi,
                          start=start, description=elem.get("description") or "")
            out.append(FmuVariable(name=name, **fields))
            if fmi3:  # an alias is the same variable under another name
                for alias in elem.findall("Alias"):
                    out.append(FmuVariable(name=alias.get("name"), **{
                        **fields, "description": alias.get("description") or fields[
                            "description"]}))
        return out

    def outputs(self, fmi3: bool, variables: list[FmuVariable]) -> list[tuple]:
        """(output variable, dependencies or None) of ``ModelStructure``."""
        if fmi3:
            by_vr: dict[int, FmuVariable] = {}
            for v in variables:  # an alias (listed after its variable) names the same one
                by_vr.setdefault(v.value_reference, v)
            elems = self.root.findall("ModelStructure/Output")
            key, lookup = "valueReference", by_vr.get
        else:
            elems = self.root.findall("ModelStructure/Outputs/Unknown")
            key = "index"

            def lookup(k):
                return variables[k - 1] if 1 <= k <= len(variables) else None

        out = []
        for u in elems:
            ref = self.number(u, key, int)
            var = None if ref is None else lookup(ref)
            if var is None:
                raise self.fail(u, f"output {key} = {u.get(key)!r} names no model variable")
            deps = u.get("dependencies")
            if deps is None:
                out.append((var, None))
                continue
            named = []
            for word in deps.split():
                try:
                    d = lookup(int(word))
                except ValueError:
                    d = None
                if d is None:
                    raise self.fail(u, f"output {var.name}: dependency {word!r} names no model "
                                       "variable")
                named.append(d)
            out.append((var, named))
        return out


def read_fmu_info(path: str | Path) -> FmuInfo:
    """Read the model description of an FMI 2.0 or 3.0 Co-Simulation FMU.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.

    Returns
    -------
    FmuInfo

    Raises
    ------
    FmuError
        For a missing file, one that is not a zip archive or has no ``modelDescription.xml``,
        XML that is not well formed, an FMI version other than 2.0 and 3.0, an FMU without a
        Co-Simulation interface, or a description that breaks the standard (named with its line).
    """
    path = Path(path)
    if not path.exists():
        raise FmuError(f"{path}: no such FMU")
    try:
        with zipfile.ZipFile(path) as zf:
            data = zf.read("modelDescription.xml")
    except KeyError:
        raise FmuError(f"{path}: cannot read modelDescription.xml: the archive has none"
                       ) from None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, OSError) as exc:
        raise FmuError(f"{path}: cannot read modelDescription.xml: not an FMU (a zip "
                       f"archive): {exc}") from None
    root = parse_xml(data, f"{path}: modelDescription.xml", "model description", FmuError)
    version = root.get("fmiVersion")
    if version not in FMI_VERSIONS:
        raise FmuError(
            f"{path.name}: FMI version {version}; the master runs FMI 2.0 and 3.0 FMUs"
        )
    fmi3 = version == "3.0"
    cs = root.find("CoSimulation")
    if cs is None:
        raise FmuError(f"{path.name}: not a Co-Simulation FMU")
    reader = _Reader(path, root)
    identifier = cs.get("modelIdentifier")
    if not identifier:
        raise reader.fail(cs, "<CoSimulation> has no modelIdentifier")
    guid = root.get("instantiationToken" if fmi3 else "guid")
    if guid is None:
        raise reader.fail(root, f"no {'instantiationToken' if fmi3 else 'guid'}")
    variables = reader.variables(fmi3)
    by_name: dict[str, FmuVariable] = {}
    for v in variables:
        if v.name in by_name:
            raise reader.fail(None, f"variable {v.name!r} is declared twice")
        by_name[v.name] = v
    inputs = [v.name for v in variables if v.causality == "input"]
    depends = {}
    for var, deps in reader.outputs(fmi3, variables):
        if deps is None:
            depends[var.name] = frozenset(inputs)
        else:
            depends[var.name] = frozenset(d.name for d in deps if d.causality == "input")
    state = cs.get("canGetAndSetFMUState" if fmi3 else "canGetAndSetFMUstate")
    return FmuInfo(
        path=path,
        model_identifier=identifier,
        guid=guid,
        fmi_version=version,
        variables=by_name,
        depends=depends,
        can_get_set_state=state in ("true", "1"),
        sha256=file_sha256(path),
    )
