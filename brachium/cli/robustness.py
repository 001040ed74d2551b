"""``brachium robustness --task reach|point-to-point|circle --controller open-loop,mpc[,RUN_DIR...]
--perturbation pulse,mismatch,noise,exo [--levels N] [--instances N] [--seed S]
[--executor local:N|dask://HOST:PORT] --out DIR``: every controller under every perturbation
family and level on the same instances (:mod:`brachium.compare.robustness`), resumable like
``sweep``: ``results.csv``, ``timing.json``, ``report.md``, ``report.html``.

Exit status: 0 every job done, 1 some jobs failed (recorded with their error), 2 bad input,
130/143 interrupted (every finished job kept).
"""

from __future__ import annotations

import argparse
from typing import Any

from brachium.cli.args import integer, real


def names(text: str) -> tuple[str, ...]:
    """A ``type=`` for a comma-separated list (items checked by the suite)."""
    return tuple(item.strip() for item in text.split(","))


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``robustness`` to the subcommands."""
    parser = sub.add_parser("robustness", help="controllers under perturbations (MPC, "
                            "open loop, policies)",
                            description="Roll every controller out under every perturbation "
                            "family and level on the same task instances; resumable.")
    parser.add_argument("--task", default="reach", help="reach (default), point-to-point or "
                        "circle")
    parser.add_argument("--controller", type=names, default=("open-loop", "mpc"),
                        help="comma-separated: open-loop, mpc, training run directories "
                        "(default open-loop,mpc)")
    parser.add_argument("--perturbation", type=names, default=("pulse", "mismatch", "noise",
                                                               "exo"),
                        help="comma-separated families: pulse, mismatch, noise, exo (all)")
    parser.add_argument("--levels", type=integer(1, 20), default=5,
                        help="levels per family (5)")
    parser.add_argument("--instances", type=integer(1, 1000), default=20,
                        help="task instances (20)")
    parser.add_argument("--seed", type=integer(0, 2**31 - 1), default=0, help="seed (0)")
    parser.add_argument("--executor", default="local:1",
                        help="local:N (default local:1) or dask://HOST:PORT")
    parser.add_argument("--duration", type=real(0.0, low_open=True),
                        help="task duration [s] (default: the family's)")
    parser.add_argument("--pulse-time", type=real(0.0),
                        help="pulse start [s] (default: 100 ms before mid-movement)")
    parser.add_argument("--horizon", type=real(0.0, low_open=True),
                        help="MPC horizon [s] (default: to the task's end)")
    parser.add_argument("--mpc-nodes", type=integer(1), help="MPC horizon intervals "
                        "(default: one per control interval)")
    parser.add_argument("--mpc-solver", default="ipopt",
                        help="ipopt (default: warm-started Ipopt at every step) or rti")
    parser.add_argument("--qp-solver", default="osqp", help="QP solver of rti: osqp (default), "
                        "hpipm (the QP in stage order; not with a smoothness term) or qrqp")
    parser.add_argument("--mpc-substeps", type=integer(1, 1000), default=2,
                        help="RK4 substeps of the MPC's prediction per control interval (2)")
    parser.add_argument("--compiled", action="store_true",
                        help="MPC's NLP functions as compiled C (disk cache)")
    parser.add_argument("--optima-from", metavar="RUN_DIR",
                        help="copy the nominal optima of another robustness run on the same "
                        "task, task options, seed and control interval instead of solving "
                        "them (those of the instances both draw)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--out", required=True, help="output directory (resumable)")
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Run the suite; 1 when a job failed."""
    from brachium.compare.robustness import run_robustness
    from brachium.control.mpc import MPCOptions

    mpc = MPCOptions(horizon_s=args.horizon, nodes=args.mpc_nodes, solver=args.mpc_solver,
                     qp_solver=args.qp_solver, substeps=args.mpc_substeps,
                     compiled=args.compiled)
    try:
        result = run_robustness(
            task=args.task, controllers=args.controller, perturbations=args.perturbation,
            levels=args.levels, instances=args.instances, seed=args.seed,
            executor=args.executor, out=args.out, mpc=mpc, pulse_time=args.pulse_time,
            task_options={} if args.duration is None else {"duration": args.duration},
            optima_from=args.optima_from,
            progress=not args.no_progress, argv=getattr(args, "argv", ()))
    except KeyboardInterrupt as exc:
        from brachium.cli import interrupted_exit

        return interrupted_exit("brachium robustness", exc)
    optima = result.optima
    print(f"{len(result.rows)} rows: {optima['optima_solved']} optima solved, "
          f"{optima['optima_copied']} copied, {optima['optima_reused']} reused; "
          f"{result.computed} jobs computed, {result.reused} reused, {result.failed} failed, "
          f"{result.wall_s:.1f} s; wrote {result.out}/results.csv, timing.json, report.md")
    return 1 if result.failed else 0


__all__ = ["add_parser", "names", "run"]
