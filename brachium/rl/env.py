"""The base of the gymnasium environments: one episode of a task family on a one-row
:class:`brachium.rl.batch.Batch`, and the action and observation spaces of a batch.

The registered environments (:mod:`brachium.rl.environments`: ``ElbowReachEnv``,
``ArmReachEnv``, ``ArmCircleEnv``) are subclasses that name their id; the id's family and default
options are :data:`brachium.rl.ENVIRONMENTS`. Options use the task's own names (``initial_deg``,
``target_deg``, ``duration``, ``phase``, ``start``, ``end``, weights, ``exo_joint``,
``exo_gain``, ``exo_delay``): an instance option given is fixed, one left out is drawn from the
seeded generator at every reset; plus ``action_mode``, ``action_map``, ``reward``,
``control_dt``, ``substep_dt`` and ``terminate_on_success``; and, of the environment itself,
``info_level`` and ``backend``.

A step is one call of the compiled control step on a one-row buffer: the action is checked
and copied in, the observation copied out (the one array a step allocates, besides its
``info`` dict).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from brachium.errors import require_extra
from brachium.rl.batch import Batch
from brachium.rl.config import LEVELS
from brachium.tasks import Task

gym = require_extra("gymnasium", "rl", feature="the brachium environments")

#: bound of the observation box (observations are of order one; a diverged state exceeds it)
OBS_BOUND = 1000.0
#: episodes a single environment draws and starts ahead at once (its start states are one
#: batched static optimisation; a reset alone costs milliseconds, a step microseconds)
LOOKAHEAD = 256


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

    ``reset`` returns ``info["instance"]`` (the instance options drawn); ``reset(options=...)``
    fixes instance options for that episode, refusing an unknown key, a non-finite value or
    one outside the family's range (:class:`~brachium.errors.ParameterError` naming it).
    ``step`` returns in ``info`` every reward term of the step (``info_level="terms"``:
    ``cost_<term>``: weight × the term's integral over the interval; ``running_cost``;
    ``distance`` to the target; ``tracking_error_m``) and, at the end of an episode,
    ``is_success``; ``info_level="episode"`` gives only the end-of-episode keys. Time limit →
    ``truncated``; leaving the joint range, a non-finite state or (by default) success →
    ``terminated``. An action of the wrong size, a non-finite one or one outside its discrete
    space raises :class:`~brachium.errors.ParameterError`.

    Args:
        render_mode: None (the environments do not render).
        backend: compile backend of the step function (``auto``, ``c``, ``casadi``).
        **options: the environment's options (see the module docstring), over the id's
            defaults; ``info_level``: ``terms`` (default) or ``episode``
            (:data:`brachium.rl.config.INFO_LEVELS`).
    """

    #: the registered id (set by each subclass)
    env_id: ClassVar[str] = ""
    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, render_mode: str | None = None, backend: str = "auto",
                 **options: Any) -> None:
        from brachium.rl import environment_config

        self.config = environment_config(self.env_id, options)
        self.info_level = self.config.info_level or "terms"
        self.batch = Batch(self.config, 1, backend)
        self._row = np.array([0])
        self._obs = self.batch.obs[0]  # the row's observation, overwritten by every step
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
        """Start an episode: ``options`` fix instance options of this episode only.

        Without a seed or options, the episode comes from :data:`LOOKAHEAD` episodes drawn
        ahead with the environment's generator and started in one batched call
        (:meth:`brachium.rl.batch.Batch.auto_reset_rows`: the same instances as one at a
        time); a seed or options first give those draws back to the generator."""
        super().reset(seed=seed)
        if seed is None and not options:
            self.batch.auto_reset_rows(self._row, [self.np_random], LOOKAHEAD)
        else:
            self.batch.discard_lookahead()
            self.batch.reset_rows(self._row, [self.np_random], [options])
        return self.batch.obs[0].copy(), {"instance": dict(self.batch.instances[0])}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control interval with ``action``."""
        batch = self.batch
        values = batch.advance_row(action)
        terminated, truncated = values[1] != 0.0, values[2] != 0.0
        info = batch.info(values, terminated or truncated, self.info_level)
        return self._obs.copy(), values[0], terminated, truncated, info


__all__ = ["LOOKAHEAD", "OBS_BOUND", "BrachiumEnv", "action_space", "observation_space"]
