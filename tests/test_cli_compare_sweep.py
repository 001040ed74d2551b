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


def test_sweep_bad_executor_is_exit_2(tmp_path, capsys):
    assert main(["sweep", "--task", "reach", "--executor", "ftp://x", "--out",
                 str(tmp_path / "s")]) == 2
    assert "--executor" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()
