"""Optimal-control solutions as teachers: (observation, action) pairs and behaviour cloning.

A demonstration is any :class:`~brachium.trajectory.Trajectory` of the environment's task (an
OCP solution, typically: ``rl`` does not import ``ocp``, the caller solves the teacher
instances). :func:`demonstration_pairs` replays its excitations through the environment from
its own initial state and records the observation the policy would see before each control
interval with the action that reproduces the demonstration's excitation;
:func:`behaviour_clone` fits the policy to those pairs with a short torch loop: the pre-train /
fine-tune scheme (e.g. Zhao & Han, arXiv 2211.15930) without the ``imitation`` package, which
pins older SB3 and gymnasium.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from brachium.errors import ParameterError
from brachium.trajectory import Trajectory


def _instance_options(traj: Trajectory, names: Sequence[str]) -> dict[str, Any]:
    """The instance options of a demonstration: ``metadata["instance"]`` (rollouts) or the
    family's option names in ``metadata["task"]`` (OCP solutions)."""
    meta = traj.metadata
    source = meta.get("instance") or meta.get("task") or {}
    found = {k: source[k] for k in names if k in source}
    missing = [k for k in names if k not in found]
    if missing:
        raise ParameterError(
            f"the demonstration does not say its task instance ({', '.join(missing)} missing "
            "from metadata['instance'] and metadata['task']); set metadata['instance']")
    return found


def control_grid_excitations(traj: Trajectory, dt: float, n_steps: int) -> np.ndarray:
    """The demonstration's controls held over each control interval of length ``dt`` [s]:
    ``u[k]`` itself when the trajectory is on the grid ``t_k = k dt``, else its linear
    interpolation at the interval midpoints; at most ``n_steps`` intervals, no further than
    the demonstration lasts. Returns (n, nu)."""
    t = traj.t - traj.t[0]
    n = min(n_steps, int(np.floor(t[-1] / dt + 1e-9)))
    if n < 1:
        raise ParameterError(f"the demonstration lasts {t[-1]} s, shorter than one control "
                             f"interval ({dt} s)")
    if len(t) >= n + 1 and np.allclose(t[: n + 1], dt * np.arange(n + 1), atol=1e-9):
        return np.array(traj.u[:n], dtype=float)
    mid = dt * (np.arange(n) + 0.5)
    return np.column_stack([np.interp(mid, t, traj.u[:, j]) for j in range(traj.u.shape[1])])


def continuous_action(u: np.ndarray, action_map: str) -> np.ndarray:
    """The ``continuous`` action that gives the excitations ``u`` under ``action_map``
    (:data:`brachium.rl.config.ACTION_MAPS`): ``linear`` 2u − 1; ``sigmoid`` the inverse of
    1 / (1 + exp(−5 (a − 0.5))), a = 0.5 + ln(u / (1 − u)) / 5; clipped to [−1, 1] (the
    sigmoid's excitations lie in [0.055 %, 92.4 %])."""
    u = np.asarray(u, dtype=float)
    if action_map == "sigmoid":
        v = np.clip(u, 1e-12, 1 - 1e-12)
        return np.clip(0.5 + np.log(v / (1 - v)) / 5.0, -1.0, 1.0)
    return np.clip(2.0 * u - 1.0, -1.0, 1.0)


