"""Training runs: one directory per run, resumable after an interruption, locked while a
session lasts, with an append-only history.

:func:`train` validates everything before it writes anything, then trains an SB3 agent on the
batched VecEnv (:func:`brachium.rl.make_vec_env`, wrapped in ``VecMonitor`` and, when the
hyperparameters say ``normalize``, ``VecNormalize``) with a periodic deterministic evaluation on
a separately seeded VecEnv and periodic checkpoints. The run directory is written through the
one run writer (:func:`brachium.runs.run_directory`, ``mode="update"``: one session at a time,
a lock naming the holder, every file atomic, ``manifest.json`` at the end of every session)::

    summary.json           the run writer's (command train, run id, complete / interrupted)
                           with timesteps, wall time, the last evaluation
    config.json            versions, seed, hyperparameters, env id and options, status
    attempts/<k>.jsonl     SB3's log records of session k (append-only, see rl.progress)
    progress.csv           every session's records (an ``attempt`` column), rebuilt atomically
    model.zip              the final model (+ vecnormalize.pkl with normalisation)
    checkpoints/           rl_model_<steps>_steps.zip (+ _vecnormalize_, _replay_buffer_)
    eval/                  evaluations.npz (every session's, an ``attempt`` array),
                           best_model.zip
    figures/learning_curve.png
    manifest.json          sizes and SHA-256 of every file (checked by load_policy)

Rerunning :func:`train` with the same arguments into a directory whose run was interrupted
(SIGINT, SIGTERM, SIGKILL) resumes from its newest intact checkpoint (model, VecNormalize
statistics, replay buffer) to the same total number of timesteps; into a finished run it
returns at once; into a directory holding a different run it refuses.
"""

from __future__ import annotations

import pickle
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from brachium import interrupts
from brachium.atomic import jsonable, package_version, write_file
from brachium.errors import (
    Interrupted,
    ParameterError,
    check_int,
    require_extra,
    unknown_option,
)
from brachium.trajectory import Trajectory

require_extra("stable_baselines3", "rl", feature="brachium.rl.training")
require_extra("torch", "rl", feature="brachium.rl.training")

from brachium.rl.agents import TRAIN_KEYS  # noqa: E402 - after the extra's check
from brachium.rl.checkpoints import (  # noqa: E402
    Checkpoints,
    EvaluationHistory,
    checkpoint_files,
    checkpoints,
    latest_checkpoint,
)
from brachium.rl.learning_curve import learning_curve_figure  # noqa: E402
from brachium.rl.progress import (  # noqa: E402
    logger,
    next_attempt,
    read_progress,
    rebuild_progress,
)

#: the command name in a training run's ``summary.json``
COMMAND = "train"
#: the largest seed (numpy's and SB3's seeds are 32-bit)
MAX_SEED = 2**32 - 1


class TrainingInterrupted(Interrupted):
    """A training session stopped by SIGINT or SIGTERM (or a KeyboardInterrupt).

    Attributes:
        out: the run directory.
        checkpoint: the timesteps of the checkpoint saved for the resume, or None (the
            session stopped before its agent existed: an earlier checkpoint, if any, stays).
    """

    def __init__(self, signum: int, out: Path, checkpoint: int | None) -> None:
        super().__init__(signum)
        self.out = out
        self.checkpoint = checkpoint
        self.run_directory = out  # the run writer has said what it kept there

    def __reduce__(self) -> tuple:  # back from a pool worker (train --seeds)
        return type(self), (self.signum, self.out, self.checkpoint), self.__dict__


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    return {"brachium": package_version("brachium"),
            "stable_baselines3": stable_baselines3.__version__,
            "gymnasium": gymnasium.__version__, "torch": torch.__version__,
            "numpy": np.__version__}


