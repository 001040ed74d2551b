"""The run-directory writer: atomic replacement, run ids, interrupted/incomplete/failed runs,
the incremental mode."""

from __future__ import annotations

import json
import signal

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest
from PIL import Image

from brachium import Trajectory, atomic, runs
from brachium.errors import Interrupted, OutputDirectoryError, ParameterError
from brachium.runs import check_output_directory, holds_complete_result, run_directory


def _traj(n: int = 5) -> Trajectory:
    t = np.linspace(0, 1, n)
    return Trajectory(t, t[:, None] ** 2, np.zeros((n, 1)), np.ones((n, 1)), ("x",), ("u",),
                      ("y",), {"model": "toy"})


def _complete_run(out, name="a.json", **summary):
    with run_directory(out, command="toy", argv=["toy"]) as run:
        run.write_json(name, {"value": 1})
        run.save_trajectory(_traj())
        run.summary(complete=True, **summary)
    return run


def _siblings(tmp_path, out):
    return sorted(p.name for p in tmp_path.iterdir() if p.name != out.name)


def test_complete_run_every_file_carries_the_run_id(tmp_path):
    out = tmp_path / "out"
    with run_directory(out, command="toy", argv=["toy", "--x"]) as run:
        run.write_json("extra.json", {"a": np.float64(1.5), "nan": float("nan")})
        run.write_text("table.md", "| a |")
        run.save_trajectory(_traj())
        fig, ax = plt.subplots()
        ax.plot([0, 1])
        run.save_figure("line", fig)
        run.summary(complete=True, answer=42)
    assert run.exit_code == 0 and run.destination == out.absolute()
    summary = json.loads((out / "summary.json").read_text())
    rid = summary["run_id"]
    assert summary["complete"] and not summary["interrupted"] and summary["answer"] == 42
    assert summary["command"] == "toy" and summary["argv"] == ["toy", "--x"]
    assert summary["files"] == ["extra.json", "figures/line.png", "table.md",
                                "trajectory.json", "trajectory.npz"]
    extra = json.loads((out / "extra.json").read_text())
    assert extra == {"a": 1.5, "nan": None, "run_id": rid}
    assert (out / "table.md").read_text().rstrip().endswith(f"run_id: {rid}")
    assert Trajectory.load(out / "trajectory").metadata["run_id"] == rid
    with np.load(out / "trajectory.npz") as data:
        assert str(data["__run_id__"]) == rid
    assert rid in Image.open(out / "figures" / "line.png").text["Comment"]
    assert _siblings(tmp_path, out) == []  # no staging directory left


def test_rerun_replaces_everything_no_stale_file(tmp_path, monkeypatch):
    out = tmp_path / "out"
    first = _complete_run(out, "circle.png")
    second = _complete_run(out, "reach.png")
    assert not (out / "circle.png").exists() and (out / "reach.png").exists()
    assert json.loads((out / "summary.json").read_text())["run_id"] == second.run_id
    assert first.run_id != second.run_id
    # the same without renameat2(RENAME_EXCHANGE): two renames
    monkeypatch.setattr(atomic, "exchange", lambda a, b: False)
    third = _complete_run(out, "p2p.png")
    assert sorted(p.name for p in out.iterdir()) == [
        "manifest.json", "p2p.png", "summary.json", "trajectory.json", "trajectory.npz"]
    assert json.loads((out / "summary.json").read_text())["run_id"] == third.run_id
    assert _siblings(tmp_path, out) == []


def test_incomplete_run_never_replaces_a_complete_one(tmp_path, capsys):
    out = tmp_path / "out"
    good = _complete_run(out)
    with run_directory(out, command="toy") as run:
        run.save_trajectory(_traj())
        run.summary(complete=False, status="Maximum_Iterations_Exceeded")
    assert run.exit_code == 1
    assert run.destination == out.absolute().parent / f"out.incomplete-{run.run_id}"
    assert json.loads((out / "summary.json").read_text())["run_id"] == good.run_id
    kept = json.loads((run.destination / "summary.json").read_text())
    assert not kept["complete"] and kept["status"] == "Maximum_Iterations_Exceeded"
    assert not Trajectory.load(run.destination / "trajectory").complete
    assert "untouched" in capsys.readouterr().err


