"""The bare two-link arm against MuJoCo: same torques, joint angles over 2 s; and a hand-force
pulse of the closed-loop perturbations (``brachium.control.hand_pulse``, entering brachium as
``τ = Jᵀ F`` through ``hand_force_x/y``) against MuJoCo's ``xfrc_applied`` at the hand."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from brachium.control import hand_pulse
from brachium.models.arm import arm
from brachium.models.mjcf import arm_mjcf
from brachium.models.simulate import simulate

mujoco = pytest.importorskip("mujoco")

DT_CONTROL = 1e-3  # torques held constant over 1 ms in both engines
DURATION = 2.0
Q0 = (0.3, 0.8)  # [rad]


def torques(t: np.ndarray) -> np.ndarray:
    """Smooth shoulder and elbow torques [N m], (len(t), 2)."""
    t = np.asarray(t, dtype=float)
    return np.column_stack([2.0 * np.sin(2 * math.pi * 0.7 * t) + 0.5,
                            0.8 * np.cos(2 * math.pi * 1.1 * t)])


def run_mujoco(duration: float = DURATION, q0: tuple[float, float] = Q0,
               tau: Callable[[np.ndarray], np.ndarray] = torques,
               hand_force: Callable[[float], tuple[float, float]] | None = None,
               timestep: float = 1e-4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MuJoCo joint angles and hand positions on the 1 ms grid, with the joint torques
    ``tau(t)`` and, if given, a hand force ``hand_force(t_k)`` = (F_x, F_y) [N] held over
    each 1 ms interval from ``t_k`` (brachium's x-y plane is MuJoCo's x-z): applied as the
    forearm's ``xfrc_applied``, the force at the body's COM plus the torque (p_hand − p_COM)
    × F, so that it acts at the hand; refreshed at every RK4 step (``timestep`` [s]) from
    the current kinematics."""
    model = mujoco.MjModel.from_xml_string(arm_mjcf(timestep=timestep))
    data = mujoco.MjData(model)
    data.qpos[:] = q0
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    n = int(round(duration / DT_CONTROL))
    sub = int(round(DT_CONTROL / model.opt.timestep))
    grid = DT_CONTROL * np.arange(n + 1)
    torque = tau(grid)
    q = np.zeros((n + 1, 2))
    hand = np.zeros((n + 1, 2))
    site = model.site("hand").id
    forearm = model.body("forearm").id
    for k in range(n + 1):
        q[k] = data.qpos
        hand[k] = data.site_xpos[site][[0, 2]]
        if k == n:
            break
        data.ctrl[:] = torque[k]
        fx, fy = (0.0, 0.0) if hand_force is None else hand_force(grid[k])
        force = np.array([fx, 0.0, fy])
        for _ in range(sub):
            if hand_force is not None:
                mujoco.mj_kinematics(model, data)
                lever = data.site_xpos[site] - data.xipos[forearm]
                data.xfrc_applied[forearm] = np.concatenate([force, np.cross(lever, force)])
            mujoco.mj_step(model, data)
    return grid, q, hand


def test_bare_arm_matches_mujoco():
    m = arm(muscles=False)
    x0 = m.state(theta_shoulder=Q0[0], theta_elbow=Q0[1])
    traj = simulate(m, x0, lambda t: torques(t), DURATION, dt=DT_CONTROL, method="cvodes",
                    rtol=1e-10, atol=1e-10)
    assert traj.complete
    _, q_mj, hand_mj = run_mujoco()
    q_br = traj.x[:, :2]
    rms = np.sqrt(np.mean((q_br - q_mj) ** 2, axis=0))
    hand_br = np.column_stack([traj["hand_x"], traj["hand_y"]])
    np.testing.assert_allclose(hand_br[0], hand_mj[0], atol=1e-12)  # same kinematics
    excursion = np.ptp(q_br, axis=0)
    print(f"MuJoCo vs brachium joint-angle RMS [rad]: {rms}, excursion {excursion}")
    assert np.all(excursion > 0.5)  # a real movement, not a rest
    assert np.all(rms < 1e-3)
    assert np.max(np.linalg.norm(hand_br - hand_mj, axis=1)) < 1e-3


