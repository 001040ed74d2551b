"""Score candidates (the rollouts of one or several policies, several training seeds each, or
another solver's trajectories) against the OCP optimum on the same task instances, and write
the comparison: ``metrics.json``, ``instances.csv``, ``report.md`` and a self-contained
``report.html``.

Every figure is conditioned so that it means what it says:

- **Ratios** of a metric are mean(candidate) / mean(reference) over the instances, printed only
  where the reference's mean is at least the metric's scale
  (:func:`brachium.tasks.metrics.reference_scales`: the target's tolerance for a final error,
  Ipopt's constraint tolerance for a violation). Below it the reference is zero for the task
  (an optimum's final error of 1e-15 measures round-off), and the report gives the difference
  mean(candidate) − mean(reference) instead, saying why.
- **Optimality gaps**: per instance the absolute gap ΔJ = J − J* [objective units] and the
  relative gap ΔJ / max(J*, J_floor), whose denominator is floored at J_floor, the mean of
  J* over the instances (:func:`gap_floor`). The plain ΔJ / J* measures an instance's
  smallness rather than the controller where J* is tiny (a short movement that the passive
  dynamics nearly makes alone: J* = 1.5e-5 gives gaps of several hundred for a policy that is
  2× the optimum elsewhere). With the floor it is the plain relative gap where J* is at least
  the mean optimum and ΔJ in units of the mean optimum below it, the per-instance share of
  the ratio of the means Σ ΔJ / Σ J* = mean ΔJ / J_floor; removing an instance with a tiny
  optimum moves the floor by a factor N / (N − 1) at most. One floor for all controllers,
  taken from the reference.
- **Controllers and seeds**: each candidate run belongs to a controller (its label); a
  controller's figures pool its runs (seeds) over the instances: median and IQR, the
  interquartile mean (IQM) with a 95 % percentile-bootstrap interval (:mod:`brachium.statistics`),
  and each run's own values beside them.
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

from brachium import plotting, statistics
from brachium.compare.document import Document, fmt
from brachium.runs import RunDirectory
from brachium.tasks import Task
from brachium.tasks.metrics import SCALES, ratio, reference_scales, trajectory_metrics
from brachium.trajectory import Trajectory

#: metrics of the ratio table and the summary sentence, in display order
HEADLINE = ("objective", "reached", "success", "time_to_target_s", "final_angle_error_deg",
            "final_hand_error_m", "rms_tracking_error_m", "effort", "mean_activation",
            "metabolic_cost_w_per_kg", "umberger_cost_w_per_kg", "peak_fibre_strain",
            "mean_fibre_strain", "excitation_smoothness", "excitation_variation",
            "max_constraint_violation")
#: the key of the conditioned optimality gap among a controller's distributions
GAP = "optimality_gap"


@dataclass(frozen=True)
class Run:
    """One candidate run: a controller (its label, e.g. ``PPO``) trained with one seed.

    Attributes:
        controller: the controller's label; runs with the same label are its seeds.
        name: the run's name (its directory's name).
        seed: the training seed, where known.
    """

    controller: str
    name: str
    seed: int | None = None


@dataclass
class InstanceScore:
    """One instance: its options, the reference's metrics and each run's."""

    index: int
    options: dict[str, Any]
    reference: dict[str, float]
    candidates: list[dict[str, float]]
    reference_status: str = "ok"

    @property
    def candidate(self) -> dict[str, float]:
        """The first run's metrics (the only run of a one-policy comparison)."""
        return self.candidates[0]

    def absolute_gap(self, run: int = 0) -> float:
        """ΔJ = J_run − J_reference, in the objective's units."""
        return self.candidates[run]["objective"] - self.reference["objective"]

    def gap(self, floor: float, run: int = 0) -> float:
        """The conditioned relative gap ΔJ / max(J_reference, ``floor``) [-]: 0 when ΔJ = 0,
        NaN when the denominator is 0 and ΔJ is not."""
        delta = self.absolute_gap(run)
        denominator = max(self.reference["objective"], floor)
        if delta == 0:
            return 0.0
        return delta / denominator if denominator > 0 else math.nan


