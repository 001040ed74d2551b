"""The ``optimise-trajectory`` command (also ``brachium optimise``)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from brachium.errors import ParameterError


def _pair(text: str, name: str) -> tuple[float, float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 2:
        raise ParameterError(f"{name} must be two comma-separated numbers x,y, got {text!r}")
    return values[0], values[1]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of the optimise command."""
    p.add_argument("task", nargs="?", default="circle",
                   help="circle (default), reach or point-to-point")
    p.add_argument("--scheme", default="hermite-simpson",
                   help="trapezoidal, hermite-simpson (default), radau, radau-D (D = 1..9), "
                   "multiple-shooting")
    p.add_argument("--nodes", type=int, default=100, help="mesh intervals (default 100)")
    p.add_argument("--degree", type=int, default=3, help="Radau degree (default 3)")
    p.add_argument("--substeps", type=int, default=4, help="RK4 substeps, multiple shooting")
    p.add_argument("--dynamics", default="explicit",
                   help="explicit (default) or implicit (residual form; De Groote's for a "
                   "compliant tendon)")
    p.add_argument("--curves", help="muscle curve family of the model")
    p.add_argument("--tendon", help="rigid or compliant")
    p.add_argument("--preset", default="table2", help="arm preset: table2 or lan2008")
    p.add_argument("--centre", help="circle centre x,y [m] (default 0.30,-0.30)")
    p.add_argument("--radius", type=float, default=0.075, help="circle radius [m]")
    p.add_argument("--period", type=float, help="time of one revolution [s]")
    p.add_argument("--revolutions", type=float, default=1.0)
    p.add_argument("--from-rest", action="store_true",
                   help="start at rest on the circle instead of a periodic cycle")
    p.add_argument("--tracking-weight", type=float, default=1e4)
    p.add_argument("--initial-deg", type=float, default=45.0, help="reach: initial angle")
    p.add_argument("--target-deg", type=float, default=110.0, help="reach: target angle")
    p.add_argument("--duration", type=float, help="reach/point-to-point duration [s]")
    p.add_argument("--hold", type=float, default=0.0, help="reach: hold time at the target [s]")
    p.add_argument("--minimum-time", action="store_true", help="reach: free final time")
    p.add_argument("--start", help="point-to-point start x,y [m]")
    p.add_argument("--end", help="point-to-point end x,y [m]")
    p.add_argument("--effort", default="excitation2",
                   help="excitation2 (default), activation2, activation3")
    p.add_argument("--effort-weight", type=float, default=1.0)
    p.add_argument("--smoothness-weight", type=float, default=1e-4)
    p.add_argument("--exo-joint", choices=("shoulder", "elbow"))
    p.add_argument("--exo-gain", type=float, default=0.0, help="[N m/rad]")
    p.add_argument("--exo-delay", type=float, default=0.0, help="[s]")
    p.add_argument("--warm-start", help="directory of a previous solution")
    p.add_argument("--guess", default="task",
                   help="initial guess without --warm-start: task (default: inverse kinematics "
                   "of the path / a smooth step), bounds, simulation")
    p.add_argument("--metabolic-weight", type=float, default=0.0,
                   help="weight of the metabolic energy term (J/kg), default 0")
    p.add_argument("--max-iter", type=int, default=1000)
    p.add_argument("--tol", type=float, default=1e-8)
    p.add_argument("--hessian", default="exact", help="exact or limited-memory")
    p.add_argument("--quiet", action="store_true", help="no per-iteration progress")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--out", default="runs/optimise", help="output directory")


