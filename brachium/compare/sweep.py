"""Exoskeleton sweeps: a grid over ``exo_joint`` × ``exo_gain`` × ``exo_delay`` (× model
parameters), one OCP solve per point (optionally an RL training and comparison), executed on
any ``concurrent.futures.Executor`` (a local process pool or a Dask cluster).

Each job is plain data (a :class:`~brachium.tasks.TaskSpec` and numbers): the worker rebuilds
the task and its CasADi functions itself. The main process writes every finished point
atomically (``points/<key>.json``, its trajectory beside it) as soon as it arrives, so a rerun
into the same directory skips what is stored, a failing point is recorded with its error
(solver failure, exception, lost worker) while the sweep goes on, and Ctrl-C leaves every
finished point on disk.

Layout of the output directory::

    sweep.json             the settings (a rerun must match them) and the grid
    points/<key>.json      one finished point: its values, status, error and metrics
    points/<key>/          its OCP trajectory (trajectory.npz + .json)
    results.csv, results.json, figures/*.png, report.md, report.html
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import io
import itertools
import math
import time
import traceback
from collections.abc import Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from brachium.compare import storage
from brachium.compare.executors import Runner, parse_executor, require_distributed
from brachium.compare.progress import bar as progress_bar
from brachium.errors import BrachiumError, ParameterError, check_choice
from brachium.tasks import FAMILIES, TaskSpec
from brachium.tasks.task import EXO_JOINTS

#: the tasks a sweep runs on
SWEEP_TASKS = ("circle", "reach")
#: gymnasium ids of the RL environments of each task (``--with-rl``)
ENV_IDS = {"circle": "brachium/ArmCircle-v0", "reach": "brachium/ElbowReach-v0"}
#: seed 1's grid
DEFAULT_GAINS = (0.0, 10.0, 50.0, 100.0, 200.0)
DEFAULT_DELAYS = (0.0, 0.01, 0.02, 0.05)
#: Ipopt's statuses when a signal stopped it (the point was interrupted, not solved)
INTERRUPTED_STATUSES = ("User_Requested_Stop", "NonIpopt_Exception_Thrown")
#: broken process pools a point may see before it is recorded as lost
MAX_ATTEMPTS = 3
SETTINGS_FILE = "sweep.json"


@dataclass(frozen=True)
class SweepPoint:
    """One grid point: exoskeleton joint, gain [N m/rad], delay [s] and model parameters."""

    exo_joint: str
    exo_gain: float
    exo_delay: float
    parameters: tuple[tuple[str, float], ...] = ()

    @property
    def key(self) -> str:
        """A file-safe name, unique on the grid (e.g. ``shoulder_g50_d0.01_gravity9.81``)."""
        parts = [self.exo_joint, f"g{self.exo_gain:g}", f"d{self.exo_delay:g}"]
        parts += [f"{name}{value:g}" for name, value in self.parameters]
        return "_".join(parts)

    def row(self) -> dict[str, Any]:
        """The point's values as table columns."""
        return {"key": self.key, "exo_joint": self.exo_joint, "exo_gain": self.exo_gain,
                "exo_delay_s": self.exo_delay, **dict(self.parameters)}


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


@dataclass(frozen=True)
class SweepSettings:
    """What a stored point depends on besides its grid values: a rerun must match."""

    task: str
    task_options: tuple[tuple[str, Any], ...]
    scheme: str
    nodes: int
    max_iter: int
    tol: float
    rl: RLSettings | None = None

    def to_json(self) -> dict[str, Any]:
        data = asdict(self)
        data["task_options"] = dict(self.task_options)
        return storage.jsonable(data)


@dataclass
class SweepResult:
    """The outcome of :func:`run_sweep`: the table (one row per grid point, in grid order),
    the output directory, and how many points were computed now, reused, or failed."""

    out: Path
    rows: list[dict[str, Any]]
    computed: int
    reused: int
    failed: int
    wall_s: float
    interrupted: bool = False
    settings: dict[str, Any] = field(default_factory=dict)


# ----------------------------------------------------------------------------- the worker


def solve_point(job: PointJob) -> dict[str, Any]:
    """Solve one point (in a worker process): rebuild the task from its spec, solve the OCP,
    score the trajectory; with ``job.rl``, train a policy on the same point and compare.

    Returns ``{"record": dict, "trajectory": Trajectory}``; the record's ``status`` is ``ok``
    or ``solver-failed`` (the metrics then describe the last iterate)."""
    from brachium import ocp
    from brachium.compare.metrics import trajectory_metrics
    from brachium.ocp.solution import SolverOptions

    start = time.perf_counter()
    task = job.spec.build()
    solution = ocp.solve(task, ocp.transcription(job.scheme, job.nodes),
                         options=SolverOptions(max_iter=job.max_iter, tol=job.tol))
    record: dict[str, Any] = {
        **job.point.row(),
        "status": "ok" if solution.success else "solver-failed",
        "error": "" if solution.success else f"Ipopt: {solution.status}",
        "solver_status": solution.status, "success": bool(solution.success),
        "iterations": solution.iterations, "solve_time_s": solution.solve_time_s,
        "solver_objective": solution.objective,
        "dynamic_consistency_error": solution.dynamic_consistency_error,
        **trajectory_metrics(task, solution.trajectory),
    }
    if job.rl is not None:  # an RL failure is recorded beside the optimum, not instead of it
        try:
            record.update(_rl_point(job, task, solution.trajectory), rl_status="ok",
                          rl_error="")
        except Exception as exc:
            record.update(rl_status="error", rl_error=f"{type(exc).__name__}: {exc}")
    record["wall_s"] = time.perf_counter() - start
    return {"record": record, "trajectory": solution.trajectory}


def _rl_point(job: PointJob, task: Any, optimum: Any) -> dict[str, Any]:
    """Train a policy on the point's environment, roll it out on the point's instance and
    score it against the optimum of the same problem (the instance's start state fixed, no
    periodicity: what a rollout solves), as ``rl_*``, ``ocp_start_*`` and ``ratio_*``
    columns."""
    import inspect

    from brachium import ocp
    from brachium.compare.metrics import ratio, trajectory_metrics
    from brachium.compare.run import from_start, require_rl

    rl = require_rl(("train", "load_policy", "rollout"))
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
    rl.train(ENV_IDS[job.family], algo=job.rl.algo, timesteps=job.rl.timesteps,
             out=job.rl_dir, **env_options)
    policy = rl.load_policy(job.rl_dir)
    (rollout,) = rl.rollout(policy, [fixed], deterministic=True)
    start_task = from_start(family, task, fixed)
    reference = ocp.solve(start_task, ocp.transcription(job.scheme, job.nodes),
                          guess=optimum).trajectory
    ocp_metrics = trajectory_metrics(start_task, reference)
    rl_metrics = trajectory_metrics(start_task, rollout)
    out: dict[str, Any] = {f"rl_{k}": v for k, v in rl_metrics.items()}
    out.update({f"ocp_start_{k}": v for k, v in ocp_metrics.items()})
    for key in ("objective", "effort", "metabolic_cost_w_per_kg", "rms_tracking_error_m",
                "final_angle_error_deg"):
        if key in rl_metrics:
            out[f"ratio_{key}"] = ratio(rl_metrics[key], ocp_metrics[key])
    return out


# ----------------------------------------------------------------------------- the grid


