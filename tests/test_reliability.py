"""Bad input and faults end in one-line errors with the documented exit codes, never in a
crash, a traceback or a lost output.

Each family is driven from the outside, as a user meets it: the FMU's C code through its
serialised state (in a subprocess, so a crash is a return code), the command line in-process
(exit code and the one line on stderr), file output under a file-size limit in a subprocess.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
#: mutations of the serialised state per FMU (the wrapper must reject or survive every one)
FUZZ_MUTATIONS = 10_000


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(HERE.parent), str(HERE)])
    return env


# ------------------------------------------------------------------------------ FMU state
@pytest.mark.parametrize(("block", "seed"), [("guarded", 1), ("integrator", 2)])
def test_fuzzed_states_never_crash(fmus, block, seed):
    """Random mutations of a serialised state are rejected by fmi2DeSerializeFMUstate or, when
    the body is a valid state, survive fmi2SetFMUstate, fmi2DoStep and fmi2GetReal: the child
    process ends normally (a segfault gives -11 here; the wrapper before its state check
    indexed its mode names by a corrupt mode)."""
    proc = subprocess.run(
        [sys.executable, str(HERE / "support" / "state_fuzz.py"), str(fmus[block]),
         str(FUZZ_MUTATIONS), str(seed)],
        capture_output=True, text=True, env=_child_env(), timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    counts = dict(kv.split("=") for kv in proc.stdout.split())
    assert int(counts["mutations"]) == FUZZ_MUTATIONS
    # both outcomes occur, so the check neither accepts everything nor rejects everything
    assert int(counts["accepted"]) > 0 and int(counts["rejected"]) > 0


# ------------------------------------------------------------------------------ the command line
def _cli(argv, capsys):
    """Run ``ptczd-cosim ARGV`` in-process: (exit status, stdout, stderr)."""
    from ptczd_cosim.cli import main

    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's usage errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def _one_line_error(err: str) -> str:
    """The single line on stderr, which is not a traceback."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture(scope="module")
def system_dir(fmus, tmp_path_factory):
    """A folder with a two-component system as ``system.ssd`` + ``system.ssv`` (a ramp into
    the guarded integrator) and its FMUs under ``resources/``."""
    import shutil

    from ptczd_cosim import ssp

    root = tmp_path_factory.mktemp("reliability")
    (root / "resources").mkdir()
    for block in ("ramp", "guarded"):
        shutil.copy(fmus[block], root / "resources" / f"{block}.fmu")
    s = ssp.SystemStructure(
        "system",
        (ssp.Component("src", "resources/ramp.fmu", (ssp.Connector("y", "output", "1"),)),
         ssp.Component("guard", "resources/guarded.fmu",
                       (ssp.Connector("u", "input", "1"), ssp.Connector("y", "output", "1")))),
        (ssp.Connection("src", "y", "guard", "u"),),
        (ssp.ParameterBinding(ssp.ParameterSet("system", {"guard.x_max": 10.0}),
                              source="system.ssv"),),
        ssp.DefaultExperiment(0.0, 1.0, 0.01),
    )
    ssp.write_ssd(s, root / "system.ssd")
    return root


def _variant(system_dir: Path, tmp_path: Path, file: str, old: str, new: str) -> Path:
    """A copy of the system with ``old`` replaced by ``new`` in ``file`` (system.ssd/.ssv)."""
    import shutil

    for name in ("system.ssd", "system.ssv"):
        shutil.copy(system_dir / name, tmp_path / name)
    (tmp_path / "resources").symlink_to(system_dir / "resources")
    text = (tmp_path / file).read_text()
    assert old in text, (old, text)
    (tmp_path / file).write_text(text.replace(old, new, 1))
    return tmp_path / "system.ssd"


