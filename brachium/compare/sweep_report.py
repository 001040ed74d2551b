"""The report of an exoskeleton sweep: heatmaps against gain and delay (Ko et al. 2018,
Figs. 8–11: metabolic cost, peak fibre strain, mean activation, tracking error) and a paragraph
answering Ko et al. 2018's question: does a shoulder or an elbow exoskeleton lower the
metabolic cost more, at which gain and delay?"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from brachium import plotting
from brachium.compare.document import Document
from brachium.runs import RunDirectory

#: the metrics drawn as heatmaps (key, title, unit, scale for display)
HEATMAPS = (
    ("metabolic_cost_w_per_kg", "metabolic cost (Alexander)", "W/kg", 1.0),
    ("peak_fibre_strain", "peak fibre strain", "%", 100.0),
    ("mean_activation", "mean activation", "-", 1.0),
    ("rms_tracking_error_m", "RMS tracking error", "mm", 1000.0),
    ("final_angle_error_deg", "final angle error", "deg", 1.0),
)
#: Ko et al. 2018's reported range of the lowest metabolic cost [W/kg] (RL policies, Lan 2008 arm)
PAPER_W_PER_KG = {"shoulder": (0.19, 0.21), "elbow": (0.26, 0.30)}


def _ok(row: Mapping[str, Any]) -> bool:
    return row.get("status") == "ok"


def _value(row: Mapping[str, Any], key: str) -> float:
    value = row.get(key)
    return math.nan if value is None else float(value)


def heatmap(rows: Sequence[Mapping[str, Any]], key: str, title: str, unit: str,
            scale: float) -> Figure | None:
    """``key`` against gain (columns) and delay (rows), one panel per joint; failed points
    blank. None when no row has the metric."""
    if not any(row.get(key) is not None for row in rows):
        return None
    joints = list(dict.fromkeys(row["exo_joint"] for row in rows))
    fig, axes = plotting.subplots(1, len(joints), figsize=(4.6 * len(joints), 3.6),
                                  squeeze=False)
    fig.set_layout_engine("constrained")  # room for the shared colour bar
    values = [_value(r, key) * scale for r in rows if _ok(r)]
    finite = [v for v in values if math.isfinite(v)]
    vmin, vmax = (min(finite), max(finite)) if finite else (0.0, 1.0)
    image = None
    for ax, joint in zip(axes[0], joints, strict=True):
        mine = [r for r in rows if r["exo_joint"] == joint]
        gains = sorted({float(r["exo_gain"]) for r in mine})
        delays = sorted({float(r["exo_delay_s"]) for r in mine})
        grid = np.full((len(delays), len(gains)), np.nan)
        for r in mine:
            if _ok(r):
                grid[delays.index(float(r["exo_delay_s"])),
                     gains.index(float(r["exo_gain"]))] = _value(r, key) * scale
        image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis", vmin=vmin,
                          vmax=vmax)
        for i in range(len(delays)):
            for j in range(len(gains)):
                if math.isfinite(grid[i, j]):
                    ax.text(j, i, f"{grid[i, j]:.3g}", ha="center", va="center", fontsize=7,
                            color="white" if grid[i, j] < (vmin + vmax) / 2 else "black")
        ax.set_xticks(range(len(gains)), [f"{g:g}" for g in gains])
        ax.set_yticks(range(len(delays)), [f"{1000 * d:g}" for d in delays])
        ax.set_xlabel("exoskeleton gain [N m/rad]")
        ax.set_ylabel("delay [ms]")
        ax.set_title(f"{joint} exoskeleton")
    fig.suptitle(f"{title} [{unit}]")
    if image is not None:
        fig.colorbar(image, ax=axes[0].tolist(), shrink=0.85)
    return fig


def gain_curves(rows: Sequence[Mapping[str, Any]], key: str = "metabolic_cost_w_per_kg"
                ) -> Figure | None:
    """``key`` against gain, one line per joint and delay (Ko et al. 2018, Fig. 11 a, c)."""
    good = [r for r in rows if _ok(r) and r.get(key) is not None]
    if not good:
        return None
    fig, ax = plotting.subplots(figsize=(6.5, 3.8))
    styles = {"shoulder": "-", "elbow": "--"}
    delays = sorted({float(r["exo_delay_s"]) for r in good})
    for joint in dict.fromkeys(r["exo_joint"] for r in good):
        for k, delay in enumerate(delays):
            line = sorted((float(r["exo_gain"]), _value(r, key)) for r in good
                          if r["exo_joint"] == joint and float(r["exo_delay_s"]) == delay)
            if line:
                g, v = zip(*line, strict=True)
                ax.plot(g, v, styles.get(joint, "-"), color=f"C{k % 10}", marker="o", ms=3,
                        label=f"{joint}, {1000 * delay:g} ms")
    per = [r.get("metabolic_cost_per_muscle_w_per_kg") for r in good]
    n_muscles = round(_value(good[0], key) / per[0]) if per[0] else 1
    values = [_value(r, key) for r in good]
    low = min(min(values), n_muscles * min(lo for lo, _ in PAPER_W_PER_KG.values()))
    high = max(max(values), n_muscles * max(hi for _, hi in PAPER_W_PER_KG.values()))
    margin = 0.05 * (high - low)
    ax.set_ylim(low - margin, high + margin)
    for joint, (lo, hi) in PAPER_W_PER_KG.items():  # on the per-muscle scale
        ax.axhspan(n_muscles * lo, n_muscles * hi, alpha=0.12,
                   color="0.3" if joint == "shoulder" else "C3",
                   label=f"Ko et al. 2018, {joint} (right scale)")
    ax.set_xlabel("exoskeleton gain [N m/rad]")
    ax.set_ylabel("metabolic cost, all muscles [W/kg]")
    right = ax.twinx()
    right.set_ylim(*(v / n_muscles for v in ax.get_ylim()))
    right.set_ylabel(f"per muscle (÷ {n_muscles}) [W/kg]")
    ax.set_title("metabolic cost against gain; bands: Ko et al. 2018's minima per muscle")
    ax.legend(fontsize=7, ncol=2)
    return fig


def best_points(rows: Sequence[Mapping[str, Any]], key: str = "metabolic_cost_w_per_kg"
                ) -> dict[str, dict[str, Any]]:
    """Per joint: the converged point with the lowest ``key`` and its no-exoskeleton
    baseline (gain 0, smallest delay)."""
    out: dict[str, dict[str, Any]] = {}
    for joint in dict.fromkeys(r["exo_joint"] for r in rows):
        mine = [r for r in rows if r["exo_joint"] == joint and _ok(r)
                and math.isfinite(_value(r, key))]
        if not mine:
            continue
        best = min(mine, key=lambda r: _value(r, key))
        zero = [r for r in mine if float(r["exo_gain"]) == 0]
        base = min(zero, key=lambda r: float(r["exo_delay_s"])) if zero else None
        worst = max(mine, key=lambda r: _value(r, key))
        out[joint] = {"best": best, "baseline": base, "worst": worst}
    return out


def answer(rows: Sequence[Mapping[str, Any]]) -> str:
    """A paragraph stating which exoskeleton lowers the metabolic cost more, where, and how
    that compares with Ko et al. 2018's numbers."""
    key = "metabolic_cost_w_per_kg"
    best = best_points(rows, key)
    if not best:
        return "No point converged: there is no answer to report."
    parts = []
    for joint, info in best.items():
        b = info["best"]
        text = (f"the {joint} exoskeleton reaches its lowest metabolic cost, "
                f"{_value(b, key):.3f} W/kg, at gain {float(b['exo_gain']):g} N m/rad and "
                f"delay {1000 * float(b['exo_delay_s']):g} ms")
        if info["baseline"] is not None:
            base = _value(info["baseline"], key)
            text += (f" ({100 * (base - _value(b, key)) / base:.1f} % below the "
                     f"{base:.3f} W/kg without assistance)")
        parts.append(text)
    sentence = "On this grid " + "; ".join(parts) + "."
    if len(best) == 2:
        (j1, i1), (j2, i2) = best.items()
        lower, higher = (j1, j2) if _value(i1["best"], key) <= _value(i2["best"], key) \
            else (j2, j1)
        sentence += (f" The {lower} exoskeleton lowers the metabolic cost more "
                     f"({_value(best[lower]['best'], key):.3f} against "
                     f"{_value(best[higher]['best'], key):.3f} W/kg).")
    per_muscle = {j: info["best"].get("metabolic_cost_per_muscle_w_per_kg")
                  for j, info in best.items()}
    if all(v is not None for v in per_muscle.values()):
        sentence += (" Divided by the number of muscles (the mean over muscles, one reading of "
                     "Ko et al. 2018's 'averaged across all muscles'), the lowest costs are "
                     + " and ".join(f"{v:.3f} W/kg ({j})" for j, v in per_muscle.items())
                     + ".")
    sentence += (" Ko et al. 2018 report 0.19–0.21 W/kg with a shoulder exoskeleton against "
                 "0.26–0.30 W/kg with an elbow one (RL policies on the Lan 2008 arm).")
    return sentence