def parse_floats(text: str | Sequence[float], option: str) -> tuple[float, ...]:
    """``"0,10,50"`` (or a sequence) as floats; ParameterError naming ``option``."""
    if isinstance(text, str):
        items = [v for v in text.split(",") if v.strip()]
    else:
        items = list(text)
    try:
        values = tuple(float(v) for v in items)
    except (TypeError, ValueError):
        raise ParameterError(f"{option} must be comma-separated numbers, got {text!r}") from None
    if not values:
        raise ParameterError(f"{option} needs at least one value, got {text!r}")
    if any(not math.isfinite(v) for v in values):
        raise ParameterError(f"{option} values must be finite, got {text!r}")
    return values


def parse_param(text: str) -> tuple[str, tuple[float, ...]]:
    """``NAME=v1,v2`` as (NAME, values); ParameterError naming ``--param`` otherwise."""
    name, sep, values = str(text).partition("=")
    if not sep or not name.strip():
        raise ParameterError(f"--param must look like NAME=v1,v2, got {text!r}")
    return name.strip(), parse_floats(values, f"--param {name.strip()}")


def gains_by_joint(gains: Sequence[float] | Mapping[str, Sequence[float]] | str,
                   joints: Sequence[str]) -> dict[str, tuple[float, ...]]:
    """The gains of each joint: one list for all, or a mapping joint → list (seed 1 used
    0/10/50/100/200 at the shoulder and 0/10/20/50/70 at the elbow)."""
    if isinstance(gains, Mapping):
        missing = [j for j in joints if j not in gains]
        if missing:
            raise ParameterError(f"--exo-gain gives no gains for joint(s) {missing}")
        out = {j: parse_floats(gains[j], f"--exo-gain {j}") for j in joints}
    else:
        values = parse_floats(gains, "--exo-gain")
        out = {j: values for j in joints}
    for j, values in out.items():
        if any(v < 0 for v in values):
            raise ParameterError(f"--exo-gain must be >= 0 N m/rad, got {list(values)} ({j})")
    return out


def grid(joints: Sequence[str], gains: Mapping[str, Sequence[float]],
         delays: Sequence[float], params: Mapping[str, Sequence[float]] | None = None
         ) -> list[SweepPoint]:
    """Every combination, joints outermost, then gains, delays and parameters."""
    names = sorted(params or {})
    combos = list(itertools.product(*[tuple(params[n]) for n in names])) if names else [()]
    return [SweepPoint(j, float(g), float(d), tuple(zip(names, combo, strict=True)))
            for j in joints for g in gains[j] for d in delays for combo in combos]


def _validate(task: str, joints: Sequence[str], delays: Sequence[float],
              params: Mapping[str, Sequence[float]], scheme: str, nodes: int,
              task_options: Mapping[str, Any]) -> Any:
    """The base task; ParameterError naming the option for anything the grid cannot run."""
    from brachium import ocp
    from brachium.ocp.problem import delay_steps
    from brachium.tasks import with_exoskeleton

    check_choice("--task", task, SWEEP_TASKS)
    if not joints:
        raise ParameterError("--exo-joint needs at least one joint (shoulder, elbow)")
    for joint in joints:
        check_choice("--exo-joint", joint, EXO_JOINTS)
    if any(d < 0 for d in delays):
        raise ParameterError(f"--exo-delay must be >= 0 s, got {list(delays)}")
    if int(nodes) != nodes or nodes < 2:
        raise ParameterError(f"--nodes must be an integer >= 2, got {nodes}")
    try:
        base = FAMILIES[task].build(**dict(task_options))
    except TypeError as exc:
        raise ParameterError(f"a task option of {task!r} is not accepted: {exc}") from None
    model = base.model
    for joint in joints:
        if f"exo_gain_{joint}" not in model.parameters:
            raise ParameterError(f"--exo-joint {joint}: the {task} task's model "
                                 f"{model.name!r} has no exoskeleton on the {joint} "
                                 f"(its joints: {', '.join(model.joints)})")
    for name in params:
        if name not in model.parameters or name.startswith("exo_"):
            allowed = [p for p in model.parameters if not p.startswith("exo_")]
            raise ParameterError(f"--param {name}: not a parameter of model {model.name!r}; "
                                 f"accepted: {', '.join(allowed)} (exoskeleton values have "
                                 "their own options)")
    transcription = ocp.transcription(scheme, int(nodes))
    for delay in delays:
        if delay > 0:
            try:
                delay_steps(with_exoskeleton(base, joints[0], 1.0, delay), transcription)
            except ParameterError as exc:
                raise ParameterError(f"--exo-delay {delay:g}: {exc}") from None
    return base


