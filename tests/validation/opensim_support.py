"""OpenSim helpers shared by the validation scripts, the tests and the Moco benchmark.

Never imports brachium or casadi (OpenSim bundles its own CasADi, which crashes beside
brachium's): the scripts that build OpenSim models run in their own processes; the tests only
use :func:`opensim_available`, which asks a subprocess.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from collections.abc import Callable
from typing import Any


def opensim_available() -> bool:
    """True if ``import opensim`` works in a fresh Python process."""
    try:
        r = subprocess.run([sys.executable, "-c", "import opensim"], capture_output=True,
                           timeout=120, cwd=tempfile.gettempdir())
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0


def add_forearm(osim: Any, model: Any, cfg: dict[str, Any], theta_range: tuple[float, float]
                ) -> Any:
    """The forearm of brachium's elbow: a body (mass, COM ``forearm_com`` below the elbow along
    -y, inertia about the COM) on a pin joint about +z at the ground origin, coordinate
    ``theta_elbow`` (θ = 0 hanging down, θ > 0 flexing towards +x). Returns the body."""
    izz = cfg["forearm_inertia"]
    forearm = osim.Body("forearm", cfg["forearm_mass"], osim.Vec3(0, -cfg["forearm_com"], 0),
                        osim.Inertia(izz, izz, izz))
    model.addBody(forearm)
    joint = osim.PinJoint("elbow", model.getGround(), osim.Vec3(0), osim.Vec3(0),
                          forearm, osim.Vec3(0), osim.Vec3(0))
    coord = joint.updCoordinate()
    coord.setName("theta_elbow")
    coord.setRangeMin(theta_range[0])
    coord.setRangeMax(theta_range[1])
    model.addJoint(joint)
    return forearm


def add_elbow_muscle(osim: Any, model: Any, forearm: Any, mc: dict[str, Any],
                     upper_arm_length: float) -> Any:
    """A rigid-tendon ``DeGrooteFregly2016Muscle`` with brachium's parameters (``mc``: name,
    f_max, l_opt, l_slack, v_max [m/s], insertion d [m], flexor flag), no pennation, no fibre
    damping, De Groote's passive strain 0.6, on a straight path from ``upper_arm_length`` up
    the upper arm to ``d`` below (flexor) or above (extensor) the elbow on the forearm axis:
    the law-of-cosines geometry. Activation dynamics are left to the caller."""
    mus = osim.DeGrooteFregly2016Muscle()
    mus.setName(mc["name"])
    mus.set_max_isometric_force(mc["f_max"])
    mus.set_optimal_fiber_length(mc["l_opt"])
    mus.set_tendon_slack_length(mc["l_slack"])
    mus.set_max_contraction_velocity(mc["v_max"] / mc["l_opt"])  # in l_opt per second
    mus.set_pennation_angle_at_optimal(0.0)
    mus.set_fiber_damping(0.0)
    mus.set_active_force_width_scale(1.0)
    mus.set_passive_fiber_strain_at_one_norm_force(0.6)
    mus.set_ignore_tendon_compliance(True)
    mus.set_min_control(0.0)
    mus.set_max_control(1.0)
    mus.addNewPathPoint("origin", model.getGround(), osim.Vec3(0, upper_arm_length, 0))
    d = -mc["d"] if mc["flexor"] else mc["d"]
    mus.addNewPathPoint("insertion", forearm, osim.Vec3(0, d, 0))
    model.addForce(mus)
    return mus


def start_manager(osim: Any, model: Any, state: Any, accuracy: float) -> Any:
    """A Runge–Kutta–Merson ``Manager`` at ``accuracy``, initialised at ``state`` with t = 0."""
    manager = osim.Manager(model)
    manager.setIntegratorMethod(osim.Manager.IntegratorMethod_RungeKuttaMerson)
    manager.setIntegratorAccuracy(accuracy)
    state.setTime(0.0)
    manager.initialize(state)
    return manager


def integrate_recording(manager: Any, state: Any, n: int, report_dt: float,
                        record: Callable[[Any], None]) -> None:
    """Record ``state``, then integrate ``n`` report intervals, recording after each."""
    record(state)
    for k in range(1, n + 1):
        state = manager.integrate(k * report_dt)
        record(state)
