"""Adding Hill-type muscles to a model: activation and tendon states, forces, outputs."""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np
from scipy.optimize import brentq

from brachium.models.curves.base import Sym
from brachium.models.metabolics import alexander_power, umberger_power
from brachium.models.model import Model, ModelBuilder
from brachium.models.mtu import MuscleState, MuscleTendonUnit

#: bounds of the normalised tendon-force state [-]
TENDON_FORCE_BOUNDS = (0.0, 5.0)


def add_muscles(
    b: ModelBuilder,
    mtus: Sequence[MuscleTendonUnit],
    lengths: Sequence[Sym],
    velocities: Sequence[Sym],
    initial_lengths: Sequence[float],
    activation_dynamics: bool,
    body_mass: Sym | float,
) -> list[MuscleState]:
    """Declare each muscle's variables on ``b`` and return each muscle's :class:`MuscleState`.

    With activation dynamics, state ``a_<m>`` and control (excitation) ``u_<m>``; without,
    control ``a_<m>`` applied as activation. A compliant tendon adds state ``fT_<m>``
    (normalised tendon force), initialised in static equilibrium at zero activation at
    ``initial_lengths`` [m]. Outputs per muscle: ``force_``, ``activation_``, ``mtu_length_``,
    ``mtu_velocity_``, ``fibre_length_``, ``fibre_velocity_``, ``tendon_length_``,
    ``tendon_velocity_``, ``fibre_strain_``, ``tendon_strain_``, ``metabolic_power_`` (Alexander,
    W) and ``umberger_power_`` (W); totals ``metabolic_power`` and ``umberger_power`` in W/kg of
    body mass.
    """
    states = []
    alexander_total: Sym = 0
    umberger_total: Sym = 0
    for mtu, l_mtu, v_mtu, l0 in zip(mtus, lengths, velocities, initial_lengths, strict=True):
        m = mtu.muscle
        b.muscle(m.name)
        if activation_dynamics:
            a = b.state(f"a_{m.name}", 0.0, 1.0, 0.0, "activation")
            u = b.control(f"u_{m.name}", 0.0, 1.0, "excitation")
            b.set_rhs(f"a_{m.name}", mtu.family.activation_rate(u, a))
        else:
            a = b.control(f"a_{m.name}", 0.0, 1.0, "activation")
        if mtu.compliant:
            name = f"fT_{m.name}"
            f_t = b.state(name, *TENDON_FORCE_BOUNDS, mtu.static_tendon_force(0.0, l0),
                          "tendon_force")
            st = mtu.explicit(a, l_mtu, v_mtu, f_t)
            implicit = mtu.implicit(a, l_mtu, v_mtu, f_t, b.derivative_symbol(name))
            b.set_rhs(name, st.tendon_force_rate, residual=implicit.residual)
        else:
            st = mtu.rigid(a, l_mtu, v_mtu)
        states.append(st)
        alexander = alexander_power(m, a, st.fibre_velocity)
        active_force = m.f_max * a * st.fl * st.fv
        umberger = umberger_power(m, a, st.fibre_length, st.fibre_velocity, active_force, st.fl)
        alexander_total = alexander_total + alexander
        umberger_total = umberger_total + umberger
        b.outputs({
            f"force_{m.name}": st.force,
            f"activation_{m.name}": a,
            f"mtu_length_{m.name}": l_mtu,
            f"mtu_velocity_{m.name}": v_mtu,
            f"fibre_length_{m.name}": st.fibre_length,
            f"fibre_velocity_{m.name}": st.fibre_velocity,
            f"tendon_length_{m.name}": st.tendon_length,
            f"tendon_velocity_{m.name}": st.tendon_velocity,
            f"fibre_strain_{m.name}": (st.fibre_length - m.l_opt) / m.l_opt,
            f"tendon_strain_{m.name}": (st.tendon_length - m.l_slack) / m.l_slack,
            f"metabolic_power_{m.name}": alexander,
            f"umberger_power_{m.name}": umberger,
        })
    b.output("metabolic_power", alexander_total / body_mass)
    b.output("umberger_power", umberger_total / body_mass)
    return states


def moment_arms(length: Sym, q: Sym) -> Sym:
    """Moment arms ``-dL/dq`` [m] of an MTU length expression with respect to joint angles."""
    return -ca.jacobian(length, q)


def equilibrate_tendons(model: Model, x: np.ndarray, u: np.ndarray | None = None,
                        p: np.ndarray | None = None) -> np.ndarray:
    """``x`` with every tendon-force state ``fT_<m>`` set to isometric equilibrium.

    Each fT solves its row of the model's implicit residual with zero derivative (the fibre
    force equals the tendon force, fibre velocity zero), by Brent's method on [0, 5]; the other
    states are kept. Use it for a consistent start of a compliant-tendon model at a posture
    other than its default. ``u`` defaults to zero controls, ``p`` to the default parameters.
    """
    x = np.asarray(x, dtype=float).copy()
    u = np.zeros(model.nu) if u is None else np.asarray(u, dtype=float)
    p = model.p_default if p is None else np.asarray(p, dtype=float)
    zero = np.zeros(model.nx)
    for i in model.tendon_states:
        def residual(value: float, i: int = i) -> float:
            trial = x.copy()
            trial[i] = value
            return float(np.asarray(model.implicit(trial, zero, u, p)).ravel()[i])

        lo, hi = residual(0.0), residual(TENDON_FORCE_BOUNDS[1])
        if lo >= 0:
            x[i] = 0.0
        elif hi <= 0:
            x[i] = TENDON_FORCE_BOUNDS[1]
        else:
            x[i] = brentq(residual, 0.0, TENDON_FORCE_BOUNDS[1], xtol=1e-14)
    return x
