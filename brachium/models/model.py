"""The ``Model``: named states, controls, parameters, bounds, dynamics and outputs.

A model is data plus CasADi functions, built once from symbolic expressions:

- ``dynamics(x, u, p) -> dx/dt`` (explicit ODE);
- ``implicit(x, xdot, u, p) -> r`` (the same dynamics as a residual, ``r = 0``; for a compliant
  tendon the muscle rows are De Groote's force-equilibrium residuals);
- ``output_function(x, u, p) -> y`` (named outputs: hand position, forces, lengths, ...).

Models are assembled with :class:`ModelBuilder`, which also records each variable's *role*
(joint angle, joint velocity, activation, tendon force, excitation, ...) so that consumers (costs,
guesses, RL spaces, figures) select variables by role, never by name prefix, and the links of
delayed feedback (a parameter filled with a state's past value).

A model built by one of the factories (``arm``, ``elbow``, ``hopper``) remembers the factory and
its keyword arguments (:class:`ModelSpec`); pickling a model sends only that spec, and the
receiving process rebuilds the same model (no CasADi object crosses a process boundary).
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np

from brachium.errors import BrachiumError, ParameterError, check_choice, unknown_option

#: Roles of states: generalised coordinates (joint angles, the hopper's height), their rates,
#: muscle activations, normalised tendon forces.
STATE_ROLES = ("coordinate", "speed", "activation", "tendon_force")
#: Roles of controls: muscle excitations (with activation dynamics), activations applied
#: directly (without), joint torques (the bare arm).
CONTROL_ROLES = ("excitation", "activation", "torque")
#: Options of the symbolic functions built from the models: common subexpression elimination
#: (CasADi's ``cse``), which merges the operations computed twice on the same operands, e.g.
#: the hand's kinematics of a cost and of the dynamics, the muscles' geometry of the force and of
#: the outputs. The results are the same to the bit; the elbow environment's control step has
#: 32 % fewer operations and the arm's 49 % (docs/performance.md, "Common subexpressions").
FUNCTION_OPTIONS = {"cse": True}


@dataclass(frozen=True)
class ModelSpec:
    """How to rebuild a model: the factory's import path and its keyword arguments."""

    factory: str
    kwargs: tuple[tuple[str, Any], ...] = ()

    def build(self) -> Model:
        """Call the factory again (a new, identical model)."""
        module, _, name = self.factory.rpartition(".")
        return getattr(importlib.import_module(module), name)(**dict(self.kwargs))


@dataclass(frozen=True)
class DelayLink:
    """Parameter ``parameter`` takes the value of state ``state`` δ seconds earlier while the
    switch parameter is 1 (indices into p and x)."""

    parameter: int
    state: int



