"""geometry="calibrated": fibres in a physiological range, postures held, the circle tracked."""

from __future__ import annotations

import math

import numpy as np
import pytest

from brachium import models
from brachium.analysis import stiffness as st
from brachium.errors import SolverError, UnknownOptionError
from brachium.models.arm import ARM_MUSCLES
from brachium.models.arm import calibrated_muscles as arm_calibrated
from brachium.models.calibration import calibrate, operating_cost
from brachium.models.elbow import calibrated_muscles as elbow_calibrated

G = {"gravity": 9.81}


def fibre_range(model, joint: str, muscle: str, lo_deg: float, hi_deg: float) -> np.ndarray:
    """Normalised fibre length (rigid tendon) of ``muscle`` over ``joint`` in [lo, hi] deg."""
    deg = np.linspace(lo_deg, hi_deg, 91)
    x = np.tile(model.x0, (len(deg), 1))
    x[:, model.state_index(joint)] = np.radians(deg)
    u = np.zeros((len(deg), model.nu))
    p = np.tile(model.p_default, (len(deg), 1))
    y = np.asarray(model.output_function.map(len(deg))(x.T, u.T, p.T)).T
    return 1.0 + y[:, model.output_index(f"fibre_strain_{muscle}")]


ARM_CASES = (("theta_shoulder", "AD", -30, 150), ("theta_shoulder", "PD", -30, 150),
             ("theta_elbow", "BB", 0, 150), ("theta_elbow", "TB", 0, 150))


def test_calibrated_fibres_work_in_the_physiological_range():
    """Seed: the arm's biceps falls to 0.30 l_opt at 150°, the elbow's biceps spans 0.53–1.55;
    calibrated: every fibre stays within 0.54–1.34 l_opt over the range of motion."""
    seed, cal = models.arm(), models.arm(geometry="calibrated")
    bb_seed = fibre_range(seed, "theta_elbow", "BB", 0, 150)
    assert bb_seed.min() == pytest.approx(0.30, abs=0.01)
    assert fibre_range(seed, "theta_elbow", "BB", 129, 129)[0] < 0.4  # Eating
    for joint, m, lo, hi in ARM_CASES:
        lengths = fibre_range(cal, joint, m, lo, hi)
        assert 0.65 < lengths.min() and lengths.max() < 1.26, (m, lengths.min(), lengths.max())
        assert lengths.min() < 1.0 < lengths.max()  # the optimum lies inside the range
    el_seed, el_cal = models.elbow(), models.elbow(geometry="calibrated")
    assert np.ptp(fibre_range(el_seed, "theta_elbow", "BIC", 0, 135)) > 1.0
    for m in ("BIC", "TRC"):
        lengths = fibre_range(el_cal, "theta_elbow", m, 0, 135)
        assert 0.53 < lengths.min() and lengths.max() < 1.35
        assert lengths.min() < 1.0 < lengths.max()


def test_calibration_is_a_local_optimum_and_keeps_strength():
    theta = ca_free_lengths()
    for muscle, lengths in theta:
        cal = calibrate(muscle, lengths)
        assert cal.f_max == muscle.f_max and cal.k_tendon == muscle.k_tendon
        assert cal.v_max / cal.l_opt == pytest.approx(muscle.v_max / muscle.l_opt, rel=1e-12)

        def cost(l_opt: float, l_slack: float, muscle=muscle, lengths=lengths) -> float:
            return (operating_cost((lengths - l_slack) / l_opt)
                    + math.log(l_opt / muscle.l_opt) ** 2)

        best = cost(cal.l_opt, cal.l_slack)
        assert best < cost(muscle.l_opt, muscle.l_slack)
        for d_opt, d_slack in ((1.01, 1.0), (0.99, 1.0), (1.0, 1.01), (1.0, 0.99)):
            assert best < cost(cal.l_opt * d_opt, cal.l_slack * d_slack)


def ca_free_lengths():
    """(muscle, MTU lengths over its range) for the arm's four muscles, as numpy arrays."""
    cal_lengths = []
    seed = models.arm()
    for (joint, m, lo, hi), muscle in zip(ARM_CASES, ARM_MUSCLES, strict=True):
        deg = np.linspace(lo, hi, 61)
        x = np.tile(seed.x0, (len(deg), 1))
        x[:, seed.state_index(joint)] = np.radians(deg)
        y = np.asarray(seed.output_function.map(len(deg))(
            x.T, np.zeros((seed.nu, len(deg))), np.tile(seed.p_default, (len(deg), 1)).T)).T
        cal_lengths.append((muscle, y[:, seed.output_index(f"mtu_length_{m}")]))
    return cal_lengths


def test_calibrated_parameters_as_documented():
    """The values printed in docs/models.md."""
    got = {m.name: (m.l_opt, m.l_slack) for m in arm_calibrated()}
    got.update({m.name: (m.l_opt, m.l_slack) for m in elbow_calibrated()})
    documented = {"AD": (0.1106, 0.0792), "PD": (0.1420, 0.0655), "BB": (0.1711, 0.1649),
                  "TB": (0.1376, 0.1537), "BIC": (0.1679, 0.1775), "TRC": (0.1928, 0.1215)}
    for name, values in documented.items():
        np.testing.assert_allclose(got[name], values, atol=6e-5)
    assert models.arm(geometry="calibrated").options["geometry"] == "calibrated"
    with pytest.raises(UnknownOptionError, match="calibrated"):
        models.arm(geometry="calibrate")


def test_four_postures_held_against_gravity_only_when_calibrated():
    """Seed geometry (default shoulder arms): Eating cannot be held; calibrated: all four are
    held with gravity on, and with De Groote's curves the 0.5 N response is near-linear at
    Eating, Literature and Initial (measured R² 0.994, 0.998, 0.998)."""
    with pytest.raises(SolverError, match="cannot be held"):
        st.hold_posture(models.arm(), np.radians(st.POSTURES_DEG["eating"]), parameters=G,
                        drift_duration=0.0)
    for curves in ("ko2018", "degroote2016"):
        result = st.run_stiffness(models.arm(curves=curves, geometry="calibrated"),
                                  forces=(0.5,), gravity=9.81)
        assert not result.failed
        assert set(result.postures) == set(st.POSTURES_DEG)
        if curves == "degroote2016":
            for name in ("eating", "literature", "initial"):
                assert result.postures[name].levels[0].R2 >= 0.98


def test_circle_tracked_with_de_groote_curves_when_calibrated():
    """With the seed lengths De Groote's force–length leaves the circle 9.9 mm RMS off; with
    the calibrated geometry it is tracked to 0.13 mm RMS (Hermite–Simpson, 100 intervals)."""
    from brachium import ocp, tasks

    model = models.arm(curves="degroote2016", geometry="calibrated", activation_dynamics=True)
    sol = ocp.solve(tasks.circle(model), ocp.transcription("hermite-simpson", 100))
    assert sol.success
    assert sol.metrics["rms_tracking_error_m"] < 1e-3
    assert sol.metrics["max_tracking_error_m"] < 1e-3
