"""Trained policies: loading a run, deterministic rollouts as Trajectories, metrics.

:func:`load_policy` reads a run directory written by :func:`brachium.rl.training.train`;
:func:`rollout` runs one episode per task instance, all instances stepped together on one
batched environment, and returns Trajectories in the format of OCP solutions (``t`` on the
control grid, ``x`` the states, ``u`` the excitations held over each interval with the last row
repeated, ``y`` every output of the model); :func:`evaluate` writes them with ``metrics.json``
and figures into a run directory (:mod:`brachium.runs`). Every metric comes from the one scoring
path, :func:`brachium.tasks.metrics.trajectory_metrics`, which also scores OCP solutions in
``brachium compare``; this module adds only what belongs to RL, the episode's ``return``.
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

from brachium import plotting
from brachium.errors import BrachiumError, ParameterError, check_int
from brachium.statistics import describe_each
from brachium.tasks import Task
from brachium.tasks import metrics as scoring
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


def _read_config(path: Path) -> dict[str, Any]:
    """A training run's config.json; RunFileError naming it when it is damaged."""
    from brachium.errors import RunFileError

    try:
        config = json.loads(path.read_text())
        if not isinstance(config, dict):
            raise ValueError("not a JSON object")
        for key in ("env_id", "algo"):
            if not isinstance(config.get(key), str):
                raise ValueError(f"no {key!r}")
    except (OSError, ValueError) as exc:
        raise RunFileError(f"{path}: damaged ({' '.join(str(exc).split())}); not a readable "
                           f"training run configuration") from None
    return config


def is_apg_run(run_dir: str | Path) -> bool:
    """Whether ``run_dir`` holds a run of the gradient-trained learner (its config.json says
    ``apg``, :mod:`brachium.rl.apg`)."""
    from brachium.rl.apg.training import ALGO

    path = Path(run_dir) / "config.json"
    if not path.exists():
        return False
    try:
        return json.loads(path.read_text()).get("algo") == ALGO
    except (OSError, ValueError):
        return False


def load_apg_policy(run_dir: str | Path) -> TrainedPolicy:
    """The :class:`TrainedPolicy` of a finished apg run (its ``model`` an
    :class:`~brachium.rl.apg.policy.MLPPolicy`); RunNotFoundError if it has no policy file."""
    from brachium.rl import environment_config
    from brachium.rl.apg.policy import Architecture, MLPPolicy, RampIn, RateOutput
    from brachium.rl.apg.training import ALGO, POLICY_FILE
    from brachium.tasks import family

    run_dir = Path(run_dir)
    if not (run_dir / POLICY_FILE).exists():
        raise RunNotFoundError(f"{run_dir} holds no finished training run ({POLICY_FILE}; "
                               "interrupted: rerun the same brachium train command to "
                               "resume it)")
    config = json.loads((run_dir / "config.json").read_text())
    with np.load(run_dir / POLICY_FILE) as data:
        residual = tuple(int(i) for i in data["residual"]) if "residual" in data.files else ()
        rate = RateOutput(tuple(int(i) for i in data["rate_previous"]),
                          tuple(int(i) for i in data["rate_start"]), int(data["rate_time"]),
                          float(data["rate_step"]), float(data["rate_floor"])) \
            if "rate_previous" in data.files else None
        ramp = RampIn(tuple(int(i) for i in data["ramp_start"]), int(data["ramp_time"]),
                      float(data["ramp_tau"]),
                      float(data["ramp_spread"]) if "ramp_spread" in data.files else 0.0) \
            if "ramp_start" in data.files else None
        arch = Architecture(int(data["n_obs"]), tuple(int(h) for h in data["hidden"]),
                            int(data["n_act"]), residual, rate, ramp)
        theta = data["theta"].copy()
    env_id, options = config["env_id"], dict(config.get("env_options", {}))
    env_config = environment_config(env_id, options)
    fam_name = env_config.family
    task = family(fam_name).build(**dict(env_config.task_options), **dict(env_config.fixed))
    return TrainedPolicy(env_id, options, task, fam_name, MLPPolicy(arch, theta), None, ALGO,
                         run_dir, config)


