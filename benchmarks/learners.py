"""Learners over several seeds on the optimiser's task (issue 19), as JSON lines.

``python benchmarks/learners.py run --label L --seeds 0-4 --root DIR [--algo ppo]
[--env elbow] [--timesteps N] [--executor local:2] [--hp k=v ...] [--option k=v ...]``:

1. ``brachium train ENV --algo A --seeds S [--executor E] --out DIR/L`` (one run per seed,
   resumable: a rerun continues where it stopped);
2. once per ``DIR``: ``brachium compare --task F --policy DIR/L/seed-<first> --instances 100
   --seed 12345 --out DIR/ocp`` (the optima of the 100 evaluation instances, Hermite–Simpson
   with 100 intervals, from the same start state; reused by later labels and reruns);
3. ``brachium evaluate DIR/L --episodes 100 --seed 12345 --ocp DIR/ocp --out DIR/L-eval``:
   every seed on the same 100 unseen instances; held at the end, reached and the median effort
   ratio to the OCP per seed, with IQM and 95 % bootstrap intervals across seeds.

``python benchmarks/learners.py start``: the return of a fresh Gaussian policy (actions
N(0, σ²) per muscle, σ = exp(log_std) for the log-stds −0.5 and −1.5) under each action map, 64
episodes on random instances with ``reward=ocp``: what the map costs before any learning.

``run`` prints one ``learners`` record per label: per-seed figures and wall times (from each run's
``config.json``), the statistics across seeds, the load average before and after. Torch uses
one thread per process.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
from pathlib import Path

from benchmark_common import emit, machine_info

ENVS = {"elbow": ("brachium/ElbowReach-v0", "reach"),
        "arm": ("brachium/ArmReach-v0", "point-to-point")}
EVAL_SEED, EPISODES = 12345, 100


def _cli(argv: list[str]) -> None:
    from brachium.cli import main

    print("+ brachium " + " ".join(argv), file=sys.stderr, flush=True)
    with contextlib.redirect_stdout(sys.stderr):  # stdout carries only the JSON lines
        code = main(argv)
    if code != 0:
        raise SystemExit(f"brachium {argv[0]} exited with {code}")


def run(args: argparse.Namespace) -> None:
    import torch

    torch.set_num_threads(1)
    env_id, family = ENVS[args.env]
    root = Path(args.root)
    seeds_dir = root / args.label
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    train = [env_id, "--algo", args.algo, "--seeds", args.seeds, "--no-progress",
             "--out", str(seeds_dir)]
    if args.timesteps:
        train += ["--timesteps", str(args.timesteps)]
    if args.executor:
        train += ["--executor", args.executor]
    if args.hp:
        train += ["--hp", *args.hp]
    if args.option:
        train += ["--option", *args.option]
    _cli(["train", *train])
    train_wall = time.perf_counter() - t0
    first = sorted(seeds_dir.glob("seed-*"))[0]
    ocp_dir = root / "ocp"
    t1 = time.perf_counter()
    if not (ocp_dir / "compare.json").exists():  # the first label's compare stores the optima
        _cli(["compare", "--task", family, "--policy", str(first), "--instances",
              str(EPISODES), "--seed", str(EVAL_SEED), "--no-progress", "--figure-instances",
              "0", "--out", str(ocp_dir)])
    compare_wall = time.perf_counter() - t1
    out = root / f"{args.label}-eval"
    _cli(["evaluate", str(seeds_dir), "--episodes", str(EPISODES), "--seed", str(EVAL_SEED),
          "--ocp", str(ocp_dir), "--out", str(out)])
    result = json.loads((out / "metrics.json").read_text())
    per_seed = []
    for row in result["runs"]:
        config = json.loads((Path(row["run_dir"]) / "config.json").read_text())
        per_seed.append({**{k: row.get(k) for k in ("label", "training_seed", "success_rate",
                                                    "reached_rate", "effort_ratio", "effort")},
                         "train_wall_s": config["status"]["wall_time_s"],
                         "timesteps": config["status"]["timesteps"]})
    across = {k: {s: v[s] for s in ("n", "mean", "median", "min", "max", "iqm", "iqm_ci_low",
                                    "iqm_ci_high") if s in v}
              for k, v in result["across_runs"].items()
              if k in ("success_rate", "reached_rate", "effort_ratio", "effort")}
    emit(benchmark="learners", label=args.label, env=env_id, algo=args.algo, seeds=args.seeds,
         hp=args.hp, option=args.option, executor=args.executor, per_seed=per_seed,
         across_seeds=across, session_train_wall_s=train_wall, compare_wall_s=compare_wall,
         load_before=load_before, load_after=os.getloadavg(), eval_seed=EVAL_SEED,
         episodes=EPISODES, out=str(out))


def start(episodes: int = 64) -> None:
    """The ``start`` records (see the module docstring)."""
    import numpy as np

    from brachium.rl.batch import Batch
    from brachium.rl.config import make_config

    for action_map in ("linear", "sigmoid"):
        config = make_config("reach", reward="ocp", action_map=action_map, duration=1.0)
        for log_std in (-0.5, -1.5):
            batch = Batch(config, episodes)
            rows = np.arange(episodes)
            batch.reset_rows(rows, [np.random.default_rng(i) for i in rows], [None] * episodes)
            rng = np.random.default_rng(0)
            returns, alive, excitation = np.zeros(episodes), np.ones(episodes, bool), []
            for _ in range(batch.n_steps):
                batch.advance(np.clip(np.exp(log_std) * rng.standard_normal((episodes, 2)),
                                      -1, 1))
                returns += batch.reward * alive
                excitation.append(float(batch.u[alive].mean()))
                alive &= ~(batch.terminated | batch.truncated)
            emit(benchmark="learners_start", action_map=action_map, log_std=log_std,
                 episodes=episodes, mean_return=float(returns.mean()),
                 median_return=float(np.median(returns)),
                 mean_excitation=float(np.mean(excitation)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run")
    p.add_argument("--label", required=True)
    p.add_argument("--seeds", default="0-4")
    p.add_argument("--root", required=True)
    p.add_argument("--algo", default="ppo")
    p.add_argument("--env", choices=sorted(ENVS), default="elbow")
    p.add_argument("--timesteps", type=int)
    p.add_argument("--executor")
    p.add_argument("--hp", nargs="*", default=[])
    p.add_argument("--option", nargs="*", default=[])
    sub.add_parser("start")
    args = parser.parse_args(argv)
    emit(**machine_info(git=os.popen("git rev-parse --short HEAD").read().strip()))
    if args.command == "start":
        start()
    else:
        run(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
