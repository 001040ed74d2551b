"""Metrics of hand-made Trajectories with known values, and an OCP compared with itself."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from brachium.compare import compare
from brachium.compare.report import Comparison, InstanceScore, Run, write_comparison
from brachium.errors import ParameterError
from brachium.runs import run_directory
from brachium.tasks import FAMILIES
from brachium.tasks.metrics import CONSTRAINT_TOLERANCE, ratio, reference_scales, trajectory_metrics
from brachium.trajectory import Trajectory


def hand_made(task, t: np.ndarray, **columns: np.ndarray) -> Trajectory:
    """A Trajectory of ``task``'s model: every array zero except ``columns``."""
    model = task.model
    n = len(t)
    x, u, y = np.zeros((n, model.nx)), np.zeros((n, model.nu)), np.zeros((n, len(model.outputs)))
    for name, values in columns.items():
        for arr, names in ((x, model.states), (u, model.controls), (y, model.outputs)):
            if name in names:
                arr[:, names.index(name)] = values
                break
        else:
            raise KeyError(name)
    return Trajectory(t, x, u, y, model.states, model.controls, model.outputs)


@pytest.fixture(scope="module")
def reach():
    # effort and smoothness only (no jerk, no final-rest term): the objectives below are
    # those of the hand-made excitations
    return FAMILIES["reach"].build(initial_deg=10.0, target_deg=110.0, duration=1.0,
                                   jerk_weight=0.0, final_rest_weight=0.0)


def test_reach_metrics_of_a_hand_made_trajectory(reach):
    t = np.linspace(0.0, 1.0, 41)  # 25 ms steps
    theta = np.radians(12.0 + 100.0 * t)  # enters the ±5° band at 105°: t = 0.93 -> 0.95
    omega = np.full_like(t, math.radians(100.0))
    omega[[0, -1]] = 0.0  # at rest at both ends
    power = 2.0 * t  # time average 1 W/kg
    torque = np.ones_like(t)
    torque[7] = -3.0
    a_trc = reach.initial_state["a_TRC"]  # the triceps activation that holds 10° at rest
    traj = hand_made(reach, t, theta_elbow=theta, omega_elbow=omega, a_TRC=a_trc + 0 * t,
                     u_BIC=0.5 + 0 * t,
                     u_TRC=0.5 + 0 * t, activation_BIC=0.2 + 0 * t,
                     activation_TRC=0.4 + 0 * t, metabolic_power=power,
                     umberger_power=3.0 + 0 * t, fibre_strain_BIC=0.1 + 0 * t,
                     fibre_strain_TRC=-0.2 + 0 * t, tau_muscle_elbow=torque)
    m = trajectory_metrics(reach, traj)
    assert m["effort"] == pytest.approx(0.5, rel=1e-12)  # ∫ (0.25 + 0.25) dt over 1 s
    assert m["cost_effort"] == pytest.approx(0.5, rel=1e-12)
    assert m["cost_smoothness"] == 0.0
    assert m["objective"] == pytest.approx(0.5, rel=1e-12)  # effort weight 1
    assert m["excitation_smoothness"] == 0.0 and m["excitation_variation"] == 0.0
    assert m["mean_activation"] == pytest.approx(0.3, rel=1e-12)
    assert m["metabolic_cost_w_per_kg"] == pytest.approx(1.0, rel=1e-12)
    assert m["umberger_cost_w_per_kg"] == pytest.approx(3.0, rel=1e-12)
    assert m["peak_fibre_strain"] == pytest.approx(0.1)
    assert m["mean_fibre_strain"] == pytest.approx(0.15)
    assert m["peak_tau_muscle_elbow_nm"] == 3.0
    assert m["final_angle_error_deg"] == pytest.approx(2.0, rel=1e-9)
    assert m["time_to_target_s"] == pytest.approx(0.95)
    assert m["success"] == 1.0  # within 5° with ω = 0 at T
    scale = math.radians(135.0)  # the elbow's bound scale
    assert m["violation_final_state"] == pytest.approx(math.radians(2.0) / scale)
    assert m["violation_initial_state"] == pytest.approx(math.radians(2.0) / scale)
    assert m["violation_bounds"] == 0.0
    assert m["max_constraint_violation"] == pytest.approx(math.radians(2.0) / scale)


