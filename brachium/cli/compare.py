"""``brachium compare --task reach|circle [--policy [LABEL=]RUN_DIR ...] --out DIR``: learned
policies against the optimum on the same instances, scored by the same functions
(:mod:`brachium.compare`): ``metrics.json``, ``instances.csv``, ``report.md``, ``report.html``.

``--policy`` is repeatable: each run is labelled by its algorithm (``PPO``) or by ``LABEL=``;
runs with the same label are the seeds of one controller, and every controller is set beside
the optimum in one report.

Without ``--policy`` the OCP is compared with itself (every ratio 1, gap 0: a self-check of the
scoring). Rerunning into the same ``--out`` reuses the converged optima stored there.
Exit status: 0 done, 2 bad input, 130/143 interrupted (finished solves kept).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from brachium.cli.args import COMPILED_HELP, integer, key_values, real
from brachium.compare.report import Comparison


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``compare`` to the subcommands."""
    parser = sub.add_parser("compare", help="RL policy against the optimum on the same task",
                            description="Draw task instances, solve the OCP of each, roll the "
                            "policy out on the same instances and score both alike.")
    add_compare_arguments(parser)
    parser.set_defaults(func=run)
    return parser


def add_compare_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``brachium compare`` (see :func:`brachium.compare.compare`)."""
    parser.add_argument("--task", default="reach", help="reach (default), circle or "
                        "point-to-point")
    parser.add_argument("--policy", action="append", default=[], metavar="[LABEL=]RUN",
                        help="training run directory of a policy (repeatable; runs with the "
                        "same label, by default the algorithm, are the seeds of one "
                        "controller)")
    parser.add_argument("--ocp", help="directory of stored OCP solutions to reuse")
    parser.add_argument("--instances", type=integer(1), default=10,
                        help="instances drawn (10)")
    parser.add_argument("--seed", type=integer(0, 2**32 - 1), default=0,
                        help="seed of the instances, 0 <= seed < 2**32 (0)")
    parser.add_argument("--fixed", action="append", default=[], metavar="NAME=VALUE",
                        help="hold an instance option fixed (repeatable), e.g. target_deg=110")
    parser.add_argument("--scheme", default="hermite-simpson", help="OCP transcription")
    parser.add_argument("--nodes", type=integer(2), default=100,
                        help="OCP mesh intervals (100)")
    parser.add_argument("--max-iter", type=integer(1), default=1000,
                        help="Ipopt iteration limit (1000)")
    parser.add_argument("--compiled", action="store_true", help=COMPILED_HELP)
    parser.add_argument("--figure-instances", type=integer(0), default=1,
                        help="instances with overlaid figures (1)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--out", required=True, help="output directory (resumable)")


def labelled_policies(values: Sequence[str]) -> dict[str, list[str]] | list[str]:
    """``--policy`` values as :func:`brachium.compare.compare`'s ``policies``: a list of run
    directories, or, where any is given as ``LABEL=RUN`` (a value that is not itself an
    existing directory and has a ``=``), labels mapped to their runs in order (the others
    under ``""``: labelled by their algorithm)."""
    pairs = []
    for value in values:
        label, sep, path = value.partition("=")
        pairs.append((label, path) if sep and label and not Path(value).is_dir() else
                     ("", value))
    if all(label == "" for label, _ in pairs):
        return [path for _, path in pairs]
    out: dict[str, list[str]] = {}
    for label, path in pairs:
        out.setdefault(label, []).append(path)
    return out


def run_compare_from_args(args: argparse.Namespace) -> Comparison:
    """:func:`brachium.compare.compare` with the options of :func:`add_compare_arguments`
    (``--fixed`` parsed here: ParameterError naming it)."""
    from brachium.compare.run import compare

    return compare(args.task, None, args.ocp, policies=labelled_policies(args.policy),
                   instances=args.instances, seed=args.seed,
                   out=args.out, scheme=args.scheme, nodes=args.nodes, max_iter=args.max_iter,
                   compiled=args.compiled,
                   fixed=key_values(args.fixed, "--fixed", real()),
                   figure_instances=args.figure_instances, progress=not args.no_progress,
                   argv=getattr(args, "argv", ()))


def run(args: argparse.Namespace) -> int:
    """Run the comparison; print its sentence and where the report is. 130/143 when
    interrupted (the run directory says what it kept)."""
    from brachium.compare.report import sentence

    try:
        comparison = run_compare_from_args(args)
    except KeyboardInterrupt as exc:
        from brachium.cli import interrupted_exit

        return interrupted_exit("brachium compare", exc)
    print(sentence(comparison))
    print(f"wrote {args.out}/report.md, report.html, metrics.json, instances.csv")
    return 0


__all__ = ["add_compare_arguments", "add_parser", "labelled_policies", "run",
           "run_compare_from_args"]
