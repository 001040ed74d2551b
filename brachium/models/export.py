"""Fast numeric export of the symbolic models: the public names, gathered in one place.

What lives where:

- :mod:`brachium.models.compiled`: :func:`compile_model` and :class:`CompiledModel` (dynamics,
  RK4 stepper, batched stepper, outputs; checked mode and thread safety);
- :mod:`brachium.models.rollout`: :func:`compile_rollout` and :class:`CompiledRollout`
  (``n_steps`` RK4 steps in one C call);
- :mod:`brachium.models.rows`: :class:`CompiledFunction` and :class:`CompiledRows` (any
  CasADi function on rows of numpy arrays, SIMD where it can);
- :mod:`brachium.models.schedule_rollout`: RK4 under a schedule of controls and parameters
  with a run-time step size (the OCP's dynamic-consistency check);
- :mod:`brachium.models.kernels`: C code generation (:data:`CFLAGS`), the ``backend`` words
  (:data:`BACKENDS`), and the ctypes, CasADi-VM and SIMD kernels;
- :mod:`brachium.models.compile_cache`: the C compiler, the verified disk cache
  (:func:`cache_dir`) and the one compile-or-warn-and-fall-back;
- :mod:`brachium.models.input_checks`: the checked mode (:data:`BOUND_TOLERANCE`).
"""

from __future__ import annotations

from brachium.models.compile_cache import CompilationError, cache_dir
from brachium.models.compiled import MIN_ROWS_PER_THREAD, CompiledModel, compile_model
from brachium.models.input_checks import BOUND_TOLERANCE
from brachium.models.kernels import BACKENDS, CFLAGS
from brachium.models.rollout import CompiledRollout, compile_rollout
from brachium.models.rows import CompiledFunction, CompiledRows

__all__ = [
    "BACKENDS",
    "BOUND_TOLERANCE",
    "CFLAGS",
    "MIN_ROWS_PER_THREAD",
    "CompilationError",
    "CompiledFunction",
    "CompiledModel",
    "CompiledRollout",
    "CompiledRows",
    "cache_dir",
    "compile_model",
    "compile_rollout",
]
