"""Many seeds: ``brachium train --seeds`` (one ordinary run per seed, resumable, on the sweep
executors) and ``brachium evaluate`` of several runs on the same instances, with statistics
across the runs and the effort ratio to stored optima."""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch as th
from test_cli_validation import default_sigint, subprocess_env

from brachium.cli.compare import add_compare_arguments
from brachium.cli.compare import run as run_compare
from brachium.cli.evaluate import add_evaluate_arguments, run_evaluate
from brachium.cli.train import add_train_arguments, run_train
from brachium.rl.evaluation import evaluate_runs, run_directories
from brachium.rl.training import latest_checkpoint
from brachium.statistics import iqm
from brachium.trajectory import Trajectory

th.set_num_threads(1)
ELBOW = "brachium/ElbowReach-v0"
TINY = ["--timesteps", "256", "--n-envs", "2", "--no-progress", "--hp", "n_steps=64",
        "batch_size=64", "n_epochs=1", "n_eval_episodes=2", "eval_freq=256",
        "policy_kwargs={net_arch: [16]}", "--option", "reward=ocp", "action_map=sigmoid",
        "duration=0.3"]


def _parse(add, argv):
    parser = argparse.ArgumentParser()
    add(parser)
    return parser.parse_args(argv)


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    out = tmp_path_factory.mktemp("seeds") / "ppo"
    args = _parse(add_train_arguments, [ELBOW, "--algo", "ppo", "--seeds", "0-1",
                                        "--executor", "local:2", *TINY, "--out", str(out)])
    assert run_train(args) == 0
    return out


@pytest.fixture(scope="module")
def three_seeds(seeds):
    """``seeds`` with a third seed added by a rerun (what the first test checks; here so that a
    test needing three runs does not depend on the order tests run in, e.g. under xdist)."""
    args = _parse(add_train_arguments, [ELBOW, "--algo", "ppo", "--seeds", "0-2", *TINY,
                                        "--out", str(seeds)])
    assert run_train(args) == 0
    return seeds


def test_one_run_per_seed_through_the_executor_then_resumed(seeds, capsys):
    configs = [json.loads((seeds / f"seed-{k}" / "config.json").read_text()) for k in (0, 1)]
    assert [c["seed"] for c in configs] == [0, 1]
    assert all(c["status"]["complete"] for c in configs)
    from brachium.rl.agents import hyperparameters

    gamma = hyperparameters(ELBOW, "ppo")["gamma"]
    assert configs[0]["env_options"]["discount"] == gamma  # the agent's γ for the shaping
    summary = json.loads((seeds / "summary.json").read_text())
    assert summary["command"] == "train-seeds" and summary["state"] == {"0": "complete",
                                                                        "1": "complete"}
    before = {k: (seeds / f"seed-{k}" / "model.zip").stat().st_mtime_ns for k in (0, 1)}
    # a rerun with one more seed trains only that one, in this process
    args = _parse(add_train_arguments, [ELBOW, "--algo", "ppo", "--seeds", "0-2", *TINY,
                                        "--out", str(seeds)])
    assert run_train(args) == 0
    after = {k: (seeds / f"seed-{k}" / "model.zip").stat().st_mtime_ns for k in (0, 1)}
    assert after == before
    assert json.loads((seeds / "seed-2" / "config.json").read_text())["seed"] == 2
    assert [p.name for p in run_directories([seeds])] == ["seed-0", "seed-1", "seed-2"]
    assert (seeds / "figures" / "learning_curve.png").stat().st_size > 10_000  # across seeds


def test_learning_curves_across_seeds_median_and_quartiles():
    # seed i: y = a_i t on its own logging grid (one step logged twice, by a resumed
    # attempt: the later value counts); on the common range the median and quartiles of a_i t
    from brachium.rl.learning_curve import _last_per_step, across_seeds

    slopes = [1.0, 2.0, 4.0, 8.0]
    curves = {}
    for i, a in enumerate(slopes):
        t = np.linspace(100 * i, 1000 + 100 * i, 7 + i)
        curves[str(i)] = (t, a * t)
    steps = np.array([0.0, 500.0, 500.0, 1000.0, np.nan])
    values = np.array([0.0, 99.0, 5.0, 10.0, 3.0])
    assert [v.tolist() for v in _last_per_step(steps, values)] == [[0, 500, 1000], [0, 5, 10]]
    band = across_seeds(curves, points=11)
    grid = band["timesteps"]
    assert grid[0] == 300 and grid[-1] == 1000  # where every seed has logged
    assert np.allclose(band["median"], np.median(slopes) * grid, rtol=1e-12)
    assert np.allclose(band["q25"], np.percentile(slopes, 25) * grid, rtol=1e-12)
    assert np.allclose(band["q75"], np.percentile(slopes, 75) * grid, rtol=1e-12)
    assert across_seeds({"0": (np.array([0.0, 1.0]), np.zeros(2)),
                         "1": (np.array([2.0, 3.0]), np.zeros(2))}) == {}


def test_bad_seed_lists_are_refused_before_any_work(tmp_path, capsys):
    for text, message in (("3-1", "from low to high"), ("0,0", "must not repeat"),
                          ("a", "integers or ranges")):
        with pytest.raises(SystemExit):
            _parse(add_train_arguments, [ELBOW, "--algo", "ppo", "--seeds", text, "--out",
                                         str(tmp_path / "x")])
        assert message in capsys.readouterr().err
    args = _parse(add_train_arguments, [ELBOW, "--algo", "ppo", "--seeds", "0-1",
                                        "--executor", "local:0", "--out", str(tmp_path / "x")])
    assert run_train(args) == 2
    assert "--executor local:N needs N >= 1" in capsys.readouterr().err
    args = _parse(add_train_arguments, [ELBOW, "--algo", "ppo", "--executor", "local:2",
                                        "--out", str(tmp_path / "x")])
    assert run_train(args) == 2
    assert not (tmp_path / "x").exists()


