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
from opensim_support import (
    add_elbow_muscle,
    add_forearm,
    integrate_recording,
    start_manager,
)


def build(cfg: dict):
    import opensim as osim

    model = osim.Model()
    model.setName("elbow_validation")
    model.setGravity(osim.Vec3(0, -cfg["gravity"], 0))
    forearm = add_forearm(osim, model, cfg, (-10.0, 10.0))
    controller = osim.PrescribedController()
    controller.setName("activations")
    for mc in cfg["muscles"]:
        mus = add_elbow_muscle(osim, model, forearm, mc, cfg["upper_arm_length"])
        mus.set_ignore_activation_dynamics(True)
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
    manager = start_manager(osim, model, state, cfg.get("accuracy", 1e-9))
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

    integrate_recording(manager, state, n, cfg["report_dt"], record)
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