#: (file, text, replacement, words the one-line message must contain); each makes the system
#: malformed or inconsistent with its FMUs
BAD_SYSTEMS = {
    "empty ssd": ("system.ssd", None, "", ["system.ssd", "not well-formed XML"]),
    "truncated ssd": ("system.ssd", "</ssd:Elements>", "</ssd:Elem", ["system.ssd", "line"]),
    "wrong root": ("system.ssd", 'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDe',
                   'xmlns:ssd="http://example.org/SystemStructureDe',
                   ["system.ssd", "not ssd:SystemStructureDescription"]),
    "internal entity": ("system.ssd", "<ssd:SystemStructureDescription",
                        '<!DOCTYPE x [<!ENTITY a "aaaaaaaa">]><ssd:SystemStructureDescription',
                        ["system.ssd", "DOCTYPE"]),
    "external entity": ("system.ssd", "<ssd:SystemStructureDescription",
                        '<!DOCTYPE x [<!ENTITY e SYSTEM "file:///etc/passwd">]>'
                        '<ssd:SystemStructureDescription', ["system.ssd", "DOCTYPE"]),
    "missing ssv": ("system.ssd", 'source="system.ssv"', 'source="nowhere.ssv"',
                    ["nowhere.ssv", "no such .ssv file", "ParameterBinding"]),
    "parameter twice": ("system.ssv", "</ssv:Parameters>",
                        '<ssv:Parameter name="guard.x_max"><ssv:Real value="3.0"/>'
                        "</ssv:Parameter></ssv:Parameters>",
                        ["system.ssv", "'guard.x_max' is given twice"]),
    "value not a number": ("system.ssv", 'value="10.0"', 'value="ten"',
                           ["system.ssv", "line", "'ten'", "expected a number"]),
    "value not finite": ("system.ssv", 'value="10.0"', 'value="NaN"',
                         ["system.ssv", "expected a finite number"]),
    "connector kind": ("system.ssd", '<ssd:Connector name="u" kind="input">',
                       '<ssd:Connector name="u" kind="output">',
                       ["'guard'", "'u'", "kind 'output'", "causality 'input'"]),
    "connector unit": ("system.ssd", '<ssd:Connector name="u" kind="input">\n'
                       '            <ssc:Real unit="1"/>',
                       '<ssd:Connector name="u" kind="input">\n'
                       '            <ssc:Real unit="m"/>', ["'u'", "unit 'm'", "declares '1'"]),
    "connector type": ("system.ssd", '<ssd:Connector name="u" kind="input">\n'
                       '            <ssc:Real unit="1"/>',
                       '<ssd:Connector name="u" kind="input">\n'
                       '            <ssc:Integer/>', ["'u'", "type Integer", "declares Real"]),
    "connector unknown": ("system.ssd", '<ssd:Connector name="u" kind="input">',
                          '<ssd:Connector name="v" kind="input"/>'
                          '<ssd:Connector name="u" kind="input">',
                          ["'guard'", "has no variable 'v'"]),
    "connectors twice": ("system.ssd", '<ssd:Connector name="u" kind="input">',
                         '<ssd:Connector name="u" kind="input"/>'
                         '<ssd:Connector name="u" kind="input">',
                         ["system.ssd", "connectors given twice: ['u']"]),
    "component twice": ("system.ssd", 'name="guard" source=', 'name="src" source=',
                        ["system.ssd", "component names used twice"]),
    "bad rate": ("system.ssd", "<ssd:Connectors>",
                 '<ssd:Annotations><ssc:Annotation type="org.ptczd-cosim.master">'
                 '<pt:Master rate="fast"/></ssc:Annotation></ssd:Annotations><ssd:Connectors>',
                 ["system.ssd", "rate = 'fast'", "expected an integer"]),
    "stop before start": ("system.ssd", 'stopTime="1.0"', 'stopTime="-1.0"',
                          ["system.ssd", "DefaultExperiment", "stop_time"]),
}


