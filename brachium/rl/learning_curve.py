"""The learning curve of a training run: ``figures/learning_curve.png`` from ``progress.csv``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from brachium import plotting
from brachium.rl.progress import read_progress


def learning_curve_figure(out: str | Path, title: str = "") -> Path | None:
    """``out/figures/learning_curve.png``: mean training episode return and success rate [%]
    (training episodes and the deterministic evaluations) against timesteps, one line per
    attempt of the run (progress.csv's ``attempt``); None when the run has logged nothing
    yet."""
    data = read_progress(out)
    steps = data.get("time/total_timesteps")
    if steps is None:
        return None
    attempt = data.get("attempt", np.ones(len(steps)))
    fig, (ax1, ax2) = plotting.subplots(2, 1, figsize=(7, 6), sharex=True)
    curves = ((ax1, "rollout/ep_rew_mean", "training episodes", 1.0),
              (ax1, "eval/mean_reward", "deterministic evaluation", 1.0),
              (ax2, "rollout/success_rate", "training episodes", 100.0),
              (ax2, "eval/success_rate", "deterministic evaluation", 100.0))
    for k, (ax, key, label, scale) in enumerate(curves):
        if key not in data or not np.any(np.isfinite(data[key])):
            continue
        for i, a in enumerate(np.unique(attempt[np.isfinite(attempt)])):
            # one line per attempt: a resumed attempt starts again from its checkpoint
            ok = np.isfinite(data[key]) & (attempt == a)
            ax.plot(steps[ok], scale * data[key][ok], ".-" if "eval" in key else "-",
                    color=f"C{k % 2}", label=label if i == 0 else None)
    ax1.set(ylabel="episode return", title=title or "learning curve")
    ax2.set(xlabel="timesteps", ylabel="success [%]", ylim=(-2, 102))
    for ax in (ax1, ax2):
        if ax.get_legend_handles_labels()[1]:  # no finished episode yet: no line, no legend
            ax.legend()
    return plotting.save(fig, Path(out) / "figures" / "learning_curve.png")


__all__ = ["learning_curve_figure"]
