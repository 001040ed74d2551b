"""The learning curve of held at the end (brachium.rl.held_curve): the points a training run
records against an independent evaluation of its saved policy, and the transitions to a
level read from a curve."""

from __future__ import annotations

import numpy as np
import pytest

from brachium.errors import ParameterError
from brachium.rl import load_policy, rollout, train
from brachium.rl.held_curve import HeldCurve, transitions_to
from brachium.rl.training import plan
from brachium.tasks import metrics as scoring

ELBOW = "brachium/ElbowReach-v0"
SHORT = {"duration": 0.2, "jerk_weight": 0.0, "final_rest_weight": 0.0}


def test_transitions_to_a_level():
    """The first point at the level, and the first from which every later one is at it."""
    curve = [{"timesteps": s, "held": h} for s, h in
             ((0, 0.1), (10, 0.92), (20, 0.85), (30, 0.9), (40, 0.97))]
    assert transitions_to(curve, 0.9) == {"first": 10, "sustained": 30}
    assert transitions_to(curve, 0.95) == {"first": 40, "sustained": 40}
    assert transitions_to(curve, 0.99) == {"first": None, "sustained": None}
    assert transitions_to(curve[:3], 0.9) == {"first": 10, "sustained": None}
    assert transitions_to(curve, 0.05) == {"first": 0, "sustained": 0}
    with pytest.raises(ParameterError, match="level must lie in"):
        transitions_to(curve, 1.5)
    with pytest.raises(ParameterError, match="not ordered"):
        transitions_to(curve[::-1], 0.9)
    with pytest.raises(ParameterError, match="at least one point"):
        transitions_to([], 0.9)


def test_curve_points_equal_an_evaluation_of_the_saved_policy(tmp_path):
    """A short PPO run with the callback: points before the first update, every 128
    transitions and at the end; the last point's held rate, reached rate and median final
    distance equal those of the saved run's policy (loaded from disk, with its frozen
    VecNormalize statistics) rolled out on the same instances and scored by the one scoring
    path."""
    options = plan(ELBOW, algo="ppo", n_envs=2, **SHORT)["env_options"]
    curve = HeldCurve(ELBOW, options, episodes=6, seed=3, every=128)
    run = train(ELBOW, algo="ppo", out=tmp_path / "ppo", seed=0, timesteps=256, n_envs=2,
                hp={"n_steps": 64, "batch_size": 64, "n_epochs": 2}, progress=False,
                callback=curve, **SHORT)
    assert [p["timesteps"] for p in curve.points] == [0, 128, 256]
    policy = load_policy(run)
    trajectories = rollout(policy, curve._instances)
    figures = [scoring.target_figures(policy.task, t) for t in trajectories]
    final = [scoring.target_distance(policy.task, t)[-1] for t in trajectories]
    last = curve.points[-1]
    assert last["held"] == pytest.approx(np.mean([f["success"] for f in figures]))
    assert last["reached"] == pytest.approx(np.mean([f["reached"] for f in figures]))
    assert last["final_distance"] == pytest.approx(float(np.median(final)), rel=1e-6)
    assert 0.0 < last["final_distance"] < np.pi  # a distance in rad, not a flag
    # the policy moved between the first and last points (the curve is not one policy's)
    assert curve.points[0]["final_distance"] != pytest.approx(last["final_distance"],
                                                              rel=1e-9)


def test_refuses_a_tracking_task_and_bad_counts():
    with pytest.raises(ParameterError, match="tracking task"):
        HeldCurve("brachium/ArmCircle-v0", {})
    with pytest.raises(ParameterError, match="every"):
        HeldCurve(ELBOW, SHORT, every=0)
    with pytest.raises(ParameterError, match="episodes"):
        HeldCurve(ELBOW, SHORT, episodes=0)
