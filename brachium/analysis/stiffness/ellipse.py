"""The stiffness ellipse of a 2 × 2 stiffness (Sapounaki et al., eqs. 3–6)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Ellipse:
    """Ellipse of ``K = U S Vᵀ``.

    Attributes:
        orientation_deg: orientation of the major axis ``atan(U_y1 / U_x1)`` in (-90, 90] [deg].
        shape: ``σ_min / σ_max``.
        area: ``π σ_min σ_max`` [N²/m²].
        sigma_max: larger singular value [N/m].
        sigma_min: smaller singular value [N/m].
    """

    orientation_deg: float
    shape: float
    area: float
    sigma_max: float
    sigma_min: float

    def as_dict(self) -> dict[str, float]:
        """The fields as a dict (the keys of summary.json)."""
        return asdict(self)


def ellipse(K: np.ndarray) -> Ellipse:
    """The stiffness :class:`Ellipse` of ``K`` (2 × 2) [N/m]."""
    K = np.asarray(K, dtype=float).reshape(2, 2)
    U, S, _ = np.linalg.svd(K)
    ux, uy = U[0, 0], U[1, 0]
    phi = math.degrees(math.atan2(uy, ux))
    if phi <= -90.0:
        phi += 180.0
    elif phi > 90.0:
        phi -= 180.0
    return Ellipse(
        orientation_deg=phi,
        shape=float(S[1] / S[0]) if S[0] > 0 else math.nan,
        area=float(math.pi * S[0] * S[1]),
        sigma_max=float(S[0]),
        sigma_min=float(S[1]),
    )


def ellipse_points(K: np.ndarray, n: int = 200) -> np.ndarray:
    """Paper eq. 3: ``K [cos t, sin t]`` for t in [0, 2π], shape (n, 2) [N/m per m]."""
    t = np.linspace(0.0, 2 * np.pi, n)
    return (np.asarray(K) @ np.vstack([np.cos(t), np.sin(t)])).T