def test_reach_failure_bounds_and_smoothness(reach):
    t = np.linspace(0.0, 1.0, 11)
    u = np.where(np.arange(11) % 2 == 0, 0.0, 1.2)  # alternating: 1.2 exceeds the bound
    traj = hand_made(reach, t, theta_elbow=np.radians(10.0 + 0 * t), u_BIC=u)
    m = trajectory_metrics(reach, traj)
    assert m["success"] == 0.0 and math.isnan(m["time_to_target_s"])
    assert m["violation_bounds"] == pytest.approx(0.2)  # 0.2 above u ≤ 1, scale 1
    assert m["excitation_variation"] == pytest.approx(10 * 1.2)
    assert m["excitation_smoothness"] == pytest.approx(10 * 1.2**2 / 0.1)  # Σ Δu²/Δt
    assert m["cost_smoothness"] == pytest.approx(m["excitation_smoothness"])
    assert m["objective"] == pytest.approx(m["cost_effort"] + 1e-4 * m["cost_smoothness"])


def test_circle_tracking_periodicity_and_torques():
    task = FAMILIES["circle"].build()
    shifted = FAMILIES["circle"].build(centre=(0.31, -0.30))  # the circle 1 cm further out
    t = np.linspace(0.0, task.duration, 101)
    q = np.asarray(shifted.joint_reference.map(len(t))(t[None, :], np.zeros((1, len(t))))).T
    hand = shifted.reference_values(t)
    traj = hand_made(task, t, theta_shoulder=q[:, 0], theta_elbow=q[:, 1], hand_x=hand[:, 0],
                     hand_y=hand[:, 1], a_AD=0.1 * t, tau_muscle_shoulder=-2.5 * t,
                     tau_muscle_elbow=np.sin(2 * np.pi * t))
    m = trajectory_metrics(task, traj)
    assert m["rms_tracking_error_m"] == pytest.approx(0.01, rel=1e-9)
    assert m["max_tracking_error_m"] == pytest.approx(0.01, rel=1e-9)
    assert m["cost_tracking"] == pytest.approx(1e-4, rel=1e-6)  # ∫ (1 cm)² dt over 1 s
    assert m["objective"] == pytest.approx(1e4 * m["cost_tracking"])  # no effort, smooth
    assert m["violation_periodicity"] == pytest.approx(0.1)  # a_AD(T) − a_AD(0), scale 1
    assert m["peak_tau_muscle_shoulder_nm"] == pytest.approx(2.5)
    assert m["peak_tau_muscle_elbow_nm"] == pytest.approx(1.0, abs=1e-3)
    assert "reached" not in m and "time_to_target_s" not in m  # the circle has no target


@pytest.mark.parametrize("offset_m, held", [(0.005, 1.0), (0.02, 0.0)])
def test_circle_success_is_rms_within_one_centimetre(offset_m, held):
    task = FAMILIES["circle"].build()
    centre = task.metadata["centre_m"]
    shifted = FAMILIES["circle"].build(centre=(centre[0] + offset_m, centre[1]))
    t = np.linspace(0.0, task.duration, 101)
    hand = shifted.reference_values(t)
    traj = hand_made(task, t, hand_x=hand[:, 0], hand_y=hand[:, 1])
    m = trajectory_metrics(task, traj)
    assert m["rms_tracking_error_m"] == pytest.approx(offset_m, rel=1e-9)
    assert m["success"] == held


def test_metrics_refuse_another_models_trajectory(reach):
    circle = FAMILIES["circle"].build()
    traj = hand_made(circle, np.linspace(0, 1, 5))
    with pytest.raises(ParameterError, match="not those of task 'reach'"):
        trajectory_metrics(reach, traj)


def test_ratio_conventions():
    assert ratio(2.0, 1.0) == 2.0
    assert ratio(0.0, 0.0) == 1.0
    assert math.isnan(ratio(1.0, 0.0)) and math.isnan(ratio(math.nan, 1.0))