@pytest.mark.parametrize("case", sorted(BAD_SYSTEMS))
def test_bad_system_files_exit_2_with_one_line(case, system_dir, tmp_path, capsys):
    file, old, new, words = BAD_SYSTEMS[case]
    if old is None:
        ssd = _variant(system_dir, tmp_path, "system.ssd", "<", "<")
        (tmp_path / file).write_text(new)
    else:
        ssd = _variant(system_dir, tmp_path, file, old, new)
    (tmp_path / "r.csv").write_text("an earlier result\n")
    code, out, err = _cli(["run", ssd, "--out", tmp_path / "r.csv", "--no-progress"], capsys)
    line = _one_line_error(err)
    assert code == 2, line
    for word in words:
        assert word in line, (word, line)
    assert (tmp_path / "r.csv").read_text() == "an earlier result\n"


def _archive(tmp_path: Path, system_dir: Path, members: dict[str, bytes | Path]) -> Path:
    """An .ssp of the system with ``members`` added or replaced (name -> bytes or file)."""
    import zipfile

    files = {"SystemStructure.ssd": system_dir / "system.ssd",
             "system.ssv": system_dir / "system.ssv",
             "resources/ramp.fmu": system_dir / "resources" / "ramp.fmu",
             "resources/guarded.fmu": system_dir / "resources" / "guarded.fmu", **members}
    path = tmp_path / "system.ssp"
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in files.items():
            zf.writestr(name, data if isinstance(data, bytes) else Path(data).read_bytes())
    return path


def _ssd_text(system_dir: Path, old: str, new: str) -> bytes:
    text = (system_dir / "system.ssd").read_text()
    assert old in text
    return text.replace(old, new, 1).encode()


