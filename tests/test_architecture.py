"""The package's layering: the symbolic core loads neither fmpy nor matplotlib, no module takes
part in an import cycle, and every third-party package imported is declared in pyproject.toml."""

from __future__ import annotations

import importlib.metadata
import json
import pkgutil
import re
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest
from support.imports import cycles, import_graph, top_level_imports

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "ptczd_cosim"

#: The symbolic core (a package stands for all its submodules). Edit this list when a core
#: module is renamed or added.
CORE_MODULES = (
    "ptczd_cosim.ptczd",
    "ptczd_cosim.controllers",
    "ptczd_cosim.plants",
    "ptczd_cosim.blocks",
)
#: What the core must not load: the FMU runtime and the plotting library.
FORBIDDEN_IN_CORE = ("fmpy", "matplotlib")


def _core_modules() -> list[str]:
    """:data:`CORE_MODULES` with every package expanded to its submodules (from the source
    tree, without importing anything)."""
    names = []
    for name in CORE_MODULES:
        names.append(name)
        folder = PACKAGE.parent.joinpath(*name.split("."))
        if folder.is_dir():
            names += [m.name for m in pkgutil.walk_packages([str(folder)], prefix=f"{name}.")]
    return names


def test_core_imports_neither_fmpy_nor_matplotlib():
    """Import every core module in a fresh interpreter; after each, none of
    :data:`FORBIDDEN_IN_CORE` may be in ``sys.modules``."""
    modules = _core_modules()
    script = textwrap.dedent(f"""
        import importlib, json, sys
        loaded = {{}}
        for name in {modules!r}:
            importlib.import_module(name)
            bad = sorted(m for m in {FORBIDDEN_IN_CORE!r} if m in sys.modules)
            if bad:
                loaded[name] = bad
                break
        print(json.dumps(loaded))
    """)
    out = subprocess.run([sys.executable, "-c", script], cwd=REPO, check=True,
                         capture_output=True, text=True)
    loaded = json.loads(out.stdout.splitlines()[-1])
    assert loaded == {}, f"the first core module that loads them: {loaded}"


def test_core_source_never_imports_fmpy_or_matplotlib():
    """Not even in a function: the core is usable where neither is installed."""
    offenders = {}
    for name in CORE_MODULES:
        path = PACKAGE.parent.joinpath(*name.split("."))
        folder = path if path.is_dir() else path.with_suffix(".py")
        found = top_level_imports(folder.parent if folder.is_file() else folder)
        for module in FORBIDDEN_IN_CORE:
            files = found.get(module, set())
            if folder.is_file():
                files = {f for f in files if f == folder.name}
            if files:
                offenders[f"{name}: {module}"] = sorted(files)
    assert offenders == {}, f"core modules that import {FORBIDDEN_IN_CORE}: {offenders}"


#: What running a system must not load: fmpy (the master loads FMUs itself), CasADi (the models'
#: symbolic side), and the plotting and scientific libraries no run step needs.
FORBIDDEN_IN_RUN = ("fmpy", "casadi", "matplotlib", "scipy", "pandas")


@pytest.mark.parametrize("engine", ["fast", "python"])
def test_running_a_system_loads_neither_fmpy_nor_casadi(engine, fmus, tmp_path):
    """``ptczd-cosim run`` of a two-FMU system in a fresh interpreter, through ``main`` as the
    command runs it; after the run (result written) none of :data:`FORBIDDEN_IN_RUN` may be in
    ``sys.modules``, and the run itself completed."""
    from support.blocks import make_ssp

    ssp = make_ssp(tmp_path / "pair.ssp", fmus,
                   [("src", "ramp", [("y", "output")]),
                    ("i", "integrator", [("u", "input"), ("y", "output")])],
                   [("src", "y", "i", "u")], start_time=0.0, stop_time=0.1, step=0.01)
    out = tmp_path / "r.npz"
    script = textwrap.dedent(f"""
        import json, sys
        from ptczd_cosim.cli import main
        code = main(["run", {str(ssp)!r}, "--out", {str(out)!r}, "--no-progress",
                     "--engine", {engine!r}])
        print(json.dumps([code, sorted(m for m in {FORBIDDEN_IN_RUN!r} if m in sys.modules)]))
    """)
    done = subprocess.run([sys.executable, "-c", script], cwd=REPO, check=True,
                          capture_output=True, text=True)
    code, loaded = json.loads(done.stdout.splitlines()[-1])
    assert code == 0 and out.exists(), done.stderr
    assert loaded == [], f"running a system loads {loaded}"


