"""The ``Trajectory``: the one currency of brachium.

A time grid with named state, control and output arrays plus metadata. OCP solutions, forward
simulations and RL rollouts are all Trajectories. Saved as ``<stem>.npz`` (arrays, no pickle) and
``<stem>.json`` (names and metadata).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from brachium.errors import ParameterError, unknown_option

FORMAT_VERSION = 1


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Arrays on a time grid ``t`` [s] (length N).

    ``x`` is (N, nx); ``u`` is (N, nu), the control applied from ``t[k]`` to ``t[k+1]`` (its last
    row repeats the one before); ``y`` is (N, ny), the outputs at each time. ``metadata`` holds
    model options, parameters and provenance, and ``complete`` is False for a run that stopped
    early (the arrays then hold what was computed).
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    y: np.ndarray
    state_names: tuple[str, ...]
    control_names: tuple[str, ...]
    output_names: tuple[str, ...]
    metadata: Mapping[str, Any] = field(default_factory=dict)
    complete: bool = True

    def __post_init__(self) -> None:
        n = len(self.t)
        for label, arr, names in (("x", self.x, self.state_names),
                                  ("u", self.u, self.control_names),
                                  ("y", self.y, self.output_names)):
            if arr.shape != (n, len(names)):
                raise ParameterError(
                    f"Trajectory.{label} must have shape ({n}, {len(names)}), got {arr.shape}"
                )

    @property
    def names(self) -> tuple[str, ...]:
        """Every array name: ``t``, the states, controls and outputs."""
        return ("t", *self.state_names, *self.control_names, *self.output_names)

    def __getitem__(self, name: str) -> np.ndarray:
        """The array called ``name`` (``t``, a state, control or output)."""
        if name == "t":
            return self.t
        for arr, names in ((self.x, self.state_names), (self.u, self.control_names),
                           (self.y, self.output_names)):
            if name in names:
                return arr[:, names.index(name)]
        raise unknown_option("trajectory array", name, self.names)

    def __contains__(self, name: object) -> bool:
        return name in self.names

    def __len__(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        """t[-1] - t[0] [s]."""
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    def save(self, stem: str | Path) -> tuple[Path, Path]:
        """Write ``<stem>.npz`` and ``<stem>.json``; return both paths."""
        stem = Path(stem)
        stem.parent.mkdir(parents=True, exist_ok=True)
        arrays = {name: self[name] for name in self.names}
        npz = stem.with_suffix(".npz")
        np.savez_compressed(npz, **arrays)
        meta = {
            "format_version": FORMAT_VERSION,
            "complete": self.complete,
            "states": list(self.state_names),
            "controls": list(self.control_names),
            "outputs": list(self.output_names),
            "n_samples": len(self.t),
            "metadata": _jsonable(self.metadata),
        }
        js = stem.with_suffix(".json")
        js.write_text(json.dumps(meta, indent=2))
        return npz, js

    @classmethod
    def load(cls, stem: str | Path) -> Trajectory:
        """Read a Trajectory written by :meth:`save` (``stem`` with or without suffix)."""
        stem = Path(stem)
        if stem.suffix in (".npz", ".json"):
            stem = stem.with_suffix("")
        meta = json.loads(stem.with_suffix(".json").read_text())
        with np.load(stem.with_suffix(".npz"), allow_pickle=False) as data:
            def block(names: list[str]) -> np.ndarray:
                if not names:
                    return np.zeros((len(data["t"]), 0))
                return np.column_stack([data[n] for n in names])
            return cls(
                t=np.array(data["t"]),
                x=block(meta["states"]),
                u=block(meta["controls"]),
                y=block(meta["outputs"]),
                state_names=tuple(meta["states"]),
                control_names=tuple(meta["controls"]),
                output_names=tuple(meta["outputs"]),
                metadata=meta.get("metadata", {}),
                complete=bool(meta.get("complete", True)),
            )


def _jsonable(value: Any) -> Any:
    """Convert numpy scalars and arrays (recursively) to plain JSON types."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value
