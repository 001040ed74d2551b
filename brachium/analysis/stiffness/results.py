"""Result types of the stiffness experiment (frozen) and their JSON form (``summary.json``)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from brachium.analysis.stiffness.ellipse import Ellipse, ellipse
from brachium.analysis.stiffness.holding import HeldPosture
from brachium.analysis.stiffness.linear import AnalyticStiffness
from brachium.analysis.stiffness.perturbation import Perturbations

#: joint-limit torque above which a force level is excluded [N m]
LIMIT_EXCLUSION_TORQUE = 8.0


@dataclass(frozen=True, eq=False)
class ForceLevel:
    """The stiffness fitted at one force level.

    Attributes:
        force: force level [N].
        K: fitted stiffness (2 × 2, ``K dx = F``) [N/m].
        R2: coefficient of determination of the fit.
        ellipse: its ellipse.
        max_limit_torque: largest |τ_limit| over time, joints and directions [N m].
        excluded: ``max_limit_torque`` > :data:`LIMIT_EXCLUSION_TORQUE`.
        max_displacement_mm: largest final hand displacement [mm].
    """

    force: float
    K: np.ndarray
    R2: float
    ellipse: Ellipse
    max_limit_torque: float
    excluded: bool
    max_displacement_mm: float

    @property
    def K_symmetric(self) -> np.ndarray:
        """``(K + Kᵀ) / 2`` [N/m]."""
        return 0.5 * (self.K + self.K.T)

    def to_json(self) -> dict[str, Any]:
        """The entry of ``levels`` in summary.json."""
        return {"force": self.force, "K": self.K.tolist(),
                "K_symmetric": self.K_symmetric.tolist(), "R2": self.R2,
                **self.ellipse.as_dict(), "max_limit_torque": self.max_limit_torque,
                "excluded": self.excluded, "max_displacement_mm": self.max_displacement_mm}


@dataclass(frozen=True, eq=False)
class PostureStiffness:
    """One held posture: holding, analytic and linearised stiffness, fits per force level.

    Attributes:
        theta_deg: (shoulder, elbow) [deg].
        hold: the held posture.
        analytic: the quasi-static stiffness of the linearised equilibrium.
        linear_dynamic: ``K`` the linearised dynamics give for the same protocol [N/m].
        levels: one :class:`ForceLevel` per force level.
        perturbations: the raw perturbations (paths, for the figures; not in summary.json).
    """

    theta_deg: tuple[float, float]
    hold: HeldPosture
    analytic: AnalyticStiffness
    linear_dynamic: np.ndarray
    levels: tuple[ForceLevel, ...]
    perturbations: Perturbations

    @property
    def wall_time_s(self) -> float:
        """Time of the perturbation stepping [s]."""
        return self.perturbations.wall

    def to_json(self) -> dict[str, Any]:
        """The entry of ``postures`` in summary.json."""
        return {
            "theta_deg": [float(v) for v in self.theta_deg],
            "hold": self.hold.as_dict(),
            "drift_batched_m": self.perturbations.drift,
            "analytic": {"K": self.analytic.K.tolist(), "K_q": self.analytic.K_q.tolist(),
                         **ellipse(self.analytic.K).as_dict()},
            "linear_dynamic": {"K": self.linear_dynamic.tolist(),
                               **ellipse(self.linear_dynamic).as_dict()},
            "levels": [lv.to_json() for lv in self.levels],
            "wall_time_s": self.wall_time_s,
        }


@dataclass(frozen=True)
class FailedPosture:
    """A posture that could not be held or perturbed, and why."""

    theta_deg: tuple[float, float]
    error: str

    def to_json(self) -> dict[str, Any]:
        """The entry of ``failed`` in summary.json."""
        return {"theta_deg": [float(v) for v in self.theta_deg], "error": self.error}


@dataclass(frozen=True)
class Protocol:
    """The settings of a stiffness experiment (``dt_s`` is the step actually used)."""

    forces_N: tuple[float, ...]
    directions: int
    duration_s: float
    dt_s: float
    co_contraction: float
    gravity: float | None
    initial_shoulder_deg: float

    def to_json(self) -> dict[str, Any]:
        """``protocol`` in summary.json."""
        return {
            "forces_N": list(self.forces_N), "directions": self.directions,
            "duration_s": self.duration_s, "dt_s": self.dt_s,
            "co_contraction": self.co_contraction, "co_contraction_rule": "every control >= C",
            "gravity": self.gravity, "initial_shoulder_deg": self.initial_shoulder_deg,
            "fit": "K dx = F (F applied to the hand; = -dF_end of the paper), least squares",
            "exclusion": f"|tau_limit| > {LIMIT_EXCLUSION_TORQUE} N m at any time",
        }


@dataclass(frozen=True, eq=False)
class StiffnessExperiment:
    """The protocol over several postures: what was held and what was not."""

    model: str
    model_options: Mapping[str, Any]
    protocol: Protocol
    postures: Mapping[str, PostureStiffness]
    failed: Mapping[str, FailedPosture]
    wall_time_s: float

    def to_json(self) -> dict[str, Any]:
        """The summary.json of ``brachium stiffness`` (without the run fields)."""
        return {
            "model": self.model, "model_options": dict(self.model_options),
            "protocol": self.protocol.to_json(),
            "postures": {k: v.to_json() for k, v in self.postures.items()},
            "failed": {k: v.to_json() for k, v in self.failed.items()},
            "wall_time_s": self.wall_time_s,
        }
