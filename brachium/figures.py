"""Figures of Trajectories: the panels of Figs. 2–7 of Ko et al. 2018 (the hopper and the
arm tracking a circle), drawn with :mod:`brachium.plotting`."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from brachium import plotting
from brachium.trajectory import Trajectory


def _muscles(traj: Trajectory) -> list[str]:
    return [n.removeprefix("force_") for n in traj.output_names if n.startswith("force_")]


def _save(fig: Figure, path: Path, metadata: Mapping[str, str] | None = None) -> Path:
    return plotting.save(fig, path, metadata=metadata)


def trajectory_figures(traj: Trajectory, directory: str | Path,
                       reference: np.ndarray | None = None, *,
                       metadata: Mapping[str, str] | None = None) -> list[Path]:
    """Write the standard figures of ``traj`` into ``directory``; return their paths.

    ``reference`` (len(traj), 2) is a hand path [m] drawn under the hand path; ``metadata``
    goes into each PNG's text chunks (the run id).
    """
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    t = traj.t
    written = []
    angles = [n for n in traj.state_names if n.startswith("theta_")]
    if angles:
        fig, ax = plotting.subplots(figsize=(7, 3.5))
        for n in angles:
            ax.plot(t, np.degrees(traj[n]), label=n.removeprefix("theta_"))
        ax.set(xlabel="time [s]", ylabel="joint angle [deg]", title="Joint angles")
        ax.legend()
        written.append(_save(fig, out / "joint_angles.png", metadata))
    if "height" in traj:
        fig, axes = plotting.subplots(2, 2, figsize=(9, 6), sharex=True)
        for ax, name, label in zip(axes.flat, ("tendon_length", "fibre_length", "mtu_length",
                                               "height"),
                                   ("tendon length [m]", "fibre length [m]",
                                    "MTU length [m]", "height [m]"), strict=True):
            ax.plot(t, traj[name])
            ax.set(ylabel=label)
        for ax in axes[1]:
            ax.set(xlabel="time [s]")
        fig.suptitle("Hopper (Ko et al. 2018, Fig. 2)")
        written.append(_save(fig, out / "hopper.png", metadata))
    muscles = _muscles(traj)
    if muscles:
        fig, ax = plotting.subplots(figsize=(7, 3.5))
        for m in muscles:
            ax.plot(t, traj[f"activation_{m}"], label=m)
        ax.set(xlabel="time [s]", ylabel="activation [-]", title="Activations", ylim=(-0.05, 1.05))
        ax.legend(ncol=len(muscles))
        written.append(_save(fig, out / "activations.png", metadata))

        fig, axes = plotting.subplots(3, 1, figsize=(7, 8), sharex=True)
        for m in muscles:
            for ax, kind in zip(axes, ("fibre_length", "tendon_length", "mtu_length"),
                                strict=True):
                ax.plot(t, traj[f"{kind}_{m}"], label=m)
        for ax, label in zip(axes, ("fibre length [m]", "tendon length [m]", "MTU length [m]"),
                             strict=True):
            ax.set(ylabel=label)
        axes[0].legend(ncol=len(muscles))
        axes[-1].set(xlabel="time [s]")
        written.append(_save(fig, out / "lengths.png", metadata))

        fig, ax = plotting.subplots(figsize=(7, 3.5))
        for m in muscles:
            ax.plot(t, traj[f"force_{m}"], label=m)
        ax.set(xlabel="time [s]", ylabel="force [N]", title="Muscle forces")
        ax.legend(ncol=len(muscles))
        written.append(_save(fig, out / "forces.png", metadata))
    if "hand_x" in traj:
        fig, ax = plotting.subplots(figsize=(5, 5))
        if reference is not None:
            ax.plot(reference[:, 0], reference[:, 1], "k--", lw=1, label="reference")
        ax.plot(traj["hand_x"], traj["hand_y"], lw=1, label="hand")
        ax.plot(traj["hand_x"][0], traj["hand_y"][0], "go", label="start")
        ax.plot(traj["hand_x"][-1], traj["hand_y"][-1], "rs", label="end")
        ax.plot(0, 0, "k+", label="shoulder")
        ax.set(xlabel="x forward [m]", ylabel="y up [m]", title="Hand path", aspect="equal")
        ax.legend()
        written.append(_save(fig, out / "hand_path.png", metadata))
    return written
