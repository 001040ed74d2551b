"""Training runs: one directory per run, resumable after an interruption.

:func:`train` validates everything before it writes anything, then trains an SB3 agent on the
batched VecEnv (:func:`brachium.rl.make_vec_env`, wrapped in ``VecMonitor`` and, when the
hyperparameters say ``normalize``, ``VecNormalize``) with a periodic deterministic evaluation on
a separately seeded VecEnv and periodic checkpoints. The run directory::

    config.json            versions, seed, hyperparameters, env id and options, status
    summary.json           timesteps, wall time, last evaluation, interrupted / complete
    progress.csv           SB3's logger (rollout/*, train/*, eval/* incl. eval/success_rate)
    model.zip              the final model (+ vecnormalize.pkl with normalisation)
    checkpoints/           rl_model_<steps>_steps.zip (+ _vecnormalize_, _replay_buffer_)
    eval/                  evaluations.npz, best_model.zip (SB3's EvalCallback)
    figures/learning_curve.png

Rerunning :func:`train` with the same arguments into a directory whose run was interrupted
resumes from its last checkpoint (model, VecNormalize statistics, replay buffer) to the same
total number of timesteps; into a finished run it returns at once; into a directory holding a
different run it refuses.
"""

from __future__ import annotations

import csv
import json
import math
import re
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from brachium.atomic import jsonable, package_version, write_file
from brachium.errors import OutputDirectoryError, ParameterError, unknown_option
from brachium.trajectory import Trajectory

CHECKPOINT = re.compile(r"rl_model_(\d+)_steps\.zip$")
#: checkpoints kept in checkpoints/ (older ones are deleted)
KEEP_CHECKPOINTS = 2


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    return {"brachium": package_version("brachium"),
            "stable_baselines3": stable_baselines3.__version__,
            "gymnasium": gymnasium.__version__, "torch": torch.__version__,
            "numpy": np.__version__}


def _positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer) or \
            not math.isfinite(float(value)) or float(value) != math.floor(float(value)) or \
            value <= 0:
        raise ParameterError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _jsonable(value: Any) -> Any:
    """Plain JSON (Trajectory's conversion; other objects, e.g. classes, by their str)."""
    return json.loads(json.dumps(jsonable(value), default=str))


def plan(env_id: str, *, algo: str, timesteps: int | None = None, n_envs: int | None = None,
         seed: int = 0, hp: Mapping[str, Any] | None = None,
         **env_options: Any) -> dict[str, Any]:
    """The validated settings of a run (no file written, no environment built): the
    hyperparameters with overrides, the environment options (the file's ``env_kwargs``
    updated by ``env_options``), timesteps and rows. Raises a one-line BrachiumError on bad
    input."""
    from brachium.rl import ENVIRONMENTS
    from brachium.rl.agents import algorithm, hyperparameters
    from brachium.rl.core import make_config

    if env_id not in ENVIRONMENTS:
        raise unknown_option("environment", env_id, ENVIRONMENTS)
    algorithm(algo)
    params = hyperparameters(env_id, algo, hp)
    timesteps = _positive_int("timesteps", timesteps if timesteps is not None
                              else params.get("n_timesteps", 100_000))
    n_envs = _positive_int("n_envs", n_envs if n_envs is not None else params.get("n_envs", 1))
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ParameterError(f"seed must be an integer >= 0, got {seed!r}")
    options = {**dict(params.pop("env_kwargs", None) or {}), **env_options}
    family, defaults = ENVIRONMENTS[env_id]
    make_config(family, **{**defaults, **options})  # option names and values
    params["n_timesteps"], params["n_envs"] = timesteps, n_envs
    return {"env_id": env_id, "algo": algo, "seed": int(seed), "timesteps": timesteps,
            "n_envs": n_envs, "hyperparameters": _jsonable(params),
            "env_options": _jsonable(options)}


def _identity(run: Mapping[str, Any]) -> dict[str, Any]:
    keys = ("env_id", "algo", "seed", "timesteps", "n_envs", "hyperparameters", "env_options")
    return {k: run.get(k) for k in keys}


