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
    parser.add_argument("run_dir", metavar="DIR", help="a training run directory")
    parser.add_argument("--episodes", type=integer(1, 100_000), default=100,
                        help="episodes (100)")
    parser.add_argument("--seed", type=integer(0, 2**32 - 1), default=0,
                        help="seed of the instances, 0 <= seed < 2**32 (0)")
    parser.add_argument("--out", required=True, metavar="DIR2", help="output directory")


def run_evaluate(args: argparse.Namespace) -> int:
    """Run ``brachium evaluate``: 0 done, 2 bad input."""
    try:
        require_extra("stable_baselines3", "rl", feature="brachium evaluate")
        require_extra("torch", "rl", feature="brachium evaluate")
        from brachium.rl.evaluation import evaluate

        metrics = evaluate(args.run_dir, episodes=args.episodes, seed=args.seed, out=args.out,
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


__all__ = ["add_evaluate_arguments", "add_parser", "run_evaluate"]
