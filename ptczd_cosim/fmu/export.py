"""Compile and pack a block into a standalone FMI 2.0 or FMI 3.0 FMU (Co-Simulation, and Model
Exchange for a block with a continuous-time form).

The FMU holds ``modelDescription.xml``, ``binaries/<platform>/<id>.so`` (``linux64`` for FMI 2.0,
``x86_64-linux`` for FMI 3.0; only the ``fmi2*`` or ``fmi3*`` functions are visible) and
``sources/`` (wrapper, shared core, CasADi model, headers; for FMI 3.0 also
``buildDescription.xml``), so that another platform can rebuild it from the archive alone. The
file is written next to its destination under a temporary name and renamed into place, so an
FMU that exists is always complete; its entries carry a fixed time stamp, so the same sources
and compiler give the same bytes.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import threading
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from .._io import atomic_write
from ..blocks.base import Block
from ..errors import ExportError
from .cache import BuildCache, object_key
from .codegen import ExportOptions, Sources, compiler_version, generate_sources
from .model_description3 import PLATFORM_TUPLE

__all__ = ["export_fmu", "compile_binary", "PLATFORM", "PLATFORMS"]

#: FMI 2.0 platform folder of the binary this module builds.
PLATFORM = "linux64"
#: FMI version -> platform folder of the binary
PLATFORMS = {"2.0": PLATFORM, "3.0": PLATFORM_TUPLE}

def _run(cmd: list[str], cwd: Path) -> str:
    try:
        out = subprocess.run(cmd, cwd=cwd, check=True, capture_output=True, text=True)
    except subprocess.CalledProcessError as exc:
        raise ExportError(
            f"command failed ({exc.returncode}): {' '.join(cmd)}\n{exc.stderr.strip()}"
        ) from exc
    return out.stderr


def compile_binary(sources: Sources, build_dir: Path, *, cache: BuildCache | None = None,
                   slots: threading.Semaphore | None = None) -> Path:
    """Write ``sources`` to ``build_dir`` and compile them into ``<id>.so`` there.

    The wrapper is compiled with warnings as errors; the CasADi-generated model with warnings
    on (they are returned in the exception text if the compilation fails). The objects are
    compiled in parallel, each at the optimisation level :meth:`ExportOptions.cflags` gives its
    file. With a ``cache`` every object is taken from it when it holds one compiled from the
    same text, headers, compiler and flags, and stored in it otherwise; ``slots`` bounds the
    compilers running at once across concurrent builds.
    """
    build_dir = Path(build_dir)
    for name, text in sources.files.items():
        (build_dir / name).write_text(text, encoding="utf-8")
    cc = shutil.which(sources.options.compiler)
    if cc is None:
        raise ExportError(f"C compiler {sources.options.compiler!r} not found on PATH")
    # -Wno-type-limits: the value-reference range checks are generic in NU, NY, NP and
    # compare with 0 for a block without inputs
    extra = {sources.wrapper_file: ["-Werror", "-Wno-type-limits"]}
    jobs = [(c_file, f"{Path(c_file).stem}.o",
             [*sources.options.cflags(c_file), *extra.get(c_file, [])])
            for c_file in sources.c_files()]
    version = compiler_version(sources.options.compiler) if cache is not None else ""

    def compile_one(job: tuple[str, str, list[str]]) -> None:
        c_file, obj, flags = job

        def compile_to(dest: Path) -> None:
            if slots is None:
                _run([cc, *flags, "-c", c_file, "-o", dest.name], build_dir)
                return
            with slots:
                _run([cc, *flags, "-c", c_file, "-o", dest.name], build_dir)

        if cache is None:
            compile_to(build_dir / obj)
        else:
            cache.object(object_key(c_file, sources.files, version, flags), build_dir / obj,
                         compile_to)

    with ThreadPoolExecutor(max_workers=len(jobs)) as pool:
        list(pool.map(compile_one, jobs))
    so = build_dir / f"{sources.model_identifier}.so"
    _run([cc, "-shared", "-fvisibility=hidden", "-o", so.name, *(obj for _, obj, _ in jobs),
          "-lm"], build_dir)
    return so


def _add(zf: zipfile.ZipFile, name: str, data: bytes, mode: int = 0o644) -> None:
    """Add a file with a fixed time stamp, so the same sources give the same archive."""
    info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = (0o100000 | mode) << 16
    zf.writestr(info, data)


def export_fmu(
    block: Block,
    path: str | os.PathLike[str],
    *,
    options: ExportOptions | None = None,
    sources: Sources | None = None,
    fmi_version: str = "2.0",
    cache: BuildCache | None = None,
    slots: threading.Semaphore | None = None,
) -> Path:
    """Write a standalone FMI 2.0 or 3.0 FMU of ``block`` to ``path``.

    Parameters
    ----------
    block : Block
        The block to export.
    path : path-like-like
        Destination ``.fmu`` file; its folder is created if needed. An existing file is
        replaced atomically.
    options : ExportOptions, optional
        Code generation and compiler options.
    sources : Sources, optional
        Sources already generated by :func:`~ptczd_cosim.fmu.codegen.generate_sources` for
        this block and these options (the build cache passes them to avoid generating twice);
        their FMI version is the FMU's.
    fmi_version : {"2.0", "3.0"}
        The FMI version when ``sources`` are generated here.
    cache : BuildCache, optional
        Take the compiled objects from this build cache, and store them there
        (:func:`compile_binary`).
    slots : threading.Semaphore, optional
        Bounds the compilers running at once across concurrent exports.

    Returns
    -------
    pathlib.Path
        The path of the FMU.

    Raises
    ------
    ExportError
        If the compiler is missing or fails, or a unit cannot be written.
    """
    path = Path(path)
    if path.suffix != ".fmu":
        raise ValueError(f"path {str(path)!r} must end in '.fmu'")
    if sources is None:
        sources = generate_sources(block, options, fmi_version=fmi_version)
    elif sources.model_identifier != block.name:
        raise ValueError(
            f"sources are for {sources.model_identifier!r}, not for block {block.name!r}"
        )
    xml = sources.model_description(block)
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"{block.name}-build-") as tmp:
        so = compile_binary(sources, Path(tmp), cache=cache, slots=slots)

        def write(partial: Path) -> None:
            with zipfile.ZipFile(partial, "w", compression=zipfile.ZIP_DEFLATED) as zf:
                _add(zf, "modelDescription.xml", xml.encode("utf-8"))
                _add(zf, f"binaries/{PLATFORMS[sources.fmi_version]}/{so.name}", so.read_bytes(),
                     mode=0o755)
                for name in sorted(sources.files):
                    _add(zf, f"sources/{name}", sources.files[name].encode("utf-8"))

        atomic_write(path, write)
    return path
