"""Noorani et al. 2025's task as the packaged command gives it: ``brachium train
brachium/ElbowReach-v0 --algo ddqn --option reward=noorani2025 target_deg=110`` (episodes of up
to 1000 steps, the paper's reward, a fixed 110° target, ``increment`` actions), and a training
smoke that logs the criterion's columns (the learning result is a benchmark: docs/rl.md)."""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import pytest
import torch as th

import brachium.rl  # noqa: F401 - registers the environments
from brachium.cli.train import add_train_arguments, train_options
from brachium.errors import ParameterError
from brachium.rl import environment_options, make_vec_env, train
from brachium.rl.agents import DoubleDQN, hyperparameters
from brachium.rl.progress import read_progress
from brachium.rl.training import plan

th.set_num_threads(1)
ELBOW = "brachium/ElbowReach-v0"
COMMAND = [ELBOW, "--algo", "ddqn", "--option", "reward=noorani2025", "target_deg=110"]


def _packaged_run(tmp_path, *extra: str) -> dict:
    parser = argparse.ArgumentParser()
    add_train_arguments(parser)
    kwargs = train_options(parser.parse_args([*COMMAND, *extra, "--out", str(tmp_path)]))
    kwargs.pop("out"), kwargs.pop("progress")
    return plan(ELBOW, **kwargs)


def test_the_packaged_command_is_the_papers_task(tmp_path):
    run = _packaged_run(tmp_path)
    assert run["env_options"]["action_mode"] == "increment"
    venv = make_vec_env(ELBOW, 2, seed=0, **run["env_options"])
    assert venv.batch.n_steps == 1000  # "the episode's time steps exceed 1000"
    assert venv.config.control_dt == 0.01 and venv.batch.task.duration == pytest.approx(10.0)
    assert venv.config.reward == "noorani2025"
    assert dict(venv.config.fixed) == {"target_deg": 110.0}
    assert venv.action_space.n == 5  # nothing, biceps ±0.5 %, triceps ±0.5 %
    # the length follows the control interval; an explicit duration and the other rewards
    # keep theirs (1 s: 100 steps)
    assert environment_options(ELBOW, {"reward": "noorani2025", "control_dt": 0.02}
                               )[1]["duration"] == pytest.approx(20.0)
    assert environment_options(ELBOW, {"reward": "noorani2025", "duration": 2.0}
                               )[1]["duration"] == 2.0
    for reward in ("task", "ocp", "ko2018"):
        assert environment_options(ELBOW, {"reward": reward})[1]["duration"] == 1.0
    assert gym.make(ELBOW, action_mode="increment").unwrapped.batch.n_steps == 100


def _hold(target_deg: float, initial_deg: float) -> tuple[int, bool, bool, dict, float]:
    """Action 0 (nothing) from rest at ``initial_deg`` until the episode ends: its steps,
    terminated, truncated, last info and last reward."""
    env = gym.make(ELBOW, action_mode="increment", reward="noorani2025",
                   target_deg=target_deg, initial_deg=initial_deg)
    env.reset(seed=0)
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated) and steps < 1001:
        _, reward, terminated, truncated, info = env.step(0)
        steps += 1
    return steps, terminated, truncated, info, float(reward)


def test_doing_nothing_times_out_at_step_1000_away_from_the_rest_angle():
    """The held excitations start at zero, so the elbow relaxes towards the physiological
    preset's rest angle (107°): far from a 30° target the episode is truncated after exactly
    1000 steps, and that step pays the paper's −10."""
    k, terminated, truncated, info, reward = _hold(30.0, 100.0)
    assert (k, terminated, truncated) == (1000, False, True) and not info["is_success"]
    # at rest near 107°: −0.1 e² (e ≈ 77° in rad) − 0.1 ω² (ω ≈ 0) − 10
    assert reward == pytest.approx(-0.1 * np.radians(77.0) ** 2 - 10.0, abs=0.05)


def test_doing_nothing_succeeds_at_110_degrees_from_far_away():
    """Why the paper's criterion is met at once on this model (docs/rl.md): the rest angle
    107° lies inside the ±5° band of the 110° target, so doing nothing from 30° ends in a
    success (+50) before the time limit."""
    k, terminated, truncated, info, reward = _hold(110.0, 30.0)
    assert terminated and not truncated and info["is_success"] and 100 < k < 1000
    assert reward > 50.0


def test_a_training_smoke_logs_episodes_and_the_100_episode_success_rate(tmp_path):
    """Started at rest inside the band, every episode succeeds after the 10-step dwell:
    progress.csv's ``time/episodes`` and ``rollout/success_rate`` say so, over SB3's window
    of 100 episodes."""
    out = train(ELBOW, algo="ddqn", out=tmp_path / "run", timesteps=320, seed=0,
                hp={"learning_starts": 100, "n_eval_episodes": 2, "eval_freq": 1000},
                progress=False, reward="noorani2025", target_deg=110, initial_deg=108)
    progress = read_progress(out)
    logged = np.isfinite(progress["time/episodes"])
    # 4 rows × 80 calls of 10-step episodes: 32 episodes, logged every 16 (4 × rows)
    assert progress["time/episodes"][logged].tolist() == [16, 32]
    assert progress["rollout/success_rate"][logged].tolist() == [1.0, 1.0]
    assert progress["rollout/ep_len_mean"][logged].tolist() == [10.0, 10.0]
    model = DoubleDQN.load(out / "model.zip", device="cpu")
    assert model._stats_window_size == 100  # "80 % over the previous 100 episodes"


def test_n_step_returns_are_a_hyperparameter_of_double_dqn():
    """``--hp n_steps=N``: SB3's n-step replay (1: the one-step target of Noorani et al.'s
    eq. 5, the packaged default); 0 is refused, naming the key."""
    assert hyperparameters(ELBOW, "ddqn").get("n_steps", 1) == 1
    assert hyperparameters(ELBOW, "ddqn", {"n_steps": 1})["n_steps"] == 1
    model = DoubleDQN("MlpPolicy", gym.make(ELBOW, action_mode="increment", duration=0.1),
                      n_steps=3, device="cpu")
    assert type(model.replay_buffer).__name__ == "NStepReplayBuffer"
    assert model.replay_buffer.n_steps == 3
    with pytest.raises(ParameterError, match="n_steps must be an integer in"):
        hyperparameters(ELBOW, "ddqn", {"n_steps": 0})
