"""The VecEnv's auto-resets drawn ahead (brachium.rl.batch.Batch.auto_reset_rows) give the
instances of one reset at a time, also across reset(), new seeds and reset options."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv

import brachium.rl  # noqa: F401 - registers the environments
from brachium.rl import make_vec_env


def _steps(vec, dummy, n: int, count: int) -> None:
    for _ in range(count):
        actions = np.array([vec.action_space.sample() for _ in range(n)])
        o1, r1, d1, _ = vec.step(actions)
        o2, r2, d2, _ = dummy.step(actions)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2)


def test_lookahead_resets_equal_one_reset_at_a_time() -> None:
    n, short = 3, {"duration": 0.05}  # 5-step episodes: the lookahead is used and refilled
    vec = make_vec_env("brachium/ArmReach-v0", n, seed=4, **short)
    dummy = DummyVecEnv([lambda: gym.make("brachium/ArmReach-v0", **short) for _ in range(n)])
    dummy.seed(4)
    assert np.array_equal(vec.reset(), dummy.reset())
    vec.action_space.seed(1)
    _steps(vec, dummy, n, 26)
    assert sum(len(a) for a in vec.batch._ahead) > 0  # episodes are held ahead
    # a reset without a new seed continues each row's generator where one at a time would
    assert np.array_equal(vec.reset(), dummy.reset())
    _steps(vec, dummy, n, 12)
    # a new seed, and a reset with options (fixed keys are not drawn)
    vec.seed(9)
    dummy.seed(9)
    assert np.array_equal(vec.reset(), dummy.reset())
    _steps(vec, dummy, n, 7)
    options = {"end": (0.35, -0.2)}
    vec.set_options(options)
    dummy.set_options(options)
    first = vec.reset()
    assert np.array_equal(first, dummy.reset())
    assert all(info["instance"]["end"] == (0.35, -0.2) for info in vec.reset_infos)
    _steps(vec, dummy, n, 11)


def test_single_env_resets_drawn_ahead_are_those_of_its_generator() -> None:
    from brachium.tasks import FAMILIES

    env = gym.make("brachium/ArmReach-v0", end=(0.3, -0.3))
    model = env.unwrapped.task.model
    family = FAMILIES["point-to-point"]
    got = [env.reset(seed=3)[1]["instance"]] + [env.reset()[1]["instance"] for _ in range(20)]
    options = {"start": (0.25, -0.35)}
    got.append(env.reset(options=options)[1]["instance"])  # the draws ahead given back
    got += [env.reset()[1]["instance"] for _ in range(3)]
    rng = gym.utils.seeding.np_random(3)[0]
    fixed = {"end": (0.3, -0.3)}
    expected = [family.sample(rng, model, fixed) for _ in range(21)]
    expected.append(family.sample(rng, model, {**fixed, **options}))
    expected += [family.sample(rng, model, fixed) for _ in range(3)]
    assert got == expected
    # and the start state is the instance's own
    obs = env.reset(seed=5)[0]
    again = gym.make("brachium/ArmReach-v0", end=(0.3, -0.3))
    assert np.array_equal(obs, again.reset(seed=5)[0])
    for _ in range(5):
        a, b = env.reset()[0], again.unwrapped
        b.batch.reset_rows(b._row, [b.np_random], [None])  # one at a time
        assert np.array_equal(a, b.batch.obs[0])


def test_a_replaced_generator_voids_the_draws_ahead() -> None:
    env = gym.make("brachium/ElbowReach-v0")
    env.reset(seed=1)
    env.reset()  # draws ahead with the seeded generator
    env.unwrapped.np_random = np.random.default_rng(99)
    got = env.reset()[1]["instance"]
    from brachium.tasks import FAMILIES

    expected = FAMILIES["reach"].sample(np.random.default_rng(99), env.unwrapped.task.model, {})
    assert got == expected
