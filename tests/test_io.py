"""Atomic writes: a failure mid-write leaves the previous file intact and no temporary file."""

import json

import pytest

from dem_jax.io import atomic_path, write_json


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