def latest_checkpoint(out: Path) -> tuple[int, Path] | None:
    """``(timesteps, path)`` of the newest model checkpoint in ``out/checkpoints``."""
    found = [(int(m.group(1)), p) for p in (out / "checkpoints").glob("rl_model_*_steps.zip")
             if (m := CHECKPOINT.search(p.name))]
    return max(found) if found else None


def _checkpoint_files(out: Path, steps: int) -> dict[str, Path]:
    base = out / "checkpoints"
    return {"model": base / f"rl_model_{steps}_steps.zip",
            "vecnormalize": base / f"rl_model_vecnormalize_{steps}_steps.pkl",
            "replay_buffer": base / f"rl_model_replay_buffer_{steps}_steps.pkl"}


def save_checkpoint(model: Any, out: Path, steps: int | None = None) -> Path:
    """Save ``model`` (with its VecNormalize statistics and replay buffer) as the checkpoint
    at ``steps`` (default: its timestep count) and delete all but the newest
    :data:`KEEP_CHECKPOINTS`."""
    steps = model.num_timesteps if steps is None else steps
    files = _checkpoint_files(out, steps)
    files["model"].parent.mkdir(parents=True, exist_ok=True)
    saved_count = model.num_timesteps
    model.num_timesteps = steps
    try:
        model.save(files["model"])
    finally:
        model.num_timesteps = saved_count
    if model.get_vec_normalize_env() is not None:
        model.get_vec_normalize_env().save(files["vecnormalize"])
    if getattr(model, "replay_buffer", None) is not None:
        model.save_replay_buffer(files["replay_buffer"])
    found = sorted(int(m.group(1)) for p in files["model"].parent.glob("rl_model_*_steps.zip")
                   if (m := CHECKPOINT.search(p.name)))
    for old in found[:-KEEP_CHECKPOINTS]:
        for path in _checkpoint_files(out, old).values():
            path.unlink(missing_ok=True)
    return files["model"]


def _checkpoint_callback(out: Path, freq: int, off_policy: bool) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class Checkpoints(BaseCallback):
        """Checkpoints every ``freq`` timesteps: off-policy after a step; on-policy at the
        start of a rollout, where the parameters and the timestep count agree."""

        def __init__(self) -> None:
            super().__init__()
            self.last = 0
            self.rollout_start = 0

        def _init_callback(self) -> None:
            self.last = self.rollout_start = self.model.num_timesteps

        def _on_rollout_start(self) -> None:
            self.rollout_start = self.model.num_timesteps
            if not off_policy and self.num_timesteps - self.last >= freq:
                save_checkpoint(self.model, out)
                self.last = self.num_timesteps

        def _on_step(self) -> bool:
            if off_policy and self.num_timesteps - self.last >= freq:
                save_checkpoint(self.model, out)
                self.last = self.num_timesteps
            return True

    return Checkpoints()


def _merge_progress(out: Path) -> None:
    """Append this session's progress.csv to the earlier sessions' (progress.prev.csv)."""
    prev, cur = out / "progress.prev.csv", out / "progress.csv"
    if not prev.exists():
        return
    rows, fields = [], []
    for path in (prev, cur):
        if path.exists() and path.stat().st_size:
            with path.open(newline="") as f:
                reader = csv.DictReader(f)
                fields += [k for k in reader.fieldnames or [] if k not in fields]
                rows += list(reader)
    with cur.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    prev.unlink()


def read_progress(out: str | Path) -> dict[str, np.ndarray]:
    """The columns of ``out/progress.csv`` as float arrays (NaN where empty)."""
    path = Path(out) / "progress.csv"
    if not path.exists() or not path.stat().st_size:
        return {}
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    keys = rows[0].keys() if rows else []

    def number(text: str | None) -> float:
        try:
            return float(text) if text not in (None, "") else math.nan
        except ValueError:
            return math.nan

    return {k: np.array([number(r.get(k)) for r in rows]) for k in keys}


