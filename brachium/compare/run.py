"""``compare``: draw task instances, solve the OCP on each (warm-started from the nearest
solved neighbour, reusing solutions already stored), roll a policy out on the same instances,
score both with the same functions and write the report.

Layout of the output directory::

    compare.json              settings
    ocp/instance_<i>/         the optimum of instance i: trajectory.npz/.json, solution.json,
                              instance.json (options, scheme, task: what reuse checks)
    metrics.json, instances.csv, report.md, report.html, figures/*.png
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from brachium.compare import storage
from brachium.compare.progress import bar as progress_bar
from brachium.compare.report import Comparison, score, write_comparison
from brachium.compare.sweep import INTERRUPTED_STATUSES
from brachium.errors import MissingExtraError, ParameterError, check_choice
from brachium.tasks import FAMILIES, Family, Task, replace_instance
from brachium.trajectory import Trajectory

#: the task families ``compare`` accepts
COMPARE_TASKS = ("reach", "circle", "point-to-point")


def require_rl(names: Sequence[str] = ("load_policy", "rollout")) -> Any:
    """The ``brachium.rl`` module with the functions ``names``: MissingExtraError naming
    ``brachium[rl]`` when its dependencies (gymnasium, stable-baselines3, torch) are missing,
    NotImplementedError when this installation's RL layer lacks one of the functions."""
    try:
        from brachium import rl

        for name in names:
            getattr(rl, name)
    except ImportError as exc:
        raise MissingExtraError("comparing with a policy needs the rl extra: pip install "
                                "'brachium[rl]'") from exc
    except AttributeError as exc:
        raise NotImplementedError(f"brachium.rl has no {exc.name or 'such'} function: the RL "
                                  "layer of this installation predates the comparison "
                                  "API") from exc
    return rl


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
                    found.append((marker.parent, storage.read_json(marker)))
                except (OSError, ValueError):
                    continue
    return found


def from_start(family: Family, task: Task, options: Mapping[str, Any]) -> Task:
    """``task`` with the instance's start state fixed (what an environment's reset gives)
    and no periodicity: the problem a rollout of the instance solves."""
    x0, _ = family.start(task, options)
    return dataclasses.replace(task, initial_state=dict(zip(task.model.states, x0.tolist(),
                                                            strict=True)), periodic=())


def _key(task: Task) -> dict[str, Any]:
    """What a stored solution must match besides its instance options and scheme."""
    return storage.jsonable({**dict(task.metadata), "initial_state": dict(task.initial_state),
                             "periodic": list(task.periodic)})


def solution_summary(solution: Any) -> dict[str, Any]:
    """The figures of an :class:`~brachium.ocp.Solution` without its arrays."""
    fields = ("success", "status", "iterations", "solve_time_s", "build_time_s", "objective",
              "cost_terms", "max_constraint_violation", "dynamic_consistency_error", "metrics",
              "scheme", "intervals")
    return {**{name: getattr(solution, name) for name in fields},
            "final_time_s": float(solution.trajectory.t[-1])}


def solve_instances(tasks: Sequence[Task], options: Sequence[Mapping[str, Any]], out: Path,
                    *, scheme: str = "hermite-simpson", nodes: int = 100,
                    max_iter: int = 1000, ocp_dir: Path | None = None,
                    progress: bool = True) -> tuple[list[Trajectory], list[str], int]:
    """The optimum of every instance: reused from ``out/ocp`` or ``ocp_dir`` when a stored
    converged solution has the same instance, task and scheme, otherwise solved (warm-started
    from the nearest instance solved so far, from the task's own guess if that fails) and
    stored. A solve stopped by a signal raises KeyboardInterrupt, storing nothing. Returns the
    trajectories, their statuses and the number solved now."""
    from brachium import ocp
    from brachium.ocp.solution import SolverOptions

    transcription = ocp.transcription(scheme, nodes)
    stored = _stored_solutions(out / "ocp", ocp_dir)
    trajectories: list[Trajectory | None] = [None] * len(tasks)
    statuses = [""] * len(tasks)
    for i, (task, opts) in enumerate(zip(tasks, options, strict=True)):
        meta = _key(task)
        for folder, info in stored:
            if info.get("status") == "ok" and info.get("scheme") == repr(transcription) and \
                    info.get("task") == meta and _same(info.get("options", {}), opts):
                trajectories[i] = Trajectory.load(folder / "trajectory")
                statuses[i] = info.get("status", "ok")
                break
    solved = 0
    todo = [i for i, t in enumerate(trajectories) if t is None]
    settings = SolverOptions(max_iter=max_iter)
    for i in progress_bar(todo, desc="ocp", unit="instance", enabled=progress):
        done = [j for j, t in enumerate(trajectories) if t is not None]
        guess: Trajectory | str = "task"
        if done:
            here = _vector(options[i])
            nearest = min(done, key=lambda j: float(np.linalg.norm(_vector(options[j]) - here)))
            guess = trajectories[nearest]
        solution = ocp.solve(tasks[i], transcription, guess=guess, options=settings)
        if not solution.success and not isinstance(guess, str) and \
                solution.status not in INTERRUPTED_STATUSES:
            solution = ocp.solve(tasks[i], transcription, options=settings)
        if solution.status in INTERRUPTED_STATUSES:
            raise KeyboardInterrupt(f"instance {i}: Ipopt {solution.status}")
        folder = out / "ocp" / f"instance_{i:03d}"
        storage.save_trajectory(solution.trajectory, folder / "trajectory")
        storage.write_json(folder / "solution.json", solution_summary(solution))
        status = "ok" if solution.success else f"solver-failed: {solution.status}"
        storage.write_json(folder / "instance.json", {
            "options": dict(options[i]), "scheme": repr(transcription),
            "task": _key(tasks[i]), "status": status})
        trajectories[i] = solution.trajectory
        statuses[i] = status
        solved += 1
    return [t for t in trajectories if t is not None], statuses, solved


