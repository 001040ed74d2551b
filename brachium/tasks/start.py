"""The problem a rollout solves: a task instance from its start state, without periodicity.

An environment's reset puts the model in the instance's start state (``Family.start``) and a
rollout runs open-ended from there; the OCP of the same instance must start there too, and a
periodic circle's free start would make it a different problem. :func:`from_start` gives that
task, so that an OCP solution and a rollout are scored on identical terms.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from brachium.tasks.task import Task

if TYPE_CHECKING:
    from brachium.tasks import Family


def from_start(family: Family, task: Task, options: Mapping[str, Any]) -> Task:
    """``task`` (an instance of ``family`` with instance ``options``) with its initial state
    fixed to the instance's start state and no periodicity."""
    x0, _ = family.start(task, options)
    return dataclasses.replace(task, initial_state=dict(zip(task.model.states, x0.tolist(),
                                                            strict=True)), periodic=())


__all__ = ["from_start"]
