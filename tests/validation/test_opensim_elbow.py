"""brachium's elbow against OpenSim 4's DeGrooteFregly2016Muscle (rigid tendon).

OpenSim runs in a subprocess (tests/validation/opensim_elbow.py): its bundled CasADi and
brachium's cannot share one process.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from brachium.models.elbow import D_BIC, D_TRC, ELBOW_MUSCLES, L_ARM, elbow
from brachium.models.simulate import simulate
from brachium.models.skeleton import TABLE_II
from validation.opensim_support import opensim_available

SCRIPT = Path(__file__).with_name("opensim_elbow.py")
GRAVITY = 9.81
DURATION = 1.0
REPORT_DT = 1e-3
THETA0 = math.radians(60.0)
#: activations offset + amplitude sin(omega t + phase), biceps then triceps
ACTIVATIONS = (
    {"offset": 0.30, "amplitude": 0.20, "omega": 2 * math.pi * 1.5, "phase": 0.0},
    {"offset": 0.25, "amplitude": 0.15, "omega": 2 * math.pi * 2.3, "phase": 1.0},
)


pytestmark = pytest.mark.skipif(not opensim_available(),
                                reason="opensim not importable in a subprocess")


def _config() -> dict:
    muscles = []
    for m, d, flexor, act in zip(ELBOW_MUSCLES, (D_BIC, D_TRC), (True, False), ACTIVATIONS,
                                 strict=True):
        muscles.append({"name": m.name, "f_max": m.f_max, "l_opt": m.l_opt,
                        "l_slack": m.l_slack, "v_max": m.v_max, "d": d, "flexor": flexor,
                        "activation": act})
    return {"gravity": GRAVITY, "forearm_mass": TABLE_II.m2, "forearm_com": TABLE_II.r2,
            "forearm_inertia": TABLE_II.i2, "upper_arm_length": L_ARM, "muscles": muscles,
            "theta0": THETA0, "duration": DURATION, "report_dt": REPORT_DT}


def activation(t: np.ndarray) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    return np.column_stack([a["offset"] + a["amplitude"] * np.sin(a["omega"] * t + a["phase"])
                            for a in ACTIVATIONS])


def run_opensim(tmp_path: Path) -> dict[str, np.ndarray]:
    cfg_path, out_path = tmp_path / "opensim_in.json", tmp_path / "opensim_out.npz"
    cfg_path.write_text(json.dumps(_config()))
    r = subprocess.run([sys.executable, str(SCRIPT), str(cfg_path), str(out_path)],
                       capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    return dict(np.load(out_path))


def run_brachium(dt: float = 1e-4):
    m = elbow(curves="degroote2016", tendon="rigid", gravity=GRAVITY, joint_limits=False,
              activation_dynamics=False)
    x0 = m.state(theta_elbow=THETA0, omega_elbow=0.0)
    # activations sampled at each step start and held over dt = 0.1 ms (RK4)
    traj = simulate(m, x0, activation, DURATION, dt=dt, method="rk4")
    assert traj.complete
    return traj


def test_elbow_matches_opensim(tmp_path):
    osim = run_opensim(tmp_path)
    traj = run_brachium()
    t = osim["t"]
    theta_br = np.interp(t, traj.t, traj.x[:, 0])
    diff = np.degrees(theta_br - osim["theta"])
    rms = float(np.sqrt(np.mean(diff**2)))
    excursion = float(np.degrees(np.ptp(osim["theta"])))
    force_rms = {}
    for name in ("BIC", "TRC"):
        fb = np.interp(t, traj.t, traj[f"force_{name}"])
        force_rms[name] = float(np.sqrt(np.mean((fb - osim[f"force_{name}"]) ** 2)))
        lb = np.interp(t, traj.t, traj[f"fibre_length_{name}"])
        assert np.max(np.abs(lb - osim[f"fibre_length_{name}"])) < 1e-3  # [m]
    print(f"OpenSim vs brachium elbow: RMS {rms:.3g}°, max {np.max(np.abs(diff)):.3g}°, "
          f"excursion {excursion:.1f}°, force RMS {force_rms} N")
    assert excursion > 10.0
    assert rms < 1.0
