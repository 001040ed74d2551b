"""A CasADi Function evaluated in place on numpy arrays (``Function.buffer``)."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np


class Buffered:
    """``fn`` evaluated in place on numpy arrays of its inputs' and outputs' nonzeros
    (CasADi's ``Function.buffer``): no DM is built per call, which on the arm's QP data took
    longer than some of the evaluations (about 1 ms to build a DM of 3600 nonzeros from an
    array). Inputs left out of a call keep their last values (at first the defaults)."""

    def __init__(self, fn: ca.Function) -> None:
        self.function = fn
        self._buffer, self._eval = fn.buffer()
        self.args = [np.full(fn.nnz_in(i), fn.default_in(i)) for i in range(fn.n_in())]
        self.res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, arg in enumerate(self.args):
            self._buffer.set_arg(i, memoryview(arg))
        for i, res in enumerate(self.res):
            self._buffer.set_res(i, memoryview(res))
        self._index = {fn.name_in(i): i for i in range(fn.n_in())}
        self._out = {fn.name_out(i): i for i in range(fn.n_out())}

    def __call__(self, **inputs: Any) -> dict[str, np.ndarray]:
        """The outputs by name (views of the buffers: copy what is kept past the next
        call)."""
        for name, value in inputs.items():
            self.args[self._index[name]][:] = np.ravel(value)
        self._eval()
        return {name: self.res[i] for name, i in self._out.items()}

    def stats(self) -> dict[str, Any]:
        """The last call's statistics (a QP solver's ``return_status``, ``success``)."""
        return dict(self._buffer.stats())


__all__ = ["Buffered"]
