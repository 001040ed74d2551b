"""The analytic-policy-gradient learner (brachium.rl.apg): the closed-loop graph against the
environments, its gradient against finite differences, training, resume and refusals."""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import numpy as np
import pytest

import brachium.errors
import brachium.rl
from brachium.rl import load_policy, rollout, train
from brachium.rl.apg.graph import ClosedLoop, NoGradientError
from brachium.rl.apg.policy import MLPPolicy, fit_parameters, forward_numpy, initial_parameters
from brachium.rl.apg.training import held, plan
from brachium.rl.config import make_config
from brachium.rl.evaluation import TrainedPolicy

ELBOW = "brachium/ElbowReach-v0"
#: a short episode (0.2 s, 20 control steps) and a tiny policy: compiles and runs in seconds.
#: The reach's earlier cost (no jerk or final-rest terms): on 0.2 s reaches those terms make
#: eight Adam iterations too few to show learning, which is what the test is about.
SHORT = {"duration": 0.2, "jerk_weight": 0.0, "final_rest_weight": 0.0}
TINY = {"net_arch": [6], "batch_size": 4, "n_eval_episodes": 4, "eval_freq": 2,
        "checkpoint_freq": 2, "learning_rate": 0.05, "final_learning_rate": 0.01}


def _w(loop) -> np.ndarray:
    """The loss functions' w_T input: the loop's terminal weight."""
    return np.atleast_1d(loop.weights.terminal)


@pytest.fixture(scope="module")
def loop() -> ClosedLoop:
    return ClosedLoop(make_config("reach", **SHORT), hidden=(6,))


def _theta(loop: ClosedLoop, seed: int = 1) -> np.ndarray:
    """Parameters whose actions vary with the observation (output gain 1, not 0.01)."""
    rng = np.random.default_rng(seed)
    theta = initial_parameters(loop.arch, rng, 0.2)
    w, _, _, _ = loop.arch.slices()[-1]
    theta[w] = rng.normal(0, 0.5, w.stop - w.start)
    return theta


def test_graph_equals_environment(loop):
    """The CasADi closed loop and the environments' Batch (through rollout) give the same
    final states for the same policy and instances."""
    theta = _theta(loop)
    rng = np.random.default_rng(5)
    options = loop.sample(rng, 4)
    x0, c = loop.instances(options)
    _, _episodes, s_end = loop.compiled("forward", 4).rows(theta, x0, c, _w(loop))
    policy = TrainedPolicy(ELBOW, dict(SHORT), loop.task, "reach", MLPPolicy(loop.arch, theta),
                           algo="apg")
    trajs = rollout(policy, options)
    x_env = np.array([t.x[-1] for t in trajs])
    assert all(t.complete for t in trajs)
    # float32 observations and actions in the environment, float64 in the graph
    np.testing.assert_allclose(s_end[:, : loop.model.nx], x_env, rtol=0, atol=1e-5)
    # the observation function equals Batch.observe at the start
    from brachium.rl.batch import Batch

    batch = Batch(loop.config, 4)
    batch.reset_rows(np.arange(4), [np.random.default_rng(0)] * 4, options)
    s0 = [np.asarray(loop._start_outputs(x, cc)).ravel() for x, cc in zip(x0, c, strict=True)]
    obs = np.array([np.asarray(loop.observation(s, cc, 0.0)).ravel()
                    for s, cc in zip(s0, c, strict=True)])
    np.testing.assert_allclose(obs, batch.observe(np.arange(4)), rtol=0, atol=1e-6)
    assert forward_numpy(loop.arch, theta, obs).shape == (4, 1 + 1)


