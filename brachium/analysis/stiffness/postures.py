"""The postures of the protocol (Sapounaki et al., Table II) and the parser of posture
specifications."""

from __future__ import annotations

from collections.abc import Iterable

from brachium.errors import ParameterError, check_range, unknown_option

#: (shoulder, elbow) [deg] of the paper's Table II; Initial's shoulder angle is our choice.
INITIAL_SHOULDER_DEG = 75.0
POSTURES_DEG: dict[str, tuple[float, float]] = {
    "extended": (69.0, 22.0),
    "eating": (82.0, 129.0),
    "literature": (75.0, 93.0),
    "initial": (INITIAL_SHOULDER_DEG, 87.0),
}
#: angle range accepted for custom postures [deg]
ANGLE_RANGE_DEG = (-180.0, 180.0)


def parse_postures(specs: str | Iterable[str]) -> dict[str, tuple[float, float]]:
    """Posture names or ``"θ1,θ2"`` [deg] (one string with ``;``-separated entries, or a list)
    to ``{label: (shoulder_deg, elbow_deg)}``.

    Named postures may also be given as a comma list (``"literature,eating"``). Empty items
    (``"literature,,eating"``) are refused.
    """
    if isinstance(specs, str):
        specs = [specs]
    out: dict[str, tuple[float, float]] = {}
    for spec in specs:
        for part in str(spec).split(";"):
            part = part.strip()
            if not part:
                continue
            items = [p.strip() for p in part.split(",")]
            if not all(items):
                raise ParameterError(f"empty item in posture list {part!r}")
            if all(_is_number(p) for p in items):
                if len(items) != 2:
                    raise ParameterError(
                        f"a custom posture needs two angles 'shoulder,elbow' in degrees, "
                        f"got {part!r}"
                    )
                th = tuple(check_range(f"posture angle {n}", float(v), *ANGLE_RANGE_DEG, "deg")
                           for n, v in zip(("shoulder", "elbow"), items, strict=True))
                out[f"custom_{th[0]:g}_{th[1]:g}"] = (th[0], th[1])
                continue
            for name in items:
                if _is_number(name):
                    raise ParameterError(
                        f"cannot mix posture names and angles in {part!r}; give a custom "
                        f"posture as its own 'shoulder,elbow' entry"
                    )
                key = name.lower()
                if key not in POSTURES_DEG:
                    raise unknown_option("posture", name,
                                         [*POSTURES_DEG, "'shoulder,elbow' in degrees"])
                out[key] = POSTURES_DEG[key]
    if not out:
        raise ParameterError("no posture given")
    return out


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