def test_an_ocp_compared_with_itself_gives_ratios_one_and_gap_zero(tmp_path):
    comparison = compare("reach", instances=3, seed=4, out=tmp_path, scheme="trapezoidal",
                         nodes=20, progress=False)
    summary = comparison.summary()
    finite = {k: v["ratio"] for k, v in summary.items() if not math.isnan(v["ratio"])}
    assert {"objective", "effort", "metabolic_cost_w_per_kg", "success"} <= set(finite)
    assert all(value == 1.0 for value in finite.values()), finite
    # the optimum's final error and violations are zero for the task: no ratio, difference 0
    for key in ("final_angle_error_deg", "max_constraint_violation"):
        assert math.isnan(summary[key]["ratio"]) and summary[key]["difference"] == 0.0
        assert "difference, not ratio" in summary[key]["note"]
    gap = comparison.gap()
    assert gap["gap_median"] == 0.0 and gap["gap_max"] == 0.0 and gap["gap_of_means"] == 0.0
    assert gap["absolute_max"] == 0.0
    assert gap["floor"] == pytest.approx(np.mean([s.reference["objective"]
                                                  for s in comparison.scores]))
    for name in ("metrics.json", "instances.csv", "report.md", "report.html"):
        assert (tmp_path / name).exists()
    html = (tmp_path / "report.html").read_text()
    assert "data:image/png;base64," in html and "figures/" not in html
    assert len((tmp_path / "instances.csv").read_text().splitlines()) == 4
    assert (tmp_path / "figures" / "distributions.png").exists()
    # the rerun reuses the three stored optima
    again = compare("reach", instances=3, seed=4, out=tmp_path, scheme="trapezoidal",
                    nodes=20, progress=False)
    assert again.settings["ocp_solved"] == 0
    assert again.summary()["objective"]["reference_mean"] == \
        summary["objective"]["reference_mean"]
    # so does a new directory given the first as --ocp, and a different draw solves anew
    elsewhere = compare("reach", ocp_dir=tmp_path, instances=3, seed=4, out=tmp_path / "b",
                        scheme="trapezoidal", nodes=20, progress=False)
    assert elsewhere.settings["ocp_solved"] == 0
    other = compare("reach", ocp_dir=tmp_path, instances=1, seed=5, out=tmp_path / "c",
                    scheme="trapezoidal", nodes=20, progress=False)
    assert other.settings["ocp_solved"] == 1


def test_compare_checks_its_options(tmp_path):
    with pytest.raises(ParameterError, match="--instances"):
        compare("reach", instances=0, out=tmp_path)
    with pytest.raises(ParameterError, match="--fixed"):
        compare("reach", instances=1, out=tmp_path, fixed={"phase": 1.0})
    with pytest.raises(ParameterError, match="--policy"):
        compare("reach", tmp_path / "missing", instances=1, out=tmp_path)


def test_the_command_line_options_reach_compare(tmp_path):
    import argparse

    from brachium.cli.compare import add_compare_arguments, run_compare_from_args

    parser = argparse.ArgumentParser()
    add_compare_arguments(parser)
    args = parser.parse_args(["--task", "reach", "--instances", "2", "--fixed",
                              "target_deg=100", "--scheme", "trapezoidal", "--nodes", "20",
                              "--no-progress", "--out", str(tmp_path)])
    comparison = run_compare_from_args(args)
    assert [s.options["target_deg"] for s in comparison.scores] == [100.0, 100.0]
    with pytest.raises(ParameterError, match="--fixed"):
        run_compare_from_args(parser.parse_args(["--fixed", "target_deg", "--out",
                                                 str(tmp_path)]))


class _ConstantPolicy:
    """A stand-in for ``brachium.rl.load_policy``'s policy: constant excitations."""

    family = "reach"
    algo = "constant"

    def __init__(self) -> None:
        self.env_options = {"target_deg": 100.0}
        self.task = FAMILIES["reach"].build(target_deg=100.0)


def _constant_rollout(policy, instances, deterministic=True):
    from brachium.models.simulate import simulate

    assert deterministic
    out = []
    for options in instances:
        task = FAMILIES["reach"].build(**options)
        x0, _ = FAMILIES["reach"].start(task, options)
        traj = simulate(task.model, x0, np.array([0.3, 0.05]), task.duration, dt=0.01)
        out.append(Trajectory(traj.t, traj.x, traj.u, traj.y, traj.state_names,
                              traj.control_names, traj.output_names,
                              {**dict(traj.metadata), "instance": dict(options)}))
    return out


