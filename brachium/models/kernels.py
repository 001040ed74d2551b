"""The machinery under the compiled models: C code generation, the library, and the kernels that
call it on preallocated numpy buffers.

- :func:`generate` writes CasADi functions into one C file (:class:`casadi.CodeGenerator`);
  :mod:`brachium.models.compile_cache` compiles it with :data:`CFLAGS` and caches it on disk.
- :func:`resolve_backend` turns ``backend="auto" | "c" | "casadi"`` into a compiler or None.
- :class:`CKernel` calls one generated function, with the CasADi C API signature ``int
  f(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem)``,
  through :mod:`ctypes` on numpy buffers whose addresses sit in pointer arrays built once
  (~1.5 µs per call plus the computation, against ~25-50 µs for
  :meth:`casadi.Function.__call__`). :class:`CasadiKernel` is the same buffer interface on
  CasADi's virtual machine. :func:`kernels` gives the first if the library builds, else the
  second (through :func:`~brachium.models.compile_cache.build_or_fall_back`).
- :class:`SimdKernel` calls the row kernel of :mod:`brachium.models.simd` (N rows of an SX
  function, 2, 4 or 8 per vector instruction) on buffers preallocated per N;
  :func:`compile_simd` builds it, or returns None and the caller keeps CasADi's serial map
  (:func:`mapped`).
"""

from __future__ import annotations

import ctypes
import re
import warnings
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from brachium.errors import BrachiumError, MissingExtraError, SolverError, check_choice
from brachium.models import compile_cache, simd
from brachium.models.compile_cache import CompilationError

__all__ = [
    "BACKENDS",
    "CFLAGS",
    "VM_FALLBACK",
    "CKernel",
    "CasadiKernel",
    "Kernel",
    "RowBuffers",
    "SimdKernel",
    "c_name",
    "compile_simd",
    "generate",
    "kernels",
    "mapped",
    "resolve_backend",
]

#: Accepted values of the ``backend`` argument.
BACKENDS = ("auto", "c", "casadi")
#: Compiler flags. ``-march=native`` is deliberately absent: the cache may live on a home
#: directory shared by machines with different CPUs, and a library built for one would crash
#: with SIGILL on another. The flags are part of the cache key.
CFLAGS = ("-O2", "-fno-math-errno", "-shared", "-fPIC")
#: What the compiled models do when their library cannot be built (``backend="auto"``).
VM_FALLBACK = "falling back to CasADi's virtual machine (backend='casadi')"
#: Name of the generated C file; it prefixes the library's helper symbols.
_CG_NAME = "brachium_gen"
_CASADI_INT = ctypes.c_longlong


def c_name(name: str) -> str:
    """``name`` with every character that is not a letter, digit or ``_`` replaced by ``_``."""
    return re.sub(r"\W", "_", name)


def generate(functions: Sequence[ca.Function]) -> str:
    """The C source defining ``functions`` (deterministic for identical functions)."""
    cg = ca.CodeGenerator(_CG_NAME, {"with_header": False})
    for f in functions:
        cg.add(f)
    return cg.dump()


def mapped(fn: ca.Function, n: int) -> ca.Function:
    """Serial ``fn.map(n)`` with its own name (``fn.map(1)`` would be ``fn`` itself)."""
    return fn.map(f"{fn.name()}_map{n}", "serial", n, [], [])


def resolve_backend(backend: str) -> str | None:
    """The compiler path for the C backend, or None for the CasADi backend.

    Raises:
        UnknownOptionError: ``backend`` is not one of :data:`BACKENDS`.
        MissingExtraError: ``backend="c"`` and no C compiler (``"auto"`` warns instead).
    """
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
        warnings.warn(f"brachium.compile: no C compiler found ($CC, cc, gcc, clang); "
                      f"{VM_FALLBACK}: same results, ~25 µs per call", RuntimeWarning,
                      stacklevel=3)
    return compiler


# --------------------------------------------------------------------------- one function a call


class CKernel:
    """One generated function, called through ctypes on preallocated numpy buffers.

    ``inputs`` and ``outputs`` are the flat (column-major) buffers of the function's inputs and
    outputs; fill the first, call, read the second.
    """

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


class CasadiKernel:
    """The buffer interface of :class:`CKernel`, evaluated by CasADi's virtual machine."""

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


Kernel = CKernel | CasadiKernel


def _load_check(names: Sequence[str]) -> Callable[[ctypes.CDLL], None]:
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


def kernels(functions: Sequence[ca.Function], compiler: str | None,
            backend: str) -> tuple[list[Kernel], Path | None, str]:
    """Kernels for dense ``functions``: compiled into one library if possible, else on CasADi's
    virtual machine (with a warning unless ``compiler`` is None; ``backend="c"`` raises).

    Returns:
        The kernels, the library's cache entry (None on the virtual machine) and the backend
        used (``"c"`` or ``"casadi"``).
    """
    for f in functions:
        sparse = [i for i in range(f.n_in()) if not f.sparsity_in(i).is_dense()]
        sparse += [i for i in range(f.n_out()) if not f.sparsity_out(i).is_dense()]
        if sparse:
            raise BrachiumError(f"internal: {f.name()} has sparse inputs/outputs")
    built = None
    if compiler is not None:
        built = compile_cache.build_or_fall_back(
            lambda: compile_cache.build(generate(functions), CFLAGS, compiler,
                                        _load_check([f.name() for f in functions])),
            what="compiled library", fallback=VM_FALLBACK, required=backend == "c")
    if built is None:
        return [CasadiKernel(f) for f in functions], None, "casadi"
    lib, path = built
    return [CKernel(lib, f) for f in functions], path, "c"


