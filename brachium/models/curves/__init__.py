"""Muscle curve families: ``ko2018``, ``noorani2025``, ``degroote2016``."""

from __future__ import annotations

from brachium.errors import check_choice
from brachium.models.curves.base import CurveFamily
from brachium.models.curves.degroote2016 import DeGroote2016
from brachium.models.curves.ko2018 import Ko2018
from brachium.models.curves.noorani2025 import Noorani2025

FAMILIES: dict[str, type[CurveFamily]] = {
    cls.name: cls for cls in (Ko2018, Noorani2025, DeGroote2016)
}


def curve_family(name: str | CurveFamily) -> CurveFamily:
    """Return the curve family called ``name`` (or ``name`` itself if it is already one)."""
    if isinstance(name, CurveFamily):
        return name
    return FAMILIES[check_choice("curve family", name, FAMILIES)]()


__all__ = ["FAMILIES", "CurveFamily", "DeGroote2016", "Ko2018", "Noorani2025", "curve_family"]
