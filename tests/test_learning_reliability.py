"""The guarantees of learning runs (docs/reliability.md): train through the one run writer with
an append-only history across SIGINT, SIGTERM and SIGKILL; everything read verified before use;
output directories replaced only as a whole; messages that tell the truth; the rl extra named
when it is missing."""

from __future__ import annotations

import csv
import json
import math
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from brachium.cli import main
from brachium.errors import OutputDirectoryError, ParameterError, RunFileError
from brachium.rl import load_policy, train
from brachium.rl.checkpoints import checkpoints
from brachium.rl.progress import attempt_log, read_attempt
from tests.test_cli_validation import default_sigint, subprocess_env
from tests.test_rl_train import Interrupt

ELBOW = "brachium/ElbowReach-v0"
#: a PPO run that logs every 64 steps (2 rows) and checkpoints and evaluates often
HP = {"n_steps": 32, "batch_size": 64, "n_epochs": 1, "n_eval_episodes": 2,
      "eval_freq": 128, "checkpoint_freq": 128}
HP_ARGS = [f"{k}={v}" for k, v in HP.items()]


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A finished PPO run (normalised observations, as ppo.yml says)."""
    out = tmp_path_factory.mktemp("trained") / "run"
    train(ELBOW, algo="ppo", out=out, timesteps=256, n_envs=2, seed=0, hp=HP, progress=False)
    return out


def _copy(run: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    return copy


def _one_line(err: str, *texts: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for text in texts:
        assert text in lines[0], lines[0]
    return lines[0]


# ------------------------------------------------------------------- history across signals


def _progress_rows(out: Path) -> list[dict[str, str]]:
    with (out / "progress.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def _start(out: Path, timesteps: int) -> subprocess.Popen:
    code = "import sys; from brachium.cli import main; sys.exit(main())"
    cmd = [sys.executable, "-c", code, "train", ELBOW, "--algo", "ppo", "--timesteps",
           str(timesteps), "--n-envs", "2", "--no-progress", "--hp", *HP_ARGS,
           "--out", str(out)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=subprocess_env(), preexec_fn=default_sigint)


def _signal_after_rows(out: Path, attempt: int, sig: int, rows: int = 3) -> tuple[int, str]:
    """Start a session, send ``sig`` once its log holds ``rows`` rows and a checkpoint
    exists; its exit status and stderr."""
    proc = _start(out, 100_000)
    log = attempt_log(out, attempt)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if log.exists() and len(read_attempt(log)) >= rows and checkpoints(out):
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


def test_history_keeps_every_attempt_once_across_sigint_sigkill_sigterm(tmp_path):
    out = tmp_path / "run"
    kept: dict[int, int] = {}  # attempt -> rows it logged
    for attempt, sig, status in ((1, signal.SIGINT, 130), (2, signal.SIGKILL, -9),
                                 (3, signal.SIGTERM, 143)):
        code, err = _signal_after_rows(out, attempt, sig)
        assert code == status, err
        assert "Traceback" not in err
        kept[attempt] = len(read_attempt(attempt_log(out, attempt)))
        if sig != signal.SIGKILL:
            assert "checkpoint at" in err and f"saved in {out / 'checkpoints'}" in err, err
            summary = json.loads((out / "summary.json").read_text())
            assert summary["interrupted"] and not summary["complete"]
            assert summary["signal"] == sig.name
            rows = _progress_rows(out)  # progress.csv is already the whole history
            assert [int(r["attempt"]) for r in rows].count(attempt) == kept[attempt]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["run_id"] and summary["command"] == "train"
    rows = _progress_rows(out)
    counts = {a: [int(r["attempt"]) for r in rows].count(a) for a in kept}
    # rows of the killed session (2) join the history when session 3 starts
    assert counts == kept, (counts, kept)
    for attempt in kept:  # each attempt's rows, in its order, exactly as it logged them
        steps = [float(r["time/total_timesteps"] or "nan") for r in rows
                 if int(r["attempt"]) == attempt]
        logged = read_attempt(attempt_log(out, attempt))
        assert np.array_equal(steps, [float(r.get("time/total_timesteps", "nan"))
                                      for r in logged], equal_nan=True)
    with np.load(out / "eval" / "evaluations.npz") as data:
        pairs = list(zip(data["attempt"].tolist(), data["timesteps"].tolist(), strict=True))
    assert len(pairs) == len(set(pairs)) and pairs == sorted(pairs)
    assert {a for a, _ in pairs} <= set(kept) and 1 in {a for a, _ in pairs}


def test_killed_session_rows_and_evaluations_survive_a_finished_resume(tmp_path):
    out = tmp_path / "run"
    code, _ = _signal_after_rows(out, 1, signal.SIGKILL, rows=4)
    assert code == -9
    first = read_attempt(attempt_log(out, 1))
    with np.load(out / "eval" / "evaluations.npz") as data:
        first_evals = data["timesteps"].tolist()
    # the same command line resumes (from the newest checkpoint); cut it too, then check
    code, err = _signal_after_rows(out, 2, signal.SIGINT, rows=2)
    assert code == 130, err
    rows = _progress_rows(out)
    assert [int(r["attempt"]) for r in rows].count(1) == len(first)
    with np.load(out / "eval" / "evaluations.npz") as data:
        assert data["timesteps"][data["attempt"] == 1].tolist() == first_evals
    config = json.loads((out / "config.json").read_text())
    assert config["status"]["attempt"] == 2 and config["status"]["resumed_from"] > 0


def _wait_for_the_handler(proc: subprocess.Popen) -> None:
    """Wait until brachium's handler is installed in ``proc`` (SIGTERM caught: Python itself
    catches only SIGINT), so that a signal is the command's, not the interpreter's start."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        status = Path(f"/proc/{proc.pid}/status").read_text()
        caught = int(next(line for line in status.splitlines()
                          if line.startswith("SigCgt:")).split()[1], 16)
        if caught & (1 << (signal.SIGTERM - 1)):
            return
        time.sleep(0.01)
    raise AssertionError("the handler was never installed")


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc")
def test_sigint_before_the_run_directory_exists_says_nothing_was_written(tmp_path):
    out = tmp_path / "run"
    proc = _start(out, 256)
    _wait_for_the_handler(proc)  # then torch and SB3 are imported: seconds before `out`
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    _one_line(err, "interrupted before any result was written")
    assert "checkpoint" not in err
    assert not out.exists()


