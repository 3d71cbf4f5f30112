"""The build cache shared by checkouts and test sessions (:mod:`ptczd_cosim.fmu.cache`): one
compile of the model code for both FMI versions, FMUs taken from the cache in another folder,
two concurrent builds compiling once, the size bound, bad settings.

The compiler invocations are counted by a ``gcc`` of the test's own on ``PATH`` that logs its
arguments and runs the real compiler: an observation independent of the cache's bookkeeping.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ptczd_cosim.fmu.build import FmuRecipe, build_all, ensure_fmu, fmu_guid, start_build
from ptczd_cosim.fmu.cache import BuildCache, default_cache

SENSOR = {"sensor": FmuRecipe("ptczd_cosim.blocks.sensor", "build_sensor")}


@pytest.fixture
def counting_gcc(tmp_path, monkeypatch) -> Path:
    """A ``gcc`` first on PATH that appends each compilation's source file to a log."""
    real = shutil.which("gcc")
    assert real is not None
    folder = tmp_path / "bin"
    folder.mkdir()
    log = tmp_path / "gcc.log"
    script = folder / "gcc"
    script.write_text(
        "#!/bin/sh\n"
        f'for a in "$@"; do case "$a" in *.c) echo "$a" >> {log} ;; esac; done\n'
        f'exec {real} "$@"\n')
    script.chmod(0o755)
    monkeypatch.setenv("PATH", f"{folder}{os.pathsep}{os.environ['PATH']}")
    return log


def _compiled(log: Path) -> list[str]:
    return sorted(log.read_text().split()) if log.exists() else []


def test_one_compile_of_the_model_serves_both_fmi_versions(tmp_path, counting_gcc):
    cache = BuildCache(tmp_path / "cache")
    res = build_all(["sensor"], tmp_path / "fmus", catalogue=SENSOR, cache=cache,
                    fmi_versions=("2.0", "3.0"))
    assert [r.built for r in res] == [True, True]
    # model.c once; each version's wrapper once
    assert _compiled(counting_gcc) == ["fmi2_wrapper.c", "fmi3_wrapper.c", "model.c"]
    assert len(list((cache.root / "objects").glob("*/*.o"))) == 3


def test_start_build_returns_with_the_compiles_running_and_wait_finishes_them(tmp_path,
                                                                            monkeypatch):
    """The paper job runs Table I while the other FMUs compile: ``start_build`` returns once
    the C is generated, with the compiles still running. A ``gcc`` first on PATH holds every
    compile until a gate file exists (at most 60 s): were ``start_build`` to wait for the
    compiles, it would return only after that hold, with the FMU in place."""
    real = shutil.which("gcc")
    assert real is not None
    gate, folder = tmp_path / "gate", tmp_path / "bin"
    folder.mkdir()
    script = folder / "gcc"
    script.write_text(
        "#!/bin/sh\n"
        f'for a in "$@"; do case "$a" in *.c) i=0; while [ ! -e {gate} ] && [ $i -lt 600 ]; '
        "do sleep 0.1; i=$((i+1)); done ;; esac; done\n"
        f'exec {real} "$@"\n')
    script.chmod(0o755)
    monkeypatch.setenv("PATH", f"{folder}{os.pathsep}{os.environ['PATH']}")
    fmus = tmp_path / "fmus"
    later = start_build(["sensor"], fmus, catalogue=SENSOR, cache=BuildCache(tmp_path / "c"))
    assert not (fmus / "sensor.fmu").exists() and not gate.exists()
    gate.touch()
    res = later.wait()
    assert [r.built for r in res] == [True] and fmu_guid(res[0].path) is not None
    assert later.wait() is res


def test_a_second_folder_takes_its_fmus_from_the_cache_without_compiling(tmp_path,
                                                                         counting_gcc):
    cache = BuildCache(tmp_path / "cache")
    first = ensure_fmu("sensor", tmp_path / "a", catalogue=SENSOR, cache=cache)
    n = len(_compiled(counting_gcc))
    second = ensure_fmu("sensor", tmp_path / "b", catalogue=SENSOR, cache=cache)
    assert first.built and not first.from_cache
    assert second.built and second.from_cache and len(_compiled(counting_gcc)) == n
    assert second.path.read_bytes() == first.path.read_bytes()
    assert second.source_hash == first.source_hash
    # fresh in its own folder now: neither copied nor compiled
    third = ensure_fmu("sensor", tmp_path / "b", catalogue=SENSOR, cache=cache)
    assert not third.built and len(_compiled(counting_gcc)) == n
    # without the cache it compiles
    ensure_fmu("sensor", tmp_path / "c", catalogue=SENSOR, cache=False)
    assert len(_compiled(counting_gcc)) == 2 * n


