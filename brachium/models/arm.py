"""The planar two-link arm of seed 1 with four muscles (AD, PD, BB, TB)."""

from __future__ import annotations

import dataclasses
import functools
import math

import casadi as ca

from brachium.errors import check_choice, check_positive
from brachium.models.actuation import exoskeleton_torque, joint_limit_torque
from brachium.models.calibration import calibrate_all, check_geometry, length_function
from brachium.models.curves import CurveFamily, curve_family
from brachium.models.geometry import (
    SHOULDER_MOMENT_ARMS_HOLZBAUR_AT_0,
    anterior_deltoid_length,
    biceps_length_pigeon,
    posterior_deltoid_length,
    triceps_length_pigeon,
)
from brachium.models.model import Model, ModelBuilder, recorded
from brachium.models.mtu import MuscleTendonUnit
from brachium.models.muscle import MuscleParameters, scaled_muscles
from brachium.models.musculature import add_muscles, moment_arms
from brachium.models.passive import PassivePreset, joint_torque, passive_preset
from brachium.models.skeleton import (
    LAN2008,
    TABLE_II,
    Segments,
    forward_dynamics,
    hand_jacobian,
    hand_position,
    mass_matrix,
    potential_energy,
)
from brachium.models.stepping import RK4_MAX_STEP_RIGID, compliant_max_step

#: Vmax = 8.18 l_opt per second (seed 1: 0.45 m/s over 0.055 m of the hopper muscle)
VMAX_PER_LOPT = 0.45 / 0.055

#: Seed 1 Table I muscles (Fmax N, l_opt m, tendon slack m), order AD, PD, BB, TB.
ARM_MUSCLES = (
    MuscleParameters("AD", 1147.99, 0.11, 0.10, VMAX_PER_LOPT * 0.11),
    MuscleParameters("PD", 265.99, 0.138, 0.04, VMAX_PER_LOPT * 0.138),
    MuscleParameters("BB", 1063.99, 0.16, 0.2333, VMAX_PER_LOPT * 0.16),
    MuscleParameters("TB", 2004.65, 0.136, 0.1238, VMAX_PER_LOPT * 0.136),
)
PRESETS = {"table2": TABLE_II, "lan2008": LAN2008}
#: soft joint limits [rad]: shoulder -90°..180°, elbow 0°..160°
JOINT_LIMITS = ((-math.pi / 2, math.pi), (0.0, 160.0 * math.pi / 180.0))
DEFAULT_BODY_MASS = 70.0
#: ranges of motion [rad] the calibrated geometry is fitted over: shoulder -30°..150° (AD, PD),
#: elbow 0°..150° (BB, TB)
CALIBRATION_RANGES = ((-math.pi / 6, 5 * math.pi / 6),) * 2 + ((0.0, 5 * math.pi / 6),) * 2


def arm_lengths(theta_shoulder: ca.SX, theta_elbow: ca.SX,
                shoulder_moment_arms: tuple[float, float]) -> list[ca.SX]:
    """MTU lengths [m] of AD, PD, BB, TB at the joint angles [rad]."""
    r_ad, r_pd = shoulder_moment_arms
    return [
        anterior_deltoid_length(theta_shoulder, r_ad),
        posterior_deltoid_length(theta_shoulder, r_pd),
        biceps_length_pigeon(theta_elbow), triceps_length_pigeon(theta_elbow),
    ]


@functools.cache
def calibrated_muscles(
    shoulder_moment_arms: tuple[float, float] = SHOULDER_MOMENT_ARMS_HOLZBAUR_AT_0,
) -> tuple[MuscleParameters, ...]:
    """Table I's muscles with ``l_opt`` and ``l_slack`` calibrated on the arm's own MTU lengths
    over :data:`CALIBRATION_RANGES` (:mod:`brachium.models.calibration`)."""
    theta = ca.SX.sym("theta")
    lengths = arm_lengths(theta, theta, tuple(shoulder_moment_arms))
    return calibrate_all(ARM_MUSCLES, [length_function(e, theta) for e in lengths],
                         CALIBRATION_RANGES)


