"""Movement-shape benchmark: are the optimal reaches and point-to-point movements human-like?

Solves the reach (elbow) and point-to-point (arm) optima over instances drawn from each task's
distribution (``Family.sample``, seeded) and prints one JSON line per instance with the shape
measures of :mod:`brachium.analysis.movement_shape`, then one summary line per family against
the targets (docs/validation.md, "Movement shape").

    python benchmarks/movement_shape.py [--instances 50] [--seed 0] [--family reach]
        [--passive physiological] [--effort excitation2] [--smoothness 1e-4]
        [--intervals 100] [--jerk W] [--acceleration W] [--final-rest W]
        [--umberger W]

``--jerk``, ``--acceleration``, ``--final-rest`` replace the tasks' default weights (the reach:
jerk 1e-6, final rest 1; point-to-point: hand acceleration 1e-2, final rest 1);
``--umberger W`` adds W × Umberger's metabolic energy [J/kg]. ``--passive seed --jerk 0
--acceleration 0 --final-rest 0`` is the earlier model and cost.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from benchmark_common import emit, machine_info

from brachium import ocp
from brachium.analysis.movement_shape import (
    hand_movement_shape,
    joint_movement_shape,
)
from brachium.errors import ParameterError
from brachium.tasks import FAMILIES

#: the ElbowReach / issue instances (initial_deg, target_deg, duration [s])
REACH_CASES = ((45.0, 110.0, 0.5), (45.0, 110.0, 1.0), (84.6, 38.7, 1.0), (100.0, 60.0, 1.0))


def reach_model(passive: str):
    """The reach task's default model with the given passive preset."""
    return sys.modules["brachium.tasks.reach"].default_model(passive=passive)


def arm_model(passive: str):
    """The point-to-point task's default model with the given passive preset."""
    return sys.modules["brachium.tasks.point_to_point"].default_model(passive=passive)


#: cost options passed to every build (set by :func:`main`)
EXTRA: dict[str, Any] = {}


def solve_reach(model, options: dict[str, Any], effort: str, smoothness: float,
                intervals: int) -> dict[str, Any]:
    """Solve one reach instance; the shape measures and solver facts."""
    extra = {k: v for k, v in EXTRA.items() if k != "acceleration_weight"}
    task = FAMILIES["reach"].build(model, effort_kind=effort, smoothness_weight=smoothness,
                                   **extra, **options)
    t0 = time.perf_counter()
    sol = ocp.solve(task, ocp.transcription("hermite-simpson", intervals))
    tr = sol.trajectory
    shape = joint_movement_shape(tr.t, tr["theta_elbow"], tr["omega_elbow"],
                                 math.radians(options["initial_deg"]),
                                 math.radians(options["target_deg"]))
    return {"success": bool(sol.success), "objective": float(sol.objective),
            "solve_s": time.perf_counter() - t0, **shape}


def solve_point_to_point(model, options: dict[str, Any], effort: str, smoothness: float,
                         intervals: int) -> dict[str, Any]:
    """Solve one point-to-point instance; the shape measures and solver facts."""
    task = FAMILIES["point-to-point"].build(model, effort_kind=effort,
                                            smoothness_weight=smoothness, **EXTRA, **options)
    t0 = time.perf_counter()
    sol = ocp.solve(task, ocp.transcription("hermite-simpson", intervals))
    tr = sol.trajectory
    hand = np.column_stack([tr["hand_x"], tr["hand_y"]])
    vel = np.column_stack([tr["hand_vx"], tr["hand_vy"]])
    shape = hand_movement_shape(tr.t, hand, vel, np.asarray(options["start"]),
                                np.asarray(options["end"]))
    return {"success": bool(sol.success), "objective": float(sol.objective),
            "solve_s": time.perf_counter() - t0, **shape}


