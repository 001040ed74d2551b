"""Agents, training runs, resume, rollouts and behaviour cloning (smoke trainings of a few
thousand steps; the learning results are benchmarks, see docs/rl.md)."""

from __future__ import annotations

import argparse
import json
import signal
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.type_aliases import ReplayBufferSamples

import brachium.rl  # noqa: F401 - registers the environments
from brachium import ocp, tasks
from brachium.cli.args import key_values
from brachium.cli.evaluate import add_evaluate_arguments, run_evaluate
from brachium.cli.train import add_train_arguments, run_train
from brachium.errors import BrachiumError, OutputDirectoryError
from brachium.rl import behaviour_clone, demonstration_pairs, load_policy, rollout, train
from brachium.rl.agents import DoubleDQN, hyperparameters, parse_value, schedule
from brachium.rl.checkpoints import latest_checkpoint
from brachium.rl.environments import ElbowReachEnv
from brachium.rl.progress import read_progress
from brachium.tasks import FAMILIES

th.set_num_threads(1)
ELBOW = "brachium/ElbowReach-v0"
#: small and quick: 4 rows, frequent evaluation and checkpoints, small networks
QUICK = {"n_eval_episodes": 4, "eval_freq": 400, "checkpoint_freq": 400}
CASES = {
    "ppo-continuous": ("ppo", "continuous", {"n_steps": 64, "batch_size": 64, "n_epochs": 2}),
    "sac-continuous": ("sac", "continuous", {"learning_starts": 200, "batch_size": 64,
                                             "policy_kwargs": {"net_arch": [32, 32]}}),
    "ppo-levels": ("ppo", "levels", {"n_steps": 64, "batch_size": 64, "n_epochs": 2}),
    "dqn-increment": ("dqn", "increment", {"learning_starts": 200}),
    "ddqn-increment": ("ddqn", "increment", {"learning_starts": 200}),
}


class Keep(BaseCallback):
    """Keeps the model being trained (to compare it with the reloaded one)."""

    model_ref = None

    def _on_step(self) -> bool:
        Keep.model_ref = self.model
        return True


class Interrupt(BaseCallback):
    """Raises KeyboardInterrupt (a Ctrl-C) once ``at`` timesteps are reached."""

    def __init__(self, at: int) -> None:
        super().__init__()
        self.at = at

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.at:
            raise KeyboardInterrupt
        return True


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """One short training per case: (run directory, the model in memory)."""
    out = {}
    for name, (algo, mode, hp) in CASES.items():
        keep = Keep()
        path = train(ELBOW, algo=algo, out=tmp_path_factory.mktemp(name), timesteps=1200,
                     n_envs=4, seed=3, hp={**QUICK, **hp}, progress=False, callback=keep,
                     action_mode=mode)
        out[name] = (path, Keep.model_ref)
    return out


# --------------------------------------------------------------------------- double DQN


def _constant_q(model: DoubleDQN, online: list[float], target: list[float]) -> None:
    """Make Q(s, ·) = the given constants for every s (zero last layer, biases set)."""
    for net, values in ((model.q_net, online), (model.q_net_target, target)):
        last = [m for m in net.modules() if isinstance(m, th.nn.Linear)][-1]
        with th.no_grad():
            last.weight.zero_()
            last.bias.copy_(th.tensor(values))


def test_double_dqn_target_is_the_argmax_gather_target():
    model = DoubleDQN("MlpPolicy", gym.make(ELBOW, action_mode="increment"), gamma=0.9,
                      learning_starts=0, device="cpu", seed=0)
    _constant_q(model, online=[1.0, 3.0, 2.0, 0.0, 0.0], target=[5.0, 0.5, 4.0, 0.0, 0.0])
    n = 4
    obs = th.zeros(n, model.observation_space.shape[0])
    batch = ReplayBufferSamples(obs, th.zeros(n, 1, dtype=th.long), obs,
                                dones=th.tensor([[0.0], [1.0], [0.0], [0.0]]),
                                rewards=th.tensor([[1.0], [1.0], [-2.0], [0.0]]))
    double = model.td_target(batch)
    # hand computation: online argmax = action 1, target value there 0.5
    assert double.flatten().tolist() == pytest.approx([1 + 0.9 * 0.5, 1.0, -2 + 0.9 * 0.5,
                                                       0.9 * 0.5])
    # vanilla DQN (SB3's train): max of the target network = 5
    vanilla = batch.rewards + (1 - batch.dones) * 0.9 * 5.0
    assert not th.allclose(double, vanilla)
    # n-step replay: the sample's discounts replace γ
    nstep = batch._replace(discounts=th.full((n, 1), 0.5))
    assert model.td_target(nstep)[0, 0].item() == pytest.approx(1 + 0.5 * 0.5)


