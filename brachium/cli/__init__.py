"""The ``brachium`` and ``optimise-trajectory`` commands.

One module per subcommand (:mod:`.simulate`, :mod:`.natural_frequencies`, :mod:`.optimise`,
:mod:`.stiffness`, :mod:`.train`, :mod:`.evaluate`, :mod:`.compare`, :mod:`.sweep`,
:mod:`.robustness`), each with
``add_parser(subparsers)`` (``add_arguments(parser)`` for optimise) and ``run(args) -> exit
status``; :mod:`.args` holds the parser class and the number and list types. Run directories
are written by :mod:`brachium.runs` and signals handled by :mod:`brachium.interrupts`, both
below every layer that writes.

Exit status: 0 success; 1 a run that finished incomplete (solver not converged, integration
diverged, posture not held); 2 bad input (one line on stderr naming the option, nothing
written); 130 interrupted by SIGINT, 143 by SIGTERM (what was computed is kept and marked).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from brachium import interrupts
from brachium.cli.args import ArgumentParser, fail
from brachium.errors import BrachiumError


def build_parser() -> ArgumentParser:
    """The argument parser of the ``brachium`` command."""
    from brachium.cli import (
        compare,
        evaluate,
        natural_frequencies,
        optimise,
        robustness,
        simulate,
        stiffness,
        sweep,
        train,
        tune,
    )

    parser = ArgumentParser(
        prog="brachium",
        description="Optimal-control research workbench for muscle-driven arm models.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    simulate.add_parser(sub)
    natural_frequencies.add_parser(sub)
    opt = sub.add_parser("optimise", help="trajectory optimisation by direct collocation",
                         description="Solve an optimal-control task with Ipopt; writes "
                         "summary.json, trajectory.npz/.json and figures/ into --out.")
    optimise.add_arguments(opt)
    opt.set_defaults(func=optimise.run)
    stiffness.add_parser(sub)
    train.add_parser(sub)
    evaluate.add_parser(sub)
    compare.add_parser(sub)
    sweep.add_parser(sub)
    robustness.add_parser(sub)
    tune.add_parser(sub)
    return parser


def _dispatch(prog: str, make_parser: Callable[[], argparse.ArgumentParser],
              argv: list[str]) -> int:
    """Parse, run, and map errors and interrupts to exit statuses (no tracebacks for them).

    The signal handler is installed first, so that a signal arriving while modules are still
    being imported is recorded (some extension modules swallow a ``KeyboardInterrupt``).
    """
    with interrupts.handling_interrupts():
        try:
            parser = make_parser()
            try:
                args = parser.parse_args(argv)
            except SystemExit as exc:  # bad options (2) or --help (0): a status, not a raise
                return exc.code if isinstance(exc.code, int) else 2
            args.argv = [prog, *argv]
            name = f"{prog} {args.command}" if getattr(args, "command", None) else prog
            try:
                code = args.func(args)
            except (BrachiumError, NotImplementedError) as exc:
                if interrupts.received() is not None:  # the error is the interrupt's echo
                    raise KeyboardInterrupt from None
                prefix = "not supported: " if isinstance(exc, NotImplementedError) else ""
                return fail(name, f"{prefix}{exc}")
            signum = interrupts.received()
            if signum is not None and code != interrupts.exit_code(signum):
                # swallowed by native code before any run directory existed (a command
                # that writes one reports the interrupt itself)
                print(f"{prog}: interrupted", file=sys.stderr)
                return interrupts.exit_code(signum)
            return code
        except KeyboardInterrupt as exc:
            return interrupted_exit(prog, exc)


def interrupted_exit(prog: str, exc: KeyboardInterrupt) -> int:
    """The exit status of an interrupt (130/143). A run directory that recorded the
    interrupt has said where its result is kept (and set ``exc.run_directory``); otherwise
    nothing was written, and this says so."""
    signum = getattr(exc, "signum", None) or interrupts.received() or 2
    if getattr(exc, "run_directory", None) is None:
        print(f"{prog}: interrupted before any result was written", file=sys.stderr)
    return interrupts.exit_code(signum)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``brachium``: exit 0 on success, 1 for an incomplete run, 2 for bad
    input, 130/143 when interrupted by SIGINT/SIGTERM."""
    return _dispatch("brachium", build_parser, list(sys.argv[1:] if argv is None else argv))


def optimise_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``optimise-trajectory`` (the same as ``brachium optimise``)."""

    def make_parser() -> ArgumentParser:
        from brachium.cli import optimise

        parser = ArgumentParser(
            prog="optimise-trajectory",
            description="Solve an optimal-control task (default: the hand tracks a circle) "
            "with Ipopt; writes summary.json, trajectory.npz/.json and figures/ into --out.")
        optimise.add_arguments(parser)
        parser.set_defaults(func=optimise.run)
        return parser

    return _dispatch("optimise-trajectory", make_parser,
                     list(sys.argv[1:] if argv is None else argv))


__all__ = ["build_parser", "interrupted_exit", "main", "optimise_main"]