def _fmu_with_guid(fmu: Path, tmp_path: Path) -> bytes:
    """The bytes of ``fmu`` with another GUID in its modelDescription.xml (not its binary's)."""
    import io
    import re
    import zipfile

    buf = io.BytesIO()
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(buf, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "modelDescription.xml":
                data = re.sub(rb'guid="\{[^}]*\}"',
                              b'guid="{00000000-0000-0000-0000-000000000000}"', data)
            dst.writestr(info, data)
    return buf.getvalue()


ARCHIVES = {
    "source outside": (lambda d, t: {"SystemStructure.ssd": _ssd_text(
        d, 'source="resources/ramp.fmu"', 'source="../../ramp.fmu"')},
        ["source = '../../ramp.fmu' points outside the archive"]),
    "absolute source": (lambda d, t: {"SystemStructure.ssd": _ssd_text(
        d, 'source="resources/ramp.fmu"', 'source="/etc/ramp.fmu"')},
        ["points outside the archive"]),
    "ssv outside": (lambda d, t: {"SystemStructure.ssd": _ssd_text(
        d, 'source="system.ssv"', 'source="../system.ssv"')},
        ["source = '../system.ssv' points outside the archive"]),
    "member outside": (lambda d, t: {"../evil.txt": b"x"},
                       ["unsafe member name '../evil.txt'"]),
    "no ssd": (lambda d, t: {"SystemStructure.ssd": b""},
               ["SystemStructure.ssd", "not well-formed XML"]),
    "guid mismatch": (lambda d, t: {"resources/ramp.fmu": _fmu_with_guid(
        d / "resources" / "ramp.fmu", t)}, ["ramp.fmu", "cannot instantiate", "GUID"]),
}


@pytest.mark.parametrize("case", sorted(ARCHIVES))
def test_bad_archives_exit_2_with_one_line(case, system_dir, tmp_path, capsys):
    members, words = ARCHIVES[case]
    ssp = _archive(tmp_path, system_dir, members(system_dir, tmp_path))
    code, out, err = _cli(["run", ssp, "--out", tmp_path / "r.csv", "--no-progress",
                           "--engine", "python"], capsys)
    line = _one_line_error(err)
    assert code == 2, line
    for word in words:
        assert word in line, (word, line)
    assert not (tmp_path / "r.csv").exists() and not (tmp_path.parent / "evil.txt").exists()


@pytest.mark.parametrize("data", [b"", b"PK\x03\x04 truncated", b"not a zip at all"])
def test_damaged_archive_exit_2(data, tmp_path, capsys):
    ssp = tmp_path / "damaged.ssp"
    ssp.write_bytes(data)
    code, out, err = _cli(["run", ssp, "--out", tmp_path / "r.csv"], capsys)
    line = _one_line_error(err)
    assert code == 2 and "damaged.ssp" in line, line


#: (extra arguments of ``run``, words of the message); each is refused before the run starts
BAD_RUNS = {
    "param unknown": (["--param", "guard.nothing=1"], ["no variable 'nothing'"]),
    "param of an output": (["--param", "guard.y=1"], ["causality 'output'"]),
    "param twice": (["--param", "guard.x_max=1", "--param", "guard.x_max=2"], ["given twice"]),
    "param not a number": (["--param", "guard.x_max=big"], ["--param", "with a number"]),
    "param not finite": (["--param", "guard.x_max=inf"], ["finite"]),
    "recording too big": (["--stop-time", "1e7", "--step", "1e-6"],
                          ["recording of", "TiB", "--record-every"]),
    "stop time nan": (["--stop-time", "nan"], ["stop"]),
    "stop time inf": (["--stop-time", "inf"], ["stop"]),
    "step negative": (["--step", "-0.1"], ["step"]),
    "record unknown": (["--record", "guard.nothing"], ["nothing"]),
    "record every 0": (["--record-every", "0"], ["record_every"]),
    "rate unknown": (["--rate", "nobody=2"], ["nobody"]),
    "rate zero": (["--rate", "guard=0"], ["--rate", "K >= 1"]),
    "stop time text": (["--stop-time", "soon"], ["--stop-time", "invalid float value"]),
    "unknown option": (["--frobnicate"], ["unrecognized arguments"]),
}


@pytest.mark.parametrize("case", sorted(BAD_RUNS))
def test_bad_run_arguments_exit_2_before_running(case, system_dir, tmp_path, capsys):
    extra, words = BAD_RUNS[case]
    code, out, err = _cli(["run", system_dir / "system.ssd", "--out", tmp_path / "r.npz",
                           "--no-progress", "--engine", "python", *extra], capsys)
    line = _one_line_error(err)
    assert code == 2, line
    for word in words:
        assert word in line, (word, line)
    assert list(tmp_path.iterdir()) == []  # nothing written


@pytest.mark.parametrize(("out", "words"), [
    ("r.txt", ["--out", "expected a file ending in .csv or .npz"]),
    ("folder.csv/", ["--out", "is a folder"]),
    ("a_file/r.csv", ["--out", "cannot write there", "is a file"]),
])
def test_bad_out_is_refused_before_the_run(out, words, system_dir, tmp_path, capsys):
    (tmp_path / "folder.csv").mkdir()
    (tmp_path / "a_file").write_text("")
    code, _, err = _cli(["run", system_dir / "system.ssd", "--out", tmp_path / out,
                         "--stop-time", "1e7", "--step", "1e-6"], capsys)  # would not fit
    line = _one_line_error(err)
    assert code == 2, line
    for word in words:
        assert word in line, (word, line)


def test_value_outside_the_declared_range_is_a_failed_initialisation(system_dir, tmp_path,
                                                                    capsys):
    """x_max has min = 0: -1 is refused before any FMI call, as the FMU would refuse it; the
    run stops at initialisation (exit 1) and an earlier output is untouched."""
    out = tmp_path / "r.csv"
    out.write_text("an earlier result\n")
    code, _, err = _cli(["run", system_dir / "system.ssd", "--out", out, "--no-progress",
                         "--param", "guard.x_max=-1"], capsys)
    line = _one_line_error(err)
    assert code == 1, line
    assert "initialisation" in line and "x_max = -1.0; expected a value in [0.0, inf]" in line
    assert out.read_text() == "an earlier result\n"


def test_binding_outside_the_declared_range_is_bad_input(system_dir, tmp_path, capsys):
    ssd = _variant(system_dir, tmp_path, "system.ssv", 'value="10.0"', 'value="-2.0"')
    code, _, err = _cli(["run", ssd, "--out", tmp_path / "r.csv"], capsys)
    line = _one_line_error(err)
    assert code == 2 and "x_max = -2.0; expected a value in [0.0, inf]" in line, line


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_failed_run_keeps_its_points_and_the_previous_output(suffix, system_dir, tmp_path,
                                                             capsys):
    """The integrator of the ramp exceeds x_max = 0.3 at t = 0.78 s: the run stops (exit 1);
    the points up to there are kept in r.failed.*, the earlier r.* is untouched."""
    from ptczd_cosim.results import SimulationResult

    out = tmp_path / f"r{suffix}"
    out.write_bytes(b"an earlier good result")
    code, _, err = _cli(["run", system_dir / "system.ssd", "--out", out, "--no-progress",
                         "--engine", "python", "--param", "guard.x_max=0.3"], capsys)
    line = _one_line_error(err)
    assert code == 1 and "exceeds x_max" in line and "r.failed" in line, line
    assert out.read_bytes() == b"an earlier good result"
    failed = tmp_path / f"r.failed{suffix}"
    kept = (SimulationResult.from_npz(failed) if suffix == ".npz"
            else SimulationResult.from_csv(failed))
    # y = x = integral of t: 0.3 is passed at t = sqrt(0.6) = 0.775 s (Euler: one step later)
    assert 0.7 < kept.time[-1] < 0.85 and len(kept) > 70


#: file-size limit of the child process, bytes: the FMUs' extraction fits, the result does not
FILE_SIZE_LIMIT = 256 * 1024


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_write_under_a_file_size_limit_keeps_the_old_output(suffix, system_dir, tmp_path):
    """``ulimit -f``: the result (20 000 points, > 256 KiB) cannot be written. The command
    says so in one line (exit 3: the write could not be carried out), the earlier output is
    untouched and no partial file is left."""
    import resource

    out = tmp_path / f"r{suffix}"
    out.write_bytes(b"an earlier good result")

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (FILE_SIZE_LIMIT, FILE_SIZE_LIMIT))

    proc = subprocess.run(
        [sys.executable, "-m", "ptczd_cosim.cli", "run", str(system_dir / "system.ssd"),
         "--out", str(out), "--stop-time", "20", "--step", "1e-3", "--engine", "python",
         "--no-progress", "--param", "guard.x_max=1e9"],
        capture_output=True, text=True, env=_child_env(), preexec_fn=limit, timeout=300,
    )
    line = _one_line_error(proc.stderr)
    assert proc.returncode == 3, line
    assert "File too large" in line, line
    assert out.read_bytes() == b"an earlier good result"
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]


