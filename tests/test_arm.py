"""The two-link arm: mechanics against independent formulations, moment arms, section V cases."""

import math

import casadi as ca
import numpy as np
import pytest

from brachium import models, simulate
from brachium.analysis.natural_frequencies import locked_pendulum, natural_frequencies
from brachium.analysis.paths import signed_area
from brachium.models.geometry import (
    PIGEON_MA_BB,
    PIGEON_MA_TB,
    SHOULDER_MOMENT_ARMS_HOLZBAUR_AT_0,
    SHOULDER_MOMENT_ARMS_LINEAR_LENGTHS,
    polynomial_moment_arm,
)
from brachium.models.skeleton import TABLE_II, gravity_torque, mass_matrix

RNG = np.random.default_rng(0)
BARE = models.arm(muscles=False)


def lagrangian_dynamics(s, g=9.81):
    """Euler–Lagrange equations by automatic differentiation of T - V written from the COM
    positions and velocities (not from the M, C, G formulas of the paper)."""
    q = ca.SX.sym("q", 2)
    qd = ca.SX.sym("qd", 2)
    tau = ca.SX.sym("tau", 2)
    c1 = ca.vertcat(s.r1 * ca.sin(q[0]), -s.r1 * ca.cos(q[0]))
    elbow = ca.vertcat(s.l1 * ca.sin(q[0]), -s.l1 * ca.cos(q[0]))
    c2 = elbow + ca.vertcat(s.r2 * ca.sin(q[0] + q[1]), -s.r2 * ca.cos(q[0] + q[1]))
    v1 = ca.jtimes(c1, q, qd)
    v2 = ca.jtimes(c2, q, qd)
    w1, w2 = qd[0], qd[0] + qd[1]
    kinetic = 0.5 * (s.m1 * ca.dot(v1, v1) + s.i1 * w1**2 + s.m2 * ca.dot(v2, v2) + s.i2 * w2**2)
    potential = g * (s.m1 * c1[1] + s.m2 * c2[1])
    lag = kinetic - potential
    dl_dqd = ca.gradient(lag, qd)
    mass = ca.jacobian(dl_dqd, qd)
    # d/dt (dL/dqd) = M qdd + (d(dL/dqd)/dq) qd ;  M qdd = tau + dL/dq - (d(dL/dqd)/dq) qd
    rhs = tau + ca.gradient(lag, q) - ca.jacobian(dl_dqd, q) @ qd
    return ca.Function("el", [q, qd, tau], [ca.solve(mass, rhs), mass])


def test_dynamics_equal_euler_lagrange():
    el = lagrangian_dynamics(TABLE_II)
    worst = 0.0
    for _ in range(200):
        q = RNG.uniform(-math.pi, math.pi, 2)
        qd = RNG.uniform(-10, 10, 2)
        tau = RNG.uniform(-20, 20, 2)
        xdot = np.asarray(BARE.dynamics(np.r_[q, qd], tau, BARE.p_default)).ravel()
        qdd_ref = np.asarray(el(q, qd, tau)[0]).ravel()
        worst = max(worst, np.max(np.abs(xdot[2:] - qdd_ref)) / (1 + np.max(np.abs(qdd_ref))))
    assert worst < 1e-10


def test_mass_matrix_symmetric_positive_definite_and_equal_lagrangian():
    q = ca.SX.sym("q", 2)
    mass = ca.Function("M", [q], [mass_matrix(TABLE_II, q)])
    el = lagrangian_dynamics(TABLE_II)
    for th2 in np.linspace(-math.pi, math.pi, 73):
        m = np.asarray(mass([0.3, th2]))
        assert np.allclose(m, m.T, atol=0)
        assert np.linalg.eigvalsh(m).min() > 0
        assert np.allclose(m, np.asarray(el([0.3, th2], [0, 0], [0, 0])[1]), atol=1e-12)


