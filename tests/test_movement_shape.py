"""Physiological passive dynamics, rest that is rest, and the shape of the optimal movements
(docs/models.md §8.1, docs/validation.md "Movement shape")."""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np
import pytest

import brachium.tasks  # noqa: F401  (registers the family modules)
from brachium import ocp
from brachium.analysis.movement_shape import (
    MIN_JERK_PEAK_RATIO,
    count_reversals,
    hand_movement_shape,
    joint_movement_shape,
    minimum_jerk_speed,
)
from brachium.errors import ParameterError
from brachium.models import arm, elbow
from brachium.models.elbow import ELBOW_MUSCLES
from brachium.models.equilibrium import PostureNotHeldError, hold_posture
from brachium.models.passive import (
    JOINT_DAMPING,
    PASSIVE_PRESETS,
    JointPassive,
    PassivePreset,
    passive_torque,
    relaxed_angle,
)

reach = sys.modules["brachium.tasks.reach"]
p2p = sys.modules["brachium.tasks.point_to_point"]


# ---------------------------------------------------------------- passive dynamics

@pytest.mark.parametrize("model", [
    reach.default_model(), elbow(passive="physiological"), p2p.default_model(),
    arm(curves="degroote2016", geometry="calibrated", passive="physiological"),
], ids=["reach", "elbow-noorani", "arm-p2p", "arm-degroote-calibrated"])
def test_physiological_passive_elbow_inside_wiegner_watts(model) -> None:
    """Relaxed angle 107° ± 10° and stiffness 0.40–1.8 N m/rad (Wiegner & Watts 1986)."""
    angle, stiffness = relaxed_angle(model, "elbow")
    assert 97.0 <= math.degrees(angle) <= 117.0
    assert 0.40 <= stiffness <= 1.8


def test_seed_preset_is_the_earlier_model_and_outside_the_anchors_away_from_neutral() -> None:
    """``passive="seed"`` keeps the fibres' passive force: its passive torque at 40° exceeds
    the stiffest Wiegner & Watts spring about its own neutral angle by a factor > 1.5."""
    seed = reach.default_model(passive="seed")
    angle, _ = relaxed_angle(seed, "elbow")
    tau40 = float(passive_torque(seed, "elbow", np.radians([40.0]))[0])
    assert tau40 > 1.5 * 1.8 * (angle - math.radians(40.0))
    old = elbow(curves="degroote2016", activation_dynamics=True)
    x = np.array([0.7, 0.3, 0.2, 0.1])
    u = np.array([0.3, 0.2])
    assert np.allclose(np.asarray(seed.dynamics(x, u, seed.p_default)),
                       np.asarray(old.dynamics(x, u, old.p_default)), rtol=0, atol=1e-12)


def test_joint_element_is_linear_spring_and_damper_and_fibres_carry_no_passive_force() -> None:
    model = reach.default_model()
    inertia = model.options["forearm_inertia_about_elbow"]
    x = np.array([math.radians(30.0), 0.0, 0.0, 0.0])
    u = np.zeros(2)
    y = np.asarray(model.output_function(x, u, model.p_default)).ravel()
    for m in model.muscles:  # silent muscles: no force at all, however stretched
        assert y[model.output_index(f"force_{m}")] == 0.0
    omega = 2.0
    f0 = np.asarray(model.dynamics(x, u, model.p_default)).ravel()
    f1 = np.asarray(model.dynamics(x + np.array([0, omega, 0, 0]), u, model.p_default)).ravel()
    assert (f1[1] - f0[1]) * inertia == pytest.approx(-JOINT_DAMPING * omega, rel=1e-9)
    angle, stiffness = relaxed_angle(model)
    assert f0[1] * inertia == pytest.approx(stiffness * (angle - x[0]), rel=1e-9)


@pytest.mark.parametrize("task", ["point-to-point", "circle"])
def test_arm_joint_elements_elbow_spring_and_damper_shoulder_damper(task: str) -> None:
    """The arm tasks' physiological preset: the elbow's spring about 107° and damper, the
    shoulder's damper only (``tau_passive_<joint>``), and no passive fibre force."""
    model = (p2p.default_model() if task == "point-to-point"
             else sys.modules["brachium.tasks.circle"].default_model())
    assert model.options["passive"] == "physiological"
    x = np.zeros(model.nx)
    q = {"theta_shoulder": 0.4, "theta_elbow": math.radians(60.0), "omega_shoulder": 1.5,
         "omega_elbow": -2.0}
    for name, value in q.items():
        x[model.state_index(name)] = value
    y = np.asarray(model.output_function(x, np.zeros(model.nu), model.p_default)).ravel()
    elbow_k = PASSIVE_PRESETS["physiological"].elbow
    assert y[model.output_index("tau_passive_elbow")] == pytest.approx(
        -elbow_k.stiffness * (q["theta_elbow"] - math.radians(107.0))
        - JOINT_DAMPING * q["omega_elbow"], rel=1e-12)
    assert y[model.output_index("tau_passive_shoulder")] == pytest.approx(
        -JOINT_DAMPING * q["omega_shoulder"], rel=1e-12)
    for m in model.muscles:  # silent muscles carry no force, passive or active
        assert y[model.output_index(f"force_{m}")] == 0.0


