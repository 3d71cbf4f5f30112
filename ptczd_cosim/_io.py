"""Atomic file output: every file the package writes goes to a temporary name in the target's
folder and is moved into place with :func:`os.replace`, so a failed or interrupted write never
leaves a truncated file under the final name nor destroys the file that was there."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = ["atomic_write", "atomic_write_text", "atomic_write_bytes"]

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


def atomic_write_bytes(path: str | Path, data: bytes, mode: int = FILE_MODE) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_write`)."""
    return atomic_write(path, lambda p: p.write_bytes(data), mode=mode)
