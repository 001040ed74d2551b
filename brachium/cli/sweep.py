"""``brachium sweep --task circle|reach [--exo-joint ...] [--exo-gain ...] [--exo-delay ...]
[--with-rl ...] [--executor local[:N]|dask://HOST:PORT] --out DIR``: every grid point of an
exoskeleton (and parameter) sweep solved, optionally trained and compared
(:mod:`brachium.compare.sweep`), on a process pool or a Dask cluster.

Each point is stored atomically as it finishes; a rerun into the same ``--out`` skips the
stored points. Exit status: 0 every point done, 1 some points failed (recorded with their
error), 2 bad input, 130/143 interrupted (every finished point kept).
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from typing import Any

from brachium.cli.args import COMPILED_HELP, integer, key_values, real_list
from brachium.compare.sweep import DEFAULT_DELAYS, DEFAULT_GAINS, SweepResult
from brachium.errors import ParameterError

#: the ``type=`` of a list of gains [N m/rad]
GAINS = real_list(low=0.0, unit="N m/rad")


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``sweep`` to the subcommands."""
    parser = sub.add_parser("sweep", help="exoskeleton gain/delay sweeps (pool or Dask)",
                            description="Solve (and with --with-rl train and compare) every "
                            "point of an exoskeleton sweep; resumable.")
    add_sweep_arguments(parser)
    parser.set_defaults(func=run)
    return parser


def joint_list(text: str) -> tuple[str, ...]:
    """A ``type=`` for comma-separated joint names (checked by the sweep)."""
    return tuple(name.strip() for name in text.split(","))


def _numbers(values: Sequence[float]) -> str:
    return ",".join(f"{v:g}" for v in values)


def add_sweep_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``brachium sweep`` (see :func:`brachium.compare.sweep.run_sweep`)."""
    parser.add_argument("--task", default="circle", help="circle (default) or reach")
    parser.add_argument("--exo-joint", type=joint_list, default=("shoulder", "elbow"),
                        help="comma-separated joints (default shoulder,elbow)")
    parser.add_argument("--exo-gain", action="append",
                        help="gains [N m/rad], comma-separated, for every joint (default "
                        f"{_numbers(DEFAULT_GAINS)}), or JOINT=v1,v2 (repeat per joint)")
    parser.add_argument("--exo-delay", type=real_list(low=0.0, unit="s"),
                        default=DEFAULT_DELAYS,
                        help="delays [s], comma-separated multiples of the grid spacing "
                        f"(default {_numbers(DEFAULT_DELAYS)})")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=v1,v2",
                        help="also sweep a model parameter (repeatable)")
    parser.add_argument("--preset", help="circle: arm preset table2 (default) or lan2008")
    parser.add_argument("--scheme", default="hermite-simpson", help="transcription")
    parser.add_argument("--nodes", type=integer(2), default=100,
                        help="mesh intervals (default 100)")
    parser.add_argument("--max-iter", type=integer(1), default=1000,
                        help="Ipopt iteration limit (default 1000)")
    parser.add_argument("--compiled", action="store_true", help=COMPILED_HELP)
    parser.add_argument("--with-rl", action="store_true",
                        help="also train and compare a policy at every point")
    parser.add_argument("--algo", default="ppo", help="RL algorithm with --with-rl")
    parser.add_argument("--timesteps", type=integer(1), default=100_000,
                        help="RL training steps per point with --with-rl")
    parser.add_argument("--seed", type=integer(0, 2**32 - 1), default=0,
                        help="RL seed with --with-rl, 0 <= seed < 2**32")
    parser.add_argument("--executor", default="local",
                        help="local (default: one process per core), local:N or "
                        "dask://HOST:PORT")
    parser.add_argument("--retry-failed", action="store_true",
                        help="recompute stored points that failed")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--out", required=True, help="output directory (resumable)")


def exo_gains(values: Sequence[str] | None
              ) -> Sequence[float] | Mapping[str, Sequence[float]]:
    """The ``--exo-gain`` values (repeatable) as run_sweep's ``exo_gains``: one list for
    every joint (given once) or ``JOINT=v1,v2`` per joint; ParameterError naming the option."""
    if not values:
        return DEFAULT_GAINS
    named = ["=" in v for v in values]
    if all(named):
        return key_values(values, "--exo-gain", GAINS)
    if any(named):
        raise ParameterError(f"--exo-gain: mix of JOINT=v1,v2 and plain lists ({values})")
    if len(values) > 1:
        raise ParameterError("--exo-gain without JOINT= may be given once")
    try:
        return GAINS(values[0])
    except argparse.ArgumentTypeError as exc:
        raise ParameterError(f"--exo-gain {exc}") from None


def run_sweep_from_args(args: argparse.Namespace) -> SweepResult:
    """:func:`~brachium.compare.sweep.run_sweep` with the options of
    :func:`add_sweep_arguments` (``--exo-gain`` and ``--param`` parsed here)."""
    from brachium.compare.sweep import run_sweep

    return run_sweep(
        task=args.task, out=args.out, exo_joints=args.exo_joint,
        exo_gains=exo_gains(args.exo_gain), exo_delays=args.exo_delay,
        params=key_values(args.param, "--param", real_list()), executor=args.executor,
        scheme=args.scheme, nodes=args.nodes, max_iter=args.max_iter, compiled=args.compiled,
        task_options={"preset": args.preset} if args.preset else None,
        with_rl=args.with_rl, algo=args.algo, timesteps=args.timesteps, seed=args.seed,
        retry_failed=args.retry_failed, progress=not args.no_progress,
        argv=getattr(args, "argv", ()))


def run(args: argparse.Namespace) -> int:
    """Run the sweep; print what was computed, reused and failed. 1 when a point failed,
    130/143 when interrupted (every finished point kept)."""
    try:
        result = run_sweep_from_args(args)
    except KeyboardInterrupt as exc:
        from brachium.cli import interrupted_exit

        return interrupted_exit("brachium sweep", exc)
    print(f"{len(result.rows)} points: {result.computed} computed, {result.reused} reused, "
          f"{result.failed} failed, {result.wall_s:.1f} s; wrote {result.out}/results.csv, "
          "results.json, report.md")
    return 1 if result.failed else 0


__all__ = ["GAINS", "add_parser", "add_sweep_arguments", "exo_gains", "joint_list", "run",
           "run_sweep_from_args"]