# ------------------------------------------------------------------------------ other commands
def test_internal_error_is_one_line_and_debug_shows_the_traceback(monkeypatch, capsys):
    """An exception the package does not raise on purpose: exit 3 and one line naming its
    type, the traceback only with --debug."""
    from ptczd_cosim.fmu import cli as build_cli

    def broken(args):
        raise RuntimeError("a bug")

    monkeypatch.setattr(build_cli, "run", broken)
    code, _, err = _cli(["build", "--list"], capsys)
    line = _one_line_error(err)
    assert code == 3 and "internal error: RuntimeError: a bug" in line and "--debug" in line
    code, _, err = _cli(["--debug", "build", "--list"], capsys)
    assert code == 3 and "Traceback" in err and "RuntimeError: a bug" in err
    code, _, err = _cli(["build", "--list", "--debug"], capsys)
    assert code == 3 and "Traceback" in err


@pytest.mark.parametrize(("argv", "code", "words"), [
    (["build", "--jobs", "0", "reference"], 2, ["--jobs 0", "expected an integer >= 1"]),
    (["build", "no_such_fmu"], 2, ["unknown FMU", "no_such_fmu"]),
    (["build", "--fmu-dir", "{file}"], 2, ["--fmu-dir", "is a file"]),
    (["paper", "--out", "{file}"], 2, ["--out", "is a file; expected a folder"]),
    (["paper", "--out", "{tmp}/p", "--seeds", "0"], 2, ["--seeds 0"]),
    (["sweep", "{tmp}/none.toml", "--out", "{tmp}/s"], 2, ["none.toml", "no such sweep spec"]),
    (["sweep", "{bad_toml}", "--out", "{tmp}/s"], 2, ["bad.toml"]),
    (["sweep", "{empty_json}", "--out", "{file}"], 2, ["empty.json"]),
    (["verify", "--p", "1"], 2, ["--p", "expected 1/2 < p < 1"]),
    (["verify", "--json", "{file}/c.json"], 2, ["--json", "cannot write there"]),
    (["nonsense"], 2, ["invalid choice"]),
])
def test_bad_arguments_of_every_command_exit_2(argv, code, words, tmp_path, capsys):
    (tmp_path / "a_file").write_text("")
    (tmp_path / "bad.toml").write_text("scenario = [unclosed\n")
    (tmp_path / "empty.json").write_text("[]")
    names = {"file": tmp_path / "a_file", "tmp": tmp_path, "bad_toml": tmp_path / "bad.toml",
             "empty_json": tmp_path / "empty.json"}
    got, out, err = _cli([a.format(**names) for a in argv], capsys)
    line = _one_line_error(err)
    assert got == code, line
    for word in words:
        assert word in line, (word, line)
    assert not (tmp_path / "p").exists() and not (tmp_path / "s").exists()