@dataclass(frozen=True, eq=False)
class Model:
    """A symbolic dynamical system with named variables.

    Units are SI with radians. ``x_lb``/``x_ub`` and ``u_lb``/``u_ub`` are the physically
    meaningful bounds (used by the optimiser and by the NaN guarantees); ``x0`` is the default
    initial state and ``p_default`` the default parameter vector.
    """

    name: str
    states: tuple[str, ...]
    controls: tuple[str, ...]
    parameters: tuple[str, ...]
    outputs: tuple[str, ...]
    x_lb: np.ndarray
    x_ub: np.ndarray
    u_lb: np.ndarray
    u_ub: np.ndarray
    x0: np.ndarray
    p_default: np.ndarray
    dynamics: ca.Function
    implicit: ca.Function
    output_function: ca.Function
    options: Mapping[str, Any] = field(default_factory=dict)
    state_roles: tuple[str, ...] = ()
    control_roles: tuple[str, ...] = ()
    muscles: tuple[str, ...] = ()
    delays: tuple[DelayLink, ...] = ()
    delay_switch: int | None = None
    spec: ModelSpec | None = None

    def __reduce__(self) -> tuple[Callable[..., Model], tuple[ModelSpec]]:
        if self.spec is None:
            raise BrachiumError(
                f"model {self.name!r} was not built by a model factory and cannot be sent to "
                "another process; build it with brachium.models.arm/elbow/hopper"
            )
        return _rebuild, (self.spec,)

    def _rows(self, roles: tuple[str, ...], role: str) -> tuple[int, ...]:
        return tuple(i for i, r in enumerate(roles) if r == role)

    @property
    def coordinates(self) -> tuple[int, ...]:
        """Indices in x of the generalised coordinates (joint angles [rad], hopper height [m])."""
        return self._rows(self.state_roles, "coordinate")

    @property
    def speeds(self) -> tuple[int, ...]:
        """Indices in x of the coordinates' rates, in the order of :attr:`coordinates`."""
        return self._rows(self.state_roles, "speed")

    @property
    def activation_states(self) -> tuple[int, ...]:
        """Indices in x of the muscle activations (empty without activation dynamics)."""
        return self._rows(self.state_roles, "activation")

    @property
    def tendon_states(self) -> tuple[int, ...]:
        """Indices in x of the normalised tendon forces (compliant tendons only)."""
        return self._rows(self.state_roles, "tendon_force")

    @property
    def muscle_controls(self) -> tuple[int, ...]:
        """Indices in u of the muscle controls (excitations, or activations applied directly),
        in the order of :attr:`muscles`."""
        return tuple(i for i, r in enumerate(self.control_roles)
                     if r in ("excitation", "activation"))

    @property
    def joints(self) -> tuple[str, ...]:
        """Names of the joints whose angles are coordinates (``theta_<joint>``)."""
        return tuple(self.states[i].removeprefix("theta_") for i in self.coordinates
                     if self.states[i].startswith("theta_"))

    def activations(self, x: Any, u: Any) -> Any:
        """The muscle activations: the activation states, or the activation controls."""
        if self.activation_states:
            return ca.vertcat(*[x[i] for i in self.activation_states])
        return ca.vertcat(*[u[i] for i in self.muscle_controls])

    @property
    def nx(self) -> int:
        """Number of states."""
        return len(self.states)

    @property
    def nu(self) -> int:
        """Number of controls."""
        return len(self.controls)

    @property
    def n_params(self) -> int:
        """Number of parameters."""
        return len(self.parameters)

    def _index(self, kind: str, names: tuple[str, ...], name: str) -> int:
        try:
            return names.index(name)
        except ValueError:
            raise unknown_option(f"{kind} of model {self.name!r}", name, names) from None

    def state_index(self, name: str) -> int:
        """Position of state ``name`` in x."""
        return self._index("state", self.states, name)

    def control_index(self, name: str) -> int:
        """Position of control ``name`` in u."""
        return self._index("control", self.controls, name)

    def parameter_index(self, name: str) -> int:
        """Position of parameter ``name`` in p."""
        return self._index("parameter", self.parameters, name)

    def output_index(self, name: str) -> int:
        """Position of output ``name`` in y."""
        return self._index("output", self.outputs, name)

    def state(self, **values: float) -> np.ndarray:
        """The default initial state with the named entries replaced."""
        x = self.x0.copy()
        for name, value in values.items():
            x[self.state_index(name)] = value
        return x

    def parameter_vector(self, values: Mapping[str, float] | None = None) -> np.ndarray:
        """The default parameter vector with the named entries replaced."""
        p = self.p_default.copy()
        for name, value in (values or {}).items():
            p[self.parameter_index(name)] = value
        return p

    def check_state(self, x: np.ndarray) -> np.ndarray:
        """Return ``x`` as a float array of the right size, or raise naming the problem."""
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.size != self.nx:
            raise ParameterError(
                f"initial state of model {self.name!r} must have {self.nx} entries "
                f"({', '.join(self.states)}), got {x.size}"
            )
        if not np.all(np.isfinite(x)):
            raise ParameterError(f"initial state must be finite, got {x}")
        return x

    def __repr__(self) -> str:
        return (
            f"Model({self.name!r}, states={list(self.states)}, controls={list(self.controls)}, "
            f"parameters={len(self.parameters)}, outputs={len(self.outputs)})"
        )


