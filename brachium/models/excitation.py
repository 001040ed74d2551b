"""Excitation waveforms: square waves (Ko et al. 2018, section V), the hopper's pulse train,
arrays and callables, all turned into a function ``t [s] -> (len(t), n_controls)``."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from brachium.errors import ParameterError, check_choice, check_positive

Waveform = Callable[[np.ndarray], np.ndarray]


def _vector(name: str, value: float | Sequence[float], n: int) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy() if np.ndim(value) == 0 \
        else np.asarray(value, dtype=float)
    if arr.shape != (n,):
        raise ParameterError(f"{name} must have {n} entries (one per muscle), got {arr.shape}")
    return arr


@dataclass(frozen=True)
class SquareWave:
    """Periodic square waves, one per control.

    Control i is ``peak[i]`` while ``((t f - delay[i]) mod 1) < duty[i]`` and ``background[i]``
    otherwise: ``frequency`` f [Hz], ``duty`` and ``delay`` as fractions of the period.
    """

    peak: Sequence[float]
    background: Sequence[float] | float = 0.0
    duty: Sequence[float] | float = 0.5
    delay: Sequence[float] | float = 0.0
    frequency: float = 3.0

    def __post_init__(self) -> None:
        check_positive("frequency", self.frequency, "Hz")
        n = len(self.peak)
        for name in ("peak", "background", "duty", "delay"):
            arr = _vector(name, getattr(self, name), n)
            if name != "delay" and (np.any(arr < 0) or np.any(arr > 1)):
                raise ParameterError(f"{name} must lie in [0, 1], got {arr.tolist()}")

    @property
    def size(self) -> int:
        """Number of controls."""
        return len(self.peak)

    def __call__(self, t: np.ndarray) -> np.ndarray:
        n = self.size
        peak, background = _vector("peak", self.peak, n), _vector("background", self.background, n)
        duty, delay = _vector("duty", self.duty, n), _vector("delay", self.delay, n)
        phase = np.mod(np.asarray(t, dtype=float)[:, None] * self.frequency - delay, 1.0)
        return np.where(phase < duty, peak, background)


#: Ko et al. 2018, section V cases (order AD, PD, BB, TB; activations; 3 Hz, duty 0.5).
CASES: Mapping[str, SquareWave] = {
    "fig4": SquareWave(peak=[0, 0, 1, 0.8], background=[0, 0, 0.5, 0], delay=[0, 0, 0, 0.5]),
    "fig5": SquareWave(peak=[1, 1, 0, 0], background=[0, 0, 0.5, 0], delay=[0.5, 0, 0, 0]),
    "fig6": SquareWave(peak=[1, 1, 1, 0.5], delay=[0.5, 0, 0.3, 0.7]),
    "fig7": SquareWave(peak=[1, 1, 1, 0.5], delay=[0.5, 0, 0.6, 0.1]),
    # the hopper: a 0/1 pulse train at 2.5 Hz, 10 % duty, first pulse at t = 0.1 s
    "hop": SquareWave(peak=[1.0], duty=0.1, delay=0.25, frequency=2.5),
}


def case(name: str) -> SquareWave:
    """The named excitation case (``fig4``..``fig7`` for the arm, ``hop`` for the hopper)."""
    return CASES[check_choice("excitation case", name, CASES)]


def as_waveform(
    spec: SquareWave | Waveform | np.ndarray | Sequence[float] | str | None, n_controls: int,
    dt: float,
) -> Waveform:
    """Turn an excitation specification into ``t -> (len(t), n_controls)``.

    ``spec`` may be a case name, a :class:`SquareWave`, a callable of time, a constant vector, or
    an array of shape (n_steps, n_controls) sampled every ``dt`` from t = 0 (held past its end).
    ``None`` means all zero.
    """
    if spec is None:
        return lambda t: np.zeros((len(t), n_controls))
    if isinstance(spec, str):
        spec = case(spec)
    if isinstance(spec, SquareWave):
        if spec.size != n_controls:
            raise ParameterError(
                f"excitation has {spec.size} channels but the model has {n_controls} controls"
            )
        return spec
    if callable(spec):
        def checked(t: np.ndarray) -> np.ndarray:
            values = np.asarray(spec(t), dtype=float).reshape(len(t), -1)
            if values.shape[1] != n_controls:
                raise ParameterError(
                    f"excitation callable returned {values.shape[1]} columns, "
                    f"the model has {n_controls} controls"
                )
            return values
        return checked
    arr = np.asarray(spec, dtype=float)
    if arr.ndim == 1:
        constant = _vector("excitation", arr, n_controls)
        return lambda t: np.tile(constant, (len(t), 1))
    if arr.ndim != 2 or arr.shape[1] != n_controls:
        raise ParameterError(
            f"excitation array must have shape (n_steps, {n_controls}), got {arr.shape}"
        )

    def sampled(t: np.ndarray) -> np.ndarray:
        index = np.clip(np.floor(np.asarray(t) / dt + 1e-9).astype(int), 0, len(arr) - 1)
        return arr[index]

    return sampled
