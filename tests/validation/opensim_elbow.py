"""OpenSim side of the elbow validation, run in its own process.

OpenSim bundles its own CasADi, which crashes when imported next to brachium's; this script
therefore imports opensim only (no brachium, no casadi). Usage:

    python opensim_elbow.py input.json output.npz

``input.json``: forearm mass/COM/inertia, gravity, upper-arm length, muscles (name, f_max,
l_opt, l_slack, v_max [m/s], insertion d [m], flexor flag, activation as a sine
``offset + amplitude sin(omega t + phase)``), theta0 [rad], duration [s], report dt [s].
Writes ``t``, ``theta``, ``omega`` and per muscle ``force_<name>``, ``fibre_length_<name>``.
"""

from __future__ import annotations

import json
import sys

import numpy as np


def build(cfg: dict):
    import opensim as osim

    model = osim.Model()
    model.setName("elbow_validation")
    model.setGravity(osim.Vec3(0, -cfg["gravity"], 0))
    inertia = cfg["forearm_inertia"]
    forearm = osim.Body("forearm", cfg["forearm_mass"],
                        osim.Vec3(0, -cfg["forearm_com"], 0),
                        osim.Inertia(inertia, inertia, inertia))
    model.addBody(forearm)
    # pin about +z at the elbow (ground origin): θ = 0 forearm hanging down, θ > 0 flexes (+x)
    joint = osim.PinJoint("elbow", model.getGround(), osim.Vec3(0), osim.Vec3(0),
                          forearm, osim.Vec3(0), osim.Vec3(0))
    coord = joint.updCoordinate()
    coord.setName("theta_elbow")
    coord.setRangeMin(-10.0)
    coord.setRangeMax(10.0)
    model.addJoint(joint)
    controller = osim.PrescribedController()
    controller.setName("activations")
    l_arm = cfg["upper_arm_length"]
    for mc in cfg["muscles"]:
        mus = osim.DeGrooteFregly2016Muscle()
        mus.setName(mc["name"])
        mus.set_max_isometric_force(mc["f_max"])
        mus.set_optimal_fiber_length(mc["l_opt"])
        mus.set_tendon_slack_length(mc["l_slack"])
        mus.set_max_contraction_velocity(mc["v_max"] / mc["l_opt"])
        mus.set_pennation_angle_at_optimal(0.0)
        mus.set_fiber_damping(0.0)
        mus.set_active_force_width_scale(1.0)
        mus.set_passive_fiber_strain_at_one_norm_force(0.6)
        mus.set_ignore_tendon_compliance(True)
        mus.set_ignore_activation_dynamics(True)
        mus.set_min_control(0.0)
        mus.set_max_control(1.0)
        # origin on the upper arm, l_arm above the elbow; insertion d below (flexor, ahead of
        # the joint line when flexed) or above (extensor, the olecranon) on the forearm axis
        mus.addNewPathPoint("origin", model.getGround(), osim.Vec3(0, l_arm, 0))
        d = mc["d"] if not mc["flexor"] else -mc["d"]
        mus.addNewPathPoint("insertion", forearm, osim.Vec3(0, d, 0))
        model.addForce(mus)
        controller.addActuator(mus)
        act = mc["activation"]
        controller.prescribeControlForActuator(
            mc["name"], osim.Sine(act["amplitude"], act["omega"], act["phase"], act["offset"]))
    model.addController(controller)
    model.finalizeConnections()
    return model


def run(cfg: dict) -> dict[str, np.ndarray]:
    import opensim as osim

    osim.Logger.setLevelString("error")  # the Manager logs every integrate() call otherwise
    model = build(cfg)
    state = model.initSystem()
    coord = model.getCoordinateSet().get("theta_elbow")
    coord.setValue(state, cfg["theta0"])
    coord.setSpeedValue(state, 0.0)
    model.realizeVelocity(state)
    manager = osim.Manager(model)
    manager.setIntegratorMethod(osim.Manager.IntegratorMethod_RungeKuttaMerson)
    manager.setIntegratorAccuracy(cfg.get("accuracy", 1e-9))
    state.setTime(0.0)
    manager.initialize(state)
    n = int(round(cfg["duration"] / cfg["report_dt"]))
    names = [mc["name"] for mc in cfg["muscles"]]
    muscles = [model.getMuscles().get(nm) for nm in names]
    out: dict[str, list[float]] = {"t": [], "theta": [], "omega": []}
    for nm in names:
        out[f"force_{nm}"] = []
        out[f"fibre_length_{nm}"] = []

    def record(s):
        model.realizeDynamics(s)
        out["t"].append(s.getTime())
        out["theta"].append(coord.getValue(s))
        out["omega"].append(coord.getSpeedValue(s))
        for nm, mus in zip(names, muscles, strict=True):
            out[f"force_{nm}"].append(mus.getActuation(s))
            out[f"fibre_length_{nm}"].append(mus.getFiberLength(s))

    record(state)
    for k in range(1, n + 1):
        state = manager.integrate(k * cfg["report_dt"])
        record(state)
    return {k: np.asarray(v) for k, v in out.items()}


def main(argv: list[str]) -> int:
    cfg = json.loads(open(argv[1]).read())
    if cfg.get("probe"):
        import opensim  # noqa: F401

        return 0
    np.savez(argv[2], **run(cfg))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