class ModelBuilder:
    """Collects named symbols, bounds and expressions, then builds a :class:`Model`."""

    def __init__(self, name: str) -> None:
        self.name = name
        self._x: list[tuple[str, ca.SX, float, float, float]] = []
        self._u: list[tuple[str, ca.SX, float, float]] = []
        self._state_roles: list[str] = []
        self._control_roles: list[str] = []
        self._muscles: list[str] = []
        self._delays: list[tuple[str, str]] = []
        self._delay_switch: str | None = None
        self._p: list[tuple[str, ca.SX, float]] = []
        self._xdot_sym: dict[str, ca.SX] = {}
        self._rhs: dict[str, ca.SX] = {}
        self._residual: dict[str, ca.SX] = {}
        self._outputs: dict[str, ca.SX] = {}

    def state(self, name: str, lb: float, ub: float, x0: float, role: str) -> ca.SX:
        """Declare a state with its bounds, default initial value and role
        (:data:`STATE_ROLES`)."""
        check_choice("state role", role, STATE_ROLES)
        sym = ca.SX.sym(name)
        self._x.append((name, sym, lb, ub, x0))
        self._state_roles.append(role)
        self._xdot_sym[name] = ca.SX.sym(f"d{name}")
        return sym

    def control(self, name: str, lb: float, ub: float, role: str) -> ca.SX:
        """Declare a control with its bounds and role (:data:`CONTROL_ROLES`)."""
        check_choice("control role", role, CONTROL_ROLES)
        sym = ca.SX.sym(name)
        self._u.append((name, sym, lb, ub))
        self._control_roles.append(role)
        return sym

    def muscle(self, name: str) -> None:
        """Record a muscle (in the order of its controls)."""
        self._muscles.append(name)

    def delayed(self, parameter: str, state: str, switch: str) -> None:
        """Record that ``parameter`` is filled with ``state``'s past value when the parameter
        ``switch`` is 1 (see :mod:`brachium.models.delay`)."""
        self._delays.append((parameter, state))
        self._delay_switch = switch

    def parameter(self, name: str, default: float) -> ca.SX:
        """Declare a parameter with its default value."""
        sym = ca.SX.sym(name)
        self._p.append((name, sym, default))
        return sym

    def derivative_symbol(self, name: str) -> ca.SX:
        """The symbol standing for d(state)/dt in the implicit residual."""
        return self._xdot_sym[name]

    def set_rhs(self, name: str, expr: ca.SX, residual: ca.SX | None = None) -> None:
        """Set dx/dt of state ``name``; ``residual`` replaces ``xdot - rhs`` in the implicit
        form."""
        self._rhs[name] = expr
        if residual is not None:
            self._residual[name] = residual

    def output(self, name: str, expr: ca.SX | float) -> None:
        """Add a named output expression."""
        if name in self._outputs:
            raise ValueError(f"output {name!r} defined twice in model {self.name!r}")
        self._outputs[name] = expr

    def outputs(self, values: Mapping[str, ca.SX | float]) -> None:
        """Add several named outputs."""
        for name, expr in values.items():
            self.output(name, expr)

    def build(self, options: Mapping[str, Any] | None = None) -> Model:
        """Create the CasADi functions and the :class:`Model`."""
        names = [n for n, *_ in self._x]
        missing = [n for n in names if n not in self._rhs]
        if missing:
            raise ValueError(f"model {self.name!r}: no dynamics for states {missing}")
        x = ca.vertcat(*[s for _, s, *_ in self._x])
        u = ca.vertcat(*[s for _, s, *_ in self._u])
        p = ca.vertcat(*[s for _, s, _ in self._p])
        xdot = ca.vertcat(*[self._xdot_sym[n] for n in names])
        rhs = ca.cse(ca.vertcat(*[self._rhs[n] for n in names]))  # merge repeated subterms
        residual = ca.vertcat(
            *[self._residual.get(n, self._xdot_sym[n] - self._rhs[n]) for n in names]
        )
        p_names = [n for n, *_ in self._p]
        out_names = list(self._outputs)
        y = ca.vertcat(*[ca.SX(self._outputs[n]) for n in out_names])
        return Model(
            name=self.name,
            states=tuple(names),
            controls=tuple(n for n, *_ in self._u),
            parameters=tuple(n for n, *_ in self._p),
            outputs=tuple(out_names),
            x_lb=np.array([lb for _, _, lb, _, _ in self._x], dtype=float),
            x_ub=np.array([ub for _, _, _, ub, _ in self._x], dtype=float),
            u_lb=np.array([lb for _, _, lb, _ in self._u], dtype=float),
            u_ub=np.array([ub for _, _, _, ub in self._u], dtype=float),
            x0=np.array([v for *_, v in self._x], dtype=float),
            p_default=np.array([d for _, _, d in self._p], dtype=float),
            dynamics=ca.Function(
                f"{self.name}_dynamics", [x, u, p], [rhs], ["x", "u", "p"], ["xdot"],
                FUNCTION_OPTIONS),
            implicit=ca.Function(
                f"{self.name}_implicit", [x, xdot, u, p], [residual],
                ["x", "xdot", "u", "p"], ["residual"], FUNCTION_OPTIONS),
            output_function=ca.Function(
                f"{self.name}_outputs", [x, u, p], [y], ["x", "u", "p"], ["y"],
                FUNCTION_OPTIONS),
            options=dict(options or {}),
            state_roles=tuple(self._state_roles),
            control_roles=tuple(self._control_roles),
            muscles=tuple(self._muscles),
            delays=tuple(DelayLink(p_names.index(par), names.index(st))
                         for par, st in self._delays),
            delay_switch=None if self._delay_switch is None else
            p_names.index(self._delay_switch),
        )


def _rebuild(spec: ModelSpec) -> Model:
    return spec.build()


def recorded(factory: Callable[..., Model]) -> Callable[..., Model]:
    """Decorate a keyword-only model factory so that its models carry their :class:`ModelSpec`
    (they then pickle as the spec and rebuild on the other side)."""
    path = f"{factory.__module__}.{factory.__name__}"

    @functools.wraps(factory)
    def build(**kwargs: Any) -> Model:
        return replace(factory(**kwargs), spec=ModelSpec(path, tuple(sorted(kwargs.items()))))

    return build

