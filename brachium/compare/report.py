"""Score a candidate (an RL policy's rollouts, another solver's trajectories) against the OCP
optimum on the same task instances, and write the comparison: ``metrics.json``,
``instances.csv``, ``report.md`` and a self-contained ``report.html``.

The ratio of a metric is mean(candidate) / mean(reference) over the instances; the optimality
gap of an instance is (J_candidate − J_OCP) / J_OCP with J the task's objective evaluated on
both trajectories by the same function (:func:`brachium.tasks.metrics.objective`).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from brachium import plotting
from brachium.compare.document import Document
from brachium.runs import RunDirectory
from brachium.tasks import Task
from brachium.tasks.metrics import ratio, trajectory_metrics
from brachium.trajectory import Trajectory

#: metrics of the ratio table and the summary sentence, in display order
HEADLINE = ("objective", "reached", "success", "time_to_target_s", "final_angle_error_deg",
            "final_hand_error_m", "rms_tracking_error_m", "effort", "mean_activation",
            "metabolic_cost_w_per_kg", "umberger_cost_w_per_kg", "peak_fibre_strain",
            "mean_fibre_strain", "excitation_smoothness", "excitation_variation",
            "max_constraint_violation")


@dataclass
class InstanceScore:
    """One instance: its options, both sides' metrics and the optimality gap."""

    index: int
    options: dict[str, Any]
    reference: dict[str, float]
    candidate: dict[str, float]
    reference_status: str = "ok"

    @property
    def gap(self) -> float:
        """(J_candidate − J_reference) / J_reference [-] (0 when both are 0)."""
        j_ref, j_cand = self.reference["objective"], self.candidate["objective"]
        if j_ref == 0:
            return 0.0 if j_cand == 0 else math.nan
        return (j_cand - j_ref) / j_ref


@dataclass
class Comparison:
    """Scores of every instance and their summary."""

    task: str
    labels: tuple[str, str]
    scores: list[InstanceScore]
    settings: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, dict[str, float]]:
        """Per metric: mean, std, min and max of each side, and the ratio of the means."""
        keys = [k for k in self.scores[0].reference if all(
            k in s.reference and k in s.candidate for s in self.scores)]
        out: dict[str, dict[str, float]] = {}
        for key in keys:
            ref = np.array([s.reference[key] for s in self.scores], dtype=float)
            cand = np.array([s.candidate[key] for s in self.scores], dtype=float)
            out[key] = {**_stats("reference", ref), **_stats("candidate", cand),
                        "ratio": ratio(float(np.mean(cand)), float(np.mean(ref)))}
        return out

    def gap(self) -> dict[str, float]:
        """Optimality gap over instances: mean, std, min, max, and the gap of the means."""
        gaps = np.array([s.gap for s in self.scores], dtype=float)
        j_ref = float(np.mean([s.reference["objective"] for s in self.scores]))
        j_cand = float(np.mean([s.candidate["objective"] for s in self.scores]))
        of_means = 0.0 if j_ref == j_cand else ((j_cand - j_ref) / j_ref if j_ref else math.nan)
        median = float(np.nanmedian(gaps)) if not np.all(np.isnan(gaps)) else math.nan
        return {**_stats("gap", gaps), "gap_median": median, "gap_of_means": of_means}

    def to_json(self) -> dict[str, Any]:
        return {"task": self.task, "labels": {"reference": self.labels[0],
                                              "candidate": self.labels[1]},
                "settings": self.settings, "summary": self.summary(),
                "optimality_gap": self.gap(),
                "instances": [{"index": s.index, "options": s.options,
                               "reference_status": s.reference_status,
                               "reference": s.reference, "candidate": s.candidate,
                               "gap": s.gap} for s in self.scores]}


def _stats(prefix: str, values: np.ndarray) -> dict[str, float]:
    if values.size == 0 or np.all(np.isnan(values)):
        return {f"{prefix}_{k}": math.nan for k in ("mean", "std", "min", "max")}
    return {f"{prefix}_mean": float(np.nanmean(values)),
            f"{prefix}_std": float(np.nanstd(values)),
            f"{prefix}_min": float(np.nanmin(values)),
            f"{prefix}_max": float(np.nanmax(values))}


def score(tasks: Sequence[Task], reference: Sequence[Trajectory],
          candidate: Sequence[Trajectory], options: Sequence[Mapping[str, Any]],
          labels: tuple[str, str] = ("OCP", "RL"), statuses: Sequence[str] | None = None,
          settings: Mapping[str, Any] | None = None) -> Comparison:
    """Score both sides of every instance with the same functions."""
    if not len(tasks) == len(reference) == len(candidate) == len(options):
        raise ValueError("tasks, reference, candidate and options must have equal lengths")
    scores = [InstanceScore(i, dict(opts), trajectory_metrics(task, ref),
                            trajectory_metrics(task, cand),
                            statuses[i] if statuses else "ok")
              for i, (task, ref, cand, opts) in enumerate(zip(tasks, reference, candidate,
                                                              options, strict=True))]
    name = tasks[0].name if tasks else ""
    return Comparison(name, labels, scores, dict(settings or {}))


