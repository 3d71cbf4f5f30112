"""Shared test configuration: hypothesis profiles and the session fixtures.

Everything the suite builds goes to pytest's temporary folders (``tmp_path_factory``), never
into the checkout: the FMUs of the test blocks and of the project's catalogue are built once per
session, and the scenarios of ``models/`` are simulated from a copy that sits next to them.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings
from hypothesis.configuration import set_hypothesis_home_dir
from support.blocks import BUILDERS

#: The checkout's root (its ``models/`` are read, never written).
REPO = Path(__file__).resolve().parents[1]

# CI runs property tests derandomized, so a failure is reproducible from the log alone. No
# example database: a session keeps nothing for the next one (and writes nothing to the checkout).
settings.register_profile(
    "ci", derandomize=True, max_examples=200, deadline=None, database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", max_examples=100, deadline=None, database=None)
settings.load_profile("ci" if os.environ.get("CI") else "dev")


HYPOTHESIS_HOME = pytest.StashKey[Path]()


def pytest_configure(config) -> None:
    """Hypothesis's storage (it caches the constants of the code under test while the tests are
    collected) in a temporary folder instead of ``.hypothesis/`` in the working directory."""
    config.stash[HYPOTHESIS_HOME] = Path(tempfile.mkdtemp(prefix="ptczd-hypothesis-"))
    set_hypothesis_home_dir(config.stash[HYPOTHESIS_HOME])
    # pytest -n N (pytest-xdist): its default "load" distribution, except that the tests of one
    # xdist_group go to one worker, so that the module fixture of an expensive study (the short
    # paper job of tests/test_paper.py) is set up once, not on every worker that gets one of
    # its tests: xdist's "loadgroup", in the controller (its scheduler) and in the workers
    # (which name the grouped tests by their group; told by pytest_configure_node)
    if getattr(config.option, "dist", "no") == "load":
        config.option.dist = "loadgroup"
    if getattr(config, "workerinput", {}).get("ptczd_loadgroup"):
        config.option.loadgroup = True


@pytest.hookimpl(optionalhook=True)
def pytest_configure_node(node) -> None:
    """(pytest-xdist, in the controller) tell a worker that the tests are distributed by group
    (the worker parses the command line again, where the distribution is "load")."""
    if node.config.getoption("dist") == "loadgroup":
        node.workerinput["ptczd_loadgroup"] = True


def pytest_unconfigure(config) -> None:
    set_hypothesis_home_dir(None)
    shutil.rmtree(config.stash[HYPOTHESIS_HOME], ignore_errors=True)


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """Every test block of :mod:`support.blocks` exported once per session with
    :func:`ptczd_cosim.fmu.export_fmu`: name -> FMU path (the compiled objects from the
    user's build cache when a session before compiled them)."""
    from ptczd_cosim.fmu import export_fmu
    from ptczd_cosim.fmu.cache import default_cache

    root = tmp_path_factory.mktemp("master_fmus")
    cache = default_cache()
    return {name: export_fmu(build(), root / f"{name}.fmu", cache=cache)
            for name, build in BUILDERS.items()}


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """The session's folder of the project's FMUs, named ``fmus`` (the SSDs of ``models/``
    reference ``../fmus/<name>.fmu``). Tests build into it with ``ensure_fmu``, which takes
    an FMU the user's build cache holds (``PTCZD_COSIM_CACHE``) instead of compiling it."""
    path = tmp_path_factory.mktemp("project") / "fmus"
    path.mkdir()
    return path


@pytest.fixture(scope="session")
def cosserat_fmu(fmu_dir) -> Path:
    """The Cosserat plant's FMI 2.0 Co-Simulation FMU in :func:`fmu_dir` (from the user's build
    cache when a session before built it)."""
    from ptczd_cosim.fmu.build import ensure_fmu

    return ensure_fmu("cdr_cosserat_plant", fmu_dir, model_exchange=False).path


@pytest.fixture(scope="session")
def project_models(fmu_dir) -> Path:
    """A copy of the checkout's ``models/`` next to :func:`fmu_dir`, with every FMU its
    systems use built (Co-Simulation is all they use; compiled on every core, or taken from
    the user's build cache), so the scenarios run without writing into the checkout."""
    from ptczd_cosim.fmu.build import build_all
    from ptczd_cosim.ssp import read_ssd

    models = fmu_dir.parent / "models"
    shutil.copytree(REPO / "models", models)
    names = {Path(c.source).stem for ssd in sorted(models.glob("*.ssd"))
             for c in read_ssd(ssd).components}
    build_all(sorted(names), fmu_dir, model_exchange=False)
    return models


#: the FMUs of the CDR Lissajous scenario (models/cdr_lissajous.ssd)
LISSAJOUS_FMUS = ("reference", "ptczd_controller", "cdr_plant", "sensor")


@pytest.fixture(scope="session")
def lissajous_models(fmu_dir) -> Path:
    """A copy of the checkout's ``models/`` next to :func:`fmu_dir` with only the FMUs of the
    CDR Lissajous scenario built (the DDS loop's tests need no other)."""
    from ptczd_cosim.fmu.build import ensure_fmu

    for name in LISSAJOUS_FMUS:
        ensure_fmu(name, fmu_dir, model_exchange=False)
    models = fmu_dir.parent / "lissajous_models"  # its SSDs' ../fmus is fmu_dir
    if not models.exists():
        shutil.copytree(REPO / "models", models)
    return models


def _checkout_files() -> set[Path]:
    return {p for d in ("fmus", "models") for p in (REPO / d).rglob("*") if p.is_file()}


@pytest.fixture(scope="session", autouse=True)
def checkout_stays_untouched():
    """The suite adds no file to the checkout's ``fmus/`` or ``models/``: a test that builds or
    writes there (instead of ``fmu_dir``, ``project_models`` or ``tmp_path``) fails the
    session."""
    before = _checkout_files()
    yield
    added = sorted(str(p.relative_to(REPO)) for p in _checkout_files() - before)
    assert not added, f"the test suite wrote into the checkout: {added}"
