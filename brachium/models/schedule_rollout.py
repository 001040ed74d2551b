"""RK4 under a schedule of controls and parameters with a run-time step size, in one C call.

The OCP's dynamic-consistency check (:func:`brachium.ocp.problem.dynamic_consistency`) runs
on it: one compiled library per model serves every mesh, step size and number of steps.
"""

from __future__ import annotations

import ctypes
import hashlib
import threading
from typing import Any

import casadi as ca
import numpy as np

from brachium.errors import ParameterError, check_positive
from brachium.models import compile_cache
from brachium.models.input_checks import refuse
from brachium.models.integrators import rk4_expression
from brachium.models.kernels import CFLAGS, VM_FALLBACK, c_name, generate, resolve_backend
from brachium.models.model import Model
from brachium.models.stepping import check_substeps

__all__ = ["ScheduleRollout", "compile_schedule_rollout"]


class ScheduleRollout:
    """RK4 under a schedule of controls *and* parameters, any number of steps, any step size,
    in one C call; see :func:`compile_schedule_rollout`.

    Calling it: ``rollout(x0, U, P, dt) -> X`` with ``x0`` (nx,), ``U`` (n, nu) and ``P``
    (n, np) (or (np,) constant) held over each step, ``dt`` [s] the step; ``X`` (n + 1, nx)
    the states at ``0, dt, ..., n dt``. Each step is the expression of
    :func:`brachium.models.integrators.rk4_step` with one substep, the step size an input of the
    compiled function instead of a constant. Calls from several threads take turns.
    """

    def __init__(self, model: Model, *, backend: str, checked: bool = True) -> None:
        self.model, self.checked = model, bool(checked)
        compiler = resolve_backend(backend)
        x = ca.SX.sym("x", model.nx)
        u = ca.SX.sym("u", model.nu)
        p = ca.SX.sym("p", model.n_params)
        h = ca.SX.sym("h")
        x_next = ca.densify(rk4_expression(lambda t, z: model.dynamics(z, u, p), x, 0.0, h))
        self._step = ca.Function(f"brachium_{c_name(model.name)}_hstep", [x, u, p, h],
                                 [x_next])
        self.backend, self.library_path = "casadi", None
        self._f: Any = None
        name = f"brachium_{c_name(model.name)}_schedule_rollout"
        built = None
        if compiler is not None:
            source = generate([self._step]) + _SCHEDULE_DRIVER.format(
                name=name, nx=model.nx, nu=model.nu, sz_w=self._step.sz_w() + 1,
                sz_iw=self._step.sz_iw() + 1)
            built = compile_cache.build_or_fall_back(
                lambda: compile_cache.build(source, CFLAGS, compiler,
                                            lambda lib: getattr(lib, name)),
                what="compiled schedule rollout", fallback=VM_FALLBACK,
                required=backend == "c")
        if built is not None:
            self._lib, self.library_path = built
            self._f = getattr(self._lib, name)
            self._f.restype = ctypes.c_int
            self.backend = "c"
        self._lock = threading.Lock()

    def __call__(self, x0: Any, U: Any, P: Any, dt: float, n_substeps: int = 1) -> np.ndarray:
        """States (n + 1, nx) from ``x0`` under ``U`` (n, nu) and ``P`` (n, np) or (np,), each
        step of ``dt`` [s] taken as ``n_substeps`` RK4 substeps of ``dt / n_substeps`` (rolled
        in C, as :func:`brachium.models.simulate.simulate` rolls its substeps)."""
        m = self.model
        dt = check_positive("dt", dt, "s")
        n_substeps = check_substeps(n_substeps)
        x0 = np.ascontiguousarray(np.asarray(x0, dtype=float).reshape(-1))
        U = np.ascontiguousarray(U, dtype=float)
        P = np.ascontiguousarray(P, dtype=float)
        n = U.shape[0] if U.ndim == 2 else -1
        if x0.size != m.nx or U.ndim != 2 or U.shape[1] != m.nu or n < 1:
            raise ParameterError(f"x0 and U of model {m.name!r} must have shapes ({m.nx},) "
                                 f"and (n, {m.nu}), got {x0.shape} and {U.shape}")
        if P.shape not in ((m.n_params,), (n, m.n_params)):
            raise ParameterError(f"P of model {m.name!r} must have shape ({m.n_params},) or "
                                 f"({n}, {m.n_params}), got {P.shape}")
        if self.checked:
            refuse(m, [("x0", x0), ("U", U), ("P", P)])
        X = np.empty((n + 1, m.nx))
        with self._lock:  # shared through compile_schedule_rollout's cache: wait, don't fail
            if self._f is not None:
                self._f(ctypes.c_void_p(x0.ctypes.data), ctypes.c_void_p(U.ctypes.data),
                        ctypes.c_void_p(P.ctypes.data),
                        ctypes.c_longlong(m.n_params if P.ndim == 2 else 0), ctypes.c_double(dt),
                        ctypes.c_longlong(n_substeps), ctypes.c_longlong(n),
                        ctypes.c_void_p(X.ctypes.data))
            else:
                roll = self._step.mapaccum(n * n_substeps)
                Pm = np.repeat(np.broadcast_to(P, (n, m.n_params)), n_substeps, axis=0)
                Um = np.repeat(U, n_substeps, axis=0)
                X[0] = x0
                X[1:] = np.asarray(roll(x0, Um.T, Pm.T, dt / n_substeps)).T[n_substeps - 1::
                                                                             n_substeps]
        return X


_SCHEDULE_DRIVER = """
CASADI_SYMBOL_EXPORT int {name}(const casadi_real* x0, const casadi_real* U,
    const casadi_real* P, long long p_stride, casadi_real h, long long n_sub, long long n,
    casadi_real* X) {{
  const casadi_real* arg[4];
  casadi_real* res[1];
  casadi_real w[{sz_w}];
  casadi_int iw[{sz_iw}];
  casadi_real xa[{nx}], xb[{nx}];
  casadi_real hs = h / n_sub;
  long long k, j;
  int i;
  for (i = 0; i < {nx}; ++i) X[i] = x0[i];
  arg[3] = &hs;
  for (k = 0; k < n; ++k) {{
    arg[0] = X + k*{nx};
    arg[1] = U + k*{nu};
    arg[2] = P + k*p_stride;
    for (j = 0; j < n_sub; ++j) {{  /* substeps through two scratch states, the last into X */
      res[0] = j == n_sub - 1 ? X + (k + 1)*{nx} : (j % 2 ? xb : xa);
      if (casadi_f0(arg, res, iw, w, 0)) return 1;
      arg[0] = res[0];
    }}
  }}
  return 0;
}}
"""


_schedule_rollouts: dict[tuple[str, str], ScheduleRollout] = {}


def _fingerprint(model: Model) -> str:
    """What a :class:`ScheduleRollout` depends on: the dynamics, names and control bounds."""
    return hashlib.sha256("\0".join([
        model.dynamics.serialize(), repr((model.name, model.states, model.controls,
                                          model.parameters)),
        model.u_lb.tobytes().hex(), model.u_ub.tobytes().hex(),
    ]).encode()).hexdigest()


def compile_schedule_rollout(model: Model, backend: str = "auto") -> ScheduleRollout:
    """Compile RK4 under time-varying controls and parameters with a run-time step size.

    One library per model (cached on disk like
    :func:`~brachium.models.compiled.compile_model`, and in memory per
    process by a fingerprint of the model's dynamics, so that a model rebuilt with the same
    content reuses it without code generation): any number of steps and any ``dt`` use it.
    The OCP's dynamic-consistency check runs on it.

    Args:
        model: the symbolic model.
        backend: as for :func:`~brachium.models.compiled.compile_model`.

    Returns:
        A :class:`ScheduleRollout` ``(x0, U, P, dt) -> X`` of shape (n + 1, nx).
    """
    key = (_fingerprint(model), backend)
    rollout = _schedule_rollouts.get(key)
    if rollout is None or rollout.backend != "c":
        rollout = ScheduleRollout(model, backend=backend)
        _schedule_rollouts[key] = rollout
    return rollout
