"""The master's own FMU loading against fmpy's: the model description it reads (every field the
master uses, on FMI 2.0 and 3.0 FMUs and on hand-written descriptions with declared types,
aliases and defaults), the bad FMUs it refuses with a message naming the file and the element,
and its ctypes instances stepping an FMU as fmpy's ``FMU2Slave``/``FMU3Slave`` do."""

from __future__ import annotations

import ctypes
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from support.blocks import BUILDERS

from ptczd_cosim.errors import FmiCallError, FmuError
from ptczd_cosim.master.description import read_fmu_info
from ptczd_cosim.master.instances import FmuInstance, binary_folder

#: test blocks with inputs, outputs, parameters, ranges and direct feedthrough between them
BLOCKS = ("ramp", "integrator", "gain", "guarded", "sum_gain")


@pytest.fixture(scope="module")
def fmus3(tmp_path_factory) -> dict[str, Path]:
    """The test blocks as FMI 3.0 FMUs."""
    from ptczd_cosim.fmu import export_fmu

    root = tmp_path_factory.mktemp("description3")
    return {n: export_fmu(BUILDERS[n](), root / f"{n}.fmu", fmi_version="3.0") for n in BLOCKS}


def _fmpy_view(path: Path) -> dict:
    """What the master reads, as fmpy's ``read_model_description`` gives it (the unit falls back
    on the declared type's, as the standard says)."""
    md = read_model_description(str(path), validate=False)
    variables = {}
    for v in md.modelVariables:
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        variables[v.name] = (v.valueReference, v.type, v.causality, v.variability, unit or "",
                             None if v.min is None else float(v.min),
                             None if v.max is None else float(v.max), v.start)
    inputs = frozenset(v.name for v in md.modelVariables if v.causality == "input")
    depends = {u.variable.name: inputs if u.dependencies is None else
               frozenset(d.name for d in u.dependencies if d.causality == "input")
               for u in md.outputs}
    return {"guid": md.guid, "version": md.fmiVersion,
            "identifier": md.coSimulation.modelIdentifier,
            "state": bool(md.coSimulation.canGetAndSetFMUstate),
            "variables": variables, "depends": depends}


def _our_view(path: Path) -> dict:
    info = read_fmu_info(path)
    variables = {n: (v.value_reference, v.type, v.causality, v.variability, v.unit, v.min,
                     v.max, v.start) for n, v in info.variables.items()}
    return {"guid": info.guid, "version": info.fmi_version,
            "identifier": info.model_identifier, "state": info.can_get_set_state,
            "variables": variables, "depends": dict(info.depends)}


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("name", BLOCKS)
def test_description_reads_what_fmpy_reads(name, version, fmus, fmus3):
    path = fmus[name] if version == "2.0" else fmus3[name]
    ours, theirs = _our_view(path), _fmpy_view(path)
    assert ours == theirs
    # the comparison is not empty: the block has variables, and outputs with dependencies
    assert ours["variables"] and ours["depends"]
    assert list(read_fmu_info(path).variables) == list(theirs["variables"])


#: a hand-written FMI 2.0 description: a declared type with a unit, defaults of causality and
#: variability, an output without and one with dependencies
MD2 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="m" guid="{g-2}">
  <CoSimulation modelIdentifier="m" canGetAndSetFMUstate="false"/>
  <TypeDefinitions>
    <SimpleType name="Length"><Real unit="m"/></SimpleType>
  </TypeDefinitions>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input">
       <Real declaredType="Length" start="0.5"/></ScalarVariable>
    <ScalarVariable name="k" valueReference="1" causality="parameter" variability="fixed">
       <Real unit="1" min="-1" max="2" start="1"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="2" causality="output">
       <Real declaredType="Length" unit="mm"/></ScalarVariable>
    <ScalarVariable name="z" valueReference="3" causality="output"><Real/></ScalarVariable>
    <ScalarVariable name="x" valueReference="4"><Real/></ScalarVariable>
    <ScalarVariable name="n" valueReference="0" causality="output" variability="discrete">
       <Integer/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="3"/>
      <Unknown index="4" dependencies="1 2"/>
      <Unknown index="6" dependencies=""/></Outputs>
  </ModelStructure>