def plan(env_id: str, *, algo: str, timesteps: int | None = None, n_envs: int | None = None,
         seed: int = 0, hp: Mapping[str, Any] | None = None, imitation: bool = False,
         init_from: str | Path | None = None, **env_options: Any) -> dict[str, Any]:
    """The validated settings of a run (no file written, no environment stepped): the
    hyperparameters with overrides (names, types and ranges), the environment options (the
    file's ``env_kwargs`` updated by ``env_options``; the task built from them as the
    environment builds it, so an instance option out of range is refused here), timesteps,
    rows, the seed (0 <= seed < 2**32), the algorithm against the action mode and, with
    ``imitation``, against behaviour cloning; with the ``ocp`` reward the shaping's
    ``discount`` is the agent's ``gamma`` unless given; with ``init_from`` (an apg run
    directory, see :func:`_init_from`) the algorithm, the run's environment and options, and
    the actor's layout. Raises a one-line BrachiumError on bad input."""
    from brachium.rl import ENVIRONMENTS
    from brachium.rl.agents import algorithm, check_action_mode, hyperparameters

    if env_id not in ENVIRONMENTS:
        raise unknown_option("environment", env_id, ENVIRONMENTS)
    algorithm(algo)
    if hp is not None and not isinstance(hp, Mapping):
        raise ParameterError(f"hp must be a mapping of hyperparameter names to values, got "
                             f"{hp!r}")
    params = hyperparameters(env_id, algo, hp)
    timesteps = check_int("timesteps", timesteps if timesteps is not None
                          else params.get("n_timesteps", 100_000), low=1)
    n_envs = check_int("n_envs", n_envs if n_envs is not None else params.get("n_envs", 1),
                       low=1, high=4096)
    seed = check_int("seed", seed, low=0, high=MAX_SEED)
    options = {**dict(params.pop("env_kwargs", None) or {}), **env_options}
    if options.get("action_mode", "continuous") != "continuous" and \
            "action_map" not in env_options:  # the file's map is for continuous actions
        options.pop("action_map", None)
    if options.get("reward") == "ocp" and "discount" not in options and "gamma" in params:
        options["discount"] = params["gamma"]  # the shaping is invariant with the agent's γ
    config = check_env_options(env_id, options)
    check_action_mode(algo, config.action_mode)
    if imitation and algo not in ("ppo", "sac"):
        raise ParameterError(f"behaviour cloning from OCP teachers (--teacher-ocp) is "
                             f"implemented for ppo and sac, not {algo!r}")
    params["n_timesteps"], params["n_envs"] = timesteps, n_envs
    run = {"env_id": env_id, "algo": algo, "seed": int(seed), "timesteps": timesteps,
           "n_envs": n_envs, "hyperparameters": jsonable(params),
           "env_options": jsonable(options)}
    if init_from is not None:
        if imitation:
            raise ParameterError("--init-from and --teacher-ocp both set the initial policy; "
                                 "give one of them")
        run = _init_from(run, Path(init_from))
    return run


#: the fields of an environment configuration that give a policy's observations and actions
#: their meaning (the task, its instances, the control interval and the action map); the
#: reward's fields may differ between an --init-from source and its fine-tuning run
POLICY_FIELDS = ("family", "action_mode", "control_dt", "substep_dt", "fixed", "task_options",
                 "action_map")


def _init_from(run: dict[str, Any], source: Path) -> dict[str, Any]:
    """``run`` started from the policy of the apg run ``source``
    (:mod:`brachium.rl.apg.export`): the algorithm must be one that fine-tunes it, the
    environment and its options the source's (the observations must mean the same), the
    actor's ``net_arch`` the source's layers, and observations are not normalised (the source
    acts on raw ones). The environment options may differ in the reward only
    (:data:`POLICY_FIELDS`). SAC's ``warmup_actions`` default to ``policy`` (the replay's
    first ``learning_starts`` transitions are the apg policy's, not uniform random actions).
    The run records ``init_from`` (the absolute path)."""
    from brachium.rl.apg.export import FINE_TUNERS, actor_arch, apg_parameters

    if run["algo"] not in FINE_TUNERS:
        raise ParameterError(f"--init-from: only {', '.join(FINE_TUNERS)} can start from an "
                             f"apg policy, not {run['algo']!r}")
    arch, _, config = apg_parameters(source)
    if config.get("env_id") != run["env_id"]:
        raise ParameterError(f"--init-from {source}: trained on {config.get('env_id')}, not "
                             f"{run['env_id']}; train on the same environment")
    ours = check_env_options(run["env_id"], run["env_options"])
    theirs = check_env_options(run["env_id"], config.get("env_options") or {})
    differ = [f for f in POLICY_FIELDS if getattr(ours, f) != getattr(theirs, f)]
    if differ:
        said = "; ".join(f"{f} {getattr(theirs, f)!r} there, {getattr(ours, f)!r} here"
                         for f in differ)
        raise ParameterError(f"--init-from {source}: the environment options that give the "
                             f"policy's observations and actions their meaning differ ({said});"
                             " give the source's values with --option")
    params = dict(run["hyperparameters"])
    params["policy_kwargs"] = actor_arch(arch, params.get("policy_kwargs"), run["algo"])
    if run["algo"] == "sac":  # the warm-up transitions are the initial policy's
        params.setdefault("warmup_actions", "policy")
    normalize = params.get("normalize", False)
    if normalize:
        params["normalize"] = {**(dict(normalize) if isinstance(normalize, Mapping) else {}),
                               "norm_obs": False}
    return {**run, "hyperparameters": jsonable(params), "init_from": str(source.resolve())}


