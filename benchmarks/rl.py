"""Reinforcement-learning benchmarks (brachium.rl), as JSON lines.

``python benchmarks/rl.py throughput``: environment steps per second (physics, observation and
reward; one step = control_dt / substep_dt = 10 RK4 substeps) of the single environment through
``gym.make`` (its wrappers included) and of the batched VecEnv at N = 256 (auto-resets
included), against the compiled physics call alone on the same rows, for the elbow and the
arm: interleaved rounds, medians of the rounds and of the per-round ratios.

``--myosuite-python PATH``: also MyoSuite's elbow (``myoElbowPose1D6MRandom-v0``, MuJoCo, 6
muscles) stepped through ``gym.make`` by that interpreter (a virtualenv with ``pip install
myosuite``, never brachium's own environment; MyoSuite is no dependency of brachium), in a
subprocess, rounds before and after brachium's elbow, and the ratio of the two single-env
rates.

``python benchmarks/rl.py learn --env elbow --algo ppo --seed 0 [--teacher-ocp M]
[--timesteps N] [--hp key=value ...] [--out DIR]``: one training run (``brachium.rl.train``),
then 100 deterministic episodes on random instances drawn with seed 12345
(``brachium.rl.evaluation``), with the wall time and the success rate. ``--teacher-ocp M`` solves
M reach OCPs (random start and target drawn with seed 777, ``hold`` 0.3 s so that the target
is held for the success dwell; cached beside the run directory in ``teachers-M/``) and
behaviour-clones the policy on their replay before training; the OCP time is reported
separately.

``python benchmarks/rl.py ddqn-target --seed 0 [--hp key=value ...] [--option key=value ...]
[--max-episodes 4500] [--random] [--out DIR]``: double DQN (``brachium.rl.train``, the
packaged ``ddqn.yml`` settings) on Noorani et al. 2025's task (``ElbowReach-v0``, reward
``noorani2025``, target 110°, ``increment`` actions, episodes of up to 1000 steps), stopped at the
first training episode after which 80 % of the last 100 training episodes succeeded (the
paper's criterion; the same window as SB3's ``rollout/success_rate``) or after
``--max-episodes``. One JSON line: the episode and transition at which the criterion was first
met (None if never), the best 100-episode rate and its episode, the wall time and the load
average before and after. ``--random``: the same run with ε = 1 throughout and no gradient step
(the uniform random policy), the baseline of the criterion.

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


def _rate(step: Any, seconds: float, per_call: int, min_calls: int = 1) -> tuple[float, float]:
    """Steps per second of ``step()`` (``per_call`` steps each) over ``seconds`` and at least
    ``min_calls`` calls (an episode's steps: every round then holds its share of resets): per
    second of wall time and per second of this process's CPU time (``time.process_time``; on
    a loaded machine the wall rate falls with the share of the core the process gets, the CPU
    rate much less, so it is the closer estimate of a quiet machine's rate)."""
    n, t0, c0 = 0, time.perf_counter(), time.process_time()
    while n < min_calls or time.perf_counter() - t0 < seconds:
        step()
        n += 1
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return n * per_call / wall, n * per_call / max(cpu, 1e-9)


def throughput(seconds: float = 1.0, repeats: int = 5, rows: int = 256,
               myosuite_python: str | None = None) -> None:
    """Steps per second of the elbow's and the arm's environments (:func:`env_throughput`),
    and with ``myosuite_python`` MyoSuite's elbow beside brachium's (:func:`myosuite_rate`)."""
    myo: list[list[float]] = []
    if myosuite_python:
        myo += myosuite_rate(myosuite_python, seconds, max(1, repeats // 2))
    single = {"elbow": env_throughput(ENVS["elbow"], seconds, repeats, rows)}
    if myosuite_python:
        myo += myosuite_rate(myosuite_python, seconds, max(1, repeats - repeats // 2))
        emit(benchmark="env_throughput", env=MYOSUITE_ELBOW, n_envs=1,
             interface="gym.make env.step (MyoSuite, subprocess)",
             steps_per_s=float(np.median([r[0] for r in myo])), rounds=[r[0] for r in myo],
             steps_per_cpu_s=float(np.median([r[1] for r in myo])))
    single["arm"] = env_throughput(ENVS["arm"], seconds, repeats, rows)
    if myosuite_python:
        wall, per_cpu = (float(np.median([r[i] for r in myo])) for i in (0, 1))
        for name, target in (("elbow", 18.0), ("arm", 7.0)):  # issue 17's targets
            emit(benchmark="env_throughput_ratio", env=ENVS[name], n_envs=1,
                 over=MYOSUITE_ELBOW, single_env_over_myosuite_elbow=single[name][0] / wall,
                 single_env_over_myosuite_elbow_cpu=single[name][1] / per_cpu, target=target)


#: MyoSuite's elbow pose task (MuJoCo, 6 muscles), beside brachium's elbow
MYOSUITE_ELBOW = "myoElbowPose1D6MRandom-v0"
_MYOSUITE_SCRIPT = """
import json, sys, time
import gymnasium as gym
import myosuite  # noqa: F401 - registers the environments
seconds, repeats, env_id = float(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
env = gym.make(env_id)
env.reset(seed=0)
env.action_space.seed(0)
actions = [env.action_space.sample() for _ in range(997)]
k = 0
def step():
    global k
    k += 1
    _, _, terminated, truncated, _ = env.step(actions[k % 997])
    if terminated or truncated:
        env.reset()
step()
rates = []
for _ in range(repeats):
    n, t0, c0 = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < seconds:
        step()
        n += 1
    rates.append([n / (time.perf_counter() - t0), n / (time.process_time() - c0)])
print(json.dumps(rates))
"""


def myosuite_rate(python: str, seconds: float, repeats: int) -> list[list[float]]:
    """Single-env steps per second of MyoSuite's elbow (``gym.make``, its wrappers, reset when
    an episode ends, random actions drawn once with seed 0), ``repeats`` rounds of
    ``seconds``, run by the interpreter ``python`` (which has MyoSuite installed): per round
    [per wall second, per CPU second]."""
    import subprocess

    out = subprocess.run([python, "-c", _MYOSUITE_SCRIPT, str(seconds), str(repeats),
                          MYOSUITE_ELBOW], capture_output=True, text=True, check=False,
                         timeout=600)
    if out.returncode != 0:
        raise SystemExit(f"--myosuite-python {python}: the MyoSuite run failed:\n"
                         f"{out.stderr[-2000:]}")
    return [[float(v) for v in r] for r in json.loads(out.stdout.strip().splitlines()[-1])]


def env_throughput(env_id: str, seconds: float, repeats: int, rows: int
                   ) -> tuple[float, float]:
    """Steps per second of the single env (``gym.make``, with its wrappers, reset when an
    episode ends), of the batched VecEnv at N = ``rows`` (auto-resets inside), and of the
    compiled physics call alone on N rows (:func:`brachium.rl.step.step_function` on
    ``CompiledRows``: the RK4 substeps, the running-cost quadrature, the outputs), measured in
    interleaved rounds of ``seconds`` [s] (the environments' rounds at least one episode long,
    or as many episodes as are drawn ahead at once where they are, so that each holds its share
    of resets); the medians of ``repeats`` rounds and of the
    per-round ratios VecEnv / compiled physics call (returns the single env's medians per wall
    and per CPU second). Where
    the batch has one compiled control step (``CompiledRows.evaluate``), also that kernel
    alone. Actions: random, drawn once from
    the action space with seed 0."""
    import gymnasium as gym

    import brachium.rl  # noqa: F401 - registers the environments
    from brachium.models.export import CompiledRows
    from brachium.rl import make_vec_env
    from brachium.rl.step import step_function

    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    single_actions = [env.action_space.sample() for _ in range(997)]
    venv = make_vec_env(env_id, rows, seed=0)
    venv.reset()
    venv.action_space.seed(0)
    vec_actions = [np.array([venv.action_space.sample() for _ in range(rows)])
                   for _ in range(101)]
    batch = venv.batch
    physics = CompiledRows(step_function(batch.task, batch.config.control_dt, batch.n_substeps,
                                         batch.outputs), rows)
    args = (batch.x.copy(), np.full((rows, batch.model.nu), 0.3),
            np.tile(batch.p0, (rows, 1)), batch.t.copy(), batch.c.copy(),
            batch.history[:, -1, :].copy())
    count = {"single": 0, "vec": 0, "done": 0}

    def single_step() -> None:
        count["single"] += 1
        _, _, terminated, truncated, _ = env.step(single_actions[count["single"] % 997])
        if terminated or truncated:
            env.reset()

    def vec_step() -> None:
        count["vec"] += 1
        count["done"] += int(np.count_nonzero(venv.step(vec_actions[count["vec"] % 101])[2]))

    def compiled_step() -> None:
        physics.rows(*args)

    one_row = env.unwrapped.batch.step_fn  # the single env's own kernel: one row, scalar code
    steps = [single_step, vec_step, compiled_step]
    rates: dict[str, list[float]] = {"single": [], "vec": [], "compiled": []}
    cpu: dict[str, list[float]] = {"single": [], "vec": [], "compiled": []}
    evaluate = getattr(batch.step_fn, "evaluate", None)  # the whole control step's kernel
    if evaluate is not None:
        steps += [evaluate, one_row.evaluate]
        rates["control"], cpu["control"] = [], []
        rates["control_one_row"], cpu["control_one_row"] = [], []
    for step in steps:  # warm-up
        step()
    resets = []
    # a round holds at least one episode of every row, or as many as are drawn ahead at once
    # (Batch.auto_reset_rows): its resets are then counted at their share
    episode = batch.n_steps
    single_cycle = episode * getattr(sys.modules.get("brachium.rl.env"), "LOOKAHEAD", 1)
    vec_cycle = episode * getattr(batch, "LOOKAHEAD", 1)

    def measure(name: str, step: Any, per_call: int, min_calls: int = 1) -> None:
        wall, per_cpu = _rate(step, seconds, per_call, min_calls)
        rates[name].append(wall)
        cpu[name].append(per_cpu)

    for _ in range(repeats):
        measure("single", single_step, 1, single_cycle)
        done, calls = count["done"], count["vec"]
        measure("vec", vec_step, rows, vec_cycle)
        resets.append((count["done"] - done) / (count["vec"] - calls))
        measure("compiled", compiled_step, rows)
        if evaluate is not None:
            measure("control", evaluate, rows)
            measure("control_one_row", one_row.evaluate, 1)
    ratios = [v / c for v, c in zip(rates["vec"], rates["compiled"], strict=True)]
    cpu_ratios = [v / c for v, c in zip(cpu["vec"], cpu["compiled"], strict=True)]

    def emit_rate(name: str, **fields: Any) -> None:
        emit(benchmark="env_throughput", env=env_id, **fields,
             steps_per_s=float(np.median(rates[name])), rounds=rates[name],
             steps_per_cpu_s=float(np.median(cpu[name])))

    emit_rate("single", n_envs=1, interface="gym.make env.step",
              substeps_per_step=batch.n_substeps)
    emit_rate("vec", n_envs=rows, interface="VecEnv.step", resets_per_step=float(np.median(resets)))
    emit_rate("compiled", n_envs=rows, interface="compiled physics call only")
    if evaluate is not None:
        emit_rate("control", n_envs=rows,
                  interface="compiled control step only (physics, reward, observation)")
        emit_rate("control_one_row", n_envs=1,
                  interface="compiled control step only, one row (the single env's bound)")
        single_share = [s / c for s, c in zip(cpu["single"], cpu["control_one_row"],
                                              strict=True)]
        emit(benchmark="env_throughput_ratio", env=env_id, n_envs=1,
             single_env_over_its_compiled_step_cpu=float(np.median(single_share)))
    emit(benchmark="env_throughput_ratio", env=env_id, n_envs=rows,
         vec_env_over_compiled_call=float(np.median(ratios)), rounds=ratios,
         vec_env_over_compiled_call_cpu=float(np.median(cpu_ratios)))
    return float(np.median(rates["single"])), float(np.median(cpu["single"]))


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


def target_rate_callback(rate: float, window: int, max_episodes: int) -> Any:
    """An SB3 callback that stops training at the first finished episode after which the
    last ``window`` training episodes succeeded at least ``rate`` of the time, or after
    ``max_episodes`` episodes; it records every episode's window rate (``curve``) and the
    episode and transition at which the criterion was met (``reached``)."""
    from collections import deque

    from stable_baselines3.common.callbacks import BaseCallback

    class TargetRate(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.window: deque[float] = deque(maxlen=window)
            self.episodes = 0
            self.curve: list[tuple[int, int, float]] = []
            self.reached: dict[str, Any] | None = None
            self.started = time.perf_counter()

        def _on_step(self) -> bool:
            for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
                if not done:
                    continue
                self.episodes += 1
                self.window.append(float(bool(info.get("is_success", False))))
                if len(self.window) < window:
                    continue
                current = float(np.mean(self.window))
                self.curve.append((self.episodes, int(self.num_timesteps), current))
                if current >= rate and self.reached is None:
                    self.reached = {"episode": self.episodes, "timesteps": self.num_timesteps,
                                    "wall_s": time.perf_counter() - self.started}
            return self.reached is None and self.episodes < max_episodes

    return TargetRate()


def ddqn_target(args: argparse.Namespace) -> None:
    """Double DQN on Noorani et al. 2025's task until their criterion is met (module docs)."""
    import os

    import torch

    torch.set_num_threads(1)
    from brachium.cli.args import key_values
    from brachium.rl import train
    from brachium.rl.agents import parse_value

    hp = key_values(args.hp, "--hp", parse_value)
    if args.random:  # ε = 1 throughout, no gradient step: the uniform random policy
        hp.update(exploration_initial_eps=1.0, exploration_decay=1.0,
                  learning_starts=10**9)
    options = {"reward": "noorani2025", "target_deg": 110.0,
               **key_values(args.option, "--option", parse_value)}
    out = Path(args.out or tempfile.mkdtemp(prefix="brachium-ddqn-"))
    stop = target_rate_callback(args.rate, args.window, args.max_episodes)
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    train("brachium/ElbowReach-v0", algo="ddqn", out=out, timesteps=args.timesteps,
          seed=args.seed, hp=hp, progress=False, callback=stop, **options)
    wall = time.perf_counter() - t0
    curve = np.array(stop.curve) if stop.curve else np.zeros((0, 3))
    best = int(np.argmax(curve[:, 2])) if len(curve) else None
    emit(benchmark="ddqn_target", seed=args.seed, random_policy=args.random, hp=hp,
         env_options=options, rate=args.rate, window=args.window,
         max_episodes=args.max_episodes, reached=stop.reached, episodes=stop.episodes,
         timesteps=int(stop.num_timesteps), train_wall_s=wall,
         best_rate=None if best is None else float(curve[best, 2]),
         best_episode=None if best is None else int(curve[best, 0]),
         rate_every_100_episodes=[[int(e), round(float(r), 3)] for e, _, r in curve
                                  if int(e) % 100 == 0],
         load_before=load_before, load_after=os.getloadavg(), out=str(out))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("throughput")
    t.add_argument("--myosuite-python", help="an interpreter with MyoSuite installed (its own "
                   "virtualenv): also measure MyoSuite's elbow in a subprocess")
    p = sub.add_parser("learn")
    p.add_argument("--env", choices=sorted(ENVS), default="elbow")
    p.add_argument("--algo", default="ppo")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timesteps", type=int)
    p.add_argument("--teacher-ocp", type=int, default=0)
    p.add_argument("--hp", nargs="*", default=[])
    p.add_argument("--option", nargs="*", default=[])
    p.add_argument("--out")
    d = sub.add_parser("ddqn-target")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--timesteps", type=int, default=10_000_000,
                   help="upper bound; the criterion or --max-episodes stops the run first")
    d.add_argument("--max-episodes", type=int, default=4500)
    d.add_argument("--rate", type=float, default=0.8)
    d.add_argument("--window", type=int, default=100)
    d.add_argument("--random", action="store_true",
                   help="the uniform random policy (ε = 1, no gradient step)")
    d.add_argument("--hp", nargs="*", default=[])
    d.add_argument("--option", nargs="*", default=[])
    d.add_argument("--out")
    args = parser.parse_args(argv)
    emit(**machine_info())
    if args.command == "throughput":
        throughput(myosuite_python=args.myosuite_python)
    elif args.command == "ddqn-target":
        ddqn_target(args)
    else:
        learn(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