# ------------------------------------------------------------------- resume and checkpoints


def test_resume_uses_the_newest_intact_checkpoint(tmp_path, capsys):
    out = tmp_path / "run"
    args = dict(algo="ppo", timesteps=768, n_envs=2, seed=0, hp=HP, progress=False)
    with pytest.raises(KeyboardInterrupt) as stopped:
        train(ELBOW, out=out, callback=Interrupt(600), **args)
    assert stopped.value.checkpoint > 0
    (newest, path), (older, _) = checkpoints(out)[:2]
    path.write_bytes(path.read_bytes()[:100])  # truncated
    train(ELBOW, out=out, **args)
    err = capsys.readouterr().err
    assert f"checkpoint {path.name} cannot be loaded" in err
    config = json.loads((out / "config.json").read_text())
    assert config["status"]["resumed_from"] == older < newest
    assert config["status"]["complete"] and "figure_error" not in config["status"]
    assert (out / "figures" / "learning_curve.png").exists()  # one line per attempt
    assert {int(r["attempt"]) for r in _progress_rows(out)} == {1, 2}
    assert json.loads((out / "summary.json").read_text())["complete"] is True
    assert (out / "manifest.json").exists()


def test_a_second_trainer_into_the_same_directory_is_refused_naming_the_holder(tmp_path):
    out = tmp_path / "run"
    proc = _start(out, 100_000)
    try:
        deadline = time.monotonic() + 240
        while not (out / "config.json").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        with pytest.raises(OutputDirectoryError, match=r"train \(pid \d+"):
            train(ELBOW, algo="ppo", out=out, timesteps=100_000, n_envs=2, hp=HP,
                  progress=False)
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=120)
    assert proc.returncode == 143


# ------------------------------------------------------------------- everything read verified


@pytest.mark.parametrize(("damage", "named", "text"), [
    ("delete-vecnormalize", "vecnormalize.pkl", "missing"),
    ("truncate-model", "model.zip", "damaged"),
    ("garbage-vecnormalize", "vecnormalize.pkl", "damaged"),
    ("corrupt-config", "config.json", "damaged"),
    ("no-manifest-delete-vecnormalize", "vecnormalize.pkl", "normalised observations"),
    ("no-manifest-truncate-model", "model.zip", "cannot be loaded"),
    ("no-manifest-garbage-vecnormalize", "vecnormalize.pkl", "cannot be loaded"),
    ("no-manifest-corrupt-config", "config.json", "damaged"),
])
def test_a_damaged_run_is_refused_naming_the_file(trained, tmp_path, capsys, damage, named,
                                                  text):
    run = _copy(trained, tmp_path)
    if damage.startswith("no-manifest"):
        (run / "manifest.json").unlink()
    path = run / named
    if "delete" in damage:
        path.unlink()
    elif "truncate" in damage:
        path.write_bytes(path.read_bytes()[:200])
    elif "garbage" in damage:
        path.write_bytes(b"\x80\x04garbage" * 10)
    else:
        path.write_text('{"env_id": "brachium/ElbowReach-v0", ')
    with pytest.raises(RunFileError, match=named):
        load_policy(run)
    out = tmp_path / "eval"
    assert main(["evaluate", str(run), "--episodes", "2", "--out", str(out)]) == 2
    _one_line(capsys.readouterr().err, named, text)
    assert not out.exists()


