"""The build cache every checkout, virtual environment and test session of a user shares.

Two kinds of entry, each stored under the SHA-256 of everything that determines its bytes:

* **objects** (``objects/<key>.o``): one compiled C file, keyed by its text, the texts of the
  local headers it includes, the compiler's version and the flags (:func:`object_key`). The
  CasADi model code of a block is the same text in its FMI 2.0 and its FMI 3.0 FMU, so it is
  compiled once and linked into both; only the thin wrappers differ.
* **FMUs** (``fmus/<key>.fmu`` with ``<key>.json``, what the build recorded of it): a whole
  catalogue FMU, keyed by the inputs of its generation (the package's own sources, the versions
  of Python, CasADi and NumPy, the recipe, the options, the FMI version, the interfaces and the
  compiler; :func:`ptczd_cosim.fmu.build.inputs_key`), so a second checkout takes its FMUs
  without generating any code.

Where: ``--cache-dir`` (the ``cache_dir`` arguments), else ``$PTCZD_COSIM_CACHE``, else the
platform's user cache folder (``$XDG_CACHE_HOME/ptczd-cosim``, by default
``~/.cache/ptczd-cosim``, on Linux). ``--no-cache`` (``cache=None``) bypasses it. Every entry
is written under a temporary name and renamed into place, so a reader sees a whole entry or
none; a per-key lock makes two concurrent builds of the same entry compile it once (the second
waits and takes the first's result). Every hit refreshes the entry's modification time, and
after each new entry the least recently used ones are deleted while the cache holds more than
its bound (``$PTCZD_COSIM_CACHE_MAX_MB``, default 2048 MB).
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

__all__ = ["BuildCache", "default_cache", "object_key", "file_lock", "CACHE_ENV", "CACHE_MAX_ENV",
           "DEFAULT_MAX_BYTES"]

#: environment variable naming the cache folder
CACHE_ENV = "PTCZD_COSIM_CACHE"
#: environment variable bounding the cache's size, in MB
CACHE_MAX_ENV = "PTCZD_COSIM_CACHE_MAX_MB"
#: the default bound: the whole catalogue in both FMI versions with its objects is ~0.3 GB
DEFAULT_MAX_BYTES = 2048 * 2**20

_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.MULTILINE)


def object_key(c_file: str, files: Mapping[str, str], compiler: str, flags: list[str]) -> str:
    """The cache key of the object compiled from ``files[c_file]``: SHA-256 of its text, of the
    local headers it includes (``#include "..."``, followed through ``files``), the compiler's
    version line and the flags."""
    digest = hashlib.sha256()
    for part in (compiler, "\0".join(flags)):
        digest.update(part.encode("utf-8") + b"\0")
    seen: set[str] = set()
    todo = [c_file]
    while todo:
        name = todo.pop()
        if name in seen or name not in files:
            continue
        seen.add(name)
        text = files[name]
        digest.update(name.encode("utf-8") + b"\0" + text.encode("utf-8") + b"\0")
        todo.extend(sorted(set(_INCLUDE.findall(text))))
    return digest.hexdigest()


def _max_bytes_from_env() -> int:
    text = os.environ.get(CACHE_MAX_ENV)
    if text is None:
        return DEFAULT_MAX_BYTES
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value > 0:
        raise ValueError(f"{CACHE_MAX_ENV}={text!r}; expected a size in MB > 0")
    return int(value * 2**20)


def default_cache(cache_dir: str | os.PathLike[str] | None = None) -> BuildCache:
    """The cache in ``cache_dir``, else in ``$PTCZD_COSIM_CACHE``, else in the platform's user
    cache folder (``platformdirs.user_cache_dir("ptczd-cosim")``)."""
    if cache_dir is None:
        cache_dir = os.environ.get(CACHE_ENV) or None
    if cache_dir is None:
        import platformdirs

        cache_dir = platformdirs.user_cache_dir("ptczd-cosim", appauthor=False)
    return BuildCache(Path(cache_dir), _max_bytes_from_env())


@contextmanager
def file_lock(path: Path) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``path`` (created with its folder if needed): other
    processes, and other open descriptions of the file in this one, wait."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


@dataclass(frozen=True)
class BuildCache:
    """A build cache folder (see the module docstring).

    Parameters
    ----------
    root : pathlib.Path
        The folder (created on first write).
    max_bytes : int
        Bound on the entries' total size in bytes; least recently used entries beyond it are
        deleted.
    """

    root: Path
    max_bytes: int = DEFAULT_MAX_BYTES

    def __post_init__(self) -> None:
        if not (isinstance(self.max_bytes, int) and self.max_bytes > 0):
            raise ValueError(f"max_bytes = {self.max_bytes!r}; expected an integer > 0")
        object.__setattr__(self, "root", Path(self.root))

    # -- entries -------------------------------------------------------------------------------

    def _entry(self, kind: str, key: str, suffix: str) -> Path:
        if not re.fullmatch(r"[0-9a-f]{16,64}", key):
            raise ValueError(f"cache key {key!r}; expected a hexadecimal digest")
        return self.root / kind / key[:2] / f"{key}{suffix}"

    def lock_path(self, key: str) -> Path:
        """The lock file of ``key``."""
        return self._entry("locks", key, ".lock")

    def lock(self, key: str):
        """Hold the lock of ``key`` (:func:`file_lock` on :meth:`lock_path`; a second holder
        in the same process waits too, so a caller takes it once)."""
        return file_lock(self.lock_path(key))

    def _hit(self, path: Path) -> bool:
        """True if the entry exists; refreshes its last use."""
        try:
            os.utime(path)
        except FileNotFoundError:
            return False
        return True

    def _put(self, src: Path, dest: Path) -> None:
        """Copy ``src`` to the entry ``dest`` under a temporary name, then rename it."""
        dest.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=dest.parent, prefix=f".{dest.name}.", suffix=".part")
        os.close(fd)
        try:
            shutil.copyfile(src, tmp)
            os.chmod(tmp, 0o644)
            os.replace(tmp, dest)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def object(self, key: str, dest: Path, compile_to: Callable[[Path], None]) -> bool:
        """Put the object ``key`` at ``dest``: from the cache, or by ``compile_to(dest)`` (then
        stored). Returns True for a cache hit. Two processes asking for the same key compile
        it once."""
        entry = self._entry("objects", key, ".o")
        with self.lock(key):
            if self._copy_out(entry, dest):
                return True
            compile_to(dest)
            self._store(dest, entry)
        self.evict()
        return False

    def _copy_out(self, entry: Path, dest: Path) -> bool:
        if not self._hit(entry):
            return False
        try:
            shutil.copyfile(entry, dest)
        except FileNotFoundError:  # evicted meanwhile: a miss
            return False
        return True

    def _store(self, src: Path, entry: Path) -> None:
        try:
            self._put(src, entry)
        except OSError as exc:
            # a full or read-only cache costs a rebuild next time, never this build
            if exc.errno not in (errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EDQUOT):
                raise

    def get_fmu(self, key: str, dest: Path) -> dict[str, object] | None:
        """Copy the FMU ``key`` to ``dest`` (written atomically) and return what the build
        recorded of it, or None when the cache does not hold it."""
        fmu = self._entry("fmus", key, ".fmu")
        meta = self._entry("fmus", key, ".json")
        try:
            record = json.loads(meta.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        if not isinstance(record, dict) or not self._hit(fmu):
            return None
        from .._io import atomic_write

        try:
            atomic_write(dest, lambda tmp: shutil.copyfile(fmu, tmp))
        except FileNotFoundError:
            return None
        os.utime(meta)
        return record

    def put_fmu(self, key: str, src: Path, record: Mapping[str, object]) -> None:
        """Store the FMU at ``src`` under ``key`` with ``record`` (JSON); the FMU first, so a
        reader that finds the record finds its FMU (a caller that builds it holds
        :meth:`lock` of ``key``, so that a concurrent build waits and takes this one)."""
        from .._io import atomic_write_text

        fmu = self._entry("fmus", key, ".fmu")
        meta = self._entry("fmus", key, ".json")
        self._store(src, fmu)
        try:
            atomic_write_text(meta, json.dumps(dict(record), indent=1, sort_keys=True))
        except OSError as exc:
            if exc.errno not in (errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EDQUOT):
                raise
        self.evict()

    # -- size bound ----------------------------------------------------------------------------

    def entries(self) -> list[tuple[float, int, Path]]:
        """(last use, size, path) of every object and FMU entry."""
        out = []
        for kind in ("objects", "fmus"):
            for path in (self.root / kind).glob("*/*"):
                if path.name.startswith("."):
                    continue
                try:
                    st = path.stat()
                except FileNotFoundError:
                    continue
                out.append((st.st_mtime, st.st_size, path))
        return out

    def size(self) -> int:
        """The entries' total size in bytes."""
        return sum(size for _, size, _ in self.entries())

    def evict(self) -> list[Path]:
        """Delete the least recently used entries while the total exceeds :attr:`max_bytes`
        (one process at a time; a process that finds another evicting leaves it to it).
        An FMU goes with its record. Returns what was deleted."""
        lock = self.root / ".evict.lock"
        lock.parent.mkdir(parents=True, exist_ok=True)
        removed: list[Path] = []
        with open(lock, "a+") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return removed
            try:
                entries = sorted(self.entries())
                total = sum(size for _, size, _ in entries)
                for _, size, path in entries:
                    if total <= self.max_bytes:
                        break
                    path.unlink(missing_ok=True)
                    removed.append(path)
                    total -= size
                    if path.suffix == ".fmu":
                        path.with_suffix(".json").unlink(missing_ok=True)
                    elif path.suffix == ".json":
                        path.with_suffix(".fmu").unlink(missing_ok=True)
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)
        return removed

    def clear(self) -> None:
        """Delete every entry."""
        for kind in ("objects", "fmus", "locks"):
            shutil.rmtree(self.root / kind, ignore_errors=True)
