"""Perturbations of a closed-loop run, all applied in the model's own parameters and inputs.

- **hand-force pulse** (:func:`hand_pulse`): a constant force on the hand for 100 ms in one of
  8 directions, 0.5–25 N, from a chosen time (the protocol of Sapounaki et al.'s perturbation
  experiments), through the models' ``hand_force_x/y`` parameters: on the arm ``τ = Jᵀ F``
  at both joints; on the elbow the force acts at the hand, ``forearm_length`` from the joint
  (``τ = l (F_x cos θ + F_y sin θ)``, a force on the forearm, not a bare joint torque);
- **model mismatch** (:func:`mismatch`): the plant's muscles' maximum isometric force
  (±20 %), tendon slack length (±5 %) and segment masses (±10 %; with the elbow the forearm's
  mass and inertia) differ from the nominal model the controllers were made with;
- **observation noise** (:func:`observation_noise`): Gaussian, independent per observation
  entry and step, seeded; a state-feedback controller (MPC) sees the same noise on the state
  (the observation's entries are the coordinates [rad], the speeds / 10 [rad/s] and the
  activations, so the noise on a speed is 10 × the entry's);
- **exoskeleton** (:func:`exoskeleton`): an exoskeleton ``τ = K (θ_ref − θ(t − δ))`` on the
  plant that the controllers do not model, with gain K and delay δ off the nominal (none).

A :class:`Perturbation` is plain data (it pickles to a process pool or a Dask worker).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from brachium.errors import ParameterError, check_choice

#: the perturbation families
KINDS = ("none", "pulse", "mismatch", "noise", "exo")
#: Sapounaki et al.'s pulse: its duration [s] and its force range [N]
PULSE_DURATION_S = 0.1
PULSE_FORCE_RANGE_N = (0.5, 25.0)
#: the 8 pulse directions [deg, from +x (forward), counter-clockwise]
PULSE_DIRECTIONS_DEG = tuple(45.0 * k for k in range(8))
#: the physical ranges of the mismatch factors (the issue's ±20 %, ±5 %, ±10 %)
MISMATCH_RANGES = {"f_max_scale": (0.8, 1.2), "tendon_slack_scale": (0.95, 1.05),
                   "segment_mass_scale": (0.9, 1.1)}
#: largest observation-noise standard deviation (observation entries are of order one)
MAX_NOISE_STD = 1.0
#: exoskeleton gain [N m/rad] and delay [s] ranges of the perturbation
EXO_GAIN_RANGE = (0.0, 50.0)
EXO_DELAY_RANGE = (0.0, 0.2)


def _check(name: str, value: float, low: float, high: float, unit: str = "") -> float:
    value = float(value)
    if not (math.isfinite(value) and low <= value <= high):
        suffix = f" {unit}" if unit else ""
        raise ParameterError(f"{name} must lie in [{low:g}, {high:g}]{suffix}, got {value!r}")
    return value


@dataclass(frozen=True)
class Perturbation:
    """One perturbation of a closed-loop run (build with the functions of this module).

    Attributes:
        kind: one of :data:`KINDS`.
        force_n, direction_deg, start_s, duration_s: the hand pulse [N, deg, s, s].
        f_max_scale, tendon_slack_scale, segment_mass_scale: the plant's factors [-].
        noise_std: the observation noise's standard deviation [-, observation units].
        exo_joint, exo_gain, exo_delay: the plant's exoskeleton [-, N m/rad, s].
        seed: the noise generator's seed.
    """

    kind: str = "none"
    force_n: float = 0.0
    direction_deg: float = 0.0
    start_s: float = 0.0
    duration_s: float = PULSE_DURATION_S
    f_max_scale: float = 1.0
    tendon_slack_scale: float = 1.0
    segment_mass_scale: float = 1.0
    noise_std: float = 0.0
    exo_joint: str = "elbow"
    exo_gain: float = 0.0
    exo_delay: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        check_choice("perturbation", self.kind, KINDS)

    @property
    def onset_s(self) -> float:
        """When the perturbation starts [s] (0 for those present throughout)."""
        return self.start_s if self.kind == "pulse" else 0.0

    @property
    def end_s(self) -> float:
        """When it ends [s] (the pulse's end; 0 for those present throughout)."""
        return self.start_s + self.duration_s if self.kind == "pulse" else 0.0

    def hand_force(self, t: float, control_dt: float) -> tuple[float, float]:
        """The hand force (x, y) [N] over the control interval starting at ``t`` [s]: the
        pulse's on the intervals inside ``[start_s, start_s + duration_s)``."""
        if self.kind != "pulse" or self.force_n == 0.0:
            return 0.0, 0.0
        mid = t + control_dt / 2
        if not self.start_s <= mid < self.start_s + self.duration_s:
            return 0.0, 0.0
        angle = math.radians(self.direction_deg)
        return self.force_n * math.cos(angle), self.force_n * math.sin(angle)

    def plant_options(self, family: str, task_options: Mapping[str, Any],
                      nominal_model: Any) -> dict[str, Any]:
        """The task options of the plant: ``task_options`` with a mismatched model
        (``mismatch``) or an exoskeleton (``exo``)."""
        options = dict(task_options)
        if self.kind == "mismatch":
            spec = nominal_model.spec
            if spec is None:
                raise ParameterError("model mismatch needs a model built by a factory")
            kwargs = dict(spec.kwargs)
            kwargs["f_max_scale"] = self.f_max_scale
            kwargs["tendon_slack_scale"] = self.tendon_slack_scale
            if "elbow" in spec.factory.rsplit(".", 1)[-1]:
                from brachium.models.skeleton import TABLE_II

                for key, base in (("forearm_mass", TABLE_II.m2),
                                  ("forearm_inertia", TABLE_II.i2)):
                    kwargs[key] = kwargs.get(key, base) * self.segment_mass_scale
            else:
                kwargs["segment_mass_scale"] = self.segment_mass_scale
            module, _, name = spec.factory.rpartition(".")
            import importlib

            options["model"] = getattr(importlib.import_module(module), name)(**kwargs)
        elif self.kind == "exo":
            if options.get("exo_joint") is not None:
                raise ParameterError("the exo perturbation adds an exoskeleton to the plant; "
                                     "the nominal task has one already")
            options.update(exo_joint=self.exo_joint, exo_gain=self.exo_gain,
                           exo_delay=self.exo_delay)
        return options

    def to_json(self) -> dict[str, Any]:
        """The fields that matter for its kind."""
        keys = {"none": (), "pulse": ("force_n", "direction_deg", "start_s", "duration_s"),
                "mismatch": ("f_max_scale", "tendon_slack_scale", "segment_mass_scale"),
                "noise": ("noise_std", "seed"), "exo": ("exo_joint", "exo_gain", "exo_delay")}
        return {"kind": self.kind, **{k: getattr(self, k) for k in keys[self.kind]}}


NOMINAL = Perturbation()


def hand_pulse(force_n: float, direction_deg: float, start_s: float,
               duration_s: float = PULSE_DURATION_S) -> Perturbation:
    """A constant hand force of ``force_n`` [N] (0 or 0.5–25 N) in direction
    ``direction_deg`` [deg from forward, counter-clockwise] from ``start_s`` [s] for
    ``duration_s`` [s] (Sapounaki et al.: 100 ms)."""
    if force_n != 0.0:
        _check("pulse force", force_n, *PULSE_FORCE_RANGE_N, "N")
    _check("pulse direction", direction_deg, -360.0, 360.0, "deg")
    _check("pulse start", start_s, 0.0, 1e4, "s")
    _check("pulse duration", duration_s, 1e-3, 10.0, "s")
    return Perturbation("pulse", force_n=float(force_n), direction_deg=float(direction_deg),
                        start_s=float(start_s), duration_s=float(duration_s))


def mismatch(f_max_scale: float = 1.0, tendon_slack_scale: float = 1.0,
             segment_mass_scale: float = 1.0) -> Perturbation:
    """A plant whose muscles' maximum isometric force, tendon slack length and segment
    masses are the nominal ones times these factors (:data:`MISMATCH_RANGES`)."""
    values = {"f_max_scale": f_max_scale, "tendon_slack_scale": tendon_slack_scale,
              "segment_mass_scale": segment_mass_scale}
    for name, value in values.items():
        _check(name, value, *MISMATCH_RANGES[name])
    return Perturbation("mismatch", **{k: float(v) for k, v in values.items()})


def observation_noise(std: float, seed: int = 0) -> Perturbation:
    """Gaussian noise of standard deviation ``std`` (0 to :data:`MAX_NOISE_STD`) on every
    observation entry at every step, from ``numpy.random.default_rng(seed)``."""
    _check("noise std", std, 0.0, MAX_NOISE_STD)
    return Perturbation("noise", noise_std=float(std), seed=int(seed))


def exoskeleton(gain: float, delay: float, joint: str = "elbow") -> Perturbation:
    """An exoskeleton on the plant with gain [N m/rad] and delay [s] (a multiple of the
    control interval) that the controllers do not model."""
    _check("exo gain", gain, *EXO_GAIN_RANGE, "N m/rad")
    _check("exo delay", delay, *EXO_DELAY_RANGE, "s")
    return Perturbation("exo", exo_joint=joint, exo_gain=float(gain), exo_delay=float(delay))


def noise_of(perturbation: Perturbation, rows: int, n_obs: int, n_steps: int
             ) -> np.ndarray | None:
    """The observation noise of a run (n_steps, rows, n_obs), or None without noise."""
    if perturbation.kind != "noise" or perturbation.noise_std == 0.0:
        return None
    rng = np.random.default_rng(perturbation.seed)
    return rng.normal(0.0, perturbation.noise_std, (n_steps, rows, n_obs))


__all__ = ["EXO_DELAY_RANGE", "EXO_GAIN_RANGE", "KINDS", "MAX_NOISE_STD", "MISMATCH_RANGES",
           "NOMINAL", "PULSE_DIRECTIONS_DEG", "PULSE_DURATION_S", "PULSE_FORCE_RANGE_N",
           "Perturbation", "exoskeleton", "hand_pulse", "mismatch", "noise_of",
           "observation_noise"]
