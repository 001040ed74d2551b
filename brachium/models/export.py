"""Fast numeric export of the symbolic models: CasADi code generation, a C compiler, ctypes.

:func:`compile_model` turns a :class:`~brachium.models.model.Model` into a
:class:`CompiledModel` with

- ``dynamics(x, u, p) -> dx/dt``;
- ``step(x, u, p) -> x(t + dt)``: ``n_substeps`` fixed RK4 steps of size ``dt / n_substeps``
  with ``u`` and ``p`` held constant over the call;
- ``step_batch(X, U, P)``: the same step for ``N`` independent instances (rows): the SIMD
  kernel of :mod:`brachium.models.simd` (2, 4 or 8 rows per vector instruction, optionally
  split over threads), or one C call of a serial CasADi ``Function.map(N)``;
- ``outputs(x, u, p)``: the named outputs.

:func:`compile_rollout` compiles ``n_steps`` steps into one C call;
:func:`brachium.models.schedule_rollout.compile_schedule_rollout` one RK4 integration with
time-varying controls and parameters, any number of steps and any step size (the OCP's
dynamic-consistency check).

How it works:

1. The functions are built from the model's SX expressions and written into one C file by
   :class:`casadi.CodeGenerator`.
2. The file is compiled with the system C compiler (``$CC``, ``cc``, ``gcc`` or ``clang``) with
   :data:`CFLAGS` and cached on disk by :mod:`brachium.models.compile_cache`: content-addressed
   (source, flags, compiler, CasADi version), written atomically, verified by a checksum before
   every ``dlopen``, rebuilt when damaged, with a per-user fallback directory when the cache
   directory is not writable.
3. The library is loaded with :mod:`ctypes` and the generated functions, with the CasADi C API
   signature ``int f(const casadi_real** arg, casadi_real** res, casadi_int* iw,
   casadi_real* w, int mem)``, are called directly on preallocated numpy buffers whose
   addresses sit in pointer arrays built once. The call overhead is ~1.5 µs (plus the
   computation) instead of the ~25-50 µs of :meth:`casadi.Function.__call__`.
4. Without a C compiler (or without a writable cache), ``backend="auto"`` warns and falls back
   to CasADi's virtual machine (the :class:`casadi.Function` objects themselves): same
   numbers, slower calls.

Checked mode (``checked=True``, the default): every call refuses a NaN or infinite entry of
``x``, ``u``, ``p`` and a control outside ``[u_lb, u_ub]`` (beyond :data:`BOUND_TOLERANCE`)
with a :class:`ParameterError` naming the entry and its value. The test is computed inside the
compiled function (an extra output counting bad inputs), so it costs one Python comparison per
call; ``checked=False`` is the unchecked fast path that lets NaN propagate.

Thread safety: a :class:`CompiledModel` owns its input, output and work buffers, so one
instance must not be called from two threads at once; doing so raises :class:`RuntimeError`
(a non-blocking lock guards every call). Separate instances (e.g. one per thread, made with
:meth:`CompiledModel.copy`) and separate processes are independent and safe. ctypes releases
the GIL during the C call, so separate instances do run in parallel, and ``threads=k`` splits
one large ``step_batch`` over ``k`` threads.
"""

from __future__ import annotations

import ctypes
import re
import threading
import warnings
import weakref
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from brachium.errors import (
    BrachiumError,
    MissingExtraError,
    ParameterError,
    SolverError,
    check_choice,
    check_positive,
)
from brachium.models import compile_cache
from brachium.models import simd as simd_kernel
from brachium.models.compile_cache import CacheUnavailableError, CompilationError, cache_dir
from brachium.models.input_checks import BOUND_TOLERANCE, input_flag, refuse
from brachium.models.integrators import rk4_step as rk4_function
from brachium.models.model import Model
from brachium.models.stepping import safe_rk4_substeps

__all__ = [
    "BACKENDS",
    "BOUND_TOLERANCE",
    "CFLAGS",
    "CompilationError",
    "CompiledFunction",
    "CompiledModel",
    "CompiledRollout",
    "CompiledRows",
    "cache_dir",
    "compile_model",
    "compile_rollout",
]