def test_fibre_damping_adds_beta_fmax_v_over_vmax_per_muscle() -> None:
    """A preset's ``fibre_damping`` β adds ``β F_max v_M / v_max`` to each rigid fibre (OpenSim's
    ``fiber_damping``; checked against OpenSim in tests/validation/test_moco_model.py): at a
    speed ω the elbow torque gains ``-Σ r² β F_max / v_max · ω``; compliant tendons refuse it."""
    base = PASSIVE_PRESETS["physiological"]
    damped = dataclasses.replace(base, name="damped", fibre_damping=0.01)
    plain = elbow(curves="degroote2016", activation_dynamics=True, passive=base)
    model = elbow(curves="degroote2016", activation_dynamics=True, passive=damped)
    x = np.array([math.radians(70.0), 3.0, 0.2, 0.1])
    u = np.array([0.2, 0.1])
    y = np.asarray(model.output_function(x, u, model.p_default)).ravel()
    expected = -sum(y[model.output_index(f"moment_arm_{m.name}")] ** 2 * 0.01 * m.f_max
                    / m.v_max for m in ELBOW_MUSCLES) * x[1]
    inertia = model.options["forearm_inertia_about_elbow"]
    dw = (np.asarray(model.dynamics(x, u, model.p_default)).ravel()[1]
          - np.asarray(plain.dynamics(x, u, plain.p_default)).ravel()[1])
    assert dw * inertia == pytest.approx(expected, rel=1e-9)
    assert -0.05 < expected / x[1] < -0.01  # ~0.03 N m s/rad: 6 % of the joint viscosity
    with pytest.raises(ParameterError, match="rigid tendons only"):
        elbow(curves="degroote2016", tendon="compliant", passive=damped)


# ---------------------------------------------------------------- rest that is rest

@pytest.mark.parametrize("initial_deg", [5.0, 45.0, 84.6, 107.0, 130.0])
def test_reach_starts_in_static_equilibrium(initial_deg: float) -> None:
    model = reach.default_model()
    x0 = reach.start_state(model, initial_deg)
    u0 = x0[list(model.activation_states)]  # steady: excitation = activation
    f = np.asarray(model.dynamics(x0, u0, model.p_default)).ravel()
    assert x0[model.state_index("theta_elbow")] == pytest.approx(math.radians(initial_deg))
    assert np.max(np.abs(f)) < 1e-6  # angle, speed and activations all stationary
    # the static optimisation's minimum of Σ a²: bracket it on a grid of single-muscle and
    # co-contracting pairs (the held pair lies between the grid rows where q'' changes sign)
    grid = np.linspace(0, 1, 201)
    upper = np.inf
    for j in range(2):
        for other in (0.0, 0.02, 0.05):
            acts = np.zeros((len(grid), 2))
            acts[:, j] = grid
            acts[:, 1 - j] = other
            acc = np.array([np.asarray(model.dynamics(np.r_[x0[:2], row], row,
                                                      model.p_default)).ravel()[1]
                            for row in acts])
            k = np.nonzero(np.sign(acc[1:]) != np.sign(acc[:-1]))[0]
            if len(k):
                upper = min(upper, float(np.sum(acts[k[0] + 1] ** 2)))
    assert np.isfinite(upper)
    assert np.sum(u0**2) <= upper + 1e-12
    assert min(u0) == 0.0  # no co-contraction at the optimum of Σ a²


def test_start_that_cannot_be_held_is_refused_by_name() -> None:
    stiff = PassivePreset("stiff", False, JointPassive(40.0, math.radians(107.0), 0.5))
    model = elbow(curves="degroote2016", activation_dynamics=True, passive=stiff)
    with pytest.raises(PostureNotHeldError, match=r"initial_deg = 20°.*theta_elbow = 20\.0°"):
        reach.start_state(model, 20.0)
    with pytest.raises(PostureNotHeldError, match="initial_deg = 20"):
        reach.build(model, initial_deg=20.0, target_deg=110.0)


def test_arm_start_holds_against_gravity_and_ocp_starts_there() -> None:
    model = p2p.default_model()
    task = p2p.build()
    x0 = model.state(**task.initial_state)
    xs, u0 = hold_posture(model, x0)
    assert np.allclose(xs, x0, atol=1e-12)
    f = np.asarray(model.dynamics(x0, u0, model.p_default)).ravel()
    assert np.max(np.abs(f)) < 1e-6  # Zajac's activation is steady at u != a: u0 from it
    assert np.sum(u0) > 0.01  # gravity needs muscles: the relaxed start was not at rest
    relaxed = x0.copy()
    relaxed[list(model.activation_states)] = 0.0
    fr = np.asarray(model.dynamics(relaxed, 0 * u0, model.p_default)).ravel()
    assert np.max(np.abs(fr[list(model.speeds)])) > 1.0


