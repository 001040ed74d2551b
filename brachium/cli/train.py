"""``brachium train ENV --algo A --out DIR``: train an agent on an environment.

Exit status: 0 done, 2 bad input (one line on stderr, nothing written), 130/143 interrupted
by SIGINT/SIGTERM (the message says whether a checkpoint was saved; the same command resumes
to the same total). ``--teacher-ocp M`` solves the OCP of M instances drawn from the
environment's distribution (:func:`brachium.compare.teacher.teacher_demonstrations`) and
behaviour-clones the policy on them before training; everything (every ``--hp`` and
``--option`` value, the seed, the algorithm against the action mode and the teacher, ``--out``)
is validated before the first solve. ``--init-from RUN`` starts a ppo or sac policy from the
finished ``--algo apg`` run RUN (:mod:`brachium.rl.apg.export`: the same environment and
options, the actor's layers the apg policy's, observations not normalised). Without the ``rl``
extra the command says how to install it.

``--seeds 0-4`` trains one run per seed, ``OUT/seed-<K>``, each an ordinary training run
(``evaluate`` and ``compare`` take it; a rerun resumes each where it stopped and skips the
finished ones), ``--executor local:N`` or ``dask://HOST:PORT`` (the executors of ``sweep``,
:mod:`brachium.compare.executors`) running several at a time. ``OUT`` itself is a run
directory of the command ``train-seeds`` whose ``summary.json`` lists the seeds and their state.
Exit status with ``--seeds``: 0 all done, 1 a seed failed (its error printed), 2 bad input,
130/143 interrupted.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from brachium import interrupts
from brachium.cli.args import integer, integer_list, key_values, naming
from brachium.errors import BrachiumError, ParameterError, require_extra
from brachium.rl import ENVIRONMENTS  # importable without the rl extra

ALGO_NAMES = ("ppo", "sac", "dqn", "ddqn", "apg")
#: the command of a directory of seeds (``--seeds``) in its ``summary.json``
SEEDS_COMMAND = "train-seeds"


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``train`` to the subcommands."""
    parser = sub.add_parser("train", help="train an RL agent on an environment",
                            description="Train PPO, SAC, DQN or double DQN on a brachium "
                            "environment; a rerun into the same --out resumes.")
    add_train_arguments(parser)
    parser.set_defaults(func=run_train)
    return parser


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``brachium train``."""
    parser.add_argument("env", metavar="ENV",
                        help=f"environment id ({', '.join(ENVIRONMENTS)})")
    parser.add_argument("--algo", required=True, help=f"algorithm ({'|'.join(ALGO_NAMES)})")
    parser.add_argument("--timesteps", type=integer(1), default=None,
                        help="total environment transitions (default: the hyperparameters')")
    parser.add_argument("--n-envs", type=integer(1, 4096), default=None,
                        help="rows of the batched VecEnv (default: the hyperparameters')")
    parser.add_argument("--seed", type=integer(0, 2**32 - 1), default=0,
                        help="seed of agent and envs, 0 <= seed < 2**32 (0)")
    parser.add_argument("--seeds", type=integer_list(0, 2**32 - 1), default=None,
                        metavar="LIST", help="train one run per seed into OUT/seed-<K>, e.g. "
                        "0-4 or 0,3,7 (instead of --seed)")
    parser.add_argument("--executor", default=None,
                        help="with --seeds: local:N (N runs at a time) or dask://HOST:PORT "
                             "(default: one after the other in this process)")
    parser.add_argument("--hp", action="extend", nargs="+", default=[], metavar="KEY=VALUE",
                        help="override a hyperparameter (repeatable), e.g. learning_rate=1e-3 "
                             "or 'policy_kwargs={net_arch: [32, 32]}'")
    parser.add_argument("--teacher-ocp", type=integer(0, 100_000), default=0, metavar="M",
                        help="behaviour-clone on M OCP solutions before training (ppo, sac)")
    parser.add_argument("--init-from", default=None, metavar="RUN",
                        help="start the policy from a finished --algo apg run (ppo, sac; the run's "
                             "environment and options; observations not normalised)")
    parser.add_argument("--action-mode", default=None,
                        help="continuous | increment | levels (default: the "
                             "hyperparameters' env_kwargs, else continuous)")
    parser.add_argument("--option", action="extend", nargs="+", default=[],
                        metavar="KEY=VALUE",
                        help="environment option (repeatable), e.g. target_deg=110")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--out", required=True, metavar="DIR", help="run directory")


def env_options(args: argparse.Namespace) -> dict[str, Any]:
    """The environment options of parsed arguments (``--option``, ``--action-mode``)."""
    from brachium.rl.agents import parse_value

    options = key_values(args.option, "--option", parse_value)
    if args.action_mode is not None:
        options["action_mode"] = args.action_mode
    return options


def train_options(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of :func:`brachium.rl.training.train` from parsed arguments,
    every ``--hp`` value (YAML, type, range) and ``--option`` (name, value, as the
    environment builds its task) checked, errors naming the option."""
    from brachium.rl.agents import check_hyperparameters, parse_value
    from brachium.rl.training import check_env_options

    hp = key_values(args.hp, "--hp", parse_value)
    check_hyperparameters(hp, option="--hp")
    options = env_options(args)
    if args.env in ENVIRONMENTS:  # an unknown id is named by plan
        with naming("--option"):
            check_env_options(args.env, options)
    return {"algo": args.algo, "out": Path(args.out), "timesteps": args.timesteps,
            "n_envs": args.n_envs, "seed": args.seed, "hp": hp,
            "progress": not args.no_progress, **options,
            **({"init_from": Path(args.init_from)} if args.init_from else {})}


