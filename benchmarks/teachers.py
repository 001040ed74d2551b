"""Transitions to 90 % held at the end, with and without a teacher (issue 19), as JSON lines.

``python benchmarks/teachers.py train ENV --algo ppo --seed S --out RUN [--init-from APG_RUN]
[--timesteps N] [--hp k=v ...] [--option k=v ...] [--every N] [--episodes E]``: the arguments of
``brachium train`` (parsed and checked by its own parser); the run trains with
:class:`brachium.rl.held_curve.HeldCurve`, the held rate at the end of the current
deterministic policy on ``E`` (100) instances drawn with seed 12345 (those of ``brachium
evaluate RUN --episodes 100 --seed 12345``) every ``N`` transitions, before the first update
and after the last. The curve goes to ``RUN/held_curve.json``; the record gives the
transitions to 90 % held (first, and from which on it stays), the run's wall and CPU seconds
(this process's, evaluations included, and the evaluations' own wall seconds) and the load
average before and after. ``--algo apg`` takes no callback: its own periodic evaluation is
held at the end (``eval/success_rate`` on ``n_eval_episodes`` instances drawn with seed +
10 000, every ``eval_freq`` iterations; give ``--hp eval_freq=K n_eval_episodes=100``), read
from its ``progress.csv`` with ``time/total_timesteps`` = iterations × batch × steps (the
episodes it simulated and differentiated through).

Torch uses one thread, as in ``benchmarks/learners.py``.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from pathlib import Path

from benchmark_common import emit, machine_info

LEVEL = 0.9


def _apg_curve(run: Path) -> list[dict[str, float]]:
    from brachium.rl.progress import read_progress

    data = read_progress(run)
    steps, held = data["time/total_timesteps"], data["eval/success_rate"]
    wall = data["time/time_elapsed"]
    return [{"timesteps": int(s), "held": float(h), "wall_s": float(w)}
            for s, h, w in zip(steps, held, wall, strict=True) if h == h]


def train(argv: list[str]) -> None:
    import torch

    from brachium.atomic import write_json
    from brachium.cli.train import add_train_arguments, train_options
    from brachium.rl.held_curve import HeldCurve, transitions_to
    from brachium.rl.training import plan
    from brachium.rl.training import train as train_run

    torch.set_num_threads(1)
    parser = argparse.ArgumentParser(prog="teachers.py train")
    add_train_arguments(parser)
    parser.add_argument("--every", type=int, default=20_000)
    parser.add_argument("--episodes", type=int, default=100)
    args = parser.parse_args(argv)
    kwargs = train_options(args)
    kwargs["progress"] = False
    out = kwargs.pop("out")
    load_before, cpu0, t0 = os.getloadavg(), time.process_time(), time.perf_counter()
    curve = None
    if args.algo != "apg":
        settings = {k: v for k, v in kwargs.items() if k != "progress"}
        run = plan(args.env, **settings)
        curve = HeldCurve(args.env, run["env_options"], episodes=args.episodes,
                          every=args.every)
        kwargs["callback"] = curve
    train_run(args.env, out=out, argv=["teachers.py", "train", *argv], **kwargs)
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    points = curve.points if curve is not None else _apg_curve(out)
    write_json(out / "held_curve.json", {"level": LEVEL, "points": points,
                                         "episodes": args.episodes if curve else None})
    emit(benchmark="teachers", env=args.env, algo=args.algo, seed=args.seed,
         init_from=str(args.init_from) if args.init_from else None, hp=args.hp,
         option=args.option, out=str(out), wall_s=wall, cpu_s=cpu,
         eval_wall_s=sum(p.get("eval_s", 0.0) for p in points),
         final_timesteps=points[-1]["timesteps"], start_held=points[0]["held"],
         final_held=points[-1]["held"], to_90=transitions_to(points, LEVEL),
         n_points=len(points), load_before=load_before, load_after=os.getloadavg())


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] != "train":
        print(__doc__, file=sys.stderr)
        return 2
    emit(**machine_info(git=os.popen("git rev-parse --short HEAD").read().strip()))
    from brachium import interrupts

    try:
        with interrupts.handling_interrupts():  # SIGTERM: the run saved and marked interrupted
            train(argv[1:])
    except KeyboardInterrupt as error:
        print(f"teachers.py: interrupted; the run is marked so and resumes ({error})",
              file=sys.stderr)
        return interrupts.exit_code(getattr(error, "signum", None) or signal.SIGINT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
