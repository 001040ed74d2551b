"""Benchmarks of the analytic-policy-gradient learner (brachium.rl.apg), as JSON lines.

``python benchmarks/apg.py throughput [--env elbow] [--batch 64]``: episode-gradients per
second of the compiled closed loop (full horizon, batch 64), and the cost of one gradient
relative to one forward rollout of the same batch.

``python benchmarks/apg.py horizon [--env elbow]``: the norm of the loss gradient against the
horizon H (control steps; the loss of the first H steps with the terminal term at H), at the
initial parameters and at a trained run's (``--run DIR``), averaged over 4 batches: whether
full-horizon gradients explode (the reason for SHAC's short windows, Xu et al. 2022).

``python benchmarks/apg.py learn [--env elbow] [--seed 0] [--hp key=value ...] [--out DIR]
[--ocp-instances N [--ocp-dir DIR]]``: one training run (``brachium.rl.train(algo="apg")``), then
``brachium.rl.evaluation.evaluate`` on 100 unseen instances (seed 12345, the scoring path:
held at the end), and with ``--ocp-instances N`` the objective ratio to the per-instance OCP on
the first N of them (``brachium.compare.compare``, Hermite–Simpson, 100 intervals).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from benchmark_common import emit, machine_info

ENVS = {"elbow": "brachium/ElbowReach-v0", "arm": "brachium/ArmReach-v0",
        "circle": "brachium/ArmCircle-v0"}


def _w(loop) -> np.ndarray:
    """The loss functions' w_T input: the loop's terminal weight."""
    return np.atleast_1d(loop.weights.terminal)


def _loop(env: str, hidden: tuple[int, ...] = (32, 32)):
    from brachium.rl import ENVIRONMENTS
    from brachium.rl.apg.graph import ClosedLoop
    from brachium.rl.config import make_config

    fam, defaults = ENVIRONMENTS[ENVS[env]]
    return ClosedLoop(make_config(fam, **defaults), hidden)


def throughput(args: argparse.Namespace) -> None:
    """Episode-gradients per second and the gradient / forward cost ratio."""
    from brachium.rl.apg.policy import initial_parameters

    loop = _loop(args.env)
    n = args.batch
    t0 = time.perf_counter()
    fwd, grad = loop.compiled("forward", n), loop.compiled("gradient", n)
    compile_s = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    theta = initial_parameters(loop.arch, rng)
    x0, c = loop.instances(loop.sample(rng, n))
    timings = {}
    for name, f in (("forward", fwd), ("gradient", grad)):
        f.rows(theta, x0, c, _w(loop))
        calls, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < args.seconds or calls < 3:
            f.rows(theta, x0, c, _w(loop))
            calls += 1
        timings[name] = (time.perf_counter() - t0) / calls
    emit(benchmark="apg_throughput", env=ENVS[args.env], batch=n, hidden=list(loop.arch.hidden),
         n_params=loop.arch.n_params, steps=loop.n_steps, substeps=loop.n_substeps,
         backend=grad.backend, compile_s=compile_s, forward_s=timings["forward"],
         gradient_s=timings["gradient"],
         episode_gradients_per_s=n / timings["gradient"],
         episodes_per_s_forward=n / timings["forward"],
         gradient_over_forward=timings["gradient"] / timings["forward"])


def horizon(args: argparse.Namespace) -> None:
    """Gradient norm against the horizon, at the initial and a trained policy."""
    from brachium.rl.apg.policy import initial_parameters

    loop = _loop(args.env)
    thetas = {"initial": initial_parameters(loop.arch, np.random.default_rng(0))}
    if args.run:
        with np.load(Path(args.run) / "policy.npz") as data:
            thetas["trained"] = data["theta"].copy()
    n = 16
    batches = [loop.instances(loop.sample(np.random.default_rng(100 + i), n)) for i in range(4)]
    for h in (5, 10, 25, 50, 100):
        if h > loop.n_steps:
            continue
        grad = loop.compiled("gradient", n, horizon=None if h == loop.n_steps else h)
        for label, theta in thetas.items():
            norms, losses = [], []
            for x0, c in batches:
                loss, g = grad.rows(theta, x0, c, _w(loop))
                norms.append(float(np.linalg.norm(g)))
                losses.append(float(loss.ravel()[0]))
            gs = [grad.rows(theta, x0, c, _w(loop))[1].ravel() for x0, c in batches]
            mean_g = np.mean(gs, axis=0)
            spread = float(np.mean([np.linalg.norm(g - mean_g) for g in gs]))
            emit(benchmark="apg_gradient_horizon", env=ENVS[args.env], policy=label,
                 horizon_steps=h, horizon_s=h * loop.dt, grad_norm_mean=float(np.mean(norms)),
                 grad_norm_max=float(np.max(norms)), between_batch_spread=spread,
                 loss_mean=float(np.mean(losses)))


def learn(args: argparse.Namespace) -> None:
    """One training run, its evaluation and (optionally) the OCP ratio."""
    from brachium.cli.args import key_values
    from brachium.rl import evaluate, train
    from brachium.rl.agents import parse_value

    hp = key_values(args.hp, "--hp", parse_value)
    out = Path(args.out or tempfile.mkdtemp(prefix="brachium-apg-"))
    t0 = time.perf_counter()
    train(ENVS[args.env], algo="apg", out=out, seed=args.seed, hp=hp, progress=False)
    wall = time.perf_counter() - t0
    config = json.loads((out / "config.json").read_text())
    metrics = evaluate(out, episodes=100, seed=12345, out=out / "evaluation")
    stats = metrics["metrics"]
    record = dict(benchmark="apg_learn", env=ENVS[args.env], seed=args.seed, hp=hp,
                  run=str(out), train_wall_s=wall,
                  session_wall_s=config["status"]["wall_time_s"],
                  compile_s=config["status"].get("compile_time_s"),
                  iterations=config["n_iterations"],
                  episodes=config["n_iterations"] * config["hyperparameters"]["batch_size"],
                  held_rate=metrics["success_rate"], reached_rate=metrics["reached_rate"],
                  objective_median=stats["objective"]["median"],
                  final_error_deg_median=stats.get("final_angle_error_deg", {}).get("median"))
    if args.ocp_instances:
        from brachium.compare import compare

        t1 = time.perf_counter()
        comparison = compare("reach" if args.env == "elbow" else
                             {"arm": "point-to-point", "circle": "circle"}[args.env],
                             out, args.ocp_dir, instances=args.ocp_instances, seed=12345,
                             out=out / "compare", progress=False)
        from brachium.tasks.metrics import ratio

        ratios = [ratio(s.candidate["objective"], s.reference["objective"])
                  for s in comparison.scores]
        record.update(compare_s=time.perf_counter() - t1, compare=str(out / "compare"),
                      ocp_instances=len(ratios),
                      objective_ratio_median=float(np.nanmedian(ratios)),
                      objective_ratios=ratios,
                      ratio_of_means=comparison.summary()["objective"]["ratio"],
                      gap=comparison.gap(),
                      held_on_compared=float(np.mean([s.candidate.get("success", 0)
                                                      for s in comparison.scores])))
    emit(**record)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    for name in ("throughput", "horizon", "learn"):
        p = sub.add_parser(name)
        p.add_argument("--env", default="elbow", choices=list(ENVS))
        if name == "throughput":
            p.add_argument("--batch", type=int, default=64)
            p.add_argument("--seconds", type=float, default=5.0)
        if name == "horizon":
            p.add_argument("--run", default=None)
        if name == "learn":
            p.add_argument("--seed", type=int, default=0)
            p.add_argument("--hp", nargs="*", default=[])
            p.add_argument("--out", default=None)
            p.add_argument("--ocp-instances", type=int, default=0)
            p.add_argument("--ocp-dir", default=None,
                           help="stored OCP solutions to reuse (a previous run's compare/)")
    args = parser.parse_args(argv)
    emit(**machine_info())
    {"throughput": throughput, "horizon": horizon, "learn": learn}[args.what](args)


if __name__ == "__main__":
    main(sys.argv[1:])