def test_gradient_matches_finite_differences(loop):
    """Reverse mode through every RK4 substep against central differences: along a random
    direction and in single coordinates of each layer."""
    theta = _theta(loop, 2)
    x0, c = loop.instances(loop.sample(np.random.default_rng(7), 2))
    forward, gradient = loop.compiled("forward", 2), loop.compiled("gradient", 2)
    loss, grad = gradient.rows(theta, x0, c, _w(loop))
    grad = grad.ravel()
    w = _w(loop)
    assert float(loss.ravel()[0]) == pytest.approx(
        float(forward.rows(theta, x0, c, w)[0][0, 0]), rel=1e-12)

    def f(th: np.ndarray) -> float:
        return float(forward.rows(th, x0, c, _w(loop))[0].ravel()[0])

    rng = np.random.default_rng(3)
    v = rng.standard_normal(theta.size)
    v /= np.linalg.norm(v)
    eps = 1e-6
    fd = (f(theta + eps * v) - f(theta - eps * v)) / (2 * eps)
    assert fd == pytest.approx(float(grad @ v), rel=1e-5)
    for i in (0, theta.size // 2, theta.size - 1):
        e = np.zeros(theta.size)
        e[i] = 1.0
        fd_i = (f(theta + eps * e) - f(theta - eps * e)) / (2 * eps)
        assert fd_i == pytest.approx(grad[i], rel=1e-4, abs=1e-8 * np.abs(grad).max())


def test_refuses_actions_without_gradient(tmp_path):
    for mode in ("increment", "levels"):
        with pytest.raises(NoGradientError, match="action_mode='continuous'"):
            train(ELBOW, algo="apg", out=tmp_path / mode, action_mode=mode, progress=False)
        assert not (tmp_path / mode).exists()
    with pytest.raises(brachium.errors.UnknownOptionError, match="hyperparameter of apg"):
        plan(ELBOW, hp={"learning_rat": 1e-3})


def test_training_beats_fixed_excitation_and_resumes(tmp_path):
    """A few iterations on 0.2 s reaches beat the initial (fixed 5 %) excitation on held-out
    instances; an interrupted run resumes to the same parameters as an uninterrupted one."""
    # the physiological reach needs more than the 8 of before; the fixed initial policy is
    # what the test beats (the plain output, as the loop below: the entry's ramp-in off)
    hp = {**TINY, "n_iterations": 24, "initial_policy": "fixed", "start_ramp_s": None}
    full = train(ELBOW, algo="apg", out=tmp_path / "full", seed=4, hp=hp, progress=False,
                 **SHORT)
    policy = load_policy(full)
    assert policy.algo == "apg" and isinstance(policy.model, MLPPolicy)
    for name in ("config.json", "summary.json", "progress.csv", "policy.npz",
                 "figures/learning_curve.png"):
        assert (full / name).exists(), name
    loop = ClosedLoop(make_config("reach", **SHORT), hidden=(6,))
    rng = np.random.default_rng(99)
    x0, c = loop.instances(loop.sample(rng, 4))
    forward = loop.compiled("forward", 4)
    fixed = initial_parameters(loop.arch, np.random.default_rng(4), 0.05)
    w = _w(loop)
    loss_fixed = float(forward.rows(fixed, x0, c, w)[0].ravel()[0])
    loss_trained = float(forward.rows(policy.model.theta, x0, c, w)[0].ravel()[0])
    assert loss_trained < 0.7 * loss_fixed

    class Stop:
        def __call__(self, iteration: int, theta: np.ndarray) -> None:
            if iteration == 3:
                raise KeyboardInterrupt

    part = tmp_path / "part"
    with pytest.raises(KeyboardInterrupt):
        train(ELBOW, algo="apg", out=part, seed=4, hp=hp, progress=False, callback=Stop(),
              **SHORT)
    config = json.loads((part / "config.json").read_text())
    assert config["status"]["interrupted"] and not (part / "policy.npz").exists()
    train(ELBOW, algo="apg", out=part, seed=4, hp=hp, progress=False, **SHORT)
    config = json.loads((part / "config.json").read_text())
    assert config["status"]["complete"] and config["status"]["resumed_from"] == 3
    np.testing.assert_array_equal(load_policy(part).model.theta, policy.model.theta)
    rows = (part / "progress.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + hp["n_iterations"]  # header and one row per iteration, none repeated
    with pytest.raises(brachium.errors.OutputDirectoryError, match="another run"):
        train(ELBOW, algo="apg", out=part, seed=5, hp=hp, progress=False, **SHORT)


def test_held_matches_scoring_path(loop):
    """held() on final states agrees with the scoring path's success on the rollouts."""
    from brachium.tasks.metrics import trajectory_metrics

    theta = _theta(loop, 3)
    options = loop.sample(np.random.default_rng(11), 4)
    x0, c = loop.instances(options)
    _, _, s_end = loop.compiled("forward", 4).rows(theta, x0, c, _w(loop))
    policy = TrainedPolicy(ELBOW, dict(SHORT), loop.task, "reach", MLPPolicy(loop.arch, theta),
                           algo="apg")
    scored = [trajectory_metrics(loop.task, t)["success"] for t in rollout(policy, options)]
    np.testing.assert_array_equal(held(loop, s_end, c), np.array(scored) == 1.0)


def test_cli_train_and_evaluate(tmp_path, capsys):
    """``brachium train --algo apg`` writes a run that ``brachium evaluate`` takes unchanged;
    ``--action-mode levels`` exits 2 with the option named."""
    import argparse

    from brachium.cli.evaluate import add_evaluate_arguments, run_evaluate
    from brachium.cli.train import add_train_arguments, run_train

    parser = argparse.ArgumentParser()
    add_train_arguments(parser)
    hp = [f"{k}={v}" for k, v in {**TINY, "n_iterations": 2}.items()]
    args = parser.parse_args([ELBOW, "--algo", "apg", "--option", "duration=0.2", "--hp",
                              "net_arch=[6]", *[h for h in hp if "net_arch" not in h],
                              "--no-progress", "--out", str(tmp_path / "run")])
    assert run_train(args) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "run" / "policy.npz")
    bad = parser.parse_args([ELBOW, "--algo", "apg", "--action-mode", "levels",
                             "--out", str(tmp_path / "bad")])
    assert run_train(bad) == 2
    assert "action_mode='continuous'" in capsys.readouterr().err
    parser = argparse.ArgumentParser()
    add_evaluate_arguments(parser)
    args = parser.parse_args([str(tmp_path / "run"), "--episodes", "3", "--out",
                              str(tmp_path / "eval")])
    assert run_evaluate(args) == 0
    metrics = json.loads((tmp_path / "eval" / "metrics.json").read_text())
    assert metrics["algo"] == "apg" and metrics["episodes"] == 3
    assert "objective" in metrics["metrics"]


def test_ppo_starts_from_an_apg_policy(tmp_path):
    """``--init-from``: PPO's actor holds the apg layers (its deterministic action equals the
    apg policy's); with a vanishing learning rate (1e-10) the trained PPO run acts as the
    apg policy on the environment's observations; other algorithms, another environment
    option and a run that is not apg are refused before any work."""
    from brachium.rl.apg.export import actor_arch, load_into

    # the plain output (the ElbowReach-v0 entry's ramp-in off: --hp start_ramp_s=null)
    hp = {**TINY, "n_iterations": 2, "start_ramp_s": None}
    source = train(ELBOW, algo="apg", out=tmp_path / "apg", seed=1, hp=hp, progress=False,
                   **SHORT)
    apg = load_policy(source).model
    apg = MLPPolicy(apg.arch, apg.theta + np.random.default_rng(0).normal(
        0, 0.3, apg.theta.shape))  # actions that vary with the observation
    from stable_baselines3 import PPO

    env = brachium.rl.make_vec_env(ELBOW, 1, seed=0, **SHORT)
    model = PPO("MlpPolicy", env, policy_kwargs=actor_arch(apg.arch, {"net_arch": [8]}),
                device="cpu", seed=0)
    load_into(model, apg.arch, apg.theta)
    obs = np.random.default_rng(2).normal(0, 1, (50, apg.arch.n_obs)).astype(np.float32)
    ppo_actions, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(ppo_actions, apg.predict(obs)[0], atol=1e-6)

    import torch as th

    threads = th.get_num_threads()
    run = train(ELBOW, algo="ppo", out=tmp_path / "ppo", seed=0, timesteps=128, n_envs=2,
                hp={"n_steps": 64, "batch_size": 64, "n_epochs": 1, "learning_rate": 1e-10},
                init_from=source, progress=False, action_map="linear", **SHORT)
    config = json.loads((run / "config.json").read_text())
    assert config["init_from"] == str(source.resolve())
    assert config["torch_threads"] == 1 and th.get_num_threads() == threads  # restored
    assert config["hyperparameters"]["policy_kwargs"]["net_arch"]["pi"] == [6, 2]
    assert config["hyperparameters"]["normalize"]["norm_obs"] is False
    tuned, start = load_policy(run), load_policy(source)
    instances = [{"initial_deg": 40.0, "target_deg": 70.0}, {"initial_deg": 100.0,
                                                               "target_deg": 60.0}]
    for a, b in zip(rollout(tuned, instances), rollout(start, instances), strict=True):
        assert a.u.shape == b.u.shape and np.ptp(b.u) > 1e-3  # excitations that vary
        np.testing.assert_allclose(a.u, b.u, atol=1e-5)
    for bad, match in (({"algo": "ddqn", "action_mode": "increment"}, "only ppo, sac can"),
                       ({"duration": 0.3}, "task_options"),
                       ({"action_map": "sigmoid"}, "action_map 'linear' there, 'sigmoid' here"),
                       ({"init_from": run}, "not a run of --algo apg")):
        kwargs = {"algo": "ppo", "init_from": source, **SHORT, "action_map": "linear", **bad}
        with pytest.raises(brachium.errors.ParameterError, match=match):
            train(ELBOW, out=tmp_path / "bad", timesteps=128, progress=False, **kwargs)
        assert not (tmp_path / "bad").exists()


def test_sac_starts_from_an_apg_policy(tmp_path):
    """``--init-from`` for SAC: the actor's deterministic action equals the apg policy's and
    its noise is ``log_std_init`` in every state; with ``warmup_actions=policy`` the warm-up
    transitions are the initial policy's (not uniform); until ``actor_starts`` only the critic
    learns (the actor moves once it is past, at actor_learning_rate); a trained run acts as
    the apg policy when its actor never started; bad warm-up settings are refused by name
    before any work."""
    import torch as th

    from brachium.rl.agents import WarmStartSAC
    from brachium.rl.apg.export import actor_arch, load_into

    source = train(ELBOW, algo="apg", out=tmp_path / "apg", seed=1,
                   hp={**TINY, "n_iterations": 2, "start_ramp_s": None},
                   progress=False, **SHORT)  # SB3 cannot hold a ramp-in
    apg = load_policy(source).model
    apg = MLPPolicy(apg.arch, apg.theta + np.random.default_rng(0).normal(
        0, 0.3, apg.theta.shape))  # actions that vary with the observation
    kwargs = actor_arch(apg.arch, {"net_arch": [8], "log_std_init": -5.0}, "sac")
    assert kwargs["net_arch"] == {"pi": [6], "qf": [8]} and kwargs["activation_fn"] == "tanh"

    def model(actor_starts: int, actor_learning_rate: float | None = None) -> WarmStartSAC:
        env = brachium.rl.make_vec_env(ELBOW, 2, seed=0, action_map="linear", **SHORT)
        sac = WarmStartSAC("MlpPolicy", env, policy_kwargs=policy_kwargs(kwargs), seed=0,
                           device="cpu", learning_starts=60, batch_size=16, ent_coef=1e-3,
                           warmup_actions="policy", actor_starts=actor_starts,
                           actor_learning_rate=actor_learning_rate)
        load_into(sac, apg.arch, apg.theta)
        return sac

    from brachium.rl.agents import policy_kwargs

    sac = model(10**6)
    obs = np.random.default_rng(2).normal(0, 1, (50, apg.arch.n_obs)).astype(np.float32)
    np.testing.assert_allclose(sac.predict(obs, deterministic=True)[0], apg.predict(obs)[0],
                               atol=1e-6)
    _, log_std, _ = sac.actor.get_action_dist_params(th.as_tensor(obs))
    np.testing.assert_allclose(log_std.detach().numpy(), -5.0)
    critic = [p.detach().clone() for p in sac.critic.parameters()]
    sac.learn(120)
    buffer = sac.replay_buffer
    stored = buffer.observations[:30].reshape(-1, apg.arch.n_obs)
    taken = buffer.actions[:30].reshape(-1, apg.arch.n_act)
    # σ = e^-5 before the tanh: every warm-up action within 0.05 of the apg policy's
    assert np.abs(taken - apg.predict(stored)[0]).max() < 0.05
    np.testing.assert_allclose(sac.predict(obs, deterministic=True)[0], apg.predict(obs)[0],
                               atol=1e-6)  # the actor has not moved
    assert max(float((a.detach() - b).abs().max()) for a, b in zip(
        sac.critic.parameters(), critic, strict=True)) > 1e-4  # the critic has
    assert sac.actor.optimizer.param_groups[0]["lr"] == 0.0
    assert sac.critic.optimizer.param_groups[0]["lr"] == 3e-4  # SB3's default
    moved = model(0, actor_learning_rate=2e-4)
    moved.learn(120)
    assert np.abs(moved.predict(obs, deterministic=True)[0] - apg.predict(obs)[0]).max() > 1e-4
    assert moved.actor.optimizer.param_groups[0]["lr"] == 2e-4
    assert moved.critic.optimizer.param_groups[0]["lr"] == 3e-4

    run = train(ELBOW, algo="sac", out=tmp_path / "sac", seed=0, timesteps=96, n_envs=2,
                hp={"learning_starts": 48, "batch_size": 16, "actor_starts": 10**6,
                    "policy_kwargs": {"net_arch": [8], "log_std_init": -5.0}},
                init_from=source, progress=False, action_map="linear", **SHORT)
    config = json.loads((run / "config.json").read_text())
    assert config["hyperparameters"]["warmup_actions"] == "policy"
    assert config["hyperparameters"]["policy_kwargs"]["net_arch"] == {"pi": [6], "qf": [8]}
    instances = [{"initial_deg": 40.0, "target_deg": 70.0}]
    a, b = rollout(load_policy(run), instances)[0], rollout(load_policy(source), instances)[0]
    np.testing.assert_allclose(a.u, b.u, atol=1e-5)
    for hp, match in (({"warmup_actions": "random"}, "warmup_actions must be one of uniform, "
                       "policy, got 'random'"), ({"actor_starts": -1}, "actor_starts must be "
                                                 "an integer in \\[0, "),
                      ({"actor_learning_rate": 0}, "actor_learning_rate must be in \\(0, 10\\]")):
        with pytest.raises(brachium.errors.ParameterError, match=match):
            train(ELBOW, algo="sac", out=tmp_path / "bad", timesteps=96, hp=hp,
                  init_from=source, progress=False, action_map="linear", **SHORT)
        assert not (tmp_path / "bad").exists()


def test_objective_is_the_scoring_paths():
    """The graph's per-episode objective is the task's (effort, smoothness, jerk and the
    terminal final-rest term, at the reach's default weights) as the scoring path computes it
    on the environment's rollout of the same policy: the rollout's held excitations make the
    scoring path integrate the running terms by the simulation's RK4 stages, as the graph does
    (the trapezoid over the 10 ms samples overstates the jerk about 2.4x)."""
    from brachium.tasks.metrics import HOLD_SUBSTEPS, trajectory_metrics

    options = {"duration": 0.2}
    loop = ClosedLoop(make_config("reach", **options), hidden=(6,))
    assert [t.name for t in loop.final] == ["final_acceleration"]
    theta = _theta(loop, 7)
    instances = loop.sample(np.random.default_rng(8), 3)
    x0, c = loop.instances(instances)
    _, episodes, _ = loop.compiled("forward", 3).rows(theta, x0, c, _w(loop))
    policy = TrainedPolicy(ELBOW, options, loop.task, "reach", MLPPolicy(loop.arch, theta),
                           algo="apg")
    trajs = rollout(policy, instances)
    scored = [trajectory_metrics(loop.task, t) for t in trajs]
    assert np.all([m["cost_final_acceleration"] > 1.0 for m in scored])  # the term matters
    objective = np.array([m["objective"] for m in scored])
    np.testing.assert_allclose(np.asarray(episodes)[:, 1], objective, rtol=1e-4)
    trapezoid = [trajectory_metrics(loop.task, dataclasses.replace(
        t, metadata={**t.metadata, HOLD_SUBSTEPS: None})) for t in trajs]  # the samples alone
    ratio = [a["cost_jerk"] / b["cost_jerk"] for a, b in zip(trapezoid, scored, strict=True)]
    assert min(ratio) > 1.5, ratio


def test_sigmoid_action_map_equals_environment(loop):
    """With ``action_map=sigmoid`` the graph maps the actions as the environments do (the
    final states of the same policy agree), and differently from the linear map."""
    options_env = {**SHORT, "action_map": "sigmoid"}
    sig = ClosedLoop(make_config("reach", **options_env), hidden=(6,))
    theta = _theta(sig)
    options = sig.sample(np.random.default_rng(5), 3)
    x0, c = sig.instances(options)
    _, _, s_end = sig.compiled("forward", 3).rows(theta, x0, c, _w(sig))
    policy = TrainedPolicy(ELBOW, options_env, sig.task, "reach", MLPPolicy(sig.arch, theta),
                           algo="apg")
    x_env = np.array([t.x[-1] for t in rollout(policy, options)])
    nx = sig.model.nx
    np.testing.assert_allclose(s_end[:, :nx], x_env, rtol=0, atol=1e-5)
    _, _, s_lin = loop.compiled("forward", 3).rows(theta, x0, c, _w(loop))
    assert np.abs(s_lin[:, :nx] - x_env).max() > 1e-3


def test_hold_initial_policy_starts_at_rest(loop):
    """``initial_policy: hold``: the pairs' actions are the excitations of the observed
    activations; the fitted MLP reproduces them on fresh pairs, and from the instances'
    start states (which hold the initial posture) it keeps the arm where the fixed initial
    policy lets it move."""
    model = loop.model
    # a low floor, so that the start states (one muscle often inactive) are held exactly
    obs, act = loop.hold_pairs(np.random.default_rng(0), 1024, floor=0.005)
    col = [2 * len(model.coordinates) + j for j in range(len(model.activation_states))]
    np.testing.assert_allclose((act + 1) / 2, np.clip(obs[:, col], 0.005, 1), atol=1e-12)
    theta0 = initial_parameters(loop.arch, np.random.default_rng(1), 0.05)
    theta, mse = fit_parameters(loop.arch, theta0, obs, act)
    o2, a2 = loop.hold_pairs(np.random.default_rng(9), 512, floor=0.005)
    err = (forward_numpy(loop.arch, theta, o2) - a2) / 2  # in excitation
    assert mse < 1e-3 and float(np.sqrt(np.mean(err**2))) < 0.02
    x0, c = loop.instances(loop.sample(np.random.default_rng(4), 4))
    forward = loop.compiled("forward", 4)
    q = model.coordinates[0]

    def drift(th: np.ndarray) -> float:
        return float(np.abs(forward.rows(th, x0, c, _w(loop))[2][:, q] - x0[:, q]).max())

    # 0.066-0.10 against 0.15 rad with 6 hidden units over five initial seeds (the fit's
    # optimum moves with the last bits of the start states: the margin is for that)
    assert drift(theta) < 0.75 * drift(theta0)
    with pytest.raises(brachium.errors.UnknownOptionError, match="initial_policy"):
        plan(ELBOW, hp={"initial_policy": "ocp"})


@pytest.fixture(scope="module")
def residual_loop() -> ClosedLoop:
    return ClosedLoop(make_config("reach", **SHORT), hidden=(6,), residual=True)


def test_residual_policy_holds_at_zero_change(residual_loop):
    """``policy_output: residual`` with the last layer at zero: the excitation equals the
    observed activation to 1e-12 (numpy, on sampled observations) and along the graph's whole
    episode (the activations are at rest, so the last excitation is the start's activation);
    a change δ of ±1 gives full and zero excitation."""
    from brachium.rl.apg.policy import residual_excitation, zero_residual

    loop = residual_loop
    model = loop.model
    col = [2 * len(model.coordinates) + j for j in range(len(model.activation_states))]
    assert loop.arch.residual == tuple(col)
    theta = zero_residual(loop.arch, initial_parameters(loop.arch, np.random.default_rng(0)))
    obs, _ = loop.hold_pairs(np.random.default_rng(0), 256)
    u = (forward_numpy(loop.arch, theta, obs) + 1) / 2
    np.testing.assert_allclose(u, obs[:, col], rtol=0, atol=1e-12)
    x0, c = loop.instances(loop.sample(np.random.default_rng(4), 4))
    _, _, s_end = loop.compiled("forward", 4).rows(theta, x0, c, _w(loop))
    u_end = s_end[:, slice(*loop._layout["u"])][:, list(loop.muscles)]
    np.testing.assert_allclose(u_end, x0[:, list(model.activation_states)], rtol=0,
                               atol=1e-12)
    a = np.array([0.0, 0.03, 0.5])
    np.testing.assert_allclose(residual_excitation(np.ones(3), a), 1.0, atol=1e-15)
    np.testing.assert_allclose(residual_excitation(-np.ones(3), a), 0.0, atol=1e-15)
    np.testing.assert_allclose(residual_excitation(np.full(3, 0.5), a), (1 + a) / 2)


def _gradient_matches_central_differences(loop: ClosedLoop, theta: np.ndarray) -> Any:
    """Assert the compiled gradient of a 2-row loss at ``theta`` against central differences
    (a random direction, and the first, middle and last coordinates); returns the compiled
    forward pass."""
    x0, c = loop.instances(loop.sample(np.random.default_rng(7), 2))
    forward, gradient = loop.compiled("forward", 2), loop.compiled("gradient", 2)
    _, grad = gradient.rows(theta, x0, c, _w(loop))
    grad = grad.ravel()

    def f(th: np.ndarray) -> float:
        return float(forward.rows(th, x0, c, _w(loop))[0].ravel()[0])

    v = np.random.default_rng(3).standard_normal(theta.size)
    v /= np.linalg.norm(v)
    eps = 1e-6
    assert (f(theta + eps * v) - f(theta - eps * v)) / (2 * eps) == pytest.approx(
        float(grad @ v), rel=1e-5)
    for i in (0, theta.size // 2, theta.size - 1):
        e = np.zeros(theta.size)
        e[i] = eps
        assert (f(theta + e) - f(theta - e)) / (2 * eps) == pytest.approx(
            grad[i], rel=1e-4, abs=1e-8 * np.abs(grad).max())
    return forward


def test_residual_gradient_and_environment(residual_loop):
    """The residual policy's gradient against central differences (random direction and
    single coordinates), and its episodes in the graph against the environments'."""
    loop = residual_loop
    theta = _theta(loop, 2)
    theta[loop.arch.slices()[-1][1]] = 0.0  # changes of both signs (not every muscle off)
    forward = _gradient_matches_central_differences(loop, theta)
    options = loop.sample(np.random.default_rng(5), 2)
    x0, c = loop.instances(options)
    _, _, s_end = forward.rows(theta, x0, c, _w(loop))
    policy = TrainedPolicy(ELBOW, dict(SHORT), loop.task, "reach", MLPPolicy(loop.arch, theta),
                           algo="apg")
    trajs = rollout(policy, options)
    assert np.ptp(trajs[0].u) > 1e-2  # excitations that vary
    np.testing.assert_allclose(s_end[:, : loop.model.nx], [t.x[-1] for t in trajs], rtol=0,
                               atol=1e-5)


def test_residual_run_loads_and_refusals(tmp_path):
    """A residual run stores and reloads its residual indices; ``--init-from`` refuses it,
    as do the hold start and the sigmoid map with a residual output, before any work."""
    hp = {**TINY, "n_iterations": 2, "policy_output": "residual"}
    run = train(ELBOW, algo="apg", out=tmp_path / "res", seed=1, hp=hp, progress=False,
                **SHORT)
    arch = load_policy(run).model.arch
    assert arch.residual == (2, 3) and arch.n_act == 2
    with pytest.raises(brachium.errors.ParameterError, match="residual"):
        train(ELBOW, algo="ppo", out=tmp_path / "ppo", timesteps=128, init_from=run,
              progress=False, action_map="linear", **SHORT)
    assert not (tmp_path / "ppo").exists()
    with pytest.raises(brachium.errors.ParameterError, match="initial_policy='hold'"):
        plan(ELBOW, hp={"policy_output": "residual", "initial_policy": "hold"})
    with pytest.raises(brachium.errors.ParameterError, match="action_map='sigmoid'"):
        train(ELBOW, algo="apg", out=tmp_path / "sig", hp=hp, progress=False,
              action_map="sigmoid", **SHORT)
    assert not (tmp_path / "sig").exists()
    with pytest.raises(brachium.errors.UnknownOptionError, match="policy_output"):
        plan(ELBOW, hp={"policy_output": "rates"})


#: the environment a rate policy acts in: the held excitations observed
RATE_ENV = {**SHORT, "observe_excitation": True}


@pytest.fixture(scope="module")
def rate_loop() -> ClosedLoop:
    # a floor far below every start activation that is not 0: the hold is exact to 1e-12
    return ClosedLoop(make_config("reach", **RATE_ENV), hidden=(6,), rate=(0.5, 1e-13))


def test_rate_policy_holds_at_zero_change(rate_loop):
    """``policy_output: rate`` with the last layer at zero: at t = 0 the excitation is the
    observed activation, later the observed previous excitation (to 1e-12, numpy); along the
    graph's episode the excitations stay at the start's activations and the arm at its start
    (the start states hold the posture); δ = ±1 moves the excitation's logit by ±s."""
    from brachium.rl.apg.policy import rate_excitation, zero_residual

    loop = rate_loop
    model, rt = loop.model, loop.arch.rate
    act = [2 * len(model.coordinates) + j for j in range(len(model.activation_states))]
    prev = [act[-1] + 1 + j for j in range(len(loop.muscles))]
    assert rt.start == tuple(act) and rt.previous == tuple(prev) and rt.time == loop.n_obs - 1
    theta = zero_residual(loop.arch, initial_parameters(loop.arch, np.random.default_rng(0)))
    x0, c = loop.instances(loop.sample(np.random.default_rng(4), 6))
    obs = np.array([np.asarray(loop.observation(loop._start_outputs(x, cc), cc, 0.0)).ravel()
                    for x, cc in zip(x0, c, strict=True)])
    u = (forward_numpy(loop.arch, theta, obs) + 1) / 2
    a0 = x0[:, list(model.activation_states)]
    assert (a0 == 0).any() and (a0 > 0.005).any()  # an inactive and an active muscle
    np.testing.assert_allclose(u, np.maximum(a0, 1e-13), rtol=0, atol=1e-12)
    later = obs.copy()
    later[:, rt.time] = 0.3
    later[:, prev] = np.random.default_rng(1).uniform(0.0, 0.6, (len(obs), len(prev)))
    u = (forward_numpy(loop.arch, theta, later) + 1) / 2
    np.testing.assert_allclose(u, np.maximum(later[:, prev], 1e-13), rtol=0, atol=1e-12)
    _, _, s_end = loop.compiled("forward", 6).rows(theta, x0, c, _w(loop))
    u_end = s_end[:, slice(*loop._layout["u"])][:, list(loop.muscles)]
    np.testing.assert_allclose(u_end, np.maximum(a0, 1e-13), rtol=0, atol=1e-12)
    np.testing.assert_allclose(s_end[:, : model.nx], x0, rtol=0, atol=1e-10)
    r = np.array([1e-3, 0.05, 0.5, 0.9])
    logit = lambda v: np.log(v / (1 - v))  # noqa: E731
    for d in (-1.0, 0.4, 1.0):
        v = rate_excitation(np.full(4, d), r, r, np.ones(4), 0.5, 1e-13)
        np.testing.assert_allclose(logit(v) - logit(r), 0.5 * d, rtol=1e-9)


def test_rate_gradient_and_environment(rate_loop):
    """The rate policy's gradient against central differences (random direction and single
    coordinates), and its episodes in the graph against the environments' (which observe
    the held excitations)."""
    loop = ClosedLoop(rate_loop.config, hidden=(6,), rate=(0.5, 1e-3))
    theta = _theta(loop, 2)
    theta[loop.arch.slices()[-1][1]] = 0.0  # changes of both signs
    forward = _gradient_matches_central_differences(loop, theta)
    options = loop.sample(np.random.default_rng(5), 3)
    x0, c = loop.instances(options)
    _, _, s_end = forward.rows(theta, x0[:2], c[:2], _w(loop))
    policy = TrainedPolicy(ELBOW, dict(RATE_ENV), loop.task, "reach",
                           MLPPolicy(loop.arch, theta), algo="apg")
    trajs = rollout(policy, options[:2])
    assert np.ptp(trajs[0].u) > 1e-2  # excitations that vary
    # a ramp, not a jump: no step changes an excitation's odds by more than e^s
    u = np.clip(trajs[0].u[:, list(loop.muscles)], 1e-3, 1 - 1e-3)
    assert np.abs(np.diff(np.log(u / (1 - u)), axis=0)).max() <= 0.5 + 1e-4
    # the environments observe the previous excitation in float32, and the rate policy
    # builds on it step after step (an integrator), so the rounding accumulates: 1.4e-5 rad/s
    # on a 3 rad/s swing after 20 steps, against 1e-5 for the plain output
    np.testing.assert_allclose(s_end[:, : loop.model.nx], [t.x[-1] for t in trajs], rtol=0,
                               atol=4e-5)
    from brachium.rl.batch import Batch

    batch = Batch(loop.config, 3)
    batch.reset_rows(np.arange(3), [np.random.default_rng(0)] * 3, options)
    obs = np.array([np.asarray(loop.observation(loop._start_outputs(x, cc), cc, 0.0)).ravel()
                    for x, cc in zip(x0, c, strict=True)])
    np.testing.assert_allclose(obs, batch.observe(np.arange(3)), rtol=0, atol=1e-6)


def test_rate_run_loads_and_refusals(tmp_path):
    """A rate run records observe_excitation in its environment options and reloads its
    rate output; ``--init-from`` refuses it, as do an environment without the observed
    excitations, the hold start, the sigmoid map and a rate_step out of range, before any
    work."""
    hp = {**TINY, "n_iterations": 2, "policy_output": "rate", "rate_step": 0.7}
    run = train(ELBOW, algo="apg", out=tmp_path / "rate", seed=1, hp=hp, progress=False,
                **SHORT)
    policy = load_policy(run)
    assert policy.env_options["observe_excitation"] is True
    rt = policy.model.arch.rate
    assert rt is not None and rt.step == 0.7 and rt.previous == (4, 5) and rt.time == 8
    with pytest.raises(brachium.errors.ParameterError, match="rate"):
        train(ELBOW, algo="ppo", out=tmp_path / "ppo", timesteps=128, init_from=run,
              progress=False, action_map="linear", **SHORT)
    assert not (tmp_path / "ppo").exists()
    with pytest.raises(brachium.errors.ParameterError, match="observe_excitation"):
        plan(ELBOW, hp=hp, observe_excitation=False)
    with pytest.raises(brachium.errors.ParameterError, match="observe_excitation"):
        ClosedLoop(make_config("reach", **SHORT), hidden=(6,), rate=(0.5, 1e-3))
    with pytest.raises(brachium.errors.ParameterError, match="initial_policy='hold'"):
        plan(ELBOW, hp={"policy_output": "rate", "initial_policy": "hold"})
    with pytest.raises(brachium.errors.ParameterError, match="rate_step"):
        plan(ELBOW, hp={"policy_output": "rate", "rate_step": 0})
    with pytest.raises(brachium.errors.ParameterError, match="action_map='sigmoid'"):
        train(ELBOW, algo="apg", out=tmp_path / "sig", hp=hp, progress=False,
              action_map="sigmoid", **SHORT)
    assert not (tmp_path / "sig").exists()
    with pytest.raises(brachium.errors.ParameterError, match="observe_excitation"):
        make_config("reach", observe_excitation="yes")
    # the closed-loop runner (MPC comparisons, robustness) gives the policy the same
    # observation: its rollout equals the evaluation path's
    from brachium.control import closed_loop
    from brachium.control.controller import PolicyController

    options = [{"initial_deg": 40.0, "target_deg": 80.0}]
    ctrl = PolicyController(run)
    traj = closed_loop(ctrl, "reach", options, task_options=ctrl.task_options).trajectories[0]
    np.testing.assert_allclose(traj.x[-1], rollout(policy, options)[0].x[-1], rtol=0,
                               atol=1e-9)


def test_jerk_scale_is_the_task_with_a_larger_jerk_weight():
    """``jerk_scale_start``: the loss with the jerk's multiplier m equals the loss of the task
    whose jerk weight is m times larger (an independent graph), while the ``objective``
    output stays the task's own; the schedule runs from the start value to 1."""
    from brachium.rl.apg.training import hyperparameters, jerk_scale

    short = {"duration": 0.2, "jerk_weight": 1e-6, "final_rest_weight": 0.0}
    scaled = ClosedLoop(make_config("reach", **short), hidden=(6,), scaled_terms=("jerk",))
    heavy = ClosedLoop(make_config("reach", **{**short, "jerk_weight": 1e-5}), hidden=(6,))
    plain = ClosedLoop(make_config("reach", **short), hidden=(6,))
    theta = _theta(plain, 4)
    x0, c = plain.instances(plain.sample(np.random.default_rng(2), 3))
    f_scaled = scaled.compiled("forward", 3)
    loss10, ep10, _ = f_scaled.rows(theta, x0, c, np.array([0.1, 10.0]))
    loss1, _, _ = f_scaled.rows(theta, x0, c, np.array([0.1, 1.0]))
    loss_h, ep_h, _ = heavy.compiled("forward", 3).rows(theta, x0, c, np.atleast_1d(0.1))
    loss_p, ep_p, _ = plain.compiled("forward", 3).rows(theta, x0, c, np.atleast_1d(0.1))
    assert float(loss10[0, 0]) == pytest.approx(float(loss_h[0, 0]), rel=1e-10)
    np.testing.assert_allclose(ep10[:, 0], ep_h[:, 0], rtol=1e-10)  # per-episode losses
    assert float(loss1[0, 0]) == pytest.approx(float(loss_p[0, 0]), rel=1e-12)
    np.testing.assert_allclose(ep10[:, 1], ep_p[:, 1], rtol=1e-12)  # the task's objective
    assert float(loss10[0, 0]) > 1.05 * float(loss1[0, 0])  # the jerk matters here
    with pytest.raises(brachium.errors.ParameterError, match="running cost term"):
        ClosedLoop(make_config("reach", **short), hidden=(6,), scaled_terms=("jerks",))
    hp = hyperparameters(ELBOW, {"jerk_scale_start": 30.0, "n_iterations": 100,
                                 "anneal_fraction": 0.5})
    assert jerk_scale(hp, 0) == pytest.approx(30.0)
    assert jerk_scale(hp, 25) == pytest.approx(30.0**0.5)
    assert jerk_scale(hp, 50) == jerk_scale(hp, 99) == pytest.approx(1.0)
    assert jerk_scale(hyperparameters(ELBOW), 0) == 1.0


def test_ramp_in_starts_at_rest_and_has_the_gradient(tmp_path):
    """``start_ramp_s``: whatever the parameters, the first excitation is the observed
    activation (to 1e-12) and then approaches the plain output as 1 − e^(−t/τ); the gradient
    equals central differences and the graph's episodes the environments'; a run reloads
    its ramp and ``--init-from`` refuses it."""
    from brachium.rl.apg.policy import ramp_excitation

    loop = ClosedLoop(make_config("reach", **SHORT), hidden=(6,), ramp_s=0.05)
    plain = ClosedLoop(make_config("reach", **SHORT), hidden=(6,))
    rp = loop.arch.ramp
    assert rp.start == (2, 3) and rp.time == loop.n_obs - 1 and rp.tau == pytest.approx(0.25)
    theta = _theta(loop, 2)
    x0, c = loop.instances(loop.sample(np.random.default_rng(4), 5))
    obs = np.array([np.asarray(loop.observation(loop._start_outputs(x, cc), cc, 0.0)).ravel()
                    for x, cc in zip(x0, c, strict=True)])
    u0 = (forward_numpy(loop.arch, theta, obs) + 1) / 2
    np.testing.assert_allclose(u0, x0[:, list(loop.model.activation_states)], rtol=0,
                               atol=1e-12)
    later = obs.copy()
    later[:, rp.time] = 0.5  # 0.1 s = 2 tau
    pi = (forward_numpy(plain.arch, theta, later) + 1) / 2
    a = later[:, list(rp.start)]
    np.testing.assert_allclose((forward_numpy(loop.arch, theta, later) + 1) / 2,
                               a + (1 - np.exp(-2.0)) * (pi - a), rtol=0, atol=1e-12)
    assert ramp_excitation(0.7, 0.1, 1e9, 0.25) == pytest.approx(0.7)
    forward = _gradient_matches_central_differences(loop, theta)
    options = loop.sample(np.random.default_rng(5), 2)
    x0, c = loop.instances(options)
    _, _, s_end = forward.rows(theta, x0, c, _w(loop))
    policy = TrainedPolicy(ELBOW, dict(SHORT), loop.task, "reach", MLPPolicy(loop.arch, theta),
                           algo="apg")
    np.testing.assert_allclose(s_end[:, : loop.model.nx],
                               [t.x[-1] for t in rollout(policy, options)], rtol=0, atol=1e-5)
    hp = {**TINY, "n_iterations": 2, "start_ramp_s": 0.05, "start_ramp_spread": 0.0,
          "initial_policy": "hold"}  # the fixed pace (the entry learns it)
    run = train(ELBOW, algo="apg", out=tmp_path / "ramp", seed=1, hp=hp, progress=False,
                **SHORT)
    assert load_policy(run).model.arch.ramp == rp
    with pytest.raises(brachium.errors.ParameterError, match="ramp-in"):
        train(ELBOW, algo="ppo", out=tmp_path / "ppo", timesteps=128, init_from=run,
              progress=False, action_map="linear", **SHORT)
    assert not (tmp_path / "ppo").exists()
    with pytest.raises(brachium.errors.ParameterError, match="start_ramp_s"):
        plan(ELBOW, hp={"start_ramp_s": -1})
    with pytest.raises(brachium.errors.ParameterError, match="start_ramp_s"):
        plan(ELBOW, hp={"policy_output": "rate", "start_ramp_s": 0.1})
    # the ElbowReach-v0 entry ships the ramp-in; null turns it off, and the outputs that
    # start from a zero change leave the file's out
    assert plan(ELBOW)["hyperparameters"]["start_ramp_s"] == 0.1
    assert "start_ramp_s" not in plan(ELBOW, hp={"policy_output": "rate"})["hyperparameters"]
    assert ClosedLoop(make_config("reach", **SHORT), hidden=(6,), ramp_s=None).arch.ramp is None


def test_a_learnt_ramp_pace_is_tau_at_zero_and_has_the_gradient(tmp_path):
    """``start_ramp_spread``: the pace's parameters (after the MLP's) at zero give the plain
    ramp-in to the bit; away from zero each muscle's τ_i = τ e^(s tanh(c_i + v_i · o))
    (computed here independently), the first excitation is still the observed activation,
    the graph's gradient with respect to the pace's parameters equals central differences,
    and a trained run reloads its pace."""
    loop = ClosedLoop(make_config("reach", **SHORT), hidden=(6,), ramp_s=0.05, ramp_spread=1.5)
    fixed = ClosedLoop(make_config("reach", **SHORT), hidden=(6,), ramp_s=0.05)
    arch, rp = loop.arch, loop.arch.ramp
    assert arch.n_params == fixed.arch.n_params + arch.n_act * (arch.n_obs + 1)
    theta = np.concatenate([_theta(fixed, 2), np.zeros(arch.n_params - fixed.arch.n_params)])
    x0, c = loop.instances(loop.sample(np.random.default_rng(4), 5))
    obs = np.array([np.asarray(loop.observation(loop._start_outputs(x, cc), cc, 0.0)).ravel()
                    for x, cc in zip(x0, c, strict=True)])
    later = obs.copy()
    later[:, rp.time] = 0.5
    np.testing.assert_array_equal(forward_numpy(arch, theta, later),
                                  forward_numpy(fixed.arch, theta[:fixed.arch.n_mlp], later))
    rng = np.random.default_rng(7)
    theta[fixed.arch.n_params:] = rng.normal(0, 0.5, arch.n_params - fixed.arch.n_params)
    u0 = (forward_numpy(arch, theta, obs) + 1) / 2
    np.testing.assert_allclose(u0, x0[:, list(loop.model.activation_states)], rtol=0,
                               atol=1e-12)
    vs, cs = arch.ramp_slices()
    V = theta[vs].reshape((arch.n_act, arch.n_obs), order="F")
    tau_i = rp.tau * np.exp(1.5 * np.tanh(later @ V.T + theta[cs]))
    assert np.ptp(tau_i) > 0.1 * rp.tau  # the pace differs between muscles and rows
    plain = dataclasses.replace(fixed.arch, ramp=None)
    pi = (forward_numpy(plain, theta[:plain.n_params], later) + 1) / 2
    a = later[:, list(rp.start)]
    np.testing.assert_allclose((forward_numpy(arch, theta, later) + 1) / 2,
                               a + (1 - np.exp(-0.5 / tau_i)) * (pi - a), rtol=0, atol=1e-12)
    # the last coordinate checked is the pace's (c of the last muscle)
    forward = _gradient_matches_central_differences(loop, theta)
    _, grad = loop.compiled("gradient", 2).rows(theta, x0[:2], c[:2], _w(loop))
    assert np.abs(grad.ravel()[fixed.arch.n_params:]).max() > 1e-8  # the pace moves the loss
    # the graph's episodes are the environments' under the learnt pace
    options = loop.sample(np.random.default_rng(5), 2)
    x0, c = loop.instances(options)
    _, _, s_end = forward.rows(theta, x0, c, _w(loop))
    policy = TrainedPolicy(ELBOW, dict(SHORT), loop.task, "reach", MLPPolicy(arch, theta),
                           algo="apg")
    np.testing.assert_allclose(s_end[:, : loop.model.nx],
                               [t.x[-1] for t in rollout(policy, options)], rtol=0, atol=1e-5)
    hp = {**TINY, "n_iterations": 2, "start_ramp_s": 0.05, "start_ramp_spread": 1.5,
          "initial_policy": "hold"}
    run = train(ELBOW, algo="apg", out=tmp_path / "pace", seed=1, hp=hp, progress=False,
                **SHORT)
    loaded = load_policy(run).model
    assert loaded.arch.ramp == rp and loaded.theta.shape == (arch.n_params,)
    assert np.any(loaded.theta[fixed.arch.n_params:] != 0)  # two Adam steps moved the pace
    with pytest.raises(brachium.errors.ParameterError, match="start_ramp_spread"):
        plan(ELBOW, hp={"start_ramp_spread": 6})
    with pytest.raises(brachium.errors.ParameterError, match="start_ramp_s"):
        plan(ELBOW, hp={"start_ramp_s": None, "start_ramp_spread": 1.0})
    with pytest.raises(brachium.errors.ParameterError, match="start_ramp_spread"):
        plan(ELBOW, hp={"policy_output": "residual", "start_ramp_spread": 1.0})
    # the file's pace goes with the file's ramp-in
    hp_off = plan(ELBOW, hp={"start_ramp_s": None})["hyperparameters"]
    assert "start_ramp_spread" not in hp_off and hp_off["start_ramp_s"] is None
