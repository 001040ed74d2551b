"""``optimise-trajectory`` (also ``brachium optimise``): one trajectory optimisation into a
run directory."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from brachium.cli.args import COMPILED_HELP, integer, naming, real, real_list
from brachium.cli.simulate import TENDONS
from brachium.errors import ParameterError, check_choice
from brachium.runs import check_output_directory, run_directory

TASK_NAMES = ("circle", "reach", "point-to-point")
DYNAMICS = ("explicit", "implicit")
HESSIANS = ("exact", "limited-memory")
GUESSES = ("task", "bounds", "simulation")
EFFORTS = ("excitation2", "activation2", "activation3")
PRESETS = ("table2", "lan2008")
#: the largest cost weight accepted (a larger one only spoils the NLP's scaling)
MAX_WEIGHT = 1e12
_WEIGHT = real(0.0, MAX_WEIGHT)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of the optimise command."""
    p.add_argument("task", nargs="?", default="circle",
                   help="circle (default), reach or point-to-point")
    p.add_argument("--scheme", default="hermite-simpson",
                   help="trapezoidal, hermite-simpson (default), radau, radau-D (D = 1..9), "
                   "multiple-shooting")
    p.add_argument("--nodes", type=integer(1, 20000), default=100,
                   help="mesh intervals (default 100)")
    p.add_argument("--degree", type=integer(1, 9), default=3, help="Radau degree (default 3)")
    p.add_argument("--substeps", type=integer(1, 1000), default=4,
                   help="RK4 substeps, multiple shooting")
    p.add_argument("--dynamics", default="explicit",
                   help="explicit (default) or implicit (residual form; De Groote's for a "
                   "compliant tendon)")
    p.add_argument("--curves", help="muscle curve family of the model")
    p.add_argument("--tendon", help="rigid or compliant")
    p.add_argument("--geometry", help="muscle geometry: seed (default) or calibrated "
                   "(docs/models.md)")
    p.add_argument("--preset", default="table2", help="arm preset: table2 or lan2008")
    p.add_argument("--passive", help="passive joint dynamics: seed or physiological (default: "
                   "the task's own, docs/models.md §8.1)")
    p.add_argument("--centre", type=real_list(2, low=-10.0, high=10.0, unit="m"),
                   help="circle centre x,y [m] (default 0.30,-0.30)")
    p.add_argument("--radius", type=real(0.0, 10.0, low_open=True, unit="m"), default=0.075,
                   help="circle radius [m]")
    p.add_argument("--period", type=real(0.0, 1e4, low_open=True, unit="s"),
                   help="time of one revolution [s]")
    p.add_argument("--revolutions", type=real(0.0, 1e3, low_open=True), default=1.0)
    p.add_argument("--from-rest", action="store_true",
                   help="start at rest on the circle instead of a periodic cycle")
    p.add_argument("--tracking-weight", type=_WEIGHT, default=1e4)
    p.add_argument("--initial-deg", type=real(-180.0, 180.0, unit="deg"), default=45.0,
                   help="reach: initial angle")
    p.add_argument("--target-deg", type=real(-180.0, 180.0, unit="deg"), default=110.0,
                   help="reach: target angle")
    p.add_argument("--duration", type=real(0.0, 1e4, low_open=True, unit="s"),
                   help="reach/point-to-point duration [s]")
    p.add_argument("--hold", type=real(0.0, 1e4, unit="s"), default=0.0,
                   help="reach: hold time at the target [s]")
    p.add_argument("--minimum-time", action="store_true", help="reach: free final time")
    p.add_argument("--start", type=real_list(2, low=-10.0, high=10.0, unit="m"),
                   help="point-to-point start x,y [m]")
    p.add_argument("--end", type=real_list(2, low=-10.0, high=10.0, unit="m"),
                   help="point-to-point end x,y [m]")
    p.add_argument("--effort", default="excitation2",
                   help="excitation2 (default), activation2, activation3")
    p.add_argument("--effort-weight", type=_WEIGHT, default=1.0)
    p.add_argument("--smoothness-weight", type=_WEIGHT, default=1e-4)
    p.add_argument("--exo-joint", choices=("shoulder", "elbow"))
    p.add_argument("--exo-gain", type=real(0.0, 1e6, unit="N m/rad"), default=0.0,
                   help="[N m/rad]")
    p.add_argument("--exo-delay", type=real(0.0, 1.0, unit="s"), default=0.0, help="[s]")
    p.add_argument("--warm-start", help="directory of a previous solution")
    p.add_argument("--guess", default="task",
                   help="initial guess without --warm-start: task (default: inverse kinematics "
                   "of the path / a smooth step), bounds, simulation")
    p.add_argument("--metabolic-weight", type=_WEIGHT, default=0.0,
                   help="weight of the metabolic energy term (J/kg), default 0")
    p.add_argument("--max-iter", type=integer(0, 1_000_000), default=1000)
    p.add_argument("--tol", type=real(0.0, 1.0, low_open=True), default=1e-8)
    p.add_argument("--hessian", default="exact", help="exact or limited-memory")
    p.add_argument("--compiled", action="store_true", help=COMPILED_HELP)
    p.add_argument("--quiet", action="store_true", help="no per-iteration progress")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--out", default="runs/optimise", help="output directory")


def check_choices(args: argparse.Namespace) -> None:
    """The string options, checked before any work (``--x`` named in the error)."""
    check_choice("task", args.task, TASK_NAMES)
    check_choice("--dynamics", args.dynamics, DYNAMICS)
    check_choice("--hessian", args.hessian, HESSIANS)
    check_choice("--guess", args.guess, GUESSES)
    check_choice("--effort", args.effort, EFFORTS)
    check_choice("--preset", args.preset, PRESETS)
    if args.tendon:
        check_choice("--tendon", args.tendon, TENDONS)
    if args.curves:
        from brachium.models import FAMILIES

        check_choice("--curves", args.curves, FAMILIES)
    if args.geometry:
        from brachium.models.calibration import GEOMETRIES

        check_choice("--geometry", args.geometry, GEOMETRIES)
    if args.passive:
        from brachium.models.passive import PASSIVE_PRESETS

        check_choice("--passive", args.passive, PASSIVE_PRESETS)