def test_energy_conserved_bare_arm():
    x0 = BARE.state(theta_shoulder=0.4, theta_elbow=1.2, omega_shoulder=1.0)
    traj = simulate(BARE, x0, None, 5.0, dt=1e-2, method="cvodes", rtol=1e-12, atol=1e-12)
    energy = traj["energy"]
    scale = np.max(np.abs(energy - energy.min())) + abs(energy[0])
    assert traj.complete
    assert np.max(np.abs(energy - energy[0])) / scale < 1e-6


def test_natural_frequencies_closed_form_and_simulated():
    result = natural_frequencies()
    q = ca.SX.sym("q", 2)
    tau_g = gravity_torque(TABLE_II, q, 9.81)
    mass = mass_matrix(TABLE_II, q)
    # eqs. 9-10 evaluated at each locked case's equilibrium, by automatic differentiation
    k = ca.Function("k", [q], [ca.diag(ca.jacobian(tau_g, q)), ca.diag(mass)])
    eq_sh = math.radians(result["shoulder"]["equilibrium_deg"])
    stiff, inert = (np.asarray(v).ravel() for v in k([eq_sh, math.pi / 2]))
    f_sh = math.sqrt(stiff[0] / inert[0]) / (2 * math.pi)
    stiff, inert = (np.asarray(v).ravel() for v in k([0.0, 0.0]))
    f_el = math.sqrt(stiff[1] / inert[1]) / (2 * math.pi)
    assert result["shoulder"]["linearised_hz"] == pytest.approx(f_sh, rel=1e-12)
    assert result["elbow"]["linearised_hz"] == pytest.approx(f_el, rel=1e-12)
    assert result["elbow"]["linearised_hz"] == pytest.approx(1.279, abs=1e-3)
    for joint in ("shoulder", "elbow"):
        r = result[joint]
        assert r["small_oscillation_hz"] == pytest.approx(r["linearised_hz"], rel=0.01)
    # a pendulum swinging 90 degrees is slower than the linearised one: K(sin 45°) factor
    period_ratio = result["elbow"]["linearised_hz"] / result["elbow"]["large_swing_hz"]
    assert period_ratio == pytest.approx(2 / math.pi * 1.8540746773013719, rel=1e-3)


def test_locked_pendulum_equilibrium_has_zero_torque():
    p = locked_pendulum("elbow", math.pi / 2)
    assert abs(float(p.gravity_torque(p.equilibrium))) < 1e-12


def test_moment_arms_are_minus_length_derivative_and_match_pigeon():
    arm = models.arm()
    idx = {m: arm.output_index(f"moment_arm_{m}") for m in ("AD", "PD", "BB", "TB")}
    len_idx = {m: arm.output_index(f"mtu_length_{m}") for m in idx}
    theta = ca.SX.sym("t")
    pigeon = {
        "BB": ca.Function("bb", [theta], [polynomial_moment_arm(PIGEON_MA_BB, theta)]),
        "TB": ca.Function("tb", [theta], [polynomial_moment_arm(PIGEON_MA_TB, theta)]),
    }
    u = np.zeros(arm.nu)
    h = 1e-6
    for th1, th2 in zip(np.linspace(-0.5, 2.5, 25), np.linspace(0.05, 2.6, 25), strict=True):
        x = arm.state(theta_shoulder=th1, theta_elbow=th2)
        y = np.asarray(arm.output_function(x, u, arm.p_default)).ravel()
        for m, joint in (("AD", 0), ("PD", 0), ("BB", 1), ("TB", 1)):
            dx = np.zeros(arm.nx)
            dx[joint] = h
            yp = np.asarray(arm.output_function(x + dx, u, arm.p_default)).ravel()
            ym = np.asarray(arm.output_function(x - dx, u, arm.p_default)).ravel()
            deriv = (yp[len_idx[m]] - ym[len_idx[m]]) / (2 * h)
            assert y[idx[m]] == pytest.approx(-deriv, abs=1e-9)
        assert y[idx["BB"]] == pytest.approx(float(pigeon["BB"](th2)), abs=1e-12)
        assert y[idx["TB"]] == pytest.approx(float(pigeon["TB"](th2)), abs=1e-12)
        assert y[idx["AD"]] == pytest.approx(SHOULDER_MOMENT_ARMS_HOLZBAUR_AT_0[0], abs=1e-12)
        assert y[idx["PD"]] == pytest.approx(-SHOULDER_MOMENT_ARMS_HOLZBAUR_AT_0[1], abs=1e-12)
    # the corrected biceps length is monotone over the whole elbow range (the paper's is not)
    lengths = [np.asarray(arm.output_function(arm.state(theta_elbow=t), u,
                                              arm.p_default)).ravel()[len_idx["BB"]]
               for t in np.linspace(0, math.radians(160), 50)]
    assert np.all(np.diff(lengths) < 0)


