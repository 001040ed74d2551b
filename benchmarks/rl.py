"""Reinforcement-learning benchmarks (brachium.rl), as JSON lines.

``python benchmarks/rl.py throughput``: environment steps per second (physics, observation and
reward; one step = control_dt / substep_dt = 10 RK4 substeps) of the single environment through
``env.step`` and of the batched VecEnv at N = 64 and 256, for the elbow and the arm.

``python benchmarks/rl.py learn --env elbow --algo ppo --seed 0 [--teacher-ocp M]
[--timesteps N] [--hp key=value ...] [--out DIR]``: one training run (``brachium.rl.train``),
then 100 deterministic episodes on random instances drawn with seed 12345
(``brachium.rl.evaluation``), with the wall time and the success rate. ``--teacher-ocp M`` solves
M reach OCPs (random start and target drawn with seed 777, ``hold`` 0.3 s so that the target
is held for the success dwell; cached beside the run directory in ``teachers-M/``) and
behaviour-clones the policy on their replay before training; the OCP time is reported
separately.

Torch uses one thread per process (``torch.set_num_threads(1)``), the runs are meant for two
cores shared with other work: wall times are upper bounds.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from benchmark_common import emit, machine_info

ENVS = {"elbow": "brachium/ElbowReach-v0", "arm": "brachium/ArmReach-v0",
        "circle": "brachium/ArmCircle-v0"}


def throughput(seconds: float = 2.0) -> None:
    """Steps per second of the single env and of the VecEnv."""
    import gymnasium as gym

    import brachium  # noqa: F401 - registers the environments
    from brachium.rl import make_vec_env

    for name in ("elbow", "arm"):
        env_id = ENVS[name]
        env = gym.make(env_id).unwrapped
        env.reset(seed=0)
        action = env.action_space.sample()
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            _, _, terminated, truncated, _ = env.step(action)
            n += 1
            if terminated or truncated:
                env.reset()
        emit(benchmark="env_throughput", env=env_id, n_envs=1, interface="env.step",
             steps_per_s=n / (time.perf_counter() - t0),
             substeps_per_step=env.batch.n_substeps)
        for rows in (64, 256):
            venv = make_vec_env(env_id, rows, seed=0)
            venv.reset()
            actions = np.array([venv.action_space.sample() for _ in range(rows)])
            venv.step(actions)
            n, t0 = 0, time.perf_counter()
            while time.perf_counter() - t0 < seconds:
                venv.step(actions)
                n += rows
            emit(benchmark="env_throughput", env=env_id, n_envs=rows, interface="VecEnv.step",
                 steps_per_s=n / (time.perf_counter() - t0))
            t0, calls = time.perf_counter(), 0
            batch = venv.batch
            u = batch.excitations(actions)
            while time.perf_counter() - t0 < seconds:
                batch.step_fn.rows(batch.x, u, batch.p, batch.t, batch.c, batch.history[:, -1, :])
                calls += 1
            emit(benchmark="env_throughput", env=env_id, n_envs=rows,
                 interface="compiled step only", steps_per_s=calls * rows
                 / (time.perf_counter() - t0))


def teachers(env_id: str, m: int, duration: float, cache: Path | None = None
             ) -> tuple[list[Any], float]:
    """M reach OCP solutions (instances drawn with seed 777, hold 0.3 s) and the wall time to
    solve them; cached as Trajectories in ``cache`` (the time of the first solve is kept)."""
    from brachium import ocp, tasks
    from brachium.tasks import FAMILIES
    from brachium.trajectory import Trajectory

    if env_id != ENVS["elbow"]:
        raise SystemExit("--teacher-ocp is implemented here for the elbow reach only")
    if cache is not None and (cache / "time.json").exists():
        stems = sorted(cache.glob("teacher_*.json"))[:m]
        if len(stems) == m:
            seconds = json.loads((cache / "time.json").read_text())["ocp_time_s"]
            return [Trajectory.load(p) for p in stems], seconds
    rng = np.random.default_rng(777)
    model = tasks.reach().model
    t0 = time.perf_counter()
    out = []
    n_intervals = round(duration / 0.01)
    scheme = ocp.transcription("multiple-shooting", n_intervals, substeps=10)
    while len(out) < m:
        inst = FAMILIES["reach"].sample(rng, model, {})
        task = tasks.reach(**inst, duration=duration, hold=0.3)
        sol = ocp.solve(task, scheme)
        if sol.success:
            out.append(sol.trajectory)
    seconds = time.perf_counter() - t0
    if cache is not None:
        for i, traj in enumerate(out):
            traj.save(cache / f"teacher_{i:03d}")
        (cache / "time.json").write_text(json.dumps({"ocp_time_s": seconds, "m": m}))
    return out, seconds


def learn(args: argparse.Namespace) -> None:
    """One training run and its evaluation."""
    import torch

    torch.set_num_threads(1)
    from brachium.cli.args import key_values
    from brachium.rl import evaluate, train
    from brachium.rl.agents import parse_value

    env_id = ENVS[args.env]
    hp = key_values(args.hp, "--hp", parse_value)
    options = key_values(args.option, "--option", parse_value)
    demos, ocp_time = None, 0.0
    out = Path(args.out or tempfile.mkdtemp(prefix="brachium-rl-"))
    if args.teacher_ocp:
        demos, ocp_time = teachers(env_id, args.teacher_ocp, 1.0,
                                   out.parent / f"teachers-{args.teacher_ocp}")
    t0 = time.perf_counter()
    train(env_id, algo=args.algo, out=out, timesteps=args.timesteps, seed=args.seed, hp=hp,
          demonstrations=demos, progress=False, **options)
    wall = time.perf_counter() - t0
    summary = json.loads((out / "summary.json").read_text())
    t1 = time.perf_counter()
    metrics = evaluate(out, episodes=100, seed=12345, out=out / "evaluation")
    stats = metrics["metrics"]
    from brachium.rl.progress import read_progress

    progress = read_progress(out)
    curve = []
    if "eval/success_rate" in progress:
        ok = np.isfinite(progress["eval/success_rate"])
        curve = [[int(s), float(r), float(w)] for s, r, w in zip(
            progress["time/total_timesteps"][ok], progress["eval/success_rate"][ok],
            progress.get("time/time_elapsed", np.full(len(ok), math.nan))[ok], strict=True)]
    episodes = progress.get("time/episodes")
    emit(benchmark="learning", env=env_id, algo=args.algo, seed=args.seed,
         teacher_ocp=args.teacher_ocp, ocp_time_s=ocp_time, train_wall_s=wall,
         timesteps=summary["timesteps"], hp=hp, env_options=options,
         behaviour_cloning=summary.get("behaviour_cloning"),
         training_episodes=float(np.nanmax(episodes)) if episodes is not None else None,
         eval_held_at_end_rate_100=metrics["success_rate"],
         eval_reached_rate_100=metrics["reached_rate"],
         final_error=stats.get("final_angle_error_deg") or stats.get("final_hand_error_m"),
         rms_tracking_error_m=stats.get("rms_tracking_error_m"),
         effort=stats.get("effort"), eval_wall_s=time.perf_counter() - t1,
         eval_curve_steps_success_walls=curve, out=str(out))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("throughput")
    p = sub.add_parser("learn")
    p.add_argument("--env", choices=sorted(ENVS), default="elbow")
    p.add_argument("--algo", default="ppo")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timesteps", type=int)
    p.add_argument("--teacher-ocp", type=int, default=0)
    p.add_argument("--hp", nargs="*", default=[])
    p.add_argument("--option", nargs="*", default=[])
    p.add_argument("--out")
    args = parser.parse_args(argv)
    emit(**machine_info())
    if args.command == "throughput":
        throughput()
    else:
        learn(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