def gap_floor(scores: Sequence[InstanceScore]) -> float:
    """J_floor, the floor of the relative gap's denominator: the mean of the reference's
    objective J* over ``scores``' instances (the objective's units)."""
    return float(np.mean([s.reference["objective"] for s in scores]))


@dataclass
class Comparison:
    """Scores of every instance for every run, and their summaries.

    Attributes:
        task: the task's name.
        reference_label: the reference's label (``OCP``).
        runs: the candidate runs, in the order of each :class:`InstanceScore`'s
            ``candidates``.
        scores: one per instance.
        scales: the reference scale of each metric that has one (:data:`SCALES`), in the
            metric's unit.
        settings: what the comparison was run with.
    """

    task: str
    reference_label: str
    runs: list[Run]
    scores: list[InstanceScore]
    scales: dict[str, float] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def controllers(self) -> list[str]:
        """The controllers' labels in the order of their first run."""
        return list(dict.fromkeys(r.controller for r in self.runs))

    @property
    def labels(self) -> tuple[str, ...]:
        """The reference's label, then the controllers'."""
        return (self.reference_label, *self.controllers)

    @property
    def floor(self) -> float:
        """J_floor of the relative gaps (:func:`gap_floor`)."""
        return gap_floor(self.scores)

    def run_indices(self, controller: str | None = None) -> list[int]:
        """The indices in :attr:`runs` of ``controller``'s runs (default: the first
        controller's)."""
        controller = self.controllers[0] if controller is None else controller
        found = [i for i, r in enumerate(self.runs) if r.controller == controller]
        if not found:
            raise KeyError(f"no controller {controller!r} (have {self.controllers})")
        return found

    def metric_keys(self) -> list[str]:
        """The metrics every instance has on every side."""
        return [k for k in self.scores[0].reference if all(
            k in s.reference and all(k in c for c in s.candidates) for s in self.scores)]

    def values(self, key: str, run: int) -> np.ndarray:
        """Metric ``key`` (or :data:`GAP`, the conditioned gap) of run ``run`` on every
        instance."""
        if key == GAP:
            floor = self.floor
            return np.array([s.gap(floor, run) for s in self.scores], dtype=float)
        return np.array([s.candidates[run][key] for s in self.scores], dtype=float)

    def reference_values(self, key: str) -> np.ndarray:
        """Metric ``key`` of the reference on every instance."""
        return np.array([s.reference[key] for s in self.scores], dtype=float)

    def pooled(self, key: str, controller: str | None = None) -> np.ndarray:
        """Metric ``key`` of all of ``controller``'s runs on all instances (runs × instances,
        flattened)."""
        return np.concatenate([self.values(key, i) for i in self.run_indices(controller)])

    def summary(self, controller: str | None = None) -> dict[str, dict[str, Any]]:
        """Per metric, for ``controller`` (default: the first) against the reference: mean,
        std, min and max of each side (the candidate's pooled over its runs), the candidate's
        IQM with its 95 % bootstrap interval and each run's mean, the ``difference`` of the
        means, and the ``ratio`` of the means — NaN where the reference's mean is below the
        metric's scale (``scale``; ``note`` says so) or is 0."""
        runs = self.run_indices(controller)
        seed = int(self.settings.get("seed", 0) or 0)
        out: dict[str, dict[str, Any]] = {}
        for key in self.metric_keys():
            ref = self.reference_values(key)
            cand = self.pooled(key, controller)
            entry: dict[str, Any] = {**_stats("reference", ref), **_stats("candidate", cand)}
            described = statistics.describe(cand, seed=seed)
            entry.update({"candidate_iqm": described.get("iqm", math.nan),
                          "candidate_ci_low": described.get("iqm_ci_low", math.nan),
                          "candidate_ci_high": described.get("iqm_ci_high", math.nan),
                          "run_means": [_mean(self.values(key, i)) for i in runs]})
            ref_mean, cand_mean = entry["reference_mean"], entry["candidate_mean"]
            entry["difference"] = cand_mean - ref_mean
            scale = self.scales.get(key)
            entry["scale"] = math.nan if scale is None else scale
            if scale is not None and abs(ref_mean) < scale:
                entry["ratio"] = math.nan
                entry["note"] = (f"{self.reference_label} mean {fmt(ref_mean, 3)} < "
                                 f"scale {fmt(scale, 3)}, {SCALES[key]}: difference, "
                                 "not ratio")
            else:
                entry["ratio"] = ratio(cand_mean, ref_mean)
                entry["note"] = (f"{self.reference_label} mean is 0: difference, not ratio"
                                 if ref_mean == 0 and math.isfinite(cand_mean)
                                 and cand_mean != 0 else "")
            out[key] = entry
        return out

    def gap(self, controller: str | None = None) -> dict[str, float]:
        """The optimality gap of ``controller`` (default: the first) over its runs and the
        instances: the floor J_floor; the conditioned relative gap's ``gap_median``,
        ``gap_q25``, ``gap_q75``, ``gap_iqm``, ``gap_min``, ``gap_max`` and the 95 %
        bootstrap intervals of its median (``gap_median_ci_*``) and IQM (``gap_iqm_ci_*``)
        [-]; the absolute gap's ``absolute_median``, ``absolute_mean`` and
        ``absolute_max`` [objective units]; ``gap_of_means`` = Σ ΔJ / Σ J* [-]."""
        runs = self.run_indices(controller)
        seed = int(self.settings.get("seed", 0) or 0)
        gaps = self.pooled(GAP, controller)
        absolute = np.concatenate([[s.absolute_gap(i) for s in self.scores] for i in runs])
        j_ref = float(np.sum(self.reference_values("objective"))) * len(runs)
        described = statistics.describe(gaps, seed=seed)
        median_ci = statistics.bootstrap_ci(gaps, "median", seed=seed)
        finite_abs = statistics.finite(absolute)
        total = float(np.sum(finite_abs))
        of_means = 0.0 if total == 0 else (total / j_ref if j_ref else math.nan)
        nan = math.nan
        return {"floor": self.floor,
                "gap_median": described.get("median", nan), "gap_q25": described.get("q25", nan),
                "gap_q75": described.get("q75", nan), "gap_iqm": described.get("iqm", nan),
                "gap_iqm_ci_low": described.get("iqm_ci_low", nan),
                "gap_iqm_ci_high": described.get("iqm_ci_high", nan),
                "gap_median_ci_low": median_ci[0], "gap_median_ci_high": median_ci[1],
                "gap_min": described.get("min", nan), "gap_max": described.get("max", nan),
                "absolute_median": float(np.median(finite_abs)) if finite_abs.size else nan,
                "absolute_mean": float(np.mean(finite_abs)) if finite_abs.size else nan,
                "absolute_max": float(np.max(finite_abs)) if finite_abs.size else nan,
                "gap_of_means": of_means}

    def per_run(self) -> list[dict[str, Any]]:
        """Each run's own figures: controller, name, seed, the share reached and held, the
        mean objective, the median conditioned gap and the effort ratio of the means."""
        floor = self.floor
        ref_effort = _mean(self.reference_values("effort")) if "effort" in self.metric_keys() \
            else math.nan
        rows = []
        for i, run in enumerate(self.runs):
            row: dict[str, Any] = {"controller": run.controller, "run": run.name,
                                   "seed": run.seed}
            for key in ("reached", "success", "objective", "effort"):
                if key in self.metric_keys():
                    row[key] = _mean(self.values(key, i))
            row["gap_median"] = float(np.nanmedian([s.gap(floor, i) for s in self.scores]))
            if "effort" in row:
                row["effort_ratio"] = ratio(row["effort"], ref_effort)
            rows.append(row)
        return rows

    def to_json(self) -> dict[str, Any]:
        """Everything as plain data (``metrics.json``)."""
        floor = self.floor
        return {"task": self.task, "reference": self.reference_label,
                "runs": [{"controller": r.controller, "run": r.name, "seed": r.seed}
                         for r in self.runs],
                "settings": self.settings, "scales": self.scales,
                "scale_definitions": {k: SCALES[k] for k in self.scales},
                "controllers": {c: {"summary": self.summary(c), "optimality_gap": self.gap(c)}
                                for c in self.controllers},
                "per_run": self.per_run(),
                "instances": [{"index": s.index, "options": s.options,
                               "reference_status": s.reference_status,
                               "reference": s.reference,
                               "runs": [{"metrics": c, "absolute_gap": s.absolute_gap(i),
                                         "gap": s.gap(floor, i)}
                                        for i, c in enumerate(s.candidates)]}
                              for s in self.scores]}