def load_policy(run_dir: str | Path) -> TrainedPolicy:
    """The trained policy of a finished run directory (``model.zip``, ``config.json``,
    ``vecnormalize.pkl`` if it normalised observations), every file checked before use.

    Raises:
        RunNotFoundError: no directory, or no finished run in it (an interrupted one says
            how to resume it).
        RunFileError: one line naming the file: a file the run's manifest lists is missing or
            not the bytes it records (checked first), ``config.json`` does not parse,
            ``model.zip`` or ``vecnormalize.pkl`` does not load, or the run trained with
            normalised observations and its ``vecnormalize.pkl`` is gone (the policy is
            never run without its normalisation).
    """
    from brachium import manifest
    from brachium.errors import RunFileError
    from brachium.rl import ENVIRONMENTS, environment_config
    from brachium.rl.agents import load_model
    from brachium.tasks import family

    run_dir = Path(run_dir)
    if is_apg_run(run_dir):  # analytic policy gradients: policy.npz, no SB3 model
        return load_apg_policy(run_dir)
    config_path, model_path = run_dir / "config.json", run_dir / "model.zip"
    if not run_dir.is_dir():
        raise RunNotFoundError(f"{run_dir} holds no finished training run (no such directory)")
    if not config_path.exists() or not model_path.exists():
        hint = " (interrupted: rerun the same brachium train command to resume it)" \
            if config_path.exists() else ""
        raise RunNotFoundError(f"{run_dir} holds no finished training run (config.json and "
                               f"model.zip){hint}")
    manifest.check(run_dir, ["config.json"])
    config = _read_config(config_path)
    if config["env_id"] not in ENVIRONMENTS:
        raise RunFileError(f"{config_path}: unknown environment {config['env_id']!r}")
    normalised = bool((config.get("hyperparameters") or {}).get("normalize"))
    vecnormalize_path = run_dir / "vecnormalize.pkl"
    manifest.check(run_dir, ["model.zip", "vecnormalize.pkl"])
    if normalised and not vecnormalize_path.exists():
        raise RunFileError(f"{vecnormalize_path}: missing; the run trained with normalised "
                           f"observations, and its policy is not run without them")
    env_id, options = config["env_id"], dict(config.get("env_options", {}))
    env_config = environment_config(env_id, options)
    fam_name = env_config.family
    task = family(fam_name).build(**dict(env_config.task_options), **dict(env_config.fixed))
    try:
        model = load_model(config["algo"], model_path, device="cpu")
    except Exception as exc:  # a truncated zip, a foreign file: whatever SB3 raises
        raise RunFileError(f"{model_path}: cannot be loaded ({type(exc).__name__}: "
                           f"{' '.join(str(exc).split())[:200]})") from None
    vecnormalize = None
    if vecnormalize_path.exists():
        vecnormalize = _load_vecnormalize(vecnormalize_path)
    return TrainedPolicy(env_id, options, task, fam_name, model, vecnormalize, config["algo"],
                         run_dir, config)


def _load_vecnormalize(path: Path) -> Any:
    """The frozen VecNormalize statistics pickled at ``path``; RunFileError naming it when
    they do not load or are not VecNormalize statistics."""
    from stable_baselines3.common.vec_env import VecNormalize

    from brachium.errors import RunFileError

    try:
        with path.open("rb") as f:
            vecnormalize = pickle.load(f)
    except Exception as exc:  # garbage bytes raise anything from UnpicklingError to KeyError
        raise RunFileError(f"{path}: cannot be loaded ({type(exc).__name__}: "
                           f"{' '.join(str(exc).split())[:200]})") from None
    if not isinstance(vecnormalize, VecNormalize):
        raise RunFileError(f"{path}: holds a {type(vecnormalize).__name__}, not the "
                           f"VecNormalize statistics of the run")
    vecnormalize.training = False
    vecnormalize.norm_reward = False
    return vecnormalize


