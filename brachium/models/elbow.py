"""The 1-DOF elbow of seed 2 with biceps (BIC) and triceps (TRC)."""

from __future__ import annotations

import functools
import math

import casadi as ca

from brachium.errors import check_positive
from brachium.models.actuation import exoskeleton_torque, joint_limit_torque
from brachium.models.calibration import calibrate_all, check_geometry, length_function
from brachium.models.curves import CurveFamily, curve_family
from brachium.models.geometry import law_of_cosines_length
from brachium.models.model import Model, ModelBuilder, recorded
from brachium.models.mtu import MuscleTendonUnit
from brachium.models.muscle import MuscleParameters, scaled_muscles
from brachium.models.musculature import add_muscles, moment_arms
from brachium.models.passive import PassivePreset, joint_torque, passive_preset
from brachium.models.skeleton import TABLE_II
from brachium.models.stepping import RK4_MAX_STEP_RIGID, compliant_max_step

#: seed 2 Table I: Fmax 300 N, l_o, tendon slack, vmax
ELBOW_MUSCLES = (
    MuscleParameters("BIC", 300.0, 0.13, 0.20, 0.85),
    MuscleParameters("TRC", 300.0, 0.19, 0.14, 0.95),
)
#: upper-arm length [m] and insertion distances of seed 2 Table I [m]
L_ARM, D_BIC, D_TRC = 0.32, 0.082, 0.041
#: soft joint limits [rad]: 0°..150° (the task range of seed 2 is 0°..135°)
JOINT_LIMITS = (0.0, 150.0 * math.pi / 180.0)
#: range of motion [rad] the calibrated geometry is fitted over: seed 2's task range 0°..135°
CALIBRATION_RANGE = (0.0, 135.0 * math.pi / 180.0)


@functools.cache
def calibrated_muscles(upper_arm_length: float = L_ARM, d_biceps: float = D_BIC,
                       d_triceps: float = D_TRC) -> tuple[MuscleParameters, ...]:
    """Seed 2's muscles with ``l_opt`` and ``l_slack`` calibrated on the elbow's own MTU
    lengths over :data:`CALIBRATION_RANGE` (:mod:`brachium.models.calibration`)."""
    theta = ca.SX.sym("theta")
    lengths = [law_of_cosines_length(upper_arm_length, d_biceps, theta, flexor=True),
               law_of_cosines_length(upper_arm_length, d_triceps, theta, flexor=False)]
    return calibrate_all(ELBOW_MUSCLES, [length_function(e, theta) for e in lengths],
                         (CALIBRATION_RANGE,) * 2)