def test_help_documents_the_exit_statuses(capsys):
    for argv in (["--help"], ["run", "--help"], ["verify", "--help"]):
        code, out, _ = _cli(argv, capsys)
        assert code == 0
        assert "exit status" in out and "3  a check could not be carried out" in out


def test_verify_that_cannot_be_carried_out_exits_3_and_keeps_the_certificate(tmp_path, capsys):
    """delta = 1e50: the sign of h cannot be decided on (0, delta); the other checks still run,
    the certificate is written (beside an earlier complete one, as cert.failed.json) and lists
    the undecided one; exit 3, not 1 (no claim failed)."""
    import json

    cert = tmp_path / "cert.json"
    cert.write_text("a complete certificate")
    code, out, err = _cli(["verify", "--delta", "1e50", "--no-actuators", "--json", cert],
                          capsys)
    line = _one_line_error(err)
    assert code == 3 and "monotone_claim" in line and "could not be carried out" in line
    assert cert.read_text() == "a complete certificate"  # kept; the incomplete one beside it
    data = json.loads((tmp_path / "cert.failed.json").read_text())
    assert list(data["not_carried_out"]) == ["monotone_claim"] and data["holds"] is False
    names = {c["name"] for c in data["checks"]}  # the checks carried out are all there
    assert {"eq2_transcription", "largest_delta"} <= names and "monotone_claim" not in names
    assert "[NOT CARRIED OUT] monotone_claim" in out


# ------------------------------------------------------------------------------ sweeps
def _spec(tmp_path: Path, models: Path, name: str, grid: str) -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(f'scenario = "cdr_lissajous"\nmodels_dir = "{models}"\noutput = "metrics"\n'
                    f"stop_time = 0.05\n[grid]\n{grid}\n")
    return path


def test_sweep_of_an_unknown_parameter_exits_2_before_any_run(project_models, tmp_path,
                                                              capsys):
    spec = _spec(tmp_path, project_models, "bad", '"controller.nonexistent" = [0.5, 1.0]')
    code, _, err = _cli(["sweep", spec, "--out", tmp_path / "out", "--workers", "0",
                         "--no-progress"], capsys)
    line = _one_line_error(err)
    assert code == 2 and "no variable 'nonexistent'" in line, line
    assert not (tmp_path / "out" / "summary.csv").exists()