</fmiModelDescription>
"""

#: the same in FMI 3.0, with an alias and the defaults of FMI 3.0's variability
MD3 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="m" instantiationToken="{g-3}">
  <CoSimulation modelIdentifier="m" canGetAndSetFMUState="true"/>
  <TypeDefinitions><Float64Type name="Length" unit="m"/></TypeDefinitions>
  <ModelVariables>
    <Float64 name="u" valueReference="0" causality="input" declaredType="Length" start="0.5"/>
    <Float64 name="k" valueReference="1" causality="parameter" unit="1" min="-1" max="2" start="1"/>
    <Float64 name="y" valueReference="2" causality="output" declaredType="Length" unit="mm">
      <Alias name="y_alias"/></Float64>
    <Float64 name="z" valueReference="3" causality="output"/>
    <Int32 name="n" valueReference="4" causality="output"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2"/>
    <Output valueReference="3" dependencies="0 1"/>
    <Output valueReference="4" dependencies=""/>
  </ModelStructure>
</fmiModelDescription>
"""


def _fmu(tmp_path: Path, xml: str | bytes | None, name: str = "m.fmu",
         extra: dict[str, bytes] | None = None) -> Path:
    path = tmp_path / name
    with zipfile.ZipFile(path, "w") as zf:
        if xml is not None:
            zf.writestr("modelDescription.xml", xml)
        for member, data in (extra or {}).items():
            zf.writestr(member, data)
    return path


@pytest.mark.parametrize("xml", [MD2, MD3], ids=["fmi2", "fmi3"])
def test_hand_written_description_reads_what_fmpy_reads(xml, tmp_path):
    path = _fmu(tmp_path, xml)
    ours, theirs = _our_view(path), _fmpy_view(path)
    assert ours == theirs
    info = read_fmu_info(path)
    # what the comparison covers: a declared type's unit, an own unit over it, the defaults
    assert (info.unit("u"), info.unit("y"), info.unit("z")) == ("m", "mm", "")
    assert info.variables["u"].variability == "continuous"
    assert (info.depends["y"], info.depends["z"], info.depends["n"]) == ({"u"}, {"u"}, set())


def test_declared_range_applies_where_the_variable_gives_none(tmp_path):
    """FMI 2.0 section 2.2.3: a variable's ``min``/``max`` default to its declared type's."""
    xml = MD2.replace('<Real unit="m"/>', '<Real unit="m" min="0" max="3"/>')
    info = read_fmu_info(_fmu(tmp_path, xml))
    assert (info.variables["u"].min, info.variables["u"].max) == (0.0, 3.0)
    with pytest.raises(FmuError, match=r"u = 4.0; expected a value in \[0.0, 3.0\]"):
        info.check_value("u", 4.0)


