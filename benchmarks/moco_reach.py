"""OpenSim Moco side of the reach benchmark, run in its own process.

OpenSim bundles its own CasADi, which crashes when imported next to brachium's; this script
imports opensim only (never brachium or casadi). Usage:

    python moco_reach.py params.json [result.json]
    python moco_reach.py --rates params.json points.json rates.json

``params.json`` holds the elbow (forearm mass [kg], COM distance from the elbow [m], inertia
about the COM [kg m²], upper-arm length [m], gravity [m/s²]), the muscles (name, f_max [N],
l_opt [m], l_slack [m], v_max [m/s], insertion d [m], flexor flag), the task (theta0,
theta1 [rad], duration [s], theta bounds [rad], omega bound [rad/s]) and the solver settings
(mesh intervals, transcription, tolerance, Hessian, repeats, midpoint control interpolation,
activation smoothing). Every variant in ``variants`` is solved ``repeats`` times (once if a
solve takes longer than ``single_run_above_s``). One JSON object per variant is printed; all of
them are also written to ``result.json`` if given; with ``solution_prefix`` in ``params.json``
each variant's Moco solution is written to ``<solution_prefix><variant>.sto``.

``--rates`` solves nothing: at each point ``[theta, omega, a_1, ..., e_1, ...]`` of
``points.json`` (angle [rad], speed [rad/s], the activations and excitations of the muscles in
``params.json``'s order) it writes the model's ``[omega', a_1', ...]`` and muscle forces [N]
to ``rates.json``, to check the model Moco is given against brachium's, state by state.
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "validation"))
from opensim_support import add_elbow_muscle, add_forearm


def build_model(cfg: dict[str, Any]):
    """The elbow of brachium.models.elbow in OpenSim: a pin joint at the ground origin, the
    forearm hanging along -y at θ = 0, straight-line biceps/triceps paths from the upper arm
    (``l_arm`` along +y) to the forearm (``d`` below the elbow for the flexor, ``d`` above it,
    behind the joint, for the extensor)."""
    import opensim as osim

    model = osim.Model()
    model.setName("elbow_reach")
    model.setGravity(osim.Vec3(0, -cfg["gravity"], 0))
    forearm = add_forearm(osim, model, cfg, tuple(cfg["theta_bounds"]))
    passive = cfg.get("passive", {"fibre_passive": True, "stiffness": 0.0, "damping": 0.0})
    for mc in cfg["muscles"]:
        mus = add_elbow_muscle(osim, model, forearm, mc, cfg["upper_arm_length"])
        mus.set_ignore_passive_fiber_force(not passive["fibre_passive"])
        mus.set_fiber_damping(passive.get("fibre_damping", 0.0))
        mus.set_ignore_activation_dynamics(False)
        mus.set_activation_time_constant(cfg["tau_act"])
        mus.set_deactivation_time_constant(cfg["tau_deact"])
        mus.set_activation_dynamics_smoothing(cfg["activation_smoothing"])
        mus.set_default_activation(0.01)  # must be > 0; the initial bound sets a(0) = 0
    if passive["stiffness"] > 0 or passive["damping"] > 0:
        # brachium.models.passive: tau = -k (theta - theta_r) - b omega on the elbow
        spring = osim.SpringGeneralizedForce("theta_elbow")
        spring.setName("passive_elbow")
        spring.setStiffness(passive["stiffness"])
        spring.setRestLength(passive.get("rest_angle", 0.0))
        spring.setViscosity(passive["damping"])
        model.addForce(spring)
    model.finalizeConnections()
    return model


def build_study(cfg: dict[str, Any], variant: dict[str, Any]):
    """The MocoStudy: 45° at rest (activations ``initial_activations``, the static
    equilibrium brachium starts from) -> 110° at rest in ``duration``,
    minimise ∫ Σ e² dt (MocoControlGoal, not divided by duration, displacement or mass)."""
    import opensim as osim

    study = osim.MocoStudy()
    study.setName("elbow_reach")
    problem = study.updProblem()
    problem.setModel(build_model(cfg))
    problem.setTimeBounds(0.0, cfg["duration"])
    th_lo, th_hi = cfg["theta_bounds"]
    w_max = cfg["omega_bound"]
    problem.setStateInfo("/jointset/elbow/theta_elbow/value", [th_lo, th_hi], cfg["theta0"],
                         cfg["theta1"])
    problem.setStateInfo("/jointset/elbow/theta_elbow/speed", [-w_max, w_max], 0.0, 0.0)
    for mc in cfg["muscles"]:
        a0 = cfg.get("initial_activations", {}).get(mc["name"], 0.0)  # the start held at rest
        problem.setStateInfo(f"/forceset/{mc['name']}/activation", [0.0, 1.0], a0)
        problem.setControlInfo(f"/forceset/{mc['name']}", [0.0, 1.0])
    goal = osim.MocoControlGoal("effort", 1.0)
    goal.setExponent(2)
    goal.setDivideByDuration(False)
    goal.setDivideByDisplacement(False)
    problem.addGoal(goal)

    solver = study.initCasADiSolver()
    solver.set_num_mesh_intervals(cfg["intervals"])
    solver.set_transcription_scheme(cfg["transcription"])
    solver.set_optim_solver("ipopt")
    if cfg.get("tolerance") is not None:
        solver.set_optim_convergence_tolerance(cfg["tolerance"])
    solver.set_optim_hessian_approximation(variant["hessian"])
    solver.set_interpolate_control_mesh_interior_points(variant["interpolate_midpoint_controls"])
    solver.set_optim_max_iterations(cfg.get("max_iter", 3000))
    solver.set_verbosity(0)
    solver.set_optim_ipopt_print_level(0)
    if variant.get("parallel") is not None:
        solver.set_parallel(variant["parallel"])
    return study


def solve_once(cfg: dict[str, Any], variant: dict[str, Any]) -> dict[str, Any]:
    """Build and solve once; wall times of the whole ``study.solve()`` and of Ipopt."""
    t0 = time.perf_counter()
    study = build_study(cfg, variant)
    t1 = time.perf_counter()
    solution = study.solve()
    t2 = time.perf_counter()
    solution.unseal()  # a failed solution is sealed; read it anyway
    if cfg.get("solution_prefix"):
        solution.write(f"{cfg['solution_prefix']}{variant['name']}.sto")
    theta = solution.getStateMat("/jointset/elbow/theta_elbow/value")
    time_vec = solution.getTimeMat()
    controls = {mc["name"]: [float(v) for v in solution.getControlMat(f"/forceset/{mc['name']}")]
                for mc in cfg["muscles"]}
    return {
        "success": bool(solution.success()), "status": solution.getStatus(),
        "iterations": int(solution.getNumIterations()), "objective": solution.getObjective(),
        "wall_time_s": t2 - t1, "build_time_s": t1 - t0,
        "solver_duration_s": float(solution.getSolverDuration()),
        "final_theta_rad": float(theta[-1]), "n_time_points": len(time_vec),
        "peak_excitation": {k: max(v) for k, v in controls.items()},
    }


def run_variant(cfg: dict[str, Any], variant: dict[str, Any]) -> dict[str, Any]:
    """Median over ``repeats`` solves (a single one if it takes > ``single_run_above_s``)."""
    runs = [solve_once(cfg, variant)]
    if runs[0]["wall_time_s"] <= cfg.get("single_run_above_s", 60.0):
        runs += [solve_once(cfg, variant) for _ in range(cfg.get("repeats", 3) - 1)]
    last = runs[-1]
    return {
        "benchmark": "moco_reach", "variant": variant["name"], "hessian": variant["hessian"],
        "interpolate_midpoint_controls": variant["interpolate_midpoint_controls"],
        "parallel": variant.get("parallel"), "intervals": cfg["intervals"],
        "transcription": cfg["transcription"],
        "optim_convergence_tolerance": cfg.get("tolerance"),
        "activation_dynamics_smoothing": cfg["activation_smoothing"],
        "n_repeats": len(runs),
        "solve_time_s": statistics.median(r["wall_time_s"] for r in runs),
        "solver_duration_s": statistics.median(r["solver_duration_s"] for r in runs),
        "build_time_s": statistics.median(r["build_time_s"] for r in runs),
        **{k: last[k] for k in ("success", "status", "iterations", "objective",
                                "final_theta_rad", "n_time_points", "peak_excitation")},
    }


def rates(cfg: dict[str, Any], points: list[list[float]]) -> list[dict[str, Any]]:
    """The state derivatives of the model of :func:`build_model` at ``points`` (rows
    ``[theta, omega, activations..., excitations...]``): ``omega_dot`` [rad/s²],
    ``activation_dot`` [1/s] and ``force`` [N] per muscle."""
    import opensim as osim

    model = build_model(cfg)
    state = model.initSystem()
    coord = model.getCoordinateSet().get("theta_elbow")
    names = [mc["name"] for mc in cfg["muscles"]]
    muscles = [model.getMuscles().get(name) for name in names]
    n = len(names)
    out = []
    for row in points:
        coord.setValue(state, row[0])
        coord.setSpeedValue(state, row[1])
        for k, mus in enumerate(muscles):
            mus.setActivation(state, row[2 + k])
        model.realizeVelocity(state)
        controls = osim.Vector(n, 0.0)
        for k in range(n):
            controls.set(k, row[2 + n + k])
        model.setControls(state, controls)
        model.realizeAcceleration(state)
        out.append({
            "omega_dot": state.getUDot().get(0),
            "activation_dot": [model.getStateVariableDerivativeValue(
                state, f"forceset/{name}/activation") for name in names],
            "force": [mus.getActuation(state) for mus in muscles]})
    return out


def main(argv: list[str]) -> int:
    if argv[1] == "--rates":
        cfg = json.loads(open(argv[2]).read())
        result = rates(cfg, json.loads(open(argv[3]).read()))
        with open(argv[4], "w") as fh:
            json.dump(result, fh)
        return 0
    cfg = json.loads(open(argv[1]).read())
    import opensim as osim

    osim.Logger.setLevelString("error")
    results = []
    for variant in cfg["variants"]:
        try:
            record = run_variant(cfg, variant)
        except Exception as exc:  # a failed Moco run is data for the report
            record = {"benchmark": "moco_reach", "variant": variant["name"], "success": False,
                      "error": f"{type(exc).__name__}: {exc}"}
        record["opensim"] = osim.GetVersionAndDate()
        print(json.dumps(record), flush=True)
        results.append(record)
        if len(argv) > 2:
            with open(argv[2], "w") as fh:
                json.dump(results, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
