"""The rewards of the environments: one symbolic function per reward, compiled into the
control step.

A reward reads one control step's :class:`StepOutcome` (CasADi expressions of one row, built by
:mod:`brachium.rl.control` from the model's roles: its coordinates, speeds and muscle controls,
never from state names; flags are 0/1) and returns the row's reward, which the compiled control
step evaluates for every row at once:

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
from typing import Any

import casadi as ca

#: shaping of the ``task`` reward (documented in docs/rl.md)
DISTANCE_WEIGHT = 1.0  # per second, on the distance normalised by the distance scale
SUCCESS_BONUS = 1.0
FAILURE_PENALTY = 1.0


@dataclass(frozen=True)
class StepOutcome:
    """What the rewards read of one control step of one row (CasADi expressions; the flags
    ``in_band``, ``success``, ``failed``, ``timeout`` are 0 or 1).

    Attributes:
        control_dt: control interval [s].
        running_cost: the task's weighted running cost over the interval.
        distance: distance to the target [rad or m], None without a target.
        distance_scale: the scale of ``distance`` [rad or m] (1 rad, 0.1 m).
        in_band: within the target band (distance and speed tolerances).
        success: the dwell reached the success count on this step.
        failed: out of the joint range or a non-finite state.
        timeout: the time limit reached without success.
        tracking: hand distance to the reference [m], None without a reference.
        coordinates: the model's coordinates [rad].
        joint_reference: the task's joint reference at the new time, or the coordinates
            themselves where the task has none [rad].
        speeds: the model's coordinate speeds [rad/s].
        levels: the muscle excitations × the number of ``levels``.
    """

    control_dt: float
    running_cost: Any
    distance: Any | None
    distance_scale: float
    in_band: Any
    success: Any
    failed: Any
    timeout: Any
    tracking: Any | None
    coordinates: Any
    joint_reference: Any
    speeds: Any
    levels: Any


def task_reward(s: StepOutcome) -> Any:
    """The ``task`` reward: the task's running cost, shaped towards the target."""
    r = -s.running_cost
    if s.distance is not None:
        r = r - DISTANCE_WEIGHT * s.distance / s.distance_scale * s.control_dt
        r = r + SUCCESS_BONUS * s.success
    return r - FAILURE_PENALTY * s.failed


def noorani2025_reward(s: StepOutcome) -> Any:
    """Noorani et al. 2025's reward (angles in rad, speeds in rad/s): the squared target
    error and joint speed, a bonus in the band and on success, a penalty on failure or
    time-out. Needs a target (the reach task)."""
    r = -0.1 * s.distance**2 - 0.1 * ca.sumsqr(s.speeds) + 1.0 * s.in_band
    return r + 50.0 * s.success - 10.0 * ca.logic_or(s.failed, s.timeout)


def ko2018_reward(s: StepOutcome) -> Any:
    """Ko et al. 2018's reward (their released code): joint tracking, excitation levels and
    hand tracking (or the target distance)."""
    r = ca.exp(-10.0 * ca.sumsqr(s.coordinates - s.joint_reference)) \
        - 1e-4 * ca.sumsqr(s.levels)
    if s.tracking is not None:
        r = r + ca.exp(-50.0 * s.tracking**2)
    elif s.distance is not None:
        r = r + ca.exp(-50.0 * s.distance**2)
    return r - FAILURE_PENALTY * s.failed


#: the ``reward`` option's names and their functions
REWARDS: dict[str, Callable[[StepOutcome], Any]] = {
    "task": task_reward, "noorani2025": noorani2025_reward, "ko2018": ko2018_reward}


__all__ = ["DISTANCE_WEIGHT", "FAILURE_PENALTY", "REWARDS", "SUCCESS_BONUS", "StepOutcome",
           "ko2018_reward", "noorani2025_reward", "task_reward"]
