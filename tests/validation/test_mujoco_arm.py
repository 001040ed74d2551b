"""The bare two-link arm against MuJoCo: same torques, joint angles over 2 s."""

from __future__ import annotations

import math

import numpy as np
import pytest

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


def run_mujoco(duration: float = DURATION) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MuJoCo joint angles and hand positions on the 1 ms grid."""
    model = mujoco.MjModel.from_xml_string(arm_mjcf())
    data = mujoco.MjData(model)
    data.qpos[:] = Q0
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    n = int(round(duration / DT_CONTROL))
    sub = int(round(DT_CONTROL / model.opt.timestep))
    grid = DT_CONTROL * np.arange(n + 1)
    tau = torques(grid)
    q = np.zeros((n + 1, 2))
    hand = np.zeros((n + 1, 2))
    site = model.site("hand").id
    for k in range(n + 1):
        q[k] = data.qpos
        hand[k] = data.site_xpos[site][[0, 2]]
        if k == n:
            break
        data.ctrl[:] = tau[k]
        for _ in range(sub):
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
