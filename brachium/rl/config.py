"""The options of an environment, validated into one :class:`EnvConfig`, and the constants of
the action modes and the success dwell.

Every environment (single, batched, the behaviour-cloning replay, the teacher OCPs) builds its
task from an :class:`EnvConfig` made by :func:`make_config`, so a misspelt option fails the same
way everywhere, with a message naming it.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Any

import numpy as np

from brachium.errors import (
    ParameterError,
    check_choice,
    check_int,
    check_positive,
    check_range,
    unknown_option,
)
from brachium.models.model import Model
from brachium.models.stepping import safe_rk4_substeps
from brachium.rl.rewards import FULL_HORIZON, REWARDS, SHAPING_WEIGHT, TERMINAL_WEIGHT
from brachium.tasks import family

ACTION_MODES = ("continuous", "increment", "levels")
#: maps of a ``continuous`` action a in [-1, 1] to an excitation: ``linear`` u = (a + 1) / 2,
#: ``sigmoid`` (MyoSuite's) u = 1 / (1 + exp(-5 (a - 0.5))), 7.6 % at a = 0
ACTION_MAPS = ("linear", "sigmoid")
#: what ``info`` holds: ``terms`` every reward term each step (the single environment's
#: default), ``episode`` only the end-of-episode keys (the VecEnv's default)
INFO_LEVELS = ("terms", "episode")
#: most RK4 substeps in one control interval (control_dt / substep_dt)
MAX_SUBSTEPS = 10_000
#: most control steps in one episode (duration / control_dt)
MAX_EPISODE_STEPS = 100_000
#: excitation change per step of the ``increment`` mode (Noorani et al. 2025: ±0.5 %)
INCREMENT = 0.005
#: number of excitation levels of the ``levels`` mode (Ko et al. 2018's code: 0, 0.1, ..., 0.9)
LEVELS = 10
#: the default control interval [s] (one environment step)
CONTROL_DT = 0.01
#: consecutive control steps inside the target band that make a success (Noorani et al. 2025)
DWELL_STEPS = 10


@dataclass(frozen=True)
class EnvConfig:
    """The options of an environment, validated.

    Attributes:
        family: task family name.
        action_mode: ``continuous``, ``increment`` or ``levels``.
        reward: ``task``, ``ocp``, ``noorani2025`` or ``ko2018``
            (:data:`brachium.rl.rewards.REWARDS`).
        control_dt: control interval [s].
        substep_dt: RK4 step inside one control interval [s]; None: the fewest substeps within
            the model's measured safe step (:func:`brachium.models.stepping.safe_rk4_substeps`:
            1 ms for rigid tendons, shorter for compliant ones).
        fixed: instance options held fixed (the others drawn at every reset).
        task_options: the remaining options of the family's builder (duration, weights,
            exoskeleton...).
        terminate_on_success: end the episode on success (False: run to the time limit).
        action_map: how a ``continuous`` action becomes an excitation (:data:`ACTION_MAPS`).
        info_level: what ``info`` holds (:data:`INFO_LEVELS`); None: the interface's default
            (``terms`` for the single environment, ``episode`` for the VecEnv).
        discount: the agent's discount γ per control step, used by the ``ocp`` reward's
            potential-based shaping (which leaves the optimum unchanged only with the agent's
            own γ).
        shaping_weight: the weight of the ``ocp`` reward's shaping potential (0: none).
        terminal_weight: the weight of the ``ocp`` reward's final-state error.
        observe_excitation: append the held excitations (the previous step's controls, 0 at
            a reset) to the observation also with activation dynamics (where the
            observation otherwise holds the activations only): what a policy whose output
            is the excitation's change needs (``--algo apg``, ``policy_output=rate``).
    """

    family: str
    action_mode: str
    reward: str
    control_dt: float
    substep_dt: float | None
    fixed: tuple[tuple[str, Any], ...]
    task_options: tuple[tuple[str, Any], ...]
    terminate_on_success: bool = True
    action_map: str = "linear"
    info_level: str | None = None
    discount: float = 0.99
    shaping_weight: float = SHAPING_WEIGHT
    terminal_weight: float = TERMINAL_WEIGHT
    observe_excitation: bool = False


def make_config(family_name: str, *, action_mode: str = "continuous", reward: str = "task",
                control_dt: float = CONTROL_DT, substep_dt: float | None = None,
                terminate_on_success: bool | None = None, action_map: str = "linear",
                info_level: str | None = None, discount: float = 0.99,
                shaping_weight: float = SHAPING_WEIGHT,
                terminal_weight: float = TERMINAL_WEIGHT, observe_excitation: bool = False,
                **options: Any) -> EnvConfig:
    """Validate options into an :class:`EnvConfig` (clear errors naming the option).

    Args:
        family_name: the task family (``reach``, ``point-to-point``, ``circle``).
        action_mode: see :data:`ACTION_MODES`.
        reward: see :data:`brachium.rl.rewards.REWARDS`.
        control_dt: control interval [s].
        substep_dt: RK4 step [s] (a whole fraction of ``control_dt``, at most
            :data:`MAX_SUBSTEPS` of them), or None.
        terminate_on_success: end the episode on success (a bool); None: False for the
            rewards of :data:`brachium.rl.rewards.FULL_HORIZON` (``ocp``: the OCP's task is to
            be at the target at the final time), True for the others.
        action_map: see :data:`ACTION_MAPS` (``continuous`` actions only).
        info_level: see :data:`INFO_LEVELS`, or None.
        discount: the agent's γ for the ``ocp`` reward's shaping, in (0, 1].
        shaping_weight: the ``ocp`` reward's shaping weight, >= 0.
        terminal_weight: the ``ocp`` reward's final-state weight, >= 0.
        observe_excitation: the held excitations in the observation (a bool; see
            :class:`EnvConfig`).
        **options: the family builder's options (instance options among them are fixed).
    """
    fam = family(family_name)
    check_choice("action_mode", action_mode, ACTION_MODES)
    check_choice("reward", reward, REWARDS)
    check_choice("action_map", action_map, ACTION_MAPS)
    if info_level is not None:
        check_choice("info_level", info_level, INFO_LEVELS)
    if action_map != "linear" and action_mode != "continuous":
        raise ParameterError(f"action_map={action_map!r} maps continuous actions; "
                             f"action_mode={action_mode!r} has its own excitations")
    if terminate_on_success is None:
        terminate_on_success = reward not in FULL_HORIZON
    if not isinstance(observe_excitation, bool | np.bool_):
        raise ParameterError(f"observe_excitation must be True or False, got "
                             f"{observe_excitation!r}")
    if not isinstance(terminate_on_success, bool | np.bool_):
        raise ParameterError(f"terminate_on_success must be True or False, got "
                             f"{terminate_on_success!r}")
    control_dt = check_positive("control_dt", control_dt, "s")
    discount = check_range("discount", discount, 0.0, 1.0)
    if discount == 0.0:
        raise ParameterError("discount must lie in (0, 1], got 0")
    shaping_weight = check_range("shaping_weight", shaping_weight, 0.0, 1e6)
    terminal_weight = check_range("terminal_weight", terminal_weight, 0.0, 1e6)
    if substep_dt is not None:
        substep_dt = check_positive("substep_dt", substep_dt, "s")
        n_sub = control_dt / substep_dt
        if n_sub > MAX_SUBSTEPS:
            raise ParameterError(
                f"control_dt / substep_dt must be at most {MAX_SUBSTEPS} RK4 substeps per "
                f"control interval, got {n_sub:.6g} (control_dt {control_dt} s, substep_dt "
                f"{substep_dt} s)")
        if abs(n_sub - round(n_sub)) > 1e-9 or round(n_sub) < 1:
            raise ParameterError(f"control_dt ({control_dt} s) must be a whole multiple of "
                                 f"substep_dt ({substep_dt} s)")
    if reward == "noorani2025" and family_name != "reach":
        raise ParameterError("reward='noorani2025' (Noorani et al. 2025) is defined for the "
                             f"reach task (brachium/ElbowReach-v0), not {family_name!r}")
    accepted = set(inspect.signature(fam.build).parameters)
    for key in options:
        if key not in accepted:
            raise unknown_option(f"option of the {family_name} environment", key,
                                 [*accepted, "action_mode", "reward", "control_dt",
                                  "substep_dt", "terminate_on_success", "action_map",
                                  "info_level", "discount", "shaping_weight",
                                  "terminal_weight", "observe_excitation"])
    fixed = {k: options.pop(k) for k in list(options) if k in fam.instance_options}
    return EnvConfig(family_name, action_mode, reward, control_dt, substep_dt,
                     tuple(sorted(fixed.items())), tuple(sorted(options.items())),
                     bool(terminate_on_success), action_map, info_level, float(discount),
                     float(shaping_weight), float(terminal_weight), bool(observe_excitation))


def substeps_of(config: EnvConfig, model: Model) -> int:
    """RK4 substeps per control interval: ``control_dt / substep_dt``, or with
    ``substep_dt=None`` the model's safe number
    (:func:`brachium.models.stepping.safe_rk4_substeps`)."""
    if config.substep_dt is None:
        return check_int(f"the safe RK4 substeps of {model.name!r} in control_dt = "
                         f"{config.control_dt} s", safe_rk4_substeps(model, config.control_dt),
                         1, MAX_SUBSTEPS)
    return int(round(config.control_dt / config.substep_dt))


def episode_steps(duration: float, control_dt: float) -> int:
    """Control steps of an episode of ``duration`` [s]: a whole number of ``control_dt`` [s]
    (within 1e-9), at least 1 and at most :data:`MAX_EPISODE_STEPS`; ParameterError naming
    both otherwise."""
    m = duration / control_dt
    if not 1 - 1e-9 <= m <= MAX_EPISODE_STEPS + 1e-9:
        raise ParameterError(f"the episode must last 1 to {MAX_EPISODE_STEPS} control intervals, "
                             f"got duration / control_dt = {duration} s / {control_dt} s = "
                             f"{m:.6g}")
    if abs(m - round(m)) > 1e-9 * max(1.0, m):
        raise ParameterError(f"the episode's duration ({duration} s) must be a whole number of "
                             f"control intervals (control_dt = {control_dt} s), got {m:.6g}; "
                             f"use {round(m) * control_dt:.6g} s or another control_dt")
    return round(m)


__all__ = ["ACTION_MAPS", "ACTION_MODES", "CONTROL_DT", "DWELL_STEPS", "INCREMENT",
           "INFO_LEVELS", "LEVELS", "MAX_EPISODE_STEPS", "MAX_SUBSTEPS", "EnvConfig",
           "episode_steps", "make_config", "substeps_of"]
