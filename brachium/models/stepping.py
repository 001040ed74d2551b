"""Safe fixed steps for explicit RK4 on the models.

The explicit compliant-tendon form (:mod:`brachium.models.mtu`) has a fast tendon-force mode:
where the active fibre force ``a fl`` is small, only the parallel element ``ε (fv − 1)``
resists a change of fibre velocity, and the mode's rate grows as ``v_max / (ε fv' dl_T/df_T)``.
With the faithful ``ε`` this is stiff for short, stiff tendons (the arm's posterior deltoid):
classical RK4 at 1 ms then blows up. The physics stays as it is; the integrator takes substeps.

Each model stores in ``model.options["rk4_max_step"]`` the largest RK4 step [s] that was
measured stable and within 1e-3 of CVODES (in the positions, relative to their largest value)
on its reference movement (``docs/measure_rk4_steps.py``, table in ``docs/validation.md``):
for rigid tendons 1 ms (:data:`RK4_MAX_STEP_RIGID`, the longest step considered; every rigid
model is within 2.5e-4 there). :func:`safe_rk4_substeps` turns it into a number of substeps
for a given control interval; :func:`brachium.simulate`, :func:`brachium.compile_model` and the RL
environments (``substep_dt=None``) use it by default.
"""

from __future__ import annotations

import math

from brachium.errors import check_int
from brachium.models.model import Model

#: Largest RK4 step [s], stable and within 1e-3 of CVODES, measured by
#: ``docs/measure_rk4_steps.py`` on a ladder 1 ms / 2^k, keyed by (model, curves, geometry),
#: for compliant tendons. Steps are powers-of-two fractions of 1 ms. The compliant elbow with
#: the curves of Ko et al. 2018 (their absolute tendon stiffness makes the 300 N muscles'
#: tendons strain 0.9 % at F_max) misses 1e-3 even at the ladder's smallest step, 1 ms / 512,
#: which it gets.
RK4_MAX_STEP_COMPLIANT: dict[tuple[str, str, str], float] = {
    ("hopper", "ko2018", "seed"): 0.0005,
    ("elbow", "ko2018", "seed"): 3.90625e-06,
    ("arm", "ko2018", "seed"): 3.125e-05,
    ("hopper", "degroote2016", "seed"): 6.25e-05,
    ("elbow", "degroote2016", "seed"): 3.125e-05,
    ("arm", "degroote2016", "seed"): 3.125e-05,
    ("hopper", "noorani2025", "seed"): 0.0005,
    ("elbow", "noorani2025", "seed"): 3.125e-05,
    ("arm", "noorani2025", "seed"): 7.8125e-06,
    ("elbow", "ko2018", "calibrated"): 1e-3 / 512,
    ("arm", "ko2018", "calibrated"): 7.8125e-06,
    ("elbow", "degroote2016", "calibrated"): 3.125e-05,
    ("arm", "degroote2016", "calibrated"): 3.125e-05,
    ("elbow", "noorani2025", "calibrated"): 3.125e-05,
    ("arm", "noorani2025", "calibrated"): 3.125e-05,
}
#: the step of every rigid-tendon model (and the bare arm) [s]: within 2.5e-4 of CVODES in the
#: positions on the reference movements
RK4_MAX_STEP_RIGID = 1e-3
#: used for a compliant model that the table does not list (the smallest measured step) [s]
RK4_MAX_STEP_FALLBACK = min(RK4_MAX_STEP_COMPLIANT.values())


def compliant_max_step(model: str, curves: str, geometry: str = "seed") -> float:
    """The measured largest safe RK4 step [s] of a compliant-tendon model."""
    return RK4_MAX_STEP_COMPLIANT.get((model, curves, geometry), RK4_MAX_STEP_FALLBACK)


def check_substeps(n_substeps: int) -> int:
    """``n_substeps`` as an int >= 1, or ParameterError."""
    return check_int("n_substeps", n_substeps, low=1)


def safe_rk4_substeps(model: Model, dt: float) -> int:
    """Fewest RK4 substeps per interval ``dt`` [s] that keep each step within the model's
    ``options["rk4_max_step"]`` [s] (1 where the model sets none)."""
    h_max = model.options.get("rk4_max_step")
    if h_max is None:
        return 1
    return max(1, math.ceil(dt / float(h_max) * (1.0 - 1e-9)))
