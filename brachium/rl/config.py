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

from brachium.errors import ParameterError, check_choice, check_positive, unknown_option
from brachium.models.model import Model
from brachium.models.stepping import safe_rk4_substeps
from brachium.rl.rewards import REWARDS
from brachium.tasks import family

ACTION_MODES = ("continuous", "increment", "levels")
#: excitation change per step of the ``increment`` mode (Noorani et al. 2025: ±0.5 %)
INCREMENT = 0.005
#: number of excitation levels of the ``levels`` mode (Ko et al. 2018's code: 0, 0.1, ..., 0.9)
LEVELS = 10
#: consecutive control steps inside the target band that make a success (Noorani et al. 2025)
DWELL_STEPS = 10


@dataclass(frozen=True)
class EnvConfig:
    """The options of an environment, validated.

    Attributes:
        family: task family name.
        action_mode: ``continuous``, ``increment`` or ``levels``.
        reward: ``task``, ``noorani2025`` or ``ko2018`` (:data:`brachium.rl.rewards.REWARDS`).
        control_dt: control interval [s].
        substep_dt: RK4 step inside one control interval [s]; None: the fewest substeps within
            the model's measured safe step (:func:`brachium.models.stepping.safe_rk4_substeps`:
            1 ms for rigid tendons, shorter for compliant ones).
        fixed: instance options held fixed (the others drawn at every reset).
        task_options: the remaining options of the family's builder (duration, weights,
            exoskeleton...).
        terminate_on_success: end the episode on success (False: run to the time limit).
    """

    family: str
    action_mode: str
    reward: str
    control_dt: float
    substep_dt: float | None
    fixed: tuple[tuple[str, Any], ...]
    task_options: tuple[tuple[str, Any], ...]
    terminate_on_success: bool = True


def make_config(family_name: str, *, action_mode: str = "continuous", reward: str = "task",
                control_dt: float = 0.01, substep_dt: float | None = None,
                terminate_on_success: bool = True, **options: Any) -> EnvConfig:
    """Validate options into an :class:`EnvConfig` (clear errors naming the option).

    Args:
        family_name: the task family (``reach``, ``point-to-point``, ``circle``).
        action_mode: see :data:`ACTION_MODES`.
        reward: see :data:`brachium.rl.rewards.REWARDS`.
        control_dt: control interval [s].
        substep_dt: RK4 step [s] (a whole fraction of ``control_dt``), or None.
        terminate_on_success: end the episode on success.
        **options: the family builder's options (instance options among them are fixed).
    """
    fam = family(family_name)
    check_choice("action_mode", action_mode, ACTION_MODES)
    check_choice("reward", reward, REWARDS)
    control_dt = check_positive("control_dt", control_dt, "s")
    if substep_dt is not None:
        substep_dt = check_positive("substep_dt", substep_dt, "s")
        n_sub = control_dt / substep_dt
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
                                  "substep_dt", "terminate_on_success"])
    fixed = {k: options.pop(k) for k in list(options) if k in fam.instance_options}
    return EnvConfig(family_name, action_mode, reward, control_dt, substep_dt,
                     tuple(sorted(fixed.items())), tuple(sorted(options.items())),
                     bool(terminate_on_success))


def substeps_of(config: EnvConfig, model: Model) -> int:
    """RK4 substeps per control interval: ``control_dt / substep_dt``, or with
    ``substep_dt=None`` the model's safe number
    (:func:`brachium.models.stepping.safe_rk4_substeps`)."""
    if config.substep_dt is None:
        return safe_rk4_substeps(model, config.control_dt)
    return int(round(config.control_dt / config.substep_dt))


__all__ = ["ACTION_MODES", "DWELL_STEPS", "INCREMENT", "LEVELS", "EnvConfig", "make_config",
           "substeps_of"]
