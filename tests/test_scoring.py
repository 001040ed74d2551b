"""The one scoring path: evaluate and compare give identical numbers for the same rollout, the
scored ``reached`` agrees with the environment's own dwell, and ``success`` is held at the end."""

from __future__ import annotations

import math

import numpy as np
import pytest

from brachium.compare.report import score
from brachium.tasks import FAMILIES
from brachium.tasks.metrics import DWELL_S, longest_dwell, trajectory_metrics
from brachium.trajectory import Trajectory

pytest.importorskip("gymnasium")


class _Constant:
    """A stand-in policy: the same action in every row and step."""

    env_id = "brachium/ElbowReach-v0"
    algo = "constant"

    def __init__(self, action: float) -> None:
        self.action = action
        self.env_options: dict = {}

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        return np.full((len(np.atleast_2d(obs)), 2), self.action, dtype=np.float32)


@pytest.fixture(scope="module")
def rollouts():
    """Rollouts from 60° at 10 % excitation in both muscles (u = (a + 1)/2), which settles
    the elbow at a rest angle: targets at the rest angle (held), 3° off it (inside the 5°
    band), at 100° (crossed on the way, not held at the end) and at 40° (never near)."""
    from brachium.rl.evaluation import rollout

    probe = rollout(_Constant(-0.8), [{"initial_deg": 60.0, "target_deg": 100.0}])[0]
    rest = math.degrees(probe["theta_elbow"][-1])
    targets = [rest, rest - 3.0, 100.0, 40.0]
    instances = [{"initial_deg": 60.0, "target_deg": float(t)} for t in targets]
    return instances, rollout(_Constant(-0.8), instances)


def test_evaluate_and_compare_score_a_rollout_identically(rollouts):
    from brachium.rl.evaluation import trajectory_metrics as rl_metrics

    instances, trajectories = rollouts
    env_task = FAMILIES["reach"].build(duration=1.0)  # the environment's task, any instance
    tasks = [FAMILIES["reach"].build(duration=1.0, **o) for o in instances]
    comparison = score(tasks, trajectories, trajectories, instances)
    for traj, scored in zip(trajectories, comparison.scores, strict=True):
        evaluated = rl_metrics(env_task, traj)
        assert set(evaluated) - {"return"} == set(scored.candidate)
        for key, value in scored.candidate.items():
            same = evaluated[key] == value or (math.isnan(value) and math.isnan(evaluated[key]))
            assert same, key


def test_success_is_held_at_the_end_and_reached_agrees_with_the_env_dwell(rollouts):
    _, trajectories = rollouts
    task = FAMILIES["reach"].build(duration=1.0)
    scored = [trajectory_metrics(task, traj) for traj in trajectories]
    assert [m["success"] for m in scored] == [1.0, 1.0, 0.0, 0.0]
    assert scored[0]["reached"] == scored[1]["reached"] == 1.0 and scored[3]["reached"] == 0.0
    # two implementations of the dwell: the environment's step counter and the scoring's
    assert [traj.metadata["is_success"] for traj in trajectories] == \
        [m["reached"] == 1.0 for m in scored]
    assert scored[0]["final_angle_error_deg"] < 0.01
    assert scored[1]["final_angle_error_deg"] == pytest.approx(3.0, abs=0.01)
    assert scored[2]["time_to_target_s"] < 0.9  # crossed the band on the way
    assert scored[2]["final_angle_error_deg"] > 5.0


def test_reached_needs_the_dwell_and_success_the_final_sample():
    task = FAMILIES["reach"].build(initial_deg=60.0, target_deg=100.0, duration=1.0)
    model = task.model
    t = np.linspace(0.0, 1.0, 101)  # 10 ms samples
    theta = np.full_like(t, math.radians(60.0))
    theta[40:52] = math.radians(101.0)  # 12 samples in the band (0.12 s), then away
    x = np.zeros((len(t), model.nx))
    x[:, model.state_index("theta_elbow")] = theta
    u, y = np.zeros((len(t), model.nu)), np.zeros((len(t), len(model.outputs)))
    traj = Trajectory(t, x, u, y, model.states, model.controls, model.outputs)
    m = trajectory_metrics(task, traj)
    assert m["reached"] == 1.0 and m["success"] == 0.0
    assert m["time_to_target_s"] == pytest.approx(0.40)
    x[49:52, model.state_index("theta_elbow")] = math.radians(60.0)  # 9 samples: 0.09 s
    m = trajectory_metrics(task, Trajectory(t, x, traj.u, traj.y, model.states, model.controls,
                                            model.outputs))
    assert m["reached"] == 0.0


def test_longest_dwell_counts_each_sample_as_one_interval():
    t = np.arange(20) * 0.01
    inside = np.zeros(20, dtype=bool)
    inside[3:13] = True  # 10 samples
    inside[15:20] = True  # 5 samples, to the end
    assert longest_dwell(t, inside) == pytest.approx(DWELL_S)
    assert longest_dwell(t, np.zeros(20, dtype=bool)) == 0.0
