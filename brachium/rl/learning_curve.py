"""The learning curve of a training run: ``figures/learning_curve.png`` from ``progress.csv``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from brachium import plotting
from brachium.rl.progress import read_progress


def learning_curve_figure(out: str | Path, title: str = "") -> Path | None:
    """``out/figures/learning_curve.png``: mean training episode return and success rate [%]
    (training episodes and the deterministic evaluations) against timesteps; None when the run
    has logged nothing yet."""
    data = read_progress(out)
    steps = data.get("time/total_timesteps")
    if steps is None:
        return None
    fig, (ax1, ax2) = plotting.subplots(2, 1, figsize=(7, 6), sharex=True)
    for key, label in (("rollout/ep_rew_mean", "training episodes"),
                       ("eval/mean_reward", "deterministic evaluation")):
        if key in data and np.any(np.isfinite(data[key])):
            ok = np.isfinite(data[key])
            ax1.plot(steps[ok], data[key][ok], ".-" if "eval" in key else "-", label=label)
    ax1.set(ylabel="episode return", title=title or "learning curve")
    ax1.legend()
    for key, label in (("rollout/success_rate", "training episodes"),
                       ("eval/success_rate", "deterministic evaluation")):
        if key in data and np.any(np.isfinite(data[key])):
            ok = np.isfinite(data[key])
            ax2.plot(steps[ok], 100 * data[key][ok], ".-" if "eval" in key else "-",
                     label=label)
    ax2.set(xlabel="timesteps", ylabel="success [%]", ylim=(-2, 102))
    ax2.legend()
    return plotting.save(fig, Path(out) / "figures" / "learning_curve.png")


__all__ = ["learning_curve_figure"]
