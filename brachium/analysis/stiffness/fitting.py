"""Fitting the endpoint stiffness to hand displacements, and the protocol's directions."""

from __future__ import annotations

import math

import numpy as np

from brachium.errors import ParameterError, SolverError


def directions_unit(n: int = 8) -> np.ndarray:
    """(n, 2) unit vectors ``(cos, sin)`` of ``n`` directions ``360°/n`` apart, from 0°."""
    angles = 2 * np.pi * np.arange(n) / n
    return np.column_stack([np.cos(angles), np.sin(angles)])


def fit_stiffness(dx: np.ndarray, forces: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares ``K`` (2 × 2) with ``K dx_i ≈ F_i``; returns ``(K, R²)``.

    ``K = F dXᵀ (dX dXᵀ)⁻¹``; ``R² = 1 - Σ|F_i - K dx_i|² / Σ|F_i - mean F|²``. ``dx`` and
    ``forces`` are (n, 2) [m, N], n ≥ 2 with the displacements spanning the plane.

    Raises:
        ParameterError: shapes differ or n < 2.
        SolverError: the displacements are not finite or do not span the plane.
    """
    dx = np.asarray(dx, dtype=float).reshape(-1, 2)
    forces = np.asarray(forces, dtype=float).reshape(-1, 2)
    if dx.shape != forces.shape or len(dx) < 2:
        raise ParameterError(f"need matching (n >= 2, 2) displacements and forces, got "
                             f"{dx.shape} and {forces.shape}")
    if not np.all(np.isfinite(dx)):
        raise SolverError("hand displacements are not finite; stiffness undefined")
    gram = dx.T @ dx
    if np.linalg.cond(gram) > 1e12:
        raise SolverError("hand displacements do not span the plane; stiffness undefined")
    K = np.linalg.solve(gram, dx.T @ forces).T
    resid = forces - dx @ K.T
    total = forces - forces.mean(axis=0)
    ss_tot = float(np.sum(total**2))
    r2 = 1.0 - float(np.sum(resid**2)) / ss_tot if ss_tot > 0 else math.nan
    return K, r2
