"""The project's FMUs: a catalogue of block builders, a source-hash cache, ``ptczd-cosim build``.

Every FMU in :data:`CATALOGUE` is built from its block into ``<fmu_dir>/<name>.fmu`` (FMI 2.0)
and, when asked for (``ptczd-cosim build`` does), into ``<fmu_dir>/fmi3/<name>.fmu`` (FMI 3.0),
both from the same generated CasADi C (:func:`~ptczd_cosim.fmu.codegen.generate_model`). A build is
skipped when the FMU on disk was built from the same sources: the SHA-256 of the generated C,
the wrapper, the options and the compiler version (see
:func:`~ptczd_cosim.fmu.codegen.generate_sources`) is kept in ``<fmu_dir>/manifest.json`` and
the FMU's GUID, derived from that hash, must match too. A build holds a lock on
``<fmu_dir>/.<name>.lock``, so two processes that need the same FMU build it once, and
:func:`build_all` compiles different FMUs in parallel.
"""

from __future__ import annotations

import ast
import dataclasses
import fcntl
import functools
import hashlib
import importlib
import importlib.metadata
import importlib.util
import inspect
import json
import os
import sys
import threading
import time
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca

from .._io import atomic_write_text
from .._version import __version__
from ..blocks.base import Block
from ..errors import ExportError
from ..plants.registry import ROBOTS
from .cache import BuildCache, default_cache, file_lock
from .codegen import (
    FMI_VERSIONS,
    ExportOptions,
    ModelCode,
    Sources,
    compiler_version,
    generate_model,
    generate_sources,
)
from .export import export_fmu

__all__ = [
    "FmuRecipe",
    "CATALOGUE",
    "PROJECT_FMUS",
    "BuildResult",
    "ensure_fmu",
    "build_all",
    "start_build",
    "BuildInProgress",
    "fmu_guid",
    "with_options",
    "DEFAULT_FMU_DIR",
    "MANIFEST",
    "fmu_path",
    "inputs_key",
]

#: Where ``ptczd-cosim build`` writes, relative to the working directory.
DEFAULT_FMU_DIR = Path("fmus")
MANIFEST = "manifest.json"
_MANIFEST_LOCK = ".manifest.lock"


@dataclass(frozen=True)
class FmuRecipe:
    """How to get the block of one project FMU: ``module.function(**kwargs)[.attribute]``.

    The module is imported only when the block is needed.
    """

    module: str
    function: str
    kwargs: Mapping[str, object] = field(default_factory=dict)
    attribute: str | None = None
    options: ExportOptions = field(default_factory=ExportOptions)

    def block(self) -> Block:
        try:
            mod = importlib.import_module(self.module)
            builder = getattr(mod, self.function)
        except (ImportError, AttributeError) as exc:
            raise ExportError(
                f"builder {self.module}.{self.function} is not available: {exc}"
            ) from exc
        try:
            made = builder(**dict(self.kwargs))
        except (ValueError, TypeError, ArithmeticError, RuntimeError) as exc:
            raise ExportError(f"{self.module}.{self.function} failed: {exc}") from exc
        block = getattr(made, self.attribute) if self.attribute else made
        if not isinstance(block, Block):
            raise ExportError(
                f"{self.module}.{self.function} gave {type(block).__name__}, not a Block"
            )
        return block


#: name -> recipe of every FMU the project ships (``fmus/<name>.fmu``); a new block adds a line.
#: The plant FMUs come from the robot registry (:data:`ptczd_cosim.plants.registry.ROBOTS`).
CATALOGUE: dict[str, FmuRecipe] = {
    **{r.fmu: FmuRecipe(r.module, r.builder, attribute="block",
                        options=ExportOptions(**r.export_options))
       for r in ROBOTS.values()},
    "ptczd_controller": FmuRecipe("ptczd_cosim.controllers", "build_controller", {"m": 3, "n": 6}),
    "oznd_controller": FmuRecipe("ptczd_cosim.controllers", "build_oznd", {"m": 3, "n": 6}),
    "akf_controller": FmuRecipe("ptczd_cosim.controllers", "build_akf", {"m": 3, "n": 6}),
    "reference": FmuRecipe("ptczd_cosim.blocks.reference", "build_reference"),
    "sensor": FmuRecipe("ptczd_cosim.blocks.sensor", "build_sensor"),
    "disturbance": FmuRecipe("ptczd_cosim.blocks.disturbance", "build_disturbance"),
}
#: the FMUs every system of the paper needs (``ptczd-cosim build`` builds the whole catalogue)
PROJECT_FMUS = ("cdr_plant", "ctr_plant", "pcr_plant", "ptczd_controller", "reference", "sensor")


