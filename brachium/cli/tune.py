"""``brachium tune ENV --algo A --trials N --out DIR``: tune an agent's hyperparameters.

Optuna's TPE sampler and median pruner (:mod:`brachium.rl.tuning`); the study in
``DIR/study.db``, so the same command resumes it; each trial an ordinary training run in
``DIR/trials/<number>``; the best settings in ``DIR/best.yml`` as a hyperparameter-file entry.
``--executor local:N`` or ``dask://HOST:PORT`` runs N trials at a time, sharing the study.
Exit status: 0 done, 2 bad input (nothing created), 130/143 interrupted (finished trials kept).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from brachium.cli.args import integer, key_values


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``tune`` to the subcommands."""
    parser = sub.add_parser("tune", help="tune an RL agent's hyperparameters (Optuna)",
                            description="Optuna (TPE sampler, median pruner) over an agent's "
                            "hyperparameters; a rerun into the same --out resumes the study.")
    parser.add_argument("env", metavar="ENV", help="environment id")
    parser.add_argument("--algo", required=True, help="ppo | sac | dqn | ddqn")
    parser.add_argument("--trials", type=integer(1, 10_000), default=20,
                        help="finished trials the study should hold (20)")
    parser.add_argument("--timesteps", type=integer(1), required=True,
                        help="environment transitions per trial")
    parser.add_argument("--n-envs", type=integer(1, 4096), default=None,
                        help="rows of the VecEnv (default: the hyperparameters')")
    parser.add_argument("--seed", type=integer(0, 2**32 - 1), default=0,
                        help="seed of the sampler; trial k trains with seed + k (0)")
    parser.add_argument("--hp", action="extend", nargs="+", default=[], metavar="KEY=VALUE",
                        help="a hyperparameter held fixed in every trial (repeatable)")
    parser.add_argument("--option", action="extend", nargs="+", default=[], metavar="KEY=VALUE",
                        help="environment option (repeatable)")
    parser.add_argument("--executor", default="local:1",
                        help="local:N (N trials at a time) or dask://HOST:PORT (local:1)")
    parser.add_argument("--out", required=True, metavar="DIR", help="tuning directory")
    parser.set_defaults(func=run_tune)
    return parser


def run_tune(args: argparse.Namespace) -> int:
    """Run ``brachium tune``: 0 done, 2 bad input, 130/143 interrupted."""
    from brachium.compare.executors import Runner, parse_executor
    from brachium.errors import BrachiumError, require_extra, unknown_option
    from brachium.rl import ENVIRONMENTS
    from brachium.rl.agents import hyperparameters, parse_value
    from brachium.rl.tuning import best_entry, check_tuning, finished, run_trials, study, write_best
    from brachium.runs import run_directory

    try:
        require_extra("optuna", "rl", feature="brachium tune")
        if args.env not in ENVIRONMENTS:
            raise unknown_option("environment", args.env, ENVIRONMENTS)
        algo, trials, timesteps = check_tuning(args.algo, args.trials, args.timesteps)
        fixed = key_values(args.hp, "--hp", parse_value)
        options = key_values(args.option, "--option", parse_value)
        hyperparameters(args.env, algo, fixed)  # unknown keys refused before any work
        executor = parse_executor(args.executor)
        run = run_directory(args.out, command="tune", argv=getattr(args, "argv", ()),
                            mode="update")
    except BrachiumError as error:
        print(f"brachium tune: error: {error}", file=sys.stderr)
        return 2
    out = Path(args.out)
    with run:
        run.summary(env_id=args.env, algo=algo, trials=trials, timesteps=timesteps,
                    seed=args.seed, executor=str(executor))
        before = finished(study(out, args.env, algo, args.seed))
        job = {"trials": trials, "timesteps": timesteps, "seed": args.seed,
               "n_envs": args.n_envs, "fixed": fixed, "env_options": options}
        if executor.workers == 1 and executor.kind == "local":
            run_trials(out, args.env, algo, **job)
        else:
            with Runner(executor) as runner:
                futures = [runner.executor.submit(run_trials, out, args.env, algo, **job)
                           for _ in range(executor.workers if executor.kind == "local" else 2)]
                for future in futures:
                    future.result()
        entry = best_entry(out, args.env, algo, seed=args.seed)
        if entry:
            write_best(out, entry)
            print(f"{entry['finished']} trials ({entry['finished'] - before} new); best: trial "
                  f"{entry['trial']}, mean evaluation reward {entry['value']:.4g}: "
                  f"{entry['params']}")
            print(out / "best.yml")
        run.summary(complete=bool(entry), best=entry or None)
    return run.exit_code


__all__ = ["add_parser", "run_tune"]