@recorded
def arm(
    *,
    muscles: bool = True,
    curves: str | CurveFamily = "ko2018",
    tendon: str = "rigid",
    activation_dynamics: bool = False,
    preset: str = "table2",
    joint_limits: bool | None = None,
    gravity: float = 9.81,
    body_mass: float = DEFAULT_BODY_MASS,
    shoulder_moment_arms: tuple[float, float] = SHOULDER_MOMENT_ARMS_HOLZBAUR_AT_0,
    geometry: str = "seed",
    passive: str | PassivePreset = "seed",
    f_max_scale: float = 1.0,
    tendon_slack_scale: float = 1.0,
    segment_mass_scale: float = 1.0,
) -> Model:
    """The planar two-link arm of seed 1 (Tables I–II, eqs. 1–8).

    Args:
        muscles: False gives the bare two-link arm (joint torques ``tau_shoulder``,
            ``tau_elbow`` [N m] as controls, no joint limits by default).
        curves: muscle curve family (``ko2018``, ``degroote2016``, ``noorani2025``).
        tendon: ``rigid`` or ``compliant``.
        activation_dynamics: False applies the controls as activations (seed 1's arm cases).
        preset: ``table2`` (seed 1 Table II) or ``lan2008`` (the arm of seed 1's released code).
        joint_limits: soft limits at shoulder -90°..180°, elbow 0°..160° (default: on with
            muscles, off for the bare arm).
        gravity: gravitational acceleration [m/s²], the default value of parameter ``gravity``.
        body_mass: body mass [kg] dividing the metabolic power (default 70 kg).
        shoulder_moment_arms: constant moment arms (AD, PD) [m], both > 0; default
            ``geometry.SHOULDER_MOMENT_ARMS_HOLZBAUR_AT_0`` (10.3 and 22.6 mm), the values of
            seed 1's code's torque polynomials at θ = 0, which reproduce its hand-loop turning
            senses and let the arm hold postures against gravity;
            ``geometry.SHOULDER_MOMENT_ARMS_LINEAR_LENGTHS`` (38.2 mm each) is what the code's
            linear shoulder MTU lengths imply.
        geometry: ``seed`` (Table I's optimal fibre and tendon slack lengths) or
            ``calibrated`` (both calibrated so the fibres work in a physiological range over
            the range of motion, :func:`calibrated_muscles`).
        passive: ``seed`` (the muscles' passive fibre force and the segment preset's joint
            damping only: seed 1's model) or ``physiological`` (the passive fibre force lumped
            into joint torques ``-k (θ - θ_r) - b ω``: Wiegner & Watts' elbow stiffness and
            neutral angle, a viscous shoulder, :mod:`brachium.models.passive`); outputs
            ``tau_passive_shoulder``, ``tau_passive_elbow`` [N m].
        f_max_scale, tendon_slack_scale: factors on every muscle's maximum isometric force
            and tendon slack length (1: the tables' values; a mismatched plant otherwise).
        segment_mass_scale: factor on both segments' masses and inertias (same geometry).

    States ``theta_shoulder``, ``theta_elbow`` [rad], ``omega_shoulder``, ``omega_elbow``
    [rad/s], then the muscle states. Parameters: ``gravity``, ``hand_force_x/y`` [N], the
    exoskeleton's ``exo_gain_<j>``, ``exo_ref_<j>``, ``exo_delayed_<j>`` for j in shoulder,
    elbow, and ``exo_delay_on``.
    """
    seg: Segments = PRESETS[check_choice("arm preset", preset, PRESETS)]
    if check_positive("segment_mass_scale", segment_mass_scale) != 1.0:
        seg = dataclasses.replace(seg, m1=seg.m1 * segment_mass_scale,
                                  i1=seg.i1 * segment_mass_scale,
                                  m2=seg.m2 * segment_mass_scale,
                                  i2=seg.i2 * segment_mass_scale)
    check_positive("body_mass", body_mass, "kg")
    r_ad = check_positive("shoulder_moment_arms[0] (AD)", shoulder_moment_arms[0], "m")
    r_pd = check_positive("shoulder_moment_arms[1] (PD)", shoulder_moment_arms[1], "m")
    check_geometry(geometry)
    pre = passive_preset(passive)
    if joint_limits is None:
        joint_limits = muscles
    family = curve_family(curves)
    name = "arm" if muscles else "arm_bare"
    b = ModelBuilder(name)
    th1 = b.state("theta_shoulder", -math.pi, math.pi, 0.0, "coordinate")
    th2 = b.state("theta_elbow", -math.pi, math.pi, math.pi / 2, "coordinate")
    w1 = b.state("omega_shoulder", -30.0, 30.0, 0.0, "speed")
    w2 = b.state("omega_elbow", -30.0, 30.0, 0.0, "speed")
    q, qd = ca.vertcat(th1, th2), ca.vertcat(w1, w2)
    g = b.parameter("gravity", gravity)
    force = ca.vertcat(b.parameter("hand_force_x", 0.0), b.parameter("hand_force_y", 0.0))
    delay_on = b.parameter("exo_delay_on", 0.0)
    tau_exo = ca.vertcat(
        exoskeleton_torque(b, "shoulder", th1, delay_on),
        exoskeleton_torque(b, "elbow", th2, delay_on),
    )
    jac = hand_jacobian(seg, q)
    tau_hand = jac.T @ force

    if muscles:
        lengths = arm_lengths(th1, th2, (r_ad, r_pd))
        params = ARM_MUSCLES if geometry == "seed" else calibrated_muscles((r_ad, r_pd))
        params = scaled_muscles(params, f_max_scale, tendon_slack_scale)
        mtus = [MuscleTendonUnit(m, family, tendon, passive=pre.fibre_passive,
                                 damping=pre.fibre_damping) for m in params]
        arms = [moment_arms(length, q) for length in lengths]  # 1 × 2 each
        velocities = [-(r @ qd) for r in arms]
        q0 = ca.DM([0.0, math.pi / 2])
        initial = [float(ca.substitute(length, q, q0)) for length in lengths]
        muscle_states = add_muscles(b, mtus, lengths, velocities, initial, activation_dynamics,
                             body_mass)
        forces = [st.force for st in muscle_states]
        tau_muscle = sum((r.T * f for r, f in zip(arms, forces, strict=True)), ca.SX.zeros(2))
        for mtu, r in zip(mtus, arms, strict=True):
            b.output(f"moment_arm_{mtu.muscle.name}", ca.sum2(r))
    else:
        tau_muscle = ca.vertcat(b.control("tau_shoulder", -100.0, 100.0, "torque"),
                                b.control("tau_elbow", -100.0, 100.0, "torque"))
    if joint_limits:
        tau_limit = ca.vertcat(*[joint_limit_torque(th, lo, hi)
                                 for th, (lo, hi) in zip((th1, th2), JOINT_LIMITS, strict=True)])
    else:
        tau_limit = ca.SX.zeros(2)

    tau_passive = ca.vertcat(joint_torque(pre.shoulder, th1, w1), joint_torque(pre.elbow, th2, w2))
    tau = tau_muscle + tau_exo + tau_hand + tau_limit + tau_passive
    qdd = forward_dynamics(seg, q, qd, tau, g)
    b.set_rhs("theta_shoulder", w1)
    b.set_rhs("theta_elbow", w2)
    b.set_rhs("omega_shoulder", qdd[0])
    b.set_rhs("omega_elbow", qdd[1])

    hand = hand_position(seg, q)
    hand_v = jac @ qd
    kinetic = 0.5 * qd.T @ mass_matrix(seg, q) @ qd
    b.outputs({
        "hand_x": hand[0], "hand_y": hand[1], "hand_vx": hand_v[0], "hand_vy": hand_v[1],
        "tau_muscle_shoulder": tau_muscle[0], "tau_muscle_elbow": tau_muscle[1],
        "tau_exo_shoulder": tau_exo[0], "tau_exo_elbow": tau_exo[1],
        "tau_hand_shoulder": tau_hand[0], "tau_hand_elbow": tau_hand[1],
        "tau_limit_shoulder": tau_limit[0], "tau_limit_elbow": tau_limit[1],
        "tau_passive_shoulder": tau_passive[0], "tau_passive_elbow": tau_passive[1],
        "energy": kinetic + potential_energy(seg, q, g),
    })
    return b.build({
        "model": "arm", "muscles": muscles, "curves": family.name, "tendon": tendon,
        "activation_dynamics": activation_dynamics, "preset": preset,
        "joint_limits": joint_limits, "gravity": gravity, "body_mass": body_mass,
        "segments": seg.__dict__, "shoulder_moment_arms": [r_ad, r_pd], "geometry": geometry,
        "passive": passive if isinstance(passive, str) else repr(passive),
        "rk4_max_step": compliant_max_step("arm", family.name, geometry)
        if muscles and tendon == "compliant" else RK4_MAX_STEP_RIGID,
    })