def _mean(values: np.ndarray) -> float:
    finite = statistics.finite(values)
    return float(finite.mean()) if finite.size else math.nan


def _stats(prefix: str, values: np.ndarray) -> dict[str, float]:
    finite = statistics.finite(values)
    if not finite.size:
        return {f"{prefix}_{k}": math.nan for k in ("mean", "std", "min", "max")}
    return {f"{prefix}_mean": float(finite.mean()), f"{prefix}_std": float(finite.std()),
            f"{prefix}_min": float(finite.min()), f"{prefix}_max": float(finite.max())}


def score(tasks: Sequence[Task], reference: Sequence[Trajectory],
          candidate: Sequence[Trajectory] | Sequence[Sequence[Trajectory]],
          options: Sequence[Mapping[str, Any]],
          labels: tuple[str, str] = ("OCP", "RL"), statuses: Sequence[str] | None = None,
          settings: Mapping[str, Any] | None = None, runs: Sequence[Run] | None = None
          ) -> Comparison:
    """Score the reference and every run on every instance with the same functions.

    Args:
        tasks, reference, options: per instance, its task, the reference's trajectory and
            its options.
        candidate: one run's trajectories (one per instance), or one such sequence per run.
        labels: the reference's label and, without ``runs``, the one run's controller.
        statuses: the reference's solver status per instance.
        settings: recorded in the comparison.
        runs: the runs of ``candidate`` (default: one run of controller ``labels[1]``).
    """
    one_run = not candidate or isinstance(candidate[0], Trajectory)
    per_run: list[Sequence[Trajectory]] = [candidate] if one_run else list(candidate)
    runs = list(runs) if runs is not None else [Run(labels[1], labels[1])]
    if len(runs) != len(per_run):
        raise ValueError(f"{len(per_run)} candidate runs but {len(runs)} Run entries")
    if not all(len(tasks) == len(reference) == len(c) == len(options) for c in per_run):
        raise ValueError("tasks, reference, every candidate and options must have equal "
                         "lengths")
    scores = [InstanceScore(i, dict(opts), trajectory_metrics(task, ref),
                            [trajectory_metrics(task, c[i]) for c in per_run],
                            statuses[i] if statuses else "ok")
              for i, (task, ref, opts) in enumerate(zip(tasks, reference, options,
                                                        strict=True))]
    name = tasks[0].name if tasks else ""
    scales = reference_scales(tasks[0]) if tasks else {}
    return Comparison(name, labels[0], runs, scores, scales, dict(settings or {}))


