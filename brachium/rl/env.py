"""Gymnasium environments on the compiled models: one task family per environment.

``TaskEnv(family, **options)`` is a single episode on a :class:`brachium.rl.core.Batch` of one
row; the registered ids (``brachium/ElbowReach-v0``, ``brachium/ArmReach-v0``,
``brachium/ArmCircle-v0``) are TaskEnvs with a family and defaults. Options use the task's own
names (``initial_deg``, ``target_deg``, ``duration``, ``phase``, ``start``, ``end``, weights,
``exo_joint``, ``exo_gain``, ``exo_delay``): an instance option given is fixed, one left out is
drawn from the seeded generator at every reset; plus ``action_mode``, ``reward``,
``control_dt``, ``substep_dt`` and ``terminate_on_success``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from brachium.rl.core import LEVELS, Batch, make_config

#: bound of the observation box (observations are of order one; a diverged state exceeds it)
OBS_BOUND = 1000.0


def action_space(batch: Batch) -> spaces.Space:
    """The action space of the batch's action mode (one row)."""
    n = len(batch.muscles)
    mode = batch.config.action_mode
    if mode == "continuous":
        return spaces.Box(-1.0, 1.0, (n,), dtype=np.float32)
    if mode == "levels":
        return spaces.MultiDiscrete([LEVELS] * n)
    return spaces.Discrete(1 + 2 * n)


def observation_space(batch: Batch) -> spaces.Box:
    """The observation space (one row): floats of order one, bounded by ±OBS_BOUND."""
    return spaces.Box(-OBS_BOUND, OBS_BOUND, (batch.n_observations,), dtype=np.float32)


class TaskEnv(gym.Env):
    """One episode of a task family on the compiled model (see the module docstring).

    ``reset`` returns ``info["instance"]`` (the instance options drawn); ``step`` returns in
    ``info`` every reward term of the step (``cost_<term>``: weight × the term's integral over
    the interval; ``distance`` to the target; ``tracking_error_m``) and, at the end of an
    episode, ``is_success``. Time limit → ``truncated``; leaving the joint range, a
    non-finite state or (by default) success → ``terminated``.
    """

    metadata = {"render_modes": []}  # noqa: RUF012 - gymnasium's contract

    def __init__(self, family: str = "reach", render_mode: str | None = None,
                 backend: str = "auto", **options: Any) -> None:
        self.config = make_config(family, **options)
        self.batch = Batch(self.config, 1, backend)
        self.action_space = action_space(self.batch)
        self.observation_space = observation_space(self.batch)
        self.render_mode = render_mode
        self.metadata = {"render_modes": [], "render_fps": round(1 / self.config.control_dt)}

    @property
    def task(self) -> Any:
        """The task (one instance; its structure is shared by every episode)."""
        return self.batch.task

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.batch.reset_rows(np.array([0]), [self.np_random], [options])
        return self.batch.observe(np.array([0]))[0], {"instance": dict(self.batch.instances[0])}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, infos = self.batch.step(np.asarray(action)[None])
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), infos[0]
