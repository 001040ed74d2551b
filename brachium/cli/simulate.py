"""``brachium simulate``: one forward simulation into a run directory."""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

import numpy as np

from brachium import interrupts
from brachium.cli.args import real, real_list
from brachium.errors import ParameterError, check_choice
from brachium.runs import check_output_directory, run_directory

#: most RK4 steps (samples) a command-line simulation may ask for
MAX_STEPS = 10_000_000
TENDONS = ("rigid", "compliant")


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``simulate`` on an ``add_subparsers()`` object."""
    sim = sub.add_parser("simulate", help="forward-simulate a model with prescribed excitations",
                         description="Forward-simulate a model; writes summary.json, "
                         "trajectory.npz/.json and figures/ into --out.")
    sim.add_argument("--model", choices=("hopper", "elbow", "arm"), default="arm")
    sim.add_argument("--case", help="excitation case: fig4, fig5, fig6, fig7 (arm), hop (hopper)")
    sim.add_argument("--excitation", type=real_list(low=0.0, high=1.0),
                     help="constant excitations in [0, 1], comma-separated (one a muscle)")
    sim.add_argument("--no-muscles", dest="muscles", action="store_false",
                     help="bare two-link arm (arm only)")
    sim.add_argument("--curves", help="curve family: ko2018, noorani2025, degroote2016")
    sim.add_argument("--tendon", help="rigid or compliant")
    sim.add_argument("--geometry", help="muscle geometry of the arm or elbow: seed (default) or "
                     "calibrated (tendon slack and optimal fibre lengths fitted to the range of "
                     "motion, docs/models.md)")
    sim.add_argument("--activation-dynamics", dest="activation_dynamics", default=None,
                     action=argparse.BooleanOptionalAction,
                     help="excitation -> activation dynamics (default: the model's)")
    sim.add_argument("--initial-angles-deg", type=real_list(low=-180.0, high=180.0, unit="deg"),
                     help="initial joint angles [deg], e.g. 0,90")
    sim.add_argument("--dt", type=real(0.0, 1.0, low_open=True, unit="s"), default=1e-3,
                     help="time step [s] (default 0.001); must divide --duration")
    sim.add_argument("--duration", type=real(0.0, 1e5, low_open=True, unit="s"), required=True,
                     help="simulated time [s]")
    sim.add_argument("--method", choices=("rk4", "cvodes", "idas"), default="rk4")
    sim.add_argument("--out", required=True, help="output directory")
    sim.set_defaults(func=run)
    return sim


def steps(duration: float, dt: float, *, dt_option: str = "--dt",
          duration_option: str = "--duration") -> int:
    """Number of steps of ``dt`` in ``duration``; refuses a ``dt`` that does not divide it, or
    more than :data:`MAX_STEPS` steps, naming the options."""
    if dt > duration:
        raise ParameterError(f"{dt_option} {dt:g} s exceeds {duration_option} {duration:g} s")
    n = round(duration / dt)
    if abs(n * dt - duration) > 1e-9 * max(duration, 1.0):
        suggestion = duration / math.ceil(duration / dt)
        raise ParameterError(
            f"{dt_option} {dt:g} s does not divide {duration_option} {duration:g} s "
            f"({duration / dt:.4g} steps); choose e.g. {dt_option} {suggestion:.6g}")
    if n > MAX_STEPS:
        raise ParameterError(f"{duration_option} / {dt_option} gives {n} steps; at most "
                             f"{MAX_STEPS} (raise {dt_option} or shorten {duration_option})")
    return n


def build_model(args: argparse.Namespace) -> Any:
    """The model described by ``--model``, ``--curves``, ``--tendon``, ...."""
    from brachium import models

    common: dict[str, Any] = {}
    if args.curves:
        common["curves"] = check_choice("--curves", args.curves, models.FAMILIES)
    if args.tendon:
        common["tendon"] = check_choice("--tendon", args.tendon, TENDONS)
    if args.activation_dynamics is not None:
        common["activation_dynamics"] = args.activation_dynamics
    if args.geometry:
        from brachium.models.calibration import GEOMETRIES

        if args.model == "hopper":
            raise ParameterError("--geometry applies to --model arm or elbow, not hopper")
        common["geometry"] = check_choice("--geometry", args.geometry, GEOMETRIES)
    if args.model == "arm":
        return models.arm(muscles=args.muscles, **common)
    if not args.muscles:
        raise ParameterError("--no-muscles applies to --model arm only")
    return models.MODELS[args.model](**common)


def initial_state(model: Any, angles_deg: tuple[float, ...] | None) -> np.ndarray:
    """``model.x0`` with the joint angles of ``--initial-angles-deg`` and tendons equilibrated."""
    from brachium.models.musculature import equilibrate_tendons

    x0 = model.x0.copy()
    if angles_deg:
        names = [f"theta_{joint}" for joint in model.joints]
        if len(angles_deg) != len(names):
            raise ParameterError(
                f"--initial-angles-deg needs {len(names)} values ({', '.join(names)}) for "
                f"model {model.name!r}, got {len(angles_deg)}")
        for name, value in zip(names, angles_deg, strict=True):
            i = model.state_index(name)
            if not model.x_lb[i] <= math.radians(value) <= model.x_ub[i]:
                raise ParameterError(
                    f"--initial-angles-deg: {name} must lie in [{math.degrees(model.x_lb[i]):g}, "
                    f"{math.degrees(model.x_ub[i]):g}] deg, got {value:g}")
            x0[i] = math.radians(value)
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
        "model": model.name, "model_options": dict(model.options),
        "case": args.case, "duration_s": args.duration, "dt_s": args.dt, "method": args.method,
        "complete": traj.complete, "error": traj.metadata.get("error"),
        "n_samples": len(traj), "wall_time_s": wall,
        "final_state": dict(zip(model.states, traj.x[-1].tolist(), strict=True))
        if len(traj) else {},
        "ranges": ranges,
    }
    if "hand_x" in model.outputs and len(traj):
        summary["hand_path_signed_area_m2"] = signed_area(traj["hand_x"], traj["hand_y"])
    if "metabolic_power" in model.outputs and len(traj):
        summary["mean_metabolic_power_w_per_kg"] = float(np.mean(traj["metabolic_power"]))
    return summary


def run(args: argparse.Namespace) -> int:
    """Run one forward simulation and write summary, trajectory and figures."""
    from brachium.figures import trajectory_figures
    from brachium.models.excitation import CASES
    from brachium.models.simulate import simulate

    out = check_output_directory(args.out)
    steps(args.duration, args.dt)
    if args.case:
        check_choice("--case", args.case, CASES)
    model = build_model(args)
    x0 = initial_state(model, args.initial_angles_deg)
    excitation: Any = None
    if args.excitation:
        if len(args.excitation) != model.nu:
            raise ParameterError(
                f"--excitation needs {model.nu} values ({', '.join(model.controls)}) for "
                f"model {model.name!r}, got {len(args.excitation)}")
        excitation = np.array(args.excitation)
    elif args.case:
        excitation = args.case
    elif args.model == "hopper":
        excitation = "hop"
    args.case = args.case or ("hop" if args.model == "hopper" and not args.excitation else None)
    with run_directory(out, command="simulate", argv=args.argv) as run:
        # one CasADi call: a first signal lets it finish (and its result is kept), also when
        # the signal comes while the run's first summary is being written
        with interrupts.deferred():
            run.summary(model=model.name, case=args.case, duration_s=args.duration,
                        dt_s=args.dt, method=args.method)
            start = time.perf_counter()
            traj = simulate(model, x0, excitation, args.duration, dt=args.dt,
                            method=args.method)
        wall = time.perf_counter() - start
        run.save_trajectory(traj)
        run.summary(**_summary(traj, model, args, wall))
        figures = [] if run.interrupted else trajectory_figures(
            traj, run.file("figures"), metadata=run.png_metadata)
        status = "complete" if traj.complete else f"INCOMPLETE ({traj.metadata.get('error')})"
        print(f"simulated {model.name} for {args.duration} s in {wall:.3f} s: {status}")
    if run.destination is not None and not run.interrupted:
        print(f"wrote {run.destination / 'summary.json'}, "
              f"{run.destination / 'trajectory.npz'}, {len(figures)} figures")
    return run.exit_code

