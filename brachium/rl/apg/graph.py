"""The closed loop of policy and arm as one CasADi graph, and its gradient by reverse mode.

:class:`ClosedLoop` builds, for an environment configuration (:class:`brachium.rl.config.
EnvConfig`), the episode of a deterministic MLP policy (:mod:`brachium.rl.apg.policy`) on the
task: at every control step the observation of the environments (the same entries as
:meth:`brachium.rl.batch.Batch.observe`, computed symbolically), the action, the excitation
u = (a + 1) / 2 (or the ``sigmoid`` action map's, :func:`excitation`) and one call of the
environments' own control-interval function (:func:`brachium.rl.step.step_function`:
``control_dt / substep_dt`` RK4 substeps of the model with the running-cost integrands
integrated by the same stages). The steps are chained with
``mapaccum``, the episodes of a batch of task instances with ``map``, and the loss

    ℓ(θ) = mean over instances of [ J + w_T · E_T + w_R · ∫ range excess² dt ]

is differentiated with respect to θ by CasADi's reverse mode through every RK4 substep
(back-propagation through time; analytic policy gradients, e.g. Wiedemann et al. 2023; the
short-horizon variant with a learnt value is SHAC, Xu et al. 2022). J is the task's own
objective along the rollout: each running term's weight × its integral (the smoothness term
from consecutive excitations, as the environments' ``task`` reward) plus each terminal term's
weight × its value at the final state (the reach's final rest); E_T stands for the OCP's
final-state constraint: (|target value − target|² / tolerance² + |target speed|² /
speed_tolerance²) at T, from the task's :class:`~brachium.tasks.Target` (the success band of
the environments and of the scoring path); the range term stands for the state bounds (an
environment episode ends when the joint range is left). The loss and gradient functions are
compiled to C (:class:`brachium.models.rows.CompiledFunction`, with the package's fallback to
CasADi's virtual machine).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from brachium.errors import ParameterError
from brachium.models.rows import CompiledFunction
from brachium.rl.apg.policy import Architecture, RampIn, RateOutput, forward_casadi
from brachium.rl.config import EnvConfig, substeps_of
from brachium.rl.step import references, step_function
from brachium.tasks import Family, Task, family

#: the scale [rad or m] of the observed target error, by target kind (as the environments')
DISTANCE_SCALE = {"state": 1.0, "output": 0.1}
#: action modes with a gradient
DIFFERENTIABLE_MODES = ("continuous",)
#: the shapes of the terminal term (:class:`LossWeights`)
TERMINAL_SHAPES = ("quadratic", "log")


def excitation(a: Any, action_map: str) -> Any:
    """The excitation of a ``continuous`` action ``a`` in (−1, 1) under ``action_map``, as the
    environments map it (:meth:`brachium.rl.control.ControlStep.excitations`; no clip
    needed, the policy's tanh output lies inside): ``linear`` u = (a + 1) / 2, ``sigmoid``
    u = 1 / (1 + exp(−5 (a − 0.5)))."""
    if action_map == "sigmoid":
        return 1.0 / (1.0 + ca.exp(-5.0 * (a - 0.5)))
    return (a + 1.0) / 2.0


class NoGradientError(ParameterError):
    """An environment option whose actions have no gradient (``increment``, ``levels``)."""


def check_differentiable(config: EnvConfig) -> None:
    """Raise :class:`NoGradientError` naming the option unless the action mode has a
    gradient."""
    if config.action_mode not in DIFFERENTIABLE_MODES:
        raise NoGradientError(
            f"algorithm 'apg' needs action_mode='continuous': the actions of "
            f"action_mode={config.action_mode!r} are discrete (integer levels or ±"
            f"increments), so the loss has no gradient with respect to the policy; use "
            f"action_mode='continuous' with 'apg', or ppo/dqn for {config.action_mode!r}")


@dataclass(frozen=True)
class LossWeights:
    """Weights of the terms that stand for the OCP's constraints.

    Attributes:
        terminal: w_T, on the final target error normalised by the success band (-).
        joint_range: w_R, on ∫ (joint-range excess [rad])² dt [1/(rad² s)].
        terminal_shape: ``quadratic`` (w_T · E_T) or ``log`` (w_T · ln(1 + E_T): the same
            near the target, a gradient falling as 1 / E_T far from it, so that a few
            instances far off do not dominate the batch's gradient).
    """

    terminal: float = 1.0
    joint_range: float = 1000.0
    terminal_shape: str = "quadratic"

    def __post_init__(self) -> None:
        from brachium.errors import check_choice

        check_choice("terminal_shape", self.terminal_shape, TERMINAL_SHAPES)


class ClosedLoop:
    """The policy's episodes on a task as CasADi functions (see the module docstring).

    Args:
        config: the environment options (``continuous`` actions only).
        hidden: the widths of the policy's hidden layers (its inputs are the environment's
            observation, its outputs one action per muscle).
        weights: the constraint terms' weights.
        expand: expand the closed-loop step into one scalar (SX) expression before
            compiling (faster code, minutes of compilation; default False).
        residual: the policy outputs a bounded change of each muscle's excitation from its
            observed activation (:func:`brachium.rl.apg.policy.residual_excitation`)
            instead of the action; needs activation dynamics and the ``linear`` action map.
        rate: ``(step, floor)`` of a rate policy (:class:`brachium.rl.apg.policy.
            RateOutput`: the change of each excitation's logit from the previous step's
            excitation, which the observation must hold: ``observe_excitation``); None: not
            a rate policy. Needs activation dynamics and the ``linear`` action map.
        scaled_terms: running cost terms (by name, e.g. ``("jerk",)``) whose weights in the
            *loss* are multiplied by inputs of the loss functions (the ``w`` input is then
            w_T followed by one multiplier per term), so that a continuation schedule needs
            no recompilation; the ``objective`` output keeps the task's weights.
        ramp_s: τ [s] of a ramp-in (:class:`brachium.rl.apg.policy.RampIn`: the plain
            output blended with the observed activations at the start); None: none. Needs
            activation dynamics and the ``linear`` action map.
        ramp_spread: s of a ramp-in's learnt pace (:class:`brachium.rl.apg.policy.RampIn`;
            0: the pace τ, no parameters).

    Attributes:
        arch: the policy's layer sizes.

        task, model, family: the environment's task, model and family.
        n_steps: control steps per episode; ``dt`` the control interval [s].
        n_state: length of the loop's carried state s = (x, u_prev, y, r, delay history).
    """

    def __init__(self, config: EnvConfig, hidden: Sequence[int] = (32, 32),
                 weights: LossWeights = LossWeights(), expand: bool = False,
                 residual: bool = False, rate: tuple[float, float] | None = None,
                 scaled_terms: Sequence[str] = (), ramp_s: float | None = None,
                 ramp_spread: float = 0.0) -> None:
        check_differentiable(config)
        self.config, self.weights = config, weights
        self.expand = expand
        self.family: Family = family(config.family)
        self.task: Task = self.family.build(**dict(config.task_options), **dict(config.fixed))
        task, model = self.task, self.task.model
        self.model = model
        self.dt = config.control_dt
        self.n_steps = int(round(task.duration / self.dt))
        if self.n_steps < 1:
            raise ParameterError(f"the episode ({task.duration} s) is shorter than one "
                                 f"control interval ({self.dt} s)")
        self.n_substeps = substeps_of(config, model)
        self.muscles = tuple(model.muscle_controls)
        if not self.muscles:
            raise ParameterError(f"model {model.name!r} has no muscles to act on")
        self.outputs = self._observed_outputs()
        self.step = step_function(task, self.dt, self.n_substeps, self.outputs)
        self.running = [t for t in task.terms if t.integrand is not None]
        self.final = [t for t in task.terms if t.terminal is not None]
        self.rate_weight = float(sum(t.weight for t in task.terms if t.control_rate))
        names = [t.name for t in self.running]
        for name in scaled_terms:
            if name not in names:
                raise ParameterError(f"scaled_terms: {name!r} is not a running cost term of "
                                     f"the task; it has {names}")
        self.scaled_terms = tuple(scaled_terms)
        self.delay_steps = 0
        if task.exo_delay > 0:
            m = task.exo_delay / self.dt
            if abs(m - round(m)) > 1e-9:
                raise ParameterError(f"exo_delay ({task.exo_delay} s) must be a multiple of "
                                     f"control_dt ({self.dt} s)")
            self.delay_steps = round(m)
        p0 = task.parameter_values(np.array([0.0]))[0]
        if self.delay_steps:
            p0[model.delay_switch] = 1.0
        self.p0 = p0
        self.delay_states = [link.state for link in model.delays]
        nx, nu, ny = model.nx, model.nu, len(self.outputs)
        nr = self.step.size1_out(3)
        nh = (self.delay_steps + 1) * len(self.delay_states)
        self._layout = {"x": (0, nx), "u": (nx, nx + nu), "y": (nx + nu, nx + nu + ny),
                        "r": (nx + nu + ny, nx + nu + ny + nr),
                        "h": (nx + nu + ny + nr, nx + nu + ny + nr + nh)}
        self.n_state = nx + nu + ny + nr + nh
        self.n_instance = len(task.instance_names)
        self.observation = self._observation_function()
        self.n_obs = self.observation.size1_out(0)
        if residual and rate is not None:
            raise ParameterError("a policy output is either residual or rate, not both")
        self.arch = Architecture(self.n_obs, tuple(int(h) for h in hidden), len(self.muscles),
                                 self._residual_index() if residual else (),
                                 self._rate_output(*rate) if rate is not None else None,
                                 RampIn(self._residual_index(), self.n_obs - 1,
                                        float(ramp_s) / task.duration, float(ramp_spread))
                                 if ramp_s is not None else None)
        self._start_outputs = self._start_function()
        self.episode = self._episode_function()
        self._compiled: dict[tuple[str, int, int | None], CompiledFunction] = {}

    # ----------------------------------------------------------------- pieces

    def _observed_outputs(self) -> tuple[str, ...]:
        task, names = self.task, []
        if task.target is not None and task.target.kind == "output":
            names += [*task.target.names, *task.target.speed_names]
        if task.reference is not None:
            names += ["hand_x", "hand_y"]
        return tuple(dict.fromkeys(names))

    def _residual_index(self) -> tuple[int, ...]:
        """The observation index of each muscle's activation (the entries after the
        coordinates and the speeds, :meth:`_observation_function`), for a residual, rate or
        ramp-in policy; ParameterError where they are not defined."""
        model = self.model
        if len(model.activation_states) != len(self.muscles):
            raise ParameterError(
                f"a residual, rate or ramp-in policy (policy_output=residual, rate; "
                f"start_ramp_s) needs one activation state per muscle in the observation; "
                f"model {model.name!r} has {len(model.activation_states)} for "
                f"{len(self.muscles)} muscles")
        if self.config.action_map != "linear":
            raise ParameterError(
                f"a residual, rate or ramp-in policy (policy_output=residual, rate; "
                f"start_ramp_s) gives the action of the linear map (a = 2u - 1); "
                f"action_map={self.config.action_map!r} is not supported, use "
                f"action_map='linear'")
        first = len(model.coordinates) + len(model.speeds)
        return tuple(first + j for j in range(len(model.activation_states)))

    def _rate_output(self, step: float, floor: float) -> RateOutput:
        """The observation entries of a rate policy (the held excitations after the
        activations and tendon states, :meth:`_observation_function`; the activations; the
        time fraction, last); ParameterError where it is not defined."""
        if not self.config.observe_excitation:
            raise ParameterError("a rate policy (policy_output=rate) needs the previous "
                                 "excitations in the observation: environment option "
                                 "observe_excitation=True")
        start = self._residual_index()  # one activation per muscle, the linear map
        first = start[-1] + 1 + len(self.model.tendon_states)
        return RateOutput(tuple(first + j for j in range(len(self.muscles))), start,
                          self.n_obs - 1, float(step), float(floor))

    def part(self, s: Any, name: str) -> Any:
        """The block ``name`` (x, u, y, r, h) of a carried state ``s``."""
        lo, hi = self._layout[name]
        return s[lo:hi]

    def _observation_function(self) -> ca.Function:
        """``(s, c, t) -> obs``: the environments' observation (Batch.observe's entries)."""
        task, model = self.task, self.model
        s = ca.SX.sym("s", self.n_state)
        c = ca.SX.sym("c", self.n_instance)
        t = ca.SX.sym("t")
        x, u, y, r = (self.part(s, n) for n in "xuyr")
        take = lambda v, idx: ca.vertcat(*[v[i] for i in idx])  # noqa: E731
        parts = [take(x, model.coordinates), take(x, model.speeds) / 10.0,
                 take(x, model.activation_states), take(x, model.tendon_states)]
        if self.config.action_mode == "increment" or not model.activation_states \
                or self.config.observe_excitation:
            parts.append(take(u, self.muscles))
        target = task.target
        if target is not None:
            lo, hi = target.instance_slice
            goal = c[lo:hi]
            scale = DISTANCE_SCALE[target.kind]
            if target.kind == "state":
                value = take(x, [model.state_index(n) for n in target.names])
                parts += [goal, (value - goal) / scale]
            else:
                value = take(y, [self.outputs.index(n) for n in target.names])
                parts += [value / 0.5, goal / 0.5, (value - goal) / scale]
        if task.reference is not None:
            meta = task.metadata
            centre = ca.DM(list(meta.get("centre_m", (0.0, 0.0))))
            radius, period = float(meta.get("radius_m", 1.0)), float(meta.get("period_s", 1.0))
            phi = c[0] + 2 * math.pi * t / period
            ref = r[:2]
            hand = take(y, [self.outputs.index("hand_x"), self.outputs.index("hand_y")])
            parts += [(ref - centre) / radius, ca.cos(phi), ca.sin(phi), (hand - ref) / 0.05]
        parts.append(t / task.duration)
        return ca.Function("apg_observation", [s, c, t], [ca.vertcat(*parts)],
                           ["s", "c", "t"], ["obs"])

    def _start_function(self) -> ca.Function:
        """``(x0, c) -> s0``: the carried state at a reset (outputs with u = 0, references at
        t = 0, the delay history filled with the initial state)."""
        model = self.model
        x0 = ca.SX.sym("x0", model.nx)
        c = ca.SX.sym("c", self.n_instance)
        u0 = ca.SX.zeros(model.nu)
        y_all = model.output_function(x0, u0, ca.DM(self.p0))
        y0 = ca.vertcat(*[y_all[model.output_index(n)] for n in self.outputs])
        r0 = references(self.task, 0.0, c)
        h0 = ca.vertcat(*[x0[j] for _ in range(self.delay_steps + 1) for j in self.delay_states])
        return ca.Function("apg_start", [x0, c], [ca.vertcat(x0, u0, y0, r0, h0)],
                           ["x0", "c"], ["s0"])

    def _terminal(self, s: Any, c: Any) -> Any:
        """E_T: the final target error and speed, each normalised by the success band."""
        target, model = self.task.target, self.model
        if target is None:
            return ca.MX(0)
        lo, hi = target.instance_slice
        if target.kind == "state":
            source, index = self.part(s, "x"), model.state_index
        else:
            source, index = self.part(s, "y"), self.outputs.index
        value = ca.vertcat(*[source[index(n)] for n in target.names])
        err = ca.sumsqr(value - c[lo:hi]) / target.tolerance**2
        if target.speed_names:
            speed = ca.vertcat(*[source[index(n)] for n in target.speed_names])
            err = err + ca.sumsqr(speed) / target.speed_tolerance**2
        return err

    def _final_cost(self, s: Any, c: Any) -> Any:
        """The task's terminal cost terms at the final state (e.g. the reach's final rest,
        Σ q''(T)²), each times its weight: part of the task's objective, as in the OCP."""
        x = self.part(s, "x")
        total = ca.MX(0)
        for term in self.final:
            total = total + term.weight * term.terminal(x, ca.DM(self.p0), c)
        return total

    def _loop_step(self) -> ca.Function:
        """``(s, theta, c, k[, scale]) -> (s_next, cost, excess[, cost_loss])``: one control
        interval of the closed loop; ``cost`` the weighted running cost over it, ``excess``
        ∫ range excess² dt; with :attr:`scaled_terms`, ``cost_loss`` the running cost with
        those terms' weights multiplied by ``scale``."""
        model, nd = self.model, len(self.delay_states)
        s = ca.MX.sym("s", self.n_state)
        theta = ca.MX.sym("theta", self.arch.n_params)
        c = ca.MX.sym("c", self.n_instance)
        k = ca.MX.sym("k")
        t = k * self.dt
        obs = self.observation(s, c, t)
        a = forward_casadi(self.arch, theta, obs)
        u = ca.MX.zeros(model.nu)
        for j, col in enumerate(self.muscles):
            u[col] = excitation(a[j], self.config.action_map)
        h = self.part(s, "h")
        d = h[:nd] if self.delay_steps else h[h.shape[0] - nd:]
        x1, q, y1, r1 = self.step(self.part(s, "x"), u, ca.DM(self.p0), t, c, d)
        w = ca.DM([term.weight for term in self.running])
        cost = ca.dot(w, q) if self.running else ca.MX(0)
        scale = ca.MX.sym("scale", len(self.scaled_terms))
        cost_loss = cost
        for i, name in enumerate(self.scaled_terms):
            j = [term.name for term in self.running].index(name)
            cost_loss = cost_loss + (scale[i] - 1.0) * self.running[j].weight * q[j]
        if self.rate_weight:
            rate = self.rate_weight * ca.if_else(
                k > 0.5, ca.sumsqr(u - self.part(s, "u")) / self.dt, 0)
            cost, cost_loss = cost + rate, cost_loss + rate
        coords = [x1[i] for i in model.coordinates]
        lo, hi = self.task.lower, self.task.upper
        excess = sum(ca.fmax(q_ - hi[i], 0) ** 2 + ca.fmax(lo[i] - q_, 0) ** 2
                     for q_, i in zip(coords, model.coordinates, strict=True)) * self.dt
        newest = [x1[j] for j in self.delay_states]
        h1 = ca.vertcat(*([h[nd:]] if self.delay_steps else []), *newest) if nd else h
        s1 = ca.vertcat(x1, u, y1, r1, h1)
        if self.scaled_terms:
            return ca.Function("apg_loop_step", [s, theta, c, k, scale],
                               [s1, cost, excess, cost_loss],
                               ["s", "theta", "c", "k", "scale"],
                               ["s_next", "cost", "excess", "cost_loss"])
        return ca.Function("apg_loop_step", [s, theta, c, k], [s1, cost, excess],
                           ["s", "theta", "c", "k"], ["s_next", "cost", "excess"])

    def _episode_function(self, horizon: int | None = None) -> ca.Function:
        """``(theta, x0, c, w) -> (loss, objective, terminal, excess, s_T)`` of one episode
        of ``horizon`` control steps (default: the task's duration); ``w`` the terminal
        weight w_T, then the multipliers of :attr:`scaled_terms` (inputs, so that a schedule
        needs no recompilation)."""
        n = self.n_steps if horizon is None else horizon
        step = self._loop_step().expand() if self.expand else self._loop_step()
        loop = step.mapaccum("apg_loop", n, [0], [0])
        theta = ca.MX.sym("theta", self.arch.n_params)
        x0 = ca.MX.sym("x0", self.model.nx)
        c = ca.MX.sym("c", self.n_instance)
        w_in = ca.MX.sym("w_T", 1 + len(self.scaled_terms))
        w_t = w_in[0] if self.scaled_terms else w_in
        s0 = self._start_outputs(x0, c)
        ks = ca.DM(np.arange(n, dtype=float)).T
        if self.scaled_terms:
            ss, costs, excess, costs_loss = loop(s0, theta, c, ks, w_in[1:])
        else:
            ss, costs, excess = loop(s0, theta, c, ks)
            costs_loss = costs
        s_end = ss[:, -1]
        final = self._final_cost(s_end, c)
        objective = ca.sum2(costs) + final
        terminal = self._terminal(s_end, c)
        rng = ca.sum2(excess)
        shaped = terminal if self.weights.terminal_shape == "quadratic" else \
            ca.log1p(terminal)
        # without scaled terms the loss is the objective itself (the graph, and so the
        # compiled code and its cache, as before scaled terms existed)
        running = objective if not self.scaled_terms else ca.sum2(costs_loss) + final
        loss = running + w_t * shaped + self.weights.joint_range * rng
        return ca.Function("apg_episode", [theta, x0, c, w_in],
                           [loss, objective, terminal, rng, s_end],
                           ["theta", "x0", "c", "w_T"],
                           ["loss", "objective", "terminal", "excess", "s_end"])

    # ----------------------------------------------------------------- batches

    def batch_functions(self, n: int, horizon: int | None = None
                        ) -> tuple[ca.Function, ca.Function]:
        """``(forward, gradient)`` on a batch of ``n`` instances: ``forward(theta, X0, C, w_T)
        -> (loss, per-episode [loss; objective; terminal; excess], S_T)`` and
        ``gradient(theta, X0, C, w_T) -> (loss, dloss/dtheta)``; X0 (nx × n), C
        (n_instance × n), w_T the terminal weight (then the multipliers of
        :attr:`scaled_terms`)."""
        episode = self.episode if horizon is None else self._episode_function(horizon)
        mapped = episode.map(n, "serial")
        theta = ca.MX.sym("theta", self.arch.n_params)
        X0 = ca.MX.sym("X0", self.model.nx, n)
        C = ca.MX.sym("C", self.n_instance, n)
        w_t = ca.MX.sym("w_T", 1 + len(self.scaled_terms))
        loss_i, obj_i, term_i, exc_i, s_end = mapped(theta, X0, C, w_t)
        loss = ca.sum2(loss_i) / n
        parts = ca.vertcat(loss_i, obj_i, term_i, exc_i)
        tag = f"_h{horizon}" if horizon is not None else ""
        forward = ca.Function(f"apg_forward{n}{tag}", [theta, X0, C, w_t],
                              [loss, parts, s_end], ["theta", "X0", "C", "w_T"],
                              ["loss", "episodes", "S_end"])
        gradient = ca.Function(f"apg_gradient{n}{tag}", [theta, X0, C, w_t],
                               [loss, ca.gradient(loss, theta)],
                               ["theta", "X0", "C", "w_T"], ["loss", "grad"])
        return forward, gradient

    def compiled(self, kind: str, n: int, backend: str = "auto",
                 horizon: int | None = None) -> CompiledFunction:
        """The compiled ``forward`` or ``gradient`` function on ``n`` instances (cached)."""
        key = (kind, n, horizon)
        if key not in self._compiled:
            forward, gradient = self.batch_functions(n, horizon)
            self._compiled[key] = CompiledFunction(forward if kind == "forward" else gradient,
                                                   backend)
        return self._compiled[key]

    def instances(self, options: Sequence[Mapping[str, Any]]) -> tuple[np.ndarray, np.ndarray]:
        """``(X0, C)`` rows (n, nx), (n, n_instance) of instance-option dicts (an environment
        reset's start state and instance vector)."""
        x0, c = self.family.start_rows(self.task, options)  # the starts held in one batch
        return np.asarray(x0, dtype=float), np.asarray(c, dtype=float).reshape(len(options), -1)

    def hold_pairs(self, rng: np.random.Generator, n: int, floor: float = 0.02
                   ) -> tuple[np.ndarray, np.ndarray]:
        """``n`` (observation, action) pairs of the *holding* policy, whose excitation keeps
        each muscle's current activation (u = a, at least ``floor``; without activation
        dynamics the previous excitation): the initial policy of ``initial_policy: hold``
        (:mod:`brachium.rl.apg.training`), which starts at rest where the task's instances
        start (their start states hold the initial posture) instead of jumping from it.
        Half the rows are the start states of instances drawn from the family's
        distribution at t = 0; the other half the same instances with the joint angles
        uniform in the task's bounds, speeds uniform in ±3 rad/s, activations uniform in
        [0, 0.3] and t uniform over the episode. Returns (n, n_obs) and (n, n_act)."""
        from brachium.rl.imitation import continuous_action

        model, task = self.model, self.task
        X0, C = self.instances(self.sample(rng, n))
        t = np.zeros(n)
        half = np.arange(n // 2, n)
        for i in model.coordinates:
            X0[half, i] = rng.uniform(task.lower[i], task.upper[i], len(half))
        for i in model.speeds:
            X0[half, i] = rng.uniform(-3.0, 3.0, len(half))
        for i in model.activation_states:
            X0[half, i] = rng.uniform(0.0, 0.3, len(half))
        t[half] = rng.uniform(0.0, task.duration, len(half))
        S = np.asarray(self._start_outputs.map(n)(X0.T, C.T))
        if model.activation_states:
            held = X0[:, list(model.activation_states)]
        else:  # the previous excitation is the held control (zero at a reset)
            held = S[slice(*self._layout["u"])].T[:, list(self.muscles)]
        obs = np.asarray(self.observation.map(n)(S, C.T, t[None, :])).T
        return obs, continuous_action(np.clip(held, floor, 1.0), self.config.action_map)

    def sample(self, rng: np.random.Generator, n: int) -> list[dict[str, Any]]:
        """``n`` instance-option dicts from the family's distribution (the config's fixed
        options kept), as an environment's resets draw them."""
        fixed = dict(self.config.fixed)
        return [self.family.sample(rng, self.model, fixed) for _ in range(n)]


__all__ = ["DIFFERENTIABLE_MODES", "DISTANCE_SCALE", "ClosedLoop", "LossWeights",
           "NoGradientError", "check_differentiable", "excitation"]
