"""Atomic file and directory replacement (POSIX): a reader sees the old content or the new one.

- :func:`write_file`: write through a temporary file in the target's directory, ``fsync``, then
  ``os.replace`` over the target; the temporary file is removed on any failure (an exception or
  a ``KeyboardInterrupt`` in the middle).
- :func:`write_json`: the one JSON writer: :func:`jsonable` (numpy values to plain JSON, NaN
  and infinities to null), then :func:`write_file`.
- :func:`replace_directory`: put a finished directory at a target path, swapping the two with
  Linux ``renameat2(RENAME_EXCHANGE)`` where the kernel and file system offer it, else two
  renames (the old one out of the way, the new one in) with the old content deleted after.

Used by :meth:`brachium.trajectory.Trajectory.save` and by the run-directory writer
(:mod:`brachium.runs`).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import hashlib
import json
import math
import os
import shutil
import sys
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def write_file(path: str | Path, write: Callable[[BinaryIO], object] | bytes) -> str:
    """Write ``path`` atomically; ``write`` is the bytes, or a callable writing to a binary
    file. Returns the SHA-256 (hex) of what was written."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            if isinstance(write, bytes):
                f.write(write)
            else:
                write(f)
            f.flush()
            os.fsync(f.fileno())
        digest = hashlib.sha256(Path(tmp).read_bytes()).hexdigest()
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return digest


def jsonable(value: Any) -> Any:
    """``value`` with numpy scalars and arrays converted (recursively) to plain JSON types and
    non-finite floats to None (JSON has no NaN); mapping keys become strings; paths become
    strings."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        return jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def write_json(path: str | Path, data: Any) -> str:
    """Write ``data`` as indented JSON (through :func:`jsonable`) atomically; return the
    SHA-256 of the bytes written."""
    return write_file(path, (json.dumps(jsonable(data), indent=2) + "\n").encode())


def package_version(name: str) -> str:
    """The installed version of distribution ``name`` (``importlib.metadata``), or
    ``"0+unknown"`` where it is not installed (a source tree on ``sys.path``)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return "0+unknown"


def exchange(a: str | Path, b: str | Path) -> bool:
    """Swap two existing paths in one step (Linux ``renameat2(RENAME_EXCHANGE)``); False if
    the platform or the file system does not offer it (nothing is changed then)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    return fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0


def replace_directory(new: str | Path, target: str | Path) -> None:
    """Put directory ``new`` at ``target`` (same file system), replacing whatever directory is
    there; ``new`` is gone afterwards."""
    new, target = Path(new), Path(target)
    if not target.exists():
        os.rename(new, target)
        return
    if exchange(new, target):  # target now holds the new content, `new` the old one
        shutil.rmtree(new, ignore_errors=True)
        return
    old = new.with_name(new.name + ".old")
    os.rename(target, old)
    os.rename(new, target)
    shutil.rmtree(old, ignore_errors=True)
