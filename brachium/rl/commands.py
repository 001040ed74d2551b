"""The ``brachium train`` and ``brachium evaluate`` subcommands, for the CLI layer to wire:

    p = subparsers.add_parser("train"); add_train_arguments(p); ... run_train(args)
    p = subparsers.add_parser("evaluate"); add_evaluate_arguments(p); ... run_evaluate(args)

``run_*`` return the exit status: 0 done, 2 bad input (one line on stderr, nothing written),
130 interrupted (a checkpoint saved; the same command resumes). ``--teacher-ocp M`` needs the OCP
solutions of M teacher instances, which ``rl`` cannot compute (it does not import ``ocp``): the
CLI layer solves them and passes them as ``args.demonstrations`` (a list of Trajectories).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from brachium.errors import BrachiumError

ALGO_NAMES = ("ppo", "sac", "dqn", "ddqn")


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``brachium train``."""
    from brachium.rl import ENVIRONMENTS

    parser.add_argument("env", metavar="ENV",
                        help=f"environment id ({', '.join(ENVIRONMENTS)})")
    parser.add_argument("--algo", required=True, help=f"algorithm ({'|'.join(ALGO_NAMES)})")
    parser.add_argument("--timesteps", type=int, default=None,
                        help="total environment transitions (default: the hyperparameters')")
    parser.add_argument("--n-envs", type=int, default=None,
                        help="rows of the batched VecEnv (default: the hyperparameters')")
    parser.add_argument("--seed", type=int, default=0, help="seed of agent and envs (0)")
    parser.add_argument("--hp", action="extend", nargs="+", default=[], metavar="KEY=VALUE",
                        help="override a hyperparameter (repeatable), e.g. learning_rate=1e-3 "
                             "or 'policy_kwargs={net_arch: [32, 32]}'")
    parser.add_argument("--teacher-ocp", type=int, default=0, metavar="M",
                        help="behaviour-clone on M OCP solutions before training (ppo, sac)")
    parser.add_argument("--action-mode", default=None,
                        help="continuous | increment | levels (default: the "
                             "hyperparameters' env_kwargs, else continuous)")
    parser.add_argument("--option", action="extend", nargs="+", default=[],
                        metavar="KEY=VALUE",
                        help="environment option (repeatable), e.g. target_deg=110")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--out", required=True, metavar="DIR", help="run directory")


def train_options(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of :func:`brachium.rl.train.train` from parsed arguments."""
    from brachium.rl.agents import parse_assignments

    options = parse_assignments(args.option, "--option")
    if args.action_mode is not None:
        options["action_mode"] = args.action_mode
    return {"algo": args.algo, "out": Path(args.out), "timesteps": args.timesteps,
            "n_envs": args.n_envs, "seed": args.seed,
            "hp": parse_assignments(args.hp, "--hp"), "progress": not args.no_progress,
            **options}


def run_train(args: argparse.Namespace) -> int:
    """Run ``brachium train`` (see the module docstring for the exit status)."""
    from brachium.rl.train import plan, train

    demonstrations = getattr(args, "demonstrations", None)
    try:
        kwargs = train_options(args)
        if args.teacher_ocp < 0:
            raise BrachiumError(f"--teacher-ocp must be >= 0, got {args.teacher_ocp}")
        if args.teacher_ocp and demonstrations is None:
            plan(args.env, **{k: v for k, v in kwargs.items() if k not in ("out", "progress")})
            raise NotImplementedError(
                "--teacher-ocp needs the OCP solutions of the teacher instances, which "
                "brachium.rl cannot solve (it does not import brachium.ocp): this is wired by "
                "the CLI layer, which passes them as args.demonstrations")
        out = train(args.env, demonstrations=demonstrations, **kwargs)
    except BrachiumError as error:
        print(f"brachium train: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"brachium train: interrupted; checkpoint saved in {args.out}/checkpoints; "
              "run the same command again to resume", file=sys.stderr)
        return 130
    print(out / "model.zip")
    return 0


def add_evaluate_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``brachium evaluate``."""
    parser.add_argument("run_dir", metavar="DIR", help="a training run directory")
    parser.add_argument("--episodes", type=int, default=100, help="episodes (100)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the instances (0)")
    parser.add_argument("--out", required=True, metavar="DIR2", help="output directory")


def run_evaluate(args: argparse.Namespace) -> int:
    """Run ``brachium evaluate``: 0 done, 2 bad input."""
    from brachium.rl.evaluate import evaluate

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


__all__ = ["add_evaluate_arguments", "add_train_arguments", "run_evaluate", "run_train",
           "train_options"]
