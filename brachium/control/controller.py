"""The controller interface and the controllers that need no optimisation of their own.

A :class:`Controller` is reset with the task instances of a closed-loop run (one
:class:`~brachium.tasks.Task` per row, each the instance from its start state) and then asked,
at every control step, for the action of every row from the time [s], the state and the
observation (what :func:`brachium.control.runner.closed_loop` measures on the plant; with
observation noise, the noisy values). The action is in the environment's action space
(:attr:`Controller.action_mode`, :attr:`Controller.action_map`); controllers that compute
excitations ``u`` in [0, 1] return ``a = 2 u − 1``, which the ``continuous``/``linear`` map
turns back into ``u`` exactly (:func:`excitation_action`).

- :class:`OpenLoop`: replays an optimal excitation sequence (the OCP's), whatever happens;
- :class:`PolicyController`: a trained run (SB3 or a gradient-trained policy), through
  ``brachium.rl.load_policy(run_dir).predict``;
- :class:`brachium.control.mpc.MPC`: the feedback optimum, a receding-horizon OCP.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from brachium.errors import ParameterError
from brachium.tasks import Task
from brachium.trajectory import Trajectory


@runtime_checkable
class Controller(Protocol):
    """What the closed-loop runner needs of a controller.

    Attributes:
        name: a label (reports, tables).
        action_mode, action_map: the environment's action space the actions are in
            (:data:`brachium.rl.config.ACTION_MODES`, :data:`~brachium.rl.config.ACTION_MAPS`).
        env_options: environment options the controller was made for (``control_dt``,
            ``duration``, ...; empty: any); the runner refuses a run that contradicts them.
    """

    name: str
    action_mode: str
    action_map: str
    env_options: dict[str, Any]

    def reset(self, tasks: Sequence[Task], control_dt: float) -> None:
        """Start new episodes: ``tasks[i]`` is row i's task instance (from its start state),
        ``control_dt`` [s] the control interval."""

    def act(self, t: np.ndarray, x: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """The actions (rows, n_actions) at times ``t`` (rows,) [s] from the measured states
        ``x`` (rows, nx) and observations ``obs`` (rows, n_obs)."""


def excitation_action(u: np.ndarray) -> np.ndarray:
    """The ``continuous``/``linear`` action ``a = 2 u − 1`` of excitations ``u`` in [0, 1]
    (the environment maps it back to ``u = (a + 1) / 2``)."""
    return 2.0 * np.clip(np.asarray(u, dtype=float), 0.0, 1.0) - 1.0


def excitations_on_grid(traj: Trajectory, muscles: Sequence[int], control_dt: float,
                        n_steps: int) -> np.ndarray:
    """The excitations (n_steps, n_muscles) a Trajectory holds over each control interval:
    the sample in force at the interval's midpoint (zero-order hold of the samples: exact
    for a piecewise-constant solution on the control grid, such as multiple shooting with
    one interval per control step; the midpoint control of a collocation scheme otherwise).
    """
    mid = control_dt * (np.arange(n_steps) + 0.5)
    index = np.clip(np.searchsorted(traj.t, mid, side="right") - 1, 0, len(traj.t) - 1)
    return traj.u[index][:, list(muscles)]


class OpenLoop:
    """Replay of precomputed excitation sequences, one per row (no feedback).

    Args:
        solve: ``task -> Trajectory``, the optimum of a task instance (called at every
            :meth:`reset`), e.g. :func:`brachium.control.optimum.grid_optimum`; or None with
            ``trajectories``.
        trajectories: the sequences themselves, one per row of the next reset.
        name: the label.
    """

    action_mode = "continuous"
    action_map = "linear"

    def __init__(self, solve: Callable[[Task], Trajectory] | None = None, *,
                 trajectories: Sequence[Trajectory] | None = None,
                 name: str = "open-loop") -> None:
        if (solve is None) == (trajectories is None):
            raise ParameterError("OpenLoop needs solve or trajectories (one of them)")
        self.name = name
        self.env_options: dict[str, Any] = {}
        self._solve = solve
        self._given = None if trajectories is None else list(trajectories)
        self.trajectories: list[Trajectory] = []
        self._u = np.zeros((0, 0, 0))
        self.control_dt = 0.0

    def reset(self, tasks: Sequence[Task], control_dt: float) -> None:
        """Solve (or take) the sequence of every row, on the control grid."""
        if self._given is not None:
            if len(self._given) != len(tasks):
                raise ParameterError(f"OpenLoop holds {len(self._given)} trajectories for "
                                     f"{len(tasks)} rows")
            self.trajectories = list(self._given)
        else:
            self.trajectories = [self._solve(task) for task in tasks]
        model = tasks[0].model
        n_steps = int(round(tasks[0].duration / control_dt))
        self.control_dt = control_dt
        self._u = np.stack([excitations_on_grid(traj, model.muscle_controls, control_dt,
                                                n_steps) for traj in self.trajectories])

    def act(self, t: np.ndarray, x: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """The stored excitations of the interval starting at ``t`` (as actions)."""
        k = np.clip(np.rint(np.asarray(t) / self.control_dt).astype(int), 0,
                    self._u.shape[1] - 1)
        return excitation_action(self._u[np.arange(len(k)), k])


class PolicyController:
    """A trained run (``brachium train`` or a gradient-trained policy) as a controller: the
    policy's deterministic action from the observation, in the run's own action space.

    Args:
        run_dir: the finished run directory (:func:`brachium.rl.load_policy`).
        name: the label (default: the algorithm, upper-case).
    """

    def __init__(self, run_dir: str | Path, name: str | None = None) -> None:
        from brachium.rl import environment_options, load_policy
        from brachium.rl.config import make_config

        self.policy = load_policy(run_dir)
        # the registered environment's defaults (its duration, its reward's episode length)
        # and the run's own options
        family, options = environment_options(self.policy.env_id, self.policy.env_options)
        self.action_mode = str(options.get("action_mode", "continuous"))
        self.action_map = str(options.get("action_map", "linear"))
        self.env_options = options
        self.name = name or str(self.policy.algo or "RL").upper()
        #: the training environment's validated options (:class:`brachium.rl.config.EnvConfig`)
        self.config = make_config(family, **options)

    @property
    def family(self) -> str:
        """The task family the policy was trained on."""
        return self.policy.family

    @property
    def task_options(self) -> dict[str, Any]:
        """The family builder's options of the training environment (``duration``, weights,
        ...; its fixed instance options are in the instances it draws): what a closed-loop
        run of this policy on its own task passes as ``task_options``."""
        return dict(self.config.task_options)

    def reset(self, tasks: Sequence[Task], control_dt: float) -> None:
        """Nothing to prepare: the policy is stateless."""

    def act(self, t: np.ndarray, x: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """The policy's deterministic actions."""
        return np.asarray(self.policy.predict(obs, deterministic=True))


__all__ = ["Controller", "OpenLoop", "PolicyController", "excitation_action",
           "excitations_on_grid"]
