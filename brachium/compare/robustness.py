"""``robustness``: every controller under every perturbation family and level, on the same
task instances, resumable on the sweep's executors (a process pool or a Dask cluster) and
written through the one run writer.

One job is one (controller, perturbation, level): all instances run together as the rows of
one closed-loop run (:func:`brachium.control.closed_loop`). A job's record is stored as it
finishes (``points/<key>.json``, by the sweep's :func:`~brachium.compare.sweep.execution.
execute`); a rerun into the same ``--out`` with the same settings skips the stored jobs.

Layout of the output directory::

    summary.json          the run (complete / interrupted)
    robustness.json       the settings and levels (what a resume must match)
    optima/instance_<i>   the nominal open-loop optimum of instance i on the control grid
                          (the open-loop controller's sequence, the reference of peak error
                          and recovery), solved first, one job per instance on the same
                          executor; ``instance_<i>.solve.json`` its solve (or copy) record
    points/<key>.json     one job's rows and step times
    results.csv, timing.json, report.md, report.html, figures/*.png

Levels per family (``levels`` of them): ``pulse`` hand forces geometrically spaced over
Sapounaki et al.'s 0.5–25 N, 100 ms from ``pulse_time``, the instance's direction one of the 8
(instance i: 45° × (i mod 8)); ``mismatch`` a fraction m in [−1, 1] of the ranges
(f_max × (1 + 0.2 m), tendon slack × (1 + 0.05 m), segment mass × (1 + 0.1 m)); ``noise``
standard deviations in [0, :data:`NOISE_MAX`]; ``exo`` an elbow exoskeleton the controllers
do not model, gain in [0, :data:`EXO_GAIN_MAX`] N m/rad with delay :data:`EXO_DELAY_S`.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from brachium import control
from brachium.atomic import jsonable
from brachium.compare.document import Document
from brachium.compare.executors import ExecutorSpec, parse_executor, require_distributed
from brachium.control.mpc import MPCOptions
from brachium.control.perturbations import PULSE_DIRECTIONS_DEG, PULSE_FORCE_RANGE_N
from brachium.errors import (
    BrachiumError,
    ParameterError,
    check_choice,
    check_int,
)
from brachium.runs import RunDirectory, check_output_directory, run_directory
from brachium.tasks import FAMILIES, Task
from brachium.tasks.metrics import TRACKING_TOLERANCE_M
from brachium.trajectory import Trajectory

COMMAND = "robustness"
SETTINGS_FILE = "robustness.json"
TASKS = ("reach", "point-to-point", "circle")
PERTURBATIONS = ("pulse", "mismatch", "noise", "exo")
BUILTIN_CONTROLLERS = ("open-loop", "mpc")
#: the largest observation-noise standard deviation of the levels [observation units]
NOISE_MAX = 0.05
#: the largest exoskeleton gain of the levels [N m/rad] and its delay [s]
EXO_GAIN_MAX = 5.0
EXO_DELAY_S = 0.05
#: the folder of the nominal optima in a suite's directory
OPTIMA = "optima"
#: the columns of results.csv
COLUMNS = ("controller", "perturbation", "level", "magnitude", "instance", "success",
           "reached", "final_error", "peak_error", "recovery_time_s", "effort", "objective")
#: the unit of each family's magnitude
MAGNITUDE_UNITS = {"pulse": "N", "mismatch": "fraction of range", "noise": "std",
                   "exo": "N m/rad"}


def magnitudes(kind: str, levels: int) -> list[float]:
    """The magnitudes of ``levels`` levels of perturbation family ``kind``."""
    if kind == "pulse":
        lo, hi = PULSE_FORCE_RANGE_N
        return [10.0] if levels == 1 else np.geomspace(lo, hi, levels).tolist()
    if kind == "mismatch":
        return [1.0] if levels == 1 else np.linspace(-1.0, 1.0, levels).tolist()
    top = NOISE_MAX if kind == "noise" else EXO_GAIN_MAX
    return [top] if levels == 1 else np.linspace(0.0, top, levels).tolist()


def perturbations_of(kind: str, magnitude: float, n: int, pulse_time: float,
                     seed: int) -> list[control.Perturbation]:
    """One perturbation per instance row at ``magnitude``."""
    if kind == "pulse":
        return [control.hand_pulse(magnitude, PULSE_DIRECTIONS_DEG[i % 8], pulse_time)
                for i in range(n)]
    if kind == "mismatch":
        m = magnitude
        one = control.mismatch(1 + 0.2 * m, 1 + 0.05 * m, 1 + 0.1 * m)
        return [one] * n
    if kind == "noise":
        return [control.observation_noise(magnitude, seed=seed + 1000 * i) for i in range(n)]
    return [control.exoskeleton(magnitude, EXO_DELAY_S)] * n


@dataclass(frozen=True)
class JobPoint:
    """Where a job sits in the grid (what a failed job's record keeps)."""

    key: str
    controller: str
    perturbation: str
    level: int
    magnitude: float

    def row(self) -> dict[str, Any]:
        """The grid values of the job."""
        return {"key": self.key, "controller": self.controller,
                "perturbation": self.perturbation, "level": self.level,
                "magnitude": self.magnitude}


@dataclass(frozen=True)
class RobustnessJob:
    """Everything a worker needs for one job (plain data)."""

    point: JobPoint
    family: str
    task_options: tuple[tuple[str, Any], ...]
    instances: tuple[tuple[tuple[str, Any], ...], ...]
    controller: str
    mpc: MPCOptions
    perturbations: tuple[control.Perturbation, ...]
    optima: tuple[str, ...]
    control_dt: float = 0.01


#: a worker's policies, kept from one job to the next (loaded once), and its MPCs' first
#: solves of the nominal instances by MPC options (the same in every job of a suite; each
#: job gets a new MPC: a kept one carried its QP solver's state into the next job, which
#: changed the real-time iteration's closed loops)
_KEPT: dict[tuple[str, Any], Any] = {}
_STARTS: dict[MPCOptions, dict[tuple[Any, ...], dict[str, Any]]] = {}


def make_controller(name: str, optima: Sequence[Trajectory], mpc: MPCOptions) -> Any:
    """The controller called ``name``: ``open-loop`` (the stored optima replayed), ``mpc``,
    or a run directory (:class:`brachium.control.PolicyController`, kept in the process for
    its next job; an MPC is new in every job, sharing the process's first solves)."""
    if name == "open-loop":
        return control.OpenLoop(trajectories=list(optima))
    if name == "mpc":
        return control.MPC(mpc, starts=_STARTS.setdefault(mpc, {}))
    summary = Path(name, "summary.json")  # a run trained again is loaded again
    key = (name, summary.stat().st_mtime_ns if summary.exists() else None)
    if key not in _KEPT:
        _KEPT[key] = control.PolicyController(name, name=Path(name).name)
    return _KEPT[key]


def deviation(task: Task, traj: Trajectory, optimum: Trajectory) -> tuple[np.ndarray, float]:
    """The distance of ``traj``'s target variables from the nominal optimum's at the same
    times (rad or m; a tracking task: the hand from its reference) and the tolerance of
    that distance."""
    n = min(len(traj.t), len(optimum.t))
    if task.target is not None:
        names = task.target.names
        a = np.column_stack([traj[k][:n] for k in names])
        b = np.column_stack([np.interp(traj.t[:n], optimum.t, optimum[k]) for k in names])
        return np.linalg.norm(a - b, axis=1), float(task.target.tolerance)
    ref = task.reference_values(traj.t[:n])
    hand = np.column_stack([traj["hand_x"][:n], traj["hand_y"][:n]])
    return np.linalg.norm(hand - ref, axis=1), TRACKING_TOLERANCE_M


def recovery(t: np.ndarray, distance: np.ndarray, tolerance: float, after: float) -> float:
    """The time [s] from ``after`` until ``distance`` is within ``tolerance`` for good
    (0 if it never left; NaN if it does not return)."""
    outside = np.flatnonzero((distance > tolerance) & (t >= after - 1e-12))
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == len(t) - 1:
        return math.nan
    return float(t[last + 1] - after)


def run_job(job: RobustnessJob) -> dict[str, Any]:
    """One job in a worker: the closed-loop run of its controller under its perturbation on
    every instance, scored. Returns the sweep executor's result (``record``, no
    trajectory)."""
    start, cpu = time.perf_counter(), time.process_time()
    optima = [Trajectory.load(path) for path in job.optima]
    controller = make_controller(job.controller, optima, job.mpc)
    instances = [dict(items) for items in job.instances]
    result = control.closed_loop(controller, job.family, instances,
                                 task_options=dict(job.task_options),
                                 control_dt=job.control_dt,
                                 perturbation=list(job.perturbations))
    rows = []
    for i, (task, traj, m) in enumerate(zip(result.tasks, result.trajectories, result.metrics,
                                            strict=True)):
        pert = job.perturbations[i]
        distance, tolerance = deviation(task, traj, optima[i])
        onset = pert.onset_s
        window = traj.t >= onset - 1e-12
        final = m.get("final_angle_error_deg", m.get("final_hand_error_m",
                                                     m.get("rms_tracking_error_m", math.nan)))
        peak = float(np.max(distance[window])) if window.any() else 0.0
        if task.target is not None and task.target.kind == "state":
            peak = math.degrees(peak)  # the unit of final_angle_error_deg
        rows.append({**job.point.row(), "instance": i, "success": m.get("success", math.nan),
                     "reached": m.get("reached", math.nan), "final_error": final,
                     "peak_error": peak,
                     "recovery_time_s": recovery(traj.t[: len(distance)], distance, tolerance,
                                                 pert.end_s),
                     "effort": m.get("effort", math.nan), "objective": m["objective"]})
    record = {**job.point.row(), "status": "ok", "error": "", "rows": rows,
              "step_times_s": [float(v) for v in result.step_times_s],
              "reset_time_s": result.reset_time_s, "wall_s": time.perf_counter() - start,
              "cpu_s": time.process_time() - cpu}
    return {"record": record, "trajectory": None, "interrupted": False}


@dataclass
class RobustnessResult:
    """What :func:`run_robustness` returns: the table, timing, counts."""

    out: Path
    rows: list[dict[str, Any]]
    timing: dict[str, dict[str, float]]
    computed: int
    reused: int
    failed: int
    wall_s: float
    settings: dict[str, Any] = field(default_factory=dict)
    #: how many optima were solved and reused, their wall and CPU time [s], the keys of
    #: those Ipopt did not converge on
    optima: dict[str, Any] = field(default_factory=dict)


def check_settings(out: Path, settings: Mapping[str, Any]) -> None:
    """OutputDirectoryError when ``out`` holds a robustness run of other settings
    (:func:`brachium.compare.sweep.run.check_stored_settings`)."""
    from brachium.compare.sweep.run import check_stored_settings

    check_stored_settings(out / SETTINGS_FILE, out, jsonable(dict(settings)),
                          "a robustness run")


def check_controllers(names: Sequence[str], family: str) -> list[str]:
    """The controllers, each ``open-loop``, ``mpc`` or a training run of ``family``."""
    out = []
    if not names:
        raise ParameterError("--controller needs at least one of open-loop, mpc, RUN_DIR")
    for name in names:
        name = str(name).strip()
        if name in BUILTIN_CONTROLLERS:
            out.append(name)
            continue
        if not Path(name).is_dir():
            raise ParameterError(f"--controller {name!r}: not one of "
                                 f"{', '.join(BUILTIN_CONTROLLERS)} and no such run directory")
        policy = control.PolicyController(name)
        if policy.family != family:
            raise ParameterError(f"--controller {name}: trained on {policy.family!r}, not "
                                 f"{family!r}")
        out.append(str(Path(name)))
    if len(set(out)) != len(out):
        raise ParameterError(f"--controller lists a controller twice: {list(names)}")
    return out


def run_robustness(*, task: str = "reach", controllers: Sequence[str] = ("open-loop", "mpc"),
                   perturbations: Sequence[str] = PERTURBATIONS, levels: int = 5,
                   instances: int = 20, seed: int = 0, executor: str = "local:1",
                   out: str | Path, mpc: MPCOptions | None = None,
                   pulse_time: float | None = None,
                   task_options: Mapping[str, Any] | None = None, control_dt: float = 0.01,
                   optima_from: str | Path | None = None,
                   progress: bool = True, argv: Sequence[str] = ()) -> RobustnessResult:
    """Run (or resume) a robustness suite into ``out``.

    Args:
        task: ``reach``, ``point-to-point`` or ``circle``.
        controllers: ``open-loop``, ``mpc`` and training run directories.
        perturbations: families among :data:`PERTURBATIONS`.
        levels: levels per family (1–20).
        instances: instances drawn from the family's distribution (1–1000).
        seed: the seed of the draws and of the noise.
        executor: ``local``, ``local:N`` or ``dask://HOST:PORT``.
        out: the output directory (resumable).
        mpc: the MPC's options.
        pulse_time: the pulse's start [s] (default: 100 ms before mid-movement).
        task_options: the family's other options (e.g. ``duration``).
        control_dt: the control interval [s].
        optima_from: another robustness run on the same task, task options, seed and
            control interval: its stored optima of the instances both runs draw are copied
            instead of solved (they depend on the instances, not on the controllers).
        progress: a progress bar over jobs.
        argv: the command line, recorded in ``summary.json``.

    Raises:
        ParameterError: a bad option, before any work.
        OutputDirectoryError: ``out`` unusable or holding other settings.
    """
    from brachium.compare.sweep.execution import execute, load_points

    started = time.perf_counter()
    check_choice("--task", task, TASKS)
    kinds = [str(k).strip() for k in perturbations]
    if not kinds:
        raise ParameterError(f"--perturbation needs at least one of {', '.join(PERTURBATIONS)}")
    for kind in kinds:
        check_choice("--perturbation", kind, PERTURBATIONS)
    if len(set(kinds)) != len(kinds):
        raise ParameterError(f"--perturbation lists a family twice: {kinds}")
    levels = check_int("--levels", levels, 1, 20)
    instances = check_int("--instances", instances, 1, 1000)
    seed = check_int("--seed", seed, 0, 2**31 - 1)
    spec = parse_executor(executor)
    if spec.kind == "dask":
        require_distributed()
    mpc = mpc or MPCOptions()
    task_options = dict(task_options or {})
    family = FAMILIES[task]
    try:
        base = family.build(**task_options)
    except TypeError as exc:
        raise ParameterError(f"a task option of {task!r} is not accepted: {exc}") from None
    if "exo" in kinds and task_options.get("exo_joint") is not None:
        raise ParameterError("--perturbation exo adds an exoskeleton to the plant; the task "
                             "has one already")
    target = check_output_directory(out, mode="update", command=COMMAND)
    names = check_controllers(controllers, task)
    for name in names:  # a policy brings its episode's duration unless one is given
        if name not in BUILTIN_CONTROLLERS and "duration" not in task_options:
            own = control.PolicyController(name).env_options.get("duration")
            if own is not None:
                task_options["duration"] = float(own)
                base = family.build(**task_options)
    if "mpc" in controllers and mpc.horizon_s is not None and \
            mpc.horizon_s > base.duration + 1e-9:
        raise ParameterError(f"--horizon {mpc.horizon_s:g} s is longer than the task "
                             f"({base.duration:g} s)")
    if pulse_time is None:
        pulse_time = max(base.duration / 2 - 0.05, 0.0)
    if not (math.isfinite(pulse_time) and 0 <= pulse_time < base.duration):
        raise ParameterError(f"--pulse-time must lie in [0, {base.duration:g}) s, got "
                             f"{pulse_time}")
    rng = np.random.default_rng(seed)
    drawn = [family.sample(rng, base.model, {}) for _ in range(instances)]
    grid = {kind: magnitudes(kind, levels) for kind in kinds}
    settings = {"task": task, "task_options": task_options, "controllers": names,
                "perturbations": kinds, "levels": levels, "instances": instances,
                "seed": seed, "control_dt": control_dt, "pulse_time_s": pulse_time,
                "mpc": {k: getattr(mpc, k) for k in mpc.__dataclass_fields__}}
    check_settings(target, settings)
    donor = None if optima_from is None else optima_source(optima_from, settings, drawn)
    state = {"settings": jsonable(settings), "magnitudes": grid, "instances": drawn,
             "executor": str(spec)}
    with run_directory(target, command=COMMAND, argv=argv, mode="update") as run:
        run.write_json(SETTINGS_FILE, state)
        copied = 0 if donor is None else _copy_optima(run, target, donor)
        optima, optima_stats = _optima(run, target, task, task_options, drawn, control_dt,
                                       spec, progress)
        optima_stats.update(optima_copied=copied,
                            optima_reused=optima_stats["optima_reused"] - copied)
        run.summary(**optima_stats)
        stored = load_points(target)
        jobs = {}
        for name in names:
            for kind in kinds:
                for level, magnitude in enumerate(grid[kind]):
                    label = name if name in BUILTIN_CONTROLLERS else Path(name).name
                    key = f"{_slug(label)}__{kind}__{level:02d}"
                    if key in stored and stored[key].get("status") == "ok":
                        continue
                    jobs[key] = RobustnessJob(
                        JobPoint(key, label, kind, level, float(magnitude)), task,
                        tuple(sorted(task_options.items())),
                        tuple(tuple(sorted(o.items())) for o in drawn), name, mpc,
                        tuple(perturbations_of(kind, magnitude, instances, pulse_time, seed)),
                        tuple(optima), control_dt)
        total = len(names) * sum(len(v) for v in grid.values())
        computed = failed = 0
        interrupted = None
        if jobs:
            computed, failed, interrupted = execute(run, jobs, spec, total, progress,
                                                    worker=run_job)
        stored = load_points(target)
        records = [r for r in stored.values()]
        rows = [_numbers(row) for r in records if r.get("status") == "ok"
                for row in r["rows"]]
        timing = timing_of(records, control_dt)
        write_results(run, rows, timing)
        run.summary(jobs=total, stored=len(records), computed=computed, failed=failed,
                    jobs_cpu_s=sum(float(r.get("cpu_s", 0.0)) for r in records),
                    wall_s=time.perf_counter() - started)
        if interrupted is not None:
            raise interrupted
        write_report(run, rows, timing, settings, grid)
        run.summary(complete=True)
    return RobustnessResult(Path(out), rows, timing, computed, total - len(jobs), failed,
                            time.perf_counter() - started, settings, optima_stats)


def _numbers(row: Mapping[str, Any]) -> dict[str, Any]:
    """A stored row with its missing numbers (JSON null: NaN on writing) as NaN."""
    return {k: (math.nan if v is None and k not in ("controller", "perturbation") else v)
            for k, v in row.items()}


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in text)


