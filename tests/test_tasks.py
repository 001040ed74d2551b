"""The tasks layer: specs that pickle, instances as inputs, distributions, roles."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

from brachium import models, tasks
from brachium.errors import BrachiumError, ParameterError, UnknownOptionError
from brachium.tasks import FAMILIES


def test_tasks_and_models_pickle_as_specs_and_rebuild_identically():
    task = tasks.circle(exo_joint="shoulder", exo_gain=10.0, metabolic_weight=0.5)
    data = pickle.dumps(task)
    assert len(data) < 2000  # the spec, not CasADi objects
    again = pickle.loads(data)
    t = np.linspace(0, 1, 7)
    assert np.array_equal(again.parameter_values(t), task.parameter_values(t))
    assert [term.name for term in again.terms] == ["tracking", "effort", "smoothness",
                                                    "metabolic"]
    model = models.arm(tendon="compliant", curves="degroote2016")
    rebuilt = pickle.loads(pickle.dumps(model))
    x, u = model.x0, np.full(model.nu, 0.3)
    assert np.array_equal(np.asarray(rebuilt.dynamics(x, u, model.p_default)),
                          np.asarray(model.dynamics(x, u, model.p_default)))


def test_hand_made_models_refuse_to_pickle():
    from brachium.models.model import ModelBuilder

    b = ModelBuilder("m")
    b.state("q", -1, 1, 0.0, "coordinate")
    b.set_rhs("q", b.control("u", -1, 1, "torque"))
    with pytest.raises(BrachiumError, match="not built by a model factory"):
        pickle.dumps(b.build())


def test_instance_is_an_input_of_the_cost_and_schedule():
    """The reach's exoskeleton reference is the target in c, not a constant."""
    task = tasks.reach(exo_joint="elbow", exo_gain=2.0)
    i = task.model.parameter_index("exo_ref_elbow")
    assert task.parameter_values([0.1])[0, i] == pytest.approx(math.radians(110))
    assert task.parameter_values([0.1], c=[0.7])[0, i] == pytest.approx(0.7)
    circle = tasks.circle()
    ref0 = circle.reference_values(np.array([0.0]))[0]
    quarter = circle.reference_values(np.array([0.0]), c=[math.pi / 2])[0]
    assert ref0 == pytest.approx([0.30, -0.375])       # the lowest point
    assert quarter == pytest.approx([0.375, -0.30])    # a quarter turn on, counter-clockwise


def test_family_samples_are_seeded_and_inside_the_ranges():
    model = tasks.reach().model
    reach = FAMILIES["reach"]
    a = reach.sample(np.random.default_rng(1), model, {})
    b = reach.sample(np.random.default_rng(1), model, {})
    assert a == b
    draws = [reach.sample(np.random.default_rng(s), model, {"target_deg": 100})
             for s in range(50)]
    assert all(d["target_deg"] == 100 for d in draws)
    assert all(5.0 <= d["initial_deg"] <= 130.0 for d in draws)
    p2p = FAMILIES["point-to-point"]
    task = tasks.point_to_point()
    for s in range(20):
        options = p2p.sample(np.random.default_rng(s), task.model, {})
        x0, c = p2p.start(task, options)
        hand = np.asarray(task.model.output_function(x0, np.zeros(4), task.model.p_default))
        ix = task.model.output_index("hand_x")
        assert hand[ix : ix + 2].ravel() == pytest.approx(options["start"], abs=1e-9)
        assert c == pytest.approx(options["end"])


def test_model_roles():
    arm = models.arm(tendon="compliant")
    assert [arm.states[i] for i in arm.coordinates] == ["theta_shoulder", "theta_elbow"]
    assert [arm.states[i] for i in arm.speeds] == ["omega_shoulder", "omega_elbow"]
    assert [arm.states[i] for i in arm.tendon_states] == ["fT_AD", "fT_PD", "fT_BB", "fT_TB"]
    assert arm.muscles == ("AD", "PD", "BB", "TB") and arm.joints == ("shoulder", "elbow")
    bare = models.arm(muscles=False)
    assert bare.muscle_controls == () and bare.activation_states == ()
    elbow = models.elbow(activation_dynamics=False)
    assert [elbow.controls[i] for i in elbow.muscle_controls] == ["a_BIC", "a_TRC"]
    assert elbow.activation_states == () and elbow.muscles == ("BIC", "TRC")


def test_exoskeleton_on_a_joint_the_model_lacks_is_refused():
    with pytest.raises(ParameterError, match="no exoskeleton on the shoulder"):
        tasks.reach(exo_joint="shoulder", exo_gain=1.0)
    with pytest.raises(UnknownOptionError, match="exo_joint"):
        tasks.reach(exo_joint="knee")
    with pytest.raises(ParameterError, match="exo_gain must be finite"):
        tasks.reach(exo_joint="elbow", exo_gain=-1.0)
    with pytest.raises(ParameterError, match="must be finite and >= 0"):
        tasks.reach(effort_weight=float("nan"))
