"""The stiffness experiment: holding, fitting, ellipses, exclusion, analytic vs perturbation."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from brachium.analysis import stiffness as st
from brachium.cli import main
from brachium.errors import ParameterError, SolverError, UnknownOptionError
from brachium.models.arm import arm
from brachium.models.geometry import SHOULDER_MOMENT_ARMS_LINEAR_LENGTHS
from brachium.models.simulate import simulate

G0 = {"gravity": 0.0}


@pytest.fixture(scope="module")
def ko_arm():
    return arm()


@pytest.fixture(scope="module")
def literature(ko_arm):
    return st.hold_posture(ko_arm, np.radians(st.POSTURES_DEG["literature"]), parameters=G0)


def test_held_posture_is_an_equilibrium(ko_arm, literature):
    assert literature.residual < 1e-9
    assert np.all(literature.u >= -1e-9) and np.all(literature.u <= 1 + 1e-9)
    # min Σa² with zero gravity: agonists only, no co-contraction
    assert literature.u[1] < 1e-6 and literature.u[3] < 1e-6
    assert literature.drift_angle < 1e-9 and literature.drift_hand < 1e-9
    # also over 1 s with an independent integrator
    traj = simulate(ko_arm, literature.x, literature.u, 1.0, dt=1e-2, method="cvodes",
                    parameters=G0)
    assert np.max(np.abs(traj.x[:, :2] - literature.theta)) < 1e-8


def test_co_contraction_bounds_every_activation(ko_arm):
    held = st.hold_posture(ko_arm, np.radians((75, 93)), 0.2, parameters=G0)
    assert np.all(held.u >= 0.2 - 1e-8)
    assert held.drift_hand < 1e-9


def test_unholdable_posture_raises(ko_arm):
    # gravity 9.81, the 38.2 mm shoulder moment arms of seed 1's linear lengths: the anterior
    # deltoid at l/l_opt ≈ 0.45 cannot lift the arm to 75° (the default 10.3 mm arms can)
    linear = arm(shoulder_moment_arms=SHOULDER_MOMENT_ARMS_LINEAR_LENGTHS)
    with pytest.raises(SolverError, match="cannot be held"):
        st.hold_posture(linear, np.radians((75, 93)), drift_duration=0.0)
    assert st.hold_posture(ko_arm, np.radians((75, 93)), drift_duration=0.0).residual < 1e-9
    # eating: triceps passive force at 129° exceeds what the short biceps can oppose
    with pytest.raises(SolverError, match=r"82\.0°, 129\.0°"):
        st.hold_posture(ko_arm, np.radians((82, 129)), parameters=G0, drift_duration=0.0)


def test_fit_recovers_a_known_linear_spring():
    K = np.array([[650.0, 120.0], [80.0, 300.0]])
    F = 2.0 * st.directions_unit(8)
    dx = np.linalg.solve(K, F.T).T
    Kfit, r2 = st.fit_stiffness(dx, F)
    np.testing.assert_allclose(Kfit, K, rtol=1e-12)
    assert r2 == pytest.approx(1.0, abs=1e-12)
    # noise lowers R²
    rng = np.random.default_rng(0)
    _, r2n = st.fit_stiffness(dx + 1e-3 * rng.standard_normal(dx.shape), F)
    assert 0.0 < r2n < 0.99


def test_ellipse_of_diagonal_and_rotated_K():
    e = st.ellipse(np.diag([600.0, 200.0]))
    assert e.orientation_deg == pytest.approx(0.0, abs=1e-12)
    assert e.shape == pytest.approx(1 / 3)
    assert e.area == pytest.approx(math.pi * 600 * 200)
    e = st.ellipse(np.diag([200.0, 600.0]))
    assert abs(e.orientation_deg) == pytest.approx(90.0)
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    R = np.array([[c, -s], [s, c]])
    e = st.ellipse(R @ np.diag([500.0, 100.0]) @ R.T)
    assert e.orientation_deg == pytest.approx(30.0, abs=1e-9)
    assert e.shape == pytest.approx(0.2)


def test_analytic_equals_static_secant_and_joint_formula(ko_arm, literature):
    ana = st.analytic_stiffness(ko_arm, literature)
    K = ana.K
    np.testing.assert_allclose(K, K.T, atol=1e-9)  # conservative at zero hand force
    assert np.all(np.linalg.eigvalsh(K) > 0)
    # finite static response (Newton on the equilibrium) at 1e-4 N: linear to ~1e-5 (one
    # direction is soft, eigenvalue 3.5 N/m: at 0.01 N the secant is already 6 % off)
    np.testing.assert_allclose(st.static_stiffness(ko_arm, literature, 1e-4), K, rtol=1e-4,
                               atol=1e-3)
    # K_x = J^-T K_q J^-1 with K_q = -dτ/dq (muscles: moment arm × force–length slope; here
    # a diagonal K_q as every muscle spans one joint)
    Kq = ana.K_q
    assert abs(Kq[0, 1]) < 1e-9 and Kq[0, 0] > 0 and Kq[1, 1] > 0
    J = ana.J
    np.testing.assert_allclose(np.linalg.inv(J).T @ Kq @ np.linalg.inv(J), K, rtol=1e-10)


def test_perturbation_matches_linearised_protocol_for_smooth_curves():
    """With C∞ curves (De Groote) the 100 ms perturbation at 0.1 N must equal the linearised
    dynamics' prediction (expm) to within 0.1 % (measured 0.024 %: the O(F) nonlinearity);
    the static analytic K is much lower because the 100 ms response has not settled (an
    overdamped arm: force–velocity damping), measured ratio ≈ 4.6."""
    m = arm(curves="degroote2016")
    held = st.hold_posture(m, np.radians((60, 45)), parameters=G0)
    raw = st.perturb(m, held, [0.1, 2.0])
    K, r2 = st.fit_stiffness(raw.dx[0], 0.1 * raw.unit)
    K_lin = st.linear_dynamic_stiffness(m, held, 0.1)
    assert np.max(np.abs(K - K_lin)) / np.max(np.abs(K_lin)) < 1e-3
    assert r2 > 0.999
    K_static = st.analytic_stiffness(m, held).K
    assert K[0, 0] / K_static[0, 0] == pytest.approx(4.6, rel=0.1)
    # batched RK4 agrees with simulate(cvodes) for one direction
    F = 2.0 * raw.unit[3]
    traj = simulate(m, held.x, held.u, 0.1, dt=1e-3, method="cvodes",
                    parameters={**G0, "hand_force_x": F[0], "hand_force_y": F[1]})
    dx = np.array([traj["hand_x"][-1] - traj["hand_x"][0],
                   traj["hand_y"][-1] - traj["hand_y"][0]])
    np.testing.assert_allclose(raw.dx[1, 3], dx, rtol=1e-5, atol=1e-9)  # RK4 0.25 ms


def test_ko2018_kinked_force_velocity_breaks_linearity(ko_arm, literature):
    """ko2018's force–velocity slope jumps at v = 0 (6.9 vs 36 per v_max): the response is
    piecewise linear, so R² stays ≈ 0.86 even at 0.1 N and K hardly changes with force."""
    raw = st.perturb(ko_arm, literature, [0.1, 0.5])
    K1, r21 = st.fit_stiffness(raw.dx[0], 0.1 * raw.unit)
    K2, _ = st.fit_stiffness(raw.dx[1], 0.5 * raw.unit)
    assert 0.8 < r21 < 0.9
    np.testing.assert_allclose(K1, K2, rtol=0.03)


def test_joint_limit_exclusion_near_the_elbow_limit(ko_arm):
    # elbow held 5° past its 0° limit: the limit already pushes with ~7.6 N m
    res = st.posture_stiffness(ko_arm, (45.0, -5.0), [0.5, 10.0], parameters=G0)
    lv = {x.force: x for x in res.levels}
    assert not lv[0.5].excluded and lv[10.0].excluded
    assert lv[10.0].max_limit_torque > st.LIMIT_EXCLUSION_TORQUE
    res = st.posture_stiffness(ko_arm, (75.0, 93.0), [10.0], parameters=G0)
    assert not res.levels[0].excluded


def test_run_stiffness_is_fast_and_reports_failures(ko_arm):
    result = st.run_stiffness(ko_arm, ["literature", "extended", "initial", "eating"])
    assert result.wall_time_s < 10.0
    assert set(result.postures) == {"literature", "extended", "initial"}
    assert "cannot be held" in result.failed["eating"].error
    data = result.to_json()
    lit = data["postures"]["literature"]
    assert len(lit["levels"]) == 5
    K05 = np.array(lit["levels"][0]["K"])
    # measured (ko2018, gravity 0): K(0.5 N) ≈ [[354, 161], [202, 365]] N/m
    np.testing.assert_allclose(K05, [[354.3, 160.9], [202.3, 364.7]], rtol=0.01)
    table = st.stiffness_table(data).splitlines()
    assert sum(line.startswith("| 0.5 |") for line in table) == 3
    assert data["protocol"]["dt_s"] == st.DEFAULT_DT


def test_cli_stiffness_writes_outputs(tmp_path):
    out = tmp_path / "k"
    assert main(["stiffness", "--posture", "literature,eating", "--forces", "0.5,2",
                 "--out", str(out)]) == 1  # eating cannot be held
    data = json.loads((out / "summary.json").read_text())
    assert set(data["postures"]) == {"literature"} and set(data["failed"]) == {"eating"}
    assert not data["complete"] and data["run_id"]
    np.testing.assert_allclose(data["postures"]["literature"]["levels"][0]["K"],
                               [[354.3, 160.9], [202.3, 364.7]], rtol=0.01)
    table = (out / "table.md").read_text()
    assert "| 0.5 |" in table and table.rstrip().endswith(f"run_id: {data['run_id']}")
    assert [p.name for p in (out / "figures").glob("stiffness_*.png")] == [
        "stiffness_literature.png"]
    assert data["figures"] == ["figures/stiffness_literature.png"]


def test_used_step_is_recorded_and_a_step_that_does_not_divide_is_refused(ko_arm, tmp_path,
                                                                          capsys):
    result = st.run_stiffness(ko_arm, ["literature"], [0.5], dt=3e-4)
    assert result.protocol.dt_s == pytest.approx(0.1 / 333)  # 333 whole steps in 0.1 s
    with pytest.raises(ParameterError, match="must not exceed"):
        st.run_stiffness(ko_arm, ["literature"], [0.5], dt=1.0)
    assert main(["stiffness", "--dt", "0.003", "--out", str(tmp_path / "x")]) == 2
    assert "--dt 0.003 s does not divide --duration 0.1 s" in capsys.readouterr().err
    assert main(["stiffness", "--dt", "1", "--out", str(tmp_path / "x")]) == 2
    assert "--dt must be in (0, 0.01] [s], got '1'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_huge_force_fails_the_posture_not_the_run(ko_arm):
    result = st.run_stiffness(ko_arm, ["literature"], [1e9])
    assert not result.postures and "diverged" in result.failed["literature"].error


def test_parse_postures_and_cli_errors(tmp_path):
    assert st.parse_postures("literature,eating") == {"literature": (75.0, 93.0),
                                                      "eating": (82.0, 129.0)}
    assert st.parse_postures(["60,45"]) == {"custom_60_45": (60.0, 45.0)}
    with pytest.raises(UnknownOptionError, match="literature"):
        st.parse_postures("literatur")
    with pytest.raises(ParameterError, match="two angles"):
        st.parse_postures("1,2,3")
    with pytest.raises(ParameterError, match="200"):
        st.parse_postures("200,10")
    with pytest.raises(ParameterError, match="empty item"):
        st.parse_postures("literature,,eating")
    with pytest.raises(ParameterError, match="force level"):
        st.run_stiffness(arm(), ["literature"], [0.5, -1.0])
    with pytest.raises(ParameterError, match="co_contraction"):
        st.run_stiffness(arm(), ["literature"], co_contraction=1.5)
    assert main(["stiffness", "--posture", "literature", "--forces", "0.5,2",
                 "--no-figures", "--out", str(tmp_path)]) == 0
    assert json.loads((tmp_path / "summary.json").read_text())["complete"]
