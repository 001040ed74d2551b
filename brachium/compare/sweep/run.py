""":func:`run_sweep`: check every option, lay out the grid, run the points not yet stored
and write the table and the report, all through one resumable run directory
(:func:`brachium.runs.run_directory`, ``mode="update"``)."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from brachium.atomic import jsonable
from brachium.compare.executors import parse_executor, require_distributed
from brachium.compare.sweep.design import (
    DEFAULT_DELAYS,
    DEFAULT_GAINS,
    base_task,
    check_rl_delays,
    gains_by_joint,
    grid,
    names,
    numbers,
)
from brachium.compare.sweep.execution import POINTS, execute, load_points
from brachium.compare.sweep.results import SweepResult, write_results
from brachium.compare.sweep.worker import PointJob, RLSettings
from brachium.errors import (
    BrachiumError,
    OutputDirectoryError,
    ParameterError,
    RunFileError,
    check_int,
    require_extra,
)
from brachium.runs import check_output_directory, run_directory

#: the settings and grid of a sweep, in its directory
SETTINGS_FILE = "sweep.json"
#: the command name in the directory's ``summary.json``
COMMAND = "sweep"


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
        """The settings as JSON values (``task_options`` as a mapping)."""
        data = asdict(self)
        data["task_options"] = dict(self.task_options)
        return jsonable(data)


def check_settings(out: Path, settings: SweepSettings) -> None:
    """OutputDirectoryError naming ``--out`` when ``out`` holds a sweep of other settings;
    RunFileError naming its sweep.json when that cannot be read."""
    check_stored_settings(out / SETTINGS_FILE, out, settings.to_json(), "a sweep")


def check_stored_settings(path: Path, out: Path, current: dict[str, Any], what: str) -> None:
    """OutputDirectoryError naming ``--out`` when the settings stored in ``path`` (its
    ``settings`` object) differ from ``current`` (JSON values), each differing key with both
    values; RunFileError naming ``path`` when it cannot be read; nothing when there is none.
    ``what`` names the run (``a sweep``)."""
    if not path.exists():
        return
    try:
        previous = json.loads(path.read_text())["settings"]
        if not isinstance(previous, dict):
            raise TypeError("settings is not an object")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise RunFileError(f"{path}: damaged ({' '.join(str(exc).split())}); the stored "
                           "points cannot be matched to settings: use another --out") from None
    different = [k for k in current if previous.get(k) != current[k]]
    if different:
        raise OutputDirectoryError(
            f"--out {out} holds {what} with other settings ({', '.join(different)}: "
            f"{[previous.get(k) for k in different]} there, {[current[k] for k in different]}"
            " now); use another --out or the same settings")


def run_sweep(
    *,
    task: str = "circle",
    out: str | Path,
    exo_joints: Sequence[str] = ("shoulder", "elbow"),
    exo_gains: Sequence[float] | Mapping[str, Sequence[float]] = DEFAULT_GAINS,
    exo_delays: Sequence[float] = DEFAULT_DELAYS,
    params: Mapping[str, Sequence[float]] | None = None,
    executor: str = "local",
    scheme: str = "hermite-simpson",
    nodes: int = 100,
    max_iter: int = 1000,
    tol: float = 1e-8,
    compiled: bool = False,
    task_options: Mapping[str, Any] | None = None,
    with_rl: bool = False,
    algo: str = "ppo",
    timesteps: int = 100_000,
    seed: int = 0,
    retry_failed: bool = False,
    progress: bool = True,
    report: bool = True,
    argv: Sequence[str] = (),
) -> SweepResult:
    """Run (or resume) an exoskeleton sweep into ``out``.

    Args:
        task: ``circle`` (Table II arm, or ``task_options={"preset": "lan2008"}``) or
            ``reach`` (the elbow: ``exo_joints`` must be ``("elbow",)``).
        out: the output directory; points stored there are reused.
        exo_joints: joints with an exoskeleton (``("shoulder", "elbow")``).
        exo_gains: gains K [N m/rad] of ``τ = K (θ_ref − θ(t − δ))``: one sequence for every
            joint or a mapping joint → sequence.
        exo_delays: delays δ [s]; each a multiple of the state-grid spacing (Hermite–Simpson
            with 100 intervals on the 1 s circle: 5 ms).
        params: model parameters to sweep as well: ``{"gravity": (9.81, 0.0)}``.
        executor: ``local``, ``local:N`` or ``dask://HOST:PORT``.
        scheme, nodes: the transcription and its number of intervals (>= 2).
        max_iter, tol: Ipopt's iteration limit (>= 1) and tolerance (in (0, 1)).
        compiled: solve with compiled NLP functions (``SolverOptions.compiled``; each worker
            loads them from the disk cache, the first builds them); the same optima, so not a
            setting that stored points must match.
        task_options: other options of the task's builder (e.g. ``preset``, ``radius``).
        with_rl: also train a policy per point (``algo``, ``timesteps`` >= 1, ``seed``) and
            compare it with the optimum (needs the ``rl`` extra; on Dask, a filesystem shared
            with the workers for the run directories).
        retry_failed: recompute stored points whose status is not ``ok``.
        progress: show a progress bar over points (tqdm, on stderr).
        report: write results, figures and report once the grid is done.
        argv: the command line, recorded in ``summary.json``.

    Raises:
        ParameterError: a bad option (named), before any work.
        OutputDirectoryError: ``out`` is unusable, or holds something other than a sweep of the
            same settings; before any work.
        KeyboardInterrupt: after writing the table of the points finished so far.
    """
    started = time.perf_counter()
    target = check_output_directory(out, mode="update", command=COMMAND)
    joints = names("--exo-joint", exo_joints)
    delays = numbers("--exo-delay", exo_delays)
    param_grid = {k: numbers(f"--param {k}", v) for k, v in dict(params or {}).items()}
    options = dict(task_options or {})
    for name in ("exo_joint", "exo_gain", "exo_delay", "parameters"):
        if name in options:
            raise ParameterError(f"task option {name!r} is set by the sweep's own options")
    max_iter = check_int("--max-iter", max_iter, 1)
    if not (math.isfinite(tol) and 0 < tol < 1):
        raise ParameterError(f"tol must lie in (0, 1), got {tol}")
    runner_spec = parse_executor(executor)
    if runner_spec.kind == "dask":
        require_distributed()  # a missing extra fails before anything is written
    rl = None
    if with_rl:
        rl = RLSettings(algo, check_int("--timesteps", timesteps, 1),
                        check_int("--seed", seed, 0, 2**32 - 1))
        require_extra("stable_baselines3", "rl", feature="a sweep with --with-rl")
        require_extra("brachium.rl", "rl", feature="a sweep with --with-rl")
        training = require_extra("brachium.rl.training", "rl", feature="a sweep with --with-rl")
        from brachium.compare.sweep.design import environment

        try:  # the algorithm, its action space and hyperparameters, before any solve
            training.plan(environment(task), algo=algo, timesteps=rl.timesteps, seed=rl.seed)
        except BrachiumError as exc:
            raise ParameterError(f"--algo {algo}: {exc}") from None
        check_rl_delays(task, delays)
    base = base_task(task, joints, delays, param_grid, scheme, nodes, options)
    nodes = int(nodes)
    gains = gains_by_joint(exo_gains, joints)
    points = grid(joints, gains, delays, param_grid)
    settings = SweepSettings(task, tuple(sorted(options.items())), scheme, nodes, max_iter,
                             float(tol), rl)
    check_settings(target, settings)

    interrupted: KeyboardInterrupt | None = None
    state = {"settings": settings.to_json(), "executor": str(runner_spec),
             "grid": {"exo_joint": list(joints),
                      "exo_gain": {j: list(v) for j, v in gains.items()},
                      "exo_delay_s": list(delays),
                      "parameters": {k: list(v) for k, v in param_grid.items()}}}
    with run_directory(target, command=COMMAND, argv=argv, mode="update") as run:
        try:
            stored = load_points(target)
            if stored:  # the state file: once the options are accepted and a result exists
                run.write_json(SETTINGS_FILE, state)
            todo = [p for p in points if p.key not in stored
                    or (retry_failed and stored[p.key].get("status") != "ok")]
            jobs = {}
            for point in todo:
                spec = base.spec.replace(exo_joint=point.exo_joint, exo_gain=point.exo_gain,
                                         exo_delay=point.exo_delay,
                                         parameters=dict(point.parameters) or None)
                rl_dir = str(target / POINTS / point.key / "rl") if rl else None
                jobs[point.key] = PointJob(point, spec, scheme, nodes, max_iter, float(tol),
                                           task, rl, rl_dir, bool(compiled))
            computed = failed = 0
            if jobs:
                computed, failed, interrupted = execute(
                    run, jobs, runner_spec, len(points), progress,
                    before_first=lambda: run.write_json(SETTINGS_FILE, state))
            stored = load_points(target)
            rows = [stored[p.key] for p in points if p.key in stored]
            result = SweepResult(Path(out), rows, computed, len(points) - len(todo), failed,
                                 time.perf_counter() - started, False, settings.to_json())
            write_results(run, rows)
            run.summary(points=len(points), stored=len(rows), computed=computed,
                        reused=result.reused, failed=failed)
            if interrupted is not None:  # the original exception: a handler's record stays
                interrupted.add_note(f"sweep interrupted: {len(rows)} of {len(points)} points "
                                     f"stored in {out}")
                raise interrupted
            if report:
                from brachium.compare.sweep_report import write_sweep_report

                write_sweep_report(run, rows, settings.to_json())
            run.summary(complete=True)
        except KeyboardInterrupt as exc:  # the run directory records it; the caller sees it
            interrupted = exc
            raise
    if interrupted is not None:
        raise interrupted
    return result


__all__ = ["COMMAND", "SETTINGS_FILE", "SweepSettings", "check_settings", "run_sweep"]
