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

import json
import pickle
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from brachium.atomic import jsonable, package_version, write_file, write_json
from brachium.errors import OutputDirectoryError, check_int, require_extra, unknown_option
from brachium.trajectory import Trajectory

require_extra("stable_baselines3", "rl", feature="brachium.rl.training")
require_extra("torch", "rl", feature="brachium.rl.training")

from brachium.rl.agents import TRAIN_KEYS  # noqa: E402 - after the extra's check
from brachium.rl.checkpoints import (  # noqa: E402
    Checkpoints,
    checkpoint_files,
    latest_checkpoint,
)
from brachium.rl.learning_curve import learning_curve_figure  # noqa: E402
from brachium.rl.progress import merge_progress, read_progress, set_aside  # noqa: E402


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    return {"brachium": package_version("brachium"),
            "stable_baselines3": stable_baselines3.__version__,
            "gymnasium": gymnasium.__version__, "torch": torch.__version__,
            "numpy": np.__version__}


def plan(env_id: str, *, algo: str, timesteps: int | None = None, n_envs: int | None = None,
         seed: int = 0, hp: Mapping[str, Any] | None = None,
         **env_options: Any) -> dict[str, Any]:
    """The validated settings of a run (no file written, no environment built): the
    hyperparameters with overrides, the environment options (the file's ``env_kwargs``
    updated by ``env_options``), timesteps and rows. Raises a one-line BrachiumError on bad
    input."""
    from brachium.rl import ENVIRONMENTS
    from brachium.rl.agents import algorithm, hyperparameters
    from brachium.rl.config import make_config

    if env_id not in ENVIRONMENTS:
        raise unknown_option("environment", env_id, ENVIRONMENTS)
    algorithm(algo)
    params = hyperparameters(env_id, algo, hp)
    timesteps = check_int("timesteps", timesteps if timesteps is not None
                          else params.get("n_timesteps", 100_000), low=1)
    n_envs = check_int("n_envs", n_envs if n_envs is not None else params.get("n_envs", 1),
                       low=1)
    seed = check_int("seed", seed, low=0)
    options = {**dict(params.pop("env_kwargs", None) or {}), **env_options}
    family, defaults = ENVIRONMENTS[env_id]
    make_config(family, **{**defaults, **options})  # option names and values
    params["n_timesteps"], params["n_envs"] = timesteps, n_envs
    return {"env_id": env_id, "algo": algo, "seed": int(seed), "timesteps": timesteps,
            "n_envs": n_envs, "hyperparameters": jsonable(params),
            "env_options": jsonable(options)}


