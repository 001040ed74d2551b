"""Tasks: the problem statements shared by trajectory optimisation (``ocp``) and reinforcement
learning (``rl``), scored by the same functions in ``compare``.

A family (:data:`FAMILIES`) builds a :class:`Task` for one instance, draws instances from its
distribution (:meth:`Family.sample`) and gives the start state and instance vector of any
instance cheaply (:meth:`Family.instance`, no rebuild: what an RL reset needs).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from brachium.errors import unknown_option
from brachium.models.model import Model
from brachium.tasks import circle as _circle
from brachium.tasks import costs
from brachium.tasks import point_to_point as _point_to_point
from brachium.tasks import reach as _reach
from brachium.tasks.metrics import task_metrics
from brachium.tasks.start import from_start
from brachium.tasks.task import (
    Exoskeleton,
    Target,
    Task,
    TaskSpec,
    replace_instance,
    with_exoskeleton,
)


@dataclass(frozen=True)
class Family:
    """A task family: its builder, its instance names and the distribution of instances.

    Attributes:
        name: the family's name (``reach``, ``circle``, ``point-to-point``).
        build: ``(model=None, **options) -> Task``.
        instance_options: the builder options that make up an instance.
        sample: ``(rng, model, fixed) -> options``: instance options, those in ``fixed`` kept,
            the others drawn from the family's distribution.
        start: ``(task, options) -> (x0, c)``: the start state and instance vector of an
            instance of ``task`` (cheap: no rebuild).
        sample_rows: ``(rngs, model, fixed) -> [options]``: :attr:`sample` with each generator
            and its ``fixed`` options (the same draws), for many rows at once.
        start_rows: ``(task, [options]) -> (X0, C)``: :attr:`start` of each options dict,
            (k, nx) and (k, n_instance), many rows at once (an RL batch's auto-resets: the
            start states held in one batched static optimisation).
    """

    name: str
    build: Callable[..., Task]
    instance_options: tuple[str, ...]
    sample: Callable[[np.random.Generator, Model, Mapping[str, Any]], dict[str, Any]]
    start: Callable[[Task, Mapping[str, Any]], tuple[np.ndarray, np.ndarray]]
    sample_rows: Callable[[Sequence[np.random.Generator], Model, Sequence[Mapping[str, Any]]],
                          list[dict[str, Any]]]
    start_rows: Callable[[Task, Sequence[Mapping[str, Any]]], tuple[np.ndarray, np.ndarray]]


def _each_sample(sample: Callable[[np.random.Generator, Model, Mapping[str, Any]],
                                  dict[str, Any]]
                 ) -> Callable[[Sequence[np.random.Generator], Model,
                                Sequence[Mapping[str, Any]]], list[dict[str, Any]]]:
    """``sample_rows`` of a family whose draws are cheap: ``sample`` row by row."""
    return lambda rngs, model, fixed: [sample(rng, model, keep)
                                       for rng, keep in zip(rngs, fixed, strict=True)]


def _each_start(start: Callable[[Task, Mapping[str, Any]], tuple[np.ndarray, np.ndarray]]
                ) -> Callable[[Task, Sequence[Mapping[str, Any]]], tuple[np.ndarray, np.ndarray]]:
    """``start_rows`` of a family whose starts are cheap: ``start`` row by row."""
    def rows(task: Task, options: Sequence[Mapping[str, Any]]) -> tuple[np.ndarray, np.ndarray]:
        starts = [start(task, o) for o in options]
        return (np.array([x for x, _ in starts], dtype=float).reshape(len(options), -1),
                np.array([c for _, c in starts], dtype=float).reshape(len(options), -1))
    return rows


def _circle_start(task: Task, options: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    return _circle.instance(task.model, task, options)


FAMILIES: dict[str, Family] = {
    "reach": Family("reach", _reach.build, ("initial_deg", "target_deg"), _reach.sample,
                    lambda task, o: _reach.instance(task.model, o), _reach.sample_rows,
                    lambda task, o: _reach.instances(task.model, o)),
    "circle": Family("circle", _circle.build, ("phase",), _circle.sample, _circle_start,
                     _each_sample(_circle.sample), _each_start(_circle_start)),
    "point-to-point": Family("point-to-point", _point_to_point.build, ("start", "end"),
                             _point_to_point.sample,
                             lambda task, o: _point_to_point.instance(task.model, o),
                             _point_to_point.sample_rows,
                             lambda task, o: _point_to_point.instances(task.model, o)),
}

circle = _circle.build
reach = _reach.build
point_to_point = _point_to_point.build
#: builders by name (the ``optimise-trajectory`` task argument)
TASKS = {name: family.build for name, family in FAMILIES.items()}


def family(name: str) -> Family:
    """The family called ``name`` (UnknownOptionError with a suggestion otherwise)."""
    if name not in FAMILIES:
        raise unknown_option("task family", name, FAMILIES)
    return FAMILIES[name]


__all__ = ["FAMILIES", "TASKS", "Exoskeleton", "Family", "Target", "Task", "TaskSpec", "circle",
           "costs", "family", "from_start", "point_to_point", "reach", "replace_instance",
           "task_metrics", "with_exoskeleton"]
