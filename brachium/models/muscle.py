"""Muscle parameters shared by every curve family and muscle–tendon formulation."""

from __future__ import annotations

from dataclasses import dataclass

from brachium.errors import ParameterError, check_positive


@dataclass(frozen=True)
class MuscleParameters:
    """Parameters of one Hill-type muscle–tendon unit (no pennation).

    Attributes:
        name: short name used in state, control and output names (``BB``, ``BIC`` ...).
        f_max: maximum isometric force [N].
        l_opt: optimal fibre length [m].
        l_slack: tendon slack length [m].
        v_max: maximum shortening velocity of the fibre, a positive number [m/s].
        k_tendon: linear-region tendon stiffness [N/m]; used by the ``ko2018`` tendon curve
            (Lichtwark & Wilson 2008 form) only. The other families use a normalised tendon curve.
    """

    name: str
    f_max: float
    l_opt: float
    l_slack: float
    v_max: float
    k_tendon: float = 1.8e5

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ParameterError(f"muscle name must be an identifier, got {self.name!r}")
        check_positive(f"{self.name}.f_max", self.f_max, "N")
        check_positive(f"{self.name}.l_opt", self.l_opt, "m")
        check_positive(f"{self.name}.l_slack", self.l_slack, "m")
        check_positive(f"{self.name}.v_max", self.v_max, "m/s")
        check_positive(f"{self.name}.k_tendon", self.k_tendon, "N/m")


def scaled_muscles(muscles: tuple[MuscleParameters, ...], f_max_scale: float = 1.0,
                   tendon_slack_scale: float = 1.0) -> tuple[MuscleParameters, ...]:
    """``muscles`` with every maximum isometric force times ``f_max_scale`` and every tendon
    slack length times ``tendon_slack_scale`` (both > 0): a plant that differs from the
    nominal model (the robustness suite's model mismatch)."""
    import dataclasses

    from brachium.errors import check_positive

    check_positive("f_max_scale", f_max_scale)
    check_positive("tendon_slack_scale", tendon_slack_scale)
    if f_max_scale == 1.0 and tendon_slack_scale == 1.0:
        return tuple(muscles)
    return tuple(dataclasses.replace(m, f_max=m.f_max * f_max_scale,
                                     l_slack=m.l_slack * tendon_slack_scale) for m in muscles)
