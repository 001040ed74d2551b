"""Simulation API, Trajectory save/load, errors, and the command line."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from brachium import Trajectory, models, simulate
from brachium.cli import main
from brachium.errors import ParameterError, UnknownOptionError
from brachium.models.excitation import SquareWave


def test_trajectory_round_trip(tmp_path):
    traj = simulate(models.hopper(), None, "hop", 0.3)
    traj.save(tmp_path / "run" / "trajectory")
    back = Trajectory.load(tmp_path / "run" / "trajectory.npz")
    assert back.state_names == traj.state_names
    assert np.array_equal(back.x, traj.x) and np.array_equal(back["force"], traj["force"])
    assert back.metadata["model"] == "hopper" and back.complete


def test_square_wave_duty_and_delay():
    wave = SquareWave(peak=[1.0, 0.5], background=[0.0, 0.1], duty=0.25, delay=[0.0, 0.5],
                      frequency=2.0)
    t = np.arange(0, 5, 1e-4)
    u = wave(t)
    assert np.mean(u[:, 0] == 1.0) == pytest.approx(0.25, abs=1e-3)
    # channel 2 switches on half a period (0.25 s) after channel 1
    assert t[np.argmax(u[:, 1] == 0.5)] == pytest.approx(0.25, abs=1e-4)


def test_incomplete_run_keeps_what_it_had():
    bare = models.arm(muscles=False)
    with pytest.warns(RuntimeWarning, match="incomplete"):
        traj = simulate(bare, bare.state(theta_shoulder=1.0), None, 1.0,
                        parameters={"hand_force_x": lambda t: np.where(t > 0.5, 1e300, 0.0)})
    assert not traj.complete
    assert 500 < len(traj) < 1001
    assert np.all(np.isfinite(traj.x))
    assert "non-finite" in traj.metadata["error"]


@pytest.mark.parametrize(("kwargs", "error", "match"), [
    ({"duration": -1.0}, ParameterError, "duration must be positive"),
    ({"dt": 0.0}, ParameterError, "dt must be positive"),
    ({"duration": 1.0, "dt": 0.3}, ParameterError, "must divide the duration"),
    ({"method": "euler"}, UnknownOptionError, "rk4"),
    ({"excitation": [2.0, 0, 0, 0]}, ParameterError, "control bounds"),
    ({"excitation": [0.1, 0.2]}, ParameterError, "4 entries"),
    ({"x0": [0.0, 1.0]}, ParameterError, "must have 4 entries"),
    ({"excitation": "fig8"}, UnknownOptionError, "Did you mean"),
    ({"parameters": {"gravityy": 1.0}}, UnknownOptionError, "Did you mean 'gravity'"),
    ({"excitation": np.zeros((50, 4))}, ParameterError, "100 .or 101. rows .* got 50"),
    ({"excitation": np.zeros((150, 4))}, ParameterError, "one row per step"),
    ({"exo_delay": float("nan")}, ParameterError, "exo_delay must be finite"),
    ({"exo_delay": float("inf")}, ParameterError, "exo_delay must be finite"),
])
def test_bad_simulation_input(kwargs, error, match):
    args = {"duration": 0.1, **kwargs}
    with pytest.raises(error, match=match):
        simulate(models.arm(), **args)


def test_cli_simulate_writes_results(tmp_path):
    out = tmp_path / "sim"
    code = main(["simulate", "--model", "arm", "--case", "fig6", "--duration", "0.5",
                 "--initial-angles-deg", "0,90", "--out", str(out)])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and summary["n_samples"] == 501
    assert summary["final_state"]["theta_elbow"] == pytest.approx(
        Trajectory.load(out / "trajectory")["theta_elbow"][-1])
    assert {p.name for p in (out / "figures").iterdir()} >= {
        "joint_angles.png", "activations.png", "lengths.png", "hand_path.png", "forces.png"}


def test_cli_hopper_and_bare_arm(tmp_path):
    assert main(["simulate", "--model", "hopper", "--duration", "0.5",
                 "--out", str(tmp_path / "h")]) == 0
    assert (tmp_path / "h" / "figures" / "hopper.png").exists()
    assert main(["simulate", "--model", "arm", "--no-muscles", "--duration", "0.2",
                 "--out", str(tmp_path / "b")]) == 0


def test_cli_bad_input_exit_status_2(tmp_path, capsys):
    assert main(["simulate", "--model", "arm", "--case", "fig9", "--duration", "1",
                 "--out", str(tmp_path)]) == 2
    assert "Did you mean 'fig7'" in capsys.readouterr().err
    assert main(["simulate", "--model", "arm", "--duration", "-1", "--out",
                 str(tmp_path)]) == 2
    assert main(["simulate", "--model", "elbow", "--curves", "hill", "--duration", "1",
                 "--out", str(tmp_path)]) == 2
    assert main(["simulate", "--model", "leg", "--duration", "1", "--out", str(tmp_path)]) == 2


def test_cli_natural_frequencies_json():
    result = subprocess.run([sys.executable, "-m", "brachium.cli", "natural-frequencies",
                             "--model", "arm"], capture_output=True, text=True, check=True)
    data = json.loads(result.stdout)
    assert data["elbow"]["linearised_hz"] == pytest.approx(
        math.sqrt(1.09 * 9.81 * 0.1004 / (0.00563 + 1.09 * 0.1004**2)) / (2 * math.pi))
    assert data["shoulder"]["large_swing_hz"] < data["shoulder"]["linearised_hz"]


def test_compiled_backend_equals_symbolic():
    arm = models.arm()
    sym = simulate(arm, None, "fig6", 0.5)
    comp = simulate(arm, None, "fig6", 0.5, backend="c")
    assert np.max(np.abs(sym.x - comp.x)) < 1e-10
    exo = {"exo_gain_elbow": 5.0, "exo_ref_elbow": 1.0}
    sym = simulate(arm, None, "fig4", 0.3, parameters=exo, exo_delay=0.01)
    comp = simulate(arm, None, "fig4", 0.3, parameters=exo, exo_delay=0.01, backend="c")
    assert np.max(np.abs(sym.x - comp.x)) < 1e-10
    with pytest.raises(ParameterError, match="method='rk4'"):
        simulate(arm, None, "fig6", 0.1, method="cvodes", backend="c")


def test_excitation_array_of_one_row_per_step_is_accepted():
    arm = models.arm()
    u = np.tile([0.2, 0.0, 0.3, 0.0], (100, 1))
    a = simulate(arm, None, u, 0.1)
    b = simulate(arm, None, np.vstack([u, u[-1:]]), 0.1)
    c = simulate(arm, None, [0.2, 0.0, 0.3, 0.0], 0.1)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.x, c.x)


def test_diverged_integration_is_incomplete_and_names_the_step():
    with pytest.warns(RuntimeWarning, match="incomplete"):
        traj = simulate(models.arm(), None, None, 0.12, dt=0.03, n_substeps=1)
    assert not traj.complete and "dt = 0.03 s" in traj.metadata["error"]
    assert "step is probably too large" in traj.metadata["error"] and len(traj) < 5
    with pytest.warns(RuntimeWarning, match="0.015 s: dt = 0.03 s in 2 substeps"):
        simulate(models.arm(), None, None, 0.6, dt=0.03, n_substeps=2)