def test_double_dqn_train_uses_the_double_target():
    """train() on a crafted buffer: its loss is the Huber loss against the double target."""
    env = gym.make(ELBOW, action_mode="increment")
    model = DoubleDQN("MlpPolicy", env, gamma=0.9, learning_rate=0.0, learning_starts=0,
                      batch_size=8, device="cpu", seed=0)
    model.set_logger(Logger(None, []))  # no outputs (configure(None) makes a temp folder)
    _constant_q(model, online=[1.0, 3.0, 2.0, 0.0, 0.0], target=[5.0, 0.5, 4.0, 0.0, 0.0])
    obs = np.zeros((1, model.observation_space.shape[0]), dtype=np.float32)
    for _ in range(8):
        model.replay_buffer.add(obs, obs, np.array([[2]]), np.array([1.0]), np.array([0.0]),
                                [{}])
    model.train(gradient_steps=1, batch_size=8)
    current, target = 2.0, 1 + 0.9 * 0.5  # Q_online(s, 2) = 2; double target 1.45
    huber = 0.5 * (current - target) ** 2
    assert model.logger.name_to_value["train/loss"] == pytest.approx(huber, rel=1e-6)


def test_double_dqn_decays_exploration_per_episode():
    model = DoubleDQN("MlpPolicy", gym.make(ELBOW, action_mode="increment"),
                      exploration_decay=0.5, exploration_final_eps=0.1, device="cpu")
    model.set_logger(Logger(None, []))  # no outputs (configure(None) makes a temp folder)
    model._episode_num = 2
    model._on_step()
    assert model.exploration_rate == pytest.approx(0.25)
    model._episode_num = 10
    model._on_step()
    assert model.exploration_rate == pytest.approx(0.1)


# --------------------------------------------------------------------------- hyperparameters


def test_hyperparameters_from_the_packaged_files_with_overrides():
    hp = hyperparameters(ELBOW, "ddqn")
    assert hp["learning_rate"] == pytest.approx(2e-4)  # Noorani et al. 2025
    assert hp["policy_kwargs"] == {"net_arch": [64, 64]}
    assert hp["env_kwargs"] == {"action_mode": "increment"}
    over = hyperparameters(ELBOW, "ppo", key_values(
        ["learning_rate=1e-3", "policy_kwargs={net_arch: [32, 32]}", "normalize=false"], "--hp",
        parse_value))
    assert over["learning_rate"] == 1e-3 and over["normalize"] is False
    assert over["policy_kwargs"]["net_arch"] == [32, 32]
    assert over["policy_kwargs"]["log_std_init"] == -1.5  # merged, not replaced
    with pytest.raises(BrachiumError, match="Did you mean 'learning_rate'"):
        hyperparameters(ELBOW, "ppo", {"learning_rat": 1.0})
    assert schedule("lin_1e-3")(0.25) == pytest.approx(2.5e-4) and schedule(0.1) == 0.1


# --------------------------------------------------------------------------- training runs


@pytest.mark.parametrize("name", list(CASES))
def test_every_algorithm_trains_saves_and_reloads(runs, name):
    path, model = runs[name]
    for file in ("config.json", "summary.json", "progress.csv", "model.zip",
                 "figures/learning_curve.png", "eval/evaluations.npz"):
        assert (path / file).exists(), file
    config = json.loads((path / "config.json").read_text())
    assert config["versions"]["stable_baselines3"] and config["seed"] == 3
    assert config["status"]["complete"] and not config["status"]["interrupted"]
    summary = json.loads((path / "summary.json").read_text())
    assert summary["timesteps"] >= 1200 and "last_eval_success_rate" in summary
    assert latest_checkpoint(path) is not None
    policy = load_policy(path)
    assert policy.env_id == ELBOW and policy.family == "reach"
    assert policy.env_options["action_mode"] == CASES[name][1]
    # a VecNormalize is saved and reloaded exactly when the run normalised (PPO: observations
    # and rewards; SAC on the elbow: rewards only, its sac.yml entry; DQN: neither)
    assert (policy.vecnormalize is not None) == (CASES[name][0] in ("ppo", "sac"))
    assert (policy.vecnormalize is not None) == bool(config["hyperparameters"]["normalize"])
    obs = np.array([ElbowReachEnv(action_mode=CASES[name][1], duration=0.5).reset(seed=s)[0]
                    for s in range(5)])
    venv = model.get_vec_normalize_env()
    seen = venv.normalize_obs(obs) if venv is not None else obs
    expected, _ = model.predict(seen, deterministic=True)
    assert np.array_equal(policy.predict(obs), expected)


