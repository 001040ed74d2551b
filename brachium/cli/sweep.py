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
from typing import Any


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``sweep`` to the subcommands."""
    from brachium.compare.sweep import add_sweep_arguments

    parser = sub.add_parser("sweep", help="exoskeleton gain/delay sweeps (pool or Dask)",
                            description="Solve (and with --with-rl train and compare) every "
                            "point of an exoskeleton sweep; resumable.")
    add_sweep_arguments(parser)
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Run the sweep; print what was computed, reused and failed."""
    from brachium.compare.sweep import run_sweep_from_args

    result = run_sweep_from_args(args)
    print(f"{len(result.rows)} points: {result.computed} computed, {result.reused} reused, "
          f"{result.failed} failed, {result.wall_s:.1f} s; wrote {result.out}/results.csv, "
          "results.json, report.md")
    return 1 if result.failed else 0
