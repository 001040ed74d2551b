"""OCP solutions as teachers: demonstrations on the environment's grid replay exactly."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import brachium  # noqa: F401 - registers the environments
from brachium.compare.teacher import teacher_demonstrations
from brachium.errors import ParameterError


def test_teacher_demonstrations_replay_through_the_environment():
    demos = teacher_demonstrations("brachium/ElbowReach-v0", 2, seed=3, duration=0.3)
    assert len(demos) == 2
    assert demos[0].metadata["instance"] != demos[1].metadata["instance"]
    for demo in demos:
        assert len(demo.t) == 31 and demo.t[1] == pytest.approx(0.01)
        env = gym.make("brachium/ElbowReach-v0", duration=0.3, terminate_on_success=False,
                       **demo.metadata["instance"])
        env.reset(seed=0)
        batch = env.unwrapped.batch
        assert np.array_equal(batch.x[0], demo.x[0])
        worst = 0.0
        for k in range(30):
            env.step(2 * demo.u[k] - 1)
            worst = max(worst, float(np.max(np.abs(batch.x[0] - demo.x[k + 1]))))
        assert worst < 1e-4  # the solver's tolerance, not the integrator's (identical RK4)
        target = np.radians(demo.metadata["instance"]["target_deg"])
        assert demo["theta_elbow"][-1] == pytest.approx(target, abs=1e-6)


def test_teacher_count_checked():
    with pytest.raises(ParameterError, match="--teacher-ocp must be an integer >= 1"):
        teacher_demonstrations("brachium/ElbowReach-v0", 0)
