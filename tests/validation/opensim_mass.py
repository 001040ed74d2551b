"""OpenSim side of the compliant-tendon validation (a muscle lifting a mass), own process.

OpenSim bundles its own CasADi, which crashes when imported next to brachium's; this script
therefore imports opensim only (no brachium, no casadi). Usage:

    python opensim_mass.py input.json output.npz

``input.json``: mass [kg], gravity [m/s²], ``mtu_length_at_zero`` [m] (the MTU length at
height 0), muscle (f_max, l_opt, l_slack [m], v_max [m/s], tendon strain at one normalised
force, activation and deactivation time constants [s], activation smoothing, fiber damping
[-]), the excitation as change points ``u_times`` [s] / ``u_values`` (held piecewise constant,
the value at ``u_times[i]`` applies until ``u_times[i+1]``), initial height x0 [m] and
activation a0, duration [s], report dt [s], integrator accuracy. With ``"check_geometry"`` the
MTU length at a few heights is returned instead (``heights``, ``lengths``).

Writes ``t``, ``height``, ``velocity``, ``activation``, ``tendon_force`` [N], ``fibre_length``
[m], ``fibre_velocity`` [m/s], ``tendon_length`` [m], ``mtu_length`` [m] and ``excitation``.
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np
from opensim_support import integrate_recording, start_manager


def build(cfg: dict):
    import opensim as osim

    model = osim.Model()
    model.setName("mass_validation")
    model.setGravity(osim.Vec3(0, -cfg["gravity"], 0))
    body = osim.Body("mass", cfg["mass"], osim.Vec3(0), osim.Inertia(1e-3, 1e-3, 1e-3))
    model.addBody(body)
    # a SliderJoint translates along the x axis of its frames: turn both frames by +90° about
    # z so that the coordinate is the body's height along ground y (origin at ground y = 0)
    turn = osim.Vec3(0, 0, math.pi / 2)
    joint = osim.SliderJoint("slider", model.getGround(), osim.Vec3(0), turn,
                             body, osim.Vec3(0), turn)
    coord = joint.updCoordinate()
    coord.setName("height")
    coord.setRangeMin(-1.0)
    coord.setRangeMax(1.0)
    model.addJoint(joint)

    mc = cfg["muscle"]
    mus = osim.DeGrooteFregly2016Muscle()
    mus.setName("M")
    mus.set_max_isometric_force(mc["f_max"])
    mus.set_optimal_fiber_length(mc["l_opt"])
    mus.set_tendon_slack_length(mc["l_slack"])
    mus.set_max_contraction_velocity(mc["v_max"] / mc["l_opt"])
    mus.set_tendon_strain_at_one_norm_force(mc["tendon_strain"])
    mus.set_pennation_angle_at_optimal(0.0)
    mus.set_fiber_damping(mc["fiber_damping"])
    mus.set_active_force_width_scale(1.0)
    mus.set_passive_fiber_strain_at_one_norm_force(0.6)
    mus.set_ignore_tendon_compliance(False)
    mus.set_tendon_compliance_dynamics_mode("explicit")
    mus.set_ignore_activation_dynamics(False)
    mus.set_activation_time_constant(mc["tau_act"])
    mus.set_deactivation_time_constant(mc["tau_deact"])
    mus.set_activation_dynamics_smoothing(mc["activation_smoothing"])
    mus.set_default_activation(max(cfg["a0"], 1e-6))  # the property must be > 0
    mus.set_min_control(0.0)
    mus.set_max_control(1.0)
    # straight two-point path: ground point at y = L(0) above the origin, insertion at the
    # body origin; the body hangs below, so L_MTU = L(0) - x
    mus.addNewPathPoint("origin", model.getGround(), osim.Vec3(0, cfg["mtu_length_at_zero"], 0))
    mus.addNewPathPoint("insertion", body, osim.Vec3(0))
    model.addForce(mus)

    controller = osim.PrescribedController()
    controller.setName("excitation")
    controller.addActuator(mus)
    u = osim.PiecewiseConstantFunction()
    for t, val in zip(cfg["u_times"], cfg["u_values"], strict=True):
        u.addPoint(t, val)
    controller.prescribeControlForActuator("M", u)
    model.addController(controller)
    model.finalizeConnections()
    return model


def check_geometry(cfg: dict) -> dict[str, np.ndarray]:
    model = build(cfg)
    state = model.initSystem()
    coord = model.getCoordinateSet().get("height")
    mus = model.getMuscles().get("M")
    heights, lengths = np.asarray(cfg["check_geometry"], dtype=float), []
    for x in heights:
        coord.setValue(state, float(x))
        model.realizePosition(state)
        lengths.append(mus.getLength(state))
    return {"heights": heights, "lengths": np.asarray(lengths)}


def run(cfg: dict) -> dict[str, np.ndarray]:
    import opensim as osim

    model = build(cfg)
    state = model.initSystem()
    coord = model.getCoordinateSet().get("height")
    mus = osim.DeGrooteFregly2016Muscle.safeDownCast(model.getMuscles().get("M"))
    coord.setValue(state, cfg["x0"])
    coord.setSpeedValue(state, 0.0)
    mus.setActivation(state, cfg["a0"])
    model.equilibrateMuscles(state)
    manager = start_manager(osim, model, state, cfg.get("accuracy", 1e-9))
    n = int(round(cfg["duration"] / cfg["report_dt"]))
    keys = ("t", "height", "velocity", "activation", "tendon_force", "fibre_length",
            "fibre_velocity", "tendon_length", "mtu_length", "excitation")
    out: dict[str, list[float]] = {k: [] for k in keys}

    def record(s):
        model.realizeDynamics(s)
        out["t"].append(s.getTime())
        out["height"].append(coord.getValue(s))
        out["velocity"].append(coord.getSpeedValue(s))
        out["activation"].append(mus.getActivation(s))
        out["tendon_force"].append(mus.getTendonForce(s))
        out["fibre_length"].append(mus.getFiberLength(s))
        out["fibre_velocity"].append(mus.getFiberVelocity(s))
        out["tendon_length"].append(mus.getTendonLength(s))
        out["mtu_length"].append(mus.getLength(s))
        out["excitation"].append(mus.getControl(s))

    integrate_recording(manager, state, n, cfg["report_dt"], record)
    return {k: np.asarray(v) for k, v in out.items()}


def main(argv: list[str]) -> int:
    import opensim as osim

    osim.Logger.setLevelString("error")  # the Manager logs every integrate() call otherwise
    cfg = json.loads(open(argv[1]).read())
    if cfg.get("probe"):
        return 0
    result = check_geometry(cfg) if cfg.get("check_geometry") else run(cfg)
    np.savez(argv[2], **result)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