def test_a_policy_is_scored_against_the_optimum_on_its_instances(tmp_path, monkeypatch):
    """The policy path of compare with a stand-in policy (constant excitations): the fixed
    instance option of the policy is kept, both sides are scored on the same tasks from the
    same start state, and the policy's misses show as constraint violations."""
    import brachium.rl as rl

    (tmp_path / "run").mkdir()
    monkeypatch.setattr(rl, "load_policy", lambda run_dir: _ConstantPolicy(), raising=False)
    monkeypatch.setattr(rl, "rollout", _constant_rollout, raising=False)
    comparison = compare("reach", tmp_path / "run", instances=2, seed=1, out=tmp_path / "out",
                         scheme="trapezoidal", nodes=25, progress=False)
    assert comparison.labels == ("OCP", "CONSTANT")
    assert [s.options["target_deg"] for s in comparison.scores] == [100.0, 100.0]
    summary = comparison.summary()
    assert summary["success"]["reference_mean"] == 1.0
    assert summary["effort"]["candidate_mean"] == pytest.approx(0.5 * (0.3**2 + 0.05**2),
                                                                rel=1e-9)
    for score in comparison.scores:
        assert score.candidate["violation_initial_state"] < 1e-9  # the same start state
        assert score.candidate["final_angle_error_deg"] > 1.0  # open loop misses the target
    assert summary["max_constraint_violation"]["candidate_max"] > 1e-3
    report = (tmp_path / "out" / "report.md").read_text()
    assert "CONSTANT against OCP" in report and "violates the OCP's constraints" in report


def synthetic(reference: dict[str, list[float]], candidates: list[dict[str, list[float]]],
              runs: list[Run] | None = None, scales: dict[str, float] | None = None
              ) -> Comparison:
    """A Comparison of given metric values: ``reference`` and each run's, per instance."""
    n = len(reference["objective"])
    runs = runs or [Run("PPO", f"run{i}", i) for i in range(len(candidates))]
    scores = [InstanceScore(i, {"target_deg": float(i)},
                            {k: v[i] for k, v in reference.items()},
                            [{k: v[i] for k, v in c.items()} for c in candidates])
              for i in range(n)]
    return Comparison("reach", "OCP", runs, scores, dict(scales or {}), {"seed": 0})


def _ratio_cells(markdown: str) -> list[str]:
    """The ratio column of the report's metrics table."""
    section = markdown.split("## Metrics")[1].split("## Runs")[0]
    rows = [line for line in section.splitlines() if line.startswith("| ")][1:]
    return [row.split(" | ")[6] for row in rows]


def test_a_ratio_is_printed_only_above_its_metrics_scale(reach, tmp_path):
    """The issue's numbers: an optimum's final angle error of 1e-15° and violation of 5e-9
    gave ratios 4.5e15 and 1e7; below the metric's scale only the difference is printed."""
    scales = reference_scales(reach)
    assert scales["final_angle_error_deg"] == pytest.approx(5.0)  # the reach's tolerance
    assert scales["max_constraint_violation"] == CONSTRAINT_TOLERANCE == 1e-4
    comparison = synthetic(
        {"objective": [0.02, 0.03], "effort": [0.02, 0.03],
         "final_angle_error_deg": [1e-15, 2e-15], "max_constraint_violation": [5e-9, 4e-9]},
        [{"objective": [0.3, 0.4], "effort": [0.3, 0.4], "final_angle_error_deg": [7.0, 8.8],
          "max_constraint_violation": [0.05, 0.06]}], scales=scales)
    summary = comparison.summary()
    assert summary["effort"]["ratio"] == pytest.approx(14.0)
    for key, difference in (("final_angle_error_deg", 7.9),
                            ("max_constraint_violation", 0.055 - 4.5e-9)):
        assert math.isnan(summary[key]["ratio"]), key
        assert summary[key]["difference"] == pytest.approx(difference, rel=1e-9)
        assert "< scale" in summary[key]["note"] and "difference, not ratio" in \
            summary[key]["note"]
    # above the scale a final error has a ratio again
    above = synthetic({"objective": [1.0, 1.0], "final_angle_error_deg": [6.0, 6.0]},
                      [{"objective": [1.0, 1.0], "final_angle_error_deg": [12.0, 12.0]}],
                      scales=scales)
    assert above.summary()["final_angle_error_deg"]["ratio"] == pytest.approx(2.0)
    with run_directory(tmp_path / "r", command="compare", mode="update") as run:
        write_comparison(run, comparison, [], [], [[]], figure_instances=0)
    markdown = (tmp_path / "r" / "report.md").read_text()
    cells = _ratio_cells(markdown)
    assert len(cells) == 4 and cells.count("–") == 2
    assert all(c == "–" or float(c) < 1e6 for c in cells), cells
    assert "the target's tolerance [deg]" in markdown and "constr_viol_tol" in markdown