@dataclass(frozen=True)
class OptimumPoint:
    """Which nominal optimum a job solves (``key`` ``instance_<i>``)."""

    key: str
    instance: int

    def row(self) -> dict[str, Any]:
        """The instance of the job."""
        return {"key": self.key, "instance": self.instance}


@dataclass(frozen=True)
class OptimumJob:
    """One instance's nominal optimum on the control grid (plain data, for a worker)."""

    point: OptimumPoint
    family: str
    task_options: tuple[tuple[str, Any], ...]
    instance: tuple[tuple[str, Any], ...]
    control_dt: float


def solve_optimum(job: OptimumJob) -> dict[str, Any]:
    """One optimum in a worker (:func:`brachium.control.grid_optimum` from the task's own
    guess). Returns the executor's result: the trajectory (the last iterate, marked
    incomplete, if Ipopt did not converge) and a record of the solve."""
    start, cpu = time.perf_counter(), time.process_time()
    task = control.instance_tasks(job.family, [dict(job.instance)], dict(job.task_options))[0]
    solution = control.grid_optimum(task, job.control_dt)
    record = {**job.point.row(), "status": "ok", "error": "", "success": solution.success,
              "solver_status": solution.status, "iterations": solution.iterations,
              "objective": solution.objective, "build_time_s": solution.build_time_s,
              "solve_time_s": solution.solve_time_s, "wall_s": time.perf_counter() - start,
              "cpu_s": time.process_time() - cpu}
    return {"record": record, "trajectory": solution.trajectory,
            "interrupted": solution.interrupted}


def _optimum_key(i: int) -> str:
    """The key of instance ``i``'s optimum (its file under ``optima/``)."""
    return f"instance_{i:03d}"


def _store_optimum(run: RunDirectory, key: str, result: dict[str, Any]) -> dict[str, Any]:
    """Write one solved optimum: ``optima/<key>`` (the trajectory, whose ``.json`` written
    last marks it done), then its solve record ``optima/<key>.solve.json``; a job that
    raised leaves only the record."""
    record = result["record"]
    if result.get("trajectory") is not None:
        run.save_trajectory(result["trajectory"], f"{OPTIMA}/{key}")
    run.write_json(f"{OPTIMA}/{key}.solve.json", record)
    return record


def optima_source(source: str | Path, settings: Mapping[str, Any],
                  drawn: Sequence[Mapping[str, Any]]) -> dict[int, Path]:
    """The stored optima of the robustness run ``source`` that this run can use: those of
    the instances both draw (same index and values), if its task, task options, seed and
    control interval are this run's; by instance index, the paths without suffix.

    Raises:
        ParameterError: ``source`` is no robustness run, or one of other settings.
    """
    folder = Path(source)
    try:
        state = json.loads((folder / SETTINGS_FILE).read_text())
        theirs, instances = state["settings"], state["instances"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ParameterError(f"--optima-from {folder}: no robustness run there (its "
                             f"{SETTINGS_FILE}: {exc})") from None
    for key in ("task", "task_options", "seed", "control_dt"):
        if theirs.get(key) != jsonable(settings[key]):
            raise ParameterError(f"--optima-from {folder}: its {key} is {theirs.get(key)!r}, "
                                 f"this run's {jsonable(settings[key])!r}")
    found = {}
    for i, instance in enumerate(drawn[: len(instances)]):
        path = folder / OPTIMA / _optimum_key(i)
        if instances[i] == jsonable(dict(instance)) and Path(str(path) + ".json").exists():
            found[i] = path
    return found


def _copy_optima(run: RunDirectory, target: Path, donor: Mapping[int, Path]) -> int:
    """Copy the optima ``donor`` gives (:func:`optima_source`) that ``target`` lacks, with
    their solve records; returns how many."""
    copied = 0
    for i, path in sorted(donor.items()):
        key = _optimum_key(i)
        if (target / OPTIMA / f"{key}.json").exists():
            continue
        record_path = path.parent / f"{key}.solve.json"
        record = json.loads(record_path.read_text()) if record_path.exists() else {}
        _store_optimum(run, key, {"record": {**record, "copied_from": str(path)},
                                  "trajectory": Trajectory.load(path)})
        copied += 1
    return copied


def _optima(run: RunDirectory, target: Path, family: str, task_options: Mapping[str, Any],
            drawn: Sequence[Mapping[str, Any]], control_dt: float,
            spec: ExecutorSpec, progress: bool) -> tuple[list[str], dict[str, Any]]:
    """The nominal optimum of every instance on the control grid, each solved once, one job
    per instance on the suite's executor, and stored (``optima/instance_<i>``); a rerun
    solves only the missing ones. Each starts from the task's own guess: a warm start from
    the previous instance's optimum (what the sequential loop did) took more iterations in
    3 of 4 elbow instances and ended in another local optimum in 2 (docs/compare.md), and
    would order the jobs. Returns their paths (without suffix) and what the solving took.

    Raises:
        BrachiumError: an optimum's job failed (its error in ``optima/<key>.solve.json``).
    """
    from brachium.compare.sweep.execution import execute

    paths = [str(target / OPTIMA / _optimum_key(i)) for i in range(len(drawn))]
    jobs = {}
    for i, instance in enumerate(drawn):
        if not Path(paths[i] + ".json").exists():
            key = _optimum_key(i)
            jobs[key] = OptimumJob(OptimumPoint(key, i), family,
                                   tuple(sorted(task_options.items())),
                                   tuple(sorted(instance.items())), control_dt)
    stats: dict[str, Any] = {"optima_solved": 0, "optima_reused": len(drawn) - len(jobs)}
    if not jobs:
        return paths, stats
    started = time.perf_counter()
    computed, _, interrupted = execute(run, jobs, spec, len(drawn), progress,
                                       worker=solve_optimum, store=_store_optimum,
                                       desc="optima")
    records = [json.loads(path.read_text()) for key in jobs
               if (path := target / OPTIMA / f"{key}.solve.json").exists()]
    stats.update(optima_solved=computed, optima_wall_s=time.perf_counter() - started,
                 optima_cpu_s=sum(r.get("cpu_s", 0.0) for r in records),
                 optima_unconverged=[r["key"] for r in records if not r.get("success")])
    if interrupted is not None:
        raise interrupted
    missing = [key for key in jobs if not (target / OPTIMA / f"{key}.json").exists()]
    if missing:
        raise BrachiumError(f"the nominal optima of {', '.join(missing)} failed (their "
                            f"errors: {OPTIMA}/<key>.solve.json); the jobs need every one")
    return paths, stats


def timing_of(records: Sequence[Mapping[str, Any]], control_dt: float
              ) -> dict[str, dict[str, float]]:
    """Per controller: the control step's median, p95 and max [s] over its jobs, and the
    real-time factor."""
    by: dict[str, list[float]] = {}
    for record in records:
        by.setdefault(record["controller"], []).extend(record.get("step_times_s", []))
    return {name: control.timing_summary(np.asarray(times), control_dt)
            for name, times in sorted(by.items())}


def write_results(run: RunDirectory, rows: Sequence[Mapping[str, Any]],
                  timing: Mapping[str, Any]) -> None:
    """``results.csv`` (:data:`COLUMNS`) and ``timing.json``."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(COLUMNS), extrasaction="ignore")
    writer.writeheader()
    order = sorted(rows, key=lambda r: (r["controller"], r["perturbation"], r["level"],
                                        r["instance"]))
    for row in order:
        writer.writerow({k: row.get(k) for k in COLUMNS})
    run.write_bytes("results.csv", buffer.getvalue().encode())
    run.write_json("timing.json", dict(timing))


def success_table(rows: Sequence[Mapping[str, Any]]) -> dict[tuple[str, str, int], float]:
    """The success rate by (controller, perturbation, level)."""
    groups: dict[tuple[str, str, int], list[float]] = {}
    for row in rows:
        groups.setdefault((row["controller"], row["perturbation"], int(row["level"])),
                          []).append(float(row["success"]))
    return {k: float(np.mean(v)) for k, v in groups.items()}


def write_report(run: RunDirectory, rows: Sequence[Mapping[str, Any]],
                 timing: Mapping[str, Mapping[str, float]], settings: Mapping[str, Any],
                 grid: Mapping[str, Sequence[float]]) -> None:
    """report.md and report.html: success against magnitude per controller, a heatmap per
    perturbation family, the timing table."""
    from brachium import plotting

    rates = success_table(rows)
    controllers = sorted({r["controller"] for r in rows})
    kinds = [k for k in settings["perturbations"] if k in grid]
    doc = Document(f"Robustness: {settings['task']}")
    doc.paragraph(f"{settings['instances']} instances (seed {settings['seed']}), "
                  f"{settings['levels']} levels per perturbation family, controllers "
                  f"{', '.join(controllers)}. Success is held at the end (the scoring path's "
                  "`success`); peak error and recovery are measured from the nominal "
                  "open-loop optimum of the same instance. Final and peak error are in deg "
                  "for a joint target (reach), in m for a hand target (point-to-point) and "
                  "for tracking (circle: the RMS and the largest hand distance from the "
                  "reference).")
    doc.heading("Control step time")
    doc.table(["controller", "median [ms]", "p95 [ms]", "max [ms]", "real-time factor"],
              [[name, 1e3 * t["median_s"], 1e3 * t["p95_s"], 1e3 * t["max_s"],
                t["real_time_factor"]] for name, t in timing.items()])
    if kinds and controllers:
        fig, axes = plotting.subplots(1, len(kinds), figsize=(4 * len(kinds), 3.2),
                                      squeeze=False)
        for ax, kind in zip(axes[0], kinds, strict=True):
            for name in controllers:
                values = [rates.get((name, kind, lv), math.nan) for lv in range(len(grid[kind]))]
                ax.plot(grid[kind], values, marker="o", label=name)
            if kind == "pulse":
                ax.set_xscale("log")
            ax.set(xlabel=f"{kind} [{MAGNITUDE_UNITS[kind]}]", ylabel="success rate",
                   ylim=(-0.05, 1.05), title=kind)
        axes[0, 0].legend()
        doc.figure("success_vs_magnitude", fig, "Success (held at the end) against the "
                   "perturbation's magnitude, per controller")
        fig, axes = plotting.subplots(1, len(kinds), figsize=(4 * len(kinds), 0.6 *
                                      len(controllers) + 2), squeeze=False)
        for ax, kind in zip(axes[0], kinds, strict=True):
            matrix = np.array([[rates.get((name, kind, lv), math.nan)
                                for lv in range(len(grid[kind]))] for name in controllers])
            image = ax.imshow(matrix, vmin=0, vmax=1, cmap="viridis", aspect="auto")
            ax.set_yticks(range(len(controllers)), controllers)
            ax.set_xticks(range(len(grid[kind])), [f"{m:.3g}" for m in grid[kind]])
            ax.set(title=kind, xlabel=MAGNITUDE_UNITS[kind])
        fig.colorbar(image, ax=list(axes[0]), label="success rate")
        fig.set_layout_engine("constrained")
        doc.figure("success_heatmaps", fig, "Success rate by controller and level")
    for kind in kinds:
        doc.heading(f"{kind} ({MAGNITUDE_UNITS[kind]})")
        table = []
        for name in controllers:
            for level, magnitude in enumerate(grid[kind]):
                sel = [r for r in rows if r["controller"] == name and r["perturbation"] == kind
                       and int(r["level"]) == level]
                if not sel:
                    continue
                table.append([name, level, magnitude, float(np.mean([r["success"] for r in sel])),
                              float(np.nanmedian([r["final_error"] for r in sel])),
                              float(np.nanmedian([r["peak_error"] for r in sel])),
                              float(np.nanmedian([r["recovery_time_s"] for r in sel]))
                              if any(np.isfinite(r["recovery_time_s"]) for r in sel)
                              else math.nan,
                              float(np.median([r["effort"] for r in sel])),
                              float(np.median([r["objective"] for r in sel]))])
        doc.table(["controller", "level", "magnitude", "success", "final error (median)",
                   "peak error (median)", "recovery [s] (median)", "effort", "objective"],
                  table)
    doc.write(run)


__all__ = ["BUILTIN_CONTROLLERS", "COLUMNS", "PERTURBATIONS", "TASKS", "JobPoint",
           "RobustnessJob", "RobustnessResult", "magnitudes", "optima_source",
           "perturbations_of",
           "run_job", "run_robustness", "timing_of"]