def build_task(args: argparse.Namespace) -> Any:
    """The Task described by the command-line options."""
    from brachium import models
    from brachium.errors import check_choice
    from brachium.tasks import TASKS, circle, point_to_point, reach

    check_choice("task", args.task, TASKS)
    if not args.exo_joint and (args.exo_gain or args.exo_delay):
        raise ParameterError("--exo-gain and --exo-delay need --exo-joint shoulder|elbow")
    common: dict[str, Any] = {"metabolic_weight": args.metabolic_weight,
                              "exo_joint": args.exo_joint, "exo_gain": args.exo_gain,
                              "exo_delay": args.exo_delay}
    model_opts: dict[str, Any] = {"activation_dynamics": True}
    if args.curves:
        model_opts["curves"] = args.curves
    if args.tendon:
        model_opts["tendon"] = args.tendon
    if args.task == "reach":
        model_opts.setdefault("curves", "degroote2016")
        task = reach(models.elbow(**model_opts), initial_deg=args.initial_deg,
                     target_deg=args.target_deg, duration=args.duration or 0.5, hold=args.hold,
                     minimum_time=args.minimum_time, effort_weight=args.effort_weight,
                     effort_kind=args.effort, smoothness_weight=args.smoothness_weight,
                     **common)
    else:
        model_opts.setdefault("curves", "ko2018")
        arm = models.arm(preset=args.preset, **model_opts)
        if args.task == "circle":
            task = circle(arm, preset=args.preset,
                          centre=_pair(args.centre, "--centre") if args.centre else None,
                          radius=args.radius, period=args.period,
                          revolutions=args.revolutions, periodic=not args.from_rest,
                          tracking_weight=args.tracking_weight,
                          effort_weight=args.effort_weight, effort_kind=args.effort,
                          smoothness_weight=args.smoothness_weight, **common)
        else:
            kwargs: dict[str, Any] = {}
            if args.start:
                kwargs["start"] = _pair(args.start, "--start")
            if args.end:
                kwargs["end"] = _pair(args.end, "--end")
            task = point_to_point(arm, duration=args.duration or 0.6,
                                  effort_weight=args.effort_weight, effort_kind=args.effort,
                                  **kwargs, **common)
    return task


def summary(task: Any, solution: Any, scheme: Any) -> dict[str, Any]:
    """The figures of summary.json."""
    traj = solution.trajectory
    strains = [traj[n] for n in traj.output_names if n.startswith("fibre_strain_")]
    out: dict[str, Any] = {
        "task": task.name, "model": task.model.name, "model_options": dict(task.model.options),
        "task_options": dict(task.metadata), "scheme": scheme.name, "scheme_detail": repr(scheme),
        "dynamics": solution.trajectory.metadata.get("dynamics"),
        "nodes": scheme.intervals, "status": solution.status, "success": solution.success,
        "iterations": solution.iterations, "solve_time_s": solution.solve_time_s,
        "build_time_s": solution.build_time_s, "objective": solution.objective,
        "cost_terms": solution.cost_terms, **solution.metrics,
        "effort": solution.cost_terms.get("effort"),
        "metabolic_cost_w_per_kg": float(np.trapezoid(traj["metabolic_power"], traj.t)
                                         / traj.duration) if "metabolic_power" in traj else None,
        "max_fibre_strain": float(np.max(strains)) if strains else None,
        "dynamic_consistency_error": solution.dynamic_consistency_error,
        "max_constraint_violation": solution.max_constraint_violation,
        "final_time_s": float(traj.t[-1]),
    }
    return out


def run(args: argparse.Namespace) -> int:
    """Solve, then write summary.json, trajectory.npz/.json and figures."""
    from brachium.figures import trajectory_figures
    from brachium.ocp.problem import solve
    from brachium.ocp.solution import SolverOptions
    from brachium.ocp.transcriptions import transcription
    from brachium.trajectory import Trajectory

    task = build_task(args)
    scheme = transcription(args.scheme, args.nodes, args.degree, args.substeps)
    guess: Any = args.guess
    if args.warm_start:
        path = Path(args.warm_start) / "trajectory"
        if not path.with_suffix(".json").exists():
            raise ParameterError(f"--warm-start {args.warm_start}: no trajectory.json there")
        guess = Trajectory.load(path)
    options = SolverOptions(tol=args.tol, max_iter=args.max_iter, hessian=args.hessian,
                            print_progress=not args.quiet)
    print(f"optimise {task.name}: {task.model.name}, {scheme!r}", file=sys.stderr)
    solution = solve(task, scheme, guess=guess, options=options, dynamics=args.dynamics)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    solution.trajectory.save(out / "trajectory")
    data = summary(task, solution, scheme)
    (out / "summary.json").write_text(json.dumps(data, indent=2))
    if not args.no_figures:
        ref = task.reference_values(solution.trajectory.t)
        trajectory_figures(solution.trajectory, out / "figures", reference=ref)
    state = "converged" if solution.success else f"NOT CONVERGED ({solution.status})"
    parts = [f"{state} in {solution.iterations} iterations, {solution.solve_time_s:.2f} s "
             f"(+{solution.build_time_s:.2f} s to build)",
             f"objective {solution.objective:.6g}",
             *(f"{k} {v:.3g}" for k, v in solution.metrics.items()),
             f"dynamic consistency {solution.dynamic_consistency_error:.2e}"]
    print("; ".join(parts))
    print(f"wrote {out / 'summary.json'}")
    return 0 if solution.success else 1
