"""Trajectory optimisation: every transcription against closed-form optima, measured orders,
and the circle and reach tasks."""

import json
import math

import numpy as np
import pytest
from ocp_problems import double_integrator_task, lqr_task

from brachium import ocp, tasks
from brachium.cli import main
from brachium.errors import ParameterError, UnknownOptionError
from brachium.tasks import with_exoskeleton

SCHEMES = ["trapezoidal", "hermite-simpson", "radau-1", "radau-2", "radau-3",
           "multiple-shooting"]


@pytest.mark.parametrize("scheme", SCHEMES)
def test_every_scheme_converges_at_its_declared_order(scheme):
    task, exact = lqr_task()
    errors = [abs(ocp.solve(task, ocp.transcription(scheme, n)).objective - exact)
              for n in (4, 8, 16)]
    declared = ocp.transcription(scheme, 4).order
    measured = math.log2(errors[1] / errors[2])
    assert measured == pytest.approx(declared, abs=0.2)
    assert errors[2] < 0.02


@pytest.mark.parametrize("scheme", SCHEMES)
def test_minimum_energy_double_integrator(scheme):
    task, exact = double_integrator_task()
    sol = ocp.solve(task, ocp.transcription(scheme, 16))
    assert sol.success
    # u = 6 - 12 t is a polynomial: schemes that interpolate it exactly hit J = 12
    exact_schemes = ("hermite-simpson", "radau-2", "radau-3")
    tol = 1e-8 if scheme in exact_schemes else 12 * 0.06
    assert sol.objective == pytest.approx(exact, abs=tol)
    if scheme in exact_schemes:
        traj = sol.trajectory
        assert np.max(np.abs(traj.u[:, 0] - (6 - 12 * traj.t))) < 1e-7
        assert sol.dynamic_consistency_error < 1e-5


def test_cost_terms_shared_with_trajectory_evaluation():
    task = tasks.reach()
    sol = ocp.solve(task, ocp.transcription("trapezoidal", 60))
    p = task.parameter_values(sol.trajectory.t[:1])[0]
    effort = next(t for t in task.terms if t.name == "effort")
    # the trapezoidal scheme's quadrature is the Trajectory's trapezoidal rule
    assert effort.evaluate(sol.trajectory, p) == pytest.approx(sol.cost_terms["effort"],
                                                                rel=1e-9)


@pytest.fixture(scope="module")
def reach_solutions():
    return {s: ocp.solve(tasks.reach(), ocp.transcription(s, 100))
            for s in ("hermite-simpson", "radau", "trapezoidal", "multiple-shooting")}


def test_reach_constraints_and_agreement(reach_solutions):
    hs = reach_solutions["hermite-simpson"]
    for scheme, sol in reach_solutions.items():
        assert sol.success
        assert sol.max_constraint_violation < 1e-6
        assert sol.metrics["final_angle_error_deg"] < 1e-4
        assert abs(sol.trajectory["omega_elbow"][-1]) < 1e-6
        # the jerk term depends on the excitations directly (through da/dt): with multiple
        # shooting's piecewise-constant controls it is 4.6 % higher (effort within 0.5 %)
        tol = 0.05 if scheme == "multiple-shooting" else 0.02
        assert sol.objective == pytest.approx(hs.objective, rel=tol)
        assert sol.cost_terms["effort"] == pytest.approx(hs.cost_terms["effort"], rel=0.02)
    assert reach_solutions["radau"].objective == pytest.approx(hs.objective, rel=0.01)
    assert hs.dynamic_consistency_error < 1e-3
    assert reach_solutions["radau"].dynamic_consistency_error < 1e-3


@pytest.fixture(scope="module")
def circle_solution():
    return ocp.solve(tasks.circle(), ocp.transcription("hermite-simpson", 100))


def test_default_circle_tracks_within_a_millimetre(circle_solution):
    sol = circle_solution
    assert sol.success
    assert sol.metrics["rms_tracking_error_m"] < 1e-3
    assert sol.dynamic_consistency_error < 1e-3
    x = sol.trajectory.x
    assert np.max(np.abs(x[-1] - x[0])) < 1e-8  # periodic
    assert np.all(sol.trajectory.u >= 0) and np.all(sol.trajectory.u <= 1)


def test_circle_costs_agree_across_schemes(circle_solution):
    radau = ocp.solve(tasks.circle(), ocp.transcription("radau", 100))
    assert radau.success
    assert radau.objective == pytest.approx(circle_solution.objective, rel=0.01)


def test_warm_start_takes_fewer_iterations():
    # the earlier model and cost: on the default reach the cold start already converges in
    # 23-45 iterations and the interpolated 40-interval optimum does not beat it
    from brachium.tasks.reach import default_model

    task = tasks.reach(default_model(passive="seed"), jerk_weight=0.0, final_rest_weight=0.0)
    coarse = ocp.solve(task, ocp.transcription("hermite-simpson", 40))
    cold = ocp.solve(task, ocp.transcription("hermite-simpson", 120))
    warm = ocp.solve(task, ocp.transcription("hermite-simpson", 120), guess=coarse.trajectory)
    assert warm.success and cold.success
    assert warm.iterations < cold.iterations
    assert warm.objective == pytest.approx(cold.objective, rel=1e-4)