def test_sac_elbow_entry_learns_from_five_step_returns_cut_at_the_horizon(runs, monkeypatch):
    # sac.yml's ElbowReach-v0 entry: 5-step returns (SB3's NStepReplayBuffer) with the
    # agent's gamma; the ocp reward's horizon is a termination, so a 5-step return that
    # reaches it stops there and does not bootstrap (a truncation would)
    from stable_baselines3.common.buffers import NStepReplayBuffer

    model = runs["sac-continuous"][1]
    buf, gamma = model.replay_buffer, model.gamma
    assert isinstance(buf, NStepReplayBuffer) and buf.n_steps == 5
    assert gamma == pytest.approx(0.98) and buf.gamma == pytest.approx(gamma)
    ends = [(i, e) for i, e in zip(*np.nonzero(buf.dones[: buf.pos - 1]), strict=True)
            if i >= 12 and not buf.timeouts[i, e] and not buf.dones[i - 12:i, e].any()
            and buf.next_observations[i, e, 6] == pytest.approx(1.0)]  # t / T = 1
    assert ends, "no episode of the smoke run ended by its horizon"
    i, e = ends[0]
    monkeypatch.setattr(np.random, "randint", lambda low, high, size: np.full(size, e))
    env = model._vec_normalize_env
    r = buf._normalize_reward(buf.rewards[i - 9:i + 1, e], env)  # 10 steps up to the end
    near, far = (buf._get_samples(np.array([i - k]), env=env) for k in (2, 9))
    assert float(near.discounts) == pytest.approx(gamma**3)  # steps i-2, i-1, i
    assert float(near.dones) == 1.0
    assert float(near.rewards) == pytest.approx(r[7] + gamma * r[8] + gamma**2 * r[9],
                                                rel=1e-5)
    assert float(far.discounts) == pytest.approx(gamma**5) and float(far.dones) == 0.0
    assert float(far.rewards) == pytest.approx(sum(gamma**k * r[k] for k in range(5)),
                                               rel=1e-5)


def test_an_n_step_model_reloads_as_n_step_without_the_spurious_warning(runs):
    # SB3 warns "n_steps=5 is ignored" when it rebuilds a saved n-step model; the rebuilt
    # model keeps its 5-step buffer, so brachium's load silences that warning (and no other)
    from stable_baselines3.common.buffers import NStepReplayBuffer

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        policy = load_policy(runs["sac-continuous"][0])
    assert not [w for w in caught if "is ignored" in str(w.message)]
    model = policy.model
    assert model.replay_buffer_class is NStepReplayBuffer and model.n_steps == 5
    assert model.replay_buffer_kwargs["n_steps"] == 5
    assert model.replay_buffer_kwargs["gamma"] == pytest.approx(model.gamma)


def test_rollouts_are_trajectories_that_replay(runs):
    policy = load_policy(runs["ppo-continuous"][0])
    rng = np.random.default_rng(5)
    instances = [FAMILIES["reach"].sample(rng, policy.task.model, {}) for _ in range(3)]
    trajs = rollout(policy, instances)
    model = policy.task.model
    for traj, inst in zip(trajs, instances, strict=True):
        n = len(traj)
        assert traj.t == pytest.approx(0.01 * np.arange(n))
        assert traj.x.shape == (n, model.nx) and traj.u.shape == (n, model.nu)
        assert traj.y.shape == (n, len(model.outputs))
        assert np.array_equal(traj.u[-1], traj.u[-2])
        assert traj.metadata["source"] == "brachium.rl"
        assert traj.metadata["instance"] == inst
        assert isinstance(traj.metadata["is_success"], bool)
        if traj.complete:
            assert n == 101  # the whole second
        env = ElbowReachEnv(terminate_on_success=False, **inst)
        env.reset(seed=0)
        assert np.array_equal(env.batch.x[0], traj.x[0])
        for k in range(n - 1):
            env.step(2 * traj.u[k] - 1)
            assert np.allclose(env.batch.x[0], traj.x[k + 1], rtol=0, atol=1e-12)
        angle = traj["theta_elbow"]
        assert traj.y[:, model.output_index("activation_BIC")] == pytest.approx(
            traj["a_BIC"], abs=1e-12)
        assert np.all(np.isfinite(angle))