# ---------------------------------------------------------------- shape measures

def test_shape_measures_on_closed_forms() -> None:
    t = np.linspace(0, 0.5, 501)
    s = t / 0.5
    d = math.radians(65.0)
    theta = math.radians(45.0) + d * (10 * s**3 - 15 * s**4 + 6 * s**5)
    omega = minimum_jerk_speed(t, d, 0.5)
    shape = joint_movement_shape(t, theta, omega, math.radians(45.0), math.radians(110.0))
    assert shape["r2_min_jerk"] == pytest.approx(1.0, abs=1e-12)
    assert shape["peak_mean_ratio"] == pytest.approx(MIN_JERK_PEAK_RATIO, rel=1e-5)
    assert shape["overshoot_deg"] == pytest.approx(0.0, abs=1e-9)
    assert shape["reversals"] == 0 and shape["speed_peaks"] == 1
    # out to 120° in 0.3 s (minimum jerk), back to 110° in 0.2 s: 10° overshoot, one reversal
    def mj(tt: np.ndarray, t0: float, t1: float) -> np.ndarray:
        r = np.clip((tt - t0) / (t1 - t0), 0, 1)
        return 10 * r**3 - 15 * r**4 + 6 * r**5

    deg = 45.0 + 75.0 * mj(t, 0.0, 0.3) - 10.0 * mj(t, 0.3, 0.5)
    back = joint_movement_shape(t, np.radians(deg), np.gradient(np.radians(deg), t),
                                math.radians(45.0), math.radians(110.0))
    assert back["overshoot_deg"] == pytest.approx(10.0, abs=1e-9)
    assert back["reversals"] == 1 and back["speed_peaks"] == 2
    assert back["r2_min_jerk"] < 0.8
    assert count_reversals(np.array([1.0, 0.5, -0.01, 0.4, -0.3]), 0.05) == 1  # -0.01 ignored
    assert count_reversals(np.array([1.0, -0.2, 0.3]), 0.05) == 2
    # a hand path along two sides of a square: 2/√2 times the straight line
    th = np.linspace(0, 1, 1001)
    hand = np.where(th[:, None] < 0.5, np.c_[2 * th, 0 * th], np.c_[1 + 0 * th, 2 * th - 1])
    vel = np.gradient(hand, th, axis=0)
    shape = hand_movement_shape(th, hand, vel, np.zeros(2), np.ones(2))
    assert shape["path_ratio"] == pytest.approx(math.sqrt(2.0), rel=1e-3)
    assert shape["max_deviation_m"] == pytest.approx(math.sqrt(0.5), rel=1e-3)


def _reach_shape(task) -> dict[str, float]:
    sol = ocp.solve(task, ocp.transcription("hermite-simpson", 100))
    assert sol.success
    tr = sol.trajectory
    md = task.metadata
    return joint_movement_shape(tr.t, tr["theta_elbow"], tr["omega_elbow"],
                                math.radians(md["initial_deg"]), math.radians(md["target_deg"]))


def test_moco_benchmark_reach_is_a_reach() -> None:
    """45° → 110° in 0.5 s: overshoot <= 2°, no reversal, R² to minimum jerk >= 0.8."""
    shape = _reach_shape(reach.build(initial_deg=45.0, target_deg=110.0, duration=0.5))
    assert shape["overshoot_deg"] <= 2.0
    assert shape["reversals"] == 0
    assert shape["r2_min_jerk"] >= 0.8
    assert 1.6 <= shape["peak_mean_ratio"] <= 2.1


def test_slow_reach_that_swung_no_longer_swings() -> None:
    """84.6° → 38.7° in 1 s swung to the 135° bound with the earlier model and cost."""
    old = _reach_shape(reach.build(reach.default_model(passive="seed"), initial_deg=84.6,
                                   target_deg=38.7, duration=1.0, jerk_weight=0.0,
                                   final_rest_weight=0.0))
    assert old["overshoot_deg"] > 20.0
    new = _reach_shape(reach.build(initial_deg=84.6, target_deg=38.7, duration=1.0))
    assert new["overshoot_deg"] <= 2.0 and new["reversals"] == 0
    assert new["r2_min_jerk"] >= 0.8


def test_default_point_to_point_is_straight_with_one_speed_peak() -> None:
    task = p2p.build()
    sol = ocp.solve(task, ocp.transcription("hermite-simpson", 100))
    assert sol.success
    tr = sol.trajectory
    shape = hand_movement_shape(tr.t, np.c_[tr["hand_x"], tr["hand_y"]],
                                np.c_[tr["hand_vx"], tr["hand_vy"]],
                                np.array(task.metadata["start_m"]),
                                np.array(task.metadata["end_m"]))
    assert shape["path_ratio"] <= 1.15
    assert shape["speed_peaks"] == 1
    assert shape["r2_min_jerk"] >= 0.7