# ----------------------------------------------------------------------------- words


def _pct(value: float) -> str:
    return "–" if not math.isfinite(value) else f"{100 * value:.0f} %"


def _seeds(comparison: Comparison, controller: str) -> str:
    n = len(comparison.run_indices(controller))
    return f"{controller} ({n} seeds)" if n > 1 else controller


def controller_sentence(comparison: Comparison, controller: str) -> str:
    """One controller's result in words: targets reached and held (or tracking error),
    effort and metabolic cost against the optimum, the conditioned optimality gap."""
    summary = comparison.summary(controller)
    ref_label = comparison.reference_label
    n = len(comparison.scores)
    who = _seeds(comparison, controller)
    if "success" in summary and "reached" in summary:
        text = (f"{who} reaches {_pct(summary['reached']['candidate_mean'])} of the {n} "
                f"targets and is there at the end in "
                f"{_pct(summary['success']['candidate_mean'])} ({ref_label}: "
                f"{_pct(summary['reached']['reference_mean'])} and "
                f"{_pct(summary['success']['reference_mean'])})")
    elif "rms_tracking_error_m" in summary:
        s = summary["rms_tracking_error_m"]
        text = (f"{who} tracks with {1000 * s['candidate_mean']:.2f} mm RMS error "
                f"({ref_label}: {1000 * s['reference_mean']:.2f} mm) over {n} instances")
    else:
        text = f"{who} against {ref_label} on {n} instances"
    for key, what in (("effort", "effort"), ("metabolic_cost_w_per_kg", "metabolic cost")):
        if key in summary and math.isfinite(summary[key]["ratio"]):
            text += f", at {summary[key]['ratio']:.2f}× the optimal {what}"
    gap = comparison.gap(controller)
    text += (f"; its optimality gap (J − J*) / max(J*, J_floor) has median "
             f"{_number(gap['gap_median'])} (IQR {_number(gap['gap_q25'])} to "
             f"{_number(gap['gap_q75'])}, 95 % CI of the median "
             f"{_number(gap['gap_median_ci_low'])} to {_number(gap['gap_median_ci_high'])}; "
             f"J_floor = {fmt(gap['floor'], 3)}, the mean optimum), a median absolute gap "
             f"J − J* of {fmt(gap['absolute_median'], 3)}.")
    if "max_constraint_violation" in summary:
        v = summary["max_constraint_violation"]["candidate_max"]
        if v > comparison.scales.get("max_constraint_violation", 0.0):
            text += (f" It violates the OCP's constraints by up to {v:.3g} (scaled; final "
                     "state, bounds or periodicity, which RL does not enforce).")
    return text[0].upper() + text[1:]


