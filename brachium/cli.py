"""The ``brachium`` command."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from brachium.errors import BrachiumError, ParameterError


def _floats(text: str, name: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ParameterError(f"{name} must be comma-separated numbers, got {text!r}") from None


def _build_model(args: argparse.Namespace) -> Any:
    from brachium import models

    common: dict[str, Any] = {}
    if args.curves:
        common["curves"] = args.curves
    if args.tendon:
        common["tendon"] = args.tendon
    if args.activation_dynamics is not None:
        common["activation_dynamics"] = args.activation_dynamics
    if args.model == "arm":
        return models.arm(muscles=args.muscles, **common)
    if not args.muscles:
        raise ParameterError("--no-muscles applies to --model arm only")
    return models.MODELS[args.model](**common)


def _initial_state(model: Any, args: argparse.Namespace) -> np.ndarray:
    from brachium.models.musculature import equilibrate_tendons

    x0 = model.x0.copy()
    if args.initial_angles_deg:
        angles = _floats(args.initial_angles_deg, "--initial-angles-deg")
        names = [n for n in model.states if n.startswith("theta_")]
        if len(angles) != len(names):
            raise ParameterError(
                f"--initial-angles-deg needs {len(names)} values ({', '.join(names)}), "
                f"got {len(angles)}"
            )
        for name, value in zip(names, angles, strict=True):
            x0[model.state_index(name)] = math.radians(value)
        x0 = equilibrate_tendons(model, x0)
    return x0


def _summary(traj: Any, model: Any, args: argparse.Namespace, wall: float) -> dict[str, Any]:
    from brachium.analysis.paths import signed_area

    ranges = {}
    for name in (*model.states, *[n for n in model.outputs if not n.startswith(("umberger",))]):
        values = traj[name]
        if len(values):
            ranges[name] = [float(np.min(values)), float(np.max(values))]
    summary: dict[str, Any] = {
        "command": "simulate", "model": model.name, "model_options": dict(model.options),
        "case": args.case, "duration_s": args.duration, "dt_s": args.dt, "method": args.method,
        "complete": traj.complete, "error": traj.metadata.get("error"),
        "n_samples": len(traj), "wall_time_s": wall,
        "final_state": dict(zip(model.states, traj.x[-1].tolist(), strict=True)),
        "ranges": ranges,
    }
    if "hand_x" in model.outputs:
        summary["hand_path_signed_area_m2"] = signed_area(traj["hand_x"], traj["hand_y"])
    if "metabolic_power" in model.outputs:
        summary["mean_metabolic_power_w_per_kg"] = float(np.mean(traj["metabolic_power"]))
    return summary


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run one forward simulation and write summary, trajectory and figures."""
    from brachium.figures import trajectory_figures
    from brachium.models.simulate import simulate

    model = _build_model(args)
    x0 = _initial_state(model, args)
    excitation: Any = None
    if args.excitation:
        excitation = _floats(args.excitation, "--excitation")
    elif args.case:
        excitation = args.case
    elif args.model == "hopper":
        excitation = "hop"
    args.case = args.case or ("hop" if args.model == "hopper" and not args.excitation else None)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    traj = simulate(model, x0, excitation, args.duration, dt=args.dt, method=args.method)
    wall = time.perf_counter() - start
    traj.save(out / "trajectory")
    summary = _summary(traj, model, args, wall)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    figures = trajectory_figures(traj, out / "figures")
    status = "complete" if traj.complete else f"INCOMPLETE ({traj.metadata.get('error')})"
    print(f"simulated {model.name} for {args.duration} s in {wall:.3f} s: {status}")
    print(f"wrote {out / 'summary.json'}, {out / 'trajectory.npz'}, {len(figures)} figures")
    return 0 if traj.complete else 1