def summarise(family: str, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The summary line of a family: fractions meeting the targets, medians."""
    ok = [r for r in rows if r.get("success")]
    out: dict[str, Any] = {"benchmark": "movement_shape_summary", "family": family,
                           "instances": len(rows), "solved": len(ok),
                           "refused": sum(1 for r in rows if "refused" in r)}
    if not ok:
        return out
    r2 = [r["r2_min_jerk"] for r in ok]
    out["median_r2_min_jerk"] = statistics.median(r2)
    out["min_r2_min_jerk"] = min(r2)
    out["median_peak_mean_ratio"] = statistics.median(r["peak_mean_ratio"] for r in ok)
    if family == "reach":
        good = [r for r in ok if r["overshoot_deg"] <= 2.0 and r["reversals"] == 0]
        out["fraction_overshoot_le_2deg_no_reversal"] = len(good) / len(ok)
        out["max_overshoot_deg"] = max(r["overshoot_deg"] for r in ok)
    else:
        good = [r for r in ok if r["path_ratio"] <= 1.15 and r["speed_peaks"] == 1]
        out["fraction_path_le_1.15_one_peak"] = len(good) / len(ok)
        out["median_path_ratio"] = statistics.median(r["path_ratio"] for r in ok)
        out["max_path_ratio"] = max(r["path_ratio"] for r in ok)
    return out


def run(family: str, n: int, seed: int, passive: str, effort: str, smoothness: float,
        intervals: int, cases: bool = True) -> list[dict[str, Any]]:
    """Solve the instances of ``family`` and emit their lines; returns the rows."""
    model = reach_model(passive) if family == "reach" else arm_model(passive)
    fam = FAMILIES[family]
    solve = solve_reach if family == "reach" else solve_point_to_point
    rng = np.random.default_rng(seed)
    drawn = [fam.sample(rng, model, {}) for _ in range(n)]
    rows = []
    common = {"passive": passive, "effort": effort, "smoothness": smoothness, **EXTRA}
    if cases and family == "reach":
        for a, b, T in REACH_CASES:
            options = {"initial_deg": a, "target_deg": b, "duration": T}
            emit(benchmark="movement_shape_case", family=family, **common, **options,
                 **solve(model, options, effort, smoothness, intervals))
    for i, options in enumerate(drawn):
        record: dict[str, Any] = {"benchmark": "movement_shape", "family": family,
                                  "index": i, **common,
                                  **{k: list(v) if isinstance(v, tuple) else v
                                     for k, v in options.items()}}
        try:
            record.update(solve(model, options, effort, smoothness, intervals))
        except ParameterError as err:
            record["refused"] = str(err)
        emit(**record)
        rows.append(record)
    emit(**summarise(family, rows), **common)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--family", choices=("reach", "point-to-point", "both"), default="both")
    parser.add_argument("--passive", default="physiological")
    parser.add_argument("--effort", default="excitation2")
    parser.add_argument("--smoothness", type=float, default=None,
                        help="smoothness weight (default: each task's own)")
    parser.add_argument("--intervals", type=int, default=100)
    parser.add_argument("--jerk", type=float, default=None)
    parser.add_argument("--acceleration", type=float, default=None)
    parser.add_argument("--final-rest", type=float, default=None)
    parser.add_argument("--umberger", type=float, default=None)
    args = parser.parse_args(argv)
    for key, value in (("jerk_weight", args.jerk), ("acceleration_weight", args.acceleration),
                       ("final_rest_weight", args.final_rest)):
        if value is not None:
            EXTRA[key] = value
    if args.umberger is not None:
        EXTRA.update(metabolic_weight=args.umberger, metabolic_output="umberger_power")
    emit(**machine_info())
    families = ("reach", "point-to-point") if args.family == "both" else (args.family,)
    for family in families:
        smoothness = args.smoothness
        if smoothness is None:
            smoothness = 1e-4 if family == "reach" else 0.0
        run(family, args.instances, args.seed, args.passive, args.effort, smoothness,
            args.intervals)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
