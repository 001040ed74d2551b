"""RL against the optimum (placeholder while brachium.rl lands)."""

from __future__ import annotations

from typing import Any


def require_rl() -> Any:
    """The ``brachium.rl`` module, or NotImplementedError saying what is missing."""
    try:
        from brachium import rl
    except ImportError as exc:
        raise NotImplementedError("RL comparisons need brachium.rl (issue 12: environments, "
                                  "training, rollouts), which is not in this build") from exc
    return rl