def compare(task_family: str, policy_run_dir: str | Path | None = None,
            ocp_dir: str | Path | None = None, *, instances: int = 10, seed: int = 0,
            out: str | Path, scheme: str = "hermite-simpson", nodes: int = 100,
            max_iter: int = 1000, task_options: Mapping[str, Any] | None = None,
            fixed: Mapping[str, Any] | None = None, figure_instances: int = 1,
            progress: bool = True) -> Comparison:
    """Compare a policy with the optimum on ``instances`` instances of ``task_family``.

    Each instance's OCP starts from the instance's start state (``Family.start``: the state an
    environment's reset gives) with no periodicity, so that both sides solve the same problem.

    Args:
        task_family: ``reach``, ``circle`` or ``point-to-point``.
        policy_run_dir: a training run directory (``brachium.rl.load_policy``); None scores
            the OCP against itself (ratios 1, gap 0: a check of the scoring path).
        ocp_dir: a directory of stored OCP solutions (a previous compare's ``DIR`` or its
            ``ocp/``) to reuse where instance, task and scheme match.
        instances: N, the number of instances drawn (>= 1).
        seed: seed of the numpy Generator that draws them.
        out: the output directory (its stored solutions are reused).
        scheme, nodes, max_iter: the transcription, its intervals and Ipopt's limit.
        task_options: options of the family's builder (without a policy; a policy brings
            its own task).
        fixed: instance options held fixed (e.g. ``{"target_deg": 110}``); a policy's own
            fixed instance options are added.
        figure_instances: how many instances get overlaid figures.
        progress: progress bar over OCP solves.
    """
    check_choice("--task", task_family, COMPARE_TASKS)
    if int(instances) != instances or instances < 1:
        raise ParameterError(f"--instances must be a positive integer, got {instances}")
    if int(nodes) != nodes or nodes < 2:
        raise ParameterError(f"--nodes must be an integer >= 2, got {nodes}")
    out = Path(out)
    family = FAMILIES[task_family]
    fixed = dict(fixed or {})
    unknown = [k for k in fixed if k not in family.instance_options]
    if unknown:
        raise ParameterError(f"--fixed {unknown}: not instance options of {task_family!r} "
                             f"({', '.join(family.instance_options)})")
    policy = None
    if policy_run_dir is not None:
        if not Path(policy_run_dir).is_dir():
            raise ParameterError(f"--policy {policy_run_dir}: no such directory")
        rl = require_rl()
        policy = rl.load_policy(policy_run_dir)
        if policy.family != task_family:
            raise ParameterError(f"--policy {policy_run_dir} was trained on task "
                                 f"{policy.family!r}, not {task_family!r}")
        base = policy.task
        fixed = {**{k: v for k, v in dict(policy.env_options).items()
                    if k in family.instance_options and v is not None}, **fixed}
    else:
        try:
            base = family.build(**dict(task_options or {}))
        except TypeError as exc:
            raise ParameterError(f"a task option of {task_family!r} is not accepted: "
                                 f"{exc}") from None
    if ocp_dir is not None and not Path(ocp_dir).is_dir():
        raise ParameterError(f"--ocp {ocp_dir}: no such directory")
    rng = np.random.default_rng(seed)
    drawn = [family.sample(rng, base.model, fixed) for _ in range(int(instances))]
    tasks = [from_start(family, replace_instance(base, **opts), opts) for opts in drawn]
    settings = {"task": task_family, "seed": seed, "instances": int(instances),
                "scheme": scheme, "nodes": int(nodes), "fixed": fixed,
                "policy": None if policy_run_dir is None else str(policy_run_dir),
                "ocp_dir": None if ocp_dir is None else str(ocp_dir)}
    storage.write_json(out / "compare.json", settings)
    reference, statuses, solved = solve_instances(
        tasks, drawn, out, scheme=scheme, nodes=int(nodes), max_iter=max_iter,
        ocp_dir=None if ocp_dir is None else Path(ocp_dir), progress=progress)
    settings["ocp_solved"] = solved
    if policy is not None:
        candidate = list(rl.rollout(policy, drawn, deterministic=True))
        labels = ("OCP", f"{getattr(policy, 'algo', 'RL')}".upper())
    else:
        candidate = reference
        labels = ("OCP", "OCP (self-check)")
    comparison = score(tasks, reference, candidate, drawn, labels, statuses, settings)
    write_comparison(out, comparison, tasks, reference, candidate, figure_instances)
    return comparison