def _number(value: float) -> str:
    return "–" if not math.isfinite(value) else f"{value:.3g}"


def sentence(comparison: Comparison) -> str:
    """The result in words, one sentence per controller (e.g. "PPO reaches 100 % of the 20
    targets …, at 14.02× the optimal effort; its optimality gap … has median 3.1 …")."""
    return " ".join(controller_sentence(comparison, c) for c in comparison.controllers)


# ----------------------------------------------------------------------------- figures

#: line styles of the controllers in overlaid figures (the reference is solid)
_STYLES = ("--", ":", "-.", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 3)))
_STYLE_NAMES = ("dashed", "dotted", "dash-dotted", "dash-dot-dotted", "sparsely dotted")


def _firsts(comparison: Comparison) -> list[tuple[str, int]]:
    """(controller, index of its first run) of every controller: the runs drawn in the
    per-instance figures."""
    return [(c, comparison.run_indices(c)[0]) for c in comparison.controllers]


def _overlay(reference: Trajectory, candidates: Sequence[tuple[str, Trajectory]],
             names: Sequence[str], ref_label: str, ylabel: str, scale: float = 1.0,
             title: str = "") -> Figure:
    """``names`` of the reference (solid) and of each (label, trajectory) of ``candidates``
    (dashed, dotted, …) against time [s], × ``scale``; one colour per name."""
    fig, ax = plotting.subplots(figsize=(7, 3.4))
    for k, name in enumerate(names):
        colour = f"C{k % 10}"
        ax.plot(reference.t, scale * reference[name], "-", color=colour,
                label=f"{name} ({ref_label})")
        for j, (label, traj) in enumerate(candidates):
            if name in traj:
                ax.plot(traj.t, scale * traj[name], linestyle=_STYLES[j % len(_STYLES)],
                        color=colour, label=f"{name} ({label})")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=7, ncol=2)
    return fig