def test_exoskeleton_torque_law_on_the_grid():
    gain, target = 0.5, math.radians(110)
    exo = ocp.solve(with_exoskeleton(tasks.reach(), "elbow", gain),
                    ocp.transcription("trapezoidal", 100))
    assert exo.success
    traj = exo.trajectory
    assert np.allclose(traj["tau_exo_elbow"], gain * (target - traj["theta_elbow"]), atol=1e-12)
    delayed = with_exoskeleton(tasks.reach(), "elbow", gain, delay=0.02)
    sol = ocp.solve(delayed, ocp.transcription("hermite-simpson", 50))  # spacing 5 ms
    assert sol.success and sol.dynamic_consistency_error < 1e-2
    traj = sol.trajectory
    lagged = np.interp(traj.t - 0.02, traj.t, traj["theta_elbow"])  # before 0: the start
    assert np.allclose(traj["tau_exo_elbow"], gain * (target - lagged), atol=1e-12)
    # the lag shows: at least half of K δ max|ω| (the first-order difference of the torques)
    lag_effect = np.max(np.abs(traj["tau_exo_elbow"] - gain * (target - traj["theta_elbow"])))
    assert lag_effect > 0.5 * gain * 0.02 * np.max(np.abs(traj["omega_elbow"]))
    with pytest.raises(ParameterError, match="multiple of the grid spacing"):
        ocp.solve(with_exoskeleton(tasks.reach(), "elbow", 0.5, delay=0.0123),
                  ocp.transcription("trapezoidal", 100))
    with pytest.raises(ParameterError, match="equally spaced"):
        ocp.solve(delayed, ocp.transcription("radau", 50))


def test_hermite_simpson_linear_midpoint_controls():
    """Moco's default: each midpoint control is the mean of its interval's node controls. On
    the effort-only reach the free midpoints chatter and reach a lower ∫Σu² (docs/performance.md,
    "Moco comparison"); tied, they cannot."""
    task = tasks.reach(smoothness_weight=0.0, jerk_weight=0.0, final_rest_weight=0.0)
    free = ocp.solve(task, ocp.transcription("hermite-simpson", 20))
    tied = ocp.solve(task, ocp.transcription("hermite-simpson", 20, midpoint_controls="linear"))
    assert free.success and tied.success
    u_free, u_tied = free.trajectory.u, tied.trajectory.u
    assert np.max(np.abs(u_tied[1::2] - (u_tied[:-1:2] + u_tied[2::2]) / 2)) < 1e-7
    assert np.max(np.abs(u_free[1::2] - (u_free[:-1:2] + u_free[2::2]) / 2)) > 0.05
    assert tied.objective > 1.1 * free.objective
    assert tied.dynamic_consistency_error < free.dynamic_consistency_error
    assert "midpoint_controls='linear'" in tied.trajectory.metadata["scheme"]
    # a linear optimal control lies in the tied space: the double integrator keeps J = 12
    di, exact = double_integrator_task()
    sol = ocp.solve(di, ocp.transcription("hermite-simpson", 16, midpoint_controls="linear"))
    assert sol.objective == pytest.approx(exact, abs=1e-8)
    with pytest.raises(ParameterError, match="hermite-simpson only"):
        ocp.transcription("trapezoidal", 10, midpoint_controls="linear")
    with pytest.raises(UnknownOptionError, match="midpoint_controls"):
        ocp.transcription("hermite-simpson", 10, midpoint_controls="cubic")


def test_bad_tasks_rejected_before_solving():
    with pytest.raises(ParameterError, match="arm reaches from"):
        tasks.circle(centre=(0.5, -0.5))  # the released code's circle, out of Table II's reach
    with pytest.raises(ParameterError, match="target_deg must lie in"):
        tasks.reach(target_deg=170)
    with pytest.raises(UnknownOptionError, match="Did you mean 'hermite-simpson'"):
        ocp.transcription("hermite", 10)
    with pytest.raises(ParameterError, match="degree"):
        ocp.transcription("radau-12", 10)


def test_lan2008_circle_is_reachable():
    task = tasks.circle(preset="lan2008")
    assert task.duration == 0.5
    assert task.metadata["centre_m"] == [0.5, -0.5]


