"""``brachium stiffness``: the endpoint-stiffness protocol into a run directory."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from brachium import interrupts
from brachium.cli.args import integer, naming, real, real_list
from brachium.cli.simulate import TENDONS, steps
from brachium.errors import Interrupted, check_choice
from brachium.runs import check_output_directory, run_directory

#: largest force level accepted from the command line [N]
MAX_FORCE = 1000.0


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``stiffness`` on an ``add_subparsers()`` object."""
    from brachium.analysis.stiffness import DEFAULT_DT

    sp = sub.add_parser(
        "stiffness", help="endpoint stiffness by hand-force perturbations",
        description="Hold postures, perturb the hand in several directions and force levels, "
        "fit the endpoint stiffness; writes summary.json, table.md and figures/ into --out.")
    sp.add_argument("--model", default="arm", help="arm (the only two-joint muscle model)")
    sp.add_argument("--posture", action="append", default=None,
                    help="extended, eating, literature, initial or 'shoulder,elbow' [deg]; "
                    "repeatable or a comma list (default: all four)")
    sp.add_argument("--forces", default=(0.5, 1.0, 2.0, 5.0, 10.0),
                    type=real_list(low=0.0, high=MAX_FORCE, low_open=True, unit="N"),
                    help="force levels [N] (default 0.5,1,2,5,10)")
    sp.add_argument("--directions", type=integer(3, 64), default=8,
                    help="number of directions (3..64)")
    sp.add_argument("--duration", type=real(1e-3, 5.0, unit="s"), default=0.1,
                    help="perturbation time [s]")
    sp.add_argument("--co-contraction", type=real(0.0, 1.0), default=0.0,
                    help="minimum control of every muscle while holding (0..1)")
    sp.add_argument("--gravity", type=real(-100.0, 100.0, unit="m/s²"), default=0.0,
                    help="gravity [m/s²] (default 0: horizontal-plane protocol)")
    sp.add_argument("--curves", help="curve family: ko2018, noorani2025, degroote2016")
    sp.add_argument("--tendon", help="rigid or compliant")
    sp.add_argument("--geometry", help="muscle geometry: seed (default) or calibrated "
                    "(docs/models.md)")
    sp.add_argument("--dt", type=real(0.0, 0.01, low_open=True, unit="s"), default=DEFAULT_DT,
                    help="RK4 step [s]; must divide --duration")
    sp.add_argument("--no-figures", dest="figures", action="store_false")
    sp.add_argument("--out", required=True, help="output directory")
    sp.set_defaults(func=run)
    return sp


def run(args: argparse.Namespace) -> int:
    """Run the stiffness protocol; write summary.json, table.md and figures; print a table."""
    from brachium.analysis.stiffness import (
        POSTURES_DEG,
        FailedPosture,
        parse_postures,
        run_stiffness,
        stiffness_table,
    )
    from brachium.analysis.stiffness.figures import stiffness_figures
    from brachium.models import FAMILIES
    from brachium.models.arm import arm

    out = check_output_directory(args.out)
    check_choice("--model for the stiffness experiment", args.model, ("arm",))
    steps(args.duration, args.dt)
    kwargs: dict[str, Any] = {}
    if args.curves:
        kwargs["curves"] = check_choice("--curves", args.curves, FAMILIES)
    if args.tendon:
        kwargs["tendon"] = check_choice("--tendon", args.tendon, TENDONS)
    if args.geometry:
        from brachium.models.calibration import GEOMETRIES

        kwargs["geometry"] = check_choice("--geometry", args.geometry, GEOMETRIES)
    with naming("--posture"):
        postures = parse_postures(args.posture or list(POSTURES_DEG))
    model = arm(**kwargs)
    with run_directory(out, command="stiffness", argv=args.argv) as run:
        done: dict[str, Any] = {"postures": {}, "failed": {}}

        def record(label: str, result: Any) -> None:
            group = "failed" if isinstance(result, FailedPosture) else "postures"
            done[group][label] = result.to_json()
            run.summary(model=model.name, postures=done["postures"], failed=done["failed"])
            signum = interrupts.received()
            if signum is not None:  # CasADi may have turned the signal into a failed solve
                raise Interrupted(signum)

        experiment = run_stiffness(model, postures, args.forces, args.directions,
                                   args.duration, args.co_contraction, gravity=args.gravity,
                                   dt=args.dt, on_posture=record)
        summary = experiment.to_json()
        run.write_text("table.md", stiffness_table(summary))
        if args.figures and not run.interrupted:
            summary["figures"] = [str(p.relative_to(run.root)) for p in
                                  stiffness_figures(experiment, run.save_figure)]
        run.summary(**summary, complete=not experiment.failed)
        for label, res in summary["postures"].items():
            ka = np.array(res["analytic"]["K"])
            print(f"{label}: analytic K = [[{ka[0, 0]:.0f}, {ka[0, 1]:.0f}], "
                  f"[{ka[1, 0]:.0f}, {ka[1, 1]:.0f}]] N/m")
            for lv in res["levels"]:
                K = lv["K"]
                print(f"  {lv['force']:g} N: K = [[{K[0][0]:.0f}, {K[0][1]:.0f}], "
                      f"[{K[1][0]:.0f}, {K[1][1]:.0f}]] N/m, R² {lv['R2']:.2f}"
                      f"{', EXCLUDED' if lv['excluded'] else ''}")
        for label, res in summary["failed"].items():
            print(f"{label}: NOT HELD: {res['error']}")
    if run.destination is not None and not run.interrupted:
        print(f"wrote {run.destination / 'summary.json'} in {experiment.wall_time_s:.2f} s")
    return run.exit_code
