"""Symbolic muscle–arm models (CasADi): curves, muscle–tendon units and assembled systems."""

from __future__ import annotations

from brachium.models.arm import arm
from brachium.models.curves import FAMILIES, CurveFamily, curve_family
from brachium.models.elbow import elbow
from brachium.models.hopper import hopper
from brachium.models.model import Model, ModelBuilder
from brachium.models.mtu import MuscleTendonUnit
from brachium.models.muscle import MuscleParameters

MODELS = {"arm": arm, "elbow": elbow, "hopper": hopper}

__all__ = [
    "FAMILIES",
    "MODELS",
    "CurveFamily",
    "Model",
    "ModelBuilder",
    "MuscleParameters",
    "MuscleTendonUnit",
    "arm",
    "curve_family",
    "elbow",
    "hopper",
]