def test_incomplete_run_replaces_an_incomplete_one(tmp_path):
    out = tmp_path / "out"
    for _ in range(2):
        with run_directory(out, command="toy") as run:
            run.summary(complete=False)
    assert run.destination == out.absolute()
    assert _siblings(tmp_path, out) == []


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_run_is_kept_beside_and_marked(tmp_path, signum):
    out = tmp_path / "out"
    good = _complete_run(out)
    with run_directory(out, command="toy") as run:
        run.summary(step=1)
        run.save_trajectory(_traj())
        raise Interrupted(signum)
    assert run.exit_code == 128 + signum
    assert run.destination.name == f"out.interrupted-{run.run_id}"
    summary = json.loads((run.destination / "summary.json").read_text())
    assert summary["interrupted"] and not summary["complete"] and summary["step"] == 1
    assert summary["signal"] == signal.Signals(signum).name
    assert not Trajectory.load(run.destination / "trajectory").complete
    assert json.loads((out / "summary.json").read_text())["run_id"] == good.run_id
    assert Trajectory.load(out / "trajectory").complete


def test_keyboard_interrupt_without_handler_counts_as_sigint(tmp_path):
    with run_directory(tmp_path / "out", command="toy") as run:
        raise KeyboardInterrupt
    assert run.exit_code == 130 and run.destination.name.startswith("out.interrupted-")


def test_failure_keeps_what_was_written_and_propagates(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(ZeroDivisionError), run_directory(out, command="toy") as run:
        run.write_json("partial.json", {})
        _ = 1 / 0
    failed = tmp_path / f"out.failed-{run.run_id}"
    assert (failed / "partial.json").exists()
    assert "ZeroDivisionError" in json.loads((failed / "summary.json").read_text())[
        "error_exception"]
    assert not out.exists()


def test_failure_before_writing_leaves_nothing(tmp_path):
    with pytest.raises(ParameterError), run_directory(tmp_path / "out", command="toy"):
        raise ParameterError("bad input found late")
    assert list(tmp_path.iterdir()) == []


def test_update_mode_resumes_with_the_same_run_id(tmp_path):
    out = tmp_path / "sweep"
    with run_directory(out, command="sweep", mode="update") as run:
        assert not run.resumed
        assert json.loads((out / "summary.json").read_text())["in_progress"]
        run.write_json_atomic("points/0.json", {"k": 0})
        run.summary(done=1)
        raise Interrupted(signal.SIGTERM)
    assert run.exit_code == 143 and run.destination == out.absolute()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] and not summary["complete"] and summary["done"] == 1
    with run_directory(out, command="sweep", mode="update") as again:
        assert again.resumed and again.run_id == run.run_id
        assert again.exists("points/0.json") and not again.exists("points/1.json")
        again.write_json_atomic("points/1.json", {"k": 1})
        again.summary(done=2, complete=True)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and not summary["interrupted"] and summary["done"] == 2
    assert json.loads((out / "points" / "1.json").read_text())["run_id"] == run.run_id
    assert not list(out.rglob("*.tmp"))
    with pytest.raises(OutputDirectoryError, match="holds a 'sweep' run"):
        run_directory(out, command="train", mode="update")


def test_check_output_directory_creates_nothing(tmp_path):
    (tmp_path / "file").write_text("x")
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "data.csv").write_text("1")
    for path, match in ((tmp_path / "file", "not a directory"),
                        (tmp_path / "file" / "sub", "is a file"),
                        (tmp_path / "foreign", "not a brachium run"),
                        ("", "must be a directory path")):
        with pytest.raises(OutputDirectoryError, match=match):
            check_output_directory(path)
    assert check_output_directory(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "foreign"]
    (tmp_path / "empty").mkdir()
    check_output_directory(tmp_path / "empty")


def test_holds_complete_result_understands_older_summaries(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps({"success": True}))
    assert holds_complete_result(tmp_path)
    (tmp_path / "summary.json").write_text(json.dumps({"success": False}))
    assert not holds_complete_result(tmp_path)
    (tmp_path / "summary.json").write_text("{damaged")
    assert not holds_complete_result(tmp_path)


def test_reserved_and_unsafe_names_are_refused(tmp_path):
    with run_directory(tmp_path / "out", command="toy") as run:
        with pytest.raises(ParameterError, match="written by RunDirectory"):
            run.summary(run_id="mine")
        for name in ("../escape.json", "/abs.json", "summary.json"):
            with pytest.raises(ParameterError, match="relative"):
                run.file(name)
        run.summary(complete=True)
    with pytest.raises(RuntimeError, match="outside"):
        run.write_json("late.json", {})


