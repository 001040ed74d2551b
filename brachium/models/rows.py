"""Any dense CasADi function evaluated on rows of numpy arrays in one C call.

:class:`CompiledFunction` compiles a function as it is (a ``map`` over N columns takes its
inputs as (N, k) rows); :class:`CompiledRows` evaluates a scalar (SX) function on N rows with
the SIMD kernel of :mod:`brachium.models.simd` where it can, else with CasADi's serial map.
Both are built by :mod:`brachium.models.kernels`, with the cache and the fallback of
:func:`~brachium.models.compiled.compile_model`. The reinforcement-learning environments step
their batches through :class:`CompiledRows`.
"""

from __future__ import annotations

import threading

import casadi as ca
import numpy as np

from brachium.errors import ParameterError
from brachium.models.kernels import (
    SimdKernel,
    c_name,
    compile_simd,
    kernels,
    mapped,
    resolve_backend,
)

__all__ = ["CompiledFunction", "CompiledRows"]


class CompiledFunction:
    """Any dense CasADi Function compiled to C (same cache and fallback as
    :func:`~brachium.models.compiled.compile_model`), called on rows of numpy arrays.

    For a function mapped over N columns (``fn.map(N)``), :meth:`rows` takes each input as
    an (N, k) array (row i is column i of CasADi's column-major matrix) and returns each output
    as an (N, k) array. The same thread-safety rule as
    :class:`~brachium.models.compiled.CompiledModel`.
    """

    def __init__(self, fn: ca.Function, backend: str = "auto") -> None:
        compiler = resolve_backend(backend)
        (self._kernel,), self.library_path, self.backend = kernels([fn], compiler, backend)
        self.function = fn
        self._out_rows = [fn.size2_out(i) for i in range(fn.n_out())]
        self._lock = threading.Lock()

    def rows(self, *inputs: np.ndarray) -> list[np.ndarray]:
        """Evaluate on row-stacked numpy float arrays; return row-stacked outputs (copies)."""
        kernel = self._kernel
        if len(inputs) != len(kernel.inputs):
            raise ParameterError(f"{self.function.name()} takes {len(kernel.inputs)} inputs, "
                                 f"got {len(inputs)}")
        if not self._lock.acquire(False):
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

    :meth:`rows` takes each input as an (N, k) array and returns each output as (N, k);
    :meth:`evaluate` works in place on the preallocated buffers :attr:`inputs` and
    :attr:`outputs` (lists of (N, k) arrays), for callers that keep their state in them. SIMD
    results equal the scalar ones to ~1e-14 relative (vector maths library); below 4 rows and
    in the fallback they are bit for bit the scalar function's.
    """

    def __init__(self, fn: ca.Function, n: int, backend: str = "auto") -> None:
        self.function, self.n = fn, int(n)
        compiler = resolve_backend(backend)
        self._simd: SimdKernel | None = None
        if compiler is not None and self.n >= 4 and fn.is_a("SXFunction"):
            self._simd = compile_simd(fn, f"brachium_{c_name(fn.name())}_rows_simd", compiler,
                                      what=f"SIMD kernel for {fn.name()}",
                                      fallback="using CasADi's serial map")
        #: rows per vector of the SIMD kernel on this CPU, 0 without it
        self.simd_width = 0 if self._simd is None else self._simd.width
        if self._simd is None:
            self._fallback = CompiledFunction(fn if self.n == 1 else mapped(fn, self.n), backend)
            self.backend = self._fallback.backend
            kernel = self._fallback._kernel
            # the serial map's column-major (k, N) buffers are the C-order (N, k) rows
            self.inputs = [b.reshape(self.n, -1) for b in kernel.inputs]
            self.outputs = [b.reshape(self.n, -1) for b in kernel.outputs]
        else:
            self.backend = "c"
            bufs = self._simd.buffers(self.n)
            self.inputs, self.outputs = bufs.inputs, bufs.outputs
            self._args = bufs.args
        self._lock = threading.Lock()

    def evaluate(self, begin: int = 0, end: int | None = None, scalar: bool = False) -> None:
        """Evaluate in place: :attr:`inputs` (N, k_i) to :attr:`outputs` (N, k_j), the
        preallocated buffers (no copy). With the SIMD kernel only rows ``[begin, end)``, and with
        ``scalar`` by its scalar code, row by row (bit for bit the scalar function's); without
        it every row."""
        if not self._lock.acquire(False):
            raise RuntimeError("CompiledRows called from two threads at once")
        try:
            if self._simd is None:
                self._fallback._kernel()
            else:
                self._simd(self._args, begin, self.n if end is None else end, 1 if scalar else 0)
        finally:
            self._lock.release()

    def rows(self, *inputs: np.ndarray) -> list[np.ndarray]:
        """Evaluate on row-stacked inputs (N, k_i); return row-stacked outputs (copies)."""
        if self._simd is None:
            return self._fallback.rows(*inputs)
        bufs = self._simd.buffers(self.n)
        if not self._lock.acquire(False):
            raise RuntimeError("CompiledRows called from two threads at once")
        try:
            for buf, value in zip(bufs.inputs, inputs, strict=True):
                buf.reshape(-1)[:] = np.asarray(value, dtype=float).reshape(-1)
            self._simd(bufs.args, 0, self.n)
            return [o.copy() for o in bufs.outputs]
        finally:
            self._lock.release()