# ----------------------------------------------------------------------------- words


def _times(gap: float) -> str:
    """``1 + gap`` as "1.70×" (the objective relative to the optimum's)."""
    return "–" if not math.isfinite(gap) else f"{1 + gap:.2f}×"


def _pct(value: float) -> str:
    return "–" if not math.isfinite(value) else f"{100 * value:.0f} %"


def sentence(comparison: Comparison) -> str:
    """The result in words (e.g. "RL reaches 98 % of targets at 1.7× the optimal effort")."""
    summary = comparison.summary()
    ref_label, cand_label = comparison.labels
    n = len(comparison.scores)
    parts = []
    if "success" in summary and "reached" in summary:
        parts.append(f"{cand_label} reaches {_pct(summary['reached']['candidate_mean'])} of "
                     f"the {n} targets and is there at the end in "
                     f"{_pct(summary['success']['candidate_mean'])} ({ref_label}: "
                     f"{_pct(summary['reached']['reference_mean'])} and "
                     f"{_pct(summary['success']['reference_mean'])})")
    elif "rms_tracking_error_m" in summary:
        s = summary["rms_tracking_error_m"]
        parts.append(f"{cand_label} tracks with {1000 * s['candidate_mean']:.2f} mm RMS error "
                     f"({ref_label}: {1000 * s['reference_mean']:.2f} mm) over {n} instances")
    for key, what in (("effort", "effort"), ("metabolic_cost_w_per_kg", "metabolic cost")):
        if key in summary and math.isfinite(summary[key]["ratio"]):
            parts.append(f"at {summary[key]['ratio']:.2f}× the optimal {what}")
    gap = comparison.gap()
    text = ", ".join(parts) if parts else f"{cand_label} against {ref_label}"
    text += (f"; its objective is {_times(gap['gap_of_means'])} the optimum's over all "
             f"instances (median optimality gap {100 * gap['gap_median']:.1f} %, worst "
             f"{100 * gap['gap_max']:.1f} %).")
    if "max_constraint_violation" in summary:
        v = summary["max_constraint_violation"]["candidate_max"]
        if v > 1e-6:
            text += (f" It violates the OCP's constraints by up to {v:.3g} (scaled; final "
                     "state, bounds or periodicity, which RL does not enforce).")
    return text[0].upper() + text[1:]


# ----------------------------------------------------------------------------- figures


def _overlay(reference: Trajectory, candidate: Trajectory, names: Sequence[str],
             labels: tuple[str, str], ylabel: str, scale: float = 1.0,
             title: str = "") -> Figure:
    """``names`` of both trajectories against time [s] (× ``scale``): reference solid,
    candidate dashed."""
    fig, ax = plotting.subplots(figsize=(7, 3.4))
    for k, name in enumerate(names):
        colour = f"C{k % 10}"
        ax.plot(reference.t, scale * reference[name], "-", color=colour,
                label=f"{name} ({labels[0]})")
        if name in candidate:
            ax.plot(candidate.t, scale * candidate[name], "--", color=colour,
                    label=f"{name} ({labels[1]})")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=7, ncol=2)
    return fig


def figures(doc: Document, task: Task, reference: Trajectory, candidate: Trajectory,
            labels: tuple[str, str], index: int) -> None:
    """The overlaid figures of one instance into ``doc``."""
    suffix = f"instance{index}"
    angles = [n for n in reference.state_names if n.startswith("theta_")]
    if angles:
        doc.figure(f"angles_{suffix}", _overlay(reference, candidate, angles, labels,
                                                "angle [deg]", 180 / math.pi,
                                                f"joint angles, instance {index}"),
                   f"Joint angles of instance {index}: {labels[0]} solid, {labels[1]} dashed.")
    doc.figure(f"excitations_{suffix}", _overlay(reference, candidate,
                                                 list(reference.control_names), labels,
                                                 "excitation [-]", 1.0,
                                                 f"excitations, instance {index}"),
               f"Excitations of instance {index}.")
    activations = [n for n in reference.output_names if n.startswith("activation_")]
    if activations:
        doc.figure(f"activations_{suffix}", _overlay(reference, candidate, activations,
                                                     labels, "activation [-]", 1.0,
                                                     f"activations, instance {index}"),
                   f"Activations of instance {index}.")
    forces = [n for n in reference.output_names if n.startswith("force_")]
    if forces:
        doc.figure(f"forces_{suffix}", _overlay(reference, candidate, forces, labels,
                                                "force [N]", 1.0,
                                                f"muscle forces, instance {index}"),
                   f"Muscle forces of instance {index}.")
    if "hand_x" in reference.output_names:
        fig, ax = plotting.subplots(figsize=(4.6, 4.6))
        ref_path = task.reference_values(np.linspace(0, task.duration, 361))
        if ref_path is not None:
            ax.plot(100 * ref_path[:, 0], 100 * ref_path[:, 1], ":", color="0.5",
                    label="reference")
        ax.plot(100 * reference["hand_x"], 100 * reference["hand_y"], "-", label=labels[0])
        if "hand_x" in candidate:
            ax.plot(100 * candidate["hand_x"], 100 * candidate["hand_y"], "--",
                    label=labels[1])
        ax.set_aspect("equal")
        ax.set_xlabel("x [cm]")
        ax.set_ylabel("y [cm]")
        ax.legend(fontsize=8)
        ax.set_title(f"hand path, instance {index}")
        doc.figure(f"hand_{suffix}", fig, f"Hand path of instance {index}.")


