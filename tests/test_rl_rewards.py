"""The ``ocp`` reward: its return on the OCP's optimum is minus the OCP's objective, its
final-state terms, and its potential-based shaping telescoping to −Φ(s_0) (Ng et al. 1999)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import brachium.rl  # noqa: F401 - registers the environments
from brachium import ocp, tasks
from brachium.errors import ParameterError
from brachium.rl.config import make_config
from brachium.rl.rewards import FAILURE_PENALTY, HOLD_BONUS, TERMINAL_WEIGHT

REACH = {"initial_deg": 45, "target_deg": 110, "duration": 0.3}


def test_the_return_of_the_replayed_optimum_is_minus_the_ocp_objective():
    """Multiple shooting with the environment's own RK4 substeps: the ``ocp`` reward's episode
    sum (without shaping) on the optimal excitations is −J* + HOLD_BONUS (the optimum ends in
    the band with no final-state error), J* the OCP's objective with its terminal cost."""
    task = tasks.reach(**REACH)
    sol = ocp.solve(task, ocp.transcription("multiple-shooting", 30, substeps=10))
    assert sol.success
    env = gym.make("brachium/ElbowReach-v0", reward="ocp", shaping_weight=0.0, **REACH)
    env.reset(seed=0)
    total, done = 0.0, False
    for k in range(30):
        assert not done
        _, reward, terminated, truncated, _ = env.step(2 * sol.trajectory.u[k] - 1)
        total += reward
        done = terminated or truncated
    # the whole horizon (no termination on success), ended as a termination at T
    assert terminated and not truncated
    assert any(t.terminal is not None for t in task.terms)  # the final rest is in J*
    assert total == pytest.approx(-sol.objective + HOLD_BONUS, abs=1e-3 * sol.objective)


def test_final_state_terms_of_an_episode_that_misses_the_target():
    """With zero excitation the elbow stays far from the target: the return is minus the
    running cost, ln(1 + the terminal cost) and TERMINAL_WEIGHT × E_T of the final state, no
    bonus."""
    env = gym.make("brachium/ElbowReach-v0", reward="ocp", shaping_weight=0.0, **REACH)
    env.reset(seed=0)
    batch = env.unwrapped.batch
    total, running = 0.0, 0.0
    for _ in range(30):
        _, reward, terminated, truncated, info = env.step(-np.ones(2))
        total += reward
        running += info["running_cost"]
    assert terminated and not truncated
    x = batch.x[0]
    m = batch.model
    error = (x[m.state_index("theta_elbow")] - math.radians(110)) / math.radians(5)
    speed = x[m.state_index("omega_elbow")] / 1.57
    terminal = sum(t.weight * float(t.terminal(x, batch.p0, batch.c[0]))
                   for t in batch.task.terms if t.terminal is not None)
    assert abs(error) > 1  # outside the band
    expected = -running - math.log1p(terminal) - TERMINAL_WEIGHT * (error**2 + speed**2)
    assert total == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("gamma", [0.99, 0.9])
def test_shaping_telescopes_to_minus_the_initial_potential(gamma):
    """F = γΦ(s') − Φ(s) with Φ = −w d / scale per step (the difference of the rewards with
    and without shaping on the same actions), Φ = 0 at the end: the discounted sum over an
    episode is −Φ(s_0) whatever the actions."""
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1, 1, (30, 2))
    rewards, distances = {}, []
    for weight in (0.0, 2.0):
        env = gym.make("brachium/ElbowReach-v0", reward="ocp", shaping_weight=weight,
                       discount=gamma, **REACH)
        obs, _ = env.reset(seed=0)
        d = [abs(obs[5])]
        rewards[weight] = []
        for a in actions:
            obs, reward, terminated, truncated, _ = env.step(a)
            rewards[weight].append(reward)
            d.append(abs(float(env.unwrapped.batch.x[0, 0]) - math.radians(110)))
            if terminated or truncated:
                break
        distances = d
    shaped = np.array(rewards[2.0]) - np.array(rewards[0.0])
    phi = -2.0 * np.array(distances)  # scale 1 rad
    phi[-1] = 0.0  # the episode ended
    assert len(shaped) == 30
    np.testing.assert_allclose(shaped, gamma * phi[1:] - phi[:-1], atol=1e-6)
    discounts = gamma ** np.arange(len(shaped))
    assert float(discounts @ shaped) == pytest.approx(-phi[0], abs=1e-6)
    assert abs(phi[0]) > 0.1  # the test has something to telescope


def test_a_failure_pays_the_final_state_terms_where_it_ends():
    """Leaving the joint range ends the episode: FAILURE_PENALTY plus the final-state terms
    at that state, so that ending early never beats paying them at the horizon."""
    env = gym.make("brachium/ElbowReach-v0", reward="ocp", shaping_weight=0.0,
                   initial_deg=120, target_deg=110, duration=1.0)
    env.reset(seed=0)
    batch = env.unwrapped.batch
    for _ in range(100):
        _, reward, terminated, truncated, info = env.step(np.array([1.0, -1.0]))
        if terminated or truncated:
            break
    assert terminated and env.unwrapped.batch.k[0] < 100, "full biceps leaves the range"
    x, m = batch.x[0], batch.model
    e = (x[m.state_index("theta_elbow")] - math.radians(110)) / math.radians(5)
    s = x[m.state_index("omega_elbow")] / 1.57
    terminal = sum(t.weight * float(t.terminal(x, batch.p0, batch.c[0]))
                   for t in batch.task.terms if t.terminal is not None)
    expected = -info["running_cost"] - math.log1p(terminal) - TERMINAL_WEIGHT * (e**2 + s**2) \
        - FAILURE_PENALTY
    assert reward == pytest.approx(expected, rel=1e-9)


def test_ocp_reward_options():
    assert make_config("reach", reward="ocp").terminate_on_success is False
    assert make_config("reach").terminate_on_success is True
    assert make_config("reach", reward="ocp", terminate_on_success=True).terminate_on_success
    with pytest.raises(ParameterError, match=r"discount must lie in \[0.0, 1.0\], got 1.5"):
        make_config("reach", reward="ocp", discount=1.5)
    with pytest.raises(ParameterError, match="shaping_weight must lie in"):
        make_config("reach", reward="ocp", shaping_weight=-1)


@pytest.mark.parametrize("action_map", ["linear", "sigmoid"])
def test_demonstration_actions_invert_the_action_map(action_map):
    """The behaviour-cloning action of an excitation gives that excitation back through the
    environment's own map (inside the map's range)."""
    from brachium.rl.imitation import continuous_action

    env = gym.make("brachium/ElbowReach-v0", action_map=action_map, **REACH)
    env.reset(seed=0)
    u = np.array([0.013, 0.6])
    env.step(continuous_action(u, action_map))
    m = env.unwrapped.batch.model
    np.testing.assert_allclose(env.unwrapped.batch.u[0, list(m.muscle_controls)], u,
                               rtol=1e-9)
