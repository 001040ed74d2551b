"""The one figure helper: figures without pyplot, saved atomically.

:func:`subplots` makes a :class:`matplotlib.figure.Figure` directly (matplotlib's documented
way for code that does not own the user's GUI: no global figure manager, no backend chosen at
import, so a notebook keeps its own backend); :func:`save` writes it as PNG through
:func:`brachium.atomic.write_file` with optional PNG text chunks (the run id) and returns the
path; :func:`png_bytes` returns the PNG for embedding (HTML reports).
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from brachium import atomic

#: resolution of every saved figure [dots per inch]
DPI = 110


def subplots(nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float] = (7.0, 3.5),
             **kwargs: Any) -> tuple[Figure, Any]:
    """A new Figure of ``figsize`` [inch] and its axes (``Figure.subplots`` keywords:
    ``sharex``, ``squeeze``, ``subplot_kw``, ...)."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **kwargs)


def png_bytes(fig: Figure, *, dpi: int = DPI, metadata: Mapping[str, str] | None = None
              ) -> bytes:
    """``fig`` rendered as PNG bytes (``metadata``: PNG text chunks), laid out tightly unless
    it has a layout engine of its own (``fig.set_layout_engine("constrained")``)."""
    if fig.get_layout_engine() is None:
        fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi, metadata=dict(metadata or {}))
    return buffer.getvalue()


def save(fig: Figure, path: str | Path, *, dpi: int = DPI,
         metadata: Mapping[str, str] | None = None) -> Path:
    """Write ``fig`` to ``path`` (PNG, parents created) atomically; return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_file(path, png_bytes(fig, dpi=dpi, metadata=metadata))
    return path


__all__ = ["DPI", "png_bytes", "save", "subplots"]