def with_options(
    catalogue: Mapping[str, FmuRecipe], options: Sequence[str]
) -> dict[str, FmuRecipe]:
    """The catalogue with builder keywords overridden, from ``"NAME.KEY=VALUE"`` strings.

    ``VALUE`` is read as a Python literal (``4``, ``0.5``, ``True``); e.g.
    ``["ptczd_controller.m=2", "ptczd_controller.n=4"]`` builds a controller for 2 task-space
    coordinates and 4 actuators.
    """
    out = dict(catalogue)
    for item in options:
        target, sep, text = item.partition("=")
        name, dot, key = target.partition(".")
        if not (sep and dot and key):
            raise ValueError(f"option {item!r} is not NAME.KEY=VALUE")
        if name not in out:
            raise ValueError(f"option {item!r}: no FMU named {name!r}; known: {sorted(out)}")
        try:
            value = ast.literal_eval(text)
        except (ValueError, SyntaxError) as exc:
            raise ValueError(f"option {item!r}: {text!r} is not a number or literal") from exc
        recipe = out[name]
        builder = getattr(importlib.import_module(recipe.module), recipe.function)
        keywords = inspect.signature(builder).parameters
        if key not in keywords and not any(k.kind is k.VAR_KEYWORD for k in keywords.values()):
            raise ValueError(f"option {item!r}: {recipe.function} has no keyword {key!r}; its "
                             f"keywords are {list(keywords)}")
        out[name] = dataclasses.replace(recipe, kwargs={**recipe.kwargs, key: value})
    return out


@dataclass(frozen=True)
class BuildResult:
    """What :func:`ensure_fmu` did for one FMU.

    Attributes
    ----------
    name : str
    path : pathlib.Path
    built : bool
        True when the FMU at ``path`` was (re)written (compiled, or copied from the build
        cache); False when the FMU there was up to date.
    seconds : float
        Wall time in s: the freshness check and, when built, the block builder, source
        generation, compilation and packing (or the copy from the cache).
    source_hash : str
        The SHA-256 of the FMU's generated sources (its GUID derives from it).
    error : str
        Why the build failed (only with ``build_all(..., keep_going=True)``; else "").
    fmi_version : str
        ``"2.0"`` or ``"3.0"``.
    from_cache : bool
        The FMU was copied from the build cache instead of compiled.
    model_exchange : bool
        The FMU carries the Model Exchange interface (for a block with a continuous-time
        form).
    """

    name: str
    path: Path
    built: bool
    seconds: float
    source_hash: str
    error: str = ""
    fmi_version: str = "2.0"
    from_cache: bool = False
    model_exchange: bool = True


def fmu_path(fmu_dir: str | os.PathLike[str], name: str, fmi_version: str = "2.0") -> Path:
    """Where the build writes FMU ``name``: ``<fmu_dir>/<name>.fmu`` (FMI 2.0) or
    ``<fmu_dir>/fmi3/<name>.fmu`` (FMI 3.0)."""
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(f"fmi_version = {fmi_version!r}; expected one of {sorted(FMI_VERSIONS)}")
    folder = Path(fmu_dir) if fmi_version == "2.0" else Path(fmu_dir) / "fmi3"
    return folder / f"{name}.fmu"


def _manifest_key(name: str, fmi_version: str) -> str:
    return name if fmi_version == "2.0" else f"fmi3/{name}"


