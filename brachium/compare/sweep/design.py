"""The design of a sweep: its grid of points (joint × gain × delay × model parameters) and
the checks, made before any work, that every point can be run."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from brachium.errors import ParameterError, check_choice, check_int
from brachium.tasks import FAMILIES, Task
from brachium.tasks.task import EXO_JOINTS

#: the tasks a sweep runs on
SWEEP_TASKS = ("circle", "reach")
#: the grid of Ko et al. 2018: gains [N m/rad] and delays [s]
DEFAULT_GAINS = (0.0, 10.0, 50.0, 100.0, 200.0)
DEFAULT_DELAYS = (0.0, 0.01, 0.02, 0.05)


@dataclass(frozen=True)
class SweepPoint:
    """One grid point: exoskeleton joint, gain [N m/rad], delay [s] and model parameters."""

    exo_joint: str
    exo_gain: float
    exo_delay: float
    parameters: tuple[tuple[str, float], ...] = ()

    @property
    def key(self) -> str:
        """A file-safe name, unique on the grid (e.g. ``shoulder_g50_d0.01_gravity9.81``)."""
        parts = [self.exo_joint, f"g{self.exo_gain:g}", f"d{self.exo_delay:g}"]
        parts += [f"{name}{value:g}" for name, value in self.parameters]
        return "_".join(parts)

    def row(self) -> dict[str, Any]:
        """The point's values as table columns."""
        return {"key": self.key, "exo_joint": self.exo_joint, "exo_gain": self.exo_gain,
                "exo_delay_s": self.exo_delay, **dict(self.parameters)}


def numbers(option: str, values: Iterable[float]) -> tuple[float, ...]:
    """``values`` as finite floats, at least one, none repeated (a repeated value would be one
    grid point counted twice); ParameterError naming ``option``."""
    if isinstance(values, str | bytes | Mapping):
        raise ParameterError(f"{option} must be a sequence of numbers, got {values!r}")
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ParameterError(f"{option} must be a sequence of numbers, got {values!r}") from None
    if not out:
        raise ParameterError(f"{option} needs at least one value")
    if any(not math.isfinite(v) for v in out):
        raise ParameterError(f"{option} values must be finite, got {list(out)}")
    repeated = sorted({v for v in out if out.count(v) > 1})
    if repeated:
        raise ParameterError(f"{option} gives {', '.join(f'{v:g}' for v in repeated)} more "
                             f"than once, got {list(out)}; each grid value once")
    return out


def names(option: str, values: Iterable[str]) -> tuple[str, ...]:
    """``values`` as a tuple of strings; ParameterError naming ``option`` for a single string
    (``"elbow"`` instead of ``("elbow",)``)."""
    if isinstance(values, str):
        raise ParameterError(f"{option} must be a sequence of names such as ({values!r},), "
                             f"got the string {values!r}")
    return tuple(str(v) for v in values)


def gains_by_joint(gains: Sequence[float] | Mapping[str, Sequence[float]],
                   joints: Sequence[str]) -> dict[str, tuple[float, ...]]:
    """The gains [N m/rad] of each joint: one sequence for all, or a mapping joint → sequence
    (Ko et al. 2018 used 0/10/50/100/200 at the shoulder and 0/10/20/50/70 at the elbow)."""
    if isinstance(gains, Mapping):
        missing = [j for j in joints if j not in gains]
        if missing:
            raise ParameterError(f"--exo-gain gives no gains for joint(s) {missing}")
        out = {j: numbers(f"--exo-gain {j}", gains[j]) for j in joints}
    else:
        values = numbers("--exo-gain", gains)
        out = {j: values for j in joints}
    for j, values in out.items():
        if any(v < 0 for v in values):
            raise ParameterError(f"--exo-gain must be >= 0 N m/rad, got {list(values)} ({j})")
    return out


def grid(joints: Sequence[str], gains: Mapping[str, Sequence[float]],
         delays: Sequence[float], params: Mapping[str, Sequence[float]] | None = None
         ) -> list[SweepPoint]:
    """Every combination, joints outermost, then gains, delays and parameters."""
    keys = sorted(params or {})
    combos = list(itertools.product(*[tuple(params[n]) for n in keys])) if keys else [()]
    return [SweepPoint(j, float(g), float(d), tuple(zip(keys, combo, strict=True)))
            for j in joints for g in gains[j] for d in delays for combo in combos]


def base_task(task: str, joints: Sequence[str], delays: Sequence[float],
              params: Mapping[str, Sequence[float]], scheme: str, nodes: int,
              task_options: Mapping[str, Any]) -> Task:
    """The task every point varies; ParameterError naming the option for anything the grid
    cannot run (an unknown joint or parameter, a delay [s] off the transcription's grid)."""
    from brachium import ocp
    from brachium.ocp.problem import delay_steps
    from brachium.tasks import with_exoskeleton

    check_choice("--task", task, SWEEP_TASKS)
    if not joints:
        raise ParameterError("--exo-joint needs at least one joint (shoulder, elbow)")
    for joint in joints:
        check_choice("--exo-joint", joint, EXO_JOINTS)
    if any(d < 0 for d in delays):
        raise ParameterError(f"--exo-delay must be >= 0 s, got {list(delays)}")
    nodes = check_int("--nodes", nodes, 2)
    try:
        base = FAMILIES[task].build(**dict(task_options))
    except TypeError as exc:
        raise ParameterError(f"a task option of {task!r} is not accepted: {exc}") from None
    model = base.model
    for joint in joints:
        if f"exo_gain_{joint}" not in model.parameters:
            raise ParameterError(f"--exo-joint {joint}: the {task} task's model "
                                 f"{model.name!r} has no exoskeleton on the {joint} "
                                 f"(its joints: {', '.join(model.joints)})")
    for name in params:
        if name not in model.parameters or name.startswith("exo_"):
            allowed = [p for p in model.parameters if not p.startswith("exo_")]
            raise ParameterError(f"--param {name}: not a parameter of model {model.name!r}; "
                                 f"accepted: {', '.join(allowed)} (exoskeleton values have "
                                 "their own options)")
    transcription = ocp.transcription(scheme, nodes)
    for delay in delays:
        if delay > 0:
            try:
                delay_steps(with_exoskeleton(base, joints[0], 1.0, delay), transcription)
            except ParameterError as exc:
                raise ParameterError(f"--exo-delay {delay:g}: {exc}") from None
    return base


def environment(task: str) -> str:
    """The id of the RL environment of sweep task ``task`` (``--with-rl``)."""
    from brachium.rl import ENVIRONMENTS

    (env_id,) = [k for k, (family, _) in ENVIRONMENTS.items() if family == task]
    return env_id


def check_rl_delays(task: str, delays: Sequence[float]) -> None:
    """ParameterError naming ``--exo-delay`` unless every delay [s] is a multiple of the RL
    environment's control interval (the environments delay by whole steps)."""
    from brachium.rl import ENVIRONMENTS
    from brachium.rl.config import make_config

    family, defaults = ENVIRONMENTS[environment(task)]
    step = make_config(family, **defaults).control_dt
    for delay in delays:
        if abs(delay / step - round(delay / step)) > 1e-6:
            raise ParameterError(f"--exo-delay {delay:g}: with --with-rl every delay must be a "
                                 f"multiple of the environment's control interval {step:g} s")


__all__ = ["DEFAULT_DELAYS", "DEFAULT_GAINS", "SWEEP_TASKS", "SweepPoint", "base_task",
           "check_rl_delays", "environment", "gains_by_joint", "grid", "names", "numbers"]