#: the pulse test: start posture [rad], duration [s], and the pulse's force [N] and start [s]
PULSE_Q0 = (0.4, 1.2)
PULSE_DURATION = 0.3
PULSE_FORCE_N, PULSE_START_S = 10.0, 0.1


@pytest.mark.parametrize("direction_deg", [0.0, 135.0, 270.0])
def test_a_hand_pulse_moves_the_bare_arm_as_mujoco_xfrc_applied(direction_deg):
    """Sapounaki et al.'s pulse (10 N, 100 ms) from 0.1 s on the bare arm without joint
    torques: brachium's ``τ = Jᵀ F`` (the perturbation's ``hand_force`` sampled as the
    closed-loop runner does, per 1 ms interval) against MuJoCo's Cartesian force at the hand.

    Tolerance: without the pulse the engines agree to 5e-8 rad over 0.3 s. With it, MuJoCo
    holds the wrench's torque (p_hand − p_COM) × F fixed in the world over each RK4 step
    while the forearm turns, an error of first order in its step: measured 6.2e-4 rad at
    0.1 ms and 1.2e-4 rad at 20 µs (max over 0.3 s, 270°), against a pulse effect of
    0.67–0.83 rad. So the test runs MuJoCo at 20 µs, bounds the angle error by 2.5e-4 rad
    (and the hand by 0.1 mm), and checks that the residual is MuJoCo's step error by its
    order: 5 × the step gives at least 3 × the error. A force of the wrong sign, lever or
    frame errs by the pulse's whole effect, 2500 times the bound.
    """
    pulse = hand_pulse(PULSE_FORCE_N, direction_deg, PULSE_START_S)
    m = arm(muscles=False)
    x0 = m.state(theta_shoulder=PULSE_Q0[0], theta_elbow=PULSE_Q0[1])

    def still(t: np.ndarray) -> np.ndarray:
        return np.zeros((len(np.atleast_1d(t)), 2))

    def component(i: int) -> Callable[[np.ndarray], np.ndarray]:
        # simulate samples parameters at the interval midpoints; the runner asks the pulse
        # for the force of the interval starting at t_k
        return lambda t_mid: np.array([pulse.hand_force(t - DT_CONTROL / 2, DT_CONTROL)[i]
                                       for t in np.atleast_1d(t_mid)])

    def run(pushed: bool):
        params = {"hand_force_x": component(0), "hand_force_y": component(1)} if pushed \
            else None
        return simulate(m, x0, still, PULSE_DURATION, dt=DT_CONTROL, method="cvodes",
                        rtol=1e-10, atol=1e-10, parameters=params)

    def force(t: float) -> tuple[float, float]:
        return pulse.hand_force(t, DT_CONTROL)

    pushed, free = run(True), run(False)
    assert pushed.complete and free.complete
    _, q_mj, hand_mj = run_mujoco(PULSE_DURATION, PULSE_Q0, still, force, timestep=2e-5)
    _, q_coarse, _ = run_mujoco(PULSE_DURATION, PULSE_Q0, still, force, timestep=1e-4)
    _, q_mj_free, _ = run_mujoco(PULSE_DURATION, PULSE_Q0, still)
    effect = np.max(np.abs(pushed.x[:, :2] - free.x[:, :2]))
    error = np.max(np.abs(pushed.x[:, :2] - q_mj))
    coarse = np.max(np.abs(pushed.x[:, :2] - q_coarse))
    error_free = np.max(np.abs(free.x[:, :2] - q_mj_free))
    hand = np.column_stack([pushed["hand_x"], pushed["hand_y"]])
    hand_error = np.max(np.linalg.norm(hand - hand_mj, axis=1))
    print(f"pulse {direction_deg} deg: effect {effect:.3g} rad, error {error:.3g} rad at "
          f"20 us, {coarse:.3g} at 0.1 ms (unpushed {error_free:.3g}), hand {hand_error:.3g} m")
    assert effect > 0.5
    assert error_free < 1e-6
    assert error < 2.5e-4
    assert hand_error < 1e-4
    assert coarse > 3 * error
    # the force acts only during the pulse: before it, the pushed and free runs are one
    before = pushed.t <= PULSE_START_S + 1e-12
    assert np.array_equal(pushed.x[before], free.x[before])