# ----------------------------------------------------------------------------- CLI glue


def add_compare_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``brachium compare`` (see :func:`compare`)."""
    parser.add_argument("--task", default="reach", help="reach (default), circle or "
                        "point-to-point")
    parser.add_argument("--policy", help="training run directory of the policy")
    parser.add_argument("--ocp", help="directory of stored OCP solutions to reuse")
    parser.add_argument("--instances", type=int, default=10, help="instances drawn (10)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the instances (0)")
    parser.add_argument("--fixed", action="append", default=[], metavar="NAME=VALUE",
                        help="hold an instance option fixed (repeatable), e.g. target_deg=110")
    parser.add_argument("--scheme", default="hermite-simpson", help="OCP transcription")
    parser.add_argument("--nodes", type=int, default=100, help="OCP mesh intervals (100)")
    parser.add_argument("--max-iter", type=int, default=1000, help="Ipopt iteration limit")
    parser.add_argument("--figure-instances", type=int, default=1,
                        help="instances with overlaid figures (1)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--out", required=True, help="output directory (resumable)")


def parse_fixed(values: Sequence[str]) -> dict[str, float]:
    """``NAME=VALUE`` pairs as a dict of floats; ParameterError naming ``--fixed``."""
    out = {}
    for text in values:
        name, sep, value = text.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not sep or not name.strip() or not math.isfinite(number):
            raise ParameterError(f"--fixed must look like NAME=NUMBER, got {text!r}")
        out[name.strip()] = number
    return out


def run_compare(*, task: str = "reach", policy: str | Path | None = None,
                ocp: str | Path | None = None, instances: int = 10, seed: int = 0,
                fixed: Sequence[str] | Mapping[str, float] = (), scheme: str = "hermite-simpson",
                nodes: int = 100, max_iter: int = 1000, figure_instances: int = 1,
                progress: bool = True, out: str | Path) -> Comparison:
    """:func:`compare` with the option names of ``brachium compare`` (validated; bad values
    raise ParameterError naming the option)."""
    if int(max_iter) != max_iter or max_iter < 1:
        raise ParameterError(f"--max-iter must be a positive integer, got {max_iter}")
    if int(figure_instances) != figure_instances or figure_instances < 0:
        raise ParameterError(f"--figure-instances must be >= 0, got {figure_instances}")
    fixed_options = dict(fixed) if isinstance(fixed, Mapping) else parse_fixed(fixed)
    return compare(task, policy, ocp, instances=instances, seed=seed, out=out, scheme=scheme,
                   nodes=nodes, max_iter=int(max_iter), fixed=fixed_options,
                   figure_instances=int(figure_instances), progress=progress)


def run_compare_from_args(args: argparse.Namespace) -> Comparison:
    """:func:`run_compare` with the options of :func:`add_compare_arguments`."""
    return run_compare(task=args.task, policy=args.policy, ocp=args.ocp,
                       instances=args.instances, seed=args.seed, fixed=args.fixed,
                       scheme=args.scheme, nodes=args.nodes, max_iter=args.max_iter,
                       figure_instances=args.figure_instances,
                       progress=not args.no_progress, out=args.out)


__all__ = ["COMPARE_TASKS", "add_compare_arguments", "compare", "parse_fixed", "require_rl",
           "run_compare", "run_compare_from_args", "solve_instances"]