@pytest.mark.parametrize("algo", ["ddqn", "ppo"])
def test_an_interrupted_run_resumes_to_the_same_total(tmp_path, algo):
    hp = {**QUICK, "checkpoint_freq": 256,
          **({"learning_starts": 100} if algo == "ddqn" else
             {"n_steps": 32, "batch_size": 64, "n_epochs": 1})}
    args = dict(algo=algo, timesteps=1000, n_envs=4, seed=1, hp=hp, progress=False)
    whole = train(ELBOW, out=tmp_path / "whole", **args)
    expected = json.loads((whole / "summary.json").read_text())["timesteps"]
    out = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        train(ELBOW, out=out, callback=Interrupt(500), **args)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] and not summary["complete"]
    assert json.loads((out / "config.json").read_text())["status"]["interrupted"]
    steps, _ = latest_checkpoint(out)
    assert 0 < steps <= 500 and not (out / "model.zip").exists()
    train(ELBOW, out=out, **args)
    config = json.loads((out / "config.json").read_text())
    assert config["status"]["resumed_from"] == steps and config["status"]["complete"]
    assert json.loads((out / "summary.json").read_text())["timesteps"] == expected
    totals = read_progress(out)["time/total_timesteps"]
    assert np.nanmin(totals) < steps < np.nanmax(totals) <= expected  # both sessions' rows
    train(ELBOW, out=out, **args)  # a finished run: nothing to do
    assert json.loads((out / "summary.json").read_text())["timesteps"] == expected


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"env_id": "brachium/ElbowReech-v0", "algo": "ppo"}, "Did you mean"),
    ({"env_id": ELBOW, "algo": "a2c"}, "unknown algorithm"),
    ({"env_id": ELBOW, "algo": "ppo", "action_mode": "incremnt"}, "Did you mean 'increment'"),
    ({"env_id": ELBOW, "algo": "ppo", "timesteps": 0}, "timesteps must be an integer >= 1"),
    ({"env_id": ELBOW, "algo": "sac", "action_mode": "increment"},
     "'sac' cannot take the Discrete actions"),
    ({"env_id": ELBOW, "algo": "ddqn", "action_mode": "continuous"},
     "'ddqn' cannot take the Box actions"),
    ({"env_id": ELBOW, "algo": "ppo", "hp": {"n_stepz": 3}}, "Did you mean 'n_steps'"),
])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, kwargs, match):
    out = tmp_path / "run"
    env_id = kwargs.pop("env_id")
    with pytest.raises(BrachiumError, match=match) as error:
        train(env_id, out=out, progress=False, **kwargs)
    assert "\n" not in str(error.value)
    assert not out.exists()


def test_cli_train_exit_status_and_another_run_refused(tmp_path, runs, capsys):
    parser = argparse.ArgumentParser()
    add_train_arguments(parser)
    args = parser.parse_args([ELBOW, "--algo", "sac", "--action-mode", "levels", "--out",
                              str(tmp_path / "x")])
    assert run_train(args) == 2
    assert "cannot take the MultiDiscrete" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    args = parser.parse_args([ELBOW, "--algo", "ppo", "--teacher-ocp", "2", "--timesteps",
                              "256", "--n-envs", "2", "--hp", "n_steps=64", "batch_size=64",
                              "--option", "target_deg=100", "duration=0.5", "--no-progress",
                              "--out", str(tmp_path / "y")])
    # two OCP teachers solved, cloned, then PPO (0.5 s: with the physiological joint viscosity
    # a 60° reach plus the 0.1 s hold in 0.3 s is infeasible)
    assert run_train(args) == 0
    config = json.loads((tmp_path / "y" / "config.json").read_text())
    cloning = config["status"]["behaviour_cloning"]
    assert cloning["n_demonstrations"] == 2 and cloning["wall_time_s"] > 0
    path = runs["ppo-continuous"][0]
    with pytest.raises(OutputDirectoryError, match="holds another run"):
        train(ELBOW, algo="ppo", out=path, timesteps=5000, progress=False)


def test_cli_evaluate_writes_trajectories_metrics_and_figures(tmp_path, runs, capsys):
    parser = argparse.ArgumentParser()
    add_evaluate_arguments(parser)
    out = tmp_path / "eval"
    args = parser.parse_args([str(runs["ppo-continuous"][0]), "--episodes", "4", "--seed",
                              "2", "--out", str(out)])
    assert run_evaluate(args) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["episodes"] == 4 and len(metrics["episodes_detail"]) == 4
    for key in ("final_angle_error_deg", "effort", "metabolic_cost_w_per_kg",
                "peak_fibre_strain", "return", "success", "reached"):
        assert set(metrics["metrics"][key]) >= {"mean", "std"}, key
    assert 0 <= metrics["success_rate"] <= 1
    assert len(list((out / "trajectories").glob("*.npz"))) == 4
    assert {p.name for p in (out / "figures").iterdir()} >= {"joint_angles.png",
                                                             "excitations.png"}
    again = parser.parse_args([str(tmp_path / "nothing"), "--out", str(tmp_path / "e2")])
    assert run_evaluate(again) == 2
    assert "no finished training run" in capsys.readouterr().err


