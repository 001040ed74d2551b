"""Trajectory.save is atomic and keeps dotted stems; Trajectory.load refuses what it cannot
trust, naming the file."""

from __future__ import annotations

import json

import numpy as np
import pytest

from brachium import Trajectory
from brachium.errors import BrachiumError, TrajectoryFileError


def _traj(n: int = 6, scale: float = 1.0) -> Trajectory:
    t = np.linspace(0.0, 0.5, n)
    return Trajectory(t, np.column_stack([t, scale * t**2]), np.full((n, 1), 0.3),
                      np.sin(t)[:, None], ("a", "b"), ("u",), ("y",),
                      {"model": "toy", "value": np.float32(2.5), "bad": float("nan")})


def test_dotted_stems_are_kept(tmp_path):
    _traj(scale=2.0).save(tmp_path / "run.v2")
    _traj(scale=3.0).save(tmp_path / "run.v3")
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "run.v2.json", "run.v2.npz", "run.v3.json", "run.v3.npz"]
    assert Trajectory.load(tmp_path / "run.v2")["b"][-1] == pytest.approx(2.0 * 0.25)
    assert Trajectory.load(tmp_path / "run.v3.npz")["b"][-1] == pytest.approx(3.0 * 0.25)
    npz, js = _traj().save(tmp_path / "plain.npz")  # an explicit suffix is replaced
    assert (npz.name, js.name) == ("plain.npz", "plain.json")


def test_round_trip_and_json_metadata(tmp_path):
    traj = _traj()
    traj.save(tmp_path / "t")
    back = Trajectory.load(tmp_path / "t")
    assert np.array_equal(back.x, traj.x) and back.names == traj.names
    assert back.metadata == {"model": "toy", "value": 2.5, "bad": None}


def test_save_is_atomic_on_failure(tmp_path, monkeypatch):
    _traj(scale=1.0).save(tmp_path / "t")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    def broken(file, **arrays):
        file.write(b"PK\x03\x04 half a zip")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", broken)
    with pytest.raises(OSError, match="disk full"):
        _traj(scale=9.0).save(tmp_path / "t")
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before  # no .tmp left
    assert Trajectory.load(tmp_path / "t")["b"][-1] == pytest.approx(0.25)


def _saved(tmp_path):
    _traj().save(tmp_path / "t")
    return tmp_path / "t.npz", tmp_path / "t.json"


def _edit_json(js, **changes):
    meta = json.loads(js.read_text())
    meta.update(changes)
    js.write_text(json.dumps(meta))


@pytest.mark.parametrize(("damage", "match"), [
    (lambda npz, js: _edit_json(js, format_version=2), "unknown format_version 2"),
    (lambda npz, js: _edit_json(js, format_version=None), "unknown format_version None"),
    (lambda npz, js: _edit_json(js, n_samples=7), "says 7 samples"),
    (lambda npz, js: _edit_json(js, states=["a", "b", "c"]), r"lacks the arrays \['c'\]"),
    (lambda npz, js: _edit_json(js, outputs="y"), "'outputs' missing"),
    (lambda npz, js: js.write_text('{"format_version": 1, "sta'), "not valid JSON"),
    (lambda npz, js: js.write_bytes(b"\xff\xfe\x00"), "not valid JSON"),
    (lambda npz, js: js.write_text("[1, 2]"), "not a Trajectory description"),
    (lambda npz, js: js.unlink(), "no such file"),
    (lambda npz, js: npz.unlink(), "cannot read"),
    (lambda npz, js: npz.write_bytes(npz.read_bytes()[:40]), "SHA-256 differs"),
])
def test_damaged_files_raise_naming_the_file(tmp_path, damage, match):
    npz, js = _saved(tmp_path)
    damage(npz, js)
    with pytest.raises(TrajectoryFileError, match=match) as err:
        Trajectory.load(tmp_path / "t")
    assert isinstance(err.value, BrachiumError)
    assert str(tmp_path / "t") in str(err.value)


def test_truncated_npz_without_checksum(tmp_path):
    npz, js = _saved(tmp_path)
    meta = json.loads(js.read_text())
    del meta["npz_sha256"]  # written by an older brachium
    js.write_text(json.dumps(meta))
    npz.write_bytes(npz.read_bytes()[:60])
    with pytest.raises(TrajectoryFileError, match=r"t\.npz: not a readable \.npz"):
        Trajectory.load(npz)


def test_pair_mixed_from_two_saves_is_detected(tmp_path):
    _traj(scale=1.0).save(tmp_path / "one")
    _traj(scale=2.0).save(tmp_path / "two")
    (tmp_path / "two.npz").replace(tmp_path / "one.npz")
    with pytest.raises(TrajectoryFileError, match="different saves"):
        Trajectory.load(tmp_path / "one")