def test_cli_optimise_reach(tmp_path):
    out = tmp_path / "reach"
    code = main(["optimise", "reach", "--target-deg", "100", "--duration", "0.4", "--nodes",
                 "40", "--quiet", "--out", str(out)])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    for key in ("task", "model", "scheme", "nodes", "status", "success", "iterations",
                "solve_time_s", "objective", "cost_terms", "final_angle_error_deg",
                "dynamic_consistency_error", "metrics"):
        assert key in summary
    assert summary["success"] and summary["final_angle_error_deg"] < 1e-4
    scored = summary["metrics"]  # the one scoring path, as evaluate and compare report it
    assert scored["success"] == 1.0 and scored["final_angle_error_deg"] < 1e-4
    assert scored["effort"] == pytest.approx(summary["cost_terms"]["effort"], rel=0.02)
    assert scored["objective"] == pytest.approx(summary["objective"], rel=0.02)
    assert 0 < scored["metabolic_cost_w_per_kg"] and 0 < scored["peak_fibre_strain"] < 1
    assert (out / "figures" / "joint_angles.png").exists()
    # the command solves the task family's own model (physiological passive dynamics) unless
    # --passive says otherwise: the same optimum as tasks.reach
    assert summary["model_options"]["passive"] == "physiological"
    ref = ocp.solve(tasks.reach(target_deg=100, duration=0.4),
                    ocp.transcription("hermite-simpson", 40))
    assert summary["objective"] == pytest.approx(ref.objective, rel=1e-6)


def test_cli_failed_solve_exit_1_keeps_last_iterate(tmp_path):
    out = tmp_path / "fail"
    assert main(["optimise", "reach", "--nodes", "30", "--max-iter", "2", "--quiet",
                 "--no-figures", "--out", str(out)]) == 1
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["success"] and summary["status"] == "Maximum_Iterations_Exceeded"
    meta = json.loads((out / "trajectory.json").read_text())
    assert meta["complete"] is False


def test_cli_unreachable_circle_exit_2(tmp_path, capsys):
    assert main(["optimise", "circle", "--centre", "0.6,-0.6", "--quiet", "--out",
                 str(tmp_path)]) == 2
    assert "arm reaches from" in capsys.readouterr().err


def test_compliant_tendon_explicit_equals_implicit():
    from brachium import models

    elbow = models.elbow(curves="degroote2016", tendon="compliant", activation_dynamics=True)
    # no jerk term: it differentiates the explicit tendon-force rate (clamped), which the
    # implicit form does not have
    task = tasks.reach(elbow, jerk_weight=0.0)
    explicit = ocp.solve(task, ocp.transcription("hermite-simpson", 60))
    implicit = ocp.solve(task, ocp.transcription("hermite-simpson", 60), dynamics="implicit")
    assert explicit.success and implicit.success
    assert implicit.objective == pytest.approx(explicit.objective, rel=1e-3)
    assert implicit.dynamic_consistency_error < 1e-3
    with pytest.raises(ParameterError, match="collocation scheme"):
        ocp.solve(task, ocp.transcription("multiple-shooting", 10), dynamics="implicit")


def test_every_initial_guess_reaches_the_same_optimum():
    task = tasks.reach()
    scheme = ocp.transcription("hermite-simpson", 50)
    objectives = {g: ocp.solve(task, scheme, guess=g).objective
                  for g in ("task", "bounds", "simulation")}
    assert max(objectives.values()) == pytest.approx(min(objectives.values()), rel=5e-4)
    with pytest.raises(UnknownOptionError, match="initial guess"):
        ocp.solve(task, scheme, guess="zeros")


def test_static_optimisation_guess_reproduces_the_accelerations():
    from brachium.models.arm import arm
    from brachium.ocp.guess import static_activations

    model = arm(activation_dynamics=True)
    x = model.state(theta_shoulder=0.4, theta_elbow=1.2, omega_shoulder=0.5)
    u0 = np.zeros(model.nu)
    passive = np.asarray(model.dynamics(x, u0, model.p_default)).ravel()[2:4]
    target = passive + np.array([[2.0, -3.0]])  # needs the muscles, within their strength
    a = static_activations(model, x[None, :], target, model.p_default, weight=1e6)
    x_a = x.copy()
    x_a[[model.state_index(f"a_{m}") for m in ("AD", "PD", "BB", "TB")]] = a[0]
    achieved = np.asarray(model.dynamics(x_a, a[0], model.p_default)).ravel()[2:4]
    assert np.max(np.abs(achieved - target[0])) < 1e-3
    assert np.all(a >= 0) and np.all(a <= 1)


def test_metabolic_term_integrates_the_model_output():
    from brachium import models, simulate
    from brachium.tasks import costs

    arm = models.arm(activation_dynamics=True)
    traj = simulate(arm, None, [0.3, 0.1, 0.5, 0.2], 0.4)
    term = costs.metabolic(arm, 1.0)
    expected = np.trapezoid(traj["metabolic_power"], traj.t)
    assert expected > 0
    assert term.evaluate(traj, arm.p_default) == pytest.approx(expected, rel=1e-12)


def test_optimise_trajectory_entry_point_bad_input(capsys):
    from brachium.cli import optimise_main

    assert optimise_main(["reach", "--target-deg", "150", "--quiet"]) == 2
    assert "target_deg must lie in [0.0, 135.0]" in capsys.readouterr().err
