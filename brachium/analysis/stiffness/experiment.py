"""The experiment: hold, perturb, fit per posture; then over postures."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np

from brachium.analysis.stiffness.ellipse import ellipse
from brachium.analysis.stiffness.fitting import fit_stiffness
from brachium.analysis.stiffness.holding import DEFAULT_DT, hold_posture
from brachium.analysis.stiffness.linear import analytic_stiffness, linear_dynamic_stiffness
from brachium.analysis.stiffness.perturbation import perturb, step_count
from brachium.analysis.stiffness.postures import (
    INITIAL_SHOULDER_DEG,
    POSTURES_DEG,
    parse_postures,
)
from brachium.analysis.stiffness.results import (
    LIMIT_EXCLUSION_TORQUE,
    FailedPosture,
    ForceLevel,
    PostureStiffness,
    Protocol,
    StiffnessExperiment,
)
from brachium.errors import ParameterError, SolverError, check_int, check_positive, check_range
from brachium.models.model import Model

DEFAULT_FORCES = (0.5, 1.0, 2.0, 5.0, 10.0)


def posture_stiffness(model: Model, theta_deg: tuple[float, float], forces: Sequence[float],
                      directions: int = 8, duration: float = 0.1, co_contraction: float = 0.0,
                      *, parameters: Mapping[str, float] | None = None,
                      dt: float = DEFAULT_DT) -> PostureStiffness:
    """Hold one posture, perturb it, fit ``K`` per force level.

    Raises:
        SolverError: the posture cannot be held, or a perturbation diverged.
    """
    held = hold_posture(model, np.radians(theta_deg), co_contraction, parameters=parameters,
                        drift_duration=duration, dt=dt)
    raw = perturb(model, held, forces, directions, duration, dt)
    levels = []
    for i, level in enumerate(raw.forces):
        K, r2 = fit_stiffness(raw.dx[i], level * raw.unit)
        worst = float(raw.max_limit[i].max())
        levels.append(ForceLevel(
            force=float(level), K=K, R2=r2, ellipse=ellipse(K), max_limit_torque=worst,
            excluded=bool(worst > LIMIT_EXCLUSION_TORQUE),
            max_displacement_mm=float(1e3 * np.linalg.norm(raw.dx[i], axis=1).max()),
        ))
    return PostureStiffness(
        theta_deg=(float(theta_deg[0]), float(theta_deg[1])), hold=held,
        analytic=analytic_stiffness(model, held),
        linear_dynamic=linear_dynamic_stiffness(model, held, duration, directions),
        levels=tuple(levels), perturbations=raw,
    )


def run_stiffness(
    model: Model,
    postures: str | Iterable[str] | Mapping[str, tuple[float, float]] = tuple(POSTURES_DEG),
    forces: Sequence[float] = DEFAULT_FORCES,
    directions: int = 8,
    duration: float = 0.1,
    co_contraction: float = 0.0,
    *,
    gravity: float | None = 0.0,
    dt: float = DEFAULT_DT,
    on_posture: Callable[[str, PostureStiffness | FailedPosture], None] | None = None,
) -> StiffnessExperiment:
    """The stiffness protocol over postures and force levels.

    Args:
        model: a two-joint arm with ``hand_force_x/y`` parameters (``brachium.models.arm()``).
        postures: names (extended, eating, literature, initial), ``"θ1,θ2"`` [deg] strings, or
            a mapping ``label -> (shoulder_deg, elbow_deg)``.
        forces: force levels [N], each > 0.
        directions: number of directions (3..64), 360°/n apart from 0° (+x).
        duration: perturbation time [s].
        co_contraction: lower bound on every control while holding (0..1).
        gravity: gravity [m/s²] during the experiment; 0 (default) is the horizontal-plane
            protocol of the human experiments; None keeps the model's default.
        dt: RK4 step [s]; the duration is divided into whole steps, and the step used is the
            one recorded (``protocol.dt_s``).
        on_posture: called with each posture's result as soon as it is known (a command
            records them, so an interrupted run keeps the finished postures).

    Returns:
        The :class:`StiffnessExperiment`; postures that cannot be held (or whose perturbation
        diverged) are under ``failed``.
    """
    postures_deg = dict(postures) if isinstance(postures, Mapping) else parse_postures(postures)
    forces = [check_positive("force level", f, "N") for f in forces]
    if not forces:
        raise ParameterError("at least one force level is needed")
    directions = check_int("directions", directions, 3, 64)
    duration = check_range("duration", duration, 1e-3, 5.0, "s")
    _, dt = step_count(duration, dt)
    co_contraction = check_range("co_contraction", co_contraction, 0.0, 1.0)
    if gravity is not None and not np.isfinite(gravity):
        raise ParameterError(f"gravity must be finite, got {gravity}")
    parameters = None if gravity is None else {"gravity": float(gravity)}
    t0 = time.perf_counter()
    results: dict[str, PostureStiffness] = {}
    failed: dict[str, FailedPosture] = {}
    for label, th in postures_deg.items():
        result: PostureStiffness | FailedPosture
        try:
            result = posture_stiffness(model, th, forces, directions, duration, co_contraction,
                                       parameters=parameters, dt=dt)
            results[label] = result
        except SolverError as exc:
            result = FailedPosture((float(th[0]), float(th[1])), str(exc))
            failed[label] = result
        if on_posture is not None:
            on_posture(label, result)
    protocol = Protocol(forces_N=tuple(forces), directions=directions, duration_s=duration,
                        dt_s=dt, co_contraction=co_contraction,
                        gravity=None if gravity is None else float(gravity),
                        initial_shoulder_deg=INITIAL_SHOULDER_DEG)
    return StiffnessExperiment(
        model=model.name,
        model_options={k: v for k, v in model.options.items() if k != "segments"},
        protocol=protocol, postures=results, failed=failed,
        wall_time_s=time.perf_counter() - t0,
    )