def test_hand_force_enters_through_jacobian_transpose():
    arm = models.arm(muscles=False)
    p = arm.parameter_vector({"hand_force_x": 3.0, "hand_force_y": -7.0})
    x = arm.state(theta_shoulder=0.7, theta_elbow=1.1)
    y = np.asarray(arm.output_function(x, np.zeros(2), p)).ravel()
    # virtual work: τ_i = F · d(hand)/dθ_i, by central differences of the hand position output
    h = 1e-6
    ix, iy = arm.output_index("hand_x"), arm.output_index("hand_y")
    for j, name in enumerate(("shoulder", "elbow")):
        dx = np.zeros(arm.nx)
        dx[j] = h
        yp = np.asarray(arm.output_function(x + dx, np.zeros(2), p)).ravel()
        ym = np.asarray(arm.output_function(x - dx, np.zeros(2), p)).ravel()
        expected = (3.0 * (yp[ix] - ym[ix]) - 7.0 * (yp[iy] - ym[iy])) / (2 * h)
        assert y[arm.output_index(f"tau_hand_{name}")] == pytest.approx(expected, abs=1e-7)


def cycle_area(traj, period):
    k = int(round(period / (traj.t[1] - traj.t[0])))
    return signed_area(traj["hand_x"][-k - 1:], traj["hand_y"][-k - 1:])


@pytest.mark.parametrize("case", ["fig4", "fig5", "fig6", "fig7"])
def test_section_v_cases_run(case):
    traj = simulate(models.arm(), None, case, 2.0)
    assert traj.complete
    assert np.all(np.isfinite(traj.y))
    # the elbow moves at the 3 Hz drive: the dominant frequency of its angle after 1 s
    theta = traj["theta_elbow"][1000:] - traj["theta_elbow"][1000:].mean()
    freqs = np.fft.rfftfreq(len(theta), 1e-3)
    if case != "fig5":
        assert freqs[np.argmax(np.abs(np.fft.rfft(theta)))] == pytest.approx(3.0, abs=0.5)


def test_all_muscle_loops_turning_sense():
    """Seed 1 reports fig6 counter-clockwise and fig7 clockwise. With the default shoulder
    moment arms, those of its torque polynomials at θ = 0 (AD 10.3 mm, PD 22.6 mm), the paper's
    senses come out; with the moment arms its linear lengths imply (38.2 mm) both steady loops
    turn clockwise (docs/validation.md)."""
    arm = models.arm()
    assert cycle_area(simulate(arm, None, "fig6", 3.0), 1 / 3) > 0
    assert cycle_area(simulate(arm, None, "fig7", 3.0), 1 / 3) < 0
    linear = models.arm(shoulder_moment_arms=SHOULDER_MOMENT_ARMS_LINEAR_LENGTHS)
    assert cycle_area(simulate(linear, None, "fig6", 3.0), 1 / 3) < 0
    assert cycle_area(simulate(linear, None, "fig7", 3.0), 1 / 3) < 0