def test_compare_refuses_a_policy_without_its_normalisation(trained, tmp_path, capsys):
    run = _copy(trained, tmp_path)
    (run / "vecnormalize.pkl").unlink()
    out = tmp_path / "cmp"
    assert main(["compare", "--task", "reach", "--policy", str(run), "--instances", "1",
                 "--nodes", "10", "--no-progress", "--out", str(out)]) == 2
    _one_line(capsys.readouterr().err, "vecnormalize.pkl")
    assert not out.exists()


def test_a_damaged_sweep_json_is_named(tmp_path, capsys):
    out = tmp_path / "sw"
    out.mkdir()
    (out / "summary.json").write_text(json.dumps({"command": "sweep", "run_id": "x"}))
    (out / "sweep.json").write_text("{not json")
    assert main(["sweep", "--task", "reach", "--exo-joint", "elbow", "--exo-gain", "0",
                 "--exo-delay", "0", "--nodes", "10", "--no-progress",
                 "--out", str(out)]) == 2
    _one_line(capsys.readouterr().err, "sweep.json", "damaged")


def test_a_damaged_config_json_of_a_run_to_resume_is_named(tmp_path, capsys):
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        train(ELBOW, algo="ppo", out=out, timesteps=512, n_envs=2, hp=HP, progress=False,
              callback=Interrupt(200))
    (out / "config.json").write_text("[1, 2")
    capsys.readouterr()
    assert main(["train", ELBOW, "--algo", "ppo", "--timesteps", "512", "--n-envs", "2",
                 "--hp", *HP_ARGS, "--no-progress", "--out", str(out)]) == 2
    _one_line(capsys.readouterr().err, "config.json", "damaged")


# ------------------------------------------------------------------- output directories


def test_evaluate_rerun_with_fewer_episodes_leaves_no_stale_file(trained, tmp_path, capsys):
    out = tmp_path / "eval"
    assert main(["evaluate", str(trained), "--episodes", "3", "--out", str(out)]) == 0
    assert len(list((out / "trajectories").glob("*.npz"))) == 3
    assert main(["evaluate", str(trained), "--episodes", "1", "--out", str(out)]) == 0
    assert sorted(p.name for p in (out / "trajectories").iterdir()) == [
        "episode_0000.json", "episode_0000.npz"]
    assert json.loads((out / "metrics.json").read_text())["episodes"] == 1


@pytest.mark.parametrize("command", ["evaluate", "compare", "sweep"])
def test_a_training_run_or_a_foreign_directory_is_never_an_output(trained, tmp_path, capsys,
                                                                  command):
    argv = {"evaluate": ["evaluate", str(trained), "--episodes", "1"],
            "compare": ["compare", "--task", "reach", "--instances", "1", "--nodes", "10",
                        "--no-progress"],
            "sweep": ["sweep", "--task", "reach", "--exo-joint", "elbow", "--exo-gain", "0",
                      "--exo-delay", "0", "--nodes", "10", "--no-progress"]}[command]
    before = {p: p.stat().st_mtime_ns for p in trained.rglob("*")}
    assert main([*argv, "--out", str(trained)]) == 2
    _one_line(capsys.readouterr().err, "--out", "'train'")
    assert {p: p.stat().st_mtime_ns for p in trained.rglob("*")} == before
    foreign = tmp_path / "thesis"
    foreign.mkdir()
    (foreign / "chapter1.tex").write_text("precious")
    assert main([*argv, "--out", str(foreign)]) == 2
    _one_line(capsys.readouterr().err, "--out", "not a brachium run directory")
    assert [p.name for p in foreign.iterdir()] == ["chapter1.tex"]


