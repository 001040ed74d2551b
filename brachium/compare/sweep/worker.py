"""One point of a sweep, solved in a worker process: the job (plain data, no CasADi objects)
and :func:`solve_point`, which rebuilds the task from its spec, solves the OCP, scores the
trajectory and, with RL settings, trains a policy on the same point and compares it."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from brachium.compare.sweep.design import SweepPoint, environment
from brachium.tasks import FAMILIES, Task, TaskSpec, from_start
from brachium.trajectory import Trajectory

#: metrics compared as ``ratio_<metric>`` (RL over the optimum) at an RL point
RATIO_METRICS = ("objective", "effort", "metabolic_cost_w_per_kg", "rms_tracking_error_m",
                 "final_angle_error_deg")


@dataclass(frozen=True)
class RLSettings:
    """``--with-rl``: train ``algo`` for ``timesteps`` on the point's environment."""

    algo: str = "ppo"
    timesteps: int = 100_000
    seed: int = 0


@dataclass(frozen=True)
class PointJob:
    """Everything a worker needs for one point (plain data: no CasADi objects)."""

    point: SweepPoint
    spec: TaskSpec
    scheme: str
    nodes: int
    max_iter: int
    tol: float
    family: str
    rl: RLSettings | None = None
    rl_dir: str | None = None
    compiled: bool = False  # the NLPs as compiled C (SolverOptions.compiled)


def solve_point(job: PointJob) -> dict[str, Any]:
    """Solve one point (in a worker process): rebuild the task from its spec, solve the OCP,
    score the trajectory; with ``job.rl``, train a policy on the same point and compare.

    Returns ``{"record": dict, "trajectory": Trajectory, "interrupted": bool}``; the
    record's ``status`` is ``ok`` or ``solver-failed`` (the metrics then describe the last
    iterate); ``interrupted`` says a signal stopped the solver (the record is no result)."""
    from brachium import ocp
    from brachium.ocp.solution import SolverOptions
    from brachium.tasks.metrics import trajectory_metrics

    start = time.perf_counter()
    task = job.spec.build()
    solution = ocp.solve(task, ocp.transcription(job.scheme, job.nodes),
                         options=SolverOptions(max_iter=job.max_iter, tol=job.tol,
                                               compiled=job.compiled))
    record: dict[str, Any] = {
        **job.point.row(),
        "status": "ok" if solution.success else "solver-failed",
        "error": "" if solution.success else f"Ipopt: {solution.status}",
        "solver_status": solution.status, "success": bool(solution.success),
        "iterations": solution.iterations, "solve_time_s": solution.solve_time_s,
        "solver_objective": solution.objective, "compiled": solution.compiled,
        "dynamic_consistency_error": solution.dynamic_consistency_error,
        **trajectory_metrics(task, solution.trajectory),
    }
    if job.rl is not None and not solution.interrupted:
        try:  # an RL failure is recorded beside the optimum, not instead of it
            record.update(_rl_point(job, task, solution.trajectory), rl_status="ok",
                          rl_error="")
        except Exception as exc:
            record.update(rl_status="error", rl_error=f"{type(exc).__name__}: {exc}")
    record["wall_s"] = time.perf_counter() - start
    return {"record": record, "trajectory": solution.trajectory,
            "interrupted": solution.interrupted}


def _rl_point(job: PointJob, task: Task, optimum: Trajectory) -> dict[str, Any]:
    """Train a policy on the point's environment, roll it out on the point's instance and
    score it against the optimum of the same problem (the instance's start state fixed, no
    periodicity: what a rollout solves), as ``rl_*``, ``ocp_start_*`` and ``ratio_*``
    columns."""
    import inspect

    from brachium import ocp, rl
    from brachium.tasks.metrics import ratio, trajectory_metrics

    if job.rl is None or job.rl_dir is None:
        raise ValueError("an RL point needs its RL settings and run directory")
    family = FAMILIES[job.family]
    options = task.spec.kwargs()
    fixed = {name: options[name] for name in family.instance_options if name in options}
    env_options: dict[str, Any] = {"exo_joint": job.point.exo_joint,
                                   "exo_gain": job.point.exo_gain,
                                   "exo_delay": job.point.exo_delay, **fixed}
    if "duration" in options:  # the environment's default episode may differ from the task's
        env_options["duration"] = options["duration"]
    if dict(job.point.parameters):
        env_options["parameters"] = dict(job.point.parameters)
    accepted = inspect.signature(rl.train).parameters
    if "seed" in accepted:
        env_options["seed"] = job.rl.seed
    if "progress" in accepted:  # the sweep's bar is the progress
        env_options["progress"] = False
    rl.train(environment(job.family), algo=job.rl.algo, timesteps=job.rl.timesteps,
             out=job.rl_dir, **env_options)
    policy = rl.load_policy(job.rl_dir)
    (rollout,) = rl.rollout(policy, [fixed], deterministic=True)
    start_task = from_start(family, task, fixed)
    reference = ocp.solve(start_task, ocp.transcription(job.scheme, job.nodes),
                          guess=optimum, options=ocp.SolverOptions(compiled=job.compiled)
                          ).trajectory
    ocp_metrics = trajectory_metrics(start_task, reference)
    rl_metrics = trajectory_metrics(start_task, rollout)
    out: dict[str, Any] = {f"rl_{k}": v for k, v in rl_metrics.items()}
    out.update({f"ocp_start_{k}": v for k, v in ocp_metrics.items()})
    for key in RATIO_METRICS:
        if key in rl_metrics:
            out[f"ratio_{key}"] = ratio(rl_metrics[key], ocp_metrics[key])
    return out


__all__ = ["RATIO_METRICS", "PointJob", "RLSettings", "solve_point"]
