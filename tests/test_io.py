"""Atomic file output (``ptczd_cosim._io``): a failed write leaves the old file and no debris."""

import os
import stat

import pytest

from ptczd_cosim._io import atomic_write, atomic_write_text


def _broken(p):
    p.write_text("{half")
    raise RuntimeError("interrupted")


def test_failed_write_leaves_nothing(tmp_path):
    target = tmp_path / "x.json"
    with pytest.raises(RuntimeError):
        atomic_write(target, _broken)
    assert list(tmp_path.iterdir()) == []


def test_failed_write_keeps_the_previous_file(tmp_path):
    target = tmp_path / "x.json"
    atomic_write_text(target, '{"complete": true}\n')
    with pytest.raises(RuntimeError):
        atomic_write(target, _broken)
    assert target.read_text() == '{"complete": true}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["x.json"]


def test_written_file_is_readable_by_everyone(tmp_path):
    old = os.umask(0o077)  # a restrictive umask must not make results private
    try:
        path = atomic_write_text(tmp_path / "r.csv", "a\n1\n")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
