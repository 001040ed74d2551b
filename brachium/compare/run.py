"""``compare``: draw task instances, solve the OCP on each (warm-started from the nearest
solved neighbour, reusing solutions already stored), roll one or several policies (controllers,
several training seeds each) out on the same instances, score every side with the same
functions and write the report.

Layout of the output directory (a resumable :mod:`brachium.runs` directory)::

    summary.json              the run: command, run id, complete/interrupted
    compare.json              settings
    ocp/instance_<i>/         the optimum of instance i: trajectory.npz/.json, solution.json,
                              instance.json (options, scheme, task: what reuse checks)
    metrics.json, instances.csv, report.md, report.html, figures/*.png
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from brachium import interrupts
from brachium.atomic import jsonable
from brachium.compare.progress import bar as progress_bar
from brachium.compare.report import Comparison, Run, score, write_comparison
from brachium.errors import (
    BrachiumError,
    Interrupted,
    OutputDirectoryError,
    ParameterError,
    RunFileError,
    check_choice,
    check_int,
    require_extra,
)
from brachium.runs import RunDirectory, check_output_directory, run_directory
from brachium.tasks import FAMILIES, Task, from_start, replace_instance
from brachium.trajectory import Trajectory

#: the task families ``compare`` accepts
COMPARE_TASKS = ("reach", "circle", "point-to-point")
#: the command name in the directory's ``summary.json``
COMMAND = "compare"
#: the settings of a comparison, in its directory
SETTINGS_FILE = "compare.json"


def _vector(options: Mapping[str, Any]) -> np.ndarray:
    """The instance options flattened to numbers (for nearest neighbours)."""
    values: list[float] = []
    for key in sorted(options):
        value = options[key]
        values.extend(float(v) for v in np.atleast_1d(np.asarray(value, dtype=float)))
    return np.array(values)


def _same(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    if set(a) != set(b):
        return False
    return bool(np.allclose(_vector(a), _vector(b), rtol=0, atol=1e-12))


def _stored_solutions(*folders: Path | None) -> list[tuple[Path, dict[str, Any]]]:
    """(directory, instance.json) of every stored solution under ``folders``."""
    found = []
    for folder in folders:
        if folder is None or not Path(folder).is_dir():
            continue
        folder = Path(folder)
        for marker in sorted([folder / "instance.json", *folder.glob("*/instance.json"),
                              *folder.glob("ocp/*/instance.json")]):
            if marker.exists() and (marker.parent / "trajectory.json").exists():
                try:
                    found.append((marker.parent, json.loads(marker.read_text())))
                except (OSError, ValueError):
                    continue
    return found


def _key(task: Task) -> dict[str, Any]:
    """What a stored solution must match besides its instance options and scheme."""
    return jsonable({**dict(task.metadata), "initial_state": dict(task.initial_state),
                     "periodic": list(task.periodic)})


def stored_optima(tasks: Sequence[Task], options: Sequence[Mapping[str, Any]],
                  *folders: Path | None, scheme: str | None = None) -> list[Trajectory | None]:
    """The stored converged optimum of each instance (``options[i]`` of ``tasks[i]``) found
    under ``folders`` (a ``compare`` directory, its ``ocp/``, or one solution's folder), or
    None: the same instance options, the same task (:func:`_key`) and, unless ``scheme`` is
    None, the same transcription (its ``repr``)."""
    stored = _stored_solutions(*folders)
    found: list[Trajectory | None] = [None] * len(tasks)
    for i, (task, opts) in enumerate(zip(tasks, options, strict=True)):
        meta = _key(task)
        for folder, info in stored:
            if info.get("status") == "ok" and (scheme is None or info.get("scheme") == scheme) \
                    and info.get("task") == meta and _same(info.get("options", {}), opts):
                found[i] = Trajectory.load(folder / "trajectory")
                break
    return found


def solution_summary(solution: Any) -> dict[str, Any]:
    """The figures of an :class:`~brachium.ocp.Solution` without its arrays."""
    fields = ("success", "status", "iterations", "solve_time_s", "build_time_s", "objective",
              "cost_terms", "max_constraint_violation", "dynamic_consistency_error", "metrics",
              "scheme", "intervals", "compiled")
    return {**{name: getattr(solution, name) for name in fields},
            "final_time_s": float(solution.trajectory.t[-1])}


def solve_instances(tasks: Sequence[Task], options: Sequence[Mapping[str, Any]],
                    run: RunDirectory, *, scheme: str = "hermite-simpson", nodes: int = 100,
                    max_iter: int = 1000, ocp_dir: Path | None = None,
                    progress: bool = True, compiled: bool = False
                    ) -> tuple[list[Trajectory], list[str], int]:
    """The optimum of every instance: reused from the run's ``ocp/`` or ``ocp_dir`` when a
    stored converged solution has the same instance, task and scheme, otherwise solved
    (warm-started from the nearest instance solved so far, from the task's own guess if that
    fails) and stored in ``ocp/instance_<i>/``. A solve stopped by a signal raises
    KeyboardInterrupt, storing nothing. Returns the trajectories, their statuses and the
    number solved now. ``compiled``: the NLPs as compiled C (``SolverOptions.compiled``)."""
    from brachium import ocp
    from brachium.ocp.solution import SolverOptions

    transcription = ocp.transcription(scheme, nodes)
    trajectories = stored_optima(tasks, options, run.path / "ocp", ocp_dir,
                                 scheme=repr(transcription))
    statuses = ["ok" if t is not None else "" for t in trajectories]
    solved = 0
    todo = [i for i, t in enumerate(trajectories) if t is None]
    settings = SolverOptions(max_iter=max_iter, compiled=compiled)
    for i in progress_bar(todo, desc="ocp", unit="instance", enabled=progress):
        done = [j for j, t in enumerate(trajectories) if t is not None]
        guess: Trajectory | str = "task"
        if done:
            here = _vector(options[i])
            nearest = min(done, key=lambda j: float(np.linalg.norm(_vector(options[j]) - here)))
            guess = trajectories[nearest]
        solution = ocp.solve(tasks[i], transcription, guess=guess, options=settings)
        if not solution.success and not isinstance(guess, str) and not solution.interrupted:
            solution = ocp.solve(tasks[i], transcription, options=settings)
        if solution.interrupted:
            raise KeyboardInterrupt(f"instance {i}: Ipopt {solution.status}")
        folder = f"ocp/instance_{i:03d}"
        status = "ok" if solution.success else f"solver-failed: {solution.status}"
        run.save_trajectory(solution.trajectory, f"{folder}/trajectory")
        run.write_json(f"{folder}/solution.json", solution_summary(solution))
        run.write_json(f"{folder}/instance.json", {  # the marker: written last
            "options": dict(options[i]), "scheme": repr(transcription),
            "task": _key(tasks[i]), "status": status})
        trajectories[i] = solution.trajectory
        statuses[i] = status
        solved += 1
        signum = interrupts.received()  # a signal that arrived while the files were written
        if signum is not None:
            raise Interrupted(signum)
    return [t for t in trajectories if t is not None], statuses, solved


#: what ``compare(policies=...)`` takes: run directories, or controller labels mapped to one
#: run directory or several (its seeds)
Policies = Sequence[str | Path] | Mapping[str, str | Path | Sequence[str | Path]]


def policy_runs(policy_run_dir: str | Path | None, policies: Policies | None
                ) -> list[tuple[str | None, Path]]:
    """(controller label or None for the policy's own algorithm, run directory) of every
    policy given to :func:`compare`, in order."""
    if policy_run_dir is not None and policies:
        raise ParameterError("--policy: give policy_run_dir or policies, not both")
    if policy_run_dir is not None:
        return [(None, Path(policy_run_dir))]
    if not policies:
        return []
    if isinstance(policies, str | Path):
        return [(None, Path(policies))]
    if isinstance(policies, Mapping):
        out: list[tuple[str | None, Path]] = []
        for label, dirs in policies.items():
            dirs = [dirs] if isinstance(dirs, str | Path) else list(dirs)
            out += [(str(label), Path(d)) for d in dirs]
        return out
    return [(None, Path(d)) for d in policies]


def check_settings(out: Path, settings: Mapping[str, Any]) -> None:
    """OutputDirectoryError naming ``--out`` when ``out`` holds a comparison of other settings
    (another policy, seed, instances, ...: its report would be mixed with this one's);
    RunFileError naming its compare.json when that cannot be read."""
    path = out / SETTINGS_FILE
    if not path.exists():
        return
    try:
        previous = json.loads(path.read_text())
        if not isinstance(previous, dict):
            raise TypeError("not a JSON object")
    except (OSError, ValueError, TypeError) as exc:
        raise RunFileError(f"{path}: damaged ({' '.join(str(exc).split())}); use another "
                           "--out") from None
    different = [k for k, v in jsonable(settings).items()
                 if k != "ocp_dir" and previous.get(k) != v]
    if different:
        raise OutputDirectoryError(
            f"--out {out} holds a comparison with other settings ({', '.join(different)}); "
            f"use another --out (--ocp {out} reuses its OCP solutions)")


def compare(task_family: str, policy_run_dir: str | Path | None = None,
            ocp_dir: str | Path | None = None, *, policies: Policies | None = None,
            instances: int = 10, seed: int = 0,
            out: str | Path, scheme: str = "hermite-simpson", nodes: int = 100,
            max_iter: int = 1000, task_options: Mapping[str, Any] | None = None,
            fixed: Mapping[str, float] | None = None, figure_instances: int = 1,
            progress: bool = True, argv: Sequence[str] = (), compiled: bool = False
            ) -> Comparison:
    """Compare one or several policies with the optimum on ``instances`` instances of
    ``task_family``.

    Each instance's OCP starts from the instance's start state (``Family.start``: the state an
    environment's reset gives) with no periodicity (:func:`brachium.tasks.from_start`), so
    that both sides solve the same problem.

    Args:
        task_family: ``reach``, ``circle`` or ``point-to-point``.
        policy_run_dir: a training run directory (``brachium.rl.load_policy``); without it
            and without ``policies`` the OCP is scored against itself (ratios 1, gap 0: a
            check of the scoring path).
        policies: several run directories (each labelled by its algorithm, upper-case, e.g.
            ``PPO``), or labels mapped to one run directory or several; runs with the same
            label are the seeds of one controller. All must be of ``task_family`` and of the
            same task (duration, cost); the instances are the first policy's task's.
        ocp_dir: a directory of stored OCP solutions (a previous compare's ``DIR`` or its
            ``ocp/``) to reuse where instance, task and scheme match.
        instances: N, the number of instances drawn (>= 1).
        seed: seed of the numpy Generator that draws them.
        out: the output directory, a resumable run directory (its stored solutions are
            reused).
        scheme, nodes, max_iter: the transcription, its intervals (>= 2) and Ipopt's limit
            (>= 1).
        task_options: options of the family's builder (without a policy; a policy brings
            its own task).
        fixed: instance options held fixed (e.g. ``{"target_deg": 110}``, in the option's
            unit); the policies' own fixed instance options are added (they must agree).
        figure_instances: how many instances get overlaid figures (>= 0).
        progress: progress bar over OCP solves.
        argv: the command line, recorded in ``summary.json``.
        compiled: solve the OCPs with compiled NLP functions (``SolverOptions.compiled``: the
            same optima, faster for many instances; without a compiler the virtual machine
            with a warning). Not part of the settings a resumed run must match.

    Raises:
        ParameterError: a bad option (named), before any work.
        OutputDirectoryError: ``out`` is unusable or holds a run of another command.
        KeyboardInterrupt: a signal; the solutions finished so far are stored.
    """
    from brachium import ocp

    check_choice("--task", task_family, COMPARE_TASKS)
    instances = check_int("--instances", instances, 1, 100_000)
    seed = check_int("--seed", seed, 0, 2**32 - 1)
    nodes = check_int("--nodes", nodes, 2)
    max_iter = check_int("--max-iter", max_iter, 1)
    figure_instances = check_int("--figure-instances", figure_instances, 0)
    try:
        ocp.transcription(scheme, nodes)
    except BrachiumError as exc:
        raise ParameterError(f"--scheme: {exc}") from None
    target = check_output_directory(out, mode="update", command=COMMAND)
    family = FAMILIES[task_family]
    fixed = dict(fixed or {})
    unknown = [k for k in fixed if k not in family.instance_options]
    if unknown:
        raise ParameterError(f"--fixed {unknown}: not instance options of {task_family!r} "
                             f"({', '.join(family.instance_options)})")
    given = policy_runs(policy_run_dir, policies)
    loaded: list[tuple[Run, Any]] = []
    policy_fixed: dict[str, Any] = {}
    for _, run_dir in given:
        if not run_dir.is_dir():
            raise ParameterError(f"--policy {run_dir}: no such directory")
    if given:
        require_extra("stable_baselines3", "rl", feature="comparing with a policy")
        rl = require_extra("brachium.rl", "rl", feature="comparing with a policy")
    for label, run_dir in given:
        policy = rl.load_policy(run_dir)
        if policy.family != task_family:
            raise ParameterError(f"--policy {run_dir} was trained on task "
                                 f"{policy.family!r}, not {task_family!r}")
        own = {k: v for k, v in dict(policy.env_options).items()
               if k in family.instance_options and v is not None}
        clash = [k for k in own if k in policy_fixed and not np.allclose(own[k],
                                                                          policy_fixed[k])]
        if clash:
            raise ParameterError(f"--policy {run_dir} holds {clash} fixed at other values "
                                 "than the policies before it")
        policy_fixed.update(own)
        seed_of = getattr(policy, "config", {}).get("seed")
        loaded.append((Run(label or str(getattr(policy, "algo", "RL") or "RL").upper(),
                           run_dir.name, None if seed_of is None else int(seed_of)), policy))
    fixed = {**policy_fixed, **fixed}
    if loaded:
        base = loaded[0][1].task
    else:
        try:
            base = family.build(**dict(task_options or {}))
        except TypeError as exc:
            raise ParameterError(f"a task option of {task_family!r} is not accepted: "
                                 f"{exc}") from None
    if ocp_dir is not None and not Path(ocp_dir).is_dir():
        raise ParameterError(f"--ocp {ocp_dir}: no such directory")
    rng = np.random.default_rng(seed)
    drawn = [family.sample(rng, base.model, fixed) for _ in range(instances)]
    tasks = [from_start(family, replace_instance(base, **opts), opts) for opts in drawn]
    for (run_info, policy), (_, run_dir) in zip(loaded[1:], given[1:], strict=True):
        own = from_start(family, replace_instance(policy.task, **drawn[0]), drawn[0])
        if _key(own) != _key(tasks[0]):
            raise ParameterError(f"--policy {run_dir} ({run_info.controller}) was trained on "
                                 f"another task than --policy {given[0][1]}: "
                                 f"{dict(policy.task.metadata)} against "
                                 f"{dict(base.metadata)}")
    settings = {"task": task_family, "seed": seed, "instances": instances,
                "scheme": scheme, "nodes": nodes, "fixed": fixed,
                "policies": [{"controller": r.controller, "run": r.name, "seed": r.seed,
                              "run_dir": str(d)} for (r, _), (_, d) in zip(loaded, given,
                                                                            strict=True)],
                "ocp_dir": None if ocp_dir is None else str(ocp_dir)}
    check_settings(target, settings)
    with run_directory(target, command=COMMAND, argv=argv, mode="update", reraise=True) as run:
        reference, statuses, solved = solve_instances(
            tasks, drawn, run, scheme=scheme, nodes=nodes, max_iter=max_iter,
            ocp_dir=None if ocp_dir is None else Path(ocp_dir), progress=progress,
            compiled=compiled)
        run.write_json(SETTINGS_FILE, settings)  # once the options and optima exist
        settings["ocp_solved"] = solved
        if loaded:
            candidates = [list(rl.rollout(policy, drawn, deterministic=True))
                          for _, policy in loaded]
            runs = [r for r, _ in loaded]
        else:
            candidates = [reference]
            runs = [Run("OCP (self-check)", "OCP (self-check)")]
        comparison = score(tasks, reference, candidates, drawn, ("OCP", runs[0].controller),
                           statuses, settings, runs=runs)
        write_comparison(run, comparison, tasks, reference, candidates, figure_instances)
        run.summary(instances=instances, ocp_solved=solved, complete=True)
    return comparison


__all__ = ["COMMAND", "COMPARE_TASKS", "SETTINGS_FILE", "Policies", "check_settings", "compare",
           "policy_runs", "solution_summary", "solve_instances", "stored_optima"]