def check_env_options(env_id: str, options: Mapping[str, Any]) -> Any:
    """The :class:`~brachium.rl.config.EnvConfig` of ``env_id`` with ``options``, the task
    built from it as the environment builds it (names, types and ranges of every option
    checked; nothing stepped); a one-line BrachiumError otherwise."""
    from brachium.rl import ENVIRONMENTS, environment_config
    from brachium.tasks import family

    if env_id not in ENVIRONMENTS:
        raise unknown_option("environment", env_id, ENVIRONMENTS)
    config = environment_config(env_id, options)
    try:
        family(config.family).build(**dict(config.task_options), **dict(config.fixed))
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ParameterError):
            raise
        raise ParameterError(f"an option of {env_id} is not accepted: "
                             f"{' '.join(str(exc).split())}") from None
    return config


def _identity(run: Mapping[str, Any]) -> dict[str, Any]:
    keys = ("env_id", "algo", "seed", "timesteps", "n_envs", "hyperparameters", "env_options",
            "init_from")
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
          callback: Any = None, argv: Sequence[str] = (), init_from: str | Path | None = None,
          **env_options: Any) -> Path:
    """Train ``algo`` (ppo, sac, dqn, ddqn) on ``env_id`` into the run directory ``out``.

    Args:
        env_id: a registered environment (``brachium/ElbowReach-v0``, ...).
        algo: the algorithm (:data:`brachium.rl.agents.ALGOS`).
        out: the run directory (see the module docstring); an interrupted run there resumes.
        timesteps: total environment transitions (default: the hyperparameters'
            ``n_timesteps``); on-policy algorithms round up to whole rollouts.
        n_envs: rows of the VecEnv (default: the hyperparameters').
        seed: seeds the agent and the VecEnv (rows ``seed + i``); the evaluation VecEnv is
            seeded ``seed + 10_000``; 0 <= seed < 2**32.
        hp: hyperparameter overrides (``{"learning_rate": 1e-3}``).
        demonstrations: Trajectories of the task (OCP solutions) to behaviour-clone the policy
            on before training (:mod:`brachium.rl.imitation`; PPO and SAC).
        progress: show SB3's progress bar.
        callback: an extra SB3 callback (or list of them).
        argv: the command line, recorded in ``summary.json``.
        init_from: an apg run directory whose policy PPO or SAC starts from (``--init-from``;
            :mod:`brachium.rl.apg.export`).
        **env_options: environment options (``action_mode``, ``target_deg``, ...).

    Returns:
        ``out``.

    Raises:
        BrachiumError: bad input (one line), before anything is written.
        OutputDirectoryError: ``out`` is unusable, holds another run, or another process is
            training into it (the lock's holder named).
        TrainingInterrupted: SIGINT/SIGTERM (or a KeyboardInterrupt) during the session; a
            checkpoint was saved (its timesteps in ``checkpoint``) and the run is marked
            ``interrupted``.
    """
    if algo == "apg":  # analytic policy gradients: brachium.rl.apg, no SB3 agent
        from brachium.rl.apg.training import train_apg

        if init_from is not None:
            raise ParameterError("--init-from starts a ppo or sac run from an apg policy; "
                                 "--algo apg starts from its own initial policy")
        return train_apg(env_id, out=out, timesteps=timesteps, n_envs=n_envs, seed=seed, hp=hp,
                         demonstrations=demonstrations, progress=progress, callback=callback,
                         **env_options)
    from brachium.runs import check_output_directory, previous_config, run_directory

    run = plan(env_id, algo=algo, timesteps=timesteps, n_envs=n_envs, seed=seed, hp=hp,
               imitation=demonstrations is not None, init_from=init_from, **env_options)
    target = check_output_directory(out, mode="update", command=COMMAND)
    previous = previous_config(target, run, _identity)
    status = (previous or {}).get("status", {})
    if status.get("complete") and (target / "model.zip").exists():
        return target
    from brachium.rl import make_vec_env

    venv = make_vec_env(env_id, run["n_envs"], seed=seed, **run["env_options"])
    started = time.time()
    saved: int | None = None
    from brachium.rl.agents import torch_threads

    with torch_threads(), run_directory(target, command=COMMAND, argv=argv,
                                        mode="update") as directory:
        attempt = next_attempt(target)
        rebuild_progress(target)  # a killed session's rows join the history now
        config = {**run, "versions": _versions(), "status": {
            "complete": False, "interrupted": False, "attempt": attempt,
            "wall_time_s": float(status.get("wall_time_s", 0.0)), "resumed_from": None}}
        model, bc_stats, resumed = _agent(run, venv, target, demonstrations)
        import torch as th
        from stable_baselines3.common.callbacks import CallbackList

        config["torch_threads"] = th.get_num_threads()
        config["status"]["resumed_from"] = resumed
        config["status"]["behaviour_cloning"] = bc_stats if bc_stats is not None else \
            status.get("behaviour_cloning")
        directory.write_json("config.json", config)
        directory.summary(env_id=env_id, algo=algo, seed=run["seed"],
                          target_timesteps=run["timesteps"], attempt=attempt)
        model.set_logger(logger(target, attempt))
        evaluation = _evaluation(run, target, attempt)
        off_policy = _off_policy(algo)
        total, rows = run["timesteps"], run["n_envs"]
        saver = Checkpoints(target, int(run["hyperparameters"].get(
            "checkpoint_freq", max(total // 5, rows))), off_policy)
        extra = [] if callback is None else (
            list(callback) if isinstance(callback, list | tuple) else [callback])
        remaining = total - model.num_timesteps
        try:
            if remaining > 0:
                model.learn(total_timesteps=remaining,
                            callback=CallbackList([evaluation, saver, *extra]),
                            reset_num_timesteps=resumed is None, progress_bar=progress,
                            log_interval=1 if not off_policy else max(4 * rows, 10))
        except BaseException as error:
            # a signal is the truth (brachium.interrupts): native code it lands in may turn it
            # into another exception (CasADi raises RuntimeError), which is an interrupt too
            if not isinstance(error, KeyboardInterrupt) and interrupts.received() is None:
                raise
            with interrupts.shielded():  # a second signal must not tear the checkpoint
                saved = saver.save_interrupted()
                _finish(directory, config, started, interrupted=True, timesteps=saved)
            raise
        with interrupts.deferred():
            write_file(target / "model.zip", model.save)
            if model.get_vec_normalize_env() is not None:
                write_file(target / "vecnormalize.pkl",
                           lambda f: pickle.dump(model.get_vec_normalize_env(), f))
        _finish(directory, config, started, interrupted=False, timesteps=model.num_timesteps)
        directory.summary(complete=True)
    if directory.interrupted:
        raise TrainingInterrupted(directory.signal or 2, target, saved)
    return target


def _off_policy(algo: str) -> bool:
    """Whether ``algo`` is off-policy (SAC, DQN: checkpoints after a step, a replay buffer)."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    from brachium.rl.agents import algorithm

    return issubclass(algorithm(algo), OffPolicyAlgorithm)


def _agent(run: Mapping[str, Any], venv: Any, out: Path,
           demonstrations: Sequence[Trajectory] | None
           ) -> tuple[Any, dict[str, Any] | None, int | None]:
    """The agent on the wrapped ``venv``: loaded from the newest checkpoint of ``out`` that
    loads (with its VecNormalize statistics and replay buffer; a damaged one is named on
    stderr and the one before it tried), or new (behaviour-cloned on ``demonstrations`` if
    given). Returns the agent, the cloning's statistics and the checkpoint's timesteps
    (None: a new agent)."""
    from brachium.rl.agents import algorithm, policy_kwargs, schedule

    hparams = run["hyperparameters"]
    cls = algorithm(run["algo"])
    normalize = hparams.get("normalize", False)
    gamma = float(hparams.get("gamma", 0.99))
    for steps, path in checkpoints(out):
        try:
            return _load_checkpoint(run, venv, out, steps, path), None, steps
        except Exception as error:  # any damage: the next older checkpoint
            print(f"brachium train: checkpoint {path.name} cannot be loaded "
                  f"({type(error).__name__}: {' '.join(str(error).split())[:200]}); trying "
                  f"an older one", file=sys.stderr)
    if latest_checkpoint(out) is not None:
        print("brachium train: no checkpoint loads; starting again from timestep 0",
              file=sys.stderr)
    kwargs = {k: v for k, v in hparams.items() if k not in (*TRAIN_KEYS, "policy_kwargs")}
    for key in ("learning_rate", "clip_range"):
        if key in kwargs:
            kwargs[key] = schedule(kwargs[key])
    model = cls(hparams.get("policy", "MlpPolicy"), _wrap(venv, normalize, gamma, True),
                seed=run["seed"], device="cpu", verbose=0,
                policy_kwargs=policy_kwargs(hparams.get("policy_kwargs")), **kwargs)
    if run.get("init_from"):
        from brachium.rl.apg.export import apg_parameters, load_into

        load_into(model, *apg_parameters(run["init_from"])[:2])
    if demonstrations is None:
        return model, None, None
    return model, _pretrain(model, run["env_id"], demonstrations, run["env_options"], hparams,
                            run["seed"]), None


def _load_checkpoint(run: Mapping[str, Any], venv: Any, out: Path, steps: int,
                     path: Path) -> Any:
    """The agent of the checkpoint at ``steps``; raises if any of its files is missing or
    does not load."""
    from stable_baselines3.common.vec_env import VecNormalize

    from brachium.rl.agents import load_model

    hparams = run["hyperparameters"]
    files = checkpoint_files(out, steps)
    wrapped = _wrap(venv, False, float(hparams.get("gamma", 0.99)), True)
    if hparams.get("normalize", False):
        wrapped = VecNormalize.load(str(files["vecnormalize"]), wrapped)
        wrapped.training = True
    model = load_model(run["algo"], path, env=wrapped, device="cpu")
    if _off_policy(run["algo"]):
        model.load_replay_buffer(files["replay_buffer"])
    return model


def _evaluation(run: Mapping[str, Any], out: Path, attempt: int) -> EvaluationHistory:
    """The periodic deterministic evaluation (:class:`EvaluationHistory`): episodes on a
    VecEnv seeded ``seed + 10_000`` every ``eval_freq`` timesteps, recorded in
    ``out/eval`` after the earlier attempts' evaluations."""
    from brachium.rl import make_vec_env

    hparams = run["hyperparameters"]
    n_eval = int(hparams.get("n_eval_episodes", 20))
    eval_env = _wrap(make_vec_env(run["env_id"], min(8, n_eval), seed=run["seed"] + 10_000,
                                  **run["env_options"]),
                     hparams.get("normalize", False), float(hparams.get("gamma", 0.99)), False)
    rows = run["n_envs"]
    eval_freq = int(hparams.get("eval_freq", max(run["timesteps"] // 10, rows)))
    return EvaluationHistory(eval_env, out=out, attempt=attempt,
                             scratch=out / "attempts" / f".eval-{attempt:03d}",
                             n_eval_episodes=n_eval, eval_freq=max(eval_freq // rows, 1),
                             deterministic=True, verbose=0)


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


def _finish(directory: Any, config: dict[str, Any], started: float, *,
            interrupted: bool, timesteps: int) -> None:
    """Mark the session complete or interrupted at ``timesteps``: config.json, progress.csv
    rebuilt from every attempt, the learning curve and the summary's figures."""
    wall = config["status"]["wall_time_s"] + time.time() - started
    config["status"].update(complete=not interrupted, interrupted=interrupted,
                            wall_time_s=wall, timesteps=int(timesteps))
    out = directory.path
    rebuild_progress(out)
    try:
        learning_curve_figure(out, f"{config['algo']} on {config['env_id']}")
    except Exception as error:  # a figure must not lose the run: recorded
        config["status"]["figure_error"] = repr(error)
    directory.write_json("config.json", config)
    summary = {"timesteps": int(timesteps), "wall_time_s": wall,
               "behaviour_cloning": config["status"].get("behaviour_cloning")}
    data = read_progress(out)
    for key in ("eval/success_rate", "eval/mean_reward", "rollout/success_rate",
                "rollout/ep_rew_mean"):
        values = data.get(key)
        if values is not None and np.any(np.isfinite(values)):
            summary[f"last_{key.replace('/', '_')}"] = float(values[np.isfinite(values)][-1])
    directory.summary(**summary)


__all__ = ["COMMAND", "MAX_SEED", "TrainingInterrupted", "check_env_options", "latest_checkpoint",
           "learning_curve_figure", "plan", "read_progress", "train"]
