"""What a run directory holds, so that a reader can check it before use.

:func:`write` records every file of a run with its size and SHA-256 in ``manifest.json``
(with the run id); :func:`verify` checks files against it and names the first that is missing
or damaged; :func:`check` raises that as a one-line :class:`~brachium.errors.RunFileError`.
A directory written before manifests existed has none and verifies as it is.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from brachium import atomic
from brachium.errors import RunFileError

MANIFEST = "manifest.json"


def digest(path: str | Path) -> str:
    """SHA-256 (hex) of the file at ``path``, read in 1 MiB blocks."""
    sha = hashlib.sha256()
    with Path(path).open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            sha.update(block)
    return sha.hexdigest()


def entries(root: str | Path, skip: Iterable[str] = ()) -> dict[str, dict[str, Any]]:
    """``{relative path: {"size": bytes, "sha256": hex}}`` of every file under ``root``
    (hidden files, the manifest itself and the names in ``skip`` left out)."""
    root = Path(root)
    skipped = {MANIFEST, *skip}
    out = {}
    for path in sorted(root.rglob("*")):
        rel = path.relative_to(root)
        if not path.is_file() or any(part.startswith(".") for part in rel.parts) or \
                str(rel) in skipped:
            continue
        out[str(rel)] = {"size": path.stat().st_size, "sha256": digest(path)}
    return out


def write(root: str | Path, run_id: str, skip: Iterable[str] = ()) -> Path:
    """Write ``root/manifest.json`` (atomically) for the files now under ``root``."""
    path = Path(root) / MANIFEST
    atomic.write_json(path, {"run_id": run_id, "files": entries(root, skip)})
    return path


def read(root: str | Path) -> dict[str, Any] | None:
    """The manifest of ``root``, or None if it has none; RunFileError if it is unreadable."""
    path = Path(root) / MANIFEST
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
        files = data["files"]
        if not isinstance(files, dict):
            raise TypeError("files is not an object")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise RunFileError(f"{path}: damaged manifest ({exc}); the run cannot be "
                           f"verified") from None
    return data


def verify(root: str | Path, names: Iterable[str] | None = None) -> list[str]:
    """Problems with the files ``names`` of ``root`` (default: every file the manifest
    lists), one line each: missing, size or checksum not the recorded one. Empty when all
    are intact, or when ``root`` has no manifest."""
    data = read(root)
    if data is None:
        return []
    files = data["files"]
    problems = []
    for name in (files if names is None else names):
        path = Path(root) / name
        record = files.get(name)
        if record is None:
            continue
        if not path.is_file():
            problems.append(f"{path}: missing (the manifest lists it)")
        elif path.stat().st_size != record.get("size"):
            problems.append(f"{path}: damaged ({path.stat().st_size} bytes, the manifest "
                            f"records {record.get('size')})")
        elif digest(path) != record.get("sha256"):
            problems.append(f"{path}: damaged (its SHA-256 is not the one the manifest "
                            f"records)")
    return problems


def check(root: str | Path, names: Iterable[str] | None = None) -> None:
    """Raise RunFileError naming the first missing or damaged file of :func:`verify`."""
    problems = verify(root, names)
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise RunFileError(problems[0] + more)


__all__ = ["MANIFEST", "check", "digest", "entries", "read", "verify", "write"]