def test_second_spec_into_the_same_out_is_refused(project_models, tmp_path, capsys):
    """A folder resumes its own sweep only: another spec there would replace summary.csv."""
    out = tmp_path / "out"
    first = _spec(tmp_path, project_models, "first", '"controller.t_conv" = [1.0]')
    code, _, _ = _cli(["sweep", first, "--out", out, "--workers", "0", "--no-progress"], capsys)
    summary = (out / "summary.csv").read_bytes()
    second = _spec(tmp_path, project_models, "second", '"controller.t_conv" = [2.0]')
    code, _, err = _cli(["sweep", second, "--out", out, "--workers", "0", "--no-progress"],
                        capsys)
    line = _one_line_error(err)
    assert code == 2 and "holds the runs of another sweep spec" in line, line
    assert (out / "summary.csv").read_bytes() == summary


# ------------------------------------------------------------------------------ declared ranges
def test_controller_accepts_the_ends_of_its_declared_ranges(fmu_dir):
    """The PTCZD controller declares p in (0.5, 1) and t_c, nu_s > 0 (with nu_s t_c >= 1) by
    the nearest doubles inside; each declared end is accepted through initialisation and the
    first steps (the status check of eq. 2 / Sec. III-D passes), and the values just outside
    are refused by fmi2SetReal."""
    import sys as _sys

    from fmpy import read_model_description

    from ptczd_cosim.errors import FmuError
    from ptczd_cosim.fmu.build import ensure_fmu
    from ptczd_cosim.master.description import read_fmu_info
    from ptczd_cosim.master.instances import FmuInstance

    path = ensure_fmu("ptczd_controller", fmu_dir).path
    md = {v.name: v for v in read_model_description(str(path)).modelVariables}
    info = read_fmu_info(path)
    p_lo, p_hi = float(md["p"].min), float(md["p"].max)
    t_lo, nu_lo = float(md["t_conv"].min), float(md["nu_s"].min)
    assert 0.5 < p_lo < 0.5 + 1e-15 and 1 - 1e-15 < p_hi < 1.0 and 0 < t_lo < 1e-300
    big = _sys.float_info.max
    accepted = [{"p": p_lo}, {"p": p_hi}, {"t_conv": t_lo, "nu_s": big},
                {"t_conv": big, "nu_s": nu_lo}]
    for values in accepted:
        with FmuInstance("c", info) as inst:
            inst.initialize(0.0, 1.0, values)
            for k in range(3):
                inst.do_step(k * 1e-3, 1e-3)
    for name, value in (("p", 0.5), ("p", 1.0), ("t_conv", 0.0), ("nu_s", 0.0)):
        with pytest.raises(FmuError, match="expected a value in"):
            info.check_value(name, value)
        with FmuInstance("c", info) as inst, pytest.raises(Exception, match="fmi2SetReal"):
            inst.initialize(0.0, 1.0, {name: value})


# ------------------------------------------------------------------------------ numerics
#: relative accuracy required of the ptczd functions for tiny errors (observed: ~1e-16)
TINY_RTOL = 1e-12
TINY_ERRORS = [1e-300, 1e-170, 1e-100, 1e-20, 1e-8]


def _mp_speed(x0: float, p: float, t_conv: float):
    """nu of eq. (2) in 50-digit arithmetic, from the formula as the paper writes it."""
    import mpmath as mp

    with mp.workdps(50):
        x, q = mp.mpf(x0), mp.mpf(p)
        return (1 - mp.exp(-(x ** (2 - 2 * q) + x ** (2 + 2 * q)))) / t_conv