def _group_by_parameters(rows: Sequence[Mapping[str, Any]], names: Sequence[str]
                         ) -> dict[tuple[tuple[str, Any], ...], list[Mapping[str, Any]]]:
    groups: dict[tuple[tuple[str, Any], ...], list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(tuple((n, row.get(n)) for n in names), []).append(row)
    return groups


def write_sweep_report(run: RunDirectory, rows: Sequence[Mapping[str, Any]],
                       settings: Mapping[str, Any]) -> list[Path]:
    """Write ``figures/*.png``, ``report.md`` and ``report.html`` of a sweep into its run
    directory ``run`` (the grid read from its ``sweep.json``)."""
    grid = json.loads((run.path / "sweep.json").read_text()).get("grid", {}) \
        if run.exists("sweep.json") else {}
    param_names = sorted(grid.get("parameters", {}))
    doc = Document(f"Exoskeleton sweep: {settings.get('task')}")
    n_ok = sum(_ok(r) for r in rows)
    doc.paragraph(
        f"{len(rows)} points ({n_ok} converged, {len(rows) - n_ok} failed); task "
        f"{settings.get('task')} with options {settings.get('task_options') or 'default'}, "
        f"{settings.get('scheme')} with {settings.get('nodes')} intervals. Each point is the "
        "optimal control of the task (tracking and effort) with the exoskeleton "
        "τ = K (θ_ref(t) − θ(t − δ)) on one joint; the metrics are evaluated on the optimal "
        "trajectory (docs/compare.md defines them).")
    for params, group in _group_by_parameters(rows, param_names).items():
        suffix = "_".join(f"{n}{v:g}" for n, v in params if v is not None)
        label = ", ".join(f"{n} = {v:g}" for n, v in params if v is not None)
        doc.heading("Answer" + (f" ({label})" if label else ""))
        doc.paragraph(answer(group))
        best = best_points(group)
        table = []
        for joint, info in best.items():
            for what in ("baseline", "best", "worst"):
                r = info[what]
                if r is None:
                    continue
                table.append([f"{joint}: {what}", float(r["exo_gain"]),
                              1000 * float(r["exo_delay_s"]),
                              r.get("metabolic_cost_w_per_kg"),
                              r.get("metabolic_cost_per_muscle_w_per_kg"),
                              r.get(f"exo_work_{joint}_j"), r.get("umberger_cost_w_per_kg"),
                              r.get("mean_activation"),
                              None if r.get("peak_fibre_strain") is None
                              else 100 * r["peak_fibre_strain"],
                              None if r.get("rms_tracking_error_m") is None
                              else 1000 * r["rms_tracking_error_m"]])
        doc.table(["point", "gain [N m/rad]", "delay [ms]", "metabolic [W/kg]",
                   "per muscle [W/kg]", "exo work [J]", "Umberger [W/kg]", "mean activation",
                   "peak strain [%]", "RMS error [mm]"], table)
        curves = gain_curves(group)
        if curves is not None:
            doc.figure("metabolic_vs_gain" + (f"_{suffix}" if suffix else ""), curves,
                       "Metabolic cost against exoskeleton gain, per joint and delay.")
        for key, title, unit, scale in HEATMAPS:
            fig = heatmap(group, key, title, unit, scale)
            if fig is not None:
                doc.figure(f"heatmap_{key}" + (f"_{suffix}" if suffix else ""), fig,
                           f"{title} [{unit}] against gain and delay.")
    failed = [r for r in rows if not _ok(r)]
    if failed:
        doc.heading("Failed points")
        doc.table(["point", "status", "error"],
                  [[r["key"], r.get("status"), r.get("error", "")] for r in failed])
    doc.heading("All points")
    keys = ["metabolic_cost_w_per_kg", "peak_fibre_strain", "mean_activation",
            "rms_tracking_error_m", "objective", "iterations"]
    doc.table(["point", "status", *keys],
              [[r["key"], r.get("status"), *[r.get(k) for k in keys]] for r in rows])
    return doc.write(run)


__all__ = ["HEATMAPS", "PAPER_W_PER_KG", "answer", "best_points", "gain_curves", "heatmap",
           "write_sweep_report"]