# --------------------------------------------------------------------------- imitation


@pytest.fixture(scope="module")
def demonstrations():
    """Two reach OCP solutions on the env's control grid (0.5 s, 50 intervals of 10 ms)."""
    scheme = ocp.transcription("multiple-shooting", 50, substeps=10)
    out = []
    for initial, target in ((40.0, 100.0), (110.0, 60.0)):
        sol = ocp.solve(tasks.reach(initial_deg=initial, target_deg=target, duration=0.5,
                                    hold=0.15), scheme)
        assert sol.success
        out.append(sol.trajectory)
    return out


def test_demonstration_pairs_replay_the_teacher(demonstrations):
    obs, actions = demonstration_pairs(ELBOW, demonstrations, duration=0.5)
    assert obs.shape == (100, 7) and actions.shape == (100, 2)
    assert actions == pytest.approx(2 * np.vstack([d.u[:50] for d in demonstrations]) - 1)
    # the observation's first entry is the angle: the teacher's states, replayed
    assert obs[:50, 0] == pytest.approx(demonstrations[0]["theta_elbow"][:50], abs=1e-6)
    assert obs[50:, 0] == pytest.approx(demonstrations[1]["theta_elbow"][:50], abs=1e-6)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_behaviour_cloning_fits_the_demonstrations(demonstrations, algo):
    from stable_baselines3 import PPO, SAC

    obs, actions = demonstration_pairs(ELBOW, demonstrations, duration=0.5)
    env = gym.make(ELBOW, duration=0.5)
    model = (PPO if algo == "ppo" else SAC)("MlpPolicy", env, seed=0, device="cpu",
                                            policy_kwargs={"net_arch": [64, 64]})
    stats = behaviour_clone(model, obs, actions, epochs=150, lr=3e-3, batch_size=50)
    assert stats["n_pairs"] == 100
    assert stats["action_mse_end"] < 0.2 * stats["action_mse_start"]
    assert stats["loss_end"] < stats["loss_start"]


def test_train_with_demonstrations_records_the_cloning(tmp_path, demonstrations):
    out = train(ELBOW, algo="ppo", out=tmp_path / "bc", timesteps=256, n_envs=4, seed=0,
                hp={**QUICK, "n_steps": 64, "batch_size": 64, "n_epochs": 1, "bc_epochs": 50},
                demonstrations=demonstrations, progress=False, duration=0.5)
    bc = json.loads((out / "summary.json").read_text())["behaviour_cloning"]
    assert bc["n_pairs"] == 100 and bc["n_demonstrations"] == 2
    assert bc["action_mse_end"] < bc["action_mse_start"]
    with pytest.raises(NotImplementedError, match="increment"):
        demonstration_pairs(ELBOW, demonstrations, action_mode="increment")


class SignalInNativeCode(BaseCallback):
    """A SIGTERM recorded while native code runs, which that code turns into a RuntimeError
    (as CasADi does), once ``at`` timesteps are reached."""

    def __init__(self, at: int) -> None:
        super().__init__()
        self.at = at

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.at:
            from brachium import interrupts

            interrupts._state.received.append(signal.SIGTERM)
            raise RuntimeError("Error in Function::call: interrupted by the user")
        return True


def test_a_signal_turned_into_another_error_still_saves_a_checkpoint(tmp_path):
    """A recorded signal makes any exception out of the learning loop an interrupt: the
    session saves its checkpoint (the command then says where), not only on
    KeyboardInterrupt."""
    from brachium import interrupts

    hp = {**QUICK, "checkpoint_freq": 10_000, "n_steps": 32, "batch_size": 64, "n_epochs": 1}
    out = tmp_path / "run"
    try:
        with pytest.raises((RuntimeError, KeyboardInterrupt)):
            train(ELBOW, algo="ppo", out=out, timesteps=1000, n_envs=4, seed=1, hp=hp,
                  progress=False, callback=SignalInNativeCode(300))
    finally:
        interrupts._state.received.clear()
    steps, _ = latest_checkpoint(out)
    assert 0 < steps <= 300  # saved by the interrupt, not by checkpoint_freq
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] and not summary["complete"]