def test_a_damaged_cache_entry_is_rebuilt_not_used(tmp_path):
    cache = BuildCache(tmp_path / "cache")
    first = ensure_fmu("sensor", tmp_path / "a", catalogue=SENSOR, cache=cache)
    (entry,) = (cache.root / "fmus").glob("*/*.fmu")
    entry.write_bytes(b"not a zip")
    again = ensure_fmu("sensor", tmp_path / "b", catalogue=SENSOR, cache=cache)
    assert again.built and not again.from_cache
    assert fmu_guid(again.path) == fmu_guid(first.path)


def test_two_concurrent_builds_compile_once(tmp_path, counting_gcc):
    """Two processes build the same FMU into two folders with one empty cache."""
    cache = tmp_path / "cache"
    cmd = [sys.executable, "-m", "ptczd_cosim.cli", "build", "sensor", "reference",
           "--cache-dir", str(cache)]
    procs = [subprocess.Popen([*cmd, "--fmu-dir", str(tmp_path / f"f{i}")],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    # 2 FMUs: model.c each, two wrappers each; once in all
    assert _compiled(counting_gcc) == sorted(["model.c", "fmi2_wrapper.c", "fmi3_wrapper.c"] * 2)
    for rel in ("sensor.fmu", "fmi3/sensor.fmu", "reference.fmu", "fmi3/reference.fmu"):
        assert (tmp_path / "f0" / rel).read_bytes() == (tmp_path / "f1" / rel).read_bytes()


def test_least_recently_used_entries_go_first(tmp_path):
    cache = BuildCache(tmp_path / "cache", max_bytes=2500)
    src = tmp_path / "obj"
    now = time.time()
    keys = [f"{i:02d}" * 8 for i in range(4)]
    for age, key in zip((40, 30, 20, 10), keys, strict=True):
        src.write_bytes(b"x" * 1000)
        cache.object(key, tmp_path / "out.o", lambda dest: shutil.copyfile(src, dest))
        entry = next((cache.root / "objects").glob(f"*/{key}.o"))
        os.utime(entry, (now - age, now - age))
    left = sorted(p.stem for p in (cache.root / "objects").glob("*/*.o"))
    # within 2500 bytes: the two used last stay; using one refreshes it
    assert left == keys[2:]
    assert cache.object(keys[2], tmp_path / "out.o", lambda dest: pytest.fail("a miss"))
    assert cache.size() <= cache.max_bytes


def test_a_failed_compile_stores_nothing(tmp_path):
    cache = BuildCache(tmp_path / "cache")

    def broken(dest: Path) -> None:
        dest.write_bytes(b"half")
        raise RuntimeError("compiler died")

    with pytest.raises(RuntimeError, match="compiler died"):
        cache.object("ab" * 16, tmp_path / "out.o", broken)
    assert not any((cache.root / "objects").glob("*/*"))


def test_where_the_cache_is_and_bad_settings(tmp_path, monkeypatch):
    monkeypatch.setenv("PTCZD_COSIM_CACHE", str(tmp_path / "env"))
    assert default_cache().root == tmp_path / "env"
    assert default_cache(tmp_path / "arg").root == tmp_path / "arg"
    monkeypatch.delenv("PTCZD_COSIM_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache().root == tmp_path / "xdg" / "ptczd-cosim"
    monkeypatch.setenv("PTCZD_COSIM_CACHE_MAX_MB", "lots")
    with pytest.raises(ValueError, match="PTCZD_COSIM_CACHE_MAX_MB='lots'"):
        default_cache()
    with pytest.raises(ValueError, match="max_bytes = 0"):
        BuildCache(tmp_path, max_bytes=0)
    with pytest.raises(ValueError, match="cache key"):
        BuildCache(tmp_path).lock_path("../etc")


def test_a_co_simulation_only_plant_steps_as_the_full_fmu_does(tmp_path):
    """``model_exchange=False`` leaves out the Model Exchange interface and nothing else: the
    Co-Simulation outputs of the two archives of the CDR plant agree to the last bit (the same
    model.c, compiled with the same flags), and a folder holding the full FMU serves a
    Co-Simulation request without a rebuild."""
    from fmpy import read_model_description, simulate_fmu

    cache = BuildCache(tmp_path / "cache")
    full = ensure_fmu("cdr_plant", tmp_path / "full", cache=cache)
    cs = ensure_fmu("cdr_plant", tmp_path / "cs", cache=cache, model_exchange=False)
    assert full.model_exchange and not cs.model_exchange
    assert read_model_description(str(full.path)).modelExchange is not None
    md = read_model_description(str(cs.path))
    assert md.modelExchange is None and md.coSimulation is not None
    runs = [simulate_fmu(str(r.path), stop_time=0.2, output_interval=1e-3) for r in (full, cs)]
    assert runs[0].dtype.names == runs[1].dtype.names
    for name in runs[0].dtype.names:
        assert (runs[0][name] == runs[1][name]).all(), name
    again = ensure_fmu("cdr_plant", tmp_path / "full", cache=cache, model_exchange=False)
    assert not again.built and again.model_exchange
