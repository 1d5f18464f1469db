"""Atomic writes: a failure mid-write leaves the previous file intact and no temporary file."""

import json
import os
import time

import pytest

from dem_jax.io import atomic_path, files, write_json


def test_failed_write_keeps_the_old_file(tmp_path):
    target = tmp_path / "result.json"
    write_json(target, {"loss": 1.0})
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text('{"loss": 2')  # half written
            raise RuntimeError("killed mid-write")
    assert json.loads(target.read_text()) == {"loss": 1.0}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.json"]


def test_write_replaces_and_creates_folders(tmp_path):
    target = tmp_path / "a" / "b" / "r.json"
    write_json(target, {"x": 1})
    write_json(target, {"x": 2})
    assert json.loads(target.read_text()) == {"x": 2}
    assert [p.name for p in target.parent.iterdir()] == ["r.json"]


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_written_files_honour_the_umask(tmp_path, umask):
    old = os.umask(umask)
    try:
        write_json(tmp_path / "r.json", {"x": 1})
    finally:
        os.umask(old)
    assert os.stat(tmp_path / "r.json").st_mode & 0o777 == 0o666 & ~umask


def test_a_killed_writers_temporary_file_is_removed_by_the_next_write(tmp_path):
    stale = tmp_path / ".r.json.abc123.part"  # what a writer killed before its rename leaves
    stale.write_text('{"x": ')
    old = time.time() - 2 * files.STALE_PART_S
    os.utime(stale, (old, old))
    fresh = tmp_path / ".r.json.def456.part"  # a writer that may still be running
    fresh.write_text("")
    write_json(tmp_path / "r.json", {"x": 1})
    assert sorted(p.name for p in tmp_path.iterdir()) == [fresh.name, "r.json"]
