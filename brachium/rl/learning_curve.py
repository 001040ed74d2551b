"""The learning curve of a training run: ``figures/learning_curve.png`` from ``progress.csv``;
and of several seeds of one setting (``brachium train --seeds``): the median across the seeds
with the band between their quartiles (Agarwal et al. 2021 ask for the spread across runs, not
one run's curve)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from brachium import plotting
from brachium.rl.progress import read_progress

#: the curves of a learning-curve figure: (axis row, progress.csv column, label, scale): the
#: episode return (row 0) and the success rate in % (row 1), of the training episodes and of
#: the deterministic evaluations
CURVES = ((0, "rollout/ep_rew_mean", "training episodes", 1.0),
          (0, "eval/mean_reward", "deterministic evaluation", 1.0),
          (1, "rollout/success_rate", "training episodes", 100.0),
          (1, "eval/success_rate", "deterministic evaluation", 100.0))


def _finish(ax1: Any, ax2: Any, title: str, **legend: Any) -> None:
    """The axes' labels, title and legends (none on an axis without a line)."""
    ax1.set(ylabel="episode return", title=title)
    ax2.set(xlabel="timesteps", ylabel="success [%]", ylim=(-2, 102))
    for ax in (ax1, ax2):
        if ax.get_legend_handles_labels()[1]:  # no finished episode yet: no line, no legend
            ax.legend(**legend)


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
    curves = [((ax1, ax2)[row], *rest) for row, *rest in CURVES]
    for k, (ax, key, label, scale) in enumerate(curves):
        if key not in data or not np.any(np.isfinite(data[key])):
            continue
        for i, a in enumerate(np.unique(attempt[np.isfinite(attempt)])):
            # one line per attempt: a resumed attempt starts again from its checkpoint
            ok = np.isfinite(data[key]) & (attempt == a)
            ax.plot(steps[ok], scale * data[key][ok], ".-" if "eval" in key else "-",
                    color=f"C{k % 2}", label=label if i == 0 else None)
    _finish(ax1, ax2, title or "learning curve")
    return plotting.save(fig, Path(out) / "figures" / "learning_curve.png")


def _last_per_step(steps: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The finite ``values`` against ``steps``, sorted, a step logged twice (an attempt that
    resumed from an earlier checkpoint) taking its last value."""
    ok = np.isfinite(steps) & np.isfinite(values)
    latest: dict[float, float] = {}
    for x, y in zip(steps[ok].tolist(), values[ok].tolist(), strict=True):
        latest[x] = y
    xs = np.array(sorted(latest))
    return xs, np.array([latest[x] for x in xs.tolist()])


def across_seeds(curves: Mapping[str, tuple[np.ndarray, np.ndarray]], points: int = 50
                 ) -> dict[str, np.ndarray]:
    """The curves of several seeds (``label -> (timesteps, values)``) on one grid: ``points``
    timesteps from the latest first point to the earliest last one (where every seed has
    logged), each seed linearly interpolated there; ``timesteps``, ``median``, ``q25`` and
    ``q75`` across the seeds (numpy's linear percentiles), and ``seeds`` (seeds, points).
    Empty when fewer than one seed has two points or the ranges do not overlap."""
    kept = [(np.asarray(x, float), np.asarray(y, float)) for x, y in curves.values()
            if len(x) >= 2]
    if not kept:
        return {}
    start, stop = max(x[0] for x, _ in kept), min(x[-1] for x, _ in kept)
    if not stop > start:
        return {}
    grid = np.linspace(start, stop, points)
    values = np.array([np.interp(grid, x, y) for x, y in kept])
    return {"timesteps": grid, "median": np.median(values, 0),
            "q25": np.percentile(values, 25, 0), "q75": np.percentile(values, 75, 0),
            "seeds": values}


def seeds_learning_curve_figure(runs: Mapping[str, str | Path], path: str | Path,
                                title: str = "", metadata: Mapping[str, str] | None = None
                                ) -> Path | None:
    """The learning curve of several seeds' runs (``label -> run directory``) as the PNG
    ``path`` (with ``metadata`` in its text chunks):
    per curve of :func:`learning_curve_figure` (episode return and success [%], of the
    training episodes and of the deterministic evaluations), the median across the seeds as a
    line and the band between their quartiles, each seed a thin line (:func:`across_seeds`).
    None when no seed has logged two points of any curve yet."""
    data = {label: read_progress(run) for label, run in runs.items()}
    fig, (ax1, ax2) = plotting.subplots(2, 1, figsize=(7, 6), sharex=True)
    curves = [((ax1, ax2)[row], *rest) for row, *rest in CURVES]
    drawn = False
    for k, (ax, key, label, scale) in enumerate(curves):
        per_seed = {name: _last_per_step(d["time/total_timesteps"], d[key])
                    for name, d in data.items() if key in d and "time/total_timesteps" in d}
        band = across_seeds(per_seed)
        if not band:
            continue
        colour = f"C{k % 2}"
        for row in band["seeds"]:
            ax.plot(band["timesteps"], scale * row, color=colour, lw=0.5, alpha=0.4)
        ax.fill_between(band["timesteps"], scale * band["q25"], scale * band["q75"],
                        color=colour, alpha=0.25)
        ax.plot(band["timesteps"], scale * band["median"], color=colour, lw=2,
                label=f"{label}: median of {len(band['seeds'])} seeds, quartile band")
        drawn = True
    if not drawn:
        return None
    _finish(ax1, ax2, title or "learning curve across seeds", fontsize=8)
    return plotting.save(fig, path, metadata=metadata)


__all__ = ["across_seeds", "learning_curve_figure", "seeds_learning_curve_figure"]
