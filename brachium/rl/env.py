"""The base of the gymnasium environments: one episode of a task family on a one-row
:class:`brachium.rl.batch.Batch`, and the action and observation spaces of a batch.

The registered environments (:mod:`brachium.rl.environments`: ``ElbowReachEnv``,
``ArmReachEnv``, ``ArmCircleEnv``) are subclasses that name their id; the id's family and default
options are :data:`brachium.rl.ENVIRONMENTS`. Options use the task's own names (``initial_deg``,
``target_deg``, ``duration``, ``phase``, ``start``, ``end``, weights, ``exo_joint``,
``exo_gain``, ``exo_delay``): an instance option given is fixed, one left out is drawn from the
seeded generator at every reset; plus ``action_mode``, ``reward``, ``control_dt``,
``substep_dt`` and ``terminate_on_success``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from brachium.errors import require_extra
from brachium.rl.batch import Batch
from brachium.rl.config import LEVELS, make_config
from brachium.tasks import Task

gym = require_extra("gymnasium", "rl", feature="the brachium environments")

#: bound of the observation box (observations are of order one; a diverged state exceeds it)
OBS_BOUND = 1000.0


def action_space(batch: Batch) -> gym.spaces.Space:
    """The action space of the batch's action mode (one row)."""
    n = len(batch.muscles)
    mode = batch.config.action_mode
    if mode == "continuous":
        return gym.spaces.Box(-1.0, 1.0, (n,), dtype=np.float32)
    if mode == "levels":
        return gym.spaces.MultiDiscrete([LEVELS] * n)
    return gym.spaces.Discrete(1 + 2 * n)


def observation_space(batch: Batch) -> gym.spaces.Box:
    """The observation space (one row): floats of order one, bounded by ±OBS_BOUND."""
    return gym.spaces.Box(-OBS_BOUND, OBS_BOUND, (batch.n_observations,), dtype=np.float32)


class BrachiumEnv(gym.Env):
    """One episode of the task family of :attr:`env_id` on the compiled model.

    ``reset`` returns ``info["instance"]`` (the instance options drawn); ``step`` returns in
    ``info`` every reward term of the step (``cost_<term>``: weight × the term's integral over
    the interval; ``running_cost``; ``distance`` to the target; ``tracking_error_m``) and, at
    the end of an episode, ``is_success``. Time limit → ``truncated``; leaving the joint range,
    a non-finite state or (by default) success → ``terminated``.

    Args:
        render_mode: None (the environments do not render).
        backend: compile backend of the step function (``auto``, ``c``, ``casadi``).
        **options: the environment's options (see the module docstring), over the id's
            defaults.
    """

    #: the registered id (set by each subclass)
    env_id: ClassVar[str] = ""
    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, render_mode: str | None = None, backend: str = "auto",
                 **options: Any) -> None:
        from brachium.rl import ENVIRONMENTS

        family, defaults = ENVIRONMENTS[self.env_id]
        self.config = make_config(family, **{**defaults, **options})
        self.batch = Batch(self.config, 1, backend)
        self.action_space = action_space(self.batch)
        self.observation_space = observation_space(self.batch)
        self.render_mode = render_mode
        self.metadata = {"render_modes": [], "render_fps": round(1 / self.config.control_dt)}

    @property
    def task(self) -> Task:
        """The task (one instance; its structure is shared by every episode)."""
        return self.batch.task

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: ``options`` fix instance options of this episode only."""
        super().reset(seed=seed)
        self.batch.reset_rows(np.array([0]), [self.np_random], [options])
        return self.batch.observe(np.array([0]))[0], {"instance": dict(self.batch.instances[0])}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control interval with ``action``."""
        obs, reward, terminated, truncated, infos = self.batch.step(np.asarray(action)[None])
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), infos[0]


__all__ = ["OBS_BOUND", "BrachiumEnv", "action_space", "observation_space"]
