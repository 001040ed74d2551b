"""Trajectory-optimisation speed (brachium.ocp) and a comparison with OpenSim Moco, as JSON lines.

Run: ``python benchmarks/ocp.py`` (about six minutes; ``--quick``: 100 intervals only;
``--no-moco``: skip the Moco comparison; ``--end-to-end``: only the end-to-end section and
Moco; ``--moco-only``: only Moco). Every line is one JSON object; the first describes the
machine. The process is pinned to one CPU core, and so is the Moco subprocess it starts.

First, ``ocp_end_to_end`` lines: the wall (and CPU) time of whole ``ocp.solve`` calls for the
reach and the circle with Hermite–Simpson and 100 intervals, with the NLP's functions on
CasADi's virtual machine (``vm``), compiled into a fresh cache (``compiled_cold``, the first
solve of the task family, compilation included) and loaded from it (``compiled_warm``).

Then, for each task (``reach``, ``circle``), scheme and number of mesh intervals the line
holds the median solve time (Ipopt only), build time (NLP construction, ``nlpsol``) and wall
time of the whole call over 3 runs, or 1 run where one build + solve takes more than 5 s, with
Ipopt's iterations, the objective, the task metric and the dynamic consistency (compiled RK4
re-integration of the optimal controls on a 20× finer grid).

The Moco comparison solves the reach (effort only, ``smoothness_weight=0``) with Hermite–Simpson
and 100 intervals in both tools; Moco runs in a subprocess (``benchmarks/moco_reach.py``),
because OpenSim's bundled CasADi crashes next to brachium's. brachium solves it twice, with the
midpoint controls tied to the node mean (Moco's default) and free (``--moco-variants all``
adds the Moco solve with free midpoints); each Moco objective is compared with the brachium
solve of the same problem.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from benchmark_common import emit
from benchmark_common import machine_info as common_machine_info

from brachium import ocp, tasks
from brachium.models.curves import degroote2016
from brachium.models.elbow import D_BIC, D_TRC, ELBOW_MUSCLES, L_ARM
from brachium.models.passive import PassivePreset, passive_preset
from brachium.models.skeleton import TABLE_II

SCHEMES = ("trapezoidal", "hermite-simpson", "radau", "multiple-shooting")
INTERVALS = (50, 100, 200)
#: wall-time targets [s] of one solve (Ipopt only), by (task, scheme or None = any, intervals)
TARGETS = {("reach", None, 100): 0.3, ("circle", "hermite-simpson", 100): 2.0}
SINGLE_RUN_ABOVE_S = 5.0  # build + solve; above this one run instead of the median of 3
#: cases left out unless --all (none at present: with the MX graph every case fits)
SLOW: set[tuple[str, str, int]] = set()
MOCO_SCRIPT = Path(__file__).with_name("moco_reach.py")
MOCO_TIMEOUT_S = 600.0



def machine_info() -> dict[str, Any]:
    """CPU model, core count, versions."""
    return common_machine_info(
        casadi=ca.__version__, numpy=np.__version__, ipopt="bundled with casadi, MUMPS",
        hessian="exact", solver_options=repr(ocp.SolverOptions()), git_commit=git_commit())


def git_commit() -> str | None:
    """HEAD of the repository holding this file, ``+dirty`` if brachium/ has changes."""
    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, text=True,
                              capture_output=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "brachium"], cwd=root,
                               text=True, capture_output=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return head + ("+dirty" if dirty else "")


def target_of(task: str, scheme: str, intervals: int) -> float | None:
    return TARGETS.get((task, scheme, intervals), TARGETS.get((task, None, intervals)))


def solve_repeated(make_task, scheme: str, intervals: int, options: ocp.SolverOptions | None = None,
                   repeats: int = 3, midpoint_controls: str = "free"
                   ) -> tuple[ocp.Solution, list[dict]]:
    """Solve ``repeats`` times (once if build + solve exceeds SINGLE_RUN_ABOVE_S); the last
    Solution and the per-run times (``wall``: the whole ``ocp.solve`` call, task built
    outside it; ``cpu``: its process CPU time, less sensitive to a shared machine).
    ``midpoint_controls``: Hermite–Simpson's (``free`` or ``linear``)."""
    runs = []
    while True:
        task = make_task()
        t0, c0 = time.perf_counter(), time.process_time()
        sol = ocp.solve(task, ocp.transcription(scheme, intervals,
                                                midpoint_controls=midpoint_controls),
                        options=options)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        runs.append({"solve": sol.solve_time_s, "build": sol.build_time_s, "wall": wall,
                     "cpu": cpu})
        if len(runs) == repeats or sol.solve_time_s + sol.build_time_s > SINGLE_RUN_ABOVE_S:
            return sol, runs


