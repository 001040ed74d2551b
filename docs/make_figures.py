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
            traj = simulate(model, x0, exc, 1.0, dt=dt, n_substeps=1)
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


def fibre_ranges() -> dict:
    """Normalised fibre length (rigid tendon) of each muscle over its joint's range, seed vs
    calibrated geometry (arm: shoulder -30°..150°, elbow 0°..150°; elbow model 0°..135°)."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 4), sharey=True)
    numbers: dict = {}
    cases = (
        (axes[0], "arm", "theta_shoulder", ("AD", "PD"), (-30.0, 150.0)),
        (axes[1], "arm", "theta_elbow", ("BB", "TB"), (0.0, 150.0)),
        (axes[2], "elbow", "theta_elbow", ("BIC", "TRC"), (0.0, 135.0)),
    )
    for ax, name, joint, muscles, (lo, hi) in cases:
        deg = np.linspace(lo, hi, 181)
        for geometry, style in (("seed", "--"), ("calibrated", "-")):
            model = models.MODELS[name](geometry=geometry)
            x = np.tile(model.x0, (len(deg), 1))
            x[:, model.state_index(joint)] = np.radians(deg)
            u = np.zeros((len(deg), model.nu))
            p = np.tile(model.p_default, (len(deg), 1))
            y = np.asarray(model.output_function.map(len(deg))(x.T, u.T, p.T)).T
            for k, m in enumerate(muscles):
                l_norm = 1.0 + y[:, model.output_index(f"fibre_strain_{m}")]
                ax.plot(deg, l_norm, style, color=f"C{k}", label=f"{m} {geometry}")
                numbers[f"{name} {m} {geometry}"] = [round(float(l_norm.min()), 3),
                                                      round(float(l_norm.max()), 3)]
        ax.axhspan(0.5, 1.5, color="0.93", zorder=0)
        ax.axhline(1.0, color="0.6", lw=0.8)
        ax.set(xlabel=f"{joint.replace('_', ' ')} [°]", title=f"{name}: {', '.join(muscles)}")
        ax.legend(fontsize=8)
    axes[0].set(ylabel="fibre length / l_opt (rigid tendon)")
    axes[1].axvline(129.0, color="C3", lw=0.8, ls=":")
    axes[1].text(129.0, 0.25, " Eating", color="C3", fontsize=8)
    fig.suptitle("Fibre operating range: seed lengths (dashed) vs calibrated (solid)")
    fig.tight_layout()
    fig.savefig(OUT / "fibre_operating_range.png", dpi=100)
    plt.close(fig)
    return numbers


def passive_elbow() -> dict:
    """Passive elbow torque (muscles silent, no gravity) against angle for the passive presets,
    beside Wiegner & Watts' (1986) anchors: stiffness 0.40–1.8 N m/rad about a neutral angle
    of 107° ± 10° (the shaded band is every line ``-k (θ - θ_r)`` with k and θ_r in those
    ranges)."""
    import brachium
    from brachium.models.passive import passive_torque, relaxed_angle

    deg = np.linspace(0.0, 135.0, 136)
    fig, ax = plt.subplots(figsize=(8, 4.8))
    ks = np.linspace(0.40, 1.8, 15)
    rests = np.radians(np.linspace(97.0, 117.0, 21))
    lines = np.array([-k * (np.radians(deg) - r) for k in ks for r in rests])
    ax.fill_between(deg, lines.min(axis=0), lines.max(axis=0), color="0.88",
                    label="Wiegner & Watts 1986 (linear, 0.40–1.8 N m/rad, 107° ± 10°)")
    numbers: dict = {}
    cases = (
        ("elbow, De Groote, seed geometry, passive=seed (reach model before)",
         models.elbow(curves="degroote2016", activation_dynamics=True), "C3", "--"),
        ("elbow, De Groote, calibrated geometry, passive=seed",
         models.elbow(curves="degroote2016", geometry="calibrated"), "C1", "--"),
        ("arm elbow, ko2018, seed geometry, passive=seed (point-to-point before)",
         models.arm(activation_dynamics=True), "C4", ":"),
        ("passive=physiological (reach and point-to-point now)",
         models.elbow(curves="degroote2016", activation_dynamics=True,
                      passive="physiological"), "C0", "-"),
    )
    for label, model, colour, style in cases:
        tau = passive_torque(model, "elbow", np.radians(deg))
        ax.plot(deg, tau, style, color=colour, label=label)
        entry = {"torque_N_m_at_10_40_70_100_130_deg":
                 [round(float(tau[int(d)]), 3) for d in (10, 40, 70, 100, 130)]}
        try:
            angle, k = relaxed_angle(model)
            entry.update(relaxed_angle_deg=round(float(np.degrees(angle)), 2),
                         stiffness_N_m_per_rad=round(k, 3))
        except ValueError:
            entry["relaxed_angle_deg"] = None
        numbers[label] = entry
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.axvspan(97.0, 117.0, color="C2", alpha=0.08)
    ax.set(xlabel="elbow flexion [°]", ylabel="passive elbow torque [N m] (+ flexing)",
           title=f"Passive elbow torque, muscles silent (brachium {brachium.__version__}, "
                 "models.md §8.1)")
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(OUT / "passive_elbow_torque.png", dpi=100)
    plt.close(fig)
    return numbers


FIGURES = {"passive": passive_elbow}


def main() -> None:
    """All figures, or only those named on the command line (``passive``)."""
    import sys

    OUT.mkdir(exist_ok=True)
    if len(sys.argv) > 1:
        print(json.dumps({name: FIGURES[name]() for name in sys.argv[1:]}, indent=1))
        return
    numbers = {"hopper": hopper(), "loops_signed_area_m2": loops(),
               "rk4_convergence": convergence(), "natural_frequencies": natural_frequencies(),
               "fibre_ranges": fibre_ranges(), "passive_elbow": passive_elbow()}
    print(json.dumps(numbers, indent=1))


if __name__ == "__main__":
    main()
