"""Figures of merit of a Trajectory on a task: one scoring path for OCP solutions, RL rollouts
and simulations alike.

Every function takes the task and a Trajectory (and, where it matters, the task instance ``c``;
default: the task's own) and returns plain floats in SI units (angles in degrees where the key
says ``_deg``).
"""

from __future__ import annotations

import math

import numpy as np

from brachium.tasks.task import Task
from brachium.trajectory import Trajectory


def tracking_errors(task: Task, traj: Trajectory, c: np.ndarray | None = None
                    ) -> dict[str, float]:
    """RMS and maximum hand distance from the task's reference [m] (empty without one)."""
    ref = task.reference_values(traj.t, c)
    if ref is None or "hand_x" not in traj:
        return {}
    err = np.hypot(traj["hand_x"] - ref[:, 0], traj["hand_y"] - ref[:, 1])
    return {"rms_tracking_error_m": float(np.sqrt(np.mean(err**2))),
            "max_tracking_error_m": float(np.max(err))}


def final_error(task: Task, traj: Trajectory, c: np.ndarray | None = None) -> dict[str, float]:
    """Distance from the target at the final time: ``final_angle_error_deg`` for a joint
    target, ``final_hand_error_m`` for a hand target (empty without a target)."""
    target = task.target
    if target is None:
        return {}
    goal = target.values(task.instance if c is None else c)
    reached = np.array([traj[name][-1] for name in target.names])
    error = float(np.linalg.norm(reached - goal))
    if target.kind == "state":
        return {"final_angle_error_deg": math.degrees(error)}
    return {"final_hand_error_m": error}


def task_metrics(task: Task, traj: Trajectory, c: np.ndarray | None = None) -> dict[str, float]:
    """The task-specific figures: tracking errors and final error."""
    return {**tracking_errors(task, traj, c), **final_error(task, traj, c)}
