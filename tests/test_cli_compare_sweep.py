"""``brachium compare`` and ``brachium sweep`` through the command line."""

from __future__ import annotations

import json

from brachium.cli import main


def test_compare_self_check_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "--task", "reach", "--instances", "2", "--nodes", "30",
                 "--no-progress", "--out", str(out)]) == 0
    assert "1.00× the optimal effort" in capsys.readouterr().out
    metrics = json.loads((out / "metrics.json").read_text())
    assert (out / "report.html").exists() and (out / "instances.csv").exists()
    assert json.dumps(metrics).count("instance") >= 2
    summary = json.loads((out / "summary.json").read_text())
    assert summary["command"] == "compare" and summary["complete"] is True
    assert summary["ocp_solved"] == 2 and "compare" in summary["argv"]


def test_compare_bad_options_are_exit_2(tmp_path, capsys):
    assert main(["compare", "--instances", "0", "--out", str(tmp_path / "c")]) == 2
    assert "--instances must be >= 1" in capsys.readouterr().err
    assert main(["compare", "--fixed", "target_deg", "--out", str(tmp_path / "c")]) == 2
    assert "--fixed must look like KEY=VALUE" in capsys.readouterr().err
    occupied = tmp_path / "occupied"
    occupied.mkdir()
    (occupied / "notes.txt").write_text("mine")
    assert main(["compare", "--out", str(occupied)]) == 2
    assert "not a brachium run directory" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()


def test_sweep_from_the_command_line_then_resumed(tmp_path, capsys):
    argv = ["sweep", "--task", "reach", "--exo-joint", "elbow", "--exo-gain", "0,1",
            "--exo-delay", "0", "--scheme", "trapezoidal", "--nodes", "20", "--executor",
            "local:1", "--no-progress", "--out", str(tmp_path / "sw")]
    assert main(argv) == 0
    assert "2 computed, 0 reused, 0 failed" in capsys.readouterr().out
    assert main(argv) == 0
    assert "0 computed, 2 reused" in capsys.readouterr().out
    rows = json.loads((tmp_path / "sw" / "results.json").read_text())
    assert len(rows["rows"] if isinstance(rows, dict) else rows) == 2
    summary = json.loads((tmp_path / "sw" / "summary.json").read_text())
    assert summary["command"] == "sweep" and summary["complete"] is True
    assert (summary["points"], summary["computed"], summary["reused"]) == (2, 0, 2)
    # another command's directory is refused as --out
    assert main(["compare", "--task", "reach", "--out", str(tmp_path / "sw")]) == 2
    assert "holds a 'sweep' run" in capsys.readouterr().err


def test_sweep_typed_options_are_exit_2(tmp_path, capsys):
    for argv, message in ((["--exo-delay", "0,x"], "--exo-delay must be a number"),
                          (["--nodes", "1"], "--nodes must be >= 2"),
                          (["--exo-gain", "elbow=-1"], "--exo-gain elbow must be >= 0"),
                          (["--param", "gravity"], "--param must look like KEY=VALUE")):
        assert main(["sweep", "--task", "reach", *argv, "--out", str(tmp_path / "s")]) == 2
        assert message in capsys.readouterr().err, argv
    assert not (tmp_path / "s").exists()


def test_sweep_bad_executor_is_exit_2(tmp_path, capsys):
    assert main(["sweep", "--task", "reach", "--executor", "ftp://x", "--out",
                 str(tmp_path / "s")]) == 2
    assert "--executor" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()