# ----------------------------------------------------------------------------- writing


def instances_csv(comparison: Comparison) -> str:
    """One row per instance: options, reference status, both objectives, gap and the
    headline metrics of both sides."""
    keys = [k for k in HEADLINE if k in comparison.scores[0].reference]
    option_keys = list(dict.fromkeys(k for s in comparison.scores for k in s.options))
    header = ["index", *option_keys, "reference_status", "gap",
              *[f"{side}_{k}" for k in keys for side in ("reference", "candidate")]]
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(header)
    for s in comparison.scores:
        writer.writerow([s.index, *[_cell(s.options.get(k)) for k in option_keys],
                         s.reference_status, _cell(s.gap),
                         *[_cell(side.get(k)) for k in keys
                           for side in (s.reference, s.candidate)]])
    return buffer.getvalue()


def _cell(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return ""
    if isinstance(value, list | tuple):
        return " ".join(str(v) for v in value)
    return "" if value is None else value


def write_comparison(run: RunDirectory, comparison: Comparison, tasks: Sequence[Task],
                     reference: Sequence[Trajectory], candidate: Sequence[Trajectory],
                     figure_instances: int = 1) -> list[Path]:
    """Write ``metrics.json``, ``instances.csv``, ``report.md``, ``report.html`` and
    ``figures/`` into the run directory ``run``."""
    written = [run.write_json("metrics.json", comparison.to_json()),
               run.write_bytes("instances.csv", instances_csv(comparison).encode())]
    ref_label, cand_label = comparison.labels
    doc = Document(f"{cand_label} against {ref_label}: {comparison.task}")
    doc.heading("Result")
    doc.paragraph(sentence(comparison))
    doc.paragraph(
        f"{len(comparison.scores)} instances drawn from the task's distribution "
        f"(seed {comparison.settings.get('seed')}); the optimum of each solved by "
        f"{comparison.settings.get('scheme')} with {comparison.settings.get('nodes')} "
        "intervals; both sides scored by the same functions (brachium.tasks.metrics). "
        "Ratio = mean over instances of the candidate / mean of the reference.")
    doc.heading("Ratios")
    summary = comparison.summary()
    rows = []
    for key in [k for k in HEADLINE if k in summary] + sorted(
            k for k in summary if k.startswith(("cost_", "peak_tau"))):
        s = summary[key]
        rows.append([key, s["reference_mean"], s["reference_std"], s["candidate_mean"],
                     s["candidate_std"], s["ratio"]])
    doc.table(["metric", f"{ref_label} mean", f"{ref_label} std", f"{cand_label} mean",
               f"{cand_label} std", "ratio"], rows)
    gap = comparison.gap()
    doc.paragraph(f"Optimality gap (J_{cand_label} − J_{ref_label}) / J_{ref_label}: median "
                  f"{gap['gap_median']:.4g}, mean {gap['gap_mean']:.4g}, std "
                  f"{gap['gap_std']:.4g}, min {gap['gap_min']:.4g}, max {gap['gap_max']:.4g}; "
                  f"of the means {gap['gap_of_means']:.4g} (instances with a tiny optimum, a "
                  "short movement, dominate the mean).")
    doc.heading("Instances")
    doc.table(["instance", "options", f"J {ref_label}", f"J {cand_label}", "gap"],
              [[s.index, ", ".join(f"{k}={_short(v)}" for k, v in s.options.items()),
                s.reference["objective"], s.candidate["objective"], s.gap]
               for s in comparison.scores])
    doc.heading("Figures")
    for i in range(min(figure_instances, len(comparison.scores))):
        figures(doc, tasks[i], reference[i], candidate[i], comparison.labels, i)
    return written + doc.write(run)


def _short(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list | tuple):
        return "(" + ", ".join(_short(v) for v in value) + ")"
    return str(value)


__all__ = ["HEADLINE", "Comparison", "InstanceScore", "instances_csv", "score", "sentence",
           "write_comparison"]
