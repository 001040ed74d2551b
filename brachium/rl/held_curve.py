"""A learning curve of *held at the end*: the optimiser's notion of success during training.

The periodic evaluation of an SB3 run (``eval/success_rate`` in ``progress.csv``,
:class:`brachium.rl.checkpoints.EvaluationHistory`) reports the environment's ``is_success``:
the 0.1 s dwell in the band **at some time** (``reached``), on ``n_eval_episodes`` (20)
instances. A curve of the held rate needs the final state, so :class:`HeldCurve` rolls the
current policy out deterministically on fixed instances with the one rollout
(:func:`brachium.rl.evaluation.rollout`: the whole horizon, ``terminate_on_success=False``)
and scores each episode by the one scoring path
(:func:`brachium.tasks.metrics.target_figures`: ``success`` = held at the end, ``reached``;
``target_distance`` at the final time) every ``every`` transitions (PPO: at the first rollout
after the count, once the previous update is made; off-policy agents: at the step), before the
first update and after the last. The rollouts step a separate batched environment and the
policy acts deterministically, so the training's own random streams are untouched (the run
is the run without the callback).

:func:`transitions_to` reads the first transitions at which a curve reaches a held rate, and
the first after which it never falls below it.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from brachium.errors import ParameterError, check_int, check_range


class HeldCurve(BaseCallback):
    """Held at the end and reached, on ``episodes`` instances drawn with ``seed``, every
    ``every`` transitions of a training run (an SB3 callback for
    :func:`brachium.rl.training.train`'s ``callback``).

    Args:
        env_id: the run's environment.
        env_options: the run's environment options (``plan(...)["env_options"]``).
        episodes: instances per evaluation (1-100000).
        seed: seed of the instances (:func:`brachium.rl.evaluation.draw_instances`, as
            ``brachium evaluate --seed``).
        every: transitions between evaluations (>= 1).

    Attributes:
        points: one dict per evaluation: ``timesteps``, ``held`` and ``reached`` (rates in
            [0, 1]), ``final_distance`` (the median distance from the target at the final
            time: rad on the elbow, m on the arm), ``eval_s`` (wall seconds of the
            evaluation) and ``wall_s`` (seconds since the training started, evaluations
            included).
    """

    def __init__(self, env_id: str, env_options: Mapping[str, Any], *, episodes: int = 100,
                 seed: int = 12345, every: int = 20_000) -> None:
        super().__init__(verbose=0)
        self.env_id, self.env_options = env_id, dict(env_options)
        self.episodes = check_int("episodes", episodes, 1, 100_000)
        self.seed = check_int("seed", seed, 0, 2**32 - 1)
        self.every = check_int("every", every, low=1)
        self.points: list[dict[str, float]] = []
        from brachium.rl import environment_config
        from brachium.rl.evaluation import TrainedPolicy, draw_instances
        from brachium.tasks import family

        config = environment_config(env_id, self.env_options)
        task = family(config.family).build(**dict(config.task_options), **dict(config.fixed))
        if task.target is None:
            raise ParameterError(f"HeldCurve: {env_id} is a tracking task (no target to hold "
                                 "at the end)")
        self._policy = TrainedPolicy(env_id, self.env_options, task, config.family, None)
        self._instances = draw_instances(self._policy, self.episodes, self.seed)
        self._next = 0
        self._started = 0.0

    def _init_callback(self) -> None:
        self._policy.model = self.model
        self._policy.algo = type(self.model).__name__.lower()

    def _on_training_start(self) -> None:
        self._started = time.perf_counter()
        self._next = self.model.num_timesteps
        self._maybe_evaluate()

    def _on_rollout_start(self) -> None:
        # on-policy: between the previous update and the next rollout (on_step would see the
        # policy before the update of the rollout it ends)
        if not self._off_policy:
            self._maybe_evaluate()

    def _on_step(self) -> bool:
        if self._off_policy:
            self._maybe_evaluate()
        return True

    def _on_training_end(self) -> None:
        # the final parameters: a point taken at the same count preceded the last update
        if self.points and self.points[-1]["timesteps"] == self.model.num_timesteps:
            self.points.pop()
        self.evaluate()

    @property
    def _off_policy(self) -> bool:
        return getattr(self.model, "replay_buffer", None) is not None

    def _maybe_evaluate(self) -> None:
        if self.model.num_timesteps >= self._next:
            self.evaluate()
            self._next = (self.model.num_timesteps // self.every + 1) * self.every

    def evaluate(self) -> dict[str, float]:
        """Evaluate the model now (its VecNormalize statistics as they are) and append the
        point to :attr:`points`."""
        from brachium.rl.evaluation import rollout
        from brachium.tasks.metrics import target_distance, target_figures

        t0 = time.perf_counter()
        self._policy.vecnormalize = self.model.get_vec_normalize_env()
        task = self._policy.task
        trajectories = rollout(self._policy, self._instances, deterministic=True)
        figures = [target_figures(task, traj) for traj in trajectories]
        final = [float(target_distance(task, traj)[-1]) for traj in trajectories]
        point = {"timesteps": int(self.model.num_timesteps),
                 "held": float(np.mean([f["success"] for f in figures])),
                 "reached": float(np.mean([f.get("reached", np.nan) for f in figures])),
                 "final_distance": float(np.median(final)),
                 "eval_s": time.perf_counter() - t0,
                 "wall_s": time.perf_counter() - self._started}
        self.points.append(point)
        return point


def transitions_to(points: Sequence[Mapping[str, float]], level: float = 0.9,
                   key: str = "held") -> dict[str, int | None]:
    """The transitions at which a curve (:attr:`HeldCurve.points`, ordered by
    ``timesteps``) first has ``key`` >= ``level`` (``first``), and the first point from which
    every later one has it (``sustained``); None where it never does."""
    level = check_range("level", level, 0.0, 1.0)
    if not points:
        raise ParameterError("transitions_to needs at least one point of the curve")
    steps = [int(p["timesteps"]) for p in points]
    if steps != sorted(steps):
        raise ParameterError(f"the curve's points are not ordered by timesteps: {steps}")
    above = [float(p[key]) >= level for p in points]
    first = next((s for s, a in zip(steps, above, strict=True) if a), None)
    sustained = None
    for s, a in zip(reversed(steps), reversed(above), strict=True):
        if not a:
            break
        sustained = s
    return {"first": first, "sustained": sustained}


__all__ = ["HeldCurve", "transitions_to"]