#: Accepted values of the ``backend`` argument.
BACKENDS = ("auto", "c", "casadi")
#: Compiler flags. ``-march=native`` is deliberately absent: the cache may live on a home
#: directory shared by machines with different CPUs, and a library built for one would crash
#: with SIGILL on another. The flags are part of the cache key.
CFLAGS = ("-O2", "-shared", "-fPIC")
#: Name of the generated C file; it prefixes the library's helper symbols.
_CG_NAME = "brachium_gen"
_CASADI_INT = ctypes.c_longlong


# --------------------------------------------------------------------------- the disk cache


def _load_check(names: Sequence[str]):
    """The check of a loaded library: every function, its ``_work`` and the int size."""

    def check(lib: ctypes.CDLL) -> None:
        for name in names:  # AttributeError if missing
            getattr(lib, name)
            getattr(lib, f"{name}_work")
        int_size = getattr(lib, f"{_CG_NAME}_casadi_int_size")
        int_size.restype = ctypes.c_int
        if int_size() != ctypes.sizeof(_CASADI_INT):
            raise OSError(f"casadi_int is not {ctypes.sizeof(_CASADI_INT)} bytes")

    return check


def _generate(functions: Sequence[ca.Function]) -> str:
    """The C source defining ``functions`` (deterministic for identical functions)."""
    cg = ca.CodeGenerator(_CG_NAME, {"with_header": False})
    for f in functions:
        cg.add(f)
    return cg.dump()


def _build_library(functions: Sequence[ca.Function], compiler: str) -> tuple[ctypes.CDLL, Path]:
    """Generate, compile (or reuse from the cache) and load a library of ``functions``."""
    return compile_cache.build(_generate(functions), CFLAGS, compiler,
                               _load_check([f.name() for f in functions]))


# --------------------------------------------------------------------------- call kernels


class _CKernel:
    """One generated function, called through ctypes on preallocated numpy buffers."""

    def __init__(self, lib: ctypes.CDLL, fn: ca.Function) -> None:
        name = fn.name()
        self._lib = lib  # keep the library alive
        sz = [_CASADI_INT() for _ in range(4)]
        work = getattr(lib, f"{name}_work")
        work.restype = ctypes.c_int
        if work(*[ctypes.byref(s) for s in sz]) != 0:
            raise SolverError(f"{name}_work failed")
        sz_arg, sz_res, sz_iw, sz_w = (max(int(s.value), 1) for s in sz)
        self.inputs = [np.zeros(fn.numel_in(i)) for i in range(fn.n_in())]
        self.outputs = [np.zeros(fn.numel_out(i)) for i in range(fn.n_out())]
        self._iw = np.zeros(sz_iw, dtype=np.int64)
        self._w = np.zeros(sz_w)
        self._arg = (ctypes.c_void_p * max(sz_arg, fn.n_in()))()
        self._res = (ctypes.c_void_p * max(sz_res, fn.n_out()))()
        for i, buf in enumerate(self.inputs):
            self._arg[i] = buf.ctypes.data
        for i, buf in enumerate(self.outputs):
            self._res[i] = buf.ctypes.data
        f = getattr(lib, name)
        f.restype = ctypes.c_int
        self._f = f
        self._name = name
        mem = 0
        checkout = getattr(lib, f"{name}_checkout", None)
        if checkout is not None:
            checkout.restype = ctypes.c_int
            mem = int(checkout())
            release = getattr(lib, f"{name}_release", None)
            if release is not None:
                release.argtypes = [ctypes.c_int]
                weakref.finalize(self, release, mem)
        # prebuilt ctypes objects without argtypes: the cheapest ctypes call (~0.5 µs)
        self._a = ctypes.c_void_p(ctypes.addressof(self._arg))
        self._r = ctypes.c_void_p(ctypes.addressof(self._res))
        self._iwp = ctypes.c_void_p(self._iw.ctypes.data)
        self._wp = ctypes.c_void_p(self._w.ctypes.data)
        self._mem = ctypes.c_int(mem)
        self.p_default = False  # whether inputs[2] holds the model's default parameters

    def __call__(self) -> None:
        if self._f(self._a, self._r, self._iwp, self._wp, self._mem):
            raise SolverError(f"compiled function {self._name} returned an error")