def record_of(sol: ocp.Solution, runs: list[dict], **extra: Any) -> dict[str, Any]:
    solve = statistics.median(r["solve"] for r in runs)
    return {
        **extra, "solve_time_s": solve,
        "build_time_s": statistics.median(r["build"] for r in runs),
        "wall_time_s": statistics.median(r["wall"] for r in runs),
        "cpu_time_s": statistics.median(r["cpu"] for r in runs),
        "n_repeats": len(runs), "success": sol.success, "status": sol.status,
        "iterations": sol.iterations, "objective": sol.objective, "cost_terms": sol.cost_terms,
        "metrics": sol.metrics, "dynamic_consistency_error": sol.dynamic_consistency_error,
        "max_constraint_violation": sol.max_constraint_violation,
    }


def schemes_benchmark(intervals: tuple[int, ...], include_slow: bool) -> None:
    for task_name, make_task in (("reach", tasks.reach), ("circle", tasks.circle)):
        for scheme in SCHEMES:
            for n in intervals:
                target = target_of(task_name, scheme, n)
                base = {"benchmark": "ocp", "task": task_name, "scheme": scheme, "intervals": n}
                if (task_name, scheme, n) in SLOW and not include_slow:
                    emit(**base, skipped=True, note="left out to keep the run short (--all)")
                    continue
                sol, runs = solve_repeated(make_task, scheme, n)
                rec = record_of(sol, runs, **base)
                rec["target_s"] = target
                if target is not None:
                    rec["meets_target"] = rec["solve_time_s"] < target
                    rec["meets_target_incl_build"] = (rec["solve_time_s"]
                                                      + rec["build_time_s"]) < target
                emit(**rec)


#: end-to-end targets [s] of a warm-cache compiled ``ocp.solve`` (issue 11)
END_TO_END_TARGETS = {"reach": 0.1, "circle": 0.25}
COLD_TARGET_S = 3.0


def end_to_end_benchmark() -> dict[str, float]:
    """Whole ``ocp.solve`` calls, Hermite–Simpson 100: CasADi's virtual machine, compiled NLP
    functions built in a fresh cache (cold, one run) and loaded from it (warm, median of 5).
    Returns the warm wall times by task."""
    warm_walls = {}
    old = os.environ.get("BRACHIUM_CACHE_DIR")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["BRACHIUM_CACHE_DIR"] = tmp
        try:
            for name, make in (("reach", tasks.reach), ("circle", tasks.circle)):
                vm, vm_runs = solve_repeated(make, "hermite-simpson", 100, repeats=5)
                cold, cold_runs = solve_repeated(make, "hermite-simpson", 100,
                                                 ocp.SolverOptions(compiled=True), repeats=1)
                warm, warm_runs = solve_repeated(make, "hermite-simpson", 100,
                                                 ocp.SolverOptions(compiled=True), repeats=5)
                for kind, sol, runs in (("vm", vm, vm_runs), ("compiled_cold", cold, cold_runs),
                                        ("compiled_warm", warm, warm_runs)):
                    rec = record_of(sol, runs, benchmark="ocp_end_to_end", task=name,
                                    scheme="hermite-simpson", intervals=100, nlp=kind)
                    if kind == "compiled_warm":
                        rec["target_s"] = END_TO_END_TARGETS[name]
                        rec["meets_target"] = rec["wall_time_s"] <= rec["target_s"]
                        warm_walls[name] = rec["wall_time_s"]
                    if kind == "compiled_cold":
                        rec["target_s"] = COLD_TARGET_S
                        rec["meets_target"] = rec["wall_time_s"] <= COLD_TARGET_S
                    rec["same_as_vm"] = (sol.iterations == vm.iterations
                                         and abs(sol.objective - vm.objective)
                                         <= 1e-12 * abs(vm.objective))
                    emit(**rec)
                emit(benchmark="ocp_end_to_end_speedup", task=name,
                     value=statistics.median(r["wall"] for r in vm_runs)
                     / statistics.median(r["wall"] for r in warm_runs),
                     unit="vm / compiled-warm wall time of ocp.solve", n_repeats=5)
        finally:
            if old is None:
                del os.environ["BRACHIUM_CACHE_DIR"]
            else:
                os.environ["BRACHIUM_CACHE_DIR"] = old
    return warm_walls