def rollout(policy: TrainedPolicy, instances: Sequence[Mapping[str, Any]],
            deterministic: bool = True) -> list[Trajectory]:
    """One episode per instance-options dict (``brachium.tasks.FAMILIES[name].sample``'s
    output), stepped together with ``terminate_on_success=False`` so each spans the task
    duration (an episode that leaves the joint range stops there).

    Each Trajectory has ``metadata``: ``instance``, ``source`` (``brachium.rl``), ``env_id``,
    ``algo``, ``return`` (sum of rewards; the success bonus is paid once), ``is_success``
    (the environment's success, which ends a training episode: DWELL_STEPS consecutive steps
    in the target band at some time; the circle: RMS error < 1 cm over the episode; the
    scored ``success`` is :func:`trajectory_metrics`'s, held at the end), ``instance_vector``
    (what the scoring path reads), ``terminated``, ``model``, ``task``; ``complete`` is False
    for an episode that left the joint range.
    """
    from brachium.rl import environment_config
    from brachium.rl.batch import Batch

    if not instances:
        raise ParameterError("rollout needs at least one instance")
    config = environment_config(policy.env_id,
                                {**policy.env_options, "terminate_on_success": False})
    n = len(instances)
    batch = Batch(config, n)
    rows = np.arange(n)
    batch.reset_rows(rows, [np.random.default_rng(0) for _ in rows],
                     [dict(o) for o in instances])
    task = batch.task
    has_target = task.target is not None
    episodes = batch.run_episodes(
        lambda k: policy.predict(batch.observe(rows), deterministic=deterministic))
    out = []
    for i in range(n):
        meta = {"instance": dict(batch.instances[i]), "source": "brachium.rl",
                "env_id": policy.env_id, "env_options": dict(policy.env_options),
                "algo": policy.algo, "deterministic": deterministic,
                "return": float(episodes.returns[i]),
                "is_success": bool(episodes.reached[i] if has_target
                                   else episodes.success[i]),
                "terminated": bool(episodes.failed[i])}
        out.append(held_trajectory(task, episodes.x[:, i], episodes.u[:, i],
                                   int(episodes.length[i]), batch.c[i].copy(),
                                   config.control_dt, batch.n_substeps, meta,
                                   complete=not episodes.failed[i]))
    return out


def held_trajectory(task: Task, x: np.ndarray, u: np.ndarray, steps: int, c: np.ndarray,
                    control_dt: float, substeps: int, metadata: Mapping[str, Any], *,
                    complete: bool, p_offset: tuple[list[int], np.ndarray] | None = None
                    ) -> Trajectory:
    """One row of a closed-loop rollout as a Trajectory: its first ``steps`` control
    intervals of ``control_dt`` [s], states ``x`` (≥ steps + 1, nx) and held controls ``u``
    (≥ steps, nu), the outputs at the task's parameters for instance ``c`` (plus
    ``p_offset = (indices, values per step)``, e.g. a hand-force pulse), and ``metadata``
    with the model, task, instance vector and ``HOLD_SUBSTEPS`` (``substeps``, so that the
    scoring path integrates the running costs as the simulation did) added."""
    model = task.model
    m = int(steps)
    t = control_dt * np.arange(m + 1)
    x = np.asarray(x)[: m + 1]
    u = np.vstack([u[:m], u[m - 1][None]])
    p = scoring.evaluation_parameters(task, t, x, c, periodic=False)
    if p_offset is not None and len(p_offset[0]):
        index, values = p_offset
        p[:, index] += np.vstack([values[:m], values[m - 1][None]])
    y = np.asarray(model.output_function.map(m + 1)(x.T, u.T, p.T)).T
    meta = {"model": model.name, "model_options": dict(model.options),
            "task": dict(task.metadata), "instance_vector": np.asarray(c).tolist(),
            **dict(metadata), scoring.HOLD_SUBSTEPS: int(substeps)}
    return Trajectory(t, x, u, y.reshape(m + 1, len(model.outputs)), model.states,
                      model.controls, model.outputs, meta, complete=complete)


def trajectory_metrics(task: Task, traj: Trajectory) -> dict[str, float]:
    """The figures of one rollout: every metric of the one scoring path
    (:func:`brachium.tasks.metrics.trajectory_metrics`, on the instance the rollout records)
    and the episode's ``return`` (the sum of its rewards)."""
    return {"return": float(traj.metadata.get("return", math.nan)),
            **scoring.trajectory_metrics(task, traj)}


def draw_instances(policy: TrainedPolicy, episodes: int, seed: int) -> list[dict[str, Any]]:
    """``episodes`` instance-option dicts drawn with ``seed`` from the policy's task family
    (the environment's fixed options kept): the instances of :func:`evaluate` and, drawn the
    same way, of ``brachium compare --seed``."""
    from brachium.rl import environment_config
    from brachium.tasks import family

    config = environment_config(policy.env_id, policy.env_options)
    fixed = dict(config.fixed)
    rng = np.random.default_rng(seed)
    fam = family(config.family)
    return [fam.sample(rng, policy.task.model, fixed) for _ in range(episodes)]