def _validate_rl_delays(task: str, delays: Sequence[float]) -> None:
    """ParameterError naming ``--exo-delay`` unless every delay is a multiple of the RL
    environment's control interval (the environments delay by whole steps)."""
    from brachium.rl import ENVIRONMENTS
    from brachium.rl.config import make_config

    family, defaults = ENVIRONMENTS[ENV_IDS[task]]
    step = make_config(family, **defaults).control_dt
    for delay in delays:
        if abs(delay / step - round(delay / step)) > 1e-6:
            raise ParameterError(f"--exo-delay {delay:g}: with --with-rl every delay must be a "
                                 f"multiple of the environment's control interval {step:g} s")


# ----------------------------------------------------------------------------- running


def _store(out: Path, key: str, result: dict[str, Any]) -> dict[str, Any]:
    """Write one finished point: its trajectory, then its record (the marker), atomically."""
    record = result["record"]
    traj = result.get("trajectory")
    if traj is not None:
        storage.save_trajectory(traj, out / "points" / key / "trajectory")
    storage.write_json(out / "points" / f"{key}.json", record)
    return record


def _failure(point: SweepPoint, error: BaseException | str) -> dict[str, Any]:
    if isinstance(error, BaseException):
        text = f"{type(error).__name__}: {error}"
        detail = "".join(traceback.format_exception_only(type(error), error)).strip()
    else:
        text = detail = error
    return {"record": {**point.row(), "status": "error", "error": text, "detail": detail,
                       "success": False}}


def load_points(out: Path) -> dict[str, dict[str, Any]]:
    """The points stored in ``out/points`` by key."""
    folder = Path(out) / "points"
    stored = {}
    for path in sorted(folder.glob("*.json")) if folder.is_dir() else []:
        try:
            stored[path.stem] = storage.read_json(path)
        except (OSError, ValueError):  # unreadable: recompute it
            continue
    return stored


def _check_settings(out: Path, settings: SweepSettings) -> None:
    path = out / SETTINGS_FILE
    if not path.exists():
        return
    previous = storage.read_json(path).get("settings", {})
    current = settings.to_json()
    different = [k for k in current if previous.get(k) != current[k]]
    if different:
        raise ParameterError(
            f"--out {out} holds a sweep with other settings ({', '.join(different)}: "
            f"{[previous.get(k) for k in different]} there, {[current[k] for k in different]}"
            " now); use another --out or the same settings")