#: the reach both engines solve: effort only (Moco's MocoControlGoal), the default model
MOCO_TASK = {"smoothness_weight": 0.0, "jerk_weight": 0.0, "final_rest_weight": 0.0}


def moco_parameters(variants: list[dict[str, Any]], task: tasks.Task | None = None,
                    preset: str | PassivePreset | None = None) -> dict[str, Any]:
    """The brachium elbow and reach task, in numbers for moco_reach.py: the muscles, the
    passive joint element (``passive``: fibre passive force on/off, stiffness [N m/rad], rest
    angle [rad], damping [N m s/rad], fibre damping [-]) and the activations the start is held
    with. Default: the benchmark's reach (``task``) with its model's passive preset
    (``preset``, needed for a custom :class:`~brachium.models.passive.PassivePreset`)."""
    task = task if task is not None else tasks.reach(**MOCO_TASK)
    model = task.model
    preset = passive_preset(preset if preset is not None
                            else model.options.get("passive", "seed"))
    joint = preset.elbow
    passive = {"fibre_passive": preset.fibre_passive,
               "stiffness": joint.stiffness if joint else 0.0,
               "rest_angle": joint.rest_angle if joint else 0.0,
               "damping": joint.damping if joint else 0.0,
               "fibre_damping": preset.fibre_damping}
    i = model.state_index("theta_elbow")
    j = model.state_index("omega_elbow")
    muscles = []
    for m, d, flexor in zip(ELBOW_MUSCLES, (D_BIC, D_TRC), (True, False), strict=True):
        muscles.append({"name": m.name, "f_max": m.f_max, "l_opt": m.l_opt,
                        "l_slack": m.l_slack, "v_max": m.v_max, "d": d, "flexor": flexor})
    return {
        "gravity": float(model.options.get("gravity", 0.0)),
        "forearm_mass": TABLE_II.m2, "forearm_com": TABLE_II.r2,
        "forearm_inertia": TABLE_II.i2, "upper_arm_length": L_ARM,
        "tau_act": degroote2016.TAU_ACT, "tau_deact": degroote2016.TAU_DEACT,
        "activation_smoothing": degroote2016.ACT_B, "muscles": muscles, "passive": passive,
        "initial_activations": {m["name"]: task.initial_state[f"a_{m['name']}"]
                                for m in muscles},
        "theta0": task.initial_state["theta_elbow"], "theta1": task.final_state["theta_elbow"],
        "duration": task.duration,
        "theta_bounds": [float(model.x_lb[i]), float(model.x_ub[i])],
        "omega_bound": float(model.x_ub[j]),
        "intervals": 100, "transcription": "hermite-simpson", "tolerance": 1e-8,
        "repeats": 3, "single_run_above_s": 60.0, "variants": variants,
    }


def run_moco(params: dict[str, Any]) -> list[dict[str, Any]]:
    """Run moco_reach.py; its JSON lines, or one record saying why there are none."""
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "params.json"
        out = Path(tmp) / "result.json"
        cfg.write_text(json.dumps(params))
        t0 = time.perf_counter()
        try:
            proc = subprocess.run([sys.executable, str(MOCO_SCRIPT), str(cfg), str(out)],
                                  capture_output=True, text=True, timeout=MOCO_TIMEOUT_S,
                                  cwd=tmp)
        except subprocess.TimeoutExpired:
            partial = json.loads(out.read_text()) if out.exists() else []
            return [*partial, {"benchmark": "moco_reach", "success": False,
                               "error": f"Moco took more than {MOCO_TIMEOUT_S:.0f} s; stopped"}]
        records = [json.loads(line) for line in proc.stdout.splitlines()
                   if line.startswith("{")]
        if proc.returncode != 0 and not records:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
            records = [{"benchmark": "moco_reach", "success": False,
                        "error": f"exit code {proc.returncode} after "
                                 f"{time.perf_counter() - t0:.1f} s: {' | '.join(tail)}"}]
        return records


