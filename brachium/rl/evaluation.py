"""Trained policies: loading a run, deterministic rollouts as Trajectories, metrics.

:func:`load_policy` reads a run directory written by :func:`brachium.rl.training.train`;
:func:`rollout` runs one episode per task instance, all instances stepped together on one
batched environment, and returns Trajectories in the format of OCP solutions (``t`` on the
control grid, ``x`` the states, ``u`` the excitations held over each interval with the last row
repeated, ``y`` every output of the model); :func:`evaluate` writes them with ``metrics.json``
and figures. The metrics use the task's own cost terms and :mod:`brachium.tasks.metrics`, the
scoring path of OCP solutions, so RL and OCP numbers compare.
"""

from __future__ import annotations

import json
import math
import pickle
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from brachium.atomic import jsonable, write_file
from brachium.errors import BrachiumError, ParameterError
from brachium.tasks import Task, task_metrics
from brachium.tasks.costs import metabolic
from brachium.trajectory import Trajectory


class RunNotFoundError(BrachiumError, FileNotFoundError):
    """The directory holds no finished training run."""


@dataclass
class TrainedPolicy:
    """A trained agent and the environment it was trained on.

    Attributes:
        env_id: the environment id.
        env_options: its options (``action_mode``, fixed instance options, ...).
        task: the environment's task (its structure; instances vary per episode).
        family: the task family's name.
        model: the SB3 model.
        vecnormalize: the observation normalisation (SB3 ``VecNormalize``, frozen) or None.
        algo: the algorithm's name.
        run_dir: the run directory.
    """

    env_id: str
    env_options: dict[str, Any]
    task: Task
    family: str
    model: Any
    vecnormalize: Any = None
    algo: str = ""
    run_dir: Path | None = None
    config: dict[str, Any] = field(default_factory=dict)

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """Actions for raw observations ``obs`` (n, n_obs) or (n_obs,), normalised first as
        in training."""
        obs = np.asarray(obs, dtype=np.float32)
        if self.vecnormalize is not None:
            obs = self.vecnormalize.normalize_obs(obs).astype(np.float32)
        action, _ = self.model.predict(obs, deterministic=deterministic)
        return action


def load_policy(run_dir: str | Path) -> TrainedPolicy:
    """The trained policy of a finished run directory (``model.zip``, ``config.json``,
    ``vecnormalize.pkl`` if it normalised observations)."""
    from brachium.rl import ENVIRONMENTS
    from brachium.rl.agents import algorithm
    from brachium.rl.config import make_config
    from brachium.tasks import family

    run_dir = Path(run_dir)
    config_path, model_path = run_dir / "config.json", run_dir / "model.zip"
    if not config_path.exists() or not model_path.exists():
        hint = " (interrupted: rerun the same brachium train command to resume it)" \
            if config_path.exists() else ""
        raise RunNotFoundError(f"{run_dir} holds no finished training run (config.json and "
                               f"model.zip){hint}")
    config = json.loads(config_path.read_text())
    env_id, options = config["env_id"], dict(config.get("env_options", {}))
    fam_name, defaults = ENVIRONMENTS[env_id]
    env_config = make_config(fam_name, **{**defaults, **options})
    task = family(fam_name).build(**dict(env_config.task_options), **dict(env_config.fixed))
    model = algorithm(config["algo"]).load(model_path, device="cpu")
    vecnormalize = None
    if (run_dir / "vecnormalize.pkl").exists():
        with (run_dir / "vecnormalize.pkl").open("rb") as f:
            vecnormalize = pickle.load(f)
        vecnormalize.training = False
        vecnormalize.norm_reward = False
    return TrainedPolicy(env_id, options, task, fam_name, model, vecnormalize, config["algo"],
                         run_dir, config)


