"""The one closed-loop runner: any :class:`~brachium.control.controller.Controller` rolled out
on the environments' compiled batched step, every row (task instance) stepped together, with
a :class:`~brachium.control.perturbations.Perturbation` applied to the plant, and every
rollout scored by the one scoring path (:func:`brachium.tasks.metrics.trajectory_metrics`).

The plant is a :class:`brachium.rl.batch.Batch` of the task family with
``terminate_on_success=False`` (each episode spans the task's duration; one that leaves the
joint range stops there), built from the nominal task options changed by the perturbation
(a mismatched model, an exoskeleton); the controller is reset with the *nominal* task of every
instance (from its start state, :func:`brachium.tasks.from_start`), so it keeps the nominal
model. At each step the runner writes the pulse's hand force into the rows' parameters, adds
the observation noise to what the controller sees, asks it for the actions (timed), and
advances the batch by one compiled call.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from brachium.control.controller import Controller
from brachium.control.perturbations import NOMINAL, Perturbation, noise_of
from brachium.errors import ParameterError
from brachium.tasks import FAMILIES, Task, from_start, replace_instance
from brachium.tasks import metrics as scoring
from brachium.trajectory import Trajectory

#: the state scale of the observation's first entries (coordinates, speeds / 10, muscle
#: states): the noise on a state is the noise on its entry times this
SPEED_OBSERVATION_SCALE = 10.0


@dataclass
class ClosedLoop:
    """The rollouts of one controller on a set of instances.

    Attributes:
        trajectories: one per instance (``metadata``: ``instance``, ``instance_vector``,
            ``controller``, ``perturbation``; ``complete`` False for an episode that left the
            joint range).
        tasks: the nominal task of each instance (what the controller was reset with and the
            rollout is scored on).
        metrics: :func:`brachium.tasks.metrics.trajectory_metrics` of each rollout.
        step_times_s: the controller's time per row and control step [s] (its own record
            where it keeps one, e.g. MPC's solves, else the time of :meth:`act` divided by
            the rows).
        reset_time_s: the time of the controller's reset [s] (e.g. the initial solves).
    """

    trajectories: list[Trajectory]
    tasks: list[Task]
    metrics: list[dict[str, float]]
    step_times_s: np.ndarray
    reset_time_s: float
    info: dict[str, Any] = field(default_factory=dict)


def instance_tasks(family: str, instances: Sequence[Mapping[str, Any]],
                   task_options: Mapping[str, Any] | None = None) -> list[Task]:
    """The nominal task of each instance, from its start state without periodicity (what a
    rollout solves)."""
    fam = FAMILIES[family]
    base = fam.build(**dict(task_options or {}))
    return [from_start(fam, replace_instance(base, **dict(o)), o) for o in instances]


def _plant_config(family: str, controller: Controller, task_options: Mapping[str, Any],
                  control_dt: float, perturbation: Perturbation, nominal: Task) -> Any:
    from brachium.rl.config import make_config

    wanted = dict(controller.env_options)
    for key, value in (("control_dt", control_dt), ("duration", nominal.duration)):
        if key in wanted and wanted[key] is not None and not np.isclose(wanted[key], value):
            raise ParameterError(f"controller {controller.name!r} was made for {key}="
                                 f"{wanted[key]}, the run has {key}={value}")
    options = perturbation.plant_options(family, task_options, nominal.model)
    # a policy acts on its training environment's RK4 step (the plant's substeps)
    return make_config(family, action_mode=controller.action_mode,
                       action_map=controller.action_map, control_dt=control_dt,
                       substep_dt=wanted.get("substep_dt"), terminate_on_success=False,
                       observe_excitation=bool(wanted.get("observe_excitation", False)),
                       **options)


def closed_loop(controller: Controller, family: str, instances: Sequence[Mapping[str, Any]],
                *, task_options: Mapping[str, Any] | None = None, control_dt: float = 0.01,
                perturbation: Perturbation | Sequence[Perturbation] = NOMINAL,
                backend: str = "auto") -> ClosedLoop:
    """Roll ``controller`` out on every instance of ``family`` together, perturbed.

    Args:
        controller: the controller (reset here with the nominal instance tasks).
        family: ``reach``, ``point-to-point`` or ``circle``.
        instances: instance options, one dict per row (the family's sample format).
        task_options: the family builder's other options (duration, weights, ...).
        control_dt: the control interval [s].
        perturbation: what differs from the nominal (default none), or one per row: rows
            may differ in their pulse (direction, force, time) and noise (seed, level), not
            in the plant (mismatch, exoskeleton), which the rows share.
        backend: the compiled step's backend (``auto``, ``c``, ``casadi``).

    Returns:
        The rollouts, their metrics and the controller's step times.
    """
    from brachium.rl.batch import Batch
    from brachium.rl.evaluation import held_trajectory

    if not instances:
        raise ParameterError("closed_loop needs at least one instance")
    if family not in FAMILIES:
        raise ParameterError(f"unknown task family {family!r} ({', '.join(FAMILIES)})")
    task_options = dict(task_options or {})
    n = len(instances)
    per_row = [perturbation] * n if isinstance(perturbation, Perturbation) \
        else list(perturbation)
    if len(per_row) != n:
        raise ParameterError(f"closed_loop: {len(per_row)} perturbations for {n} instances")
    plants = {repr(p.to_json()) if p.kind in ("mismatch", "exo") else "" for p in per_row}
    if len(plants) > 1:
        raise ParameterError("the rows of one closed-loop run share their plant: give every "
                             "row the same mismatch or exoskeleton perturbation")
    perturbation = per_row[0]
    tasks = instance_tasks(family, instances, task_options)
    config = _plant_config(family, controller, task_options, control_dt, perturbation,
                           tasks[0])
    batch = Batch(config, n, backend)
    rows = np.arange(n)
    batch.reset_rows(rows, [np.random.default_rng(0) for _ in rows],
                     [dict(o) for o in instances])
    plant, model = batch.task, batch.model
    p_in = batch.step_fn.inputs[2]
    force_index = [model.parameter_index(k) for k in ("hand_force_x", "hand_force_y")
                   if k in model.parameters]
    if any(p.kind == "pulse" for p in per_row) and len(force_index) != 2:
        raise ParameterError(f"model {model.name!r} has no hand_force_x/y parameters for a "
                             "hand-force pulse")
    noise = None
    if any(p.kind == "noise" for p in per_row):
        noise = np.zeros((batch.n_steps, n, batch.n_observations))
        for i, p in enumerate(per_row):
            row_noise = noise_of(p, 1, batch.n_observations, batch.n_steps)
            if row_noise is not None:
                noise[:, i] = row_noise[:, 0]
    state_scale = np.ones(model.nx)
    state_scale[list(model.speeds)] = SPEED_OBSERVATION_SCALE

    start = time.perf_counter()
    controller.reset(tasks, control_dt)
    reset_time = time.perf_counter() - start
    own_times = getattr(controller, "solve_times", None)
    mark = len(own_times) if own_times is not None else 0
    times: list[float] = []
    forces = np.zeros((batch.n_steps, n, 2))

    def act(k: int) -> np.ndarray:
        x_seen, obs_seen = batch.x.copy(), batch.observe(rows).astype(float)
        if noise is not None:
            obs_seen = obs_seen + noise[k]
            x_seen = x_seen + noise[k][:, : model.nx] * state_scale
        forces[k] = [p.hand_force(k * control_dt, control_dt) for p in per_row]
        if force_index:
            p_in[:, force_index] = batch.p0[force_index] + forces[k]
        start = time.perf_counter()
        actions = controller.act(batch.t.copy(), x_seen, obs_seen.astype(np.float32))
        times.append((time.perf_counter() - start) / n)
        return actions

    episodes = batch.run_episodes(act)
    if force_index:
        p_in[:, force_index] = batch.p0[force_index]
    if own_times is not None and len(own_times) > mark:
        step_times = np.asarray(own_times[mark:], dtype=float)
    else:
        step_times = np.asarray(times)
    X, U, F = episodes.x, episodes.u, forces
    length = episodes.length
    trajectories, metrics = [], []
    for i in range(n):
        c = batch.c[i].copy()
        meta = {"task": dict(tasks[i].metadata), "instance": dict(instances[i]),
                "source": "brachium.control", "controller": controller.name,
                "perturbation": per_row[i].to_json(), "control_dt": control_dt}
        traj = held_trajectory(plant, X[:, i], U[:, i], int(length[i]), c, control_dt,
                               batch.n_substeps, meta, complete=not episodes.failed[i],
                               p_offset=(force_index, F[:, i]) if force_index else None)
        trajectories.append(traj)
        metrics.append(scoring.trajectory_metrics(tasks[i], traj, c))
    return ClosedLoop(trajectories, tasks, metrics, step_times, reset_time,
                      {"rows": n, "steps": int(length.max())})


def timing_summary(step_times_s: np.ndarray, control_dt: float) -> dict[str, float]:
    """``median_s``, ``p95_s``, ``max_s`` of the control step's times and the real-time
    factor ``control_dt / median`` (> 1: faster than real time)."""
    times = np.asarray(step_times_s, dtype=float)
    if times.size == 0:
        return {"median_s": float("nan"), "p95_s": float("nan"), "max_s": float("nan"),
                "real_time_factor": float("nan"), "steps": 0}
    median = float(np.median(times))
    return {"median_s": median, "p95_s": float(np.percentile(times, 95)),
            "max_s": float(np.max(times)),
            "real_time_factor": control_dt / median if median > 0 else float("inf"),
            "steps": int(times.size)}


__all__ = ["SPEED_OBSERVATION_SCALE", "ClosedLoop", "closed_loop", "instance_tasks",
           "timing_summary"]