def moco_benchmark(all_variants: bool) -> None:
    """brachium and Moco on the same reach: Hermite–Simpson, 100 intervals, effort only.

    Each Moco variant is compared with the brachium solve of the same problem: Moco's default
    ties each midpoint control to the mean of its interval's node controls (brachium's
    ``midpoint_controls="linear"``), ``free-midpoint-controls`` leaves them free (brachium's
    default). With a pure effort cost the two problems have different optima (the free
    midpoints let the excitation alternate between nodes and midpoints), so only like is
    compared with like."""
    make = functools.partial(tasks.reach, **MOCO_TASK)
    ours: dict[str, dict[str, Any]] = {}
    final_deg: dict[str, float] = {}
    for midpoints in ("linear", "free"):
        sol, runs = solve_repeated(make, "hermite-simpson", 100, midpoint_controls=midpoints)
        rec = record_of(sol, runs, benchmark="brachium_reach_effort_only",
                        scheme="hermite-simpson", midpoint_controls=midpoints, intervals=100,
                        tol=1e-8, hessian="exact")
        rec["peak_excitation"] = dict(zip(sol.trajectory.control_names,
                                          np.max(sol.trajectory.u, axis=0).tolist(),
                                          strict=True))
        emit(**rec)
        ours[midpoints] = rec
        final_deg[midpoints] = math.degrees(sol.trajectory["theta_elbow"][-1])
    compiled_options = ocp.SolverOptions(compiled=True)
    solve_repeated(make, "hermite-simpson", 100, compiled_options, repeats=1,
                   midpoint_controls="linear")  # builds the library if not cached
    csol, cruns = solve_repeated(make, "hermite-simpson", 100, compiled_options, repeats=5,
                                 midpoint_controls="linear")
    compiled = record_of(csol, cruns, benchmark="brachium_reach_effort_only_compiled",
                         scheme="hermite-simpson", midpoint_controls="linear", intervals=100,
                         tol=1e-8, hessian="exact")
    emit(**compiled)
    variants = [{"name": "moco-defaults", "hessian": "limited-memory",
                 "interpolate_midpoint_controls": True}]
    if all_variants:
        variants.append({"name": "free-midpoint-controls", "hessian": "limited-memory",
                         "interpolate_midpoint_controls": False})
    for rec in run_moco(moco_parameters(variants)):
        emit(**rec)
        if rec.get("solve_time_s") is None:
            continue
        midpoints = "linear" if rec["interpolate_midpoint_controls"] else "free"
        mine = ours[midpoints]
        emit(benchmark="moco_vs_brachium_reach", variant=rec.get("variant"),
             midpoint_controls=midpoints,
             ratio_solve=rec["solve_time_s"] / mine["solve_time_s"],
             ratio_incl_build=(rec["solve_time_s"] + rec["build_time_s"])
             / (mine["solve_time_s"] + mine["build_time_s"]),
             moco_objective=rec.get("objective"), brachium_objective=mine["objective"],
             objective_relative_difference=(rec["objective"] - mine["objective"])
             / mine["objective"] if rec.get("objective") is not None else None,
             objective_target=0.02,
             ratio_end_to_end=rec["solve_time_s"] / mine["wall_time_s"],
             ratio_end_to_end_compiled=rec["solve_time_s"] / compiled["wall_time_s"]
             if midpoints == "linear" else None,
             target_end_to_end_compiled=50.0,
             moco_iterations=rec.get("iterations"), brachium_iterations=mine["iterations"],
             unit="Moco / brachium wall time", target=10.0,
             meets_target=rec["solve_time_s"] / mine["solve_time_s"] >= 10.0,
             final_angle_deg={"moco": math.degrees(rec["final_theta_rad"]),
                              "brachium": final_deg[midpoints]}
             if rec.get("final_theta_rad") is not None else None)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="100 intervals only")
    parser.add_argument("--all", action="store_true",
                        help="include the slow cases (circle, multiple shooting, 200)")
    parser.add_argument("--no-moco", action="store_true", help="skip the Moco comparison")
    parser.add_argument("--end-to-end", action="store_true",
                        help="only the end-to-end section (VM, compiled cold and warm) and Moco")
    parser.add_argument("--moco-only", action="store_true", help="only the Moco comparison")
    parser.add_argument("--moco-variants", choices=("default", "all"), default="default",
                        help="'all' adds Moco with free midpoint controls (about 1 min more)")
    args = parser.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    emit(**machine_info())
    if args.moco_only:
        moco_benchmark(args.moco_variants == "all")
        return
    end_to_end_benchmark()
    if not args.end_to_end:
        schemes_benchmark((100,) if args.quick else INTERVALS, args.all)
    if not args.no_moco:
        moco_benchmark(args.moco_variants == "all")


if __name__ == "__main__":
    main()
