"""``n_steps`` RK4 steps of a model in one C call: :func:`compile_rollout`.

The steps are one CasADi ``mapaccum`` over the RK4 step of
:func:`brachium.models.integrators.rk4_step` (its substeps looped, not unrolled), generated,
compiled and called by :mod:`brachium.models.kernels` (CasADi's virtual machine without a
compiler). For time-varying parameters, any number of steps and a run-time step size see
:mod:`brachium.models.schedule_rollout`.
"""

from __future__ import annotations

import threading
from typing import Any

import casadi as ca
import numpy as np

from brachium.errors import ParameterError, check_int, check_positive
from brachium.models.input_checks import fill, refuse
from brachium.models.integrators import rk4_step
from brachium.models.kernels import c_name, kernels, resolve_backend
from brachium.models.model import Model
from brachium.models.stepping import check_substeps, safe_rk4_substeps

__all__ = ["CompiledRollout", "compile_rollout"]


class CompiledRollout:
    """``n_steps`` RK4 steps in one C call (a CasADi ``mapaccum``); see :func:`compile_rollout`.

    Calling it: ``rollout(x0, U, p=None) -> X`` with ``x0`` (nx,), ``U`` (n_steps, nu) the
    controls held over each step, ``p`` (np,) constant; ``X`` (n_steps + 1, nx) the states at
    ``0, dt, ..., n_steps dt`` (a copy). The same thread-safety rule as
    :class:`~brachium.models.compiled.CompiledModel`.
    """

    def __init__(self, model: Model, *, dt: float, n_steps: int, n_substeps: int,
                 backend: str, checked: bool = True) -> None:
        dt, n_substeps = check_positive("dt", dt, "s"), check_substeps(n_substeps)
        n_steps = check_int("n_steps", n_steps, low=1)
        self.checked = bool(checked)
        compiler = resolve_backend(backend)
        self.model, self.dt, self.n_steps, self.n_substeps = model, dt, n_steps, n_substeps
        prefix = f"brachium_{c_name(model.name)}"
        acc = rk4_step(model, dt, n_substeps, rolled=True).mapaccum(f"{prefix}_acc", n_steps)
        x0 = ca.MX.sym("x0", model.nx)
        U = ca.MX.sym("U", model.nu, n_steps)
        pm = ca.MX.sym("p", model.n_params)
        X = ca.horzcat(x0, acc(x0, U, ca.repmat(pm, 1, n_steps)))
        fn = ca.Function(f"{prefix}_rollout{n_steps}", [x0, U, pm], [X], ["x0", "U", "p"], ["X"])
        (self._kernel,), self.library_path, self.backend = kernels([fn], compiler, backend)
        self._lock = threading.Lock()

    def __call__(self, x0: Any, U: Any, p: Any = None) -> np.ndarray:
        """States (n_steps + 1, nx) from ``x0`` under controls ``U`` (n_steps, nu)."""
        m = self.model
        U = np.asarray(U, dtype=float)
        if U.shape != (self.n_steps, m.nu):
            raise ParameterError(f"U of model {m.name!r} must have shape "
                                 f"({self.n_steps}, {m.nu}), got {U.shape}")
        if not self._lock.acquire(blocking=False):
            raise RuntimeError("CompiledRollout called from two threads at once")
        try:
            xb, ub, pb = self._kernel.inputs
            fill(xb, x0, "x0", m)
            ub.reshape(self.n_steps, m.nu)[:] = U  # C-order rows = CasADi columns
            fill(pb, m.p_default if p is None else p, "p", m)
            if self.checked:
                refuse(m, [("x0", xb), ("U", U), ("p", pb)])
            self._kernel()
            return self._kernel.outputs[0].reshape(self.n_steps + 1, m.nx).copy()
        finally:
            self._lock.release()


def compile_rollout(model: Model, *, dt: float, n_steps: int, n_substeps: int | None = None,
                    backend: str = "auto", checked: bool = True) -> CompiledRollout:
    """Compile ``n_steps`` RK4 steps of ``dt`` [s] into one function (one C call per rollout).

    Args:
        model: the symbolic model.
        dt: step size [s].
        n_steps: number of steps per rollout (the horizon is ``n_steps * dt`` s).
        n_substeps: RK4 substeps per step; None (default): as for
            :func:`~brachium.models.compiled.compile_model`.
        backend: as for :func:`~brachium.models.compiled.compile_model`.
        checked: refuse NaN/inf in ``x0``, ``U``, ``p`` and controls outside their bounds
            (:class:`ParameterError`, checked in NumPy before the call: ~10 µs per 1000
            steps); ``checked=False`` skips the test.

    Returns:
        A :class:`CompiledRollout` ``(x0, U, p=None) -> X`` of shape (n_steps + 1, nx).
    """
    if n_substeps is None:
        n_substeps = safe_rk4_substeps(model, check_positive("dt", dt, "s"))
    return CompiledRollout(model, dt=dt, n_steps=n_steps, n_substeps=n_substeps,
                           backend=backend, checked=checked)