@pytest.mark.parametrize("p", [0.51, 0.9, 0.99])
@pytest.mark.parametrize("x0", TINY_ERRORS)
def test_speed_and_settling_time_are_accurate_for_tiny_errors(x0, p):
    """nu (eq. 2/21) and t_s (eq. 8) keep full relative precision down to |xi0| = 1e-300:
    S = |xi0|^(2-2p) + ... is formed from |xi0| (xi0^2 underflows below 1.5e-154) and
    1 - exp(-S) by expm1 (it cancels for S < 1e-16; at xi0 = 1e-170, p = 0.9 nu is 1e-34)."""
    from ptczd_cosim import ptczd

    ref = _mp_speed(x0, p, 2.0)
    assert ptczd.convergence_speed(x0, p, 2.0) == pytest.approx(float(ref), rel=TINY_RTOL)
    assert ptczd.settling_time(x0, p, 0.5) == pytest.approx(float(ref * 4), rel=TINY_RTOL)
    assert ptczd.convergence_speed(-x0, p, 2.0) == ptczd.convergence_speed(x0, p, 2.0)


@pytest.mark.parametrize("x0", [1e-170, 1e-100, 1e-20])
def test_exact_trajectory_is_accurate_for_tiny_errors(x0):
    """xi(t) of eq. (8) at half the settling time, against the root of
    S(xi^2) = -log(exp(-S0) + nu t) found in 50-digit arithmetic (xi^2 itself underflows)."""
    import mpmath as mp

    from ptczd_cosim import ptczd

    p, nu = 0.9, 1.0
    t_s = ptczd.settling_time(x0, p, nu)
    with mp.workdps(50):
        q, x = mp.mpf(p), mp.mpf(x0)
        s0 = x ** (2 - 2 * q) + x ** (2 + 2 * q)
        s_t = -mp.log(mp.exp(-s0) + nu * mp.mpf(t_s) / 2)
        # in y = log|xi|: (2-2p) y + log(1 + exp(4p y)) = log S(t), started at the root of
        # the first term alone
        y = mp.findroot(lambda y: (2 - 2 * q) * y + mp.log1p(mp.exp(4 * q * y)) - mp.log(s_t),
                        mp.log(s_t) / (2 - 2 * q))
        ref = mp.exp(y)
    got = ptczd.exact_trajectory(np.array([0.0, t_s / 2]), x0, p, nu)
    assert got[0] == pytest.approx(x0, rel=TINY_RTOL)
    assert got[1] == pytest.approx(float(ref), rel=TINY_RTOL)


@pytest.mark.parametrize("p", [0.51, 0.9, 0.99])
def test_activation_overflow_is_stated_and_never_nan(p):
    """H (eq. 2) is finite up to activation_limit(p) and sign(z) inf beyond, never NaN (for
    huge |z| the quotient would be inf/inf)."""
    import math

    from ptczd_cosim import ptczd

    z_max = ptczd.activation_limit(p)
    assert 5.0 < z_max < 9.0
    assert math.isfinite(ptczd.activation(z_max, p))
    beyond = np.array([math.nextafter(z_max, math.inf), 10.0, 1e80, 1e300])
    assert np.all(ptczd.activation(beyond, p) == np.inf)
    assert np.all(ptczd.activation(-beyond, p) == -np.inf)


def test_every_writer_is_atomic_under_a_file_size_limit(fmus, tmp_path):
    """Results (CSV, NPZ), parameter sets, system descriptions, archives and certificates: a
    write cut short by ``ulimit -f`` leaves the previous file and no partial one."""
    proc = subprocess.run(
        [sys.executable, str(HERE / "support" / "write_under_limit.py"), str(tmp_path),
         str(fmus["ramp"]), "8192"],
        capture_output=True, text=True, env=_child_env(), timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.split("\n")
    assert sorted(ln.split()[0] for ln in lines if ln) == sorted(
        ["to_csv", "to_npz", "write_ssv", "write_ssd", "write_ssp", "write_json"])
    assert all(ln.endswith(" ok") for ln in lines if ln), proc.stdout
