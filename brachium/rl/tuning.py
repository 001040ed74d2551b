"""Hyperparameter tuning with Optuna, as rl-zoo3 does it.

:func:`tune` samples settings with the TPE sampler (Bergstra et al. 2011), trains each trial
with :func:`brachium.rl.training.train` into ``out/trials/<number>`` (so a trial is an ordinary
run directory that ``brachium evaluate`` reads), reports each periodic evaluation's mean reward
to Optuna and stops a trial early when the median pruner says so (below the median of earlier
trials at the same step). The study lives in the SQLite file ``out/study.db``: a rerun with the
same ``out`` resumes it, counting finished trials (complete or pruned) towards ``trials``. The
best settings are written as an entry of the hyperparameter YAML (``best.yml``, rl-zoo3
layout) with how they were found. Several workers (processes or Dask) can share one study,
each running :func:`run_trials`: Optuna coordinates them through the database.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from brachium.errors import check_choice, check_int, require_extra

STUDY_FILE = "study.db"
BEST_FILE = "best.yml"


def _ppo(trial: Any) -> dict[str, Any]:
    n_steps = trial.suggest_categorical("n_steps", [64, 128, 256])
    return {"learning_rate": trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True),
            "n_steps": n_steps,
            "batch_size": trial.suggest_categorical("batch_size", [64, 128, 256]),
            "gamma": trial.suggest_categorical("gamma", [0.95, 0.98, 0.99, 0.995]),
            "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98]),
            "ent_coef": trial.suggest_float("ent_coef", 1e-8, 1e-2, log=True),
            "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3])}


def _sac(trial: Any) -> dict[str, Any]:
    return {"learning_rate": trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True),
            "batch_size": trial.suggest_categorical("batch_size", [128, 256, 512]),
            "gamma": trial.suggest_categorical("gamma", [0.95, 0.98, 0.99, 0.995]),
            "tau": trial.suggest_categorical("tau", [0.005, 0.01, 0.02]),
            "learning_starts": trial.suggest_categorical("learning_starts", [100, 1000])}


def _dqn(trial: Any) -> dict[str, Any]:
    return {"learning_rate": trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True),
            "batch_size": trial.suggest_categorical("batch_size", [32, 64, 128]),
            "gamma": trial.suggest_categorical("gamma", [0.95, 0.98, 0.99, 0.995]),
            "exploration_fraction": trial.suggest_float("exploration_fraction", 0.05, 0.5),
            "target_update_interval": trial.suggest_categorical("target_update_interval",
                                                                [100, 500, 1000])}


#: the search space of each algorithm: trial -> hyperparameter overrides
SPACES: dict[str, Callable[[Any], dict[str, Any]]] = {"ppo": _ppo, "sac": _sac, "dqn": _dqn,
                                                      "ddqn": _dqn}


def _batch_fits(algo: str, hp: dict[str, Any], n_envs: int) -> dict[str, Any]:
    """PPO's minibatch must divide a rollout (n_steps × n_envs): shrink it to the largest
    power-of-two divisor that fits."""
    if algo == "ppo":
        rollout = hp["n_steps"] * n_envs
        while rollout % hp["batch_size"]:
            hp["batch_size"] //= 2
    return hp


class _Report:
    """Reports each new periodic evaluation of a trial's run (its ``eval/evaluations.npz``,
    written by the run's EvalCallback) to Optuna and prunes the trial when the pruner says
    so; :attr:`callback` is the SB3 callback that checks after every step."""

    def __init__(self, trial: Any, evaluations: Path) -> None:
        from stable_baselines3.common.callbacks import BaseCallback

        report = self

        class ReportCallback(BaseCallback):
            def _on_step(self) -> bool:
                return report.check(self.num_timesteps)

        self.callback = ReportCallback()
        self.trial, self.path, self.seen = trial, evaluations, 0
        self.last = math.nan

    def check(self, step: int) -> bool:
        import optuna

        if not self.path.exists():
            return True
        try:
            with np.load(self.path) as data:
                results = data["results"]
        except (OSError, ValueError, KeyError):  # being written: read it next step
            return True
        if len(results) <= self.seen:
            return True
        self.seen = len(results)
        self.last = float(np.mean(results[-1]))
        self.trial.report(self.last, step)
        if self.trial.should_prune():
            raise optuna.TrialPruned(f"pruned at {step} timesteps: mean evaluation reward "
                                     f"{self.last:.4g}")
        return True


#: finished trials before the median pruner acts, and the share of a trial's transitions
#: before it may prune it (rl-zoo3's: 5 trials, the first third of the evaluations; an early
#: evaluation of a policy-gradient run says little about its end)
PRUNER_STARTUP_TRIALS = 5
PRUNER_WARMUP = 1 / 3


def study(out: str | Path, env_id: str, algo: str, seed: int = 0, timesteps: int = 0) -> Any:
    """The Optuna study of ``out`` (created, or loaded to resume): TPE sampler seeded
    ``seed``, median pruner after :data:`PRUNER_STARTUP_TRIALS` finished trials and, in each
    trial of ``timesteps`` transitions, after the first :data:`PRUNER_WARMUP` of them (the
    pruner is not stored with the study: a resumed study prunes by these)."""
    optuna = require_extra("optuna", "rl", feature="brachium tune")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return optuna.create_study(
        study_name=f"{env_id}:{algo}", storage=f"sqlite:///{out / STUDY_FILE}",
        load_if_exists=True, direction="maximize",
        sampler=optuna.samplers.TPESampler(seed=seed),
        pruner=optuna.pruners.MedianPruner(n_startup_trials=PRUNER_STARTUP_TRIALS,
                                           n_warmup_steps=int(timesteps * PRUNER_WARMUP)))


def finished(study_: Any) -> int:
    """Trials of ``study_`` that count as done: complete or pruned."""
    import optuna

    done = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    return sum(t.state in done for t in study_.trials)


def run_trials(out: str | Path, env_id: str, algo: str, *, trials: int, timesteps: int,
               seed: int = 0, n_envs: int | None = None, fixed: Mapping[str, Any] | None = None,
               env_options: Mapping[str, Any] | None = None) -> int:
    """Run trials of the study in ``out`` until it holds ``trials`` finished ones (this
    worker's share of a parallel tuning: every worker stops when the study is full). Returns
    the number this call ran."""
    import optuna

    from brachium.rl.agents import hyperparameters
    from brachium.rl.training import train

    s = study(out, env_id, algo, seed, timesteps)
    base = hyperparameters(env_id, algo, fixed)
    rows = int(n_envs or base.get("n_envs", 1))
    ran = 0
    while finished(s) < trials:
        trial = s.ask()
        hp = _batch_fits(algo, {**dict(fixed or {}), **SPACES[algo](trial)}, rows)
        hp.setdefault("eval_freq", max(timesteps // 5, rows))
        run_dir = Path(out) / "trials" / f"{trial.number:04d}"
        trial.set_user_attr("run_dir", str(run_dir))
        trial.set_user_attr("hyperparameters", {k: v for k, v in hp.items()
                                                if k != "eval_freq"})
        report = _Report(trial, run_dir / "eval" / "evaluations.npz")
        try:
            train(env_id, algo=algo, out=run_dir, timesteps=timesteps, n_envs=rows,
                  seed=seed + trial.number, hp=hp, progress=False, callback=report.callback,
                  **dict(env_options or {}))
            report.check(timesteps + 1)  # the evaluation at the very end, if any
        except optuna.TrialPruned:
            s.tell(trial, state=optuna.trial.TrialState.PRUNED)
        except BaseException:
            s.tell(trial, state=optuna.trial.TrialState.FAIL)
            raise
        else:
            s.tell(trial, report.last if math.isfinite(report.last) else -math.inf)
        ran += 1
    return ran


def best_entry(out: str | Path, env_id: str, algo: str, *, seed: int = 0) -> dict[str, Any]:
    """The best complete trial: its number, final mean evaluation reward, run directory and
    the hyperparameters it trained with (the sampled ones, PPO's minibatch fitted to the
    rollout, and those held fixed); ``{}`` for a study with no complete trial."""
    s = study(out, env_id, algo, seed)
    complete = [t for t in s.trials if t.value is not None and math.isfinite(t.value)]
    if not complete:
        return {}
    best = max(complete, key=lambda t: t.value)
    return {"env_id": env_id, "algo": algo, "trial": best.number, "value": float(best.value),
            "trials": len(s.trials), "finished": finished(s),
            "run_dir": best.user_attrs.get("run_dir"),
            "params": dict(best.user_attrs.get("hyperparameters", best.params))}


def write_best(out: str | Path, entry: Mapping[str, Any]) -> Path:
    """Write ``out/best.yml``: the best settings under the environment id (paste it into
    ``brachium/rl/hyperparams/<algo>.yml``), preceded by how they were found."""
    import yaml

    from brachium import atomic

    path = Path(out) / BEST_FILE
    header = (f"# Optuna TPE + median pruner: best of {entry['finished']} finished trials "
              f"({entry['trials']} in all) of brachium tune {entry['env_id']} --algo "
              f"{entry['algo']};\n# trial {entry['trial']}, final mean evaluation reward "
              f"{entry['value']:.6g}, run {entry['run_dir']}\n")
    body = yaml.safe_dump({entry["env_id"]: entry["params"]}, sort_keys=True)
    atomic.write_file(path, (header + body).encode())
    return path


def check_tuning(algo: str, trials: int, timesteps: int) -> tuple[str, int, int]:
    """Validate the options of a tuning (before any work); return them."""
    algo = check_choice("--algo", algo, SPACES)
    return algo, check_int("--trials", trials, 1, 10_000), check_int("--timesteps",
                                                                     timesteps, 1)


__all__ = ["BEST_FILE", "SPACES", "STUDY_FILE", "best_entry", "check_tuning", "finished",
           "run_trials", "study", "write_best"]
