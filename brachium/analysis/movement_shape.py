"""Movement shape: does an optimal (or learnt) movement look like a human reach?

Human single-joint reaches and planar point-to-point hand movements are smooth: a single-peaked,
nearly symmetric speed profile close to the minimum-jerk profile (Flash & Hogan 1985), peak speed
about 1.875 times the mean, no overshoot or reversal, and nearly straight hand paths with one
speed peak (Morasso 1981). The functions below measure that on sampled trajectories.

Minimum-jerk speed for a movement of amplitude ``D`` in time ``T``:
``v(t) = (D/T) · 30 s² (1 − s)²``, ``s = t/T`` (peak ``1.875 D/T`` at ``s = ½``).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import find_peaks

#: peak/mean speed ratio of the minimum-jerk profile
MIN_JERK_PEAK_RATIO = 1.875
#: a velocity counts towards a reversal only beyond this fraction of the peak speed
REVERSAL_THRESHOLD = 0.05
#: a speed peak must stand out by this fraction of the largest speed (prominence)
PEAK_PROMINENCE = 0.05


def minimum_jerk_speed(t: np.ndarray, amplitude: float, duration: float) -> np.ndarray:
    """The minimum-jerk speed profile [amplitude unit/s] at times ``t`` [s] from 0."""
    s = np.clip(np.asarray(t, dtype=float) / duration, 0.0, 1.0)
    return amplitude / duration * 30.0 * s**2 * (1.0 - s) ** 2


def r_squared(values: np.ndarray, model: np.ndarray) -> float:
    """Coefficient of determination of ``model`` for ``values``, ``1 - SS_res/SS_tot``
    (1: identical, 0: no better than the mean, negative: worse)."""
    values = np.asarray(values, dtype=float)
    ss_tot = float(np.sum((values - values.mean()) ** 2))
    ss_res = float(np.sum((values - np.asarray(model, dtype=float)) ** 2))
    return 1.0 - ss_res / ss_tot if ss_tot > 0 else float("nan")


def count_reversals(velocity: np.ndarray, threshold: float) -> int:
    """Sign changes of ``velocity``, ignoring samples with ``|v| <= threshold``."""
    signs = np.sign(velocity[np.abs(velocity) > threshold])
    return int(np.sum(signs[1:] != signs[:-1])) if len(signs) > 1 else 0


def count_speed_peaks(speed: np.ndarray, prominence: float = PEAK_PROMINENCE) -> int:
    """Local maxima of ``speed`` (>= 0) standing out by ``prominence`` × its maximum."""
    speed = np.asarray(speed, dtype=float)
    top = float(np.max(speed)) if len(speed) else 0.0
    if top <= 0:
        return 0
    padded = np.concatenate([[0.0], speed, [0.0]])
    return int(len(find_peaks(padded, prominence=prominence * top)[0]))


def joint_movement_shape(t: np.ndarray, theta: np.ndarray, omega: np.ndarray,
                         start: float, target: float) -> dict[str, float]:
    """Shape of a single-joint movement from ``start`` to ``target`` [rad].

    Args:
        t: times [s], from the start of the movement (t[0] is taken as 0).
        theta, omega: joint angle [rad] and velocity [rad/s] at ``t``.
        start, target: the movement's start and target angles [rad].

    Returns: ``overshoot_deg`` (largest excursion beyond the start–target interval, either
    side, [deg]), ``reversals`` (sign changes of the velocity beyond
    :data:`REVERSAL_THRESHOLD` of the peak speed), ``speed_peaks``, ``peak_speed_deg_s``,
    ``min_jerk_peak_deg_s`` (1.875 × amplitude/T), ``peak_mean_ratio`` (peak speed over
    amplitude/T; minimum jerk 1.875) and ``r2_min_jerk`` (R² of the speed along the movement
    direction against the minimum-jerk profile).
    """
    t = np.asarray(t, dtype=float) - float(t[0])
    theta, omega = np.asarray(theta, dtype=float), np.asarray(omega, dtype=float)
    duration = float(t[-1])
    amplitude = abs(target - start)
    lo, hi = min(start, target), max(start, target)
    overshoot = max(float(np.max(theta)) - hi, lo - float(np.min(theta)), 0.0)
    direction = 1.0 if target >= start else -1.0
    along = direction * omega
    peak = float(np.max(np.abs(omega)))
    mean = amplitude / duration
    return {
        "overshoot_deg": math.degrees(overshoot),
        "reversals": count_reversals(omega, REVERSAL_THRESHOLD * peak),
        "speed_peaks": count_speed_peaks(np.abs(omega)),
        "peak_speed_deg_s": math.degrees(peak),
        "min_jerk_peak_deg_s": math.degrees(MIN_JERK_PEAK_RATIO * mean),
        "peak_mean_ratio": peak / mean if mean > 0 else float("nan"),
        "r2_min_jerk": r_squared(along, minimum_jerk_speed(t, amplitude, duration)),
    }


def hand_movement_shape(t: np.ndarray, hand: np.ndarray, hand_velocity: np.ndarray,
                        start: np.ndarray, end: np.ndarray) -> dict[str, float]:
    """Shape of a point-to-point hand movement.

    Args:
        t: times [s].
        hand, hand_velocity: (len(t), 2) hand position [m] and velocity [m/s].
        start, end: the start and end points [m].

    Returns: ``path_ratio`` (hand path length over the straight-line distance; the path
    length is the trapezoidal integral of the speed), ``speed_peaks``, ``peak_mean_ratio``,
    ``r2_min_jerk`` (R² of the hand speed against the minimum-jerk profile over the distance),
    ``max_deviation_m`` (largest distance of the hand from the straight line) and
    ``peak_speed_m_s``.
    """
    t = np.asarray(t, dtype=float) - float(t[0])
    hand, vel = np.asarray(hand, dtype=float), np.asarray(hand_velocity, dtype=float)
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    duration = float(t[-1])
    distance = float(np.linalg.norm(end - start))
    speed = np.hypot(vel[:, 0], vel[:, 1])
    path = float(np.trapezoid(speed, t))
    unit = (end - start) / distance
    rel = hand - start
    deviation = np.abs(rel[:, 0] * unit[1] - rel[:, 1] * unit[0])
    mean = distance / duration
    return {
        "path_ratio": path / distance,
        "speed_peaks": count_speed_peaks(speed),
        "peak_mean_ratio": float(np.max(speed)) / mean,
        "r2_min_jerk": r_squared(speed, minimum_jerk_speed(t, distance, duration)),
        "max_deviation_m": float(np.max(deviation)),
        "peak_speed_m_s": float(np.max(speed)),
    }


__all__ = ["MIN_JERK_PEAK_RATIO", "count_reversals", "count_speed_peaks",
           "hand_movement_shape", "joint_movement_shape", "minimum_jerk_speed", "r_squared"]
