"""Safe RK4 steps: the measured table, the defaults of simulate and compile, and a re-measure."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from brachium import compile_model, models, simulate
from brachium.errors import ParameterError
from brachium.models.stepping import (
    RK4_MAX_STEP_COMPLIANT,
    RK4_MAX_STEP_RIGID,
    safe_rk4_substeps,
)

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_rigid_models_take_one_step_and_compliant_ones_substeps():
    assert models.arm().options["rk4_max_step"] == RK4_MAX_STEP_RIGID == 1e-3
    assert safe_rk4_substeps(models.arm(), 1e-3) == 1
    assert safe_rk4_substeps(models.arm(), 1e-2) == 10
    assert safe_rk4_substeps(models.elbow(), 1e-3) == 1
    assert safe_rk4_substeps(models.hopper(), 1e-3) == 2
    assert safe_rk4_substeps(models.hopper(), 2.5e-4) == 1
    arm = models.arm(tendon="compliant")
    assert arm.options["rk4_max_step"] == RK4_MAX_STEP_COMPLIANT[("arm", "ko2018", "seed")]
    assert safe_rk4_substeps(arm, 1e-3) == 32
    assert safe_rk4_substeps(arm, 1e-2) == 320
    cal = models.elbow(tendon="compliant", curves="degroote2016", geometry="calibrated")
    assert safe_rk4_substeps(cal, 1e-3) == 32
    with pytest.raises(ParameterError, match="n_substeps"):
        simulate(models.hopper(), None, "hop", 0.01, n_substeps=0)


def test_rl_environment_defaults_to_the_safe_substeps():
    from brachium.rl.batch import Batch
    from brachium.rl.config import make_config

    core = Batch(make_config("reach"), 1, backend="casadi")
    assert core.n_substeps == 10  # 10 ms control interval, rigid elbow: 1 ms steps
    core = Batch(make_config("reach", substep_dt=5e-3), 1, backend="casadi")
    assert core.n_substeps == 2


def test_compile_defaults_to_the_safe_substeps():
    hopper = models.hopper()
    assert compile_model(hopper, dt=1e-3, backend="casadi").n_substeps == 2
    assert compile_model(hopper, dt=1e-3, n_substeps=5, backend="casadi").n_substeps == 5
    assert compile_model(models.elbow(), dt=1e-3, backend="casadi").n_substeps == 1


def test_compliant_arm_default_step_is_stable_and_close_to_cvodes():
    """At one RK4 step per 1 ms the compliant arm (De Groote curves) blows up on fig6; with the
    default 32 substeps it stays within 1e-3 of CVODES in the joint angles."""
    arm = models.arm(curves="degroote2016", tendon="compliant")
    ref = simulate(arm, None, "fig6", 0.5, method="cvodes", rtol=1e-10, atol=1e-10)
    with pytest.warns(RuntimeWarning, match="non-finite"):
        assert not simulate(arm, None, "fig6", 0.5, n_substeps=1).complete
    rk4 = simulate(arm, None, "fig6", 0.5)
    assert rk4.metadata["n_substeps"] == 32
    q = [arm.state_index("theta_shoulder"), arm.state_index("theta_elbow")]
    err = np.max(np.abs(rk4.x[:, q] - ref.x[:, q])) / np.max(np.abs(ref.x[:, q]))
    assert err < 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("geometry", ["seed", "calibrated"])
def test_table_entries_meet_1e3_on_the_reference_movements(geometry):
    """Re-measure: every tabulated step keeps the positions within 1e-3 of CVODES on its
    reference movement (docs/measure_rk4_steps.py), and twice the step does not (except where
    the table notes the tolerance is not reached)."""
    sys.path.insert(0, str(DOCS))
    try:
        import measure_rk4_steps as measure
    finally:
        sys.path.remove(str(DOCS))
    for name, curves, model, excitation in measure.reference_runs(geometry):
        h = RK4_MAX_STEP_COMPLIANT[(name, curves, geometry)]
        ref = simulate(model, None, excitation, measure.DURATION, dt=measure.DT,
                       method="cvodes", rtol=1e-10, atol=1e-10)
        n = round(measure.DT / h)
        positions, _ = measure.rk4_error(model, excitation, ref.x, n)
        if (name, curves) == ("elbow", "ko2018") and geometry == "calibrated":
            assert positions < 1e-2  # 1e-3 not reached on the ladder
            continue
        assert positions <= 1e-3, (name, curves, positions)
        if n > 1:
            assert measure.rk4_error(model, excitation, ref.x, n // 2)[0] > 1e-3