def test_evaluate_runs_on_the_same_instances_with_statistics_across_runs(three_seeds,
                                                                        tmp_path):
    seeds = three_seeds
    out = tmp_path / "eval"
    args = _parse(add_evaluate_arguments, [str(seeds), "--episodes", "3", "--seed", "5",
                                           "--out", str(out)])
    assert run_evaluate(args) == 0
    result = json.loads((out / "metrics.json").read_text())
    labels = [row["label"] for row in result["runs"]]
    assert labels == ["seed-0", "seed-1", "seed-2"]
    per_run = [json.loads((out / "runs" / k / "metrics.json").read_text()) for k in labels]
    assert all(r["instances"] == per_run[0]["instances"] for r in per_run)
    assert len(list((out / "runs" / "seed-1" / "trajectories").glob("*.npz"))) == 3
    held = [np.mean([e["success"] for e in r["episodes_detail"]]) for r in per_run]
    assert [row["success_rate"] for row in result["runs"]] == pytest.approx(held)
    effort = [np.median([e["effort"] for e in r["episodes_detail"]]) for r in per_run]
    across = result["across_runs"]
    assert across["effort"]["mean"] == pytest.approx(np.mean(effort))
    assert across["effort"]["iqm"] == pytest.approx(iqm(effort))
    assert across["effort"]["iqm_ci_low"] <= across["effort"]["iqm"] \
        <= across["effort"]["iqm_ci_high"]
    with pytest.raises(Exception, match="reference_effort has 1 values for 3 episodes"):
        evaluate_runs([seeds], episodes=3, out=tmp_path / "e2", reference_effort=[1.0])


def test_effort_ratio_to_the_optima_of_a_compare_directory(seeds, tmp_path):
    ocp_dir = tmp_path / "cmp"
    args = _parse(add_compare_arguments, ["--task", "reach", "--policy",
                                          str(seeds / "seed-0"), "--instances", "2", "--seed",
                                          "7", "--nodes", "30", "--no-progress", "--out",
                                          str(ocp_dir)])
    assert run_compare(args) == 0
    out = tmp_path / "eval"
    args = _parse(add_evaluate_arguments, [str(seeds / "seed-0"), str(seeds / "seed-1"),
                                           "--episodes", "2", "--seed", "7", "--ocp",
                                           str(ocp_dir), "--out", str(out)])
    assert run_evaluate(args) == 0
    detail = json.loads((out / "runs" / "seed-1" / "metrics.json").read_text())
    for i, episode in enumerate(detail["episodes_detail"]):
        folder = ocp_dir / "ocp" / f"instance_{i:03d}"
        info = json.loads((folder / "instance.json").read_text())
        assert info["options"] == pytest.approx(detail["instances"][i])
        traj = Trajectory.load(folder / "trajectory")
        u = traj.u[:, [traj.control_names.index(n) for n in ("u_BIC", "u_TRC")]]
        ocp_effort = float(np.trapezoid(np.sum(u**2, axis=1), traj.t))
        assert episode["effort_ratio"] == pytest.approx(episode["effort"] / ocp_effort,
                                                        rel=1e-9)
    result = json.loads((out / "metrics.json").read_text())
    assert result["across_runs"]["effort_ratio"]["n"] == 2


@pytest.mark.parametrize(("to", "signum"), [("parent", signal.SIGTERM),
                                             ("group", signal.SIGINT)])
def test_an_interrupted_run_of_seeds_finalises_every_seed(tmp_path, to, signum):
    """SIGTERM to the command only (``timeout``, a batch system) or Ctrl-C to its whole
    process group (a terminal): each seed's worker is interrupted as a single run would be,
    so every seed ends marked interrupted with its checkpoint, and the command says so."""
    out = tmp_path / "ppo"
    argv = [sys.executable, "-c", "import sys; from brachium.cli import main; sys.exit(main())",
            "train", ELBOW, "--algo", "ppo", "--seeds", "0-1", "--executor", "local:2", *TINY,
            "--timesteps", "10000000", "--hp", "checkpoint_freq=128", "--out", str(out)]
    process = subprocess.Popen(argv, env=subprocess_env(), stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint,
                               start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        while not all(latest_checkpoint(out / f"seed-{k}") for k in (0, 1)):
            assert process.poll() is None, process.communicate()[1]
            assert time.monotonic() < deadline, "no checkpoint of both seeds in 240 s"
            time.sleep(0.5)
        if to == "parent":
            process.send_signal(signum)
        else:
            os.killpg(process.pid, signum)
        _, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    assert process.returncode == 128 + signum, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] and not summary["in_progress"]
    for k in (0, 1):
        run = json.loads((out / f"seed-{k}" / "summary.json").read_text())
        assert run["interrupted"] and not run["complete"] and not run["in_progress"], run
        status = json.loads((out / f"seed-{k}" / "config.json").read_text())["status"]
        assert status["interrupted"] and not status["complete"]
        steps, _ = latest_checkpoint(out / f"seed-{k}")
        assert steps >= 128
        assert summary["state"][str(k)] == f"interrupted (checkpoint at {steps} timesteps)"