def _score(policy: TrainedPolicy, instances: Sequence[Mapping[str, Any]], run: Any,
           prefix: str, seed: int, reference_effort: Sequence[float | None] | None = None
           ) -> dict[str, Any]:
    """Roll ``policy`` out on ``instances``, save the trajectories under ``prefix`` in the
    run directory ``run`` and return the metrics (:func:`evaluate`'s ``metrics.json``); with
    ``reference_effort`` (the OCP's effort of each instance, None where unknown) each episode
    also gets ``effort_ratio`` = effort / the OCP's."""
    trajectories = rollout(policy, instances, deterministic=True)
    per_episode = []
    for i, traj in enumerate(trajectories):
        run.save_trajectory(traj, f"{prefix}trajectories/episode_{i:04d}")
        row = trajectory_metrics(policy.task, traj)
        if reference_effort is not None and reference_effort[i] is not None:
            row["effort_ratio"] = row["effort"] / float(reference_effort[i])
        per_episode.append(row)
    stats = describe_each(per_episode, seed=seed)
    return {"env_id": policy.env_id, "algo": policy.algo, "episodes": len(instances),
            "seed": seed, "success_rate": stats.get("success", {}).get("mean", 0.0),
            "reached_rate": stats.get("reached", {}).get("mean"),
            "metrics": stats, "episodes_detail": per_episode, "instances": list(instances),
            "trajectories": trajectories}


def evaluate(run_dir: str | Path, *, episodes: int = 100, seed: int = 0,
             out: str | Path, argv: Sequence[str] = ()) -> dict[str, Any]:
    """Deterministic rollouts of the run's policy on ``episodes`` instances drawn with
    ``seed`` (:func:`draw_instances`: the family's distribution, the env's fixed options
    kept), written to the run directory ``out`` (:func:`brachium.runs.run_directory`, replaced
    as a whole): ``trajectories/episode_<i>`` (Trajectory.save), ``metrics.json`` (per metric
    :func:`brachium.statistics.describe`: mean, spread, percentiles, IQM with its 95 %
    bootstrap interval; success rate = held at the end, reached rate; per-episode values),
    ``figures/`` (joint angles, excitations, hand paths) and ``summary.json``. Returns the
    metrics.

    Raises:
        ParameterError: ``episodes`` outside [1, 100000] or ``seed`` outside [0, 2**32).
        OutputDirectoryError: ``out`` cannot be used: unusable, a foreign non-empty
            directory, or a resumable run (a training run, a compare, a sweep); checked
            before the policy is loaded.
        RunNotFoundError, RunFileError: ``run_dir`` holds no finished run, or a missing or
            damaged file (:func:`load_policy`).
        Interrupted: SIGINT or SIGTERM arrived (what was written is kept beside ``out``).
    """
    from brachium.runs import check_output_directory, run_directory

    episodes = check_int("episodes", episodes, 1, 100_000)
    seed = check_int("seed", seed, 0, 2**32 - 1)
    check_output_directory(out, command="evaluate")
    policy = load_policy(run_dir)
    run = run_directory(out, command="evaluate", argv=argv, reraise=True)
    instances = draw_instances(policy, episodes, seed)
    metrics: dict[str, Any] = {}
    with run:
        run.summary(run_dir=str(run_dir), env_id=policy.env_id, algo=policy.algo,
                    episodes=episodes, seed=seed)
        metrics = _score(policy, instances, run, "", seed)
        trajectories = metrics.pop("trajectories")
        metrics = {"run_dir": str(run_dir), **metrics}
        run.write_json("metrics.json", metrics)
        rollout_figures(policy.task, trajectories, run.file("figures"),
                        metadata=run.png_metadata)
        run.summary(complete=True, success_rate=metrics["success_rate"],
                    reached_rate=metrics["reached_rate"])
    return metrics


#: the per-run figures that :func:`evaluate_runs` aggregates across runs (seeds): the rate of
#: held at the end, of reached, and the median of each episode metric named
ACROSS_RUNS = ("success_rate", "reached_rate", "effort", "effort_ratio",
               "final_angle_error_deg", "final_hand_error_m", "rms_tracking_error_m", "return")


