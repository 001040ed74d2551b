"""Metrics of hand-made Trajectories with known values, and an OCP compared with itself."""

from __future__ import annotations

import math

import numpy as np
import pytest

from brachium.compare import compare, trajectory_metrics
from brachium.compare.metrics import ratio
from brachium.errors import ParameterError
from brachium.tasks import FAMILIES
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
    assert "success" not in m  # the circle has no target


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
    gap = comparison.gap()
    assert gap["gap_mean"] == 0.0 and gap["gap_max"] == 0.0 and gap["gap_of_means"] == 0.0
    for name in ("metrics.json", "instances.csv", "report.md", "report.html"):
        assert (tmp_path / name).exists()
    html = (tmp_path / "report.html").read_text()
    assert "data:image/png;base64," in html and "figures/" not in html
    assert len((tmp_path / "instances.csv").read_text().splitlines()) == 4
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

    from brachium.compare.run import add_compare_arguments, run_compare_from_args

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