class _CasadiKernel:
    """The same buffer interface, evaluated by CasADi's virtual machine."""

    def __init__(self, fn: ca.Function) -> None:
        self._fn = fn
        self._shape_in = [fn.size_in(i) for i in range(fn.n_in())]
        self.inputs = [np.zeros(fn.numel_in(i)) for i in range(fn.n_in())]
        self.outputs = [np.zeros(fn.numel_out(i)) for i in range(fn.n_out())]
        self.p_default = False

    def __call__(self) -> None:
        args = [ca.DM(b.reshape(s, order="F"))
                for b, s in zip(self.inputs, self._shape_in, strict=True)]
        for buf, res in zip(self.outputs, self._fn.call(args), strict=True):
            buf[:] = np.asarray(ca.densify(res)).reshape(-1, order="F")


_Kernel = _CKernel | _CasadiKernel


def _resolve_backend(backend: str) -> str | None:
    """The compiler path for the C backend, or None for the CasADi backend."""
    check_choice("compile backend", backend, BACKENDS)
    if backend == "casadi":
        return None
    compiler = compile_cache.find_compiler()
    if compiler is None:
        if backend == "c":
            raise MissingExtraError(
                "backend='c' needs a C compiler (set $CC or install cc/gcc/clang); "
                "use backend='casadi' to run on CasADi's virtual machine"
            )
        warnings.warn(
            "brachium.compile: no C compiler found ($CC, cc, gcc, clang); falling back to "
            "CasADi's virtual machine (backend='casadi'): same results, ~25 µs per call",
            RuntimeWarning, stacklevel=3,
        )
    return compiler


def _kernels(functions: Sequence[ca.Function], compiler: str | None,
             backend: str) -> tuple[list[_Kernel], Path | None, str]:
    """Kernels for ``functions``: compiled if possible, else on CasADi's virtual machine."""
    for f in functions:
        sparse = [i for i in range(f.n_in()) if not f.sparsity_in(i).is_dense()]
        sparse += [i for i in range(f.n_out()) if not f.sparsity_out(i).is_dense()]
        if sparse:
            raise BrachiumError(f"internal: {f.name()} has sparse inputs/outputs")
    if compiler is not None:
        try:
            lib, path = _build_library(functions, compiler)
        except (CompilationError, CacheUnavailableError) as err:
            if backend == "c":
                raise
            warnings.warn(f"brachium.compile: {err}; falling back to CasADi's virtual machine "
                          "(backend='casadi')", RuntimeWarning, stacklevel=3)
        else:
            return [_CKernel(lib, f) for f in functions], path, "c"
    return [_CasadiKernel(f) for f in functions], None, "casadi"


# --------------------------------------------------------------------------- symbolic builders


def _c_name(name: str) -> str:
    return re.sub(r"\W", "_", name)


def _rk4_symbols(model: Model, dt: float, n_substeps: int
                 ) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
    """``(x, u, p, x_next)`` SX of :func:`brachium.models.integrators.rk4_step`."""
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    p = ca.SX.sym("p", model.n_params)
    return x, u, p, rk4_function(model, dt, n_substeps)(x, u, p)


def _mapped(fn: ca.Function, n: int) -> ca.Function:
    """Serial ``fn.map(n)`` with its own name (``fn.map(1)`` would be ``fn`` itself)."""
    return fn.map(f"{fn.name()}_map{n}", "serial", n, [], [])


def _check_step_args(dt: float, n_substeps: int) -> tuple[float, int]:
    dt = check_positive("dt", dt, "s")
    if isinstance(n_substeps, bool) or int(n_substeps) != n_substeps or n_substeps < 1:
        raise ParameterError(f"n_substeps must be an integer >= 1, got {n_substeps!r}")
    return dt, int(n_substeps)