def cmd_natural_frequencies(args: argparse.Namespace) -> int:
    """Print the locked-joint natural frequencies of the arm as JSON."""
    from brachium.analysis.natural_frequencies import natural_frequencies
    from brachium.errors import check_choice
    from brachium.models.arm import PRESETS

    if args.model != "arm":
        raise ParameterError(f"natural-frequencies supports --model arm only, got {args.model}")
    angles = [math.radians(v) for v in _floats(args.initial_angles_deg, "--initial-angles-deg")]
    if len(angles) != 2:
        raise ParameterError(f"--initial-angles-deg needs 2 values, got {len(angles)}")
    segments = PRESETS[check_choice("arm preset", args.preset, PRESETS)]
    result = natural_frequencies(segments, initial=(angles[0], angles[1]))
    print(json.dumps(result, indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``brachium`` command."""
    parser = argparse.ArgumentParser(
        prog="brachium",
        description="Optimal-control research workbench for muscle-driven arm models.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser("simulate", help="forward-simulate a model with prescribed excitations",
                         description="Forward-simulate a model; writes summary.json, "
                         "trajectory.npz/.json and figures/ into --out.")
    sim.add_argument("--model", choices=("hopper", "elbow", "arm"), default="arm")
    sim.add_argument("--case", help="excitation case: fig4, fig5, fig6, fig7 (arm), hop (hopper)")
    sim.add_argument("--excitation", help="constant excitations, comma-separated (one a muscle)")
    sim.add_argument("--no-muscles", dest="muscles", action="store_false",
                     help="bare two-link arm (arm only)")
    sim.add_argument("--curves", help="curve family: ko2018, noorani2025, degroote2016")
    sim.add_argument("--tendon", help="rigid or compliant")
    sim.add_argument("--activation-dynamics", dest="activation_dynamics", default=None,
                     action=argparse.BooleanOptionalAction,
                     help="excitation -> activation dynamics (default: the model's)")
    sim.add_argument("--initial-angles-deg", help="initial joint angles [deg], e.g. 0,90")
    sim.add_argument("--dt", type=float, default=1e-3, help="time step [s] (default 0.001)")
    sim.add_argument("--duration", type=float, required=True, help="simulated time [s]")
    sim.add_argument("--method", choices=("rk4", "cvodes", "idas"), default="rk4")
    sim.add_argument("--out", required=True, help="output directory")
    sim.set_defaults(func=cmd_simulate)

    nf = sub.add_parser("natural-frequencies", help="locked-joint natural frequencies (JSON)")
    nf.add_argument("--model", default="arm", help="arm (the only one with two joints)")
    nf.add_argument("--preset", default="table2", help="arm preset: table2 or lan2008")
    nf.add_argument("--initial-angles-deg", default="0,90",
                    help="locked angles and start of the large swing [deg] (default 0,90)")
    nf.set_defaults(func=cmd_natural_frequencies)

    from brachium.analysis.stiffness import add_parser as add_stiffness
    from brachium.ocp.cli import add_arguments as add_optimise
    from brachium.ocp.cli import run as run_optimise

    opt = sub.add_parser("optimise", help="trajectory optimisation by direct collocation",
                         description="Solve an optimal-control task with Ipopt; writes "
                         "summary.json, trajectory.npz/.json and figures/ into --out.")
    add_optimise(opt)
    opt.set_defaults(func=run_optimise)
    add_stiffness(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: exit 0 on success, 1 for an incomplete run, 2 for bad input."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except BrachiumError as exc:
        print(f"brachium: error: {exc}", file=sys.stderr)
        return 2


def optimise_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``optimise-trajectory`` (the same as ``brachium optimise``)."""
    from brachium.ocp.cli import add_arguments, run

    parser = argparse.ArgumentParser(
        prog="optimise-trajectory",
        description="Solve an optimal-control task (default: the hand tracks a circle) with "
        "Ipopt; writes summary.json, trajectory.npz/.json and figures/ into --out.")
    add_arguments(parser)
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        return run(args)
    except BrachiumError as exc:
        print(f"optimise-trajectory: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
