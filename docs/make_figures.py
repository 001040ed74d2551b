"""Regenerate the figures of docs/validation.md: ``python docs/make_figures.py``."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from brachium import models, simulate
from brachium.analysis.natural_frequencies import natural_frequencies
from brachium.analysis.paths import signed_area

OUT = Path(__file__).parent / "figures"


def hopper() -> dict:
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    numbers = {}
    for tendon, style in (("compliant", "-"), ("rigid", "--")):
        traj = simulate(models.hopper(tendon=tendon), None, "hop", 3.0)
        for ax, name in zip(axes.flat, ("height", "tendon_length", "fibre_length",
                                        "mtu_length"), strict=True):
            ax.plot(traj.t, traj[name], style, label=f"{tendon} tendon")
            ax.set(ylabel=f"{name.replace('_', ' ')} [m]")
        last = slice(-400, None)
        numbers[tendon] = {name: [float(traj[name][last].min()), float(traj[name][last].max())]
                           for name in ("height", "tendon_length", "fibre_length", "mtu_length",
                                        "force")}
    axes[0, 0].legend()
    for ax in axes[1]:
        ax.set(xlabel="time [s]")
    fig.suptitle("Hopper, 2.5 Hz pulse train (compare seed 1 Fig. 2)")
    fig.tight_layout()
    fig.savefig(OUT / "hopper_rigid_vs_compliant.png", dpi=100)
    plt.close(fig)
    return numbers


def loops() -> dict:
    fig, axes = plt.subplots(1, 2, figsize=(10, 5))
    areas = {}
    for ax, case in zip(axes, ("fig6", "fig7"), strict=True):
        traj = simulate(models.arm(), None, case, 3.0)
        k = 334
        ax.plot(traj["hand_x"], traj["hand_y"], color="0.8", lw=0.8, label="0–3 s")
        ax.plot(traj["hand_x"][-k:], traj["hand_y"][-k:], "C0", label="last cycle")
        ax.annotate("", xy=(traj["hand_x"][-k + 20], traj["hand_y"][-k + 20]),
                    xytext=(traj["hand_x"][-k], traj["hand_y"][-k]),
                    arrowprops={"arrowstyle": "->", "color": "C3"})
        areas[case] = signed_area(traj["hand_x"][-k:], traj["hand_y"][-k:])
        ax.set(title=f"{case}: signed area {areas[case] * 1e4:.1f} cm²", xlabel="x [m]",
               ylabel="y [m]", aspect="equal")
        ax.legend()
    fig.tight_layout()
    fig.savefig(OUT / "hand_loops_fig6_fig7.png", dpi=100)
    plt.close(fig)
    return areas


def convergence() -> dict:
    result = {}
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, model, exc, x0 in (
        ("bare arm", models.arm(muscles=False), [0.5, -0.2], None),
        ("hopper degroote2016", models.hopper(curves="degroote2016"), "hop", None),
        ("hopper ko2018", models.hopper(), "hop", None),
    ):
        if label == "bare arm":
            x0 = model.state(theta_shoulder=0.4, theta_elbow=1.2)
        ref = simulate(model, x0, exc, 1.0, method="cvodes", rtol=1e-12, atol=1e-12)
        scale = np.max(np.abs(ref.x), axis=0)
        dts = [2e-3, 1e-3, 5e-4, 2.5e-4, 1.25e-4, 6.25e-5, 3.125e-5]
        errs = []
        for dt in dts:
            traj = simulate(model, x0, exc, 1.0, dt=dt)
            errs.append(float(np.max(np.abs(traj.x[:: round(1e-3 / dt)] - ref.x) / scale))
                        if dt <= 1e-3 else float(np.max(np.abs(traj.x - ref.x[::2]) / scale)))
        result[label] = dict(zip([str(d) for d in dts], errs, strict=True))
        ax.loglog(dts, errs, "o-", label=label)
    ax.loglog([1e-4, 1e-3], [1e-9, 1e-5], "k:", label="4th order")
    ax.loglog([1e-4, 1e-3], [1e-6, 1e-4], "k--", label="2nd order")
    ax.set(xlabel="RK4 step [s]", ylabel="max relative state error vs CVODES",
           title="RK4 convergence")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "rk4_convergence.png", dpi=100)
    plt.close(fig)
    return result


def main() -> None:
    OUT.mkdir(exist_ok=True)
    numbers = {"hopper": hopper(), "loops_signed_area_m2": loops(),
               "rk4_convergence": convergence(), "natural_frequencies": natural_frequencies()}
    print(json.dumps(numbers, indent=1))


if __name__ == "__main__":
    main()