def test_staging_of_a_killed_run_is_cleaned_by_the_next_run(tmp_path):
    import socket
    import subprocess
    import sys

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    out = tmp_path / "out"
    stale = tmp_path / ".out.tmp-20000101T000000-000000"
    stale.mkdir()
    (stale / "trajectory.npz").write_bytes(b"half")
    (stale / runs.OWNER).write_text(f"{socket.gethostname()} {dead.pid}\n")
    alive = tmp_path / ".out.tmp-20000101T000000-111111"  # a run still going on
    alive.mkdir()
    (alive / runs.OWNER).write_text(f"{socket.gethostname()} {__import__('os').getpid()}\n")
    _complete_run(out)
    assert not stale.exists() and alive.exists()


def test_parents_created_by_a_run_that_wrote_nothing_are_removed(tmp_path):
    with pytest.raises(ParameterError), run_directory(tmp_path / "a" / "b" / "out",
                                                      command="toy"):
        raise ParameterError("late")
    assert list(tmp_path.iterdir()) == []


def test_a_second_writer_is_refused_naming_the_holder(tmp_path):
    out = tmp_path / "out"
    for mode in ("replace", "update"):
        with run_directory(out, command="toy", mode=mode) as run:
            with pytest.raises(OutputDirectoryError, match=r"in use by toy \(pid \d+ on "):
                with run_directory(out, command="toy", mode=mode):
                    pass
            run.write_json("a.json", {"value": 1})
            run.summary(complete=True)
        assert not runs.locks.lock_path(out).exists()  # released at the end
    assert json.loads((out / "a.json").read_text())["value"] == 1


def test_the_lock_of_a_killed_process_is_taken_over(tmp_path):
    import subprocess
    import sys
    import time

    out = tmp_path / "out"
    script = ("import sys, time; from brachium.runs import run_directory\n"
              f"with run_directory({str(out)!r}, command='holder', mode='update'):\n"
              "    print('held', flush=True); time.sleep(60)\n")
    holder = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(OutputDirectoryError, match=f"pid {holder.pid}"):
            run_directory(out, command="holder", mode="update").__enter__()
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=30)
    time.sleep(0.05)
    assert runs.locks.lock_path(out).exists()  # left behind by SIGKILL
    with run_directory(out, command="holder", mode="update") as run:
        assert run.resumed
        run.summary(complete=True)
    assert holds_complete_result(out)


def test_the_manifest_names_a_damaged_or_missing_file(tmp_path):
    from brachium import manifest
    from brachium.errors import RunFileError

    out = tmp_path / "out"
    _complete_run(out)
    with run_directory(tmp_path / "traj", command="toy") as run:
        run.save_trajectory(_traj())
        run.summary(complete=True)
    data = json.loads((tmp_path / "traj" / "manifest.json").read_text())
    assert set(data["files"]) == {"trajectory.npz", "trajectory.json"}
    assert data["run_id"] == json.loads((tmp_path / "traj" / "summary.json").read_text())[
        "run_id"]
    assert manifest.verify(out) == []
    text = (out / "a.json").read_text()
    (out / "a.json").write_text(text.replace('"value": 1', '"value": 2'))  # same size
    with pytest.raises(RunFileError, match=r"a\.json: damaged .*SHA-256"):
        manifest.check(out)
    (out / "a.json").write_text(text + " ")
    assert f"damaged ({len(text) + 1} bytes" in manifest.verify(out)[0]
    (out / "a.json").unlink()
    with pytest.raises(RunFileError, match=r"a\.json: missing"):
        manifest.check(out, ["a.json"])
    (out / "manifest.json").write_text("{")
    with pytest.raises(RunFileError, match="damaged manifest"):
        manifest.check(out)


def test_reraise_gives_the_interrupt_back_after_finalising(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        with run_directory(out, command="toy", reraise=True) as run:
            run.write_json("a.json", {"value": 1})
            raise KeyboardInterrupt
    kept = next(tmp_path.glob("out.interrupted-*"))
    assert json.loads((kept / "summary.json").read_text())["interrupted"] is True
    assert not out.exists() and not runs.locks.lock_path(out).exists()
