"""The single-muscle hopper of Ko et al. 2018 (after the course "virtual hopper";
docs/models.md)."""

from __future__ import annotations

from brachium.errors import check_positive
from brachium.models.curves import CurveFamily, curve_family
from brachium.models.model import Model, ModelBuilder, recorded
from brachium.models.mtu import MuscleTendonUnit
from brachium.models.muscle import MuscleParameters
from brachium.models.musculature import add_muscles
from brachium.models.stepping import RK4_MAX_STEP_RIGID, compliant_max_step

#: L0 0.055 m, Fmax 6000 N, |Vmax| 0.45 m/s, tendon slack 0.237 m, kT 1.8e5 N/m
HOPPER_MUSCLE = MuscleParameters("M", 6000.0, 0.055, 0.237, 0.45, 1.8e5)
#: MTU length at x = 0 [m] and lever ratio (effective mechanical advantage) [-]
MTU_LENGTH_AT_ZERO = 0.292
LEVER = 0.33


@recorded
def hopper(
    *,
    curves: str | CurveFamily = "ko2018",
    tendon: str = "compliant",
    activation_dynamics: bool = True,
    mass: float = 35.0,
    lever: float = LEVER,
    gravity: float = 9.81,
) -> Model:
    """The hopper of Ko et al. 2018, always in stance: ``m x'' = lever F - m g``,
    ``L_MTU = 0.292 - lever x``.

    Args:
        curves: curve family (the paper's is ``ko2018``).
        tendon: ``compliant`` (the paper's) or ``rigid``.
        activation_dynamics: Zajac activation from the excitation ``u_M`` (the paper's).
        mass: body mass [kg].
        lever: effective mechanical advantage [-].
        gravity: default of parameter ``gravity`` [m/s²].

    States ``height`` [m], ``velocity`` [m/s], then ``a_M`` and ``fT_M``. Initial state:
    x = 0.05 m at rest, as in the Simulink model, but with the tendon force in static
    equilibrium at zero activation (fibre 0.0374 m), not the Simulink model's fibre length of
    0.05 m, which is not an equilibrium.
    """
    check_positive("mass", mass, "kg")
    check_positive("lever", lever)
    family = curve_family(curves)
    b = ModelBuilder("hopper")
    x = b.state("height", -0.3, 0.3, 0.05, "coordinate")
    v = b.state("velocity", -5.0, 5.0, 0.0, "speed")
    g = b.parameter("gravity", gravity)
    l_mtu = MTU_LENGTH_AT_ZERO - lever * x
    mtu = MuscleTendonUnit(HOPPER_MUSCLE, family, tendon)
    l_initial = MTU_LENGTH_AT_ZERO - lever * 0.05
    (st,) = add_muscles(b, [mtu], [l_mtu], [-lever * v], [l_initial], activation_dynamics,
                        mass)
    b.set_rhs("height", v)
    b.set_rhs("velocity", lever * st.force / mass - g)
    b.outputs({
        "height": x, "force": st.force, "mtu_length": l_mtu,
        "fibre_length": st.fibre_length, "tendon_length": st.tendon_length,
    })
    return b.build({"model": "hopper", "curves": family.name, "tendon": tendon,
                    "activation_dynamics": activation_dynamics, "mass": mass, "lever": lever,
                    "rk4_max_step": compliant_max_step("hopper", family.name)
                    if tendon == "compliant" else RK4_MAX_STEP_RIGID})