def fmu_guid(path: str | os.PathLike[str]) -> str | None:
    """The GUID in an FMU's ``modelDescription.xml`` (the ``instantiationToken`` of FMI 3.0;
    None if missing or unreadable)."""
    try:
        with zipfile.ZipFile(path) as zf:
            root = ET.fromstring(zf.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        return None
    return root.get("guid") or root.get("instantiationToken")


def _read_manifest(fmu_dir: Path) -> dict[str, dict[str, object]]:
    try:
        data = json.loads((fmu_dir / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _update_manifest(fmu_dir: Path, name: str, entry: Mapping[str, object]) -> None:
    """Replace one entry of the manifest (read-modify-write under the manifest lock)."""
    with file_lock(fmu_dir / _MANIFEST_LOCK):
        data = _read_manifest(fmu_dir)
        data[name] = dict(entry)
        atomic_write_text(fmu_dir / MANIFEST, json.dumps(data, indent=2, sort_keys=True) + "\n")


# -- what an FMU is built from ------------------------------------------------------------------

#: files of the package whose text can reach a generated FMU
_PACKAGE_SUFFIXES = (".py", ".c", ".h", ".xml")


@functools.cache
def _tree_digest(root: str) -> str:
    """SHA-256 over the relative paths and contents of the package's source files."""
    digest = hashlib.sha256()
    base = Path(root)
    for path in sorted(p for p in base.rglob("*") if p.suffix in _PACKAGE_SUFFIXES
                       and "__pycache__" not in p.parts and p.is_file()):
        digest.update(str(path.relative_to(base)).encode("utf-8") + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


@functools.cache
def _module_digest(module: str) -> str:
    """The source digest a recipe's builder module adds: "" for a module of this package
    (covered by the package's digest), else the SHA-256 of the module's file."""
    if module == "ptczd_cosim" or module.startswith("ptczd_cosim."):
        return ""
    spec = importlib.util.find_spec(module)
    origin = getattr(spec, "origin", None)
    if not origin or not Path(origin).is_file():
        raise ExportError(f"the source of builder module {module!r} is not a file")
    return hashlib.sha256(Path(origin).read_bytes()).hexdigest()


def inputs_key(recipe: FmuRecipe, fmi_version: str = "2.0") -> str:
    """The key of the FMU ``recipe`` builds, from the inputs of its generation alone: the
    package's source files, the builder module (outside the package), the versions of Python,
    CasADi, NumPy and FMPy (the FMI headers), the recipe with its options, the FMI version and
    the compiler's version. Equal keys give the same generated sources, so a build whose key
    the manifest or the build cache holds needs no code generation at all."""
    import numpy as np

    package = Path(__file__).resolve().parents[1]
    fmpy = importlib.metadata.version("fmpy")
    identity = {
        "package": _tree_digest(str(package)),
        "module": _module_digest(recipe.module),
        "versions": [sys.version, ca.__version__, np.__version__, fmpy, __version__],
        "recipe": [recipe.module, recipe.function, repr(sorted(recipe.kwargs.items())),
                   recipe.attribute, repr(sorted(recipe.options.as_dict().items()))],
        "fmi_version": fmi_version,
        "compiler": compiler_version(recipe.options.compiler),
    }
    return hashlib.sha256(json.dumps(identity, sort_keys=True).encode("utf-8")).hexdigest()


def _cs_only(recipe: FmuRecipe) -> FmuRecipe:
    return dataclasses.replace(recipe, options=dataclasses.replace(recipe.options,
                                                                   model_exchange=False))


def _resolve_cache(cache: BuildCache | bool | None) -> BuildCache | None:
    if cache is True:
        return default_cache()
    if cache is False or cache is None:
        return None
    if not isinstance(cache, BuildCache):
        raise ValueError(f"cache = {cache!r}; expected a BuildCache, True or False")
    return cache


# -- one FMU ------------------------------------------------------------------------------------


@dataclass
class _Task:
    """One FMU to make: its recipe (with the interfaces it gets), key and destination."""

    name: str
    recipe: FmuRecipe
    fmi_version: str
    key: str
    path: Path
    t0: float
    block: Block | None = None
    sources: Sources | None = None


def _fresh(fmu_dir: Path, name: str, fmi_version: str, keys: Sequence[str]
           ) -> dict[str, object] | None:
    """The manifest entry of an FMU in ``fmu_dir`` built from one of ``keys`` and still there
    (its GUID matches), else None."""
    entry = _read_manifest(fmu_dir).get(_manifest_key(name, fmi_version), {})
    if entry.get("inputs_key") in keys and entry.get("guid") and \
            fmu_guid(fmu_path(fmu_dir, name, fmi_version)) == entry["guid"]:
        return entry
    return None


def _record(task: _Task, sources: Sources, seconds: float) -> dict[str, object]:
    return {
        "inputs_key": task.key,
        "source_hash": sources.source_hash,
        "guid": sources.guid,
        "fmi_version": task.fmi_version,
        "model_exchange": sources.continuous is not None,
        "options": task.recipe.options.as_dict(),
        "compiler": compiler_version(task.recipe.options.compiler),
        "casadi": ca.__version__,
        "ptczd_cosim": __version__,
        "compile_seconds": round(seconds, 3),
    }


def _result(task: _Task, entry: Mapping[str, object], built: bool, from_cache: bool
            ) -> BuildResult:
    return BuildResult(task.name, task.path, built, time.perf_counter() - task.t0,
                       str(entry.get("source_hash", "")), fmi_version=task.fmi_version,
                       from_cache=from_cache,
                       model_exchange=bool(entry.get("model_exchange", False)))


def _plan(name: str, recipes: Mapping[str, FmuRecipe], fmu_dir: Path, fmi_version: str,
          model_exchange: bool, force: bool) -> BuildResult | _Task:
    """What making FMU ``name`` takes: nothing (a :class:`BuildResult`: the FMU in
    ``fmu_dir`` is fresh) or a :class:`_Task`. Without ``model_exchange`` an FMU that has it
    serves too."""
    if name not in recipes:
        raise ValueError(f"no FMU named {name!r}; known: {sorted(recipes)}")
    t0 = time.perf_counter()
    full = recipes[name]
    recipe = full if model_exchange else _cs_only(full)
    key = inputs_key(recipe, fmi_version)
    task = _Task(name, recipe, fmi_version, key, fmu_path(fmu_dir, name, fmi_version), t0)
    if not force:
        keys = [key] if model_exchange else [key, inputs_key(full, fmi_version)]
        entry = _fresh(fmu_dir, name, fmi_version, keys)
        if entry is not None:
            return _result(task, entry, False, False)
    return task


def _from_cache(fmu_dir: Path, task: _Task, cache: BuildCache | None) -> BuildResult | None:
    """Copy the task's FMU from the cache into ``fmu_dir`` (None when it holds none)."""
    if cache is None:
        return None
    task.path.parent.mkdir(parents=True, exist_ok=True)
    record = cache.get_fmu(task.key, task.path)
    if record is None or fmu_guid(task.path) != record.get("guid"):
        return None
    _update_manifest(fmu_dir, _manifest_key(task.name, task.fmi_version), record)
    return _result(task, record, True, True)


def _generate(task: _Task, models: dict[str, ModelCode]) -> None:
    """Build the block and generate the sources (CasADi work: in the calling thread; one
    generation of the CasADi C serves both FMI versions)."""
    block = task.recipe.block()
    if block.name != task.name:
        raise ExportError(f"recipe {task.name!r} builds a block named {block.name!r}")
    options = task.recipe.options
    mkey = f"{task.name}\0{options!r}"
    if mkey not in models:
        models[mkey] = generate_model(block, options)
    task.block = block
    task.sources = generate_sources(block, options, fmi_version=task.fmi_version,
                                    model=models[mkey])


def _compile(fmu_dir: Path, task: _Task, cache: BuildCache | None,
             slots: threading.Semaphore | None) -> BuildResult:
    """Compile and pack a generated task into ``fmu_dir`` (objects through the cache) and
    store the FMU in the cache."""
    assert task.block is not None and task.sources is not None
    t0 = time.perf_counter()
    export_fmu(task.block, task.path, sources=task.sources, cache=cache, slots=slots)
    record = _record(task, task.sources, time.perf_counter() - t0)
    _update_manifest(fmu_dir, _manifest_key(task.name, task.fmi_version), record)
    if cache is not None:
        cache.put_fmu(task.key, task.path, record)
    return _result(task, record, True, False)


def _dir_lock(fmu_dir: Path, name: str, fmi_version: str) -> Path:
    return fmu_dir / (f".{name}.lock" if fmi_version == "2.0" else f".fmi3-{name}.lock")


def ensure_fmu(
    name: str,
    fmu_dir: str | os.PathLike[str] = DEFAULT_FMU_DIR,
    *,
    force: bool = False,
    catalogue: Mapping[str, FmuRecipe] | None = None,
    fmi_version: str = "2.0",
    model_exchange: bool = True,
    cache: BuildCache | bool | None = True,
) -> BuildResult:
    """Make sure ``<fmu_dir>/<name>.fmu`` (or, for FMI 3.0, ``<fmu_dir>/fmi3/<name>.fmu``)
    exists and is built from the current sources.

    This is what a simulation calls before it loads a project FMU: a missing or stale FMU is
    taken from the build cache or built (and then stored there), an up-to-date one is left
    alone.

    Parameters
    ----------
    name : str
        A key of :data:`CATALOGUE` (or of ``catalogue``).
    fmu_dir : path-like-like
        Folder of the FMUs (created if needed).
    force : bool
        Rebuild (compile, without the build cache's FMUs or objects) even when up to date.
    catalogue : Mapping, optional
        Recipes to use instead of :data:`CATALOGUE`.
    fmi_version : {"2.0", "3.0"}
        The FMI version of the FMU.
    model_exchange : bool
        The FMU must carry the Model Exchange interface (a block with a continuous-time form).
        False: a Co-Simulation FMU is enough (one with Model Exchange serves as well; a new
        one is built without it).
    cache : BuildCache, True or False
        The build cache (True: :func:`~ptczd_cosim.fmu.cache.default_cache`, the user's;
        False: none).

    Returns
    -------
    BuildResult

    Raises
    ------
    ValueError
        For a name that is not in the catalogue.
    ExportError
        If the builder is not available or the compilation fails.
    """
    fmu_dir = Path(fmu_dir)
    recipes = CATALOGUE if catalogue is None else catalogue
    cache_ = None if force else _resolve_cache(cache)
    with file_lock(_dir_lock(fmu_dir, name, fmi_version)):
        planned = _plan(name, recipes, fmu_dir, _check_versions((fmi_version,))[0],
                        model_exchange, force)
        if isinstance(planned, BuildResult):
            return planned
        if cache_ is None:
            _generate(planned, {})
            return _compile(fmu_dir, planned, None, None)
        with cache_.lock(planned.key):
            hit = _from_cache(fmu_dir, planned, cache_)
            if hit is not None:
                return hit
            _generate(planned, {})
            return _compile(fmu_dir, planned, cache_, None)


def _check_versions(fmi_versions: Sequence[str]) -> tuple[str, ...]:
    versions = tuple(dict.fromkeys(fmi_versions))
    bad = [v for v in versions if v not in FMI_VERSIONS]
    if bad or not versions:
        raise ValueError(f"fmi_versions = {list(fmi_versions)!r}; expected some of "
                         f"{sorted(FMI_VERSIONS)}")
    return versions


def build_all(
    names: Sequence[str] | None = None,
    fmu_dir: str | os.PathLike[str] = DEFAULT_FMU_DIR,
    **options,
) -> list[BuildResult]:
    """:func:`ensure_fmu` for each of ``names`` (default: the whole catalogue) and each of
    ``fmi_versions``, with up to ``jobs`` compilers at once (default: every core):
    :func:`start_build` and then its :meth:`BuildInProgress.wait`.

    The FMUs that are fresh in ``fmu_dir`` or held by the cache are done first; the others'
    blocks and sources are then made one after the other in this thread (CasADi), each handed
    to the compiling threads as soon as it is generated (the versions of one FMU share one
    generation of its C, and the build cache compiles that C once for both). An FMU another
    process is building is waited for last and then taken from the cache.

    Parameters
    ----------
    names, fmu_dir, **options
        As for :func:`start_build`: ``force``, ``jobs``, ``keep_going``, ``catalogue``,
        ``fmi_versions``, ``model_exchange``, ``cache``, ``progress``.

    Returns
    -------
    list of BuildResult
        In the order of ``names``, and for each name in the order of ``fmi_versions``.
    """
    return start_build(names, fmu_dir, **options).wait()


class BuildInProgress:
    """The compiles :func:`start_build` left running; :meth:`wait` finishes the build."""

    def __init__(self, wait: Callable[[], list[BuildResult]]) -> None:
        self._wait = wait
        self._results: list[BuildResult] | None = None

    def wait(self) -> list[BuildResult]:
        """Wait for the compiles (and build what another process held), in this thread;
        returns what :func:`build_all` returns. Raises as :func:`build_all` does."""
        if self._results is None:
            self._results = self._wait()
        return self._results


def start_build(
    names: Sequence[str] | None = None,
    fmu_dir: str | os.PathLike[str] = DEFAULT_FMU_DIR,
    *,
    force: bool = False,
    jobs: int | None = None,
    keep_going: bool = False,
    catalogue: Mapping[str, FmuRecipe] | None = None,
    fmi_versions: Sequence[str] = ("2.0",),
    model_exchange: bool = True,
    cache: BuildCache | bool | None = True,
    progress: Callable[[BuildResult], None] | None = None,
) -> BuildInProgress:
    """:func:`build_all` up to the compiles: every CasADi step (blocks, generated C) is done in
    this thread before it returns, the compilers are left running in threads of their own, and
    :meth:`BuildInProgress.wait` (from this thread) finishes the build. Meanwhile the caller
    may do other work, so long as it does not need these FMUs (the paper job runs Table I
    while the plants it does not use compile).

    Parameters
    ----------
    names : sequence of str, optional
        Catalogue names (default: the whole catalogue).
    fmu_dir : path-like
        The FMU folder.
    force : bool
        Compile afresh, taking nothing from the build cache and storing nothing in it.
    jobs : int, optional
        Compilers at once (default: every core).
    keep_going : bool
        Return a :class:`BuildResult` with ``error`` set for an FMU that failed instead of
        raising, and build the others.
    catalogue : mapping, optional
        Name -> :class:`FmuRecipe` (default :data:`CATALOGUE`).
    fmi_versions : sequence of str
        "2.0" and/or "3.0".
    model_exchange : bool
        Also the Model Exchange interface of the blocks that have one.
    cache : BuildCache, bool or None
        The build cache (True/None: the default one; False: none).
    progress : callable, optional
        Called with each :class:`BuildResult` as its FMU is done (from the thread that
        called this function or :meth:`BuildInProgress.wait`).
    """
    recipes = CATALOGUE if catalogue is None else catalogue
    jobs = (os.cpu_count() or 1) if jobs is None else jobs
    if jobs < 1:
        raise ValueError(f"jobs = {jobs}; expected >= 1")
    fmu_dir = Path(fmu_dir)
    order = list(names) if names else list(recipes)
    versions = _check_versions(fmi_versions)
    cache_ = None if force else _resolve_cache(cache)
    done: dict[tuple[str, str], BuildResult] = {}

    def finish(name: str, version: str, res: BuildResult) -> None:
        done[name, version] = res
        if progress is not None:
            progress(res)

    def failure(name: str, version: str, exc: ExportError, t0: float) -> BuildResult:
        if not keep_going:
            raise exc
        return BuildResult(name, fmu_path(fmu_dir, name, version), False,
                           time.perf_counter() - t0, "", str(exc), version)

    slots = threading.Semaphore(jobs)
    models: dict[str, ModelCode] = {}
    pool = ThreadPoolExecutor(max_workers=2 * jobs + 1)
    pending: dict[Future[BuildResult], _Task] = {}

    def collect(block: bool) -> None:
        ready = [f for f in pending if f.done()] if not block else \
            list(wait(pending, return_when=FIRST_COMPLETED).done)
        for fut in ready:
            task = pending.pop(fut)
            try:
                res = fut.result()
            except ExportError as exc:
                res = failure(task.name, task.fmi_version, exc, task.t0)
            finish(task.name, task.fmi_version, res)

    def compile_and_release(task: _Task, held: ExitStack) -> BuildResult:
        # the locks go as soon as the FMU is in place (in the compiling thread: the main
        # thread may be waiting for another process's lock, which may wait for these)
        with held:
            return _compile(fmu_dir, task, cache_, slots)

    def start(task: _Task, wait_for_lock: bool) -> bool:
        """Take the task's locks (the folder's, the cache key's), then copy it from the
        cache or generate it and hand it to a compiling thread. False: another process
        holds a lock (not waiting)."""
        held = ExitStack()
        if not _try_lock(held, _dir_lock(fmu_dir, task.name, task.fmi_version),
                         wait_for_lock) or (cache_ is not None and not _try_lock(
                             held, cache_.lock_path(task.key),
                             wait_for_lock)):
            held.close()
            return False
        try:
            hit = _from_cache(fmu_dir, task, cache_)
            if hit is not None:
                held.close()
                finish(task.name, task.fmi_version, hit)
                return True
            _generate(task, models)
        except ExportError as exc:
            held.close()
            finish(task.name, task.fmi_version,
                   failure(task.name, task.fmi_version, exc, task.t0))
            return True
        except BaseException:
            held.close()
            raise
        pending[pool.submit(compile_and_release, task, held)] = task
        return True

    deferred: list[_Task] = []
    try:
        todo: list[_Task] = []
        for name in order:
            for version in versions:
                try:
                    planned = _plan(name, recipes, fmu_dir, version, model_exchange, force)
                except ExportError as exc:
                    finish(name, version, failure(name, version, exc, time.perf_counter()))
                    continue
                if isinstance(planned, BuildResult):
                    finish(name, version, planned)
                else:
                    todo.append(planned)

        # the models kept as MX (a root finder inside: their C is the largest and takes the
        # longest compile) are generated first, so that their compiles overlap the rest
        todo.sort(key=lambda task: task.recipe.options.expand)
        for task in todo:
            if not start(task, wait_for_lock=False):
                deferred.append(task)
            collect(block=False)
    except BaseException:
        pool.shutdown(wait=True)
        raise

    def finish_build() -> list[BuildResult]:
        try:
            for task in deferred:
                # another process is making it: wait for it (holding no lock), then take it
                fresh = _plan(task.name, recipes, fmu_dir, task.fmi_version, model_exchange,
                              force)
                if isinstance(fresh, BuildResult):
                    finish(task.name, task.fmi_version, fresh)
                else:
                    start(fresh, wait_for_lock=True)
                collect(block=False)
            while pending:
                collect(block=True)
        finally:
            pool.shutdown(wait=True)
        return [done[name, v] for name in order for v in versions]

    return BuildInProgress(finish_build)


def _try_lock(stack: ExitStack, lock_file: Path, block: bool) -> bool:
    """Take an exclusive lock on ``lock_file``, released when ``stack`` closes; without
    ``block``, False when another process holds it."""
    lock_file.parent.mkdir(parents=True, exist_ok=True)
    fh = stack.enter_context(open(lock_file, "a+"))
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | (0 if block else fcntl.LOCK_NB))
    except BlockingIOError:
        return False
    stack.callback(fcntl.flock, fh, fcntl.LOCK_UN)
    return True
