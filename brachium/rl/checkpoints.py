"""Checkpoints of a training run: SB3's :class:`CheckpointCallback`, saving atomically and
counting timesteps.

A checkpoint at ``steps`` timesteps is SB3's file set in ``<run>/checkpoints``::

    rl_model_<steps>_steps.zip                 the model
    rl_model_vecnormalize_<steps>_steps.pkl    VecNormalize statistics (with normalisation)
    rl_model_replay_buffer_<steps>_steps.pkl   the replay buffer (off-policy algorithms)

Each file is written atomically (:func:`brachium.atomic.write_file`), the model last, so the
newest model file always belongs to a complete checkpoint; only the newest
:data:`KEEP_CHECKPOINTS` are kept. :func:`checkpoints` lists them newest first (a rerun
resumes from the newest one that loads). :class:`EvaluationHistory` is SB3's EvalCallback with
its record (``eval/evaluations.npz``) and ``eval/best_model.zip`` written atomically and kept
across the attempts of a run.
"""

from __future__ import annotations

import io
import pickle
import re
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback

from brachium.atomic import write_file

CHECKPOINT = re.compile(r"rl_model_(\d+)_steps\.zip$")
#: checkpoints kept in checkpoints/ (older ones are deleted)
KEEP_CHECKPOINTS = 2


def checkpoint_files(out: Path, steps: int) -> dict[str, Path]:
    """The files of the checkpoint at ``steps`` timesteps of the run directory ``out``."""
    base = out / "checkpoints"
    return {"model": base / f"rl_model_{steps}_steps.zip",
            "vecnormalize": base / f"rl_model_vecnormalize_{steps}_steps.pkl",
            "replay_buffer": base / f"rl_model_replay_buffer_{steps}_steps.pkl"}


def checkpoints(out: Path) -> list[tuple[int, Path]]:
    """``(timesteps, path)`` of every model checkpoint in ``out/checkpoints``, newest first."""
    found = [(int(m.group(1)), p) for p in (out / "checkpoints").glob("rl_model_*_steps.zip")
             if (m := CHECKPOINT.search(p.name))]
    return sorted(found, reverse=True)


def latest_checkpoint(out: Path) -> tuple[int, Path] | None:
    """``(timesteps, path)`` of the newest model checkpoint in ``out/checkpoints``."""
    found = checkpoints(out)
    return found[0] if found else None


def save_checkpoint(model: BaseAlgorithm, out: Path, steps: int | None = None) -> Path:
    """Save ``model`` (with its VecNormalize statistics and replay buffer) as the checkpoint
    at ``steps`` (default: its timestep count) and delete all but the newest
    :data:`KEEP_CHECKPOINTS`. Returns the model file."""
    steps = model.num_timesteps if steps is None else steps
    files = checkpoint_files(out, steps)
    files["model"].parent.mkdir(parents=True, exist_ok=True)
    venv = model.get_vec_normalize_env()
    if venv is not None:
        write_file(files["vecnormalize"], lambda f: pickle.dump(venv, f))
    if getattr(model, "replay_buffer", None) is not None:
        write_file(files["replay_buffer"], model.save_replay_buffer)
    saved_count = model.num_timesteps
    model.num_timesteps = steps  # the count stored in the zip
    try:
        write_file(files["model"], model.save)
    finally:
        model.num_timesteps = saved_count
    found = sorted(int(m.group(1)) for p in files["model"].parent.glob("rl_model_*_steps.zip")
                   if (m := CHECKPOINT.search(p.name)))
    for old in found[:-KEEP_CHECKPOINTS]:
        for path in checkpoint_files(out, old).values():
            path.unlink(missing_ok=True)
    return files["model"]


