"""``brachium evaluate RUN_DIR --out DIR2``: deterministic rollouts of a trained policy.

Writes the rollouts as Trajectories (the format of OCP solutions), ``metrics.json`` and figures.
Exit status: 0 done, 2 bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from brachium.errors import BrachiumError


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
    parser.add_argument("--episodes", type=int, default=100, help="episodes (100)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the instances (0)")
    parser.add_argument("--out", required=True, metavar="DIR2", help="output directory")


def run_evaluate(args: argparse.Namespace) -> int:
    """Run ``brachium evaluate``: 0 done, 2 bad input."""
    from brachium.rl.evaluation import evaluate

    try:
        metrics = evaluate(args.run_dir, episodes=args.episodes, seed=args.seed, out=args.out)
    except BrachiumError as error:
        print(f"brachium evaluate: error: {error}", file=sys.stderr)
        return 2
    stats = metrics["metrics"]
    parts = [f"success {100 * metrics['success_rate']:.0f} %"]
    for key in ("final_angle_error_deg", "final_hand_error_m", "rms_tracking_error_m",
                "effort", "return"):
        if key in stats:
            parts.append(f"{key} {stats[key]['mean']:.4g} ± {stats[key]['std']:.2g}")
    print(f"{metrics['episodes']} episodes: " + ", ".join(parts))
    print(Path(args.out) / "metrics.json")
    return 0


__all__ = ["add_evaluate_arguments", "add_parser", "run_evaluate"]
