"""Progress bars over sweep points and compare instances: tqdm's (on stderr) when tqdm is
installed (the ``rl`` extra brings it), otherwise a silent stand-in with the same methods."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any


class _Silent:
    """What the sweeps call on a bar, doing nothing."""

    def __init__(self, iterable: Iterable[Any] | None = None, **_: Any) -> None:
        self._iterable = iterable if iterable is not None else ()

    def __iter__(self) -> Iterator[Any]:
        return iter(self._iterable)

    def update(self, n: int = 1) -> None:
        """Advance (nothing to draw)."""

    def set_postfix(self, **_: Any) -> None:
        """Show figures (nothing to draw)."""

    def close(self) -> None:
        """Finish (nothing to draw)."""


def bar(iterable: Iterable[Any] | None = None, *, enabled: bool = True, **options: Any) -> Any:
    """A tqdm bar (``leave=False``) over ``iterable`` or for manual ``update()`` calls; a
    silent one when ``enabled`` is False or tqdm is missing."""
    if enabled:
        try:
            from tqdm import tqdm
        except ImportError:
            pass
        else:
            return tqdm(iterable, leave=False, **options)
    return _Silent(iterable)


__all__ = ["bar"]