def _check_count(name: str, value: int) -> int:
    if isinstance(value, bool) or int(value) != value or value < 1:
        raise ParameterError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


# --------------------------------------------------------------------------- the compiled model


def _fill(buf: np.ndarray, value: Any, what: str, model: Model) -> None:
    """Copy ``value`` into ``buf`` or raise ParameterError naming the expected size.

    ``what`` is ``"x"``, ``"u"`` or ``"p"`` (``x0`` for rollouts).
    """
    if type(value) is np.ndarray and value.shape == buf.shape:  # fast path
        buf[:] = value
        return
    a = np.asarray(value, dtype=float)
    if a.size != buf.size:
        names = {"x": model.states, "x0": model.states, "u": model.controls,
                 "p": model.parameters}[what]
        raise ParameterError(
            f"{what} of model {model.name!r} must have {buf.size} entries "
            f"({', '.join(names)}), got {a.size} (shape {a.shape})"
        )
    buf[:] = a.reshape(-1)


class _SimdBatch:
    """The SIMD batched stepper of :mod:`brachium.models.simd`, on buffers preallocated per N
    (C-order rows) with their pointer arrays built once; rows ``[begin, end)`` per C call, so
    that threads can share one call's buffers."""

    def __init__(self, lib: ctypes.CDLL, name: str, in_sizes: Sequence[int],
                 out_sizes: Sequence[int]) -> None:
        self._lib = lib
        self._f = getattr(lib, name)
        self._f.restype = ctypes.c_int
        width = getattr(lib, f"{name}_width")
        width.restype = ctypes.c_int
        self.width = int(width())
        self.in_sizes, self.out_sizes = tuple(in_sizes), tuple(out_sizes)
        self._sets: dict[tuple[int, bool], tuple] = {}

    def buffers(self, n: int, shared_p: bool) -> tuple:
        """``(inputs, outputs, args)`` for N rows; ``args`` are the first four C arguments."""
        key = (n, shared_p)
        found = self._sets.get(key)
        if found is None:
            nx, nu, np_ = self.in_sizes
            inputs = [np.zeros((n, nx)), np.zeros((n, nu)),
                      np.zeros(np_) if shared_p else np.zeros((n, np_))]
            outputs = [np.zeros((n, k)) for k in self.out_sizes]
            ins = (ctypes.c_void_p * 3)(*[a.ctypes.data for a in inputs])
            s = (ctypes.c_longlong * 3)(nx, nu, 0 if shared_p else np_)
            outs = (ctypes.c_void_p * len(outputs))(*[a.ctypes.data for a in outputs])
            t = (ctypes.c_longlong * len(outputs))(*self.out_sizes)
            args = tuple(ctypes.c_void_p(ctypes.addressof(v)) for v in (ins, s, outs, t))
            found = (inputs, outputs, args, (ins, s, outs, t))  # keep the arrays alive
            self._sets[key] = found
        return found

    def __call__(self, args: tuple, begin: int, end: int, width: int = 0) -> int:
        return int(self._f(*args, ctypes.c_longlong(begin), ctypes.c_longlong(end),
                           ctypes.c_int(width)))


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
        dt, n_substeps = _check_step_args(dt, n_substeps)
        if batch is not None:
            batch = _check_count("batch", batch)
        self.threads = _check_count("threads", threads)
        self._compiler = _resolve_backend(backend)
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

        self._prefix = prefix = f"brachium_{_c_name(model.name)}"
        x, u, p, x_next = _rk4_symbols(model, dt, n_substeps)
        flag = input_flag(model, x, u, p)
        y_all = model.output_function(x, u, p)
        y = ca.densify(y_all[idx]) if idx else ca.SX(0, 1)
        self._dyn_fn = ca.Function(f"{prefix}_dynamics", [x, u, p],
                                   [ca.densify(model.dynamics(x, u, p)), flag],
                                   ["x", "u", "p"], ["xdot", "bad"])
        self._out_fn = ca.Function(f"{prefix}_outputs", [x, u, p], [y, flag],
                                   ["x", "u", "p"], ["y", "bad"])
        step_out = [x_next]
        if self._step_outputs:
            step_out.append(ca.densify(model.output_function(x_next, u, p)[idx]))
        step_out.append(flag)
        self._step_fn = ca.Function(f"{prefix}_step", [x, u, p], step_out, ["x", "u", "p"],
                                    [*["x_next", "y_next"][: len(step_out) - 1], "bad"])
        functions = [self._dyn_fn, self._out_fn, self._step_fn]
        self.simd = bool(simd) and self._compiler is not None and simd_kernel.supported()
        if batch is not None and not self.simd:
            functions.append(_mapped(self._step_fn, batch))
        kernels, self.library_path, self.backend = _kernels(functions, self._compiler, backend)
        self._dyn, self._out, self._step = kernels[:3]
        self._batch_kernels: dict[int, _Kernel] = {}
        if batch is not None and not self.simd:
            self._batch_kernels[batch] = kernels[3]
        self._simd: _SimdBatch | None = None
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

    def _simd_batch(self) -> _SimdBatch | None:
        """The SIMD kernel, compiled (or loaded from the cache) on first use."""
        if self._simd is None and self.simd:
            name = f"{self._prefix}_simd"
            source = simd_kernel.batch_source(self._step_fn, name)
            try:
                if source is None:
                    raise CompilationError("the generated code has constructs the SIMD "
                                           "translator does not know")

                def check(lib: ctypes.CDLL) -> None:
                    getattr(lib, name)
                    getattr(lib, f"{name}_width")

                lib, _ = compile_cache.build(source, (*CFLAGS, *simd_kernel.SIMD_FLAGS),
                                             self._compiler, check)
            except (CompilationError, CacheUnavailableError, OSError, AttributeError) as err:
                warnings.warn(f"brachium.compile: no SIMD batch kernel ({err}); step_batch "
                              "uses CasADi's serial map", RuntimeWarning, stacklevel=3)
                self.simd = False
                if self.batch is not None:
                    (kernel,), _, _ = _kernels([_mapped(self._step_fn, self.batch)],
                                               self._compiler, self._requested_backend)
                    self._batch_kernels[self.batch] = kernel
                return None
            sizes = [self._step_fn.numel_out(i) for i in range(self._step_fn.n_out())]
            self._simd = _SimdBatch(lib, name, (self.model.nx, self.model.nu, self.model.n_params),
                                    sizes)
        return self._simd

    def _call1(self, kernel: _Kernel, x: Any, u: Any, p: Any) -> None:
        if not self._lock.acquire(blocking=False):
            raise RuntimeError("CompiledModel called from two threads at once; use one "
                               "instance per thread (CompiledModel.copy())")
        try:
            m = self.model
            xb, ub, pb = kernel.inputs
            _fill(xb, x, "x", m)
            _fill(ub, u, "u", m)
            if p is None:
                if not kernel.p_default:
                    pb[:] = self._p
                    kernel.p_default = True
            else:
                kernel.p_default = False
                _fill(pb, p, "p", m)
            kernel()
            if self.checked and kernel.outputs[-1][0]:
                refuse(m, [("x", xb), ("u", ub), ("p", pb)])
        finally:
            self._lock.release()

    def _batch_kernel(self, n: int) -> _Kernel:
        kernel = self._batch_kernels.get(n)
        if kernel is None:
            compiler = self._compiler if self.backend == "c" else None
            (kernel,), _, _ = _kernels([_mapped(self._step_fn, n)], compiler,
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
                inputs, outputs, args, _ = kernel.buffers(n, P.ndim == 1)
                for buf, value in zip(inputs, (X, U, P), strict=True):
                    buf[:] = value
                self._run_split(kernel, args, n, width)
                outs = [o.copy() for o in outputs]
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

    def _run_split(self, kernel: _SimdBatch, args: tuple, n: int, width: int) -> None:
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


# --------------------------------------------------------------------------- rollouts


class CompiledRollout:
    """``n_steps`` RK4 steps in one C call (a CasADi ``mapaccum``); see :func:`compile_rollout`.

    Calling it: ``rollout(x0, U, p=None) -> X`` with ``x0`` (nx,), ``U`` (n_steps, nu) the
    controls held over each step, ``p`` (np,) constant; ``X`` (n_steps + 1, nx) the states at
    ``0, dt, ..., n_steps dt`` (a copy). The same thread-safety rule as :class:`CompiledModel`.
    """

    def __init__(self, model: Model, *, dt: float, n_steps: int, n_substeps: int,
                 backend: str, checked: bool = True) -> None:
        dt, n_substeps = _check_step_args(dt, n_substeps)
        n_steps = _check_count("n_steps", n_steps)
        self.checked = bool(checked)
        compiler = _resolve_backend(backend)
        self.model, self.dt, self.n_steps, self.n_substeps = model, dt, n_steps, n_substeps
        prefix = f"brachium_{_c_name(model.name)}"
        x, u, p, x_next = _rk4_symbols(model, dt, n_substeps)
        step = ca.Function(f"{prefix}_rstep", [x, u, p], [x_next])
        acc = step.mapaccum(f"{prefix}_acc", n_steps)
        x0 = ca.MX.sym("x0", model.nx)
        U = ca.MX.sym("U", model.nu, n_steps)
        pm = ca.MX.sym("p", model.n_params)
        X = ca.horzcat(x0, acc(x0, U, ca.repmat(pm, 1, n_steps)))
        fn = ca.Function(f"{prefix}_rollout{n_steps}", [x0, U, pm], [X], ["x0", "U", "p"], ["X"])
        (self._kernel,), self.library_path, self.backend = _kernels([fn], compiler, backend)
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
            _fill(xb, x0, "x0", m)
            ub.reshape(self.n_steps, m.nu)[:] = U  # C-order rows = CasADi columns
            _fill(pb, m.p_default if p is None else p, "p", m)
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
        n_substeps: RK4 substeps per step; None (default): as for :func:`compile_model`.
        backend: as for :func:`compile_model`.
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


# --------------------------------------------------------------------------- any function


class CompiledFunction:
    """Any dense CasADi Function compiled to C (same cache and fallback as
    :func:`compile_model`), called on rows of numpy arrays.

    For a function mapped over N columns (``fn.map(N)``), :meth:`rows` takes each input as
    an (N, k) array (row i is column i of CasADi's column-major matrix) and returns each output
    as an (N, k) array. The same thread-safety rule as :class:`CompiledModel`.
    """

    def __init__(self, fn: ca.Function, backend: str = "auto") -> None:
        compiler = _resolve_backend(backend)
        (self._kernel,), self.library_path, self.backend = _kernels([fn], compiler, backend)
        self.function = fn
        self._out_rows = [fn.size2_out(i) for i in range(fn.n_out())]
        self._lock = threading.Lock()

    def rows(self, *inputs: np.ndarray) -> list[np.ndarray]:
        """Evaluate on row-stacked numpy float arrays; return row-stacked outputs (copies)."""
        kernel = self._kernel
        if len(inputs) != len(kernel.inputs):
            raise ParameterError(f"{self.function.name()} takes {len(kernel.inputs)} inputs, "
                                 f"got {len(inputs)}")
        if not self._lock.acquire(blocking=False):
            raise RuntimeError("CompiledFunction called from two threads at once")
        try:
            for i, (buf, value) in enumerate(zip(kernel.inputs, inputs, strict=True)):
                if value.size != buf.size:
                    raise ParameterError(
                        f"input {self.function.name_in(i)!r} of {self.function.name()} must "
                        f"have {buf.size} entries, got shape {value.shape}")
                buf[:] = value.reshape(-1)
            kernel()
            return [out.reshape(n, -1).copy() for out, n in zip(kernel.outputs,
                                                                  self._out_rows, strict=True)]
        finally:
            self._lock.release()


class CompiledRows:
    """A dense scalar (SX) CasADi Function evaluated on N rows in one C call: the SIMD kernel
    of :mod:`brachium.models.simd` (rows 2, 4 or 8 at a time in vector registers) where it is
    available and N >= 4, else the serial ``fn.map(N)`` of :class:`CompiledFunction`.

    :meth:`rows` takes each input as an (N, k) array and returns each output as (N, k). SIMD
    results equal the scalar ones to ~1e-14 relative (vector maths library); below 4 rows and
    in the fallback they are bit for bit the scalar function's.
    """

    def __init__(self, fn: ca.Function, n: int, backend: str = "auto") -> None:
        self.function, self.n = fn, int(n)
        self.simd_width = 0
        self._out_sizes = [fn.numel_out(i) for i in range(fn.n_out())]
        compiler = _resolve_backend(backend)
        self._simd = None
        if compiler is not None and self.n >= 4 and fn.is_a("SXFunction"):
            self._simd = self._build_simd(compiler)
        if self._simd is None:
            mapped = fn if self.n == 1 else fn.map(f"{fn.name()}_map{self.n}", "serial",
                                                   self.n, [], [])
            self._fallback = CompiledFunction(mapped, backend)
            self.backend = self._fallback.backend
        else:
            self.backend = "c"
        self._lock = threading.Lock()

    def _build_simd(self, compiler: str) -> tuple | None:
        fn, n = self.function, self.n
        name = f"brachium_{_c_name(fn.name())}_rows_simd"
        source = simd_kernel.batch_source(fn, name)
        if source is None:
            return None

        def check(lib: ctypes.CDLL) -> None:
            getattr(lib, name)
            getattr(lib, f"{name}_width")

        try:
            lib, _ = compile_cache.build(source, (*CFLAGS, *simd_kernel.SIMD_FLAGS), compiler,
                                         check)
        except (CompilationError, CacheUnavailableError, OSError, AttributeError) as err:
            warnings.warn(f"brachium.compile: no SIMD kernel for {fn.name()} ({err}); using "
                          "CasADi's serial map", RuntimeWarning, stacklevel=3)
            return None
        f = getattr(lib, name)
        f.restype = ctypes.c_int
        width = getattr(lib, f"{name}_width")
        width.restype = ctypes.c_int
        self.simd_width = int(width())
        inputs = [np.zeros((n, fn.numel_in(i))) for i in range(fn.n_in())]
        outputs = [np.zeros((n, k)) for k in self._out_sizes]
        ins = (ctypes.c_void_p * len(inputs))(*[a.ctypes.data for a in inputs])
        strides = (ctypes.c_longlong * len(inputs))(*[a.shape[1] for a in inputs])
        outs = (ctypes.c_void_p * len(outputs))(*[a.ctypes.data for a in outputs])
        out_strides = (ctypes.c_longlong * len(outputs))(*self._out_sizes)
        args = tuple(ctypes.c_void_p(ctypes.addressof(v))
                     for v in (ins, strides, outs, out_strides))
        keep = (ins, strides, outs, out_strides)
        return lib, f, inputs, outputs, args, keep

    def rows(self, *inputs: np.ndarray) -> list[np.ndarray]:
        """Evaluate on row-stacked inputs (N, k_i); return row-stacked outputs (copies)."""
        if self._simd is None:
            return self._fallback.rows(*inputs)
        _, f, bufs, outs, args, _ = self._simd
        if not self._lock.acquire(blocking=False):
            raise RuntimeError("CompiledRows called from two threads at once")
        try:
            for buf, value in zip(bufs, inputs, strict=True):
                buf.reshape(-1)[:] = np.asarray(value, dtype=float).reshape(-1)
            f(*args, ctypes.c_longlong(0), ctypes.c_longlong(self.n), ctypes.c_int(0))
            return [o.copy() for o in outs]
        finally:
            self._lock.release()