def _interrupted_message(error: KeyboardInterrupt, out: Path, existed: bool) -> str:
    """What an interrupted ``train`` kept, truthfully."""
    checkpoint = getattr(error, "checkpoint", None)
    if checkpoint is not None:
        return (f"brachium train: interrupted; checkpoint at {checkpoint} timesteps saved in "
                f"{out / 'checkpoints'}; run the same command again to resume")
    if hasattr(error, "checkpoint"):  # inside the run directory, before the agent existed
        return (f"brachium train: interrupted before a checkpoint of this session was saved; "
                f"{out} is marked interrupted; run the same command again to resume")
    if existed:
        return (f"brachium train: interrupted before this session wrote anything; {out} is "
                "unchanged")
    return "brachium train: interrupted before any result was written"


def seed_directory(out: Path, seed: int) -> Path:
    """The run directory of ``seed`` in a directory of seeds."""
    return Path(out) / f"seed-{seed}"


def run_train_seeds(args: argparse.Namespace) -> int:
    """``brachium train --seeds``: one training run per seed (see the module docstring)."""
    from brachium.compare.executors import Runner, parse_executor
    from brachium.runs import check_output_directory, run_directory

    out = Path(args.out)
    try:
        require_extra("stable_baselines3", "rl", feature="brachium train")
        require_extra("torch", "rl", feature="brachium train")
        from brachium.rl.training import COMMAND, plan, train

        if args.algo == "apg" or args.teacher_ocp:
            raise ParameterError("--seeds is implemented for the SB3 agents without "
                                 "--teacher-ocp (ppo, sac, dqn, ddqn)")
        if args.seed != 0:
            raise ParameterError("give --seed or --seeds, not both")
        kwargs = train_options(args)
        kwargs["progress"] = False
        settings = {k: v for k, v in kwargs.items() if k not in ("out", "progress", "seed")}
        for seed in args.seeds:
            plan(args.env, seed=seed, **settings)
            check_output_directory(seed_directory(out, seed), mode="update", command=COMMAND)
        executor = parse_executor(args.executor) if args.executor is not None else None
        run = run_directory(out, command=SEEDS_COMMAND, argv=getattr(args, "argv", ()),
                            mode="update")
    except BrachiumError as error:
        print(f"brachium train: error: {' '.join(str(error).split())}", file=sys.stderr)
        return 2
    seeds = list(args.seeds)
    state: dict[str, str] = {}
    with run:
        run.summary(env_id=args.env, algo=args.algo, seeds=seeds,
                    executor=None if executor is None else str(executor))
        jobs = {seed: {**kwargs, "seed": seed, "out": seed_directory(out, seed)}
                for seed in seeds}
        if executor is None:
            for seed in seeds:
                state[str(seed)] = _one_seed(train, args.env, jobs[seed])
        else:
            runner = Runner(executor)
            futures = {seed: runner.executor.submit(_one_seed, train, args.env, jobs[seed])
                       for seed in seeds}
            try:
                for seed in seeds:
                    state[str(seed)] = _outcome(futures[seed])
            except BaseException:  # Ctrl-C, SIGTERM: the running seeds finalise, then we say
                runner.close(cancel=True)  # what each one kept
                with interrupts.shielded():
                    for seed in seeds:
                        state.setdefault(str(seed), _outcome(futures[seed], stopped=True))
                    run.summary(state=state)
                raise
            runner.close()
        failed = {k: v for k, v in state.items() if v != "complete"}
        for seed, message in failed.items():
            print(f"brachium train: seed {seed}: {message}", file=sys.stderr)
        from brachium.rl.learning_curve import seeds_learning_curve_figure

        seeds_learning_curve_figure({f"seed {k}": seed_directory(out, int(k)) for k in state},
                                    run.file("figures/learning_curve.png"),
                                    f"{args.algo} on {args.env}, seeds {', '.join(state)}",
                                    metadata=run.png_metadata)
        run.summary(complete=not failed, runs={k: str(seed_directory(out, int(k)))
                                               for k in state}, state=state)
    for seed in seeds:
        if state.get(str(seed)) == "complete":
            print(seed_directory(out, seed) / "model.zip")
    if run.exit_code:
        return run.exit_code
    return 1 if any(v != "complete" for v in state.values()) else 0


