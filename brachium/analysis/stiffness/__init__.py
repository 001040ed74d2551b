"""Endpoint stiffness of the arm by hand-force perturbations (Sapounaki et al.).

Protocol: hold a posture with constant muscle activations, apply a constant hand force ``F``
for ``duration`` (100 ms) in ``n`` directions 45° apart, record the hand displacement ``dx``
at the end, and fit the endpoint stiffness ``K`` by least squares over the directions of one
force level.

Conventions (all SI, angles in radians inside, degrees in reports):

- ``F`` is the force *applied to* the hand (parameters ``hand_force_x/y``); the arm's restoring
  force is ``-F``, so the paper's ``K dx = -dF_end`` (restoring force) reads ``K dx = F`` here
  and a stable posture has a positive-definite symmetric part of ``K``.
- ``K`` is fitted in force space, ``min_K Σ_i |K dx_i - F_i|²`` (2 × 2, not forced symmetric),
  ``K = F dXᵀ (dX dXᵀ)⁻¹``; ``R² = 1 - Σ|F_i - K dx_i|² / Σ|F_i - mean F|²`` of that regression.
- Ellipse (paper eqs. 4–6): ``K = U S Vᵀ``; orientation of the major axis
  ``atan(U_y1 / U_x1)`` in degrees, in (-90°, 90°]; shape ``σ_min/σ_max``; area
  ``π σ_min σ_max`` [N²/m²].
- Holding: static optimisation ``min Σ u²`` over the controls (activations, or excitations with
  activation dynamics, whose steady state is ``a = u``) and any muscle states (tendon forces)
  subject to ``ẋ = 0`` at the posture with zero velocity, ``0 ≤ u ≤ 1``; with co-contraction
  ``C`` every control is at least ``C`` (``u_i ≥ C``). Joint-limit torques are part of the
  dynamics and so of the balance.
- Gravity: the human experiments of Table I are done in the horizontal plane with the arm
  supported; :func:`run_stiffness` therefore defaults to ``gravity = 0``. With ``g = 9.81`` in
  the sagittal plane of the brachium arm only the Extended posture can be held: at shoulder
  angles ≥ 75° the anterior deltoid works at l/l_opt ≈ 0.45 and cannot lift the arm (see
  docs/stiffness.md).
- The Initial posture has no shoulder angle in the paper; 75° (the Literature shoulder angle) is
  used and recorded in ``summary.json``.
- Exclusion: a force level is excluded when ``|τ_limit|`` of either joint exceeds 8 N m at any
  time of any direction's perturbation.
- Analytic stiffness: the quasi-static linearisation of the held equilibrium,
  ``dx*/dF = -(∂f/∂x)⁻¹ ∂f/∂F`` (all states, so a compliant tendon is included),
  ``C = ∂hand/∂x · dx*/dF``, ``K_x = C⁻¹``; at zero hand force this equals
  ``J⁻ᵀ K_q J⁻¹`` with ``K_q = -M ∂q̈/∂q = -∂(τ_muscle + τ_limit - τ_G)/∂q`` (the geometric
  term ``∂Jᵀ/∂q F`` vanishes at F = 0). ``K_q`` is reported too. The perturbation is dynamic
  (100 ms is about a quarter to a half of the arm's natural period), so the perturbation ``K``
  differs from the static one; :func:`linear_dynamic_stiffness` gives what the *linearised*
  dynamics predict for the same 100 ms protocol (``expm`` of the Jacobian), which the simulated
  perturbations must match at small force.

Modules: :mod:`.postures` (the named postures, parsing), :mod:`.layout` (where angles, hand
force and hand position sit in the model's vectors), :mod:`.holding` (static optimisation),
:mod:`.perturbation` (the batched perturbations through
:meth:`brachium.models.compiled.CompiledModel.step_batch_outputs`), :mod:`.fitting`,
:mod:`.ellipse`, :mod:`.linear` (analytic, static and linearised-protocol stiffness),
:mod:`.results` (frozen result types and their JSON), :mod:`.experiment`, :mod:`.report`
(Markdown table), :mod:`.figures`. The command is :mod:`brachium.cli.stiffness`.
"""

from __future__ import annotations

from brachium.analysis.stiffness.ellipse import Ellipse, ellipse, ellipse_points
from brachium.analysis.stiffness.experiment import (
    DEFAULT_FORCES,
    posture_stiffness,
    run_stiffness,
)
from brachium.analysis.stiffness.fitting import directions_unit, fit_stiffness
from brachium.analysis.stiffness.holding import DEFAULT_DT, HeldPosture, hold_posture
from brachium.analysis.stiffness.linear import (
    AnalyticStiffness,
    analytic_stiffness,
    linear_dynamic_stiffness,
    static_stiffness,
)
from brachium.analysis.stiffness.perturbation import Perturbations, perturb, step_count
from brachium.analysis.stiffness.postures import (
    ANGLE_RANGE_DEG,
    INITIAL_SHOULDER_DEG,
    POSTURES_DEG,
    parse_postures,
)
from brachium.analysis.stiffness.report import stiffness_table
from brachium.analysis.stiffness.results import (
    LIMIT_EXCLUSION_TORQUE,
    FailedPosture,
    ForceLevel,
    PostureStiffness,
    Protocol,
    StiffnessExperiment,
)

__all__ = [
    "ANGLE_RANGE_DEG",
    "DEFAULT_DT",
    "DEFAULT_FORCES",
    "INITIAL_SHOULDER_DEG",
    "LIMIT_EXCLUSION_TORQUE",
    "POSTURES_DEG",
    "AnalyticStiffness",
    "Ellipse",
    "FailedPosture",
    "ForceLevel",
    "HeldPosture",
    "Perturbations",
    "PostureStiffness",
    "Protocol",
    "StiffnessExperiment",
    "analytic_stiffness",
    "directions_unit",
    "ellipse",
    "ellipse_points",
    "fit_stiffness",
    "hold_posture",
    "linear_dynamic_stiffness",
    "parse_postures",
    "perturb",
    "posture_stiffness",
    "run_stiffness",
    "static_stiffness",
    "step_count",
    "stiffness_table",
]
