"""A native stable-baselines3 ``VecEnv``: every row stepped by one batched compiled call.

Physics, observations and rewards of all N rows come from one :class:`brachium.rl.batch.Batch`
(the same code as the single environments, :mod:`brachium.rl.environments`). SB3's contract
is honoured: ``reset()`` returns observations only (infos in ``reset_infos``); on a finished row
``step_wait`` puts its last observation in ``infos[i]["terminal_observation"]``, sets
``infos[i]["TimeLimit.truncated"]`` and ``is_success``, and returns the first observation of
the next episode (auto-reset inside the batch: the finished rows are reset and observed by one
compiled call, their instances and start states drawn ahead for every row at once,
:meth:`brachium.rl.batch.Batch.auto_reset_rows`); each row keeps its own numpy Generator,
seeded ``seed + i`` by :meth:`seed` (as ``DummyVecEnv`` seeds its environments), so auto-resets
stay reproducible (``reset()`` first gives the draws made ahead back to the generators).

**Infos.** ``step_wait`` returns the same N dicts at every step (SB3 reads them within the step;
copy one to keep it), holding by default (``info_level="episode"``) only what SB3's
``VecMonitor``, its callbacks and its buffers read: ``TimeLimit.truncated`` (every row),
``terminal_observation`` and ``is_success`` (and the circle's ``rms_tracking_error_m``) on a
finished row, so that a step builds no dict. ``info_level="terms"`` adds every reward term of
every row at every step, as the single environment does (slower: N dicts filled per step).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from brachium.errors import check_int, require_extra
from brachium.rl.batch import Batch
from brachium.rl.config import make_config
from brachium.rl.env import action_space, observation_space

gym = require_extra("gymnasium", "rl", feature="the batched VecEnv")
require_extra("stable_baselines3", "rl", feature="the batched VecEnv")

from stable_baselines3.common.vec_env.base_vec_env import (  # noqa: E402 - after the check
    VecEnv,
    VecEnvIndices,
)


class BatchedVecEnv(VecEnv):
    """N episodes of one task family (see the module docstring).

    Args:
        family: the task family.
        n_envs: number of rows.
        backend: compile backend of the step function (``auto``, ``c``, ``casadi``).
        **options: the environment's options (:func:`brachium.rl.config.make_config`);
            ``info_level``: ``episode`` (default) or ``terms`` (see the module docstring).
    """

    def __init__(self, family: str, n_envs: int, backend: str = "auto",
                 **options: Any) -> None:
        n_envs = check_int("n_envs", n_envs, low=1)
        self.config = make_config(family, **options)
        self.info_level = self.config.info_level or "episode"
        self.batch = Batch(self.config, n_envs, backend)
        self.render_mode = None
        self._rngs: list[np.random.Generator | None] = [None] * n_envs
        self._actions: np.ndarray | None = None
        self._infos: list[dict[str, Any]] = [{"TimeLimit.truncated": False}
                                             for _ in range(n_envs)]
        self._ended = np.zeros(0, dtype=np.int64)  # rows whose dicts hold end-of-episode keys
        super().__init__(n_envs, observation_space(self.batch), action_space(self.batch))

    @property
    def task(self) -> Any:
        """The task shared by every row."""
        return self.batch.task

    def _rng(self, i: int) -> np.random.Generator:
        if self._seeds[i] is not None:
            self._rngs[i] = gym.utils.seeding.np_random(self._seeds[i])[0]
        elif self._rngs[i] is None:
            self._rngs[i] = gym.utils.seeding.np_random(None)[0]
        return self._rngs[i]

    def reset(self) -> np.ndarray:
        rows = np.arange(self.num_envs)
        self.batch.discard_lookahead()  # the draws made ahead go back to their generators
        rngs = [self._rng(i) for i in rows]
        self.batch.reset_rows(rows, rngs, [o or None for o in self._options])
        self.reset_infos = [{"instance": dict(self.batch.instances[i])} for i in rows]
        self._reset_seeds()
        self._reset_options()
        return self.batch.observe(rows)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        batch, infos = self.batch, self._infos
        batch.advance(self._actions)
        for i in self._ended:  # last step's finished rows: back to the per-step keys
            infos[i].clear()
            infos[i]["TimeLimit.truncated"] = False
        truncated = batch.truncated
        done = batch.terminated | truncated
        reward = batch.reward.astype(np.float32)
        if self.info_level == "terms":
            for info, v in zip(infos, batch.info_values.tolist(), strict=True):
                info.update(batch.info(v, False))
        rows = np.flatnonzero(done)
        self._ended = rows
        if len(rows):
            obs = batch.obs.copy()
            values = batch.info_values[rows].tolist()
            for i, v in zip(rows.tolist(), values, strict=True):
                info = infos[i]
                info["TimeLimit.truncated"] = bool(truncated[i])
                info["terminal_observation"] = obs[i].copy()
                batch.end_of_episode(v, info)
            rngs = self._rngs if None not in self._rngs else [
                self._rngs[i] or self._rng(i) for i in range(self.num_envs)]
            batch.auto_reset_rows(rows, rngs)
            obs[rows] = batch.obs[rows]
            for i in rows:
                self.reset_infos[i] = {"instance": dict(batch.instances[i])}
        else:
            obs = batch.obs.copy()
        return obs, reward, done, infos

    def close(self) -> None:
        """Nothing to release (the compiled library stays cached)."""

    # ----------------------------------------------------------------- attribute access

    def _indices(self, indices: VecEnvIndices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self, attr_name) if attr_name != "render_mode" else None
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        method = getattr(self, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper],
                       indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]