def _outcome(future: Any, stopped: bool = False) -> str:
    """A seed's state from its executor future: ``complete``, ``error: ...``, and once the
    command was stopped (``stopped``) ``interrupted`` (with the checkpoint kept) or ``not
    started``."""
    if stopped and future.cancelled():
        return "not started"
    if stopped and not future.done():
        return "interrupted (its worker did not stop in time)"
    error = future.exception()  # waits; a signal to this process propagates from here
    if error is None:
        return future.result()
    if isinstance(error, KeyboardInterrupt):  # the seed's own interrupt, from its worker
        checkpoint = getattr(error, "checkpoint", None)
        return ("interrupted" if checkpoint is None
                else f"interrupted (checkpoint at {checkpoint} timesteps)")
    if stopped:  # its worker was stopped (killed after the grace period, or as it started)
        return f"interrupted ({type(error).__name__}: {' '.join(str(error).split())})"
    # e.g. its worker died: that seed fails, the others go on
    return f"error: {type(error).__name__}: {' '.join(str(error).split())}"


def _one_seed(train: Any, env_id: str, job: dict[str, Any]) -> str:
    """Train one seed's run (in this process or an executor's worker): ``complete``, or the
    error's message (a bad run must not stop the other seeds)."""
    try:
        train(env_id, **job)
    except BrachiumError as error:
        return f"error: {' '.join(str(error).split())}"
    return "complete"


def run_train(args: argparse.Namespace) -> int:
    """Run ``brachium train`` (see the module docstring for the exit status)."""
    if getattr(args, "seeds", None) is not None:
        return run_train_seeds(args)
    if getattr(args, "executor", None) is not None:
        print("brachium train: error: --executor runs the seeds of --seeds; give --seeds",
              file=sys.stderr)
        return 2
    demonstrations = getattr(args, "demonstrations", None)
    out = Path(args.out)
    existed = out.exists()
    try:
        require_extra("stable_baselines3", "rl", feature="brachium train")
        require_extra("torch", "rl", feature="brachium train")
        from brachium.rl.training import COMMAND, plan, train
        from brachium.runs import check_output_directory

        kwargs = train_options(args)
        settings = {k: v for k, v in kwargs.items() if k not in ("out", "progress")}
        if args.algo == "apg":  # brachium.rl.apg validates its own settings
            from brachium.rl.apg.training import plan as apg_plan

            if args.teacher_ocp or demonstrations:
                raise ParameterError("--teacher-ocp: behaviour cloning is not implemented "
                                     "for --algo apg (ppo, sac)")
            if args.init_from:
                raise ParameterError("--init-from starts a ppo or sac run from an apg policy; "
                                     "--algo apg starts from its own initial policy")
            apg_plan(args.env, **{k: v for k, v in settings.items()
                                  if k not in ("algo", "n_envs")})
        else:
            plan(args.env, imitation=bool(args.teacher_ocp or demonstrations), **settings)
            check_output_directory(out, mode="update", command=COMMAND)
        if args.teacher_ocp and demonstrations is None:
            from brachium.compare.teacher import teacher_demonstrations

            print(f"brachium train: solving {args.teacher_ocp} teacher OCPs", file=sys.stderr)
            demonstrations = teacher_demonstrations(args.env, args.teacher_ocp, seed=args.seed,
                                                    verbose=True, **env_options(args))
        result = train(args.env, demonstrations=demonstrations,
                       argv=getattr(args, "argv", ()), **kwargs)
    except BrachiumError as error:
        if interrupts.received() is not None:  # the error is the interrupt's echo
            print(_interrupted_message(KeyboardInterrupt(), out, existed), file=sys.stderr)
            return interrupts.exit_code(interrupts.received())
        print(f"brachium train: error: {' '.join(str(error).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as error:
        print(_interrupted_message(error, out, existed), file=sys.stderr)
        return interrupts.exit_code(getattr(error, "signum", None) or interrupts.received()
                                    or 2)
    if args.algo == "apg":  # its policy file, not an SB3 model
        from brachium.rl.apg.training import POLICY_FILE

        print(result / POLICY_FILE)
    else:
        print(result / "model.zip")
    return 0


__all__ = ["SEEDS_COMMAND", "add_parser", "add_train_arguments", "env_options", "run_train",
           "run_train_seeds", "seed_directory", "train_options"]
