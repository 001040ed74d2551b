"""Figures of the stiffness experiment (matplotlib, Agg): raw hand displacements and ellipses."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np


def _ellipse_points(K: np.ndarray, n: int = 200) -> np.ndarray:
    """Paper eq. 3: ``K [cos t, sin t]`` for t in [0, 2π] (N/m per unit displacement)."""
    t = np.linspace(0.0, 2 * np.pi, n)
    return (np.asarray(K) @ np.vstack([np.cos(t), np.sin(t)])).T


def stiffness_figures(summary: Mapping[str, Any], out_dir: str | Path) -> list[Path]:
    """One figure per posture: (left) hand displacement paths per force level, (right) stiffness
    ellipses per force level with the analytic (static) and linearised-protocol ellipses.
    Needs the ``_raw`` perturbations that :func:`run_stiffness` keeps in memory."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for label, res in summary["postures"].items():
        raw = res.get("_raw")
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 5))
        colours = plt.cm.viridis(np.linspace(0, 0.9, len(res["levels"])))
        for i, (lv, c) in enumerate(zip(res["levels"], colours, strict=True)):
            tag = f"{lv['force']:g} N" + (" (excluded)" if lv["excluded"] else "")
            if raw is not None:
                for j in range(raw.path.shape[1]):
                    ax1.plot(1e3 * raw.path[i, j, :, 0], 1e3 * raw.path[i, j, :, 1], color=c,
                             lw=0.8, label=tag if j == 0 else None)
                ax1.plot(1e3 * raw.dx[i, :, 0], 1e3 * raw.dx[i, :, 1], "o", color=c, ms=3)
            pts = _ellipse_points(np.array(lv["K"]))
            ax2.plot(pts[:, 0], pts[:, 1], color=c, ls="--" if lv["excluded"] else "-",
                     label=f"{tag}, R² {lv['R2']:.2f}")
        for key, style, name in (("analytic", "k-", "analytic static"),
                                 ("linear_dynamic", "k:", "linearised, same protocol")):
            pts = _ellipse_points(np.array(res[key]["K"]))
            ax2.plot(pts[:, 0], pts[:, 1], style, lw=1.5, label=name)
        ax1.set(xlabel="dx [mm]", ylabel="dy [mm]", title=f"{label}: hand displacement")
        ax2.set(xlabel="F_x [N/m]", ylabel="F_y [N/m]", title=f"{label}: stiffness ellipses")
        for ax in (ax1, ax2):
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
        fig.tight_layout()
        path = out / f"stiffness_{label}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths
