"""The compiled model: numeric dynamics, RK4 stepper, batched stepper and outputs.

:func:`compile_model` turns a :class:`~brachium.models.model.Model` into a
:class:`CompiledModel` with

- ``dynamics(x, u, p) -> dx/dt``;
- ``step(x, u, p) -> x(t + dt)``: ``n_substeps`` fixed RK4 steps of size ``dt / n_substeps``
  with ``u`` and ``p`` held constant over the call;
- ``step_batch(X, U, P)``: the same step for ``N`` independent instances (rows): the SIMD
  kernel of :mod:`brachium.models.simd` (2, 4 or 8 rows per vector instruction, optionally
  split over threads), or one C call of a serial CasADi ``Function.map(N)``;
- ``outputs(x, u, p)``: the named outputs.

The functions are generated, compiled, cached and called by :mod:`brachium.models.kernels`;
without a C compiler (or without a writable cache), ``backend="auto"`` warns and falls back to
CasADi's virtual machine: same numbers, slower calls.

Checked mode (``checked=True``, the default): every call refuses a NaN or infinite entry of
``x``, ``u``, ``p`` and a control outside ``[u_lb, u_ub]`` (beyond :data:`BOUND_TOLERANCE`)
with a :class:`ParameterError` naming the entry and its value. The test is computed inside the
compiled function (an extra output counting bad inputs, :mod:`brachium.models.input_checks`),
so it costs one Python comparison per call; ``checked=False`` is the unchecked fast path that
lets NaN propagate.

Thread safety: a :class:`CompiledModel` owns its input, output and work buffers, so one
instance must not be called from two threads at once; doing so raises :class:`RuntimeError`
(a non-blocking lock guards every call). Separate instances (e.g. one per thread, made with
:meth:`CompiledModel.copy`) and separate processes are independent and safe. ctypes releases
the GIL during the C call, so separate instances do run in parallel, and ``threads=k`` splits
one large ``step_batch`` over ``k`` threads.
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from brachium.errors import ParameterError, check_int, check_positive
from brachium.models.input_checks import BOUND_TOLERANCE, fill, input_flag, refuse
from brachium.models.integrators import rk4_step
from brachium.models.kernels import (
    Kernel,
    SimdKernel,
    c_name,
    compile_simd,
    kernels,
    mapped,
    resolve_backend,
)
from brachium.models.model import FUNCTION_OPTIONS, Model
from brachium.models.simd import supported as simd_supported
from brachium.models.stepping import check_substeps, safe_rk4_substeps

__all__ = ["BOUND_TOLERANCE", "MIN_ROWS_PER_THREAD", "CompiledModel", "compile_model"]


def _symbols(model: Model) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Fresh SX symbols ``(x, u, p)`` of the model's state, controls and parameters."""
    return (ca.SX.sym("x", model.nx), ca.SX.sym("u", model.nu),
            ca.SX.sym("p", model.n_params))


#: Rows per thread below which :meth:`CompiledModel.step_batch` does not split a batch.
MIN_ROWS_PER_THREAD = 32


class CompiledModel:
    """Numeric dynamics, RK4 stepper and outputs of a model; see :func:`compile_model`.

    All methods return fresh arrays (copies of the internal buffers), safe to keep.

    Attributes:
        model: the symbolic model.
        backend: ``"c"`` (compiled library called through ctypes) or ``"casadi"``.
        library_path: the cached shared library (None for the CasADi backend).
        dt: step size of :meth:`step` [s].
        n_substeps: RK4 steps per :meth:`step`, each of ``dt / n_substeps`` [s].
        output_names: the outputs returned by :meth:`outputs` and, if ``outputs`` was given
            to :func:`compile_model`, by :meth:`step_outputs` and :meth:`step_batch_outputs`.
        batch: the number of instances of :meth:`step_batch` fixed at compile time, or None
            (any N).
        checked: whether every call refuses non-finite inputs and controls outside their
            bounds (:class:`ParameterError`).
        simd: whether :meth:`step_batch` uses the SIMD kernel (False where it is unavailable:
            CasADi backend, no x86-64 glibc, or it failed to compile).
        threads: the number of threads :meth:`step_batch` splits a large batch over.
    """

    def __init__(self, model: Model, *, dt: float, n_substeps: int,
                 outputs: Sequence[str] | None, batch: int | None, backend: str,
                 checked: bool = True, simd: bool = True, threads: int = 1) -> None:
        dt, n_substeps = check_positive("dt", dt, "s"), check_substeps(n_substeps)
        if batch is not None:
            batch = check_int("batch", batch, low=1)
        self.threads = check_int("threads", threads, low=1)
        self._compiler = resolve_backend(backend)
        self._requested_backend = backend
        self.model = model
        self.dt = dt
        self.n_substeps = n_substeps
        self.batch = batch
        self.checked = bool(checked)
        self._step_outputs = outputs is not None
        if outputs is None:
            self.output_names: tuple[str, ...] = model.outputs
        else:
            if isinstance(outputs, str):
                outputs = [outputs]
            self.output_names = tuple(outputs)
        idx = [model.output_index(n) for n in self.output_names]  # UnknownOptionError

        self._prefix = prefix = f"brachium_{c_name(model.name)}"
        self._output_index = idx
        x, u, p = _symbols(model)
        flag = input_flag(model, x, u, p)
        y_all = model.output_function(x, u, p)
        y = ca.densify(y_all[idx]) if idx else ca.SX(0, 1)
        self._dyn_fn = ca.Function(f"{prefix}_dynamics", [x, u, p],
                                   [ca.densify(model.dynamics(x, u, p)), flag],
                                   ["x", "u", "p"], ["xdot", "bad"], FUNCTION_OPTIONS)
        self._out_fn = ca.Function(f"{prefix}_outputs", [x, u, p], [y, flag],
                                   ["x", "u", "p"], ["y", "bad"], FUNCTION_OPTIONS)
        self._step_fn = self._step_function(rolled=True)
        functions = [self._dyn_fn, self._out_fn, self._step_fn]
        self.simd = bool(simd) and self._compiler is not None and simd_supported()
        if batch is not None and not self.simd:
            functions.append(mapped(self._step_fn, batch))
        built, self.library_path, self.backend = kernels(functions, self._compiler, backend)
        self._dyn, self._out, self._step = built[:3]
        self._batch_kernels: dict[int, Kernel] = {}
        if batch is not None and not self.simd:
            self._batch_kernels[batch] = built[3]
        self._simd: SimdKernel | None = None
        self.simd = self.simd and self.backend == "c"
        if self.simd and batch is not None:
            self._simd_batch()
        self._pool: Any = None
        self._lock = threading.Lock()
        self._p = np.asarray(model.p_default, dtype=float).copy()

    # ----------------------------------------------------------------- helpers

    def __repr__(self) -> str:
        return (f"CompiledModel({self.model.name!r}, backend={self.backend!r}, dt={self.dt}, "
                f"n_substeps={self.n_substeps}, outputs={len(self.output_names)}, "
                f"batch={self.batch}, checked={self.checked}, simd={self.simd}, "
                f"threads={self.threads})")

    def copy(self) -> CompiledModel:
        """A new instance with its own buffers (e.g. one per thread); reuses the cache."""
        return CompiledModel(
            self.model, dt=self.dt, n_substeps=self.n_substeps,
            outputs=self.output_names if self._step_outputs else None, batch=self.batch,
            backend=self.backend, checked=self.checked, simd=self.simd, threads=self.threads,
        )

    @property
    def simd_width(self) -> int:
        """Rows per vector of the SIMD kernel on this CPU (2 SSE2, 4 AVX2, 8 AVX-512), 0 if
        :meth:`step_batch` runs without it. Compiles the kernel if not done yet."""
        kernel = self._simd_batch()
        return kernel.width if kernel is not None else 0

    def _step_function(self, rolled: bool) -> ca.Function:
        """``(x, u, p) -> (x_next[, y_next], bad)``: :attr:`n_substeps` RK4 substeps, the
        outputs at the new state (if asked for) and the count of bad inputs.

        ``rolled``: the substeps looped in C (:func:`~brachium.models.integrators.rk4_step`
        with ``rolled=True``, an MX function); else one SX expression with the substeps
        unrolled, which the SIMD translator of :mod:`brachium.models.simd` needs. The same
        numbers either way.
        """
        model, idx = self.model, self._output_index
        rolled = rolled and self.n_substeps > 1
        sym = ca.MX.sym if rolled else ca.SX.sym
        xs, us, ps = sym("x", model.nx), sym("u", model.nu), sym("p", model.n_params)
        x_next = rk4_step(model, self.dt, self.n_substeps, rolled=rolled)(xs, us, ps)
        x, u, p = _symbols(model)
        x_end = ca.SX.sym("x_end", model.nx)
        tail = [ca.densify(model.output_function(x_end, u, p)[idx])] if self._step_outputs \
            else []
        tail_fn = ca.Function(f"{self._prefix}_step_tail", [x, u, p, x_end],
                              [*tail, input_flag(model, x, u, p)], FUNCTION_OPTIONS)
        names = (["x_next", "y_next"] if self._step_outputs else ["x_next"]) + ["bad"]
        return ca.Function(f"{self._prefix}_step", [xs, us, ps],
                           [x_next, *tail_fn.call([xs, us, ps, x_next])], ["x", "u", "p"],
                           names)

    def _simd_batch(self) -> SimdKernel | None:
        """The SIMD kernel, compiled (or loaded from the cache) on first use; if it cannot be
        built, ``simd`` turns False and ``step_batch`` uses CasADi's serial map. Its step has
        the substeps unrolled (the translator reads straight-line scalar code)."""
        if self._simd is None and self.simd:
            step = self._step_fn if self._step_fn.is_a("SXFunction") \
                else self._step_function(rolled=False)
            self._simd = compile_simd(step, f"{self._prefix}_simd", self._compiler,
                                      what="SIMD batch kernel",
                                      fallback="step_batch uses CasADi's serial map")
            if self._simd is None:
                self.simd = False
                if self.batch is not None:
                    self._batch_kernel(self.batch)
        return self._simd

    def _call1(self, kernel: Kernel, x: Any, u: Any, p: Any) -> None:
        if not self._lock.acquire(blocking=False):
            raise RuntimeError("CompiledModel called from two threads at once; use one "
                               "instance per thread (CompiledModel.copy())")
        try:
            m = self.model
            xb, ub, pb = kernel.inputs
            fill(xb, x, "x", m)
            fill(ub, u, "u", m)
            if p is None:
                if not kernel.p_default:
                    pb[:] = self._p
                    kernel.p_default = True
            else:
                kernel.p_default = False
                fill(pb, p, "p", m)
            kernel()
            if self.checked and kernel.outputs[-1][0]:
                refuse(m, [("x", xb), ("u", ub), ("p", pb)])
        finally:
            self._lock.release()

    def _batch_kernel(self, n: int) -> Kernel:
        kernel = self._batch_kernels.get(n)
        if kernel is None:
            compiler = self._compiler if self.backend == "c" else None
            (kernel,), _, _ = kernels([mapped(self._step_fn, n)], compiler,
                                      self._requested_backend)
            self._batch_kernels[n] = kernel
        return kernel

    def _batch_args(self, X: Any, U: Any, P: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        m = self.model
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != m.nx:
            raise ParameterError(
                f"X of model {m.name!r} must have shape (N, {m.nx}), got {X.shape}")
        n = X.shape[0]
        if self.batch is not None and n != self.batch:
            raise ParameterError(
                f"this CompiledModel was compiled with batch={self.batch}: X must have "
                f"{self.batch} rows, got {n}"
            )
        U = np.asarray(U, dtype=float)
        if U.shape != (n, m.nu):
            raise ParameterError(
                f"U of model {m.name!r} must have shape ({n}, {m.nu}), got {U.shape}")
        if P is None:
            P = self._p
        P = np.asarray(P, dtype=float)
        if P.shape not in ((m.n_params,), (n, m.n_params)):
            raise ParameterError(f"P of model {m.name!r} must have shape ({m.n_params},) or "
                                 f"({n}, {m.n_params}), got {P.shape}")
        return X, U, P

    def _call_batch(self, X: Any, U: Any, P: Any, width: int = 0) -> list[np.ndarray]:
        """The step outputs ``[X_next, (Y_next,) bad]`` of N rows, fresh (N, ·) arrays."""
        X, U, P = self._batch_args(X, U, P)
        n, m = X.shape[0], self.model
        kernel = self._simd_batch()
        if not self._lock.acquire(blocking=False):
            raise RuntimeError("CompiledModel called from two threads at once; use one "
                               "instance per thread (CompiledModel.copy())")
        try:
            if kernel is not None:
                bufs = kernel.buffers(n, shared=(2,) if P.ndim == 1 else ())
                for buf, value in zip(bufs.inputs, (X, U, P), strict=True):
                    buf[:] = value
                self._run_split(kernel, bufs.args, n, width)
                outs = [o.copy() for o in bufs.outputs]
            else:
                mapped = self._batch_kernel(n)
                xb, ub, pb = mapped.inputs
                # C-order (N, nx) rows are the columns of CasADi's column-major (nx, N) matrix
                xb.reshape(n, m.nx)[:] = X
                ub.reshape(n, m.nu)[:] = U
                pb.reshape(n, m.n_params)[:] = P
                mapped.p_default = False
                mapped()
                outs = [o.reshape(n, -1).copy() for o in mapped.outputs]
        finally:
            self._lock.release()
        if self.checked and outs[-1].any():
            refuse(m, [("X", X), ("U", U), ("P", P)])
        return outs

    def _run_split(self, kernel: SimdKernel, args: tuple, n: int, width: int) -> None:
        """Run ``kernel`` on rows ``[0, n)``, split over ``threads`` threads if large."""
        parts = min(self.threads, max(1, n // MIN_ROWS_PER_THREAD))
        if parts == 1:
            kernel(args, 0, n, width)
            return
        if self._pool is None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(self.threads - 1,
                                            thread_name_prefix="brachium-batch")
            weakref.finalize(self, self._pool.shutdown, wait=False)
        chunk = -(-n // parts // 8) * 8  # a multiple of the widest vector
        bounds = [(k, min(k + chunk, n)) for k in range(0, n, chunk)]
        futures = [self._pool.submit(kernel, args, b, e, width) for b, e in bounds[1:]]
        kernel(args, *bounds[0], width)
        for f in futures:
            f.result()

    # ----------------------------------------------------------------- public calls

    def dynamics(self, x: Any, u: Any, p: Any = None) -> np.ndarray:
        """dx/dt at (x, u, p), shape (nx,) [state units / s]. ``p=None``: the defaults."""
        self._call1(self._dyn, x, u, p)
        return self._dyn.outputs[0].copy()

    def outputs(self, x: Any, u: Any, p: Any = None) -> np.ndarray:
        """The outputs ``output_names`` at (x, u, p), shape (len(output_names),)."""
        self._call1(self._out, x, u, p)
        return self._out.outputs[0].copy()

    def step(self, x: Any, u: Any, p: Any = None) -> np.ndarray:
        """The state ``dt`` [s] later (RK4, ``u`` and ``p`` constant), shape (nx,), a copy.

        Args:
            x: state, nx entries.
            u: controls, nu entries, held constant over the step.
            p: parameters, np entries; None uses ``model.p_default``.

        Raises:
            ParameterError: a size is wrong; with ``checked`` (the default) also a NaN or
                infinite entry, or a control outside ``[u_lb, u_ub]`` (by more than
                :data:`BOUND_TOLERANCE`); the message names the entry and its value.
        """
        self._call1(self._step, x, u, p)
        return self._step.outputs[0].copy()

    def step_outputs(self, x: Any, u: Any, p: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """Like :meth:`step`, also returning the outputs ``output_names`` at the new state.

        Only available when ``outputs`` was given to :func:`compile_model`.
        """
        self._require_step_outputs()
        self._call1(self._step, x, u, p)
        return self._step.outputs[0].copy(), self._step.outputs[1].copy()

    def step_batch(self, X: Any, U: Any, P: Any = None) -> np.ndarray:
        """:meth:`step` of N independent instances in one call.

        With ``simd`` (the default where available) the rows are evaluated 2, 4 or 8 at a time
        by vector instructions (:mod:`brachium.models.simd`; equal to :meth:`step` to ~1e-14
        relative), and split over ``threads`` threads when N is large; otherwise by one call
        of CasADi's serial ``Function.map(N)``.

        Args:
            X: states, shape (N, nx), one row per instance.
            U: controls, shape (N, nu).
            P: parameters, shape (N, np), or (np,) shared by all, or None for the defaults.

        Returns:
            The new states, shape (N, nx) (a fresh array).

        Raises:
            ParameterError: a shape is wrong, or N differs from the compile-time ``batch``;
                with ``checked``, a bad value as for :meth:`step` (naming the row).
        """
        return self._call_batch(X, U, P)[0]

    def step_batch_outputs(self, X: Any, U: Any, P: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`step_batch` also returning the outputs at the new states, shape (N, ny)."""
        self._require_step_outputs()
        outs = self._call_batch(X, U, P)
        return outs[0], outs[1]

    def _require_step_outputs(self) -> None:
        if not self._step_outputs:
            raise ParameterError(
                "the stepper was compiled without outputs; pass outputs=[...] to compile_model"
            )


def compile_model(
    model: Model,
    *,
    dt: float,
    n_substeps: int | None = None,
    outputs: Sequence[str] | None = None,
    batch: int | None = None,
    backend: str = "auto",
    checked: bool = True,
    simd: bool = True,
    threads: int = 1,
) -> CompiledModel:
    """Compile a model's dynamics, RK4 stepper and outputs to fast numeric functions.

    Args:
        model: the symbolic model.
        dt: time advanced by one :meth:`CompiledModel.step` [s].
        n_substeps: fixed RK4 steps of ``dt / n_substeps`` [s] per call; None (default):
            :func:`brachium.models.stepping.safe_rk4_substeps`, the fewest within the model's
            measured safe step (1 for rigid tendons).
        outputs: names of outputs for :meth:`CompiledModel.outputs`, also returned at the new
            state by :meth:`CompiledModel.step_outputs`; None: all outputs for ``outputs()``
            and a stepper without outputs.
        batch: :meth:`CompiledModel.step_batch` takes exactly this many instances, its kernel
            compiled now; None: any N (the SIMD kernel serves every N; without SIMD a mapped
            stepper is compiled, or loaded from the cache, for each new N on first use).
        backend: ``"c"`` (generated C, needs a compiler), ``"casadi"`` (CasADi's virtual
            machine) or ``"auto"`` (C if a compiler is found, else CasADi with a warning).
        checked: refuse NaN/inf inputs and controls outside their bounds with a
            :class:`ParameterError` naming the entry (the test is computed inside the
            compiled function: about 0.1 µs per call). ``checked=False`` is the unchecked fast
            path: bad inputs then propagate as NaN or as extrapolated dynamics.
        simd: evaluate :meth:`CompiledModel.step_batch` with the SIMD kernel of
            :mod:`brachium.models.simd` (x86-64 glibc, C backend), else CasADi's serial map.
        threads: split a :meth:`CompiledModel.step_batch` of at least
            ``threads * MIN_ROWS_PER_THREAD`` rows over this many threads (SIMD kernel only;
            the C call releases the GIL).

    Returns:
        The :class:`CompiledModel`.

    Raises:
        UnknownOptionError: unknown backend or output name.
        ParameterError: bad ``dt``, ``n_substeps``, ``batch`` or ``threads``.
        MissingExtraError: ``backend="c"`` without a C compiler.
        CompilationError: ``backend="c"`` and the compiler failed.
        CacheUnavailableError: ``backend="c"`` and no writable cache directory.
    """
    if n_substeps is None:
        n_substeps = safe_rk4_substeps(model, check_positive("dt", dt, "s"))
    return CompiledModel(model, dt=dt, n_substeps=n_substeps, outputs=outputs, batch=batch,
                         backend=backend, checked=checked, simd=simd, threads=threads)
