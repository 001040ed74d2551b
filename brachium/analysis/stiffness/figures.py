"""Figures of the stiffness experiment (:mod:`brachium.plotting`): raw hand displacements and
ellipses."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from brachium.analysis.stiffness.ellipse import ellipse_points
from brachium.analysis.stiffness.results import StiffnessExperiment


def stiffness_figures(experiment: StiffnessExperiment,
                      save: Callable[[str, Any], Path]) -> list[Path]:
    """One figure per held posture: (left) hand displacement paths per force level, (right)
    stiffness ellipses per force level with the analytic (static) and linearised-protocol
    ellipses. ``save(name, figure)`` writes and closes each figure (e.g.
    :meth:`brachium.runs.RunDirectory.save_figure`); the names are
    ``stiffness_<posture>``."""
    from matplotlib import colormaps

    from brachium import plotting

    paths = []
    for label, res in experiment.postures.items():
        raw = res.perturbations
        fig, (ax1, ax2) = plotting.subplots(1, 2, figsize=(11, 5))
        colours = colormaps["viridis"](np.linspace(0, 0.9, len(res.levels)))
        for i, (lv, c) in enumerate(zip(res.levels, colours, strict=True)):
            tag = f"{lv.force:g} N" + (" (excluded)" if lv.excluded else "")
            for j in range(raw.path.shape[1]):
                ax1.plot(1e3 * raw.path[i, j, :, 0], 1e3 * raw.path[i, j, :, 1], color=c,
                         lw=0.8, label=tag if j == 0 else None)
            ax1.plot(1e3 * raw.dx[i, :, 0], 1e3 * raw.dx[i, :, 1], "o", color=c, ms=3)
            pts = ellipse_points(lv.K)
            ax2.plot(pts[:, 0], pts[:, 1], color=c, ls="--" if lv.excluded else "-",
                     label=f"{tag}, R² {lv.R2:.2f}")
        for K, style, name in ((res.analytic.K, "k-", "analytic static"),
                               (res.linear_dynamic, "k:", "linearised, same protocol")):
            pts = ellipse_points(K)
            ax2.plot(pts[:, 0], pts[:, 1], style, lw=1.5, label=name)
        ax1.set(xlabel="dx [mm]", ylabel="dy [mm]", title=f"{label}: hand displacement")
        ax2.set(xlabel="F_x [N/m]", ylabel="F_y [N/m]", title=f"{label}: stiffness ellipses")
        for ax in (ax1, ax2):
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
        paths.append(save(f"stiffness_{label}", fig))
    return paths
