"""Muscle curve families: values at known points, inverses, NaN and sign guarantees."""

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from brachium.errors import UnknownOptionError
from brachium.models.curves import FAMILIES, curve_family
from brachium.models.curves.noorani2025 import FL_SUPPORT, fourier_force_length
from brachium.models.muscle import MuscleParameters

MUSCLE = MuscleParameters("T", 1000.0, 0.1, 0.2, 1.0, 1.8e5)
NAMES = sorted(FAMILIES)


def curve_functions(name):
    fam = curve_family(name)
    s = ca.SX.sym("s")
    return {
        "fl": ca.Function("fl", [s], [fam.active_force_length(s)]),
        "fv": ca.Function("fv", [s], [fam.force_velocity(s)]),
        "fv_inv": ca.Function("fvi", [s], [fam.force_velocity_inverse(s)]),
        "fp": ca.Function("fp", [s], [fam.passive_force_length(s)]),
        "lt": ca.Function("lt", [s], [fam.tendon_length(s, MUSCLE)]),
    }, fam


CURVES = {name: curve_functions(name) for name in NAMES}


@pytest.mark.parametrize("name", NAMES)
def test_isometric_optimum_and_slack(name):
    f, _ = CURVES[name]
    # the peak of the force–length curve is 1 at l = 1 (Noorani's Fourier fit: 1.0068)
    assert float(f["fl"](1.0)) == pytest.approx(1.0, abs=7e-3)
    assert float(f["fv"](0.0)) == pytest.approx(1.0, abs=1e-12)
    # the tendon carries no force at its slack length
    assert float(f["lt"](0.0)) == pytest.approx(MUSCLE.l_slack, rel=1e-6)
    # force–velocity: zero at maximum shortening velocity
    assert float(f["fv"](-1.0)) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("name", NAMES)
def test_force_velocity_inverse_round_trip(name):
    f, _ = CURVES[name]
    for v in np.linspace(-0.95, 0.95, 39):
        assert float(f["fv_inv"](f["fv"](v))) == pytest.approx(v, abs=1e-9)


def test_ko2018_known_values():
    f, _ = CURVES["ko2018"]
    # eccentric plateau 1.8 + 0.8 * 0.17 / 7.56, passive 2.38 % at l = 1
    assert float(f["fv"](1e6)) == pytest.approx(1.8 + 0.8 * 0.17 / 7.56, rel=1e-5)
    assert float(f["fp"](1.0)) == pytest.approx(0.0238)
    # toe stiffness kT/10 at zero force
    dlt = (float(f["lt"](1e-7)) - float(f["lt"](0.0))) / 1e-7
    assert dlt == pytest.approx(10 * MUSCLE.f_max / MUSCLE.k_tendon, rel=1e-4)


def test_degroote_tendon_strain_at_fmax():
    f, _ = CURVES["degroote2016"]
    assert float(f["lt"](1.0)) / MUSCLE.l_slack - 1 == pytest.approx(0.049, rel=1e-9)


def test_noorani_support_are_roots_and_eccentric_branch_bounded():
    for root in FL_SUPPORT:
        assert abs(float(fourier_force_length(ca.DM(root)))) < 1e-12
    f, _ = CURVES["noorani2025"]
    assert float(f["fl"](0.4)) == 0.0  # outside the support, where the raw series dips < 0
    assert float(f["fv"](50.0)) == pytest.approx(1.4, rel=1e-9)


def test_activation_time_constants():
    ko = curve_family("ko2018")
    dg = curve_family("degroote2016")
    a = ca.SX.sym("a")
    u = ca.SX.sym("u")
    ko_rate = ca.Function("r", [u, a], [ko.activation_rate(u, a)])
    # Zajac: (1 - a)/Ta on full excitation, -a/Td on none
    assert float(ko_rate(1.0, 0.3)) == pytest.approx(0.7 / 0.0329)
    assert float(ko_rate(0.0, 0.3)) == pytest.approx(-0.3 / 0.0905)
    dg_rate = ca.Function("r", [u, a], [dg.activation_rate(u, a)])
    # De Groote: activation time constant 15 ms * (0.5 + 1.5 a) well above the switch
    assert float(dg_rate(1.0, 0.0)) == pytest.approx(1.0 / (0.015 * 0.5), rel=1e-3)


def test_unknown_family_suggests():
    with pytest.raises(UnknownOptionError, match="Did you mean 'degroote2016'"):
        curve_family("degroote")


@settings(max_examples=300, deadline=None)
@given(
    name=st.sampled_from(NAMES),
    l=st.floats(0.2, 1.8),
    v=st.floats(-1.0, 1.0),
    a=st.floats(0.0, 1.0),
    f=st.floats(0.0, 5.0),
)
def test_no_nan_no_negative_active_force(name, l, v, a, f):
    fun, _ = CURVES[name]
    fl, fv, fp = float(fun["fl"](l)), float(fun["fv"](v)), float(fun["fp"](l))
    lt = float(fun["lt"](f))
    assert np.isfinite([fl, fv, fp, lt]).all()
    assert fl >= 0 and fv >= 0 and a * fl * fv >= 0
    assert fp >= -1e-12


@settings(max_examples=100, deadline=None)
@given(name=st.sampled_from(NAMES), f1=st.floats(0.0, 4.9), df=st.floats(1e-3, 0.1))
def test_tendon_length_increases_with_force(name, f1, df):
    fun, _ = CURVES[name]
    assert float(fun["lt"](f1 + df)) > float(fun["lt"](f1))
