"""Atomic writes: a write that fails leaves the old file and no temp file behind."""
import json

import pytest

from gsl_mujoco import atomic


def test_a_failed_json_write_keeps_the_old_content_and_leaves_nothing(tmp_path, monkeypatch):
    path = tmp_path / "sub" / "result.json"
    atomic.atomic_write_json(path, {"b": 1, "a": [1, 2]})
    assert json.loads(path.read_text()) == {"a": [1, 2], "b": 1}
    assert path.read_text().index('"a"') < path.read_text().index('"b"')      # sorted keys

    def dump_half(data, f, **kw):
        f.write('{"a": ')
        raise OSError("disk full")

    monkeypatch.setattr(atomic.json, "dump", dump_half)
    with pytest.raises(OSError, match="disk full"):
        atomic.atomic_write_json(path, {"c": 3})
    assert json.loads(path.read_text()) == {"a": [1, 2], "b": 1}
    assert [p.name for p in path.parent.iterdir()] == ["result.json"]