def run_sweep(
    *,
    task: str = "circle",
    out: str | Path,
    exo_joints: Sequence[str] | str = ("shoulder", "elbow"),
    exo_gains: Sequence[float] | Mapping[str, Sequence[float]] | str = DEFAULT_GAINS,
    exo_delays: Sequence[float] | str = DEFAULT_DELAYS,
    params: Mapping[str, Sequence[float]] | Sequence[str] | None = None,
    executor: str = "local",
    scheme: str = "hermite-simpson",
    nodes: int = 100,
    max_iter: int = 1000,
    tol: float = 1e-8,
    task_options: Mapping[str, Any] | None = None,
    with_rl: bool = False,
    algo: str = "ppo",
    timesteps: int = 100_000,
    seed: int = 0,
    retry_failed: bool = False,
    progress: bool = True,
    report: bool = True,
) -> SweepResult:
    """Run (or resume) an exoskeleton sweep into ``out``.

    Args:
        task: ``circle`` (Table II arm, or ``task_options={"preset": "lan2008"}``) or
            ``reach`` (the elbow: ``exo_joints`` must be ``elbow``).
        out: the output directory; points stored there are reused.
        exo_joints: joints with an exoskeleton (``"shoulder,elbow"`` or a sequence).
        exo_gains: gains K [N m/rad] of ``τ = K (θ_ref − θ(t − δ))``: one list for every
            joint or a mapping joint → list.
        exo_delays: delays δ [s]; each a multiple of the state-grid spacing (Hermite–Simpson
            with 100 intervals on the 1 s circle: 5 ms).
        params: model parameters to sweep as well: ``{"gravity": [9.81, 0]}`` or
            ``["gravity=9.81,0"]``.
        executor: ``local``, ``local:N`` or ``dask://HOST:PORT``.
        scheme, nodes: the transcription and its number of intervals.
        max_iter, tol: Ipopt's iteration limit and tolerance.
        task_options: other options of the task's builder (e.g. ``preset``, ``radius``).
        with_rl: also train a policy per point (``algo``, ``timesteps``, ``seed``) and compare
            it with the optimum (needs ``brachium.rl``; on Dask, a filesystem shared with the
            workers for the run directories).
        retry_failed: recompute stored points whose status is not ``ok``.
        progress: show a progress bar over points (tqdm, on stderr).
        report: write results, figures and report once the grid is done.

    Raises:
        ParameterError: a bad option (named), before any work.
        KeyboardInterrupt: after writing the table of the points finished so far.
    """
    started = time.perf_counter()
    out = Path(out)
    joints = tuple(j.strip() for j in exo_joints.split(",")) if isinstance(exo_joints, str) \
        else tuple(exo_joints)
    delays = parse_floats(exo_delays, "--exo-delay")
    if isinstance(params, Mapping):
        param_grid = {k: parse_floats(v, f"--param {k}") for k, v in params.items()}
    else:
        param_grid = dict(parse_param(p) for p in (params or ()))
    options = dict(task_options or {})
    for name in ("exo_joint", "exo_gain", "exo_delay", "parameters"):
        if name in options:
            raise ParameterError(f"task option {name!r} is set by the sweep's own options")
    if isinstance(max_iter, bool) or int(max_iter) != max_iter or max_iter < 1:
        raise ParameterError(f"--max-iter must be a positive integer, got {max_iter}")
    if not 0 < tol < 1:
        raise ParameterError(f"tol must lie in (0, 1), got {tol}")
    runner_spec = parse_executor(executor)
    if runner_spec.kind == "dask":
        require_distributed()  # a missing extra fails before anything is written
    if with_rl:
        if int(timesteps) != timesteps or timesteps < 1:
            raise ParameterError(f"--timesteps must be a positive integer, got {timesteps}")
        from brachium.compare.run import require_rl

        require_rl(("train", "load_policy", "rollout"))
        _validate_rl_delays(task, delays)
    base = _validate(task, joints, delays, param_grid, scheme, nodes, options)
    gains = gains_by_joint(exo_gains, joints)
    points = grid(joints, gains, delays, param_grid)
    rl = RLSettings(algo, int(timesteps), int(seed)) if with_rl else None
    settings = SweepSettings(task, tuple(sorted(options.items())), scheme, int(nodes),
                             int(max_iter), float(tol), rl)
    _check_settings(out, settings)
    out.mkdir(parents=True, exist_ok=True)
    storage.write_json(out / SETTINGS_FILE, {
        "settings": settings.to_json(), "executor": str(runner_spec),
        "grid": {"exo_joint": list(joints), "exo_gain": {j: list(v) for j, v in gains.items()},
                 "exo_delay_s": list(delays), "parameters": {k: list(v) for k, v in
                                                             param_grid.items()}}})

    stored = load_points(out)
    todo = [p for p in points if p.key not in stored
            or (retry_failed and stored[p.key].get("status") != "ok")]
    jobs = {}
    for point in todo:
        spec = base.spec.replace(exo_joint=point.exo_joint, exo_gain=point.exo_gain,
                                 exo_delay=point.exo_delay,
                                 parameters=dict(point.parameters) or None)
        jobs[point.key] = PointJob(point, spec, scheme, int(nodes), int(max_iter), float(tol),
                                   task, rl, str(out / "points" / point.key / "rl")
                                   if rl else None)
    computed = failed = 0
    interrupted: KeyboardInterrupt | None = None
    if jobs:
        computed, failed, interrupted = _execute(out, jobs, runner_spec, len(points),
                                                 progress)
    stored = load_points(out)
    rows = [stored[p.key] for p in points if p.key in stored]
    result = SweepResult(out, rows, computed, len(points) - len(todo), failed,
                         time.perf_counter() - started, interrupted is not None,
                         settings.to_json())
    write_results(out, rows)
    if interrupted is not None:  # the original exception: a signal handler's record stays
        interrupted.add_note(f"sweep interrupted: {len(rows)} of {len(points)} points stored "
                             f"in {out}")
        raise interrupted
    if report:
        from brachium.compare.sweep_report import write_sweep_report

        write_sweep_report(out, rows, settings.to_json())
    return result


