"""Geometry of hand paths."""

from __future__ import annotations

import numpy as np


def signed_area(x: np.ndarray, y: np.ndarray) -> float:
    """Signed area [m²] enclosed by the closed polygon (x, y) (shoelace formula).

    Positive for a counter-clockwise path in the x-forward, y-up plane, negative for clockwise.
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