def build_task(args: argparse.Namespace) -> Any:
    """The Task described by the command-line options."""
    from brachium import models
    from brachium.tasks import TASKS, circle, point_to_point, reach
    from brachium.tasks.circle import default_passive as circle_passive

    check_choice("task", args.task, TASKS)
    check_choices(args)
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
    if args.geometry:
        model_opts["geometry"] = args.geometry
    # the task families' own passive dynamics unless --passive says otherwise
    model_opts["passive"] = args.passive or (
        circle_passive(args.preset) if args.task == "circle" else "physiological")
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
                          centre=args.centre,
                          radius=args.radius, period=args.period,
                          revolutions=args.revolutions, periodic=not args.from_rest,
                          tracking_weight=args.tracking_weight,
                          effort_weight=args.effort_weight, effort_kind=args.effort,
                          smoothness_weight=args.smoothness_weight, **common)
        else:
            kwargs: dict[str, Any] = {}
            if args.start:
                kwargs["start"] = args.start
            if args.end:
                kwargs["end"] = args.end
            task = point_to_point(arm, duration=args.duration or 0.6,
                                  effort_weight=args.effort_weight, effort_kind=args.effort,
                                  **kwargs, **common)
    return task


def summary(task: Any, solution: Any, scheme: Any) -> dict[str, Any]:
    """The figures of summary.json: the solver's own (status, iterations, objective and cost
    terms by its quadrature, the task's figures) and, under ``metrics``, every figure of the
    one scoring path (:func:`brachium.tasks.metrics.trajectory_metrics`), the same keys as
    ``brachium evaluate`` and ``brachium compare`` report."""
    from brachium.tasks.metrics import trajectory_metrics

    traj = solution.trajectory
    out: dict[str, Any] = {
        "task": task.name, "model": task.model.name, "model_options": dict(task.model.options),
        "task_options": dict(task.metadata), "scheme": scheme.name, "scheme_detail": repr(scheme),
        "dynamics": solution.trajectory.metadata.get("dynamics"),
        "nodes": scheme.intervals, "status": solution.status, "success": solution.success,
        "iterations": solution.iterations, "solve_time_s": solution.solve_time_s,
        "build_time_s": solution.build_time_s, "objective": solution.objective,
        "cost_terms": solution.cost_terms, **solution.metrics,
        "dynamic_consistency_error": solution.dynamic_consistency_error,
        "max_constraint_violation": solution.max_constraint_violation,
        "final_time_s": float(traj.t[-1]), "compiled": solution.compiled,
        "metrics": trajectory_metrics(task, traj),
    }
    return out


def run(args: argparse.Namespace) -> int:
    """Solve, then write summary.json, trajectory.npz/.json and figures into ``--out``."""
    from brachium.figures import trajectory_figures
    from brachium.ocp.problem import solve
    from brachium.ocp.solution import SolverOptions
    from brachium.ocp.transcriptions import transcription
    from brachium.trajectory import Trajectory

    out = check_output_directory(args.out)
    check_choices(args)
    with naming("--scheme"):
        scheme = transcription(args.scheme, args.nodes, args.degree, args.substeps)
    guess: Any = args.guess
    if args.warm_start:
        path = Path(args.warm_start) / "trajectory"
        if not path.with_suffix(".json").exists():
            raise ParameterError(f"--warm-start {args.warm_start}: no trajectory.json there")
        guess = Trajectory.load(path)
    task = build_task(args)
    options = SolverOptions(tol=args.tol, max_iter=args.max_iter, hessian=args.hessian,
                            print_progress=not args.quiet, compiled=args.compiled)
    with run_directory(out, command="optimise", argv=args.argv) as run:
        run.summary(task=task.name, model=task.model.name,
                    model_options=dict(task.model.options), task_options=dict(task.metadata),
                    scheme=scheme.name, scheme_detail=repr(scheme), nodes=scheme.intervals)
        if not args.quiet:  # the heading of the per-iteration progress
            print(f"optimise {task.name}: {task.model.name}, {scheme!r}", file=sys.stderr)
        solution = solve(task, scheme, guess=guess, options=options, dynamics=args.dynamics)
        if run.interrupted:  # Ipopt may swallow the signal and report any status
            print(f"interrupted after {solution.iterations} iterations (Ipopt: "
                  f"{solution.status})", file=sys.stderr)
        run.save_trajectory(solution.trajectory)
        run.summary(**summary(task, solution, scheme), complete=solution.success)
        if not args.no_figures and not run.interrupted:
            ref = task.reference_values(solution.trajectory.t)
            trajectory_figures(solution.trajectory, run.file("figures"), reference=ref,
                               metadata=run.png_metadata)
        if not run.interrupted:
            state = "converged" if solution.success else f"NOT CONVERGED ({solution.status})"
            parts = [f"{state} in {solution.iterations} iterations, "
                     f"{solution.solve_time_s:.2f} s (+{solution.build_time_s:.2f} s to build)",
                     f"objective {solution.objective:.6g}",
                     *(f"{k} {v:.3g}" for k, v in solution.metrics.items()),
                     f"dynamic consistency {solution.dynamic_consistency_error:.2e}"]
            print("; ".join(parts))
    if run.destination is not None and not run.interrupted:
        print(f"wrote {run.destination / 'summary.json'}")
    return run.exit_code