def test_the_headline_gap_is_stable_when_the_smallest_optimum_is_removed():
    """Ten instances, five of them with a tiny optimum (short movements: J* ~ 1e-5) and a
    candidate 0.01 + 2 J*: the unfloored median gap (J − J*)/J* jumps from about 100 to 3.5
    when the smallest optimum is dropped; the conditioned headline moves by less than 20 %."""
    j_ref = [1e-5, 2e-5, 3e-5, 4e-5, 5e-5, 0.004, 0.010, 0.016, 0.022, 0.028]

    def headline(optima: list[float]) -> tuple[float, float]:
        comparison = synthetic({"objective": optima}, [{"objective": [0.01 + 2 * j
                                                                      for j in optima]}])
        raw = float(np.median([(0.01 + j) / j for j in optima]))
        return comparison.gap()["gap_median"], raw

    full, raw_full = headline(j_ref)
    smaller, raw_smaller = headline(j_ref[1:])
    assert raw_full > 90 and raw_smaller < 4  # the ill-conditioned figure
    assert abs(smaller - full) / full < 0.2, (full, smaller)
    floor = float(np.mean(j_ref))  # the mean optimum, 0.008015
    # the median of 10: the largest tiny instance's ΔJ / floor and 0.028's plain gap
    assert full == pytest.approx(((0.01 + 5e-5) / floor + 0.038 / 0.028) / 2, rel=1e-12)
    comparison = synthetic({"objective": j_ref}, [{"objective": [0.01 + 2 * j for j in j_ref]}])
    gap = comparison.gap()
    assert gap["floor"] == pytest.approx(floor, rel=1e-12)
    assert gap["gap_q25"] <= gap["gap_median"] <= gap["gap_q75"]
    assert gap["gap_median_ci_low"] <= gap["gap_median"] <= gap["gap_median_ci_high"]
    assert gap["gap_of_means"] == pytest.approx(sum(0.01 + j for j in j_ref) / sum(j_ref))
    assert comparison.scores[0].gap(gap["floor"]) == pytest.approx((0.01 + 1e-5) / floor)
    from brachium.compare.report import sentence

    assert f"has median {gap['gap_median']:.3g} (IQR" in sentence(comparison)


def test_seeds_pool_into_one_controller_with_an_interval():
    """Two seeds of one controller and a second controller: per-run values, the pooled IQM
    and its bootstrap interval, per controller."""
    ref = {"objective": [1.0, 2.0, 3.0, 4.0], "success": [1.0] * 4}
    seed0 = {"objective": [2.0, 4.0, 6.0, 8.0], "success": [1.0, 0.0, 1.0, 1.0]}
    seed1 = {"objective": [3.0, 6.0, 9.0, 12.0], "success": [0.0, 0.0, 1.0, 1.0]}
    other = {"objective": [1.0, 2.0, 3.0, 4.0], "success": [1.0] * 4}
    comparison = synthetic(ref, [seed0, seed1, other],
                           runs=[Run("PPO", "ppo-0", 0), Run("PPO", "ppo-1", 1),
                                 Run("APG", "apg-0", 0)])
    assert comparison.controllers == ["PPO", "APG"]
    assert comparison.labels == ("OCP", "PPO", "APG")
    ppo = comparison.summary("PPO")["objective"]
    assert ppo["run_means"] == [5.0, 7.5]
    assert ppo["candidate_mean"] == pytest.approx(6.25) and ppo["ratio"] == pytest.approx(2.5)
    assert ppo["candidate_iqm"] == pytest.approx(np.mean([4.0, 6.0, 6.0, 8.0]))
    assert ppo["candidate_ci_low"] < ppo["candidate_iqm"] < ppo["candidate_ci_high"]
    assert comparison.summary("PPO")["success"]["candidate_mean"] == pytest.approx(5 / 8)
    # floor 2.5: gaps of seed 0 are 1/2.5, 2/2.5, 1, 1; of seed 1 2/2.5, 4/2.5, 2, 2
    assert comparison.gap("PPO")["gap_median"] == pytest.approx(1.0)
    assert comparison.gap("APG")["gap_max"] == 0.0
    rows = comparison.per_run()
    assert [(r["controller"], r["seed"]) for r in rows] == [("PPO", 0), ("PPO", 1), ("APG", 0)]
    assert [r["gap_median"] for r in rows] == pytest.approx([0.9, 1.8, 0.0])
    with pytest.raises(KeyError, match="no controller 'SAC'"):
        comparison.summary("SAC")