def learning_curve_figure(out: str | Path, title: str = "") -> Path | None:
    """``out/figures/learning_curve.png``: mean training episode return and success rate
    (training episodes and the deterministic evaluations) against timesteps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = read_progress(out)
    steps = data.get("time/total_timesteps")
    if steps is None:
        return None
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for key, label in (("rollout/ep_rew_mean", "training episodes"),
                       ("eval/mean_reward", "deterministic evaluation")):
        if key in data and np.any(np.isfinite(data[key])):
            ok = np.isfinite(data[key])
            ax1.plot(steps[ok], data[key][ok], ".-" if "eval" in key else "-", label=label)
    ax1.set(ylabel="episode return", title=title or "learning curve")
    ax1.legend()
    for key, label in (("rollout/success_rate", "training episodes"),
                       ("eval/success_rate", "deterministic evaluation")):
        if key in data and np.any(np.isfinite(data[key])):
            ok = np.isfinite(data[key])
            ax2.plot(steps[ok], 100 * data[key][ok], ".-" if "eval" in key else "-",
                     label=label)
    ax2.set(xlabel="timesteps", ylabel="success [%]", ylim=(-2, 102))
    ax2.legend()
    path = Path(out) / "figures" / "learning_curve.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _wrap(venv: Any, normalize: Any, gamma: float, training: bool) -> Any:
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    venv = VecMonitor(venv, info_keywords=("is_success",))
    if normalize:
        kwargs = dict(normalize) if isinstance(normalize, Mapping) else {}
        kwargs.setdefault("gamma", gamma)
        venv = VecNormalize(venv, training=training, **kwargs)
        if not training:
            venv.norm_reward = False
    return venv


def train(env_id: str, *, algo: str, out: str | Path, timesteps: int | None = None,
          n_envs: int | None = None, seed: int = 0, hp: Mapping[str, Any] | None = None,
          demonstrations: Sequence[Trajectory] | None = None, progress: bool = True,
          callback: Any = None, **env_options: Any) -> Path:
    """Train ``algo`` (ppo, sac, dqn, ddqn) on ``env_id`` into the run directory ``out``.

    Args:
        env_id: a registered environment (``brachium/ElbowReach-v0``, ...).
        algo: the algorithm (:data:`brachium.rl.agents.ALGOS`).
        out: the run directory (see the module docstring); an interrupted run there resumes.
        timesteps: total environment transitions (default: the hyperparameters'
            ``n_timesteps``); on-policy algorithms round up to whole rollouts.
        n_envs: rows of the VecEnv (default: the hyperparameters').
        seed: seeds the agent and the VecEnv (rows ``seed + i``); the evaluation VecEnv is
            seeded ``seed + 10_000``.
        hp: hyperparameter overrides (``{"learning_rate": 1e-3}``).
        demonstrations: Trajectories of the task (OCP solutions) to behaviour-clone the policy
            on before training (:mod:`brachium.rl.imitation`; PPO and SAC).
        progress: show SB3's progress bar.
        callback: an extra SB3 callback (or list of them).
        **env_options: environment options (``action_mode``, ``target_deg``, ...).

    Returns:
        ``out``. Raises KeyboardInterrupt after saving a checkpoint and marking the run
        ``interrupted`` when interrupted.
    """
    run = plan(env_id, algo=algo, timesteps=timesteps, n_envs=n_envs, seed=seed, hp=hp,
               **env_options)
    hparams = dict(run["hyperparameters"])
    if demonstrations is not None and algo not in ("ppo", "sac"):
        raise NotImplementedError(f"behaviour cloning from demonstrations is implemented for "
                                  f"ppo and sac, not {algo!r}")
    out = Path(out)
    previous = _previous_run(out, run)
    from brachium.rl import make_vec_env
    from brachium.rl.agents import algorithm, check_action_space

    options = run["env_options"]
    venv = make_vec_env(env_id, run["n_envs"], seed=seed, **options)
    check_action_space(algo, venv.action_space, venv.config.action_mode)
    if previous is not None and previous.get("status", {}).get("complete") and \
            (out / "model.zip").exists():
        return out

    import torch as th
    from stable_baselines3.common.callbacks import CallbackList, EvalCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
    from stable_baselines3.common.vec_env import VecNormalize

    from brachium.rl.agents import policy_kwargs, schedule

    cls = algorithm(algo)
    off_policy = issubclass(cls, OffPolicyAlgorithm)
    total = run["timesteps"]
    normalize = hparams.get("normalize", False)
    gamma = float(hparams.get("gamma", 0.99))
    kwargs = {k: v for k, v in hparams.items()
              if k not in ("n_envs", "n_timesteps", "policy", "normalize", "eval_freq",
                           "n_eval_episodes", "checkpoint_freq", "bc_epochs", "bc_lr",
                           "bc_batch_size", "policy_kwargs")}
    for key in ("learning_rate", "clip_range"):
        if key in kwargs:
            kwargs[key] = schedule(kwargs[key])

    out.mkdir(parents=True, exist_ok=True)
    started = time.time()
    wall_before = float((previous or {}).get("status", {}).get("wall_time_s", 0.0))
    config = {**run, "versions": _versions(), "torch_threads": th.get_num_threads(),
              "status": {"complete": False, "interrupted": False, "wall_time_s": wall_before,
                         "resumed_from": None}}
    checkpoint = latest_checkpoint(out)
    bc_stats = (previous or {}).get("status", {}).get("behaviour_cloning")
    if checkpoint is not None:
        steps, path = checkpoint
        files = _checkpoint_files(out, steps)
        wrapped = _wrap(venv, False, gamma, True)
        if normalize:
            wrapped = VecNormalize.load(str(files["vecnormalize"]), wrapped)
            wrapped.training = True
        model = cls.load(path, env=wrapped, device="cpu")
        if off_policy and files["replay_buffer"].exists():
            model.load_replay_buffer(files["replay_buffer"])
        config["status"]["resumed_from"] = steps
    else:
        wrapped = _wrap(venv, normalize, gamma, True)
        model = cls(hparams.get("policy", "MlpPolicy"), wrapped, seed=seed, device="cpu",
                    verbose=0, policy_kwargs=policy_kwargs(hparams.get("policy_kwargs")),
                    **kwargs)
        if demonstrations is not None:
            bc_stats = _pretrain(model, env_id, demonstrations, options, hparams, seed)
    config["status"]["behaviour_cloning"] = bc_stats
    _write_json(out / "config.json", config)

    if (out / "progress.csv").exists() and checkpoint is not None:
        (out / "progress.csv").replace(out / "progress.prev.csv")
    model.set_logger(configure(str(out), ["csv"]))
    eval_env = _wrap(make_vec_env(env_id, min(8, int(hparams.get("n_eval_episodes", 20))),
                                  seed=seed + 10_000, **options), normalize, gamma, False)
    n_envs_ = run["n_envs"]
    eval_freq = int(hparams.get("eval_freq", max(total // 10, n_envs_)))
    evaluation = EvalCallback(eval_env, n_eval_episodes=int(hparams.get("n_eval_episodes", 20)),
                              eval_freq=max(eval_freq // n_envs_, 1),
                              log_path=str(out / "eval"), best_model_save_path=str(out / "eval"),
                              deterministic=True, verbose=0)
    if checkpoint is not None:
        _restore_evaluations(evaluation, out / "eval" / "evaluations.npz")
    else:  # a new start: an interrupted first session's evaluations are stale
        (out / "eval" / "evaluations.npz").unlink(missing_ok=True)
    checkpoint_freq = int(hparams.get("checkpoint_freq", max(total // 5, n_envs_)))
    checkpoints = _checkpoint_callback(out, checkpoint_freq, off_policy)
    extra = [] if callback is None else (list(callback) if isinstance(callback, list | tuple)
                                         else [callback])
    callbacks = CallbackList([evaluation, checkpoints, *extra])
    remaining = total - model.num_timesteps
    try:
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=callbacks,
                        reset_num_timesteps=checkpoint is None, progress_bar=progress,
                        log_interval=1 if not off_policy else max(4 * n_envs_, 10))
    except KeyboardInterrupt:
        steps = model.num_timesteps if off_policy else checkpoints.rollout_start
        save_checkpoint(model, out, steps)
        _finish(out, config, model, started, interrupted=True, timesteps=steps)
        raise
    model.save(out / "model.zip")
    if normalize:
        model.get_vec_normalize_env().save(str(out / "vecnormalize.pkl"))
    _finish(out, config, model, started, interrupted=False, timesteps=model.num_timesteps)
    return out


def _previous_run(out: Path, run: Mapping[str, Any]) -> dict[str, Any] | None:
    """The config of the run in ``out`` if it is this run; None if ``out`` is new or empty;
    OutputDirectoryError if it holds something else."""
    if not out.exists():
        return None
    if not out.is_dir():
        raise OutputDirectoryError(f"--out {out} is a file, not a run directory")
    config_path = out / "config.json"
    if not config_path.exists():
        if any(out.iterdir()):
            raise OutputDirectoryError(f"--out {out} is not empty and holds no training run "
                                    "(no config.json); choose another directory")
        return None
    previous = json.loads(config_path.read_text())
    if _identity(previous) != _identity(run):
        differ = [k for k, v in _identity(run).items() if previous.get(k) != v]
        raise OutputDirectoryError(f"--out {out} holds another run (different "
                                f"{', '.join(differ)}); choose another directory to start a "
                                "new one, or repeat its arguments to resume it")
    return previous


def _pretrain(model: Any, env_id: str, demonstrations: Sequence[Trajectory],
              options: Mapping[str, Any], hparams: Mapping[str, Any], seed: int
              ) -> dict[str, Any]:
    from brachium.rl.imitation import behaviour_clone, demonstration_pairs

    t0 = time.perf_counter()
    obs, actions = demonstration_pairs(env_id, demonstrations, **options)
    venv = model.get_vec_normalize_env()
    if venv is not None:  # the statistics start from the demonstrations' observations
        venv.obs_rms.update(obs.astype(np.float64))
        obs = venv.normalize_obs(obs).astype(np.float32)
    stats = behaviour_clone(model, obs, actions, epochs=int(hparams.get("bc_epochs", 200)),
                            lr=float(hparams.get("bc_lr", 1e-3)),
                            batch_size=int(hparams.get("bc_batch_size", 256)), seed=seed)
    return {**stats, "n_demonstrations": len(demonstrations),
            "wall_time_s": time.perf_counter() - t0}


def _restore_evaluations(evaluation: Any, path: Path) -> None:
    """Start the EvalCallback's record from the earlier sessions' evaluations.npz."""
    if not path.exists():
        return
    with np.load(path) as data:
        evaluation.evaluations_timesteps = data["timesteps"].tolist()
        evaluation.evaluations_results = data["results"].tolist()
        evaluation.evaluations_length = data["ep_lengths"].tolist()
        if "successes" in data:
            evaluation.evaluations_successes = data["successes"].tolist()


def _finish(out: Path, config: dict[str, Any], model: Any, started: float, *,
            interrupted: bool, timesteps: int) -> None:
    wall = config["status"]["wall_time_s"] + time.time() - started
    config["status"].update(complete=not interrupted, interrupted=interrupted,
                            wall_time_s=wall, timesteps=int(timesteps))
    _write_json(out / "config.json", config)
    _merge_progress(out)
    try:
        learning_curve_figure(out, f"{config['algo']} on {config['env_id']}")
    except Exception as error:
        config["status"]["figure_error"] = repr(error)
    summary = {"env_id": config["env_id"], "algo": config["algo"], "seed": config["seed"],
               "timesteps": int(timesteps), "target_timesteps": config["timesteps"],
               "wall_time_s": wall, "complete": not interrupted, "interrupted": interrupted,
               "behaviour_cloning": config["status"].get("behaviour_cloning")}
    data = read_progress(out)
    for key in ("eval/success_rate", "eval/mean_reward", "rollout/success_rate",
                "rollout/ep_rew_mean"):
        values = data.get(key)
        if values is not None and np.any(np.isfinite(values)):
            summary[f"last_{key.replace('/', '_')}"] = float(values[np.isfinite(values)][-1])
    _write_json(out / "summary.json", summary)


def _write_json(path: Path, data: Mapping[str, Any]) -> None:
    write_file(path, json.dumps(_jsonable(data), indent=2).encode())


__all__ = ["latest_checkpoint", "learning_curve_figure", "plan",
           "read_progress", "save_checkpoint", "train"]