# --------------------------------------------------------------------------- N rows a call


@dataclass(frozen=True)
class RowBuffers:
    """The buffers of one batch size of a :class:`SimdKernel` and their C arguments.

    ``inputs[i]`` is (N, k_i), or (k_i,) for an input shared by every row; ``outputs[j]`` is
    (N, k_j). ``args`` are the first four arguments of the C entry point (pointers to the
    input pointers, input row strides, output pointers, output row strides); ``_keep`` holds
    the ctypes arrays they point to.
    """

    inputs: list[np.ndarray]
    outputs: list[np.ndarray]
    args: tuple[ctypes.c_void_p, ...]
    _keep: tuple


class SimdKernel:
    """The row kernel of :func:`brachium.models.simd.batch_source` in a loaded library, on
    buffers preallocated per (N, shared inputs) with their pointer arrays built once; rows
    ``[begin, end)`` per C call, so that threads can share one call's buffers."""

    def __init__(self, lib: ctypes.CDLL, name: str, in_sizes: Sequence[int],
                 out_sizes: Sequence[int]) -> None:
        self._lib = lib
        self._f = getattr(lib, name)
        self._f.restype = ctypes.c_int
        width = getattr(lib, f"{name}_width")
        width.restype = ctypes.c_int
        #: rows per vector on this CPU (2 SSE2, 4 AVX2, 8 AVX-512; 1: the scalar code)
        self.width = int(width())
        self.in_sizes, self.out_sizes = tuple(in_sizes), tuple(out_sizes)
        self._sets: dict[tuple[int, tuple[int, ...]], RowBuffers] = {}

    def buffers(self, n: int, shared: Sequence[int] = ()) -> RowBuffers:
        """The :class:`RowBuffers` of ``n`` rows; the inputs numbered in ``shared`` are one
        vector for every row (row stride 0)."""
        key = (n, tuple(shared))
        found = self._sets.get(key)
        if found is None:
            inputs = [np.zeros(k) if i in shared else np.zeros((n, k))
                      for i, k in enumerate(self.in_sizes)]
            outputs = [np.zeros((n, k)) for k in self.out_sizes]
            keep = ((ctypes.c_void_p * len(inputs))(*[a.ctypes.data for a in inputs]),
                    (ctypes.c_longlong * len(inputs))(*[0 if i in shared else k for i, k
                                                        in enumerate(self.in_sizes)]),
                    (ctypes.c_void_p * len(outputs))(*[a.ctypes.data for a in outputs]),
                    (ctypes.c_longlong * len(outputs))(*self.out_sizes))
            args = tuple(ctypes.c_void_p(ctypes.addressof(v)) for v in keep)
            found = self._sets[key] = RowBuffers(inputs, outputs, args, keep)
        return found

    def __call__(self, args: tuple, begin: int, end: int, width: int = 0) -> int:
        """Evaluate rows ``[begin, end)`` of the buffers behind ``args`` (:attr:`RowBuffers.
        args`); ``width`` as for :func:`~brachium.models.simd.batch_source`. Returns the
        width used."""
        return int(self._f(*args, ctypes.c_longlong(begin), ctypes.c_longlong(end),
                           ctypes.c_int(width)))


def compile_simd(fn: ca.Function, name: str, compiler: str, *, what: str,
                 fallback: str) -> SimdKernel | None:
    """The :class:`SimdKernel` of the SX function ``fn`` (C entry point ``name``), compiled or
    loaded from the cache; None where the platform has no SIMD kernel
    (:func:`brachium.models.simd.supported`) and, with a warning naming ``what`` and
    ``fallback``, where the code cannot be translated or the build fails."""
    if not simd.supported():
        return None

    def check(lib: ctypes.CDLL) -> None:
        getattr(lib, name)
        getattr(lib, f"{name}_width")

    def build() -> tuple[ctypes.CDLL, Path]:
        source = simd.batch_source(fn, name)
        if source is None:
            raise CompilationError("the generated code has constructs the SIMD translator "
                                   "does not know")
        return compile_cache.build(source, (*CFLAGS, *simd.SIMD_FLAGS), compiler, check)

    built = compile_cache.build_or_fall_back(build, what=what, fallback=fallback)
    if built is None:
        return None
    sizes_in = [fn.numel_in(i) for i in range(fn.n_in())]
    sizes_out = [fn.numel_out(i) for i in range(fn.n_out())]
    return SimdKernel(built[0], name, sizes_in, sizes_out)