def _output_parameters(task: Task, t: np.ndarray, c: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The parameters (len(t), np) the environment used at each sample (exoskeleton
    reference and delayed angle included)."""
    from brachium.models.delay import fill_history

    p = task.parameter_values(t, c)
    if task.exo_delay > 0:
        p = fill_history(task.model, p, t, t, x, task.exo_delay)
    return p


def rollout(policy: TrainedPolicy, instances: Sequence[Mapping[str, Any]],
            deterministic: bool = True) -> list[Trajectory]:
    """One episode per instance-options dict (``brachium.tasks.FAMILIES[name].sample``'s
    output), stepped together with ``terminate_on_success=False`` so each spans the task
    duration (an episode that leaves the joint range stops there).

    Each Trajectory has ``metadata``: ``instance``, ``source`` (``brachium.rl``), ``env_id``,
    ``algo``, ``return`` (sum of rewards; the success bonus is paid once), ``is_success``
    (the environment's success, which ends a training episode: DWELL_STEPS consecutive steps
    in the target band at some time; the circle: RMS error < 1 cm over the episode),
    ``held_at_end`` (target tasks: in the band over the last DWELL_STEPS steps, stricter),
    ``terminated``, ``model``, ``task``; ``complete`` is False for an episode that left the
    joint range.
    """
    from brachium.rl import ENVIRONMENTS
    from brachium.rl.batch import Batch
    from brachium.rl.config import DWELL_STEPS, make_config

    if not instances:
        raise ParameterError("rollout needs at least one instance")
    fam_name, defaults = ENVIRONMENTS[policy.env_id]
    config = make_config(fam_name, **{**defaults, **policy.env_options,
                                      "terminate_on_success": False})
    n = len(instances)
    batch = Batch(config, n)
    rows = np.arange(n)
    batch.reset_rows(rows, [np.random.default_rng(0) for _ in rows],
                     [dict(o) for o in instances])
    model, task = batch.model, batch.task
    xs, us = [batch.x.copy()], []
    returns = np.zeros(n)
    alive = np.ones(n, dtype=bool)
    length = np.full(n, batch.n_steps)
    success = np.zeros(n, dtype=bool)
    terminated_any = np.zeros(n, dtype=bool)
    reached = np.zeros(n, dtype=bool)
    has_target = batch.task.target is not None
    for k in range(batch.n_steps):
        actions = policy.predict(batch.observe(rows), deterministic=deterministic)
        _, reward, terminated, truncated, infos = batch.step(actions)
        us.append(batch.u.copy())
        xs.append(batch.x.copy())
        returns += np.where(alive, reward, 0.0)
        reached |= alive & (batch.dwell >= DWELL_STEPS)
        for i in np.nonzero(alive & (terminated | truncated))[0]:
            length[i] = k + 1
            success[i] = bool(batch.dwell[i] >= DWELL_STEPS) if has_target else \
                bool(infos[i].get("is_success", False))
            terminated_any[i] = bool(terminated[i])
        alive &= ~(terminated | truncated)
        if not alive.any():
            break
    X, U = np.array(xs), np.array(us)  # (k+1, n, nx), (k, n, nu)
    dt = config.control_dt
    out = []
    for i in range(n):
        m = int(length[i])
        t = dt * np.arange(m + 1)
        x = X[: m + 1, i]
        u = np.vstack([U[:m, i], U[m - 1, i][None]])
        c = batch.c[i].copy()
        p = _output_parameters(task, t, c, x)
        y = np.asarray(model.output_function.map(m + 1)(x.T, u.T, p.T)).T
        meta = {"model": model.name, "model_options": dict(model.options),
                "task": dict(task.metadata), "instance": dict(batch.instances[i]),
                "instance_vector": c.tolist(), "source": "brachium.rl", "env_id": policy.env_id,
                "env_options": dict(policy.env_options), "algo": policy.algo,
                "deterministic": deterministic, "return": float(returns[i]),
                "is_success": bool(reached[i] if has_target else success[i]),
                "terminated": bool(terminated_any[i])}
        if has_target:
            meta["held_at_end"] = bool(success[i])
        out.append(Trajectory(t, x, u, y.reshape(m + 1, len(model.outputs)), model.states,
                              model.controls, model.outputs, meta,
                              complete=not terminated_any[i]))
    return out


def trajectory_metrics(task: Task, traj: Trajectory) -> dict[str, float]:
    """The figures of one rollout: ``return``, ``success``, ``held_at_end``, the task's metrics
    (final error, tracking errors), every cost term (``cost_<name>``, unweighted, trapezoidal
    rule as for OCP solutions), ``effort`` (∫Σu² dt [s]), ``metabolic_cost_w_per_kg`` (mean
    metabolic power [W/kg]), ``metabolic_energy_j_per_kg`` and ``max_fibre_strain`` [-]."""
    c = np.asarray(traj.metadata.get("instance_vector", task.instance), dtype=float)
    p = _output_parameters(task, traj.t, c, traj.x)
    out: dict[str, float] = {"return": float(traj.metadata.get("return", math.nan)),
                             "success": float(bool(traj.metadata.get("is_success", False)))}
    if "held_at_end" in traj.metadata:
        out["held_at_end"] = float(bool(traj.metadata["held_at_end"]))
    out.update(task_metrics(task, traj, c))
    for term in task.terms:
        out[f"cost_{term.name}"] = term.evaluate(traj, p, c)
    muscles = traj.u[:, list(task.model.muscle_controls)]
    out["effort"] = float(np.sum(muscles[:-1] ** 2 * np.diff(traj.t)[:, None]))
    if "metabolic_power" in traj.output_names:
        energy = metabolic(task.model, 1.0, n_instance=len(c)).evaluate(traj, p, c)
        out["metabolic_energy_j_per_kg"] = energy
        out["metabolic_cost_w_per_kg"] = energy / max(traj.duration, 1e-12)
    strains = [traj[n] for n in traj.output_names if n.startswith("fibre_strain_")]
    if strains:
        out["max_fibre_strain"] = float(np.max(strains))
    return out


def summarise(values: Sequence[Mapping[str, float]]) -> dict[str, dict[str, float]]:
    """Mean, standard deviation, median, 5th and 95th percentiles of each metric."""
    keys = sorted({k for v in values for k in v})
    out = {}
    for key in keys:
        a = np.array([v[key] for v in values if key in v], dtype=float)
        a = a[np.isfinite(a)]
        if not len(a):
            continue
        out[key] = {"mean": float(a.mean()), "std": float(a.std()), "median": float(
            np.median(a)), "p05": float(np.percentile(a, 5)), "p95": float(np.percentile(a, 95)),
            "n": int(len(a))}
    return out


def evaluate(run_dir: str | Path, *, episodes: int = 100, seed: int = 0,
             out: str | Path) -> dict[str, Any]:
    """Deterministic rollouts of the run's policy on ``episodes`` instances drawn with
    ``seed`` (the family's distribution, the env's fixed options kept), written to ``out``:
    ``trajectories/episode_<i>`` (Trajectory.save), ``metrics.json`` (per-metric mean and
    spread, success rate, per-episode values) and ``figures/`` (joint angles, excitations, hand
    paths). Returns the metrics."""
    from brachium.rl import ENVIRONMENTS
    from brachium.rl.config import make_config
    from brachium.tasks import family

    if isinstance(episodes, bool) or int(episodes) != episodes or episodes < 1:
        raise ParameterError(f"episodes must be an integer >= 1, got {episodes!r}")
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ParameterError(f"seed must be an integer >= 0, got {seed!r}")
    policy = load_policy(run_dir)
    fam_name, defaults = ENVIRONMENTS[policy.env_id]
    fixed = dict(make_config(fam_name, **{**defaults, **policy.env_options}).fixed)
    rng = np.random.default_rng(seed)
    fam = family(fam_name)
    instances = [fam.sample(rng, policy.task.model, fixed) for _ in range(int(episodes))]
    trajectories = rollout(policy, instances, deterministic=True)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    per_episode = []
    for i, traj in enumerate(trajectories):
        traj.save(out / "trajectories" / f"episode_{i:04d}")
        per_episode.append(trajectory_metrics(policy.task, traj))
    stats = summarise(per_episode)
    metrics = {"run_dir": str(run_dir), "env_id": policy.env_id, "algo": policy.algo,
               "episodes": int(episodes), "seed": int(seed),
               "success_rate": stats.get("success", {}).get("mean", 0.0),
               "held_at_end_rate": stats.get("held_at_end", {}).get("mean"),
               "metrics": stats, "episodes_detail": per_episode, "instances": instances}
    write_file(out / "metrics.json", json.dumps(jsonable(metrics), indent=2).encode())
    rollout_figures(policy.task, trajectories, out / "figures")
    return metrics


def rollout_figures(task: Task, trajectories: Sequence[Trajectory], directory: Path
                    ) -> list[Path]:
    """Joint angles, excitations and (for an arm) hand paths of up to 20 rollouts, overlaid
    (successful episodes in colour, failures in grey)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory.mkdir(parents=True, exist_ok=True)
    shown = list(trajectories)[:20]
    written = []

    def colour(traj: Trajectory, i: int) -> Any:
        return f"C{i % 10}" if traj.metadata.get("is_success") else "0.6"

    angles = [task.model.states[i] for i in task.model.coordinates]
    fig, axes = plt.subplots(len(angles), 1, figsize=(7, 3 * len(angles)), squeeze=False)
    for ax, name in zip(axes[:, 0], angles, strict=True):
        for i, traj in enumerate(shown):
            ax.plot(traj.t, np.degrees(traj[name]), color=colour(traj, i), lw=1)
            if task.target is not None and name in task.target.names:
                goal = traj.metadata["instance_vector"][task.target.names.index(name)]
                ax.axhline(math.degrees(goal), color=colour(traj, i), ls=":", lw=0.8)
        ax.set(ylabel=f"{name} [deg]")
    axes[-1, 0].set(xlabel="time [s]")
    axes[0, 0].set(title="Joint angles (dotted: targets; grey: failed episodes)")
    fig.tight_layout()
    fig.savefig(directory / "joint_angles.png", dpi=110)
    plt.close(fig)
    written.append(directory / "joint_angles.png")

    muscles = [task.model.controls[j] for j in task.model.muscle_controls]
    fig, axes = plt.subplots(len(muscles), 1, figsize=(7, 2.2 * len(muscles)), sharex=True,
                             squeeze=False)
    for j, (ax, name) in enumerate(zip(axes[:, 0], muscles, strict=True)):
        for i, traj in enumerate(shown):
            ax.step(traj.t, traj.u[:, task.model.muscle_controls[j]], where="post",
                    color=colour(traj, i), lw=1)
        ax.set(ylabel=f"{name} [-]", ylim=(-0.05, 1.05))
    axes[-1, 0].set(xlabel="time [s]")
    axes[0, 0].set(title="Excitations")
    fig.tight_layout()
    fig.savefig(directory / "excitations.png", dpi=110)
    plt.close(fig)
    written.append(directory / "excitations.png")

    if shown and "hand_x" in shown[0].output_names:
        fig, ax = plt.subplots(figsize=(5, 5))
        for i, traj in enumerate(shown):
            ax.plot(traj["hand_x"], traj["hand_y"], color=colour(traj, i), lw=1)
            ref = task.reference_values(traj.t, np.asarray(traj.metadata["instance_vector"]))
            if ref is not None and i == 0:
                ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1, label="reference")
            if task.target is not None and task.target.kind == "output":
                goal = task.target.values(np.asarray(traj.metadata["instance_vector"]))
                ax.plot(*goal[:2], "x", color=colour(traj, i))
        ax.set(xlabel="hand x [m]", ylabel="hand y [m]", title="Hand paths", aspect="equal")
        fig.tight_layout()
        fig.savefig(directory / "hand_paths.png", dpi=110)
        plt.close(fig)
        written.append(directory / "hand_paths.png")
    return written


__all__ = ["RunNotFoundError", "TrainedPolicy", "evaluate", "load_policy", "rollout",
           "rollout_figures", "summarise", "trajectory_metrics"]