#: (what is wrong, the description or file, words of the message)
BAD = {
    "not a zip": (b"not a zip", ["m.fmu", "not an FMU"]),
    "no description": (None, ["m.fmu", "has none"]),
    "not well formed": (MD2[:200], ["m.fmu", "not well-formed XML"]),
    "doctype": (MD2.replace("<fmiModelDescription", "<!DOCTYPE x [<!ENTITY e 'x'>]>\n"
                            "<fmiModelDescription", 1), ["document type declaration"]),
    "fmi 1.0": (MD2.replace('fmiVersion="2.0"', 'fmiVersion="1.0"'), ["FMI version 1.0"]),
    "model exchange only": (MD2.replace("<CoSimulation", "<ModelExchange"),
                            ["not a Co-Simulation FMU"]),
    "undefined declared type": (MD2.replace('declaredType="Length" start', 'declaredType="Area"'
                                            ' start'), ["line 8", "declaredType 'Area'"]),
    "illegal causality": (MD2.replace('causality="parameter" variability="fixed"',
                                      'causality="parameter" variability="continuous"'),
                          ["line 10", "illegal combination"]),
    "bad value reference": (MD2.replace('valueReference="4"', 'valueReference="four"'),
                            ["line 15", "valueReference = 'four'"]),
    "no type element": (MD2.replace('valueReference="4"><Real/>', 'valueReference="4">'),
                        ["line 15", "no type element"]),
    "output index out of range": (MD2.replace('<Unknown index="3"/>', '<Unknown index="9"/>'),
                                  ["index = '9' names no model variable"]),
    "dependency out of range": (MD2.replace('dependencies="1 2"', 'dependencies="1 7"'),
                                ["dependency '7' names no model variable"]),
    "name twice": (MD3.replace('name="z"', 'name="k"'), ["'k' is declared twice"]),
    "bad range": (MD2.replace('min="-1"', 'min="low"'), ["line 11", "min = 'low'"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_description_is_refused_naming_the_problem(case, tmp_path):
    data, words = BAD[case]
    if isinstance(data, bytes):
        path = tmp_path / "m.fmu"
        path.write_bytes(data)
    else:
        path = _fmu(tmp_path, data)
    with pytest.raises(FmuError) as err:
        read_fmu_info(path)
    for word in words:
        assert word in str(err.value), (word, str(err.value))


def test_missing_fmu_and_missing_binary_are_named(tmp_path):
    with pytest.raises(FmuError, match="no such FMU"):
        read_fmu_info(tmp_path / "nothing.fmu")
    info = read_fmu_info(_fmu(tmp_path, MD2))
    folder, ext = binary_folder("2.0")
    with pytest.raises(FmuError, match=rf"cannot instantiate 'c': no shared library "
                                       rf"binaries/{folder}/m{ext}"):
        FmuInstance("c", info).__enter__()


def test_unsafe_member_is_refused(fmus, tmp_path):
    src = fmus["ramp"]
    path = tmp_path / "ramp.fmu"
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(path, "w") as b:
        for item in a.infolist():
            b.writestr(item, a.read(item))
        b.writestr("../evil.txt", b"x")
    with pytest.raises(FmuError, match="unsafe member name '../evil.txt'"):
        FmuInstance("c", read_fmu_info(path)).__enter__()
    assert not (tmp_path.parent / "evil.txt").exists()


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_instance_steps_as_fmpy_does(version, fmus, fmus3, tmp_path):
    """The integrator through our ctypes instance and through fmpy's slave classes: the same
    outputs after each step, bit for bit (the same FMI calls with the same arguments)."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    path = fmus["integrator"] if version == "2.0" else fmus3["integrator"]
    info = read_fmu_info(path)
    u, y = info.variable("u").value_reference, info.variable("y").value_reference
    inputs = [0.25 * k - 1.0 for k in range(8)]
    ours = []
    with FmuInstance("ours", info) as inst:
        inst.initialize(0.0, 1.0, {})
        calls, c = inst.calls(), ctypes.c_void_p(inst.component)
        vr_u, vr_y = (ctypes.c_uint * 1)(u), (ctypes.c_uint * 1)(y)
        value = (ctypes.c_double * 1)()
        for k, x in enumerate(inputs):
            value[0] = x
            assert calls["set_real"](c, vr_u, 1, value) == 0
            inst.do_step(k * 0.125, 0.125)
            assert calls["get_real"](c, vr_y, 1, value) == 0
            ours.append(value[0])
    theirs = []
    unzipped = extract(str(path), unzipdir=tmp_path / "fmpy")
    cls = FMU2Slave if version == "2.0" else FMU3Slave
    fmu = cls(guid=info.guid, unzipDirectory=str(unzipped),
              modelIdentifier=info.model_identifier, instanceName="theirs")
    fmu.instantiate()
    try:
        if version == "2.0":
            fmu.setupExperiment(startTime=0.0, stopTime=1.0)
            fmu.enterInitializationMode()
        else:
            fmu.enterInitializationMode(startTime=0.0, stopTime=1.0)
        fmu.exitInitializationMode()
        for k, x in enumerate(inputs):
            (fmu.setReal if version == "2.0" else fmu.setFloat64)([u], [x])
            fmu.doStep(currentCommunicationPoint=k * 0.125, communicationStepSize=0.125)
            theirs.append((fmu.getReal if version == "2.0" else fmu.getFloat64)([y])[0])
        fmu.terminate()
    finally:
        fmu.freeInstance()
    assert ours == theirs and len(set(ours)) > 1


def test_failed_call_names_function_and_status(fmus):
    """A value the FMU refuses: FmiCallError names the function and the status, the FMU's log
    says why; the instance is freed all the same."""
    info = read_fmu_info(fmus["guarded"])
    with FmuInstance("g", info) as inst:
        inst.initialize(0.0, 10.0, {"u": 1.0})  # x = t passes x_max = 1 after 1 s
        with pytest.raises(FmiCallError, match="g: fmi2DoStep returned fmi2") as err:
            for k in range(1000):
                inst.do_step(k * 0.01, 0.01)
        assert 100 <= k <= 101, k
        assert err.value.function == "fmi2DoStep" and err.value.status >= 2
        assert inst.messages, "the FMU logged why"
    assert not inst.live