def test_compare_of_other_settings_into_the_same_directory_is_refused(tmp_path, capsys):
    out = tmp_path / "cmp"
    base = ["compare", "--task", "reach", "--instances", "1", "--nodes", "10",
            "--no-progress", "--out", str(out)]
    assert main(base) == 0
    settings = json.loads((out / "compare.json").read_text())
    assert main([*base, "--seed", "1"]) == 2
    _one_line(capsys.readouterr().err, "other settings", "seed", f"--ocp {out}")
    assert json.loads((out / "compare.json").read_text()) == settings


def test_compare_scheme_and_sweep_executor_refusals_leave_no_state_file(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "--task", "reach", "--scheme", "foo", "--out", str(out)]) == 2
    _one_line(capsys.readouterr().err, "--scheme")
    assert not out.exists()
    pytest.importorskip("distributed")
    sweep = tmp_path / "sw"
    code = main(["sweep", "--task", "reach", "--exo-joint", "elbow", "--exo-gain", "0",
                 "--exo-delay", "0", "--nodes", "10", "--no-progress",
                 "--executor", "dask://127.0.0.1:1", "--out", str(sweep)])
    _one_line(capsys.readouterr().err, "--executor", "no Dask scheduler")
    assert code == 2
    assert not (sweep / "sweep.json").exists()


# ------------------------------------------------------------------- the Python API


@pytest.mark.parametrize(("call", "match"), [
    (lambda out: train(ELBOW, algo="ppo", out=out, hp=[1, 2]), "hp must be a mapping"),
    (lambda out: train(ELBOW, algo="ppo", out=out, seed=2**32), "seed must be"),
    (lambda out: train(ELBOW, algo="ppo", out=out, hp={"gamma": math.nan}),
     "gamma must be finite"),
    (lambda out: train(ELBOW, algo="ppo", out=out, target_deg=math.nan), "target_deg"),
    (lambda out: train(ELBOW, algo="ddqn", out=out, action_mode="increment",
                       demonstrations=[]), "ppo and sac"),
])
def test_api_train_refuses_before_writing(tmp_path, call, match):
    out = tmp_path / "run"
    with pytest.raises(ParameterError, match=match) as error:
        call(out)
    assert "\n" not in str(error.value)
    assert not out.exists()


def test_api_compare_and_evaluate_refuse_before_writing(trained, tmp_path):
    from brachium.compare import compare
    from brachium.rl import evaluate

    out = tmp_path / "out"
    with pytest.raises(ParameterError, match="--instances"):
        compare("reach", instances=math.nan, out=out)
    with pytest.raises(ParameterError, match="--seed"):
        compare("reach", seed=-1, out=out)
    with pytest.raises(ParameterError, match="seed"):
        evaluate(trained, seed=2**32, out=out)
    assert not out.exists()


# ------------------------------------------------------------------- without the rl extra

#: blocks the rl extra's packages in a child (as if installed without it): a meta path finder
#: that raises ModuleNotFoundError for them, so the child imports exactly what a
#: ``pip install brachium`` environment has
BLOCK_RL = """
import importlib.abc, sys
class NoRL(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.partition('.')[0] in ('torch', 'stable_baselines3', 'gymnasium'):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None
sys.meta_path.insert(0, NoRL())
"""


@pytest.mark.parametrize("argv", [
    ["train", ELBOW, "--algo", "ppo", "--out", "{out}"],
    ["evaluate", "{run}", "--out", "{out}"],
], ids=["train", "evaluate"])
def test_without_the_rl_extra_the_commands_name_it(trained, tmp_path, argv):
    out = tmp_path / "x"
    code = BLOCK_RL + "from brachium.cli import main; sys.exit(main())"
    cmd = [sys.executable, "-c", code, *(a.format(out=out, run=trained) for a in argv)]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=120,
                            env=subprocess_env())
    assert result.returncode == 2, result.stderr
    _one_line(result.stderr, "pip install 'brachium[rl]'")
    assert not out.exists()


@pytest.mark.parametrize("statement", [
    "from brachium.rl import ElbowReachEnv",
    "from brachium.rl import train",
    "import brachium.rl; brachium.rl.make_vec_env('brachium/ElbowReach-v0', 2)",
])
def test_without_the_rl_extra_the_python_api_names_it(statement):
    code = BLOCK_RL + f"""
from brachium.errors import MissingExtraError
try:
    {statement}
except MissingExtraError as exc:
    print(exc)
    sys.exit(3)
"""
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=120, env=subprocess_env())
    assert result.returncode == 3, result.stderr
    assert "pip install 'brachium[rl]'" in result.stdout
