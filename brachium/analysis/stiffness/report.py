"""The experiment as Markdown tables (``table.md``)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any


def stiffness_table(summary: Mapping[str, Any]) -> str:
    """Markdown tables like the paper's Table III, one per posture (N/m), from the JSON form
    (:meth:`~brachium.analysis.stiffness.results.StiffnessExperiment.to_json`)."""
    lines = []
    for label, res in summary["postures"].items():
        th = res["theta_deg"]
        lines += [f"## {label} (shoulder {th[0]:g}°, elbow {th[1]:g}°)", "",
                  "| Force [N] | K_xx | K_xy | K_yx | K_yy | R² | orientation [°] | shape | "
                  "area [N²/m²] | excluded |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        rows = [(f"{lv['force']:g}", lv["K"], lv["R2"], lv, "yes" if lv["excluded"] else "")
                for lv in res["levels"]]
        rows.append(("analytic (static)", res["analytic"]["K"], math.nan, res["analytic"], ""))
        rows.append(("linearised, same protocol", res["linear_dynamic"]["K"], math.nan,
                     res["linear_dynamic"], ""))
        for name, K, r2, el, exc in rows:
            r2s = "" if not math.isfinite(r2) else f"{r2:.3f}"
            lines.append(
                f"| {name} | {K[0][0]:.1f} | {K[0][1]:.1f} | {K[1][0]:.1f} | {K[1][1]:.1f} | "
                f"{r2s} | {el['orientation_deg']:.1f} | {el['shape']:.3f} | {el['area']:.4g} | "
                f"{exc} |"
            )
        hold = res["hold"]
        acts = ", ".join(f"{k} {v:.3f}" for k, v in hold["controls"].items())
        lines += ["", f"Controls: {acts}. Drift over {hold['drift_duration_s']:g} s: "
                  f"{hold['drift_hand_m']:.2e} m.", ""]
    for label, res in summary.get("failed", {}).items():
        lines += [f"## {label}: not held", "", res["error"], ""]
    return "\n".join(lines)