def _execute(out: Path, jobs: dict[str, PointJob], spec: Any, total: int, progress: bool
             ) -> tuple[int, int, KeyboardInterrupt | None]:
    """Run ``jobs``, storing each as it finishes; (computed, failed, the interrupt or
    None). A point whose solver was stopped by a signal counts as an interrupt, not a
    result."""
    attempts = dict.fromkeys(jobs, 0)
    pending = dict(jobs)
    computed = failed = 0
    bar = progress_bar(total=total, initial=total - len(jobs), desc="sweep", unit="point",
                       enabled=progress)
    runner = Runner(spec)
    try:
        while pending:
            futures = {runner.executor.submit(solve_point, job): key
                       for key, job in pending.items()}
            broken = False
            for future in cf.as_completed(futures):
                key = futures[future]
                point = jobs[key].point
                try:
                    result = future.result()
                except BrokenProcessPool as exc:
                    broken = True
                    attempts[key] += 1
                    if attempts[key] < MAX_ATTEMPTS:
                        continue
                    if computed == 0:
                        raise BrachiumError(
                            f"the process pool broke {MAX_ATTEMPTS} times before any point "
                            f"finished ({exc}); a script that runs a sweep on a process pool "
                            "must start it under `if __name__ == '__main__':`") from exc
                    result = _failure(point, f"worker lost ({MAX_ATTEMPTS} broken process "
                                             f"pools): {exc}")
                except cf.CancelledError as exc:
                    result = _failure(point, f"cancelled: {exc}")
                except Exception as exc:  # the point's error is data; the sweep goes on
                    result = _failure(point, exc)
                if result["record"].get("solver_status") in INTERRUPTED_STATUSES:
                    raise KeyboardInterrupt(f"point {key}: {result['record']['solver_status']}")
                record = _store(out, key, result)
                pending.pop(key)
                computed += 1
                failed += record.get("status") != "ok"
                bar.update()
                bar.set_postfix(failed=failed)
            if broken and pending:
                runner.restart()
    except KeyboardInterrupt as exc:
        runner.close(cancel=True)
        bar.close()
        return computed, failed, exc
    except BaseException:
        runner.close(cancel=True)
        bar.close()
        raise
    runner.close()
    bar.close()
    return computed, failed, None


# ----------------------------------------------------------------------------- the table


def columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The union of the rows' keys, the point's values first."""
    first = ["key", "exo_joint", "exo_gain", "exo_delay_s"]
    seen: list[str] = []
    for row in rows:
        seen.extend(k for k in row if k not in seen and k not in first)
    return first + seen


def write_results(out: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    """``results.csv`` and ``results.json`` (atomically)."""
    cols = columns(rows)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=cols, extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in cols})
    storage.write_text(out / "results.csv", buffer.getvalue())
    storage.write_json(out / "results.json", {"columns": cols, "rows": list(rows)})


# ----------------------------------------------------------------------------- CLI glue


def add_sweep_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``brachium sweep`` (see :func:`run_sweep`)."""
    parser.add_argument("--task", default="circle", help="circle (default) or reach")
    parser.add_argument("--exo-joint", default="shoulder,elbow",
                        help="comma-separated joints (default shoulder,elbow)")
    parser.add_argument("--exo-gain", action="append",
                        help="gains [N m/rad], comma-separated, for every joint "
                        "(default 0,10,50,100,200), or JOINT=v1,v2 (repeat per joint)")
    parser.add_argument("--exo-delay", default="0,0.01,0.02,0.05",
                        help="delays [s], comma-separated multiples of the grid spacing "
                        "(default 0,0.01,0.02,0.05)")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=v1,v2",
                        help="also sweep a model parameter (repeatable)")
    parser.add_argument("--preset", help="circle: arm preset table2 (default) or lan2008")
    parser.add_argument("--scheme", default="hermite-simpson", help="transcription")
    parser.add_argument("--nodes", type=int, default=100, help="mesh intervals (default 100)")
    parser.add_argument("--max-iter", type=int, default=1000, help="Ipopt iteration limit")
    parser.add_argument("--with-rl", action="store_true",
                        help="also train and compare a policy at every point")
    parser.add_argument("--algo", default="ppo", help="RL algorithm with --with-rl")
    parser.add_argument("--timesteps", type=int, default=100_000,
                        help="RL training steps per point with --with-rl")
    parser.add_argument("--seed", type=int, default=0, help="RL seed with --with-rl")
    parser.add_argument("--executor", default="local",
                        help="local (default: one process per core), local:N or "
                        "dask://HOST:PORT")
    parser.add_argument("--retry-failed", action="store_true",
                        help="recompute stored points that failed")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--out", required=True, help="output directory (resumable)")


def sweep_gains_option(values: Sequence[str] | None) -> Any:
    """``--exo-gain`` values (repeatable) as run_sweep's ``exo_gains``."""
    if not values:
        return DEFAULT_GAINS
    if all("=" not in v for v in values):
        if len(values) > 1:
            raise ParameterError("--exo-gain without JOINT= may be given once")
        return values[0]
    out: dict[str, str] = {}
    for text in values:
        joint, sep, gains = text.partition("=")
        if not sep:
            raise ParameterError(f"--exo-gain: mix of JOINT=v1,v2 and plain lists ({text!r})")
        out[joint.strip()] = gains
    return out


def run_sweep_from_args(args: argparse.Namespace) -> SweepResult:
    """:func:`run_sweep` with the options of :func:`add_sweep_arguments`."""
    return run_sweep(
        task=args.task, out=args.out, exo_joints=args.exo_joint,
        exo_gains=sweep_gains_option(args.exo_gain), exo_delays=args.exo_delay,
        params=args.param, executor=args.executor, scheme=args.scheme, nodes=args.nodes,
        max_iter=args.max_iter, task_options={"preset": args.preset} if args.preset else None,
        with_rl=args.with_rl, algo=args.algo, timesteps=args.timesteps, seed=args.seed,
        retry_failed=args.retry_failed, progress=not args.no_progress)


__all__ = ["DEFAULT_DELAYS", "DEFAULT_GAINS", "ENV_IDS", "SWEEP_TASKS",
           "PointJob", "RLSettings", "SweepPoint", "SweepResult", "SweepSettings",
           "add_sweep_arguments", "gains_by_joint", "grid", "load_points", "parse_floats",
           "parse_param", "run_sweep", "run_sweep_from_args", "solve_point",
           "sweep_gains_option", "write_results"]
