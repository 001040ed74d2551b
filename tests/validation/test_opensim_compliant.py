"""brachium's compliant tendon against OpenSim 4's DeGrooteFregly2016Muscle: a muscle lifting a
mass (the hopper with lever 1).

OpenSim runs in a subprocess (tests/validation/opensim_mass.py): its bundled CasADi and
brachium's cannot share one process. ``python tests/validation/test_opensim_compliant.py``
writes docs/figures/engine_opensim_compliant.png and prints the numbers.

Settings the comparison needs (see docs/validation-engines.md):

- OpenSim's explicit tendon computes ``fv = (f_T - fp) / (a fl)``: it is 0/0 at zero
  activation, so both engines get an excitation floor ``A_MIN`` = 0.01 and start at it;
- OpenSim's explicit tendon leaves ``fiber_damping`` out of that solve (it only adds to the
  reported fibre force), so brachium's parallel element ε (fv − 1) cannot be matched there;
  the exact comparison sets brachium's ``FIBRE_DAMPING`` to 0 for the test (monkeypatched);
  the default ε = 0.001 stays within 1 mm RMS, the former default ε = 0.05 does not;
- ``activation_dynamics_smoothing`` = 10 (brachium's tanh steepness; OpenSim's default 0.1);
- the start x0 = 0.0165 m gives the MTU length of the paper's hopper at 0.05 m (0.2755 m):
  with lever 1 the MTU is slack at 0.05 m (fibre 0.09 l_opt) and OpenSim cannot equilibrate.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

import brachium.models.mtu as mtu_module
from brachium.models.curves import degroote2016 as dg
from brachium.models.excitation import case
from brachium.models.hopper import HOPPER_MUSCLE, LEVER, MTU_LENGTH_AT_ZERO, hopper
from brachium.models.musculature import equilibrate_tendons
from brachium.models.simulate import simulate
from validation.opensim_support import opensim_available

SCRIPT = Path(__file__).with_name("opensim_mass.py")
GRAVITY = 9.81
MASS = 35.0
DURATION = 1.0
DT = 1e-3
#: activation floor and initial activation in both engines (OpenSim's explicit tendon divides
#: by a fl)
A_MIN = 0.01
#: initial height [m]: MTU length 0.2755 m, the paper's hopper (lever 0.33) at x = 0.05 m
X0 = LEVER * 0.05
#: the former default strength of the parallel fibre element [-]
EPS_FORMER = 0.05
#: fv'(0) of the De Groote curve; OpenSim damping ε fv'(0) is brachium's ε (fv − 1) to first order
FV_SLOPE0 = dg.FV_D1 * dg.FV_D2 / math.sqrt(1.0 + dg.FV_D3**2)
FIGURE = Path(__file__).resolve().parents[2] / "docs" / "figures" / "engine_opensim_compliant.png"


pytestmark = pytest.mark.skipif(not opensim_available(),
                                reason="opensim not importable in a subprocess")


def excitation() -> np.ndarray:
    """The hopper's pulse train on the 1 ms grid, floored at A_MIN, shape (n_steps,)."""
    t = DT * np.arange(int(round(DURATION / DT)))
    return np.maximum(case("hop")(t)[:, 0], A_MIN)


def _config(fiber_damping: float, **extra) -> dict:
    u = excitation()
    change = [0] + [k for k in range(1, len(u)) if u[k] != u[k - 1]]
    m = HOPPER_MUSCLE
    return {
        "mass": MASS, "gravity": GRAVITY, "mtu_length_at_zero": MTU_LENGTH_AT_ZERO,
        "muscle": {"f_max": m.f_max, "l_opt": m.l_opt, "l_slack": m.l_slack, "v_max": m.v_max,
                   "tendon_strain": 0.049, "tau_act": dg.TAU_ACT, "tau_deact": dg.TAU_DEACT,
                   "activation_smoothing": dg.ACT_B, "fiber_damping": fiber_damping},
        "u_times": [DT * k for k in change], "u_values": [float(u[k]) for k in change],
        "x0": X0, "a0": A_MIN, "duration": DURATION, "report_dt": DT, "accuracy": 1e-9,
        **extra,
    }


def run_opensim(workdir: Path, fiber_damping: float = 0.0, **extra) -> dict[str, np.ndarray]:
    tag = f"{fiber_damping:.6g}{'_geom' if extra else ''}"
    cfg_path, out_path = workdir / f"mass_in_{tag}.json", workdir / f"mass_out_{tag}.npz"
    cfg_path.write_text(json.dumps(_config(fiber_damping, **extra)))
    r = subprocess.run([sys.executable, str(SCRIPT), str(cfg_path), str(out_path)],
                       capture_output=True, text=True, timeout=300, cwd=workdir)
    assert r.returncode == 0, r.stderr[-3000:]
    return dict(np.load(out_path))


