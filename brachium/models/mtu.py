"""Muscle–tendon units: rigid tendon, and compliant tendon in explicit and implicit form.

No pennation (none of the papers' models has any). With ``l`` the normalised fibre length,
``v`` the normalised fibre velocity (lengthening positive) and ``a`` the activation:

- fibre force ``F_M = F_max (a fl(l) fv(v) + fp(l))`` (Hill 1938; Zajac 1989);
- **rigid** tendon: ``l_T = l_slack``, ``l_M = L_MTU - l_slack``, ``v_M = dL_MTU/dt``;
- **compliant** tendon, state ``f_T = F_T / F_max`` (De Groote et al. 2016):
  ``l_T = l_T(f_T)`` from the family's tendon curve, ``l_M = L_MTU - l_T``;
  the fibre carries, beside ``a fl fv + fp``, a small velocity-dependent parallel element
  ``ε (fv(v) - 1)`` with ``ε = 0.001`` (zero when isometric, monotone in v; near v = 0 a damping
  of 0.001 fv'(0) = 0.0025 F_max per v_max for the De Groote curve). It removes the singularity
  of the explicit form at zero activation, where ``a fl fv`` vanishes for every velocity, and is
  small enough to leave the hopper of Ko et al. 2018 and OpenSim's compliant muscle as they are
  (the former 0.05 cost the hopper 17 % of its peak force; docs/models.md §4.2). It makes the
  explicit form stiff where ``a fl`` is small: :mod:`brachium.models.stepping` picks RK4
  substeps for it;
  - *explicit*: the equilibrium ``f_T = a fl fv + fp + ε (fv - 1)`` solved for ``fv`` in closed
    form, ``fv = (f_T - fp + ε) / (a fl + ε)``, clamped into the curve's invertible range and
    inverted, ``v_M = v_max fv^-1(fv)``; then ``df_T/dt = (dL_MTU/dt - v_M) / (dl_T/df_T)``;
  - *implicit*: ``df_T/dt`` is given, ``v_M = dL_MTU/dt - (dl_T/df_T) df_T/dt``, and the residual
    ``f_T - (a fl fv + fp + ε (fv - 1))`` must vanish. Both forms are one model: they agree
    wherever the clamp is inactive.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import final

import casadi as ca
from scipy.optimize import brentq

from brachium.errors import ParameterError, check_choice
from brachium.models.curves import CurveFamily
from brachium.models.curves.base import Sym, clamp
from brachium.models.muscle import MuscleParameters

TENDON_MODELS = ("rigid", "compliant")
#: strength of the parallel velocity element of the compliant fibre [-] (was 0.05)
FIBRE_DAMPING = 0.001
#: the explicit form never asks for more than this force–velocity multiplier [-]
FV_CLAMP_HIGH = 1.8


@dataclass(frozen=True)
class MuscleState:
    """Everything one muscle–tendon unit computes at one instant (CasADi expressions).

    Lengths in m, velocities in m/s (lengthening positive), forces in N.
    """

    force: Sym
    fibre_length: Sym
    fibre_velocity: Sym
    tendon_length: Sym
    tendon_velocity: Sym
    fl: Sym
    fv: Sym
    fp: Sym
    #: d f_T / dt for the compliant explicit form, else None [1/s]
    tendon_force_rate: Sym | None = None
    #: force-equilibrium residual of the implicit form (normalised), else None [-]
    residual: Sym | None = None


@final
@dataclass(frozen=True)
class MuscleTendonUnit:
    """One muscle–tendon unit: parameters, a curve family and a tendon model."""

    muscle: MuscleParameters
    family: CurveFamily
    tendon: str = "rigid"
    #: False drops the passive fibre force ``fp`` (a model whose passive elasticity is lumped
    #: into a joint torque instead, :mod:`brachium.models.passive`)
    passive: bool = True
    #: linear fibre damping β [-]: the fibre force gains ``β F_max v_M / v_max`` (OpenSim's
    #: ``DeGrooteFregly2016Muscle`` property ``fiber_damping``); rigid tendon only
    damping: float = 0.0

    def __post_init__(self) -> None:
        check_choice("tendon model", self.tendon, TENDON_MODELS)
        if not (self.damping >= 0 and self.damping < float("inf")):
            raise ParameterError(f"fibre damping must be finite and >= 0, got {self.damping}")
        if self.damping > 0 and self.compliant:
            raise ParameterError(
                f"fibre damping {self.damping} is implemented for rigid tendons only (the "
                "compliant forms carry their own parallel element, FIBRE_DAMPING); use "
                "tendon='rigid' or damping=0")

    @property
    def compliant(self) -> bool:
        """True for a compliant tendon, which carries the state ``fT_<name>``."""
        return self.tendon == "compliant"

    def _tendon_curve(self) -> tuple[ca.Function, ca.Function]:
        f = ca.SX.sym("f")
        lt = self.family.tendon_length(f, self.muscle)
        return (
            ca.Function("lt", [f], [lt]),
            ca.Function("dlt_df", [f], [ca.jacobian(lt, f)]),
        )

    def _fibre_force(self, a: Sym, lm: Sym, vm: Sym) -> tuple[Sym, Sym, Sym, Sym]:
        m = self.muscle
        l_norm = lm * (1.0 / m.l_opt)
        fl = self.family.active_force_length(l_norm)
        fv = self.family.force_velocity(vm * (1.0 / m.v_max))
        fp = self._passive(l_norm)
        force = a * fl * fv + fp
        if self.damping > 0:  # (no term at all without damping: the expressions stay as they were)
            force = force + self.damping * vm * (1.0 / m.v_max)
        return m.f_max * force, fl, fv, fp

    def _passive(self, l_norm: Sym) -> Sym:
        """Normalised passive fibre force [-] (zero when ``passive`` is False)."""
        fp = self.family.passive_force_length(l_norm)
        return fp if self.passive else 0.0 * fp

    def rigid(self, a: Sym, l_mtu: Sym, v_mtu: Sym) -> MuscleState:
        """Rigid tendon: the fibre takes all of the MTU's length change."""
        lm = l_mtu - self.muscle.l_slack
        force, fl, fv, fp = self._fibre_force(a, lm, v_mtu)
        return MuscleState(force, lm, v_mtu, self.muscle.l_slack + 0 * lm, 0 * lm, fl, fv, fp)

    def explicit(self, a: Sym, l_mtu: Sym, v_mtu: Sym, f_t: Sym) -> MuscleState:
        """Compliant tendon, explicit form: returns ``df_T/dt`` in ``tendon_force_rate``."""
        m = self.muscle
        lt_fun, dlt_fun = self._tendon_curve()
        lt = lt_fun(f_t)
        lm = l_mtu - lt
        l_norm = lm / m.l_opt
        fl = self.family.active_force_length(l_norm)
        fp = self._passive(l_norm)
        fv_needed = (f_t - fp + FIBRE_DAMPING) / (a * fl + FIBRE_DAMPING)
        high = min(self.family.fv_range[1] - 1e-3, FV_CLAMP_HIGH)
        fv = clamp(fv_needed, self.family.fv_range[0], high)
        vm = m.v_max * self.family.force_velocity_inverse(fv)
        vt = v_mtu - vm
        rate = vt / dlt_fun(f_t)
        return MuscleState(m.f_max * f_t, lm, vm, lt, vt, fl, fv, fp, tendon_force_rate=rate)

    def implicit(self, a: Sym, l_mtu: Sym, v_mtu: Sym, f_t: Sym, f_t_rate: Sym) -> MuscleState:
        """Compliant tendon, implicit form (De Groote et al. 2016): residual must vanish."""
        lt_fun, dlt_fun = self._tendon_curve()
        lt = lt_fun(f_t)
        vt = dlt_fun(f_t) * f_t_rate
        lm = l_mtu - lt
        vm = v_mtu - vt
        force_m, fl, fv, fp = self._fibre_force(a, lm, vm)
        residual = f_t - force_m / self.muscle.f_max - FIBRE_DAMPING * (fv - 1.0)
        return MuscleState(
            self.muscle.f_max * f_t, lm, vm, lt, vt, fl, fv, fp, residual=residual
        )

    def static_tendon_force(self, a: float, l_mtu: float) -> float:
        """Normalised tendon force in static equilibrium (v_M = 0) at activation ``a``.

        Solves ``f_T = a fl fv(0) + fp`` on ``[0, 5]`` with Brent's method; used to set a
        consistent initial state for the compliant tendon. Returns 0 where the MTU is slack.
        """
        f = ca.SX.sym("f")
        lt_fun, _ = self._tendon_curve()
        force_m, _, _, _ = self._fibre_force(a, l_mtu - lt_fun(f), 0.0)
        g = ca.Function("g", [f], [f - force_m / self.muscle.f_max])
        g0, g5 = float(g(0.0)), float(g(5.0))
        if g0 >= 0:
            return 0.0
        if g5 <= 0:
            return 5.0
        return float(brentq(lambda x: float(g(x)), 0.0, 5.0, xtol=1e-14))