class _Excitation:
    """A stand-in policy of constant excitations ``u``, of algorithm ``algo``."""

    family = "reach"

    def __init__(self, algo: str, u: tuple[float, float], seed: int) -> None:
        self.algo, self.u, self.config = algo, np.array(u), {"seed": seed}
        self.env_options = {"target_deg": 100.0}
        self.task = FAMILIES["reach"].build(target_deg=100.0)


def _excitation_rollout(policy, instances, deterministic=True):
    from brachium.models.simulate import simulate

    out = []
    for options in instances:
        task = FAMILIES["reach"].build(**options)
        x0, _ = FAMILIES["reach"].start(task, options)
        traj = simulate(task.model, x0, policy.u, task.duration, dt=0.01)
        out.append(Trajectory(traj.t, traj.x, traj.u, traj.y, traj.state_names,
                              traj.control_names, traj.output_names,
                              {**dict(traj.metadata), "instance": dict(options)}))
    return out


def test_several_controllers_and_seeds_in_one_report(tmp_path, monkeypatch):
    """``--policy`` repeated: two seeds of one algorithm and a labelled second controller
    on the same instances, every one scored, tabled and drawn."""
    import argparse

    import brachium.rl as rl
    from brachium.cli.compare import add_compare_arguments, labelled_policies, run_compare_from_args

    stand_ins = {"ppo-0": _Excitation("ppo", (0.3, 0.05), 0),
                 "ppo-1": _Excitation("ppo", (0.35, 0.05), 1),
                 "weak": _Excitation("ppo", (0.1, 0.1), 7)}
    for name in stand_ins:
        (tmp_path / name).mkdir()
    monkeypatch.setattr(rl, "load_policy", lambda run_dir: stand_ins[Path(run_dir).name],
                        raising=False)
    monkeypatch.setattr(rl, "rollout", _excitation_rollout, raising=False)
    values = [str(tmp_path / "ppo-0"), str(tmp_path / "ppo-1"), f"WEAK={tmp_path / 'weak'}"]
    assert labelled_policies(values[:2]) == values[:2]
    assert labelled_policies(values) == {"": values[:2], "WEAK": [str(tmp_path / "weak")]}
    parser = argparse.ArgumentParser()
    add_compare_arguments(parser)
    args = parser.parse_args([*[a for v in values for a in ("--policy", v)], "--instances",
                              "3", "--seed", "2", "--scheme", "trapezoidal", "--nodes", "25",
                              "--no-progress", "--out", str(tmp_path / "out")])
    comparison = run_compare_from_args(args)
    assert comparison.controllers == ["PPO", "WEAK"]
    assert [(r.name, r.seed) for r in comparison.runs] == [("ppo-0", 0), ("ppo-1", 1),
                                                           ("weak", 7)]
    efforts = comparison.summary("PPO")["effort"]["run_means"]
    assert efforts == pytest.approx([0.5 * (0.3**2 + 0.05**2), 0.5 * (0.35**2 + 0.05**2)],
                                    rel=1e-9)
    assert comparison.summary("WEAK")["effort"]["candidate_mean"] == pytest.approx(0.01,
                                                                                   rel=1e-9)
    assert all(s.options["target_deg"] == 100.0 for s in comparison.scores)
    out = tmp_path / "out"
    report = (out / "report.md").read_text()
    assert report.count("| effort | PPO |") == 1 and report.count("| effort | WEAK |") == 1
    assert "PPO (2 seeds) reaches" in report and "WEAK reaches" in report
    assert "OCP solid, PPO, ppo-0 dashed, WEAK dotted" in report  # the overlaid figures
    rows = (out / "instances.csv").read_text().splitlines()
    assert len(rows) == 1 + 3 * 3  # instance × run
    metrics = __import__("json").loads((out / "metrics.json").read_text())
    assert set(metrics["controllers"]) == {"PPO", "WEAK"}
    assert len(metrics["instances"][0]["runs"]) == 3
    html = (out / "report.html").read_text()
    assert html.count("<img ") == 5  # the distributions and four overlays of instance 0
    # the library keeps the one-directory form, and refuses both forms at once
    with pytest.raises(ParameterError, match="not both"):
        compare("reach", tmp_path / "ppo-0", policies=[tmp_path / "weak"], out=tmp_path / "x")