def run_directories(paths: Sequence[str | Path]) -> list[Path]:
    """The training runs named by ``paths``: a run directory itself (it has ``config.json``),
    or a directory of seeds (``brachium train --seeds``: its ``seed-<K>`` runs, by K).

    Raises:
        RunNotFoundError: a path is neither (named), or a run is named twice.
    """
    found: list[Path] = []
    for path in map(Path, paths):
        if (path / "config.json").exists():
            found.append(path)
            continue
        seeds = sorted((p for p in path.glob("seed-*") if (p / "config.json").exists()),
                       key=lambda p: int(p.name.split("-", 1)[1])
                       if p.name.split("-", 1)[1].isdigit() else -1)
        if not seeds:
            raise RunNotFoundError(f"{path} holds no finished training run (no config.json) "
                                   "and no directory of seeds (seed-<K>/config.json)")
        found.extend(seeds)
    resolved = [p.resolve() for p in found]
    if len(set(resolved)) != len(resolved):
        raise RunNotFoundError(f"a run is named twice among {[str(p) for p in paths]}")
    return found


def _labels(runs: Sequence[Path]) -> list[str]:
    """A unique label of each run: its directory name, with its parent's where names repeat."""
    names = [p.name for p in runs]
    return [f"{p.parent.name}/{p.name}" if names.count(p.name) > 1 else p.name for p in runs]


def evaluate_runs(run_dirs: Sequence[str | Path], *, episodes: int = 100, seed: int = 0,
                  out: str | Path, argv: Sequence[str] = (),
                  reference_effort: Sequence[float | None] | None = None) -> dict[str, Any]:
    """:func:`evaluate` of several runs (the seeds of one learner; a directory of seeds
    counts as its runs, :func:`run_directories`) on the **same** ``episodes`` instances,
    with the figures of each run and their aggregate across runs.

    ``out`` (replaced as a whole) holds ``runs/<label>/metrics.json`` and ``.../trajectories/``
    per run, and ``metrics.json``: ``runs`` (label, run directory, training seed and the
    :data:`ACROSS_RUNS` figures of each: rates, and per-episode medians), and ``across_runs``:
    :func:`brachium.statistics.describe` of each figure over the runs (mean, IQM with its 95 %
    percentile-bootstrap interval, Agarwal et al. 2021). ``reference_effort`` (the OCP's
    effort on each instance, from stored OCP solutions of the same instances, None where
    unknown) adds ``effort_ratio``; a run is an interval's sample, so five seeds give a wide
    interval, as they should.

    Raises:
        ParameterError: bad ``episodes`` or ``seed``, runs of different environments or
            fixed options (they would not see the same instances), a ``reference_effort``
            of another length.
        OutputDirectoryError, RunNotFoundError, RunFileError: as :func:`evaluate`.
    """
    from brachium.runs import check_output_directory, run_directory

    episodes = check_int("episodes", episodes, 1, 100_000)
    seed = check_int("seed", seed, 0, 2**32 - 1)
    check_output_directory(out, command="evaluate")
    runs = run_directories(run_dirs)
    policies = [load_policy(r) for r in runs]
    instances = draw_instances(policies[0], episodes, seed)
    for r, policy in zip(runs[1:], policies[1:], strict=True):
        if policy.env_id != policies[0].env_id or \
                draw_instances(policy, episodes, seed) != instances:
            raise ParameterError(f"{r} was trained on {policy.env_id} with options "
                                 f"{policy.env_options}, which draw other instances than "
                                 f"{runs[0]} ({policies[0].env_id}, "
                                 f"{policies[0].env_options})")
    if reference_effort is not None and len(reference_effort) != episodes:
        raise ParameterError(f"reference_effort has {len(reference_effort)} values for "
                             f"{episodes} episodes")
    labels = _labels(runs)
    run = run_directory(out, command="evaluate", argv=argv, reraise=True)
    result: dict[str, Any] = {}
    with run:
        run.summary(run_dirs=[str(r) for r in runs], episodes=episodes, seed=seed)
        rows = []
        for label, r, policy in zip(labels, runs, policies, strict=True):
            metrics = _score(policy, instances, run, f"runs/{label}/", seed, reference_effort)
            metrics.pop("trajectories")
            run.write_json(f"runs/{label}/metrics.json", {"run_dir": str(r), **metrics})
            row: dict[str, Any] = {"label": label, "run_dir": str(r),
                                   "training_seed": policy.config.get("seed")}
            for key in ACROSS_RUNS:
                if key.endswith("_rate"):
                    row[key] = metrics[key]
                elif key in metrics["metrics"]:
                    row[key] = metrics["metrics"][key]["median"]
            rows.append(row)
        figures = [{k: v for k, v in row.items() if k in ACROSS_RUNS and v is not None}
                   for row in rows]
        result = {"env_id": policies[0].env_id, "episodes": episodes, "seed": seed,
                  "instances": instances, "runs": rows,
                  "across_runs": describe_each(figures, seed=seed),
                  "note": "per run: success_rate (held at the end) and reached_rate over the "
                          "episodes, medians over the episodes of the other figures; "
                          "across_runs: their statistics over the runs"}
        run.write_json("metrics.json", result)
        across = result["across_runs"]
        run.summary(complete=True, runs=len(runs),
                    success_rate_iqm=across.get("success_rate", {}).get("iqm"))
    return result


