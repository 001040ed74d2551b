"""``--geometry seed|calibrated`` on every command that builds the arm or the elbow."""

from __future__ import annotations

import json

import pytest

from brachium.cli import main, optimise_main


def test_stiffness_with_calibrated_geometry_holds_every_posture_against_gravity(tmp_path):
    out = tmp_path / "k"
    assert main(["stiffness", "--model", "arm", "--geometry", "calibrated", "--gravity",
                 "9.81", "--forces", "0.5", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["failed"] == {}
    assert set(summary["postures"]) == {"extended", "eating", "literature", "initial"}
    eating = summary["postures"]["eating"]["hold"]
    assert eating["residual"] < 1e-9  # the seed geometry cannot hold Eating with gravity on


def test_circle_with_calibrated_geometry_and_de_groote_curves(tmp_path):
    out = tmp_path / "c"
    assert optimise_main(["circle", "--geometry", "calibrated", "--curves", "degroote2016",
                          "--nodes", "60", "--quiet", "--no-figures", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["rms_tracking_error_m"] < 1e-3  # seed geometry: 9.9 mm
    assert summary["model_options"]["geometry"] == "calibrated"


@pytest.mark.parametrize("argv", [
    ["simulate", "--model", "hopper", "--geometry", "calibrated", "--duration", "1"],
    ["simulate", "--model", "elbow", "--geometry", "calib", "--duration", "1"],
])
def test_bad_geometry_refused(tmp_path, capsys, argv):
    assert main([*argv, "--out", str(tmp_path / "g")]) == 2
    err = capsys.readouterr().err
    assert "--geometry" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "g").exists()
