"""Forward simulation of a :class:`Model` into a :class:`Trajectory`.

Methods:

- ``rk4``: fixed-step classical Runge–Kutta, the step built once in CasADi and rolled out with
  ``Function.mapaccum`` (one call for the whole run);
- ``cvodes``: CasADi's adaptive BDF integrator (SUNDIALS CVODES) on the explicit dynamics, the
  reference;
- ``idas``: SUNDIALS IDAS on the model's *implicit* residual (``x' = z``, ``0 = r(x, z, u, p)``),
  an independent check of the implicit muscle–tendon formulation.

Controls are held constant over each step ``[t_k, t_k + dt)`` (sampled at ``t_k``); parameters
that vary in time are sampled at the step midpoint. An exoskeleton delay ``δ > 0`` makes the
model depend on its own past: the run then steps in Python, supplying ``θ(t_k + dt/2 - δ)`` by
linear interpolation of the state history (the state before t = 0 is taken as ``x0``).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np

from brachium.errors import ParameterError, check_choice, check_positive
from brachium.models.compiled import compile_model
from brachium.models.delay import require_delays
from brachium.models.excitation import SquareWave, Waveform, as_waveform
from brachium.models.integrators import rk4_step
from brachium.models.kernels import BACKENDS
from brachium.models.model import Model
from brachium.models.rollout import compile_rollout
from brachium.models.stepping import check_substeps, safe_rk4_substeps
from brachium.trajectory import Trajectory

METHODS = ("rk4", "cvodes", "idas")
ParameterSpec = Mapping[str, float | Callable[[np.ndarray], np.ndarray]]


def _parameter_schedule(model: Model, parameters: ParameterSpec | None, t_mid: np.ndarray
                        ) -> np.ndarray:
    """Parameter values (n_steps, np) at the step midpoints."""
    table = np.tile(model.p_default, (len(t_mid), 1))
    for name, value in (parameters or {}).items():
        i = model.parameter_index(name)
        table[:, i] = np.asarray(value(t_mid), dtype=float) if callable(value) else float(value)
    if not np.all(np.isfinite(table)):
        raise ParameterError("parameters must be finite")
    return table


def simulate(
    model: Model,
    x0: np.ndarray | Sequence[float] | None = None,
    excitation: SquareWave | Waveform | np.ndarray | Sequence[float] | str | None = None,
    duration: float = 1.0,
    *,
    dt: float = 1e-3,
    method: str = "rk4",
    n_substeps: int | None = None,
    parameters: ParameterSpec | None = None,
    exo_delay: float = 0.0,
    rtol: float = 1e-8,
    atol: float = 1e-8,
    backend: str = "casadi",
    metadata: Mapping[str, Any] | None = None,
) -> Trajectory:
    """Simulate ``model`` for ``duration`` [s] and return the Trajectory on the ``dt`` grid.

    Args:
        model: the model.
        x0: initial state (default ``model.x0``).
        excitation: controls: a case name (``fig6``, ``hop``...), a :class:`SquareWave`, a
            callable ``t -> (len(t), nu)``, a constant vector or an (n_steps, nu) array.
        duration: simulated time [s].
        dt: output grid and control interval [s]; each interval is ``n_substeps`` RK4 steps.
        method: ``rk4``, ``cvodes`` or ``idas``.
        n_substeps: RK4 steps per ``dt`` interval; None (default) takes
            :func:`~brachium.models.stepping.safe_rk4_substeps`, the fewest that keep the
            step within the model's measured stable and accurate step
            (``model.options["rk4_max_step"]``).
        parameters: parameter values by name, constants or callables of time [s].
        exo_delay: exoskeleton delay δ [s] (``rk4`` only); 0 uses the current joint angle.
        rtol, atol: tolerances of the adaptive integrators.
        backend: the words of :func:`brachium.models.compiled.compile_model`: ``casadi``
            (CasADi's virtual machine, the default), ``c`` (generated C code,
            :func:`~brachium.models.rollout.compile_rollout`; ``rk4`` only) or ``auto`` (C if a
            compiler exists, else CasADi).
        metadata: extra metadata stored in the Trajectory.

    A run whose state turns non-finite (or whose integrator fails) stops there: the Trajectory
    holds what was computed, ``complete=False``, with the reason in ``metadata["error"]``.
    """
    check_choice("simulation method", method, METHODS)
    check_choice("simulation backend", backend, BACKENDS)
    if backend != "casadi" and method != "rk4":
        raise ParameterError(f"backend={backend!r} (compiled RK4) needs method='rk4', got "
                             f"method={method!r}")
    duration = check_positive("duration", duration, "s")
    dt = check_positive("dt", dt, "s")
    if dt > duration:
        raise ParameterError(f"dt must not exceed the duration ({duration} s), got {dt} s")
    if abs(round(duration / dt) * dt - duration) > 1e-9 * max(duration, 1.0):
        raise ParameterError(
            f"dt ({dt:g} s) must divide the duration ({duration:g} s) into whole steps, got "
            f"{duration / dt:.6g} steps")
    if not 0 <= exo_delay < float("inf"):
        raise ParameterError(f"exo_delay must be finite and >= 0 s, got {exo_delay} s")
    if exo_delay > 0 and method != "rk4":
        raise ParameterError(f"exo_delay > 0 needs method='rk4', got method={method!r}")
    x0 = model.check_state(model.x0 if x0 is None else x0)
    n_substeps = safe_rk4_substeps(model, dt) if n_substeps is None else \
        check_substeps(n_substeps)
    n_steps = int(round(duration / dt))
    t = dt * np.arange(n_steps + 1)
    if not isinstance(excitation, str | SquareWave) and not callable(excitation) \
            and excitation is not None and np.ndim(excitation) == 2 \
            and len(excitation) not in (n_steps, n_steps + 1):
        raise ParameterError(
            f"an excitation array must have one row per step, {n_steps} (or {n_steps + 1}) "
            f"rows for duration {duration} s at dt {dt} s, got {len(excitation)}")
    waveform = as_waveform(excitation, model.nu, dt)
    u_steps = np.asarray(waveform(t[:-1]), dtype=float)
    if not np.all(np.isfinite(u_steps)):
        k = int(np.argmax(~np.all(np.isfinite(u_steps), axis=-1)))
        raise ParameterError(f"excitation must be finite, got {u_steps[k]} at t = {t[k]:.6g} s")
    if np.any(u_steps < model.u_lb - 1e-12) or np.any(u_steps > model.u_ub + 1e-12):
        raise ParameterError(
            f"excitation outside the control bounds [{model.u_lb.min()}, {model.u_ub.max()}]: "
            f"range [{u_steps.min()}, {u_steps.max()}]"
        )
    p_steps = _parameter_schedule(model, parameters, t[:-1] + dt / 2)

    error = None
    if exo_delay > 0:
        x, error = _rk4_delayed(model, x0, u_steps, p_steps, t, dt, exo_delay, backend,
                                n_substeps)
    elif backend != "casadi":
        rollout = compile_rollout(model, dt=dt, n_steps=n_steps, n_substeps=n_substeps,
                                  backend=backend)
        x = roll_compiled(rollout, x0, u_steps, p_steps)  # includes x0
    elif method == "rk4":
        # one substep rolled over every substep (not n substeps unrolled into one expression)
        n = n_substeps
        roll = rk4_step(model, dt / n).mapaccum(n_steps * n)
        x_all = np.asarray(roll(x0, np.repeat(u_steps, n, axis=0).T,
                                np.repeat(p_steps, n, axis=0).T)).T
        x = np.vstack([x0, x_all[n - 1:: n]])
    else:
        x, error = _sundials(model, method, x0, u_steps, p_steps, t, rtol, atol)

    bad = ~np.all(np.isfinite(x), axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        x = x[:k]
        error = error or (f"state became non-finite at t = {t[k]:.6g} s"
                          + (f" ({_step_text(dt, n_substeps)}; if the inputs are sane, the "
                             f"step is probably too large)" if method == "rk4" else ""))
    diverged = _diverged(model, x)
    if diverged is not None:
        k, name, value = diverged
        x = x[:k]
        error = error or (
            f"integration diverged at t = {t[k]:.6g} s ({name} = {value:.3g}, more than "
            f"{DIVERGENCE_FACTOR:g} times its bound); "
            + (f"the step ({_step_text(dt, n_substeps)}) is probably too large: try a smaller "
               f"dt or more n_substeps" if method == "rk4" else
               f"{method} diverged: check the inputs"))
    n = len(x)
    complete = error is None
    if not complete:
        warnings.warn(f"simulation incomplete: {error}", RuntimeWarning, stacklevel=2)
    t = t[:n]
    u_full = np.vstack([u_steps, u_steps[-1:]])[:n]
    p_full = np.vstack([p_steps, p_steps[-1:]])[:n]
    y = np.asarray(model.output_function.map(n)(x.T, u_full.T, p_full.T)).T if n else \
        np.zeros((0, len(model.outputs)))
    meta = {
        "model": model.name, "model_options": dict(model.options), "method": method, "dt": dt,
        "n_substeps": n_substeps if method == "rk4" else None,
        "duration": duration, "exo_delay": exo_delay, "backend": backend,
        "parameters": dict(zip(model.parameters, p_steps[0].tolist(), strict=True)),
        **dict(metadata or {}),
    }
    if error:
        meta["error"] = error
    return Trajectory(t, x, u_full, y.reshape(n, len(model.outputs)), model.states,
                      model.controls, model.outputs, meta, complete)


def _step_text(dt: float, n_substeps: int) -> str:
    """``RK4 step h s (dt = ... s in n substeps)`` for error messages."""
    if n_substeps == 1:
        return f"RK4 step dt = {dt:g} s"
    return f"RK4 step {dt / n_substeps:g} s: dt = {dt:g} s in {n_substeps} substeps"


#: a state beyond this many times max(1, |its bounds|) counts as a diverged integration
DIVERGENCE_FACTOR = 10.0


def _diverged(model: Model, x: np.ndarray) -> tuple[int, str, float] | None:
    """First row of ``x`` with a state beyond :data:`DIVERGENCE_FACTOR` times its bound:
    ``(row, state name, value)``, or None."""
    bound = np.maximum.reduce([np.ones(model.nx), np.abs(np.where(np.isfinite(model.x_lb),
                                                                   model.x_lb, 0.0)),
                               np.abs(np.where(np.isfinite(model.x_ub), model.x_ub, 0.0))])
    over = np.abs(x) > DIVERGENCE_FACTOR * bound
    rows = np.nonzero(over.any(axis=1))[0]
    if not len(rows):
        return None
    k = int(rows[0])
    i = int(np.argmax(over[k]))
    return k, model.states[i], float(x[k, i])


def roll_compiled(rollout: Any, x0: np.ndarray, u_steps: np.ndarray, p_steps: np.ndarray
                  ) -> np.ndarray:
    """Run a compiled rollout; parameters must be constant in time for it."""
    if not np.all(p_steps == p_steps[0]):
        raise ParameterError("a compiled backend needs parameters constant in time")
    return rollout(x0, u_steps, p_steps[0])


def _rk4_delayed(model: Model, x0: np.ndarray, u_steps: np.ndarray, p_steps: np.ndarray,
                 t: np.ndarray, dt: float, delay: float, backend: str = "casadi",
                 n_substeps: int = 1) -> tuple[np.ndarray, str | None]:
    """Step by step with θ(t - δ) from the state history (method of steps,
    :mod:`brachium.models.delay`)."""
    require_delays(model)
    step = rk4_step(model, dt, n_substeps) if backend == "casadi" else \
        compile_model(model, dt=dt, n_substeps=n_substeps, backend=backend).step
    x = np.full((len(t), model.nx), np.nan)
    x[0] = x0
    for k in range(len(t) - 1):
        t_lag = t[k] + dt / 2 - delay
        p = p_steps[k].copy()
        p[model.delay_switch] = 1.0
        for link in model.delays:
            p[link.parameter] = np.interp(t_lag, t[: k + 1], x[: k + 1, link.state],
                                          left=x0[link.state])
        x[k + 1] = np.asarray(step(x[k], u_steps[k], p)).ravel()
        if not np.all(np.isfinite(x[k + 1])):
            return x[: k + 2], f"state became non-finite at t = {t[k + 1]:.6g} s"
    return x, None


def _sundials(model: Model, method: str, x0: np.ndarray, u_steps: np.ndarray,
              p_steps: np.ndarray, t: np.ndarray, rtol: float, atol: float
              ) -> tuple[np.ndarray, str | None]:
    """Adaptive integration on the grid ``t`` with piecewise-constant controls and parameters.

    On failure the run is redone one grid interval at a time to keep every state reached.
    """
    x = ca.SX.sym("x", model.nx)
    up = ca.SX.sym("up", model.nu + model.n_params)
    u, p = up[: model.nu], up[model.nu:]
    opts = {"reltol": rtol, "abstol": atol, "max_num_steps": 100000}
    if method == "cvodes":
        dae = {"x": x, "u": up, "ode": model.dynamics(x, u, p)}
    else:
        z = ca.SX.sym("z", model.nx)
        dae = {"x": x, "z": z, "u": up, "ode": z, "alg": model.implicit(x, z, u, p)}
        opts["calc_ic"] = True
    controls = np.hstack([u_steps, p_steps]).T
    dt = float(t[1] - t[0])
    # One integrator call per grid interval, so the solver restarts at every control change
    # (a BDF history carried across a jump in the controls makes CVODES fail).
    one_step = ca.integrator(f"{model.name}_{method}", method, dae, 0.0, dt, opts)
    z0 = {}
    if method == "idas":
        z0["z0"] = np.asarray(model.dynamics(x0, u_steps[0], p_steps[0])).ravel()
    try:
        roll = one_step.mapaccum("roll", len(t) - 1, ["x0"] + (["z0"] if z0 else []),
                                 ["xf"] + (["zf"] if z0 else []))
        xf = np.asarray(roll(x0=x0, u=controls, **z0)["xf"]).T
        return np.vstack([x0, xf]), None
    except RuntimeError as exc:
        reason = f"{method} failed: {str(exc).strip().splitlines()[-1]}"
    rows = [x0]
    for k in range(len(t) - 1):
        try:
            if z0:
                z0["z0"] = np.asarray(model.dynamics(rows[-1], u_steps[k], p_steps[k])).ravel()
            rows.append(np.asarray(one_step(x0=rows[-1], u=controls[:, k], **z0)["xf"]).ravel())
        except RuntimeError:
            break
    return np.array(rows), reason
