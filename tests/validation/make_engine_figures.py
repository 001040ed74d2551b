"""Overlay figures of the engine validations: ``python -m tests.validation.make_engine_figures``.

Writes docs/figures/engine_mujoco_arm.png and docs/figures/engine_opensim_elbow.png.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from brachium.models.arm import arm
from brachium.models.simulate import simulate
from tests.validation import test_mujoco_arm as mj
from tests.validation import test_opensim_elbow as os_

OUT = Path(__file__).resolve().parents[2] / "docs" / "figures"


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    m = arm(muscles=False)
    traj = simulate(m, m.state(theta_shoulder=mj.Q0[0], theta_elbow=mj.Q0[1]), mj.torques,
                    mj.DURATION, dt=mj.DT_CONTROL, method="cvodes", rtol=1e-10, atol=1e-10)
    t, q, _ = mj.run_mujoco()
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for i, (ax, name) in enumerate(zip(axes, ("shoulder", "elbow"), strict=True)):
        ax.plot(t, np.degrees(q[:, i]), "k-", lw=2.5, label="MuJoCo (RK4, 0.1 ms)")
        ax.plot(traj.t, np.degrees(traj.x[:, i]), "r--", lw=1.2, label="brachium (CVODES)")
        ax2 = ax.twinx()
        ax2.plot(t, np.degrees(traj.x[:, i] - q[:, i]), "b:", lw=0.8)
        ax2.set_ylabel("difference [°]", color="b")
        ax.set_ylabel(f"θ_{name} [°]")
        ax.legend(fontsize=8, loc="upper left")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("Bare two-link arm (Table II), same joint torques")
    fig.tight_layout()
    fig.savefig(OUT / "engine_mujoco_arm.png", dpi=110)
    plt.close(fig)

    with tempfile.TemporaryDirectory() as tmp:
        osim = os_.run_opensim(Path(tmp))
    br = os_.run_brachium()
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    axes[0].plot(osim["t"], np.degrees(osim["theta"]), "k-", lw=2.5, label="OpenSim 4.6")
    axes[0].plot(br.t, np.degrees(br.x[:, 0]), "r--", lw=1.2, label="brachium")
    axes[0].set_ylabel("θ_elbow [°]")
    for name, c in (("BIC", "g"), ("TRC", "m")):
        axes[1].plot(osim["t"], osim[f"force_{name}"], c + "-", lw=2.5, label=f"{name} OpenSim")
        axes[1].plot(br.t, br[f"force_{name}"], "k--", lw=1.0, label=f"{name} brachium")
    axes[1].set(xlabel="t [s]", ylabel="muscle force [N]")
    for ax in axes:
        ax.legend(fontsize=8)
    fig.suptitle("Elbow, DeGrooteFregly2016Muscle, rigid tendon, same activations")
    fig.tight_layout()
    fig.savefig(OUT / "engine_opensim_elbow.png", dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