def test_package_has_no_import_cycle():
    found = cycles(import_graph(PACKAGE))
    assert found == [], "import cycles (lazy imports count): " + "; ".join(
        " <-> ".join(c) for c in found)


def test_import_graph_counts_lazy_and_string_imports_but_not_type_checking(tmp_path):
    """The checker itself, on a small package: a cycle through a function-level import, one
    through an ``importlib`` string, and none through a ``TYPE_CHECKING`` import."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    files = {
        "__init__.py": "",
        "a.py": "def f():\n    from . import b\n",
        "b.py": "from .a import f\n",
        "c.py": "import importlib\nM = importlib.import_module('pkg.d')\n",
        "d.py": "import pkg.c\n",
        "e.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .f import X\n",
        "f.py": "from .e import TYPE_CHECKING\nX = {'pkg': 1}\n",
    }
    for name, text in files.items():
        (pkg / name).write_text(text)
    graph = import_graph(pkg)
    assert graph["pkg.a"] == {"pkg", "pkg.b"} and graph["pkg.e"] == set()
    assert cycles(graph) == [["pkg.a", "pkg.b"], ["pkg.c", "pkg.d"]]


def _normalise(name: str) -> str:
    """PEP 503 normalised distribution name."""
    return re.sub(r"[-_.]+", "-", name).lower()


def _declared() -> dict[str, set[str]]:
    """Group (``dependencies`` or an extra) -> the distributions it declares (normalised)."""
    project = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    groups = {"dependencies": project["dependencies"], **project["optional-dependencies"]}
    name = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9._-]*)")
    return {g: {_normalise(name.match(req).group(1)) for req in reqs}
            for g, reqs in groups.items()}


def _distribution(module: str) -> str:
    """The distribution that provides top-level ``module`` (installed), else its own name."""
    provided = importlib.metadata.packages_distributions().get(module)
    return _normalise(provided[0] if provided else module)


def _local(folder: Path) -> set[str]:
    """Top-level names a folder provides itself (its modules and packages)."""
    return {p.stem for p in folder.glob("*.py")} | {p.name for p in folder.iterdir() if p.is_dir()}


@pytest.mark.parametrize(("folder", "groups"), [
    # the package: its dependencies or an extra (an optional feature)
    ("ptczd_cosim", ("dependencies", "all", "parquet", "ros")),
    # the suite runs with what ``pip install .[test]`` installs
    ("tests", ("dependencies", "all", "ros", "test")),
    ("benchmarks", ("dependencies", "all", "ros", "bench")),
    ("examples", ("dependencies", "all", "libcosim", "ros")),
    ("docs", ("dependencies", "all", "docs")),
])
def test_every_third_party_import_is_declared(folder, groups):
    declared = _declared()
    allowed = set().union(*(declared[g] for g in groups)) | {"ptczd-cosim"}
    local = {"ptczd_cosim"} | _local(REPO / folder) | _local(REPO / "tests")
    missing = {}
    for module, files in top_level_imports(REPO / folder).items():
        if module in sys.stdlib_module_names or module in local:
            continue
        if _distribution(module) not in allowed:
            missing[module] = sorted(files)
    assert missing == {}, f"imported in {folder}/ but not declared in {groups}: {missing}"
