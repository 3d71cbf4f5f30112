"""Atomic file output: every file the package writes goes to a temporary name in the target's
folder and is moved into place with :func:`os.replace`, so a failed or interrupted write never
leaves a truncated file under the final name nor destroys the file that was there."""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = ["atomic_write", "atomic_write_text", "atomic_write_bytes", "check_output_file",
           "check_output_dir", "failed_name", "unsafe_member", "write_csv"]

#: permissions of written files (readable by everyone, as an ordinary ``open(..., "w")`` gives)
FILE_MODE = 0o644


def atomic_write(path: str | Path, write: Callable[[Path], object], suffix: str = "",
                 mode: int = FILE_MODE) -> Path:
    """Call ``write(tmp)`` on a temporary path beside ``path``, then move it to ``path``.

    Parameters
    ----------
    path : str or Path
        Final file name; its folder must exist.
    write : callable
        ``write(tmp)`` writes the whole file to the :class:`~pathlib.Path` ``tmp``.
    suffix : str
        Ending of the temporary name, for writers that choose a format by it (``".npz"``).
    mode : int
        Permission bits of the final file.

    Returns
    -------
    Path
        ``path``. On any exception the temporary file is removed and ``path`` is untouched.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".partial{suffix}",
                               dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        write(tmp_path)
        os.chmod(tmp_path, mode)
        os.replace(tmp_path, path)
    finally:
        tmp_path.unlink(missing_ok=True)
    return path


def atomic_write_text(path: str | Path, text: str, mode: int = FILE_MODE) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_write`)."""
    return atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"), mode=mode)


def write_csv(path: str | Path, header, rows) -> Path:
    """A CSV file of ``header`` and ``rows`` (sequences of cells), written atomically."""
    import csv

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            w.writerows(rows)

    return atomic_write(path, write, ".csv")


def atomic_write_bytes(path: str | Path, data: bytes, mode: int = FILE_MODE) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_write`)."""
    return atomic_write(path, lambda p: p.write_bytes(data), mode=mode)


def check_output_file(path: str | Path, suffixes: tuple[str, ...], option: str = "--out") -> Path:
    """Check, before any work, that a file can be written at ``path``.

    Parameters
    ----------
    path : str or Path
        The output file (it may exist: it is replaced only by a complete new file).
    suffixes : tuple of str
        Allowed endings (``(".csv", ".npz")``); empty: any.
    option : str
        Name of the argument, for the message.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        Naming the path and what was expected: a wrong ending, a folder at ``path``, a parent
        that is a file, or a folder that cannot be written.
    """
    from .errors import InputError

    path = Path(path)
    if suffixes and path.suffix not in suffixes:
        raise InputError(f"{option} {path}: expected a file ending in {' or '.join(suffixes)}")
    if path.is_dir():
        raise InputError(f"{option} {path}: is a folder; expected a file name")
    _check_writable_parent(path.parent, option, path)
    return path


def check_output_dir(path: str | Path, option: str = "--out") -> Path:
    """Check, before any work, that ``path`` is (or can be created as) a writable folder.

    Raises
    ------
    InputError
        When ``path`` is a file, lies below a file, or cannot be written.
    """
    from .errors import InputError

    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {path}: is a file; expected a folder (existing or new)")
    _check_writable_parent(path, option, path)
    return path


def _check_writable_parent(folder: Path, option: str, path: Path) -> None:
    from .errors import InputError

    existing = folder
    while not existing.exists():
        if existing.parent == existing:
            break
        existing = existing.parent
    if not existing.is_dir():
        raise InputError(f"{option} {path}: cannot write there: {existing} is a file; "
                         "expected a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: cannot write there: the folder {existing} is not "
                         "writable")


def failed_name(path: str | Path) -> Path:
    """Where a failed run keeps what it computed: ``result.csv`` -> ``result.failed.csv`` (so
    that an existing ``result.csv`` from a good run is never replaced by a failed one)."""
    path = Path(path)
    return path.with_name(f"{path.stem}.failed{path.suffix}")


#: an archive member that extracts inside the target folder: no leading slash, no drive
_SAFE_MEMBER = re.compile(r"^[^/\\][^:]*$")


def unsafe_member(names) -> str | None:
    """The first of the archive member ``names`` that would be written outside the folder it
    is extracted into (an absolute name, a drive, a ``..`` part), or None."""
    for name in names:
        if not _SAFE_MEMBER.match(name) or ".." in Path(name).parts:
            return name
    return None
