"""The seed 2 elbow and the seed 1 hopper."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from brachium import models, simulate
from brachium.errors import ParameterError, UnknownOptionError
from brachium.models.elbow import D_BIC, D_TRC, L_ARM
from brachium.models.stepping import safe_rk4_substeps


def elbow_output(model, name, theta):
    x = model.state(theta_elbow=theta)
    y = np.asarray(model.output_function(x, np.zeros(model.nu), model.p_default)).ravel()
    return y[model.output_index(name)]


def test_elbow_moment_arms_closed_form():
    elbow = models.elbow()
    for th in np.linspace(0.05, 2.3, 30):
        lb = math.sqrt(L_ARM**2 + D_BIC**2 + 2 * D_BIC * L_ARM * math.cos(th))
        lt = math.sqrt(L_ARM**2 + D_TRC**2 - 2 * D_TRC * L_ARM * math.cos(th))
        # -dL/dθ of the law of cosines, by hand
        assert elbow_output(elbow, "moment_arm_BIC", th) == pytest.approx(
            D_BIC * L_ARM * math.sin(th) / lb, abs=1e-12)
        assert elbow_output(elbow, "moment_arm_TRC", th) == pytest.approx(
            -D_TRC * L_ARM * math.sin(th) / lt, abs=1e-12)


def test_elbow_optimal_fibre_length_angles():
    elbow = models.elbow()
    angles = {}
    for muscle, l_opt in (("BIC", 0.13), ("TRC", 0.19)):
        angles[muscle] = math.degrees(brentq(
            lambda th, m=muscle, lo=l_opt: elbow_output(elbow, f"fibre_length_{m}", th) - lo,
            0.1, 2.5))
    assert angles["BIC"] == pytest.approx(90, abs=2)
    assert angles["TRC"] == pytest.approx(100, abs=2)


def test_elbow_exoskeleton_spring_frequency_and_delay_instability():
    """With no muscle activity the forearm on the exoskeleton spring is a harmonic oscillator
    of frequency sqrt(K/I); a delay δ makes it grow at about ω² δ / 2 per second."""
    elbow = models.elbow(joint_limits=False)
    inertia = elbow.options["forearm_inertia_about_elbow"]
    gain, ref = 2.0, 1.2
    params = {"exo_gain_elbow": gain, "exo_ref_elbow": ref}
    x0 = elbow.state(theta_elbow=1.0)
    plain = simulate(elbow, x0, None, 3.0, dt=1e-4, parameters=params)
    d = plain["theta_elbow"] - ref
    up = np.nonzero((d[:-1] < 0) & (d[1:] >= 0))[0]
    omega = math.sqrt(gain / inertia)
    assert 1 / np.mean(np.diff(plain.t[up])) == pytest.approx(omega / (2 * math.pi), rel=1e-3)
    delay = 0.01
    lagged = simulate(elbow, x0, None, 3.0, dt=1e-4, parameters=params, exo_delay=delay)
    amp = np.abs(lagged["theta_elbow"] - ref)
    first, last = amp[: len(amp) // 6].max(), amp[-len(amp) // 6:].max()
    growth = math.log(last / first) / (lagged.t[-1] * 5 / 6)
    assert growth == pytest.approx(omega**2 * delay / 2, rel=0.15)


def test_hopper_locks_to_stimulation_and_ranges():
    hopper = models.hopper()
    traj = simulate(hopper, None, "hop", 6.0)
    assert traj.complete
    height = traj["height"][3000:]
    spectrum = np.abs(np.fft.rfft(height - height.mean()))
    freqs = np.fft.rfftfreq(len(height), 1e-3)
    assert freqs[np.argmax(spectrum)] == pytest.approx(2.5, abs=0.2)
    # locked to the period: successive 0.4 s cycles differ by < 3 % of the hop amplitude
    k = 400
    cycle_change = np.max(np.abs(traj["height"][-k:] - traj["height"][-2 * k:-k]))
    assert cycle_change < 0.03 * np.ptp(traj["height"][-k:])
    # ranges of the order of seed 1 Fig. 2: centimetres of hop, a tendon near its slack length
    assert 0.02 < np.ptp(height) < 0.3
    assert 0.237 <= traj["tendon_length"].min() and traj["tendon_length"].max() < 0.27
    assert 0.02 < traj["fibre_length"].min() and traj["fibre_length"].max() < 0.1


def test_hopper_steady_hop_matches_seed_1():
    """Seed 1's hopper (its released model, same curves) hops at about -0.06 ... 0.06 m with a
    peak force near 3.8 kN. With the default fibre element (ε = 0.001), after 1 s of the hop
    pulses: height -0.058 ... 0.069 m, peak 3841 N (with ε = 0.05: -0.088 ... 0.019 m, 3154 N)."""
    traj = simulate(models.hopper(), None, "hop", 4.0)
    steady = traj.t >= 1.0
    height, force = traj["height"][steady], traj["force"][steady]
    assert height.min() == pytest.approx(-0.06, rel=0.05)
    assert np.ptp(height) == pytest.approx(0.12, rel=0.08)
    assert force.max() == pytest.approx(3800.0, rel=0.03)
    reference = simulate(models.hopper(), None, "hop", 4.0, method="cvodes")
    assert np.max(np.abs(reference["height"] - traj["height"])) < 1e-4


def test_rk4_equals_cvodes():
    """RK4 converges to CVODES (tolerances 1e-12), 1 ms control intervals:

    - the smooth bare arm at 1 ms steps, to 1e-6 relative;
    - the hopper with the smooth De Groote curves, at fourth order once the substeps resolve
      the fast tendon-force mode of the explicit compliant form (measured: 9.3e-5 at 1/32 ms,
      7.8e-6 at 1/64 ms);
    - the hopper with seed 1's curves, whose force–velocity kink at v = 0 slows convergence
      (measured: 2.1e-5 at 1/32 ms, 3.0e-6 at 1/128 ms).
    """
    bare = models.arm(muscles=False)
    x0 = bare.state(theta_shoulder=0.4, theta_elbow=1.2)
    rk4 = simulate(bare, x0, [0.5, -0.2], 2.0)
    assert rk4.metadata["n_substeps"] == 1
    ref = simulate(bare, x0, [0.5, -0.2], 2.0, method="cvodes", rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(rk4.x - ref.x) / np.max(np.abs(ref.x), axis=0)) < 1e-6
    for curves, substeps, bound in (("degroote2016", (32, 64), 1e-5), ("ko2018", (32, 128), 5e-6)):
        hopper = models.hopper(curves=curves)
        ref = simulate(hopper, None, "hop", 1.0, method="cvodes", rtol=1e-12, atol=1e-12)
        scale = np.max(np.abs(ref.x), axis=0)
        errors = [np.max(np.abs(simulate(hopper, None, "hop", 1.0, n_substeps=n).x - ref.x)
                         / scale) for n in substeps]
        assert errors[-1] < bound
        order = math.log2(errors[0] / errors[1]) / math.log2(substeps[1] / substeps[0])
        assert order > (3.4 if curves == "degroote2016" else 0.8)


@pytest.mark.parametrize("curves", ["ko2018", "degroote2016", "noorani2025"])
def test_default_rk4_step_of_the_hopper_is_within_1e3_of_cvodes(curves):
    """simulate() picks its substeps from the measured table (brachium.models.stepping): the
    height stays within 1e-3 (relative to its largest value) of CVODES, and half as many
    substeps as the default would not (the table is the largest step on its ladder)."""
    hopper = models.hopper(curves=curves)
    ref = simulate(hopper, None, "hop", 1.0, method="cvodes", rtol=1e-10, atol=1e-10)
    rk4 = simulate(hopper, None, "hop", 1.0)
    n = rk4.metadata["n_substeps"]
    assert n == safe_rk4_substeps(hopper, 1e-3) >= 2

    def error(traj):
        return np.max(np.abs(traj["height"] - ref["height"])) / np.max(np.abs(ref["height"]))

    assert error(rk4) <= 1e-3
    assert error(simulate(hopper, None, "hop", 1.0, n_substeps=n // 2)) > 1e-3


def test_hopper_explicit_equals_implicit_idas():
    hopper = models.hopper()
    explicit = simulate(hopper, None, "hop", 0.6, method="cvodes")
    implicit = simulate(hopper, None, "hop", 0.6, method="idas")
    assert implicit.complete
    scale = np.max(np.abs(explicit.x), axis=0)
    assert np.max(np.abs(explicit.x - implicit.x) / scale) < 1e-4


def test_rigid_and_compliant_hoppers_differ_by_tendon_stretch():
    rigid = simulate(models.hopper(tendon="rigid"), None, "hop", 3.0)
    compliant = simulate(models.hopper(), None, "hop", 3.0)
    assert np.ptp(rigid["tendon_length"]) == 0.0
    assert np.ptp(compliant["tendon_length"]) > 1e-3


@pytest.mark.parametrize(("call", "error", "match"), [
    (lambda: models.hopper(mass=-1.0), ParameterError, "mass must be positive"),
    (lambda: models.elbow(d_biceps=0.0), ParameterError, "d_biceps must be positive"),
    (lambda: models.arm(curves="ko2019"), UnknownOptionError, "Did you mean 'ko2018'"),
    (lambda: models.arm(tendon="elastic"), UnknownOptionError, "compliant, rigid"),
    (lambda: models.arm(preset="lan"), UnknownOptionError, "lan2008"),
])
def test_bad_model_input(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_equilibrate_tendons_gives_isometric_rest():
    from brachium.models.musculature import equilibrate_tendons

    arm = models.arm(tendon="compliant", curves="degroote2016", activation_dynamics=True)
    x = equilibrate_tendons(arm, arm.state(theta_shoulder=0.6, theta_elbow=1.2))
    xdot = np.asarray(arm.dynamics(x, np.zeros(arm.nu), arm.p_default)).ravel()
    tendon_rows = [i for i, n in enumerate(arm.states) if n.startswith("fT_")]
    assert np.max(np.abs(xdot[tendon_rows])) < 1e-8
    assert np.all(x[tendon_rows] > 0)