def _identity(run: Mapping[str, Any]) -> dict[str, Any]:
    keys = ("env_id", "algo", "seed", "timesteps", "n_envs", "hyperparameters", "env_options")
    return {k: run.get(k) for k in keys}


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
    if algo == "apg":  # analytic policy gradients: brachium.rl.apg, no SB3 agent
        from brachium.rl.apg.training import train_apg

        return train_apg(env_id, out=out, timesteps=timesteps, n_envs=n_envs, seed=seed, hp=hp,
                         demonstrations=demonstrations, progress=progress, callback=callback,
                         **env_options)
    run = plan(env_id, algo=algo, timesteps=timesteps, n_envs=n_envs, seed=seed, hp=hp,
               **env_options)
    if demonstrations is not None and algo not in ("ppo", "sac"):
        raise NotImplementedError(f"behaviour cloning from demonstrations is implemented for "
                                  f"ppo and sac, not {algo!r}")
    out = Path(out)
    previous = _previous_run(out, run)
    from brachium.rl import make_vec_env
    from brachium.rl.agents import check_action_space

    venv = make_vec_env(env_id, run["n_envs"], seed=seed, **run["env_options"])
    check_action_space(algo, venv.action_space, venv.config.action_mode)
    status = (previous or {}).get("status", {})
    if status.get("complete") and (out / "model.zip").exists():
        return out

    import torch as th
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.logger import configure

    out.mkdir(parents=True, exist_ok=True)
    started = time.time()
    config = {**run, "versions": _versions(), "torch_threads": th.get_num_threads(),
              "status": {"complete": False, "interrupted": False,
                         "wall_time_s": float(status.get("wall_time_s", 0.0)),
                         "resumed_from": None}}
    checkpoint = latest_checkpoint(out)
    model, bc_stats = _agent(run, venv, out, checkpoint, demonstrations)
    config["status"]["resumed_from"] = None if checkpoint is None else checkpoint[0]
    config["status"]["behaviour_cloning"] = bc_stats if bc_stats is not None else \
        status.get("behaviour_cloning")
    write_json(out / "config.json", config)

    if checkpoint is not None:
        set_aside(out)
    model.set_logger(configure(str(out), ["csv"]))
    evaluation = _evaluation(run, out, resumed=checkpoint is not None)
    off_policy = _off_policy(algo)
    total, rows = run["timesteps"], run["n_envs"]
    checkpoints = Checkpoints(out, int(run["hyperparameters"].get(
        "checkpoint_freq", max(total // 5, rows))), off_policy)
    extra = [] if callback is None else (list(callback) if isinstance(callback, list | tuple)
                                         else [callback])
    remaining = total - model.num_timesteps
    try:
        if remaining > 0:
            model.learn(total_timesteps=remaining,
                        callback=CallbackList([evaluation, checkpoints, *extra]),
                        reset_num_timesteps=checkpoint is None, progress_bar=progress,
                        log_interval=1 if not off_policy else max(4 * rows, 10))
    except KeyboardInterrupt:
        steps = checkpoints.save_interrupted()
        _finish(out, config, started, interrupted=True, timesteps=steps)
        raise
    write_file(out / "model.zip", model.save)
    if model.get_vec_normalize_env() is not None:
        write_file(out / "vecnormalize.pkl",
                   lambda f: pickle.dump(model.get_vec_normalize_env(), f))
    _finish(out, config, started, interrupted=False, timesteps=model.num_timesteps)
    return out


def _off_policy(algo: str) -> bool:
    """Whether ``algo`` is off-policy (SAC, DQN: checkpoints after a step, a replay buffer)."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    from brachium.rl.agents import algorithm

    return issubclass(algorithm(algo), OffPolicyAlgorithm)


def _agent(run: Mapping[str, Any], venv: Any, out: Path, checkpoint: tuple[int, Path] | None,
           demonstrations: Sequence[Trajectory] | None) -> tuple[Any, dict[str, Any] | None]:
    """The agent on the wrapped ``venv``: loaded from ``checkpoint`` (with its VecNormalize
    statistics and replay buffer), or new (behaviour-cloned on ``demonstrations`` if given,
    with the cloning's statistics)."""
    from stable_baselines3.common.vec_env import VecNormalize

    from brachium.rl.agents import algorithm, policy_kwargs, schedule

    hparams = run["hyperparameters"]
    cls = algorithm(run["algo"])
    normalize = hparams.get("normalize", False)
    gamma = float(hparams.get("gamma", 0.99))
    if checkpoint is not None:
        steps, path = checkpoint
        files = checkpoint_files(out, steps)
        wrapped = _wrap(venv, False, gamma, True)
        if normalize:
            wrapped = VecNormalize.load(str(files["vecnormalize"]), wrapped)
            wrapped.training = True
        model = cls.load(path, env=wrapped, device="cpu")
        if _off_policy(run["algo"]) and files["replay_buffer"].exists():
            model.load_replay_buffer(files["replay_buffer"])
        return model, None
    kwargs = {k: v for k, v in hparams.items() if k not in (*TRAIN_KEYS, "policy_kwargs")}
    for key in ("learning_rate", "clip_range"):
        if key in kwargs:
            kwargs[key] = schedule(kwargs[key])
    model = cls(hparams.get("policy", "MlpPolicy"), _wrap(venv, normalize, gamma, True),
                seed=run["seed"], device="cpu", verbose=0,
                policy_kwargs=policy_kwargs(hparams.get("policy_kwargs")), **kwargs)
    if demonstrations is None:
        return model, None
    return model, _pretrain(model, run["env_id"], demonstrations, run["env_options"], hparams,
                            run["seed"])


def _evaluation(run: Mapping[str, Any], out: Path, *, resumed: bool) -> Any:
    """SB3's EvalCallback: deterministic episodes on a VecEnv seeded ``seed + 10_000`` every
    ``eval_freq`` timesteps, into ``out/eval`` (continuing a resumed run's record)."""
    from stable_baselines3.common.callbacks import EvalCallback

    from brachium.rl import make_vec_env

    hparams = run["hyperparameters"]
    n_eval = int(hparams.get("n_eval_episodes", 20))
    eval_env = _wrap(make_vec_env(run["env_id"], min(8, n_eval), seed=run["seed"] + 10_000,
                                  **run["env_options"]),
                     hparams.get("normalize", False), float(hparams.get("gamma", 0.99)), False)
    rows = run["n_envs"]
    eval_freq = int(hparams.get("eval_freq", max(run["timesteps"] // 10, rows)))
    evaluation = EvalCallback(eval_env, n_eval_episodes=n_eval,
                              eval_freq=max(eval_freq // rows, 1), log_path=str(out / "eval"),
                              best_model_save_path=str(out / "eval"), deterministic=True,
                              verbose=0)
    if resumed:
        _restore_evaluations(evaluation, out / "eval" / "evaluations.npz")
    else:  # a new start: an interrupted first session's evaluations are stale
        (out / "eval" / "evaluations.npz").unlink(missing_ok=True)
    return evaluation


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


def _finish(out: Path, config: dict[str, Any], started: float, *,
            interrupted: bool, timesteps: int) -> None:
    """Mark the run complete or interrupted at ``timesteps``; write config.json, the merged
    progress.csv, the learning curve and summary.json."""
    wall = config["status"]["wall_time_s"] + time.time() - started
    config["status"].update(complete=not interrupted, interrupted=interrupted,
                            wall_time_s=wall, timesteps=int(timesteps))
    merge_progress(out)
    try:
        learning_curve_figure(out, f"{config['algo']} on {config['env_id']}")
    except Exception as error:  # a figure must not lose the run: recorded in config.json
        config["status"]["figure_error"] = repr(error)
    write_json(out / "config.json", config)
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
    write_json(out / "summary.json", summary)


__all__ = ["latest_checkpoint", "learning_curve_figure", "plan", "read_progress", "train"]