@recorded
def elbow(
    *,
    curves: str | CurveFamily = "noorani2025",
    tendon: str = "rigid",
    activation_dynamics: bool = False,
    gravity: float = 0.0,
    joint_limits: bool = True,
    d_biceps: float = D_BIC,
    d_triceps: float = D_TRC,
    upper_arm_length: float = L_ARM,
    forearm_mass: float = TABLE_II.m2,
    forearm_com: float = TABLE_II.r2,
    forearm_inertia: float = TABLE_II.i2,
    forearm_length: float = TABLE_II.l2,
    body_mass: float = 70.0,
    geometry: str = "seed",
    passive: str | PassivePreset = "seed",
    f_max_scale: float = 1.0,
    tendon_slack_scale: float = 1.0,
) -> Model:
    """The elbow of seed 2: law-of-cosines muscle paths, moment arm ``-dL/dθ``.

    Args:
        curves: muscle curve family (default ``noorani2025``, the paper's).
        tendon: ``rigid`` (the paper's) or ``compliant``.
        activation_dynamics: False applies the controls as activations (the paper's).
        gravity: default value of parameter ``gravity`` [m/s²]; the paper has none (0). With
            gravity the upper arm hangs vertically and the forearm feels ``-m g r sin θ``.
        joint_limits: soft limits at 0° and 150°.
        d_biceps, d_triceps: insertion distances [m] (Table I: 8.2 and 4.1 cm; the paper's
            appendix uses 8.1 and 4.2).
        upper_arm_length: [m].
        forearm_mass, forearm_com, forearm_inertia: forearm mass [kg], COM distance from the
            elbow [m] and inertia about its COM [kg m²]; seed 2 gives none, so seed 1 Table II's
            forearm is used.
        forearm_length: elbow to hand [m] (Table II's forearm), the lever of the hand force.
        body_mass: [kg] dividing the metabolic power.
        geometry: ``seed`` (Table I's optimal fibre and tendon slack lengths) or
            ``calibrated`` (both calibrated so the fibres work in a physiological range over
            0°–135°, :func:`calibrated_muscles`).
        passive: ``seed`` (the muscles' passive fibre force, no joint element: seed 2's model
            as written) or ``physiological`` (the passive fibre force lumped into a joint
            torque ``-k (θ - θ_r) - b ω`` with Wiegner & Watts' stiffness and neutral angle,
            :mod:`brachium.models.passive`); output ``tau_passive_elbow`` [N m].
        f_max_scale, tendon_slack_scale: factors on every muscle's maximum isometric force
            and tendon slack length (1: the tables' values; a mismatched plant otherwise).

    States ``theta_elbow`` [rad] (flexion, 0 = extended), ``omega_elbow`` [rad/s], then the
    muscle states. Parameters ``hand_force_x``, ``hand_force_y`` [N] (default 0): a force on
    the hand, x forward and y up with the upper arm hanging down, which acts on the elbow as
    ``τ = Jᵀ F`` with the hand at ``forearm_length (sin θ, −cos θ)`` from the elbow (output
    ``tau_hand_elbow`` [N m]).
    """
    for name, value in (("d_biceps", d_biceps), ("d_triceps", d_triceps),
                        ("upper_arm_length", upper_arm_length), ("forearm_mass", forearm_mass),
                        ("forearm_com", forearm_com), ("forearm_inertia", forearm_inertia),
                        ("forearm_length", forearm_length), ("body_mass", body_mass)):
        check_positive(name, value)
    check_geometry(geometry)
    preset = passive_preset(passive)
    family = curve_family(curves)
    inertia = forearm_inertia + forearm_mass * forearm_com**2
    b = ModelBuilder("elbow")
    th = b.state("theta_elbow", 0.0, 135.0 * math.pi / 180.0, math.pi / 4, "coordinate")
    w = b.state("omega_elbow", -30.0, 30.0, 0.0, "speed")
    g = b.parameter("gravity", gravity)
    delay_on = b.parameter("exo_delay_on", 0.0)
    tau_exo = exoskeleton_torque(b, "elbow", th, delay_on)
    force = ca.vertcat(b.parameter("hand_force_x", 0.0), b.parameter("hand_force_y", 0.0))
    tau_hand = forearm_length * (ca.cos(th) * force[0] + ca.sin(th) * force[1])
    lengths = [
        law_of_cosines_length(upper_arm_length, d_biceps, th, flexor=True),
        law_of_cosines_length(upper_arm_length, d_triceps, th, flexor=False),
    ]
    arms = [moment_arms(length, th) for length in lengths]
    velocities = [-r * w for r in arms]
    th0 = ca.DM(math.pi / 4)
    initial = [float(ca.substitute(length, th, th0)) for length in lengths]
    params = ELBOW_MUSCLES if geometry == "seed" else \
        calibrated_muscles(upper_arm_length, d_biceps, d_triceps)
    params = scaled_muscles(params, f_max_scale, tendon_slack_scale)
    mtus = [MuscleTendonUnit(m, family, tendon, passive=preset.fibre_passive,
                             damping=preset.fibre_damping) for m in params]
    muscle_states = add_muscles(b, mtus, lengths, velocities, initial, activation_dynamics,
                                body_mass)
    forces = [st.force for st in muscle_states]
    tau_muscle = sum(r * f for r, f in zip(arms, forces, strict=True))
    tau_gravity = -forearm_mass * g * forearm_com * ca.sin(th)
    tau_limit = joint_limit_torque(th, *JOINT_LIMITS) if joint_limits else 0.0 * th
    tau_passive = joint_torque(preset.elbow, th, w)
    b.set_rhs("theta_elbow", w)
    b.set_rhs("omega_elbow",
              (tau_muscle + tau_exo + tau_hand + tau_gravity + tau_limit + tau_passive) / inertia)
    for mtu, r in zip(mtus, arms, strict=True):
        b.output(f"moment_arm_{mtu.muscle.name}", r)
    b.outputs({
        "tau_muscle_elbow": tau_muscle, "tau_exo_elbow": tau_exo, "tau_hand_elbow": tau_hand,
        "tau_gravity_elbow": tau_gravity, "tau_limit_elbow": tau_limit,
        "tau_passive_elbow": tau_passive,
        "energy": 0.5 * inertia * w**2 - forearm_mass * g * forearm_com * ca.cos(th),
    })
    return b.build({
        "model": "elbow", "curves": family.name, "tendon": tendon,
        "activation_dynamics": activation_dynamics, "gravity": gravity,
        "joint_limits": joint_limits, "d_biceps": d_biceps, "d_triceps": d_triceps,
        "upper_arm_length": upper_arm_length, "forearm_inertia_about_elbow": inertia,
        "geometry": geometry, "passive": passive if isinstance(passive, str) else repr(passive),
        "rk4_max_step": compliant_max_step("elbow", family.name, geometry)
        if tendon == "compliant" else RK4_MAX_STEP_RIGID,
    })