def figures(doc: Document, task: Task, reference: Trajectory,
            candidates: Sequence[tuple[str, Trajectory]], ref_label: str, index: int) -> None:
    """The overlaid figures of one instance into ``doc``: the reference and every
    (label, trajectory) of ``candidates``."""
    suffix = f"instance{index}"
    styles = ", ".join(f"{label} {_STYLE_NAMES[j % len(_STYLES)]}"
                       for j, (label, _) in enumerate(candidates))
    angles = [n for n in reference.state_names if n.startswith("theta_")]
    if angles:
        doc.figure(f"angles_{suffix}", _overlay(reference, candidates, angles, ref_label,
                                                "angle [deg]", 180 / math.pi,
                                                f"joint angles, instance {index}"),
                   f"Joint angles of instance {index}: {ref_label} solid, {styles}.")
    doc.figure(f"excitations_{suffix}", _overlay(reference, candidates,
                                                 list(reference.control_names), ref_label,
                                                 "excitation [-]", 1.0,
                                                 f"excitations, instance {index}"),
               f"Excitations of instance {index}.")
    activations = [n for n in reference.output_names if n.startswith("activation_")]
    if activations:
        doc.figure(f"activations_{suffix}", _overlay(reference, candidates, activations,
                                                     ref_label, "activation [-]", 1.0,
                                                     f"activations, instance {index}"),
                   f"Activations of instance {index}.")
    forces = [n for n in reference.output_names if n.startswith("force_")]
    if forces:
        doc.figure(f"forces_{suffix}", _overlay(reference, candidates, forces, ref_label,
                                                "force [N]", 1.0,
                                                f"muscle forces, instance {index}"),
                   f"Muscle forces of instance {index}.")
    if "hand_x" in reference.output_names:
        fig, ax = plotting.subplots(figsize=(4.6, 4.6))
        ref_path = task.reference_values(np.linspace(0, task.duration, 361))
        if ref_path is not None:
            ax.plot(100 * ref_path[:, 0], 100 * ref_path[:, 1], ":", color="0.5",
                    label="reference")
        ax.plot(100 * reference["hand_x"], 100 * reference["hand_y"], "-", label=ref_label)
        for j, (label, traj) in enumerate(candidates):
            if "hand_x" in traj:
                ax.plot(100 * traj["hand_x"], 100 * traj["hand_y"],
                        linestyle=_STYLES[j % len(_STYLES)], label=label)
        ax.set_aspect("equal")
        ax.set_xlabel("x [cm]")
        ax.set_ylabel("y [cm]")
        ax.legend(fontsize=8)
        ax.set_title(f"hand path, instance {index}")
        doc.figure(f"hand_{suffix}", fig, f"Hand path of instance {index}.")


#: the distributions drawn per controller, with their axis labels
DISTRIBUTIONS = ((GAP, "gap (J − J*) / max(J*, J_floor) [-]"), ("objective", "objective J [-]"),
                 ("success", "held at the end [0/1]"),
                 ("final_angle_error_deg", "final angle error [deg]"),
                 ("final_hand_error_m", "final hand error [m]"),
                 ("rms_tracking_error_m", "RMS tracking error [m]"),
                 ("time_to_target_s", "time to target [s]"), ("effort", "effort ∫Σu² dt [s]"),
                 ("mean_activation", "mean activation [-]"),
                 ("metabolic_cost_w_per_kg", "metabolic cost [W/kg]"),
                 ("excitation_variation", "excitation variation [-]"),
                 ("max_constraint_violation", "max. constraint violation [-]"))