def run_brachium(epsilon: float = mtu_module.FIBRE_DAMPING, unclamped: bool = False):
    """brachium's hopper (lever 1, compliant De Groote tendon) with parallel element ε.

    ``unclamped`` lifts the explicit form's clamp of fv into [0, 1.8] (to -inf..inf, as
    OpenSim's explicit tendon), for the test only: the module constants are read when the
    model's expressions are built, and restored right after.
    """
    saved = mtu_module.FIBRE_DAMPING, mtu_module.FV_CLAMP_HIGH, dg.DeGroote2016.fv_range
    mtu_module.FIBRE_DAMPING = epsilon
    if unclamped:
        mtu_module.FV_CLAMP_HIGH = math.inf
        dg.DeGroote2016.fv_range = (-math.inf, math.inf)
    try:
        m = hopper(curves="degroote2016", tendon="compliant", activation_dynamics=True,
                   lever=1.0, mass=MASS, gravity=GRAVITY)
    finally:
        mtu_module.FIBRE_DAMPING, mtu_module.FV_CLAMP_HIGH, dg.DeGroote2016.fv_range = saved
    x0 = m.x0.copy()
    x0[m.state_index("height")] = X0
    x0[m.state_index("a_M")] = A_MIN
    x0 = equilibrate_tendons(m, x0, np.array([A_MIN]))
    traj = simulate(m, x0, excitation()[:, None], DURATION, dt=DT, method="cvodes",
                    rtol=1e-10, atol=1e-10)
    assert traj.complete
    return traj


def differences(osim: dict, traj) -> dict[str, tuple[float, float]]:
    """(RMS, max) of brachium − OpenSim for height [m], tendon force [N], fibre length [m]."""
    out = {}
    for key, bkey in (("height", "height"), ("tendon_force", "force"),
                      ("fibre_length", "fibre_length"), ("activation", "activation_M")):
        d = traj[bkey] - osim[key]
        out[key] = (float(np.sqrt(np.mean(d**2))), float(np.max(np.abs(d))))
    return out


def beyond_vmax(osim: dict) -> np.ndarray:
    """Samples where OpenSim's fibre shortens faster than v_max or fv exceeds brachium's
    explicit clamp (1.8): brachium's explicit form clamps fv into [0, 1.8] there."""
    vn = osim["fibre_velocity"] / HOPPER_MUSCLE.v_max
    fv = dg.FV_D1 * np.arcsinh(dg.FV_D2 * vn + dg.FV_D3) + dg.FV_D4
    return (vn < -1.0) | (fv > mtu_module.FV_CLAMP_HIGH)


def test_geometry(tmp_path):
    g = run_opensim(tmp_path, check_geometry=[-0.02, 0.0, 0.05, 0.1])
    np.testing.assert_allclose(g["lengths"], MTU_LENGTH_AT_ZERO - g["heights"], atol=1e-12)


