"""SSP 1.0 read/write: round trips, the standard's schemas (as shipped with fmpy), fmpy's reader."""

from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path

import pytest
from fmpy.ssp.ssd import read_ssd as fmpy_read_ssd
from fmpy.ssp.ssd import validate_tree
from lxml import etree

from ptczd_cosim.errors import SimulationError
from ptczd_cosim.ssp import (
    Component,
    Connection,
    Connector,
    DefaultExperiment,
    ParameterBinding,
    ParameterSet,
    ScenarioAnnotation,
    ScenarioInfo,
    SystemStructure,
    open_system,
    read_ssd,
    read_ssv,
    write_ssd,
    write_ssp,
    write_ssv,
)


def _structure() -> SystemStructure:
    inline = ParameterSet("ctrl", {"k": 0.25, "J[1,2]": -1e-300})
    external = ParameterSet("system", {"plant.m": 1.5, "ctrl.k": 0.5})
    return SystemStructure(
        name="loop",
        description="a plant and a controller",
        components=(
            Component(
                "plant",
                "resources/plant.fmu",
                (Connector("u", "input", "N"), Connector("y", "output", "m")),
            ),
            Component(
                "ctrl",
                "resources/ctrl.fmu",
                (Connector("e", "input"), Connector("u", "output", "N")),
                parameter_bindings=(ParameterBinding(inline),),
                rate=10,
            ),
        ),
        connections=(
            Connection("plant", "y", "ctrl", "e", factor=-2.0, offset=0.1),
            Connection("ctrl", "u", "plant", "u"),
        ),
        parameter_bindings=(ParameterBinding(external, source="resources/system.ssv"),),
        default_experiment=DefaultExperiment(0.5, 10.5, 1e-3, "jacobi"),
        scenario=SCENARIO,
    )


#: the scenario annotation every structure of these tests carries (other tools ignore it)
SCENARIO = ScenarioAnnotation("ctr", "oznd", 1.3, 9.2, 0.5, (1.0, 0.1), (2.0, 3.5))
MODELS = Path(__file__).resolve().parents[1] / "models"


def test_ssd_round_trip(tmp_path):
    s = _structure()
    read = read_ssd(write_ssd(s, tmp_path / "SystemStructure.ssd"))
    assert read == s


def test_parameter_values_apply_system_then_component_bindings():
    values = _structure().parameter_values()
    # the component's own binding (k = 0.25) overrides the system's (ctrl.k = 0.5)
    assert values == {"plant": {"m": 1.5}, "ctrl": {"k": 0.25, "J[1,2]": -1e-300}}


def test_written_files_validate_against_the_ssp_schemas(tmp_path):
    s = _structure()
    ssd = write_ssd(s, tmp_path / "SystemStructure.ssd")
    validate_tree(etree.parse(str(ssd)).getroot(), "SystemStructureDescription.xsd")
    ssv = tmp_path / "resources" / "system.ssv"
    validate_tree(etree.parse(str(ssv)).getroot(), "SystemStructureParameterValues.xsd")
    assert read_ssv(ssv) == ParameterSet("system", {"plant.m": 1.5, "ctrl.k": 0.5})


def test_fmpy_reads_our_ssp(tmp_path):
    fmu = tmp_path / "dummy.fmu"
    fmu.write_bytes(b"not opened by the reader")
    ssp = write_ssp(
        _structure(), tmp_path / "loop.ssp", {"resources/plant.fmu": fmu, "resources/ctrl.fmu": fmu}
    )
    with zipfile.ZipFile(ssp) as zf:
        assert sorted(zf.namelist()) == [
            "SystemStructure.ssd",
            "resources/ctrl.fmu",
            "resources/plant.fmu",
            "resources/system.ssv",
        ]
    theirs = fmpy_read_ssd(str(ssp))  # validates against the SSD schema
    comps = {c.name: c for c in theirs.system.elements}
    assert comps["ctrl"].source == "resources/ctrl.fmu"
    assert [(k.name, k.kind) for k in comps["plant"].connectors] == [
        ("u", "input"),
        ("y", "output"),
    ]
    ends = {
        (c.startElement, c.startConnector, c.endElement, c.endConnector)
        for c in theirs.system.connections
    }
    assert ends == {("plant", "y", "ctrl", "e"), ("ctrl", "u", "plant", "u")}
    values = {
        p.name: float(p.value)
        for b in theirs.system.parameterBindings
        for ps in b.parameterValues
        for p in ps.parameters
    }
    assert values == {"plant.m": 1.5, "ctrl.k": 0.5}


def test_open_system_reads_an_ssp_and_removes_its_extraction(tmp_path):
    fmu = tmp_path / "dummy.fmu"
    fmu.write_bytes(b"x")
    ssp = write_ssp(
        _structure(), tmp_path / "loop.ssp", {"resources/plant.fmu": fmu, "resources/ctrl.fmu": fmu}
    )
    with open_system(ssp) as (s, base):
        assert s == _structure()
        assert (base / "resources" / "plant.fmu").read_bytes() == b"x"
    assert not base.exists()