def distribution_figure(comparison: Comparison) -> Figure:
    """One panel per metric of :data:`DISTRIBUTIONS` that the comparison has: a box plot of
    the reference's values and of each controller's (all runs pooled), every value drawn
    as a point over it (runs of a controller side by side)."""
    keys = set(comparison.metric_keys()) | {GAP}
    panels = [(k, label) for k, label in DISTRIBUTIONS if k in keys]
    columns = min(3, len(panels))
    rows = math.ceil(len(panels) / columns)
    labels = comparison.labels
    fig, axes = plotting.subplots(rows, columns, figsize=(3.3 * columns, 2.9 * rows),
                                  squeeze=False)
    rng = np.random.default_rng(0)  # the points' jitter only
    for ax, (key, label) in zip(axes.ravel(), panels, strict=False):
        groups = [] if key == GAP else [comparison.reference_values(key)]
        groups += [comparison.pooled(key, c) for c in comparison.controllers]
        names = list(labels[1:] if key == GAP else labels)
        first = 1 if key == GAP else 0  # the colour of a side is the same in every panel
        finite = [statistics.finite(g) for g in groups]
        ax.boxplot([g if g.size else [math.nan] for g in finite], showfliers=False)
        for j, g in enumerate(finite):
            ax.plot(j + 1 + rng.uniform(-0.15, 0.15, g.size), g, ".",
                    color=f"C{(j + first) % 10}", alpha=0.6)
        ax.set_xticks(range(1, len(names) + 1), names, fontsize=7)
        ax.set_title(label, fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes.ravel()[len(panels):]:
        ax.set_visible(False)
    return fig


# ----------------------------------------------------------------------------- writing


def instances_csv(comparison: Comparison) -> str:
    """One row per instance and run: options, reference status, controller, run, seed,
    absolute and conditioned gap and the headline metrics of both sides."""
    keys = [k for k in HEADLINE if k in comparison.metric_keys()]
    option_keys = list(dict.fromkeys(k for s in comparison.scores for k in s.options))
    header = ["index", *option_keys, "reference_status", "controller", "run", "seed",
              "absolute_gap", "gap",
              *[f"{side}_{k}" for k in keys for side in ("reference", "candidate")]]
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(header)
    floor = comparison.floor
    for s in comparison.scores:
        for i, run in enumerate(comparison.runs):
            writer.writerow([s.index, *[_cell(s.options.get(k)) for k in option_keys],
                             s.reference_status, run.controller, run.name, _cell(run.seed),
                             _cell(s.absolute_gap(i)), _cell(s.gap(floor, i)),
                             *[_cell(side.get(k)) for k in keys
                               for side in (s.reference, s.candidates[i])]])
    return buffer.getvalue()


def _cell(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return ""
    if isinstance(value, list | tuple):
        return " ".join(str(v) for v in value)
    return "" if value is None else value


def scale_text(scales: Mapping[str, float]) -> str:
    """The metrics' scales in words, metrics of one scale together (e.g.
    "final_angle_error_deg: 5, the target's tolerance [deg]")."""
    groups: dict[tuple[float, str], list[str]] = {}
    for key, value in scales.items():
        groups.setdefault((value, SCALES[key]), []).append(key)
    return "; ".join(f"{', '.join(keys)}: {fmt(value, 3)}, {what}"
                     for (value, what), keys in groups.items())


def _interval(low: float, high: float) -> str:
    return "–" if not (math.isfinite(low) and math.isfinite(high)) else \
        f"{fmt(low, 3)} to {fmt(high, 3)}"


def write_comparison(run: RunDirectory, comparison: Comparison, tasks: Sequence[Task],
                     reference: Sequence[Trajectory],
                     candidates: Sequence[Sequence[Trajectory]],
                     figure_instances: int = 1) -> list[Path]:
    """Write ``metrics.json``, ``instances.csv``, ``report.md``, ``report.html`` and
    ``figures/`` into the run directory ``run``; ``candidates`` holds each run's
    trajectories (in the order of ``comparison.runs``)."""
    written = [run.write_json("metrics.json", comparison.to_json()),
               run.write_bytes("instances.csv", instances_csv(comparison).encode())]
    ref_label = comparison.reference_label
    controllers = comparison.controllers
    doc = Document(f"{', '.join(controllers)} against {ref_label}: {comparison.task}")
    doc.heading("Result")
    for controller in controllers:
        doc.paragraph(controller_sentence(comparison, controller))
    floor = comparison.floor
    doc.paragraph(
        f"{len(comparison.scores)} instances drawn from the task's distribution "
        f"(seed {comparison.settings.get('seed')}); the optimum of each solved by "
        f"{comparison.settings.get('scheme')} with {comparison.settings.get('nodes')} "
        "intervals; every side scored by the same functions (brachium.tasks.metrics). "
        "A controller's figures pool its runs (seeds) over the instances.")
    doc.heading("Optimality gap")
    doc.paragraph(
        "Per instance, the absolute gap J − J* (objective units) and the relative gap "
        f"(J − J*) / max(J*, J_floor) with J_floor = {fmt(floor, 4)}, the mean of the "
        f"optimum J* over the instances (J* ranges from "
        f"{fmt(float(np.min(comparison.reference_values('objective'))), 3)} to "
        f"{fmt(float(np.max(comparison.reference_values('objective'))), 3)}). Without the "
        "floor, an instance whose optimum is tiny (a short movement the passive dynamics "
        "nearly makes alone) would give a huge relative gap that measures its smallness, not "
        "the controller; with it, the gap is the plain relative gap where J* is at least the "
        "mean optimum and the absolute gap in units of the mean optimum below it (the "
        "per-instance share of Σ(J − J*) / ΣJ*). Intervals: 95 % percentile bootstrap "
        "(brachium.statistics).")
    rows = []
    for controller in controllers:
        g = comparison.gap(controller)
        rows.append([controller, len(comparison.run_indices(controller)), g["gap_median"],
                     f"{fmt(g['gap_q25'], 3)} to {fmt(g['gap_q75'], 3)}",
                     _interval(g["gap_median_ci_low"], g["gap_median_ci_high"]), g["gap_iqm"],
                     _interval(g["gap_iqm_ci_low"], g["gap_iqm_ci_high"]),
                     g["absolute_median"], g["absolute_max"], g["gap_of_means"]])
    doc.table(["controller", "runs", "median gap", "IQR", "95 % CI (median)", "IQM gap",
               "95 % CI (IQM)", "median J − J*", "max J − J*", "Σ(J − J*) / ΣJ*"], rows)
    doc.heading("Metrics")
    doc.paragraph(
        "Per metric and controller: the reference's mean, the controller's mean and IQM with "
        "its 95 % bootstrap interval (all runs and instances), the ratio of the means and "
        "their difference. A ratio is printed only where the reference's mean is at least "
        "the metric's scale; below it the reference is zero for the task and only the "
        f"difference is meaningful (scales: {scale_text(comparison.scales)}).")
    rows = []
    for controller in controllers:
        summary = comparison.summary(controller)
        for key in [k for k in HEADLINE if k in summary] + sorted(
                k for k in summary if k.startswith(("cost_", "peak_tau"))):
            s = summary[key]
            rows.append([key, controller, s["reference_mean"], s["candidate_mean"],
                         s["candidate_iqm"],
                         _interval(s["candidate_ci_low"], s["candidate_ci_high"]),
                         s["ratio"], s["difference"], s["note"]])
    doc.table(["metric", "controller", f"{ref_label} mean", "mean", "IQM", "95 % CI (IQM)",
               "ratio", "difference", "note"], rows)
    doc.heading("Runs")
    doc.paragraph("Each run (training seed) on its own: the share of targets reached and held "
                  "at the end, the mean objective, the median conditioned gap and the ratio of "
                  "the mean efforts.")
    doc.table(["controller", "run", "seed", "reached", "held at the end", "mean J",
               "median gap", "effort ratio"],
              [[r["controller"], r["run"], r["seed"], r.get("reached"), r.get("success"),
                r.get("objective"), r["gap_median"], r.get("effort_ratio")]
               for r in comparison.per_run()])
    doc.heading("Instances")
    doc.paragraph("Per instance, the optimum J* and each controller's objective J and "
                  "conditioned gap (the median over its runs).")
    header = ["instance", "options", f"J {ref_label}"]
    for controller in controllers:
        header += [f"J {controller}", f"gap {controller}"]
    rows = []
    for s in comparison.scores:
        row: list[Any] = [s.index, ", ".join(f"{k}={_short(v)}" for k, v in s.options.items()),
                          s.reference["objective"]]
        for controller in controllers:
            idx = comparison.run_indices(controller)
            row += [float(np.median([s.candidates[i]["objective"] for i in idx])),
                    float(np.median([s.gap(floor, i) for i in idx]))]
        rows.append(row)
    doc.table(header, rows)
    doc.heading("Figures")
    doc.figure("distributions", distribution_figure(comparison),
               f"Distribution over the instances of each headline metric: {ref_label} and "
               "each controller (all its runs), box (quartiles, whiskers to 1.5 IQR) and every "
               "value as a point.")
    firsts = _firsts(comparison)
    for i in range(min(figure_instances, len(comparison.scores))):
        drawn = [(_run_label(comparison, j), candidates[j][i]) for _, j in firsts]
        figures(doc, tasks[i], reference[i], drawn, ref_label, i)
    return written + doc.write(run)


def _run_label(comparison: Comparison, run: int) -> str:
    """A controller's label in the per-instance figures, naming the run where the
    controller has several."""
    r = comparison.runs[run]
    if len(comparison.run_indices(r.controller)) > 1:
        return f"{r.controller}, {r.name}"
    return r.controller


def _short(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list | tuple):
        return "(" + ", ".join(_short(v) for v in value) + ")"
    return str(value)


__all__ = ["DISTRIBUTIONS", "GAP", "HEADLINE", "Comparison", "InstanceScore", "Run",
           "controller_sentence", "distribution_figure", "gap_floor", "instances_csv",
           "scale_text", "score", "sentence", "write_comparison"]