def test_compliant_matches_opensim(tmp_path):
    osim = run_opensim(tmp_path, 0.0)
    damped = run_opensim(tmp_path, mtu_module.FIBRE_DAMPING * FV_SLOPE0)
    # OpenSim's explicit tendon ignores fiber_damping in its dynamics
    for key in ("height", "tendon_force", "fibre_length"):
        np.testing.assert_allclose(damped[key], osim[key], rtol=0, atol=1e-9 * (
            1.0 + np.max(np.abs(osim[key]))))
    t = osim["t"]
    bare = run_brachium(0.0)
    default = run_brachium()
    former = run_brachium(EPS_FORMER)
    free = run_brachium(0.0, unclamped=True)
    assert np.allclose(bare.t, t)
    # identical initial state: same equilibrium tendon force and fibre length
    assert abs(bare["force"][0] - osim["tendon_force"][0]) < 1e-6
    assert abs(bare["fibre_length"][0] - osim["fibre_length"][0]) < 1e-9

    clamp = beyond_vmax(osim)
    first = int(np.argmax(clamp)) if clamp.any() else len(t)
    early = differences({k: osim[k][:first] for k in osim}, _head(bare, first))
    whole = differences(osim, bare)
    with_eps = differences(osim, default)
    with_former = differences(osim, former)
    exact = differences(osim, free)
    f_range = float(np.ptp(osim["tendon_force"]))
    print(f"\nfirst clamp at t = {t[first]:.3f} s, {clamp.mean():.1%} of samples beyond v_max")
    print(f"eps=0, t < {t[first]:.3f} s: {early}")
    print(f"eps=0, whole run: {whole}")
    print(f"eps=0 unclamped, whole run: {exact}")
    print(f"eps={mtu_module.FIBRE_DAMPING} (default), whole run: {with_eps}")
    print(f"eps={EPS_FORMER}, whole run: {with_former}")
    print(f"height range {np.ptp(osim['height']):.4g} m, force range {f_range:.4g} N")
    # without the clamp brachium's explicit tendon is OpenSim's: agreement to the integrators'
    # tolerances (CVODES 1e-10, Runge-Kutta-Merson 1e-9) over the whole run
    assert exact["height"][1] < 1e-7 and exact["fibre_length"][1] < 1e-7
    assert exact["tendon_force"][1] < 1e-2
    assert exact["activation"][1] < 1e-7
    # with brachium's clamp, exact up to the first sample beyond v_max
    assert early["height"][1] < 1e-7 and early["fibre_length"][1] < 1e-7
    assert early["tendon_force"][1] < 1e-2
    # then brachium holds the fibre at -v_max (fv = 0) where OpenSim lets it shorten faster
    # (measured: height RMS 0.86 mm, max 2.4 mm; force RMS 35 N = 1.5 % of range, max 138 N)
    assert whole["height"][0] < 1.5e-3 and whole["height"][1] < 3e-3
    assert whole["fibre_length"][0] < 1.5e-3 and whole["fibre_length"][1] < 3e-3
    assert whole["tendon_force"][0] < 0.02 * f_range
    # brachium's default ε = 0.001, a tenth of a fl at the activation floor: within 1 mm RMS
    # (measured: height RMS 0.96 mm, max 2.3 mm; fibre RMS 0.87 mm; force RMS 35 N)
    assert mtu_module.FIBRE_DAMPING == 0.001
    assert with_eps["height"][0] < 1e-3 and with_eps["fibre_length"][0] < 1e-3
    assert with_eps["height"][1] < 3e-3
    assert with_eps["tendon_force"][0] < 0.02 * f_range
    # the former default ε = 0.05, five times a fl at the activation floor, is a different
    # model at low activation (measured: height RMS 11 mm, max 20 mm)
    assert with_former["height"][1] < 3e-2
    assert with_former["height"][0] > 5 * whole["height"][0]


def _head(traj, n: int):
    class Head:
        def __getitem__(self, key):
            return traj[key][:n]
    return Head()


def make_figure(path: Path = FIGURE) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with tempfile.TemporaryDirectory() as tmp:
        osim = run_opensim(Path(tmp), 0.0)
    bare, default, former = run_brachium(0.0), run_brachium(), run_brachium(EPS_FORMER)
    t = osim["t"]
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    rows = (("height", "height", 1e3, "height x [mm]"),
            ("tendon_force", "force", 1.0, "tendon force [N]"),
            ("fibre_length", "fibre_length", 1e3, "fibre length [mm]"))
    for ax, (key, bkey, scale, label) in zip(axes[:3], rows, strict=False):
        ax.plot(t, scale * osim[key], "k-", lw=2.2, label="OpenSim DeGrooteFregly2016Muscle")
        ax.plot(t, scale * bare[bkey], "C1--", lw=1.4, label="brachium, ε = 0")
        ax.plot(t, scale * default[bkey], "C0:", lw=1.4,
                label=f"brachium, ε = {mtu_module.FIBRE_DAMPING:g} (default)")
        ax.plot(t, scale * former[bkey], "C3-.", lw=1.0, label=f"brachium, ε = {EPS_FORMER:g}")
        ax.set_ylabel(label)
    axes[0].legend(fontsize=8, loc="lower right")
    clamp = beyond_vmax(osim)
    axes[3].plot(t, 1e3 * (bare["height"] - osim["height"]), "C1", label="height, ε = 0 [mm]")
    axes[3].plot(t, 1e3 * (bare["fibre_length"] - osim["fibre_length"]), "C2",
                 label="fibre length, ε = 0 [mm]")
    axes[3].plot(t, 1e3 * (default["height"] - osim["height"]), "C0:",
                 label=f"height, ε = {mtu_module.FIBRE_DAMPING:g} [mm]")
    axes[3].fill_between(t, -3, 3, where=clamp, color="0.85", label="OpenSim beyond v_max")
    axes[3].set_ylim(-3, 3)
    axes[3].set_ylabel("brachium − OpenSim")
    axes[3].set_xlabel("time [s]")
    axes[3].legend(fontsize=8, loc="lower right")
    axes[0].set_title("Compliant tendon lifting 35 kg: hop pulses 2.5 Hz, 10 % duty")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return {"eps0": differences(osim, bare), "default": differences(osim, default),
            "former": differences(osim, former)}


if __name__ == "__main__":
    print(make_figure())
