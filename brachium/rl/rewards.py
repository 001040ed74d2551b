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
- :func:`ocp_reward` (``ocp``): the OCP's own problem as a return whose optimum is the
  OCP's: minus the task's running cost (the objective's integrand over the interval, the same
  terms and weights), minus the task's terminal costs and ``TERMINAL_WEIGHT`` × the normalised
  final-state error (standing for the OCP's final-state constraint) at the end of the horizon
  or where the episode fails, plus ``HOLD_BONUS`` if the final state is in the target band,
  minus ``FAILURE_PENALTY`` on a failure, plus potential-based shaping
  F = γ Φ(s') − Φ(s) with Φ = −``shaping_weight`` × distance / scale (Ng, Harada & Russell
  1999: it leaves the optimal policies unchanged; Φ = 0 once the episode ends);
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
#: default weight of the ``ocp`` reward's final-state error E_T = (distance / tolerance)² +
#: (speed / speed tolerance)², the stand-in for the OCP's final-state constraint: with 5 a
#: final state 1 rad from the target costs 657, one at the edge of the band 5–10 (PPO on
#: ElbowReach-v0 held 99 % at the end with 5, 88 % with 1: docs/rl.md)
TERMINAL_WEIGHT = 5.0
#: the ``ocp`` reward's bonus for a final state inside the target band (held at the end)
HOLD_BONUS = 1.0
#: default weight of the ``ocp`` reward's potential Φ = −weight × distance / scale
SHAPING_WEIGHT = 1.0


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
        previous_distance: the distance to the target before the step (None without one).
        target_speed: the norm of the target's speed [rad/s or m/s] after the step.
        tolerance: the target band's distance tolerance [rad or m].
        speed_tolerance: the target band's speed tolerance [rad/s or m/s].
        time_up: the step ends the task's horizon (0/1).
        terminal_cost: the task's weighted terminal costs at the new state.
        discount: the agent's discount γ (per control step) of the potential shaping.
        shaping_weight: the weight of the potential Φ = −weight × distance / scale.
        terminal_weight: the weight w_T of the final-state error E_T.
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
    previous_distance: Any | None = None
    target_speed: Any = 0.0
    tolerance: float = 1.0
    speed_tolerance: float = 1.0
    time_up: Any = 0
    terminal_cost: Any = 0.0
    discount: float = 0.99
    shaping_weight: float = SHAPING_WEIGHT
    terminal_weight: float = TERMINAL_WEIGHT


def task_reward(s: StepOutcome) -> Any:
    """The ``task`` reward: the task's running cost, shaped towards the target."""
    r = -s.running_cost
    if s.distance is not None:
        r = r - DISTANCE_WEIGHT * s.distance / s.distance_scale * s.control_dt
        r = r + SUCCESS_BONUS * s.success
    return r - FAILURE_PENALTY * s.failed


def potential(s: StepOutcome, distance: Any) -> Any:
    """The shaping potential Φ = −``shaping_weight`` × ``distance`` / scale of the ``ocp``
    reward."""
    return -s.shaping_weight * distance / s.distance_scale


def shaping(s: StepOutcome) -> Any:
    """Potential-based shaping F = γ Φ(s') − Φ(s) (Ng, Harada & Russell 1999), with
    Φ(s') = 0 where the step ends the episode (the horizon or a failure), so that an
    episode's discounted sum of F is −Φ(s_0), whatever the actions."""
    end = ca.logic_or(s.time_up, s.failed)
    return s.discount * ca.if_else(end, 0, potential(s, s.distance)) \
        - potential(s, s.previous_distance)


def final_state_error(s: StepOutcome) -> Any:
    """E_T = (distance / tolerance)² + (speed / speed tolerance)² of the state after the
    step: the ``ocp`` reward's stand-in for the OCP's final-state constraint."""
    return (s.distance / s.tolerance)**2 + (s.target_speed / s.speed_tolerance)**2


def ocp_reward(s: StepOutcome) -> Any:
    """The ``ocp`` reward: the OCP's objective as a return (see the module docstring).

    Its undiscounted sum over a full-horizon episode without shaping is −L − ln(1 + E) −
    w_T E_T + HOLD_BONUS × held, with L the OCP's running cost and E its terminal cost
    evaluated on the episode. The terminal cost enters through ln(1 + E), whose slope is 1
    where it vanishes: the OCP's optimum ends at rest (E* ≈ 5e-7 on the elbow reach), so the
    first-order optimality conditions there are the OCP's and the return of its solution is
    −J* + HOLD_BONUS to within E*², while the final-rest term θ''(T)² of an exploring policy
    (10²–10³) costs a bounded amount instead of swamping every other reward. The final-state
    error E_T (0 at the optimum) enters linearly with the weight w_T (``terminal_weight``):
    the OCP's constraint is hard, the larger w_T the closer the penalty. Tasks without a
    target (the circle) get the running and terminal costs only."""
    r = -s.running_cost
    end = ca.logic_or(s.time_up, s.failed)
    final = ca.log1p(s.terminal_cost)
    if s.distance is not None:
        final = final + s.terminal_weight * final_state_error(s) - HOLD_BONUS * s.in_band
        r = r + shaping(s)
    return r - ca.if_else(end, final, 0) - FAILURE_PENALTY * s.failed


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
    "task": task_reward, "ocp": ocp_reward, "noorani2025": noorani2025_reward,
    "ko2018": ko2018_reward}
#: the rewards that come with their paper's episode length, in control steps: the default
#: ``duration`` of an environment with that reward is steps × ``control_dt``
#: (:func:`brachium.rl.environment_options`). Noorani et al. 2025 end an episode "if the
#: episode's time steps exceed 1000" and do not give the step's length; ours is 10 ms, so
#: their episode is 10 s here.
EPISODE_STEPS: dict[str, int] = {"noorani2025": 1000}
#: the rewards whose episodes run the whole horizon by default (no termination on success:
#: the OCP's task is to be at the target at the final time), and end there as a termination
#: (the finite-horizon problem ends at T; the time is observed), not a time-limit truncation
#: that an agent would bootstrap across
FULL_HORIZON = ("ocp",)


__all__ = ["DISTANCE_WEIGHT", "EPISODE_STEPS", "FAILURE_PENALTY", "FULL_HORIZON",
           "HOLD_BONUS", "REWARDS", "SHAPING_WEIGHT", "SUCCESS_BONUS", "TERMINAL_WEIGHT",
           "StepOutcome", "final_state_error", "ko2018_reward", "noorani2025_reward",
           "ocp_reward", "potential", "shaping", "task_reward"]
