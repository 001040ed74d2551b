"""Where the stiffness experiment finds joint angles, velocities, hand force and hand position
in a model's vectors."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from brachium.errors import ParameterError
from brachium.models.model import Model


@dataclass(frozen=True)
class Layout:
    """Indices into x (``q``, ``qd``, ``other``), p (``force``) and y (``hand``, ``limit``)."""

    q: tuple[int, ...]
    qd: tuple[int, ...]
    other: tuple[int, ...]
    force: tuple[int, ...]
    hand: tuple[int, ...]
    limit: tuple[int, ...]


def layout(model: Model) -> Layout:
    """The :class:`Layout` of a two-joint arm with ``hand_force_x/y`` and ``hand_x/y``."""
    q, qd = list(model.coordinates), list(model.speeds)
    if len(model.joints) != 2 or len(q) != 2 or len(qd) != 2:
        raise ParameterError(
            f"the stiffness experiment needs a two-joint arm; model {model.name!r} has the "
            f"joints {list(model.joints)}"
        )
    other = [i for i in range(model.nx) if i not in q and i not in qd]
    force = [model.parameter_index("hand_force_x"), model.parameter_index("hand_force_y")]
    hand = [model.output_index("hand_x"), model.output_index("hand_y")]
    limit = [i for i, n in enumerate(model.outputs) if n.startswith("tau_limit_")]
    return Layout(*(tuple(v) for v in (q, qd, other, force, hand, limit)))


def parameters(model: Model, values: dict[str, float] | None) -> np.ndarray:
    """The parameter vector with ``values`` set; refuses non-finite values, naming them."""
    p = model.parameter_vector(values)
    bad = [n for n, v in zip(model.parameters, p, strict=True) if not np.isfinite(v)]
    if bad:
        raise ParameterError(f"parameters {bad} must be finite, got "
                             f"{[float(p[model.parameter_index(n)]) for n in bad]}")
    return p