def rollout_figures(task: Task, trajectories: Sequence[Trajectory], directory: Path, *,
                    metadata: Mapping[str, str] | None = None) -> list[Path]:
    """Joint angles, excitations and (for an arm) hand paths of up to 20 rollouts, overlaid
    (episodes that succeed, held at the end, in colour; the others in grey); ``metadata``
    goes into each PNG's text chunks."""
    shown = list(trajectories)[:20]
    held = [scoring.target_figures(task, traj).get("success", 0.0) == 1.0 for traj in shown]
    written = []

    def colour(i: int) -> Any:
        return f"C{i % 10}" if held[i] else "0.6"

    angles = [task.model.states[i] for i in task.model.coordinates]
    fig, axes = plotting.subplots(len(angles), 1, figsize=(7, 3 * len(angles)), squeeze=False)
    for ax, name in zip(axes[:, 0], angles, strict=True):
        for i, traj in enumerate(shown):
            ax.plot(traj.t, np.degrees(traj[name]), color=colour(i), lw=1)
            if task.target is not None and name in task.target.names:
                goal = scoring.instance_of(task, traj)[task.target.instance_slice[0]
                                                       + task.target.names.index(name)]
                ax.axhline(math.degrees(goal), color=colour(i), ls=":", lw=0.8)
        ax.set(ylabel=f"{name} [deg]")
    axes[-1, 0].set(xlabel="time [s]")
    axes[0, 0].set(title="Joint angles (dotted: targets; grey: not held at the end)")
    written.append(plotting.save(fig, directory / "joint_angles.png", metadata=metadata))

    muscles = [task.model.controls[j] for j in task.model.muscle_controls]
    fig, axes = plotting.subplots(len(muscles), 1, figsize=(7, 2.2 * len(muscles)),
                                  sharex=True, squeeze=False)
    for j, (ax, name) in enumerate(zip(axes[:, 0], muscles, strict=True)):
        for i, traj in enumerate(shown):
            ax.step(traj.t, traj.u[:, task.model.muscle_controls[j]], where="post",
                    color=colour(i), lw=1)
        ax.set(ylabel=f"{name} [-]", ylim=(-0.05, 1.05))
    axes[-1, 0].set(xlabel="time [s]")
    axes[0, 0].set(title="Excitations")
    written.append(plotting.save(fig, directory / "excitations.png", metadata=metadata))

    if shown and "hand_x" in shown[0].output_names:
        fig, ax = plotting.subplots(figsize=(5, 5))
        for i, traj in enumerate(shown):
            c = scoring.instance_of(task, traj)
            ax.plot(traj["hand_x"], traj["hand_y"], color=colour(i), lw=1)
            ref = task.reference_values(traj.t, c)
            if ref is not None and i == 0:
                ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1, label="reference")
            if task.target is not None and task.target.kind == "output":
                ax.plot(*task.target.values(c)[:2], "x", color=colour(i))
        ax.set(xlabel="hand x [m]", ylabel="hand y [m]", title="Hand paths", aspect="equal")
        written.append(plotting.save(fig, directory / "hand_paths.png", metadata=metadata))
    return written


__all__ = ["ACROSS_RUNS", "RunNotFoundError", "TrainedPolicy", "draw_instances", "evaluate",
           "evaluate_runs", "held_trajectory", "is_apg_run", "load_apg_policy", "load_policy",
           "rollout", "rollout_figures", "run_directories", "trajectory_metrics"]