class Checkpoints(CheckpointCallback):
    """A checkpoint every ``freq`` timesteps (not calls): off-policy after a step; on-policy at
    the start of a rollout, where the parameters and the timestep count agree.

    Args:
        out: the run directory (checkpoints go to ``out/checkpoints``).
        freq: timesteps between checkpoints.
        off_policy: the algorithm is off-policy (SAC, DQN).

    Attributes:
        rollout_start: the timestep count at the start of the current rollout (the count an
            interrupted on-policy run is saved at).
    """

    def __init__(self, out: Path, freq: int, off_policy: bool) -> None:
        super().__init__(save_freq=freq, save_path=str(out / "checkpoints"),
                         name_prefix="rl_model", save_replay_buffer=True,
                         save_vecnormalize=True)
        self.out = out
        self.off_policy = off_policy
        self.last = 0
        self.rollout_start = 0

    def _init_callback(self) -> None:
        super()._init_callback()
        self.last = self.rollout_start = self.model.num_timesteps

    def _save(self) -> None:
        save_checkpoint(self.model, self.out)
        self.last = self.num_timesteps

    def _on_rollout_start(self) -> None:
        self.rollout_start = self.model.num_timesteps
        if not self.off_policy and self.num_timesteps - self.last >= self.save_freq:
            self._save()

    def _on_step(self) -> bool:
        if self.off_policy and self.num_timesteps - self.last >= self.save_freq:
            self._save()
        return True

    def save_interrupted(self) -> int:
        """Save the checkpoint of an interrupted run; return its timestep count (on-policy:
        the start of the unfinished rollout)."""
        steps = self.model.num_timesteps if self.off_policy else self.rollout_start
        save_checkpoint(self.model, self.out, steps)
        return steps


def read_evaluations(path: Path) -> dict[str, np.ndarray]:
    """The arrays of an ``evaluations.npz`` (empty dict if there is none); RunFileError
    naming the file when it cannot be read."""
    from brachium.errors import RunFileError

    if not path.exists():
        return {}
    try:
        with np.load(path) as data:
            arrays = {k: np.asarray(data[k]) for k in data.files}
    except (OSError, ValueError, EOFError) as exc:
        raise RunFileError(f"{path}: damaged ({exc}); move it away to start its record "
                           f"again") from None
    if "attempt" not in arrays and "timesteps" in arrays:  # written before attempts existed
        arrays["attempt"] = np.ones(len(arrays["timesteps"]), dtype=int)
    return arrays


class EvaluationHistory(EvalCallback):
    """SB3's :class:`EvalCallback` whose record survives every way a session ends.

    SB3 rewrites its ``evaluations.npz`` in place (``np.savez``) and ``best_model.zip`` with
    ``model.save``: a kill in the middle leaves a torn file. Here SB3 writes its own copy
    into the attempt's scratch directory, and after every evaluation the run's
    ``eval/evaluations.npz`` (the earlier attempts' evaluations, then this attempt's, with an
    ``attempt`` array) and, when the mean return improves on every earlier one,
    ``eval/best_model.zip`` are written atomically.

    Args:
        eval_env: the evaluation VecEnv.
        out: the run directory.
        attempt: this session's attempt number.
        scratch: a directory for SB3's own (non-atomic) record.
        **kwargs: EvalCallback's (``n_eval_episodes``, ``eval_freq``, ...).
    """

    def __init__(self, eval_env: Any, *, out: Path, attempt: int, scratch: Path,
                 **kwargs: Any) -> None:
        super().__init__(eval_env, log_path=str(scratch), best_model_save_path=None, **kwargs)
        self.path = out / "eval" / "evaluations.npz"
        self.best_path = out / "eval" / "best_model.zip"
        self.attempt = attempt
        self.earlier = read_evaluations(self.path)
        if len(self.earlier.get("results", ())):
            self.best_mean_reward = float(np.max(np.mean(self.earlier["results"], axis=1)))

    def _on_step(self) -> bool:
        count, best = len(self.evaluations_timesteps), self.best_mean_reward
        go_on = super()._on_step()
        if len(self.evaluations_timesteps) > count:
            self._write_record()
        if self.best_mean_reward > best:
            self.best_path.parent.mkdir(parents=True, exist_ok=True)
            write_file(self.best_path, self.model.save)
        return go_on

    def _write_record(self) -> None:
        new = {"timesteps": np.asarray(self.evaluations_timesteps),
               "results": np.asarray(self.evaluations_results),
               "ep_lengths": np.asarray(self.evaluations_length),
               "attempt": np.full(len(self.evaluations_timesteps), self.attempt)}
        if self.evaluations_successes:
            new["successes"] = np.asarray(self.evaluations_successes)
        arrays = {}
        for key, value in new.items():
            earlier = self.earlier.get(key)
            arrays[key] = value if earlier is None or not len(earlier) else \
                np.concatenate([earlier, value])
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        write_file(self.path, buffer.getvalue())


__all__ = ["KEEP_CHECKPOINTS", "Checkpoints", "EvaluationHistory",
           "checkpoint_files", "checkpoints", "latest_checkpoint", "read_evaluations",
           "save_checkpoint"]

