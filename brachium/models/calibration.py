"""Calibrated muscle–tendon lengths: fibres that work in a physiological range.

The Table I lengths of Ko et al. 2018, put on the Pigeon elbow and the constant-arm shoulder,
leave the biceps at 0.37–0.54 l_opt past 90° of elbow flexion; the elbow of Noorani et al.
2025 spans 1.15 l_opt of biceps
length over 0–150°. Musculoskeletal practice calibrates the tendon slack length (and the optimal
fibre length) so that the fibres work in their physiological range over the range of motion
(Manal & Buchanan 2004, J Biomech Eng 126:174; Modenese, Ceseracciu, Reggiani & Lloyd 2016,
J Biomech 49:141). :func:`calibrate` does this on a model's own MTU lengths.

For one muscle with MTU length ``L(θ)`` over a range of motion sampled at ``N`` angles ``θ_k``
(uniformly), rigid tendon (the tendon's strain at F_max is a few per cent of its slack length,
millimetres), normalised fibre length ``l_k = (L(θ_k) − l_s) / l_opt``, the optimisation is

    minimise over (l_opt, l_s):  (1/N) Σ_k [(1 − fl(l_k))² + fp(l_k)²] + w ln²(l_opt / l_opt,0)

with De Groote et al. (2016)'s active and passive curves (OpenSim's ``DeGrooteFregly2016Muscle``
defaults, the common reference of both papers' curve families), ``l_opt,0`` the paper's optimal
fibre length and ``w`` = :data:`LOPT_WEIGHT`. The first term asks for full active force capacity
and no passive force across the whole range, which centres the fibre's operating range on the
plateau and its ascending limb; the second keeps the optimal fibre length near the paper's
(without it a long fibre would make the range of normalised lengths arbitrarily narrow).
Solved with ``scipy.optimize.minimize`` (Nelder–Mead, from the paper's values, tolerances 1e-10).
The maximum isometric force is kept; the maximum shortening velocity keeps its value in l_opt
per second.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import replace

import casadi as ca
import numpy as np
from scipy.optimize import minimize

from brachium.errors import check_choice
from brachium.models.curves.degroote2016 import DeGroote2016
from brachium.models.muscle import MuscleParameters

GEOMETRIES = ("seed", "calibrated")
#: weight of the optimal-fibre-length regulariser [-]
LOPT_WEIGHT = 1.0
#: samples of the range of motion [-]
N_SAMPLES = 61


@functools.cache
def _curves() -> ca.Function:
    length = ca.SX.sym("l")
    family = DeGroote2016()
    return ca.Function("curves", [length], [family.active_force_length(length),
                                            family.passive_force_length(length)])


def operating_cost(l_norm: np.ndarray) -> float:
    """Mean of ``(1 − fl)² + fp²`` over normalised fibre lengths ``l_norm`` [-]."""
    fl, fp = _curves()(np.asarray(l_norm, dtype=float).reshape(1, -1))
    fl, fp = np.asarray(fl).ravel(), np.asarray(fp).ravel()
    return float(np.mean((1.0 - fl) ** 2 + fp**2))


def calibrate(muscle: MuscleParameters, mtu_lengths: Sequence[float] | np.ndarray,
              weight: float = LOPT_WEIGHT) -> MuscleParameters:
    """``muscle`` with ``l_opt`` and ``l_slack`` [m] calibrated on ``mtu_lengths`` [m], the MTU
    length sampled uniformly over the range of motion (module docstring); ``v_max`` scales
    with ``l_opt``."""
    lengths = np.asarray(mtu_lengths, dtype=float)
    l0 = muscle.l_opt

    def cost(z: np.ndarray) -> float:
        l_opt, l_slack = l0 * math.exp(z[0]), z[1]
        if l_slack <= 0:
            return 1e3 + abs(l_slack)
        return operating_cost((lengths - l_slack) / l_opt) + weight * z[0] ** 2

    start = np.array([0.0, float(np.mean(lengths)) - l0])
    res = minimize(cost, start, method="Nelder-Mead",
                   options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 20000})
    l_opt, l_slack = l0 * math.exp(res.x[0]), float(res.x[1])
    return replace(muscle, l_opt=l_opt, l_slack=l_slack, v_max=muscle.v_max * l_opt / l0)


def calibrate_all(muscles: Sequence[MuscleParameters],
                  lengths: Sequence[Callable[[np.ndarray], np.ndarray]],
                  ranges: Sequence[tuple[float, float]]) -> tuple[MuscleParameters, ...]:
    """Calibrate each muscle on ``lengths[i](θ)`` [m] over ``ranges[i]`` [rad]."""
    out = []
    for muscle, length, (lo, hi) in zip(muscles, lengths, ranges, strict=True):
        theta = np.linspace(lo, hi, N_SAMPLES)
        out.append(calibrate(muscle, np.asarray(length(theta), dtype=float).ravel()))
    return tuple(out)


def check_geometry(geometry: str) -> str:
    """``geometry`` if it is ``seed`` or ``calibrated``, else UnknownOptionError."""
    return check_choice("geometry", geometry, GEOMETRIES)


def length_function(expr: ca.SX, theta: ca.SX) -> Callable[[np.ndarray], np.ndarray]:
    """A numpy function of θ [rad] for a length expression [m] in one joint angle."""
    fn = ca.Function("length", [theta], [expr])

    def evaluate(values: np.ndarray) -> np.ndarray:
        return np.asarray(fn.map(len(values))(np.asarray(values).reshape(1, -1))).ravel()

    return evaluate
