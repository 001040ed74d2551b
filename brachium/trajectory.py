"""The ``Trajectory``: the one currency of brachium.

A time grid with named state, control and output arrays plus metadata. OCP solutions, forward
simulations and RL rollouts are all Trajectories. Saved as ``<stem>.npz`` (arrays, no pickle) and
``<stem>.json`` (names and metadata).
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from brachium import atomic
from brachium.errors import ParameterError, TrajectoryFileError, unknown_option

FORMAT_VERSION = 1
#: name of the 0-d array holding ``metadata["run_id"]`` in the ``.npz`` (when there is one)
RUN_ID_KEY = "__run_id__"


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
        """Write ``<stem>.npz`` and ``<stem>.json`` atomically; return both paths.

        The suffixes are appended (``save("d/run.v2")`` writes ``d/run.v2.npz``); a ``stem``
        that already ends in ``.npz`` or ``.json`` has it replaced. Each file is written to a
        temporary file beside it and renamed over the target (``os.replace``), so a reader sees
        the old file or the new one, never a truncated one. A ``run_id`` in the metadata is also
        stored in the ``.npz`` (array ``__run_id__``). The ``.json`` is written last and
        records the SHA-256 and sample count of the ``.npz``, so :meth:`load` detects a pair
        mixed from two saves.
        """
        npz, js = _paths(stem)
        npz.parent.mkdir(parents=True, exist_ok=True)
        arrays = {name: self[name] for name in self.names}
        if "run_id" in self.metadata:  # the .npz carries the run id too
            arrays[RUN_ID_KEY] = np.array(str(self.metadata["run_id"]))
        digest = atomic.write_file(npz, lambda f: np.savez_compressed(f, **arrays))
        meta = {
            "format_version": FORMAT_VERSION,
            "complete": self.complete,
            "states": list(self.state_names),
            "controls": list(self.control_names),
            "outputs": list(self.output_names),
            "n_samples": len(self.t),
            "npz_sha256": digest,
            "metadata": atomic.jsonable(self.metadata),
        }
        text = json.dumps(meta, indent=2).encode()
        atomic.write_file(js, text)
        return npz, js

    @classmethod
    def load(cls, stem: str | Path) -> Trajectory:
        """Read a Trajectory written by :meth:`save` (``stem`` with or without suffix).

        Raises:
            TrajectoryFileError: a file is missing or damaged, the format version is unknown,
                the ``.npz`` does not match its ``.json`` (checksum, names or sample count).
                The message names the file.
        """
        npz, js = _paths(stem)
        meta = _read_meta(js)
        try:
            raw = npz.read_bytes()
        except OSError as exc:
            raise TrajectoryFileError(f"{npz}: cannot read ({exc.strerror or exc})") from None
        expected = meta.get("npz_sha256")
        if expected is not None and hashlib.sha256(raw).hexdigest() != expected:
            raise TrajectoryFileError(
                f"{npz} does not match {js.name} (SHA-256 differs): damaged, or the two files "
                f"come from different saves")
        n = meta["n_samples"]
        try:
            with np.load(io.BytesIO(raw), allow_pickle=False) as data:
                arrays = {name: np.array(data[name]) for name in data.files}
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
            raise TrajectoryFileError(f"{npz}: not a readable .npz file ({exc})") from None
        names = ["t", *meta["states"], *meta["controls"], *meta["outputs"]]
        missing = [name for name in names if name not in arrays]
        if missing:
            raise TrajectoryFileError(f"{npz} lacks the arrays {missing} that {js.name} lists")
        wrong = {name: arrays[name].shape for name in names if arrays[name].shape != (n,)}
        if wrong:
            raise TrajectoryFileError(
                f"{npz}: {js.name} says {n} samples, but arrays have shapes {wrong}")

        def block(group: list[str]) -> np.ndarray:
            if not group:
                return np.zeros((n, 0))
            return np.column_stack([arrays[name] for name in group]).astype(float)

        try:
            return cls(
                t=arrays["t"].astype(float), x=block(meta["states"]), u=block(meta["controls"]),
                y=block(meta["outputs"]), state_names=tuple(meta["states"]),
                control_names=tuple(meta["controls"]), output_names=tuple(meta["outputs"]),
                metadata=meta.get("metadata", {}), complete=bool(meta.get("complete", True)),
            )
        except (ParameterError, ValueError, TypeError) as exc:
            raise TrajectoryFileError(f"{npz}: {exc}") from None


def _paths(stem: str | Path) -> tuple[Path, Path]:
    """``(<stem>.npz, <stem>.json)``; a ``.npz``/``.json`` suffix of ``stem`` is replaced."""
    stem = Path(stem)
    if stem.suffix in (".npz", ".json"):
        stem = stem.with_suffix("")
    return stem.parent / (stem.name + ".npz"), stem.parent / (stem.name + ".json")


def _read_meta(js: Path) -> dict[str, Any]:
    """The checked ``.json`` of a saved Trajectory."""
    try:
        meta = json.loads(js.read_text())
    except FileNotFoundError:
        raise TrajectoryFileError(f"{js}: no such file (a Trajectory is saved as "
                                  f"<stem>.npz + <stem>.json)") from None
    except OSError as exc:
        raise TrajectoryFileError(f"{js}: cannot read ({exc.strerror or exc})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise TrajectoryFileError(f"{js}: not valid JSON, damaged? ({exc})") from None
    if not isinstance(meta, dict):
        raise TrajectoryFileError(f"{js}: not a Trajectory description (a JSON object)")
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        raise TrajectoryFileError(
            f"{js}: unknown format_version {version!r}; this brachium reads version "
            f"{FORMAT_VERSION}")
    for key, kind in (("states", list), ("controls", list), ("outputs", list),
                      ("n_samples", int)):
        if not isinstance(meta.get(key), kind) or isinstance(meta.get(key), bool):
            raise TrajectoryFileError(f"{js}: {key!r} missing or not a {kind.__name__}")
    if meta["n_samples"] < 0:
        raise TrajectoryFileError(f"{js}: n_samples must be >= 0, got {meta['n_samples']}")
    return meta