def test_open_system_reads_an_ssd_next_to_its_fmus(tmp_path):
    write_ssd(_structure(), tmp_path / "loop.ssd")
    with open_system(tmp_path / "loop.ssd") as (s, base):
        assert s == _structure() and base == tmp_path


def test_ssv_keeps_every_double_exactly(tmp_path):
    values = {"a": 0.1, "b": 1 / 3, "c": 5e-324, "d": -1.7976931348623157e308}
    assert read_ssv(write_ssv(ParameterSet("p", values), tmp_path / "p.ssv")).values == values


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: Connector("x", "sideways"), "kind"),
        (lambda: Component("a.b", "x.fmu"), "without '.'"),
        (lambda: Component("a", "x.fmu", rate=0), "rate"),
        (lambda: ParameterSet("p", {"x": float("nan")}), "finite"),
        (lambda: DefaultExperiment(1.0, 0.5), "stop_time"),
        (lambda: DefaultExperiment(0.0, 1.0, algorithm="rk4"), "algorithm"),
        (lambda: SystemStructure("s", (Component("a", "a.fmu"), Component("a", "b.fmu"))), "twice"),
        (
            lambda: SystemStructure(
                "s",
                (Component("a", "a.fmu", (Connector("y", "output"),)),),
                (Connection("a", "y", "b", "u"),),
            ),
            "not a component",
        ),
        (
            lambda: SystemStructure(
                "s",
                (Component("a", "a.fmu", (Connector("y", "output"),)),),
                (Connection("a", "y", "a", "u"),),
            ),
            "no connector",
        ),
    ],
)
def test_bad_structures_are_rejected_with_the_value(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_an_input_connected_twice_is_rejected():
    a = Component("a", "a.fmu", (Connector("y", "output"), Connector("u", "input")))
    with pytest.raises(ValueError, match="more than once"):
        SystemStructure("s", (a,), (Connection("a", "y", "a", "u"), Connection("a", "y", "a", "u")))


def test_missing_fmu_for_a_source_is_an_error(tmp_path):
    from ptczd_cosim.errors import ExportError

    with pytest.raises(ExportError, match="resources/ctrl.fmu"):
        write_ssp(_structure(), tmp_path / "x.ssp", {"resources/plant.fmu": Path(__file__)})


def test_parameter_mappings_are_refused_not_ignored(tmp_path):
    from ptczd_cosim.errors import SimulationError

    ssd = write_ssd(_structure(), tmp_path / "SystemStructure.ssd")
    text = ssd.read_text().replace(
        "</ssd:ParameterValues>", '</ssd:ParameterValues><ssd:ParameterMapping source="m.ssm"/>', 1
    )
    ssd.write_text(text)
    with pytest.raises(SimulationError, match="ParameterMapping"):
        read_ssd(ssd)


def test_scenario_info_reads_the_annotation_and_the_system(tmp_path):
    info = ScenarioInfo.from_ssd(write_ssd(_structure(), tmp_path / "SystemStructure.ssd"))
    assert info.annotation == SCENARIO
    assert (info.name, info.description) == ("loop", "a plant and a controller")
    assert (info.step, info.stop_time, dict(info.rates)) == (1e-3, 10.5, {"ctrl": 10})
    assert (info.robot, info.method, info.t_control, info.t_conv) == ("ctr", "oznd", 1.3, 0.5)
    assert info.actuator_scale == (1.0, 0.1) and info.push_window == (2.0, 3.5)
    plain = dataclasses.replace(_structure(), scenario=None)
    with pytest.raises(SimulationError, match="no org.ptczd-cosim.scenario annotation"):
        ScenarioInfo.from_ssd(write_ssd(plain, tmp_path / "plain.ssd"))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"robot": "snake"}, "robot 'snake'"),
        ({"method": "pid"}, "method 'pid'"),
        ({"t_control": 0.0}, "t_control = 0.0 s; expected > 0"),
        ({"push_window": (3.0, 2.0)}, "start < end"),
        ({"push_window": (1.0,)}, "expected 2 finite numbers"),
    ],
)
def test_bad_scenario_annotations_are_rejected(kwargs, match):
    base = dict(robot="cdr", method="ours", t_control=1.3, duration=10.0, t_conv=1.0)
    with pytest.raises(ValueError, match=match):
        ScenarioAnnotation(**{**base, **kwargs})


@pytest.mark.parametrize("ssd", sorted(MODELS.glob("*.ssd")), ids=lambda p: p.stem)
def test_every_model_validates_and_fmpy_reads_it(ssd, tmp_path):
    validate_tree(etree.parse(str(ssd)).getroot(), "SystemStructureDescription.xsd")
    ssp = tmp_path / f"{ssd.stem}.ssp"  # fmpy reads archives: the file's bytes as they are
    with zipfile.ZipFile(ssp, "w") as zf:
        zf.write(ssd, "SystemStructure.ssd")
        zf.write(ssd.with_suffix(".ssv"), ssd.with_suffix(".ssv").name)
    theirs = fmpy_read_ssd(str(ssp))
    assert {c.name for c in theirs.system.elements} >= {"controller", "plant", "reference"}
    assert ScenarioInfo.from_ssd(ssd).name == ssd.stem
