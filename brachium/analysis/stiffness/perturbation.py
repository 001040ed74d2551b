"""The perturbations: constant hand forces from the held posture, all cases stepped together
by the compiled batched RK4 stepper (:meth:`brachium.models.compiled.CompiledModel.step_batch`)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from brachium.analysis.stiffness.fitting import directions_unit
from brachium.analysis.stiffness.holding import DEFAULT_DT, HeldPosture
from brachium.analysis.stiffness.layout import layout
from brachium.errors import ParameterError, SolverError, check_positive
from brachium.models.model import Model


@dataclass(frozen=True, eq=False)
class Perturbations:
    """Raw perturbation results of one posture.

    Attributes:
        forces: (nF,) force levels [N].
        unit: (nD, 2) directions.
        dx: (nF, nD, 2) hand displacement at the end [m].
        path: (nF, nD, n_steps, 2) hand displacement over time [m].
        max_limit: (nF, nD) max |τ_limit| over time and joints [N m].
        drift: hand displacement after the duration without force [m].
        dt: the RK4 step used [s] (the duration divided into a whole number of steps).
        wall: time of the stepping [s].
    """

    forces: np.ndarray
    unit: np.ndarray
    dx: np.ndarray
    path: np.ndarray
    max_limit: np.ndarray
    drift: float
    dt: float
    wall: float


def step_count(duration: float, dt: float) -> tuple[int, float]:
    """``(n_steps, step)``: ``duration`` [s] in whole steps of about ``dt`` [s].

    Raises:
        ParameterError: ``dt`` is not positive or exceeds ``duration``.
    """
    duration = check_positive("duration", duration, "s")
    dt = check_positive("dt", dt, "s")
    if dt > duration:
        raise ParameterError(f"dt ({dt:g} s) must not exceed the duration ({duration:g} s)")
    n_steps = max(1, int(round(duration / dt)))
    return n_steps, duration / n_steps


def perturb(model: Model, held: HeldPosture, forces: Sequence[float], directions: int = 8,
            duration: float = 0.1, dt: float = DEFAULT_DT, *,
            backend: str = "auto") -> Perturbations:
    """Apply every (force level, direction) from the held posture for ``duration`` [s] (plus
    one unforced case measuring the drift), all cases stepped together: one call of the
    compiled batched stepper per RK4 step.

    Raises:
        SolverError: a perturbed state turned non-finite (a force far too large for the
            posture, or a step too large), naming the force level and the step.
    """
    from brachium.models.compiled import compile_model

    lay = layout(model)
    forces = np.asarray(forces, dtype=float)
    unit = directions_unit(directions)
    n_steps, dt = step_count(duration, dt)
    cases = np.array([np.zeros(2)] + [f * d for f in forces for d in unit])
    n = len(cases)
    P = np.tile(held.p, (n, 1))
    P[:, list(lay.force)] = cases
    names = [model.outputs[i] for i in (*lay.hand, *lay.limit)]
    # one RK4 step of dt per step, as the protocol has always been computed (not the
    # model's safe substeps: a step too large then shows as a diverged perturbation)
    stepper = compile_model(model, dt=dt, n_substeps=1, outputs=names, batch=n,
                            backend=backend)
    X = np.tile(held.x, (n, 1))
    U = np.tile(held.u, (n, 1))
    hand = np.empty((n, n_steps, 2))
    limit = np.zeros((n, n_steps))
    t0 = time.perf_counter()
    for k in range(n_steps):
        X, Y = stepper.step_batch_outputs(X, U, P)
        hand[:, k] = Y[:, :2]
        if lay.limit:
            limit[:, k] = np.max(np.abs(Y[:, 2:]), axis=1)
        if not np.all(np.isfinite(X)):
            bad = int(np.argmax(~np.all(np.isfinite(X), axis=1)))
            level = float(np.linalg.norm(cases[bad]))
            raise SolverError(
                f"perturbation with a {level:g} N hand force diverged at t = "
                f"{(k + 1) * dt:.4g} s (RK4 step {dt:g} s): the force is too large for the "
                f"posture, or the step too large")
    wall = time.perf_counter() - t0
    hand0 = np.asarray(model.output_function(held.x, held.u, held.p)).ravel()[list(lay.hand)]
    path = hand - hand0  # (cases, steps, 2)
    max_limit = limit.max(axis=1)
    nF, nD = len(forces), directions
    return Perturbations(
        forces=forces, unit=unit, dx=path[1:, -1].reshape(nF, nD, 2),
        path=path[1:].reshape(nF, nD, n_steps, 2), max_limit=max_limit[1:].reshape(nF, nD),
        drift=float(np.max(np.linalg.norm(path[0], axis=1))), dt=dt, wall=wall,
    )