def demonstration_pairs(env_id: str, trajectories: Sequence[Trajectory], **env_options: Any
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Replay each demonstration through ``env_id`` and collect (observation, action) pairs.

    Each episode starts at the demonstration's own initial state ``x[0]`` with its task
    instance (read from its metadata), and runs ``terminate_on_success=False`` for the
    demonstration's length (at most the episode). Actions: ``continuous``
    :func:`continuous_action` per muscle; ``levels`` the nearest level ``round(LEVELS u)``
    (the replay then follows the quantised excitations); ``increment`` has no action that
    reproduces an arbitrary excitation and is refused. Returns ``obs`` (n, n_obs) float32
    and ``actions`` (n, n_act).
    """
    from brachium.errors import unknown_option
    from brachium.rl import ENVIRONMENTS
    from brachium.rl.batch import Batch
    from brachium.rl.config import LEVELS, make_config

    if env_id not in ENVIRONMENTS:
        raise unknown_option("environment", env_id, ENVIRONMENTS)
    if not trajectories:
        raise ParameterError("demonstration_pairs needs at least one demonstration")
    fam, defaults = ENVIRONMENTS[env_id]
    config = make_config(fam, **{**defaults, **env_options, "terminate_on_success": False})
    if config.action_mode == "increment":
        raise NotImplementedError(
            "behaviour cloning with action_mode='increment' is not implemented: an increment "
            "action cannot reproduce an arbitrary excitation; use 'continuous' or 'levels'")
    batch = Batch(config, 1)
    model = batch.model
    idx = list(batch.muscles)
    obs_all, act_all = [], []
    for traj in trajectories:
        if traj.state_names != model.states or traj.control_names != model.controls:
            raise ParameterError(f"the demonstration's states/controls ({traj.state_names}, "
                                 f"{traj.control_names}) are not those of {env_id}'s model")
        options = _instance_options(traj, batch.family.instance_options)
        batch.reset_rows(np.array([0]), [np.random.default_rng(0)], [options])
        batch.set_state(0, traj.x[0])
        u = control_grid_excitations(traj, config.control_dt, batch.n_steps)[:, idx]
        for k in range(len(u)):
            obs_all.append(batch.observe(np.array([0]))[0])
            if config.action_mode == "continuous":
                action = continuous_action(u[k], config.action_map)
            else:
                action = np.clip(np.rint(u[k] * LEVELS), 0, LEVELS - 1).astype(np.int64)
            act_all.append(action)
            _, _, terminated, _, _ = batch.step(action[None])
            if terminated[0]:
                break
    obs = np.array(obs_all, dtype=np.float32)
    actions = np.array(act_all, dtype=np.float32 if config.action_mode == "continuous"
                       else np.int64)
    return obs, actions


def behaviour_clone(model: Any, obs: np.ndarray, actions: np.ndarray, epochs: int = 200,
                    lr: float = 1e-3, batch_size: int = 256, seed: int = 0
                    ) -> dict[str, float]:
    """Fit ``model``'s policy to (observation, action) pairs, in place.

    PPO (any action space): maximise the mean log π(a|s) from the policy's
    ``evaluate_actions``; a Gaussian policy's ``log_std`` is held fixed, so this is a weighted
    least-squares fit of the mean and the exploration noise of the fine-tuning is the
    configured one. SAC: minimise the mean squared error of the actor's deterministic
    (tanh-squashed) action. ``obs`` must already be normalised as the policy sees them
    (VecNormalize). Adam with learning rate ``lr``, shuffled mini-batches of ``batch_size``
    for ``epochs`` passes. Returns the loss and the mean squared error of the deterministic
    action before and after (``action_mse_start``/``_end``, in action units).
    """
    import torch as th
    from stable_baselines3 import PPO, SAC

    if len(obs) != len(actions) or not len(obs):
        raise ParameterError(f"behaviour_clone needs as many observations as actions (> 0), "
                             f"got {len(obs)} and {len(actions)}")
    if not isinstance(model, PPO | SAC):
        raise NotImplementedError(
            f"behaviour cloning is implemented for PPO and SAC, not {type(model).__name__}")
    policy = model.policy
    device = policy.device
    obs_t = th.as_tensor(np.asarray(obs, dtype=np.float32), device=device)
    act_t = th.as_tensor(np.asarray(actions), device=device)
    if isinstance(model, PPO):
        params = [p for name, p in policy.named_parameters() if name != "log_std"]
    else:
        params = list(policy.actor.parameters())
    optimiser = th.optim.Adam(params, lr=lr)
    generator = th.Generator().manual_seed(seed)

    def loss_of(o: th.Tensor, a: th.Tensor) -> th.Tensor:
        if isinstance(model, PPO):
            _, log_prob, _ = policy.evaluate_actions(o, a)
            return -log_prob.mean()
        return th.mean((policy.actor(o, deterministic=True) - a) ** 2)

    def action_mse() -> float:
        with th.no_grad():
            predicted, _ = policy.predict(np.asarray(obs, dtype=np.float32), deterministic=True)
        return float(np.mean((np.asarray(predicted, dtype=float) - np.asarray(actions)) ** 2))

    policy.set_training_mode(True)
    with th.no_grad():
        loss_start = float(loss_of(obs_t, act_t))
    mse_start = action_mse()
    n = len(obs_t)
    for _ in range(int(epochs)):
        order = th.randperm(n, generator=generator)
        for lo in range(0, n, batch_size):
            rows = order[lo: lo + batch_size]
            loss = loss_of(obs_t[rows], act_t[rows])
            optimiser.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(params, 1.0)
            optimiser.step()
    policy.set_training_mode(False)
    with th.no_grad():
        loss_end = float(loss_of(obs_t, act_t))
    return {"n_pairs": int(n), "epochs": int(epochs), "loss_start": loss_start,
            "loss_end": loss_end, "action_mse_start": mse_start, "action_mse_end": action_mse()}


__all__ = ["behaviour_clone", "continuous_action", "control_grid_excitations",
           "demonstration_pairs"]
