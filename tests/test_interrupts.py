"""SIGINT and SIGTERM at several points of a run over an existing complete result: the result
stays intact and loadable, the interrupted run is kept beside it and marked, the exit status is
128 + signum, and no traceback is printed. Each test runs the command in a subprocess."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_cli_validation import default_sigint, subprocess_env

from brachium import Trajectory
from brachium.cli import main

COMMANDS = {
    # a run long enough to be caught computing and writing, and a quick complete one before it
    "simulate": (["simulate", "--model", "arm", "--case", "fig4", "--duration", "40"],
                 ["simulate", "--model", "arm", "--case", "fig6", "--duration", "0.05"]),
    "optimise": (["optimise", "circle", "--nodes", "200", "--quiet"],
                 ["optimise", "reach", "--nodes", "10", "--quiet", "--no-figures"]),
    "stiffness": (["stiffness"],
                  ["stiffness", "--posture", "literature", "--forces", "0.5", "--no-figures"]),
}


@pytest.fixture(scope="module")
def previous(tmp_path_factory):
    """A complete result of each command (made once, copied into each test)."""
    root = tmp_path_factory.mktemp("previous")
    for name, (_, quick) in COMMANDS.items():
        assert main([*quick, "--out", str(root / name)]) == 0
    return root


def _staging(out: Path) -> list[Path]:
    return list(out.parent.glob(f".{out.name}.tmp-*"))


def _wait(process: subprocess.Popen, out: Path, point: str, timeout: float = 60.0) -> None:
    """Return when the run reaches ``point``: ``importing`` (handler installed, modules still
    loading), ``computing``
    (its run directory exists), ``writing`` (the trajectory or table is written)."""
    end = time.monotonic() + timeout
    if point == "importing":  # brachium's handler is installed (it catches SIGTERM), the
        status = Path(f"/proc/{process.pid}/status")  # heavy modules are not loaded yet
        if not status.exists():
            time.sleep(0.5)
            return
        while time.monotonic() < end:
            caught = next(int(line.split()[1], 16) for line in status.read_text().splitlines()
                          if line.startswith("SigCgt:"))
            if caught >> (signal.SIGTERM - 1) & 1:
                return
            time.sleep(0.005)
        pytest.fail("the handler was never installed")
    while time.monotonic() < end:
        if process.poll() is not None:
            pytest.fail(f"the run ended before reaching {point!r}: {process.stderr.read()}")
        for stage in _staging(out):
            names = {p.name for p in stage.iterdir()}
            if point == "computing" or names & {"trajectory.npz", "table.md"}:
                return
        time.sleep(0.01)
    pytest.fail(f"the run did not reach {point!r} in {timeout} s")


@pytest.mark.parametrize(("command", "signum", "point"), [
    ("simulate", signal.SIGINT, "importing"),
    ("simulate", signal.SIGINT, "computing"),
    ("simulate", signal.SIGTERM, "computing"),
    ("simulate", signal.SIGINT, "writing"),
    ("simulate", signal.SIGTERM, "writing"),
    ("optimise", signal.SIGINT, "computing"),
    ("optimise", signal.SIGTERM, "computing"),
    ("optimise", signal.SIGINT, "writing"),
    ("stiffness", signal.SIGTERM, "computing"),
    ("stiffness", signal.SIGINT, "importing"),
])
def test_interrupt_keeps_the_previous_result(command, signum, point, previous, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(previous / command, out)
    before = {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    argv = [*COMMANDS[command][0], "--out", str(out)]
    process = subprocess.Popen(
        [sys.executable, "-c", "import sys; from brachium.cli import main; sys.exit(main())",
         *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=subprocess_env(), preexec_fn=default_sigint)
    try:
        _wait(process, out, point)
        process.send_signal(signum)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 128 + signum, err
    assert "Traceback" not in err
    # the previous complete result is untouched and loadable
    assert {p.name: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    if (out / "trajectory.json").exists():
        assert Trajectory.load(out / "trajectory").complete
    assert _staging(out) == []
    kept = list(tmp_path.glob("out.interrupted-*"))
    if point == "importing" and not kept:  # (a slow machine may let it reach its run directory)
        assert "interrupted before any result was written" in err
        return
    assert len(kept) == 1, err
    summary = json.loads((kept[0] / "summary.json").read_text())
    assert summary["interrupted"] and not summary["complete"]
    assert summary["signal"] == signal.Signals(signum).name
    assert kept[0].name == f"out.interrupted-{summary['run_id']}"
    if command == "simulate" and point != "importing":  # its one CasADi call is let finish
        assert (kept[0] / "trajectory.json").exists()
    if (kept[0] / "trajectory.json").exists():  # what was computed, marked incomplete
        traj = Trajectory.load(kept[0] / "trajectory")
        assert not traj.complete and traj.metadata["run_id"] == summary["run_id"]


ONCE = '''
import os, signal, sys, time
from brachium import interrupts
from brachium.errors import Interrupted

raised = []
with interrupts.handling_interrupts(once=sys.argv[1] == "once"):
    try:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)
    except Interrupted as first:
        raised.append(first.signum)
        try:
            os.kill(os.getpid(), signal.SIGINT)  # a second signal while finalising
            time.sleep(0.2)
        except Interrupted as second:
            raised.append(second.signum)
    print(raised, interrupts.received(), len(interrupts._state.received))
print(interrupts._state.once)
'''


@pytest.mark.parametrize("mode", ["once", "every"])
def test_once_lets_only_the_first_signal_raise(mode):
    """A pool worker's jobs run with ``once``: the first signal raises, a second one (the
    terminal's Ctrl-C beside the parent's SIGTERM) is recorded without cutting the
    finalising; without ``once`` every signal raises."""
    result = subprocess.run([sys.executable, "-c", ONCE, mode], capture_output=True,
                            text=True, timeout=60, env=subprocess_env(),
                            preexec_fn=default_sigint)
    assert result.returncode == 0, result.stderr
    raised = "[15]" if mode == "once" else "[15, 2]"
    assert result.stdout.split("\n")[:2] == [f"{raised} 15 2", "False"]
