"""``brachium evaluate RUN_DIR --out DIR2``: deterministic rollouts of a trained policy.

Writes the rollouts as Trajectories (the format of OCP solutions), ``metrics.json``, figures and
``summary.json`` into a run directory replaced as a whole (:mod:`brachium.runs`): a rerun leaves
no file of the previous one; a foreign non-empty directory or a training run as ``--out`` is
refused. The training run is verified before use (its manifest; a missing ``vecnormalize.pkl``
of a normalised run is refused). Exit status: 0 done, 2 bad input (one line naming the option
or the file), 130/143 interrupted (what was written is kept beside ``--out``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from brachium.cli.args import integer
from brachium.errors import BrachiumError, require_extra


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``evaluate`` to the subcommands."""
    parser = sub.add_parser("evaluate", help="evaluate a trained policy",
                            description="Deterministic rollouts of a training run's policy on "
                            "seeded instances: trajectories, metrics.json and figures.")
    add_evaluate_arguments(parser)
    parser.set_defaults(func=run_evaluate)
    return parser


def add_evaluate_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``brachium evaluate``."""
    parser.add_argument("run_dir", metavar="DIR", nargs="+",
                        help="a training run directory; several, or a directory of seeds "
                             "(brachium train --seeds), for the statistics across runs")
    parser.add_argument("--episodes", type=integer(1, 100_000), default=100,
                        help="episodes (100)")
    parser.add_argument("--seed", type=integer(0, 2**32 - 1), default=0,
                        help="seed of the instances, 0 <= seed < 2**32 (0)")
    parser.add_argument("--ocp", default=None, metavar="DIR",
                        help="stored optima of the same instances (a brachium compare "
                             "directory): adds the effort ratio to the OCP")
    parser.add_argument("--out", required=True, metavar="DIR2", help="output directory")


def run_evaluate(args: argparse.Namespace) -> int:
    """Run ``brachium evaluate``: 0 done, 2 bad input."""
    try:
        require_extra("stable_baselines3", "rl", feature="brachium evaluate")
        require_extra("torch", "rl", feature="brachium evaluate")
        from brachium.rl.evaluation import evaluate, run_directories
        from brachium.runs import check_output_directory

        check_output_directory(args.out, command="evaluate")  # --out first, as every command
        runs = args.run_dir
        if len(runs) > 1 or args.ocp is not None or not (Path(runs[0]) / "config.json").exists():
            runs = run_directories(runs)
            if len(runs) > 1 or args.ocp is not None:
                return _evaluate_runs(args, runs)
        metrics = evaluate(runs[0], episodes=args.episodes, seed=args.seed, out=args.out,
                           argv=getattr(args, "argv", ()))
    except BrachiumError as error:
        print(f"brachium evaluate: error: {' '.join(str(error).split())}", file=sys.stderr)
        return 2
    stats = metrics["metrics"]
    parts = [f"held at the end {100 * metrics['success_rate']:.0f} %"]
    if metrics.get("reached_rate") is not None:
        parts.append(f"reached {100 * metrics['reached_rate']:.0f} %")
    for key in ("final_angle_error_deg", "final_hand_error_m", "rms_tracking_error_m",
                "effort", "return"):
        if key in stats:
            parts.append(f"{key} {stats[key]['mean']:.4g} ± {stats[key]['std']:.2g}")
    print(f"{metrics['episodes']} episodes: " + ", ".join(parts))
    print(Path(args.out) / "metrics.json")
    return 0


def reference_efforts(run_dir: Path, ocp_dir: str, episodes: int, seed: int
                      ) -> list[float | None]:
    """The OCP's effort (the one scoring path's ``effort``) on each of the instances that
    ``evaluate`` draws with ``seed`` for the run, from the optima stored under ``ocp_dir``
    (None where none is stored); ParameterError if ``ocp_dir`` holds none of them."""
    from brachium.compare.run import stored_optima
    from brachium.errors import ParameterError
    from brachium.rl.evaluation import draw_instances, load_policy
    from brachium.tasks import FAMILIES, from_start, replace_instance
    from brachium.tasks.metrics import trajectory_metrics

    if not Path(ocp_dir).is_dir():
        raise ParameterError(f"--ocp {ocp_dir}: no such directory")
    policy = load_policy(run_dir)
    instances = draw_instances(policy, episodes, seed)
    family = FAMILIES[policy.family]
    tasks = [from_start(family, replace_instance(policy.task, **o), o) for o in instances]
    optima = stored_optima(tasks, instances, Path(ocp_dir), Path(ocp_dir) / "ocp")
    if all(t is None for t in optima):
        raise ParameterError(f"--ocp {ocp_dir}: holds no optimum of these {episodes} "
                             f"instances (run brachium compare --seed {seed} --instances "
                             f"{episodes} with one of the runs into it)")
    return [None if t is None else float(trajectory_metrics(task, t)["effort"])
            for task, t in zip(tasks, optima, strict=True)]


def _evaluate_runs(args: argparse.Namespace, runs: list[Path]) -> int:
    """``brachium evaluate`` of several runs: print the statistics across them."""
    from brachium.rl.evaluation import evaluate_runs

    reference = None if args.ocp is None else \
        reference_efforts(runs[0], args.ocp, args.episodes, args.seed)
    result = evaluate_runs(runs, episodes=args.episodes, seed=args.seed, out=args.out,
                           argv=getattr(args, "argv", ()), reference_effort=reference)
    for row in result["runs"]:
        ratio = f", median effort ratio {row['effort_ratio']:.3g}" \
            if row.get("effort_ratio") is not None else ""
        print(f"{row['label']}: held at the end {100 * row['success_rate']:.0f} %, reached "
              f"{100 * (row['reached_rate'] or 0):.0f} %{ratio}")
    across = result["across_runs"] if len(runs) > 1 else {}  # one run: no spread to show
    for key, name in (("success_rate", "held at the end"), ("reached_rate", "reached"),
                      ("effort_ratio", "median effort ratio")):
        if key in across:
            d = across[key]
            print(f"{len(runs)} runs, {name}: IQM {d['iqm']:.3g} [95 % CI {d['iqm_ci_low']:.3g}, "
                  f"{d['iqm_ci_high']:.3g}], mean {d['mean']:.3g}")
    print(Path(args.out) / "metrics.json")
    return 0


__all__ = ["add_evaluate_arguments", "add_parser", "reference_efforts", "run_evaluate"]
