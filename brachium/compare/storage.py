"""Files of resumable runs, each written atomically (:mod:`brachium.atomic`: a temporary file
in the target's directory moved into place with :func:`os.replace`), so a reader, or a rerun
after a crash or Ctrl-C, sees the complete old file, the complete new one, or none; and JSON
that stays strict (NaN written as null)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from brachium import atomic
from brachium.atomic import jsonable
from brachium.trajectory import Trajectory


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (temporary file + ``os.replace``)."""
    return write_bytes(path, text.encode("utf-8"))


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`brachium.atomic.write_file`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_file(path, data)
    return path


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented strict JSON (NaN as null) atomically."""
    return write_text(path, json.dumps(jsonable(data), indent=2) + "\n")


def read_json(path: str | Path) -> Any:
    """The JSON document at ``path``."""
    return json.loads(Path(path).read_text())


def save_trajectory(traj: Trajectory, stem: str | Path) -> Path:
    """Save ``traj`` as ``<stem>.npz`` + ``<stem>.json``, each file atomically and the
    ``.json`` last (:meth:`Trajectory.save`): a Trajectory whose ``.json`` exists is complete."""
    stem = Path(stem)
    traj.save(stem)
    return stem


__all__ = ["jsonable", "read_json", "save_trajectory", "write_bytes", "write_json",
           "write_text"]
