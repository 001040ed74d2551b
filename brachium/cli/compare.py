"""``brachium compare --task reach|circle [--policy RUN_DIR] --out DIR``: a learned policy
against the optimum on the same instances, scored by the same functions
(:mod:`brachium.compare`): ``metrics.json``, ``instances.csv``, ``report.md``, ``report.html``.

Without ``--policy`` the OCP is compared with itself (every ratio 1, gap 0: a self-check of the
scoring). Rerunning into the same ``--out`` reuses the converged optima stored there.
Exit status: 0 done, 2 bad input, 130/143 interrupted (finished solves kept).
"""

from __future__ import annotations

import argparse
from typing import Any


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``compare`` to the subcommands."""
    from brachium.compare.run import add_compare_arguments

    parser = sub.add_parser("compare", help="RL policy against the optimum on the same task",
                            description="Draw task instances, solve the OCP of each, roll the "
                            "policy out on the same instances and score both alike.")
    add_compare_arguments(parser)
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Run the comparison; print its sentence and where the report is."""
    from brachium.compare.report import sentence
    from brachium.compare.run import run_compare_from_args

    comparison = run_compare_from_args(args)
    print(sentence(comparison))
    print(f"wrote {args.out}/report.md, report.html, metrics.json, instances.csv")
    return 0
