"""An FMU unpacked for loading: what an instance needs (the model description, the binaries,
the resources), not the sources an FMU may carry (often most of the archive).

:func:`unpacked` extracts into a temporary folder of its own, removed when the instance is
freed, so that every instance loads its own copy of the shared library (no state shared between
two instances of one FMU through the library's globals).
"""

from __future__ import annotations

import contextlib
import shutil
import tempfile
import zipfile
from collections.abc import Iterator
from pathlib import Path

from .._io import unsafe_member
from ..errors import FmuError
from .description import FmuInfo

__all__ = ["unpacked"]


@contextlib.contextmanager
def unpacked(info: FmuInfo, prefix: str = "ptczd_") -> Iterator[Path]:
    """Extract the FMU of ``info`` (all but ``sources/``) into a temporary folder.

    Yields
    ------
    Path
        The folder (removed on exit).

    Raises
    ------
    FmuError
        For a damaged archive or a member name that would be written outside the folder.
    """
    tmp = Path(tempfile.mkdtemp(prefix=prefix))
    try:
        try:
            with zipfile.ZipFile(info.path) as zf:
                names = zf.namelist()
                bad = unsafe_member(names)
                if bad is not None:
                    raise FmuError(f"{info.path.name}: unsafe member name {bad!r} (it would "
                                   "be written outside the FMU's folder)")
                zf.extractall(tmp, members=[n for n in names if not n.startswith("sources/")])
        except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError) as exc:
            raise FmuError(f"{info.path.name}: a damaged archive: {exc}") from None
        yield tmp
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
