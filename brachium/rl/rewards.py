"""The rewards of the environments: one function per reward, on N rows at once.

A reward reads one control step's :class:`StepOutcome` (arrays over rows, built by
:class:`brachium.rl.batch.Batch` from the model's roles: its coordinates, speeds and muscle
controls, never from state names) and returns the reward of each row:

- :func:`task_reward` (``task``): minus the task's own running cost (the OCP's objective
  integrand over the interval), minus ``DISTANCE_WEIGHT`` × the normalised distance to the
  target × ``control_dt``, plus ``SUCCESS_BONUS`` on success, minus ``FAILURE_PENALTY`` on a
  failure (out of the joint range, a non-finite state);
- :func:`noorani2025_reward` (``noorani2025``, Noorani et al. 2025, the elbow reach):
  −0.1 e² − 0.1 |ω|² + 1 in the band, +50 on success, −10 on a failure or a time-out;
- :func:`ko2018_reward` (``ko2018``, Ko et al. 2018's released code):
  exp(−10 |q − q_ref|²) − 10⁻⁴ Σ level² + exp(−50 e²), minus ``FAILURE_PENALTY`` on a failure.

:data:`REWARDS` maps the names of the ``reward`` option to the functions.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: shaping of the ``task`` reward (documented in docs/rl.md)
DISTANCE_WEIGHT = 1.0  # per second, on the distance normalised by the distance scale
SUCCESS_BONUS = 1.0
FAILURE_PENALTY = 1.0


@dataclass(frozen=True)
class StepOutcome:
    """What the rewards read of one control step of N rows (every array has N rows).

    Attributes:
        control_dt: control interval [s].
        running_cost: the task's weighted running cost over the interval (n,).
        distance: distance to the target (n,) [rad or m], None without a target.
        distance_scale: the scale of ``distance`` [rad or m] (1 rad, 0.1 m).
        in_band: within the target band (distance and speed tolerances) (n,).
        success: the dwell reached the success count on this step (n,).
        failed: out of the joint range or a non-finite state (n,).
        timeout: the time limit reached without success (n,).
        tracking: hand distance to the reference (n,) [m], None without a reference.
        coordinates: the model's coordinates (n, n_coordinates) [rad].
        joint_reference: the task's joint reference at the new time, or the coordinates
            themselves where the task has none (n, n_coordinates) [rad].
        speeds: the model's coordinate speeds (n, n_speeds) [rad/s].
        levels: the muscle excitations × the number of ``levels`` (n, n_muscles).
    """

    control_dt: float
    running_cost: np.ndarray
    distance: np.ndarray | None
    distance_scale: float
    in_band: np.ndarray
    success: np.ndarray
    failed: np.ndarray
    timeout: np.ndarray
    tracking: np.ndarray | None
    coordinates: np.ndarray
    joint_reference: np.ndarray
    speeds: np.ndarray
    levels: np.ndarray


def task_reward(s: StepOutcome) -> np.ndarray:
    """The ``task`` reward: the task's running cost, shaped towards the target."""
    r = -s.running_cost
    if s.distance is not None:
        r = r - DISTANCE_WEIGHT * s.distance / s.distance_scale * s.control_dt
        r = r + SUCCESS_BONUS * s.success
    return r - FAILURE_PENALTY * s.failed


def noorani2025_reward(s: StepOutcome) -> np.ndarray:
    """Noorani et al. 2025's reward (angles in rad, speeds in rad/s): the squared target
    error and joint speed, a bonus in the band and on success, a penalty on failure or
    time-out. Needs a target (the reach task)."""
    r = -0.1 * s.distance**2 - 0.1 * np.sum(s.speeds**2, axis=1) + 1.0 * s.in_band
    return r + 50.0 * s.success - 10.0 * (s.failed | s.timeout)


def ko2018_reward(s: StepOutcome) -> np.ndarray:
    """Ko et al. 2018's reward (their released code): joint tracking, excitation levels and
    hand tracking (or the target distance)."""
    r = np.exp(-10.0 * np.sum((s.coordinates - s.joint_reference) ** 2, axis=1)) \
        - 1e-4 * np.sum(s.levels**2, axis=1)
    if s.tracking is not None:
        r = r + np.exp(-50.0 * s.tracking**2)
    elif s.distance is not None:
        r = r + np.exp(-50.0 * s.distance**2)
    return r - FAILURE_PENALTY * s.failed


#: the ``reward`` option's names and their functions
REWARDS: dict[str, Callable[[StepOutcome], np.ndarray]] = {
    "task": task_reward, "noorani2025": noorani2025_reward, "ko2018": ko2018_reward}


__all__ = ["DISTANCE_WEIGHT", "FAILURE_PENALTY", "REWARDS", "SUCCESS_BONUS", "StepOutcome",
           "ko2018_reward", "noorani2025_reward", "task_reward"]
