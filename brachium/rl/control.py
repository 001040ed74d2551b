"""The compiled control step: one function from a row's state and action to its next state,
observation, reward, reward terms and termination flags.

:class:`ControlStep` builds two CasADi functions of one row, which
:class:`brachium.rl.batch.Batch` compiles for N rows (:class:`brachium.models.export.
CompiledRows`, the SIMD kernel from 4 rows up):

- ``step(z, a, p, c) -> (z_next, obs, info)``: the action ``a`` becomes the excitations
  (:data:`~brachium.rl.config.ACTION_MODES`, :data:`~brachium.rl.config.ACTION_MAPS`), the
  physics of :func:`brachium.rl.step.step_function` advances one control interval, then the
  reward (:mod:`brachium.rl.rewards`), the success dwell, the termination flags and the
  observation at the new state;
- ``observe(z, p, c) -> obs``: the observation of a row just reset.

``z`` is everything a row carries from step to step, in the order of :attr:`ControlStep.z_parts`:
the state ``x``, the held controls ``u``, the episode counters (:data:`EPISODE`: time [s],
steps, whether a previous control exists, dwell steps, success reached, the sum of squared
tracking errors [m²]) and the delayed joint angles [rad] (``delay_steps + 1`` rows of the
model's delay links). ``p`` the base parameters, ``c`` the task instance. ``info`` holds, in the
order of :attr:`ControlStep.info_names`, the reward, terminated, truncated, is_success, the RMS
tracking error [m], whether the action is valid (finite; an integer of its discrete space), then
the per-step terms that the environments' ``info`` dicts carry
(``cost_<term>``, ``running_cost``, ``distance``, ``tracking_error_m``).
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca

from brachium.models.model import FUNCTION_OPTIONS
from brachium.rl.config import DWELL_STEPS, INCREMENT, LEVELS, EnvConfig
from brachium.rl.rewards import FULL_HORIZON, REWARDS, StepOutcome
from brachium.rl.step import references, step_function
from brachium.tasks import Task

#: the episode counters in ``z``, after the state and the held controls
EPISODE = ("t", "k", "has_prev", "dwell", "succeeded", "sq_err")
#: the scale [rad or m] of the normalised target distance, by target kind
DISTANCE_SCALE = {"state": 1.0, "output": 0.1}
#: the first entries of ``info`` (the per-step terms follow)
INFO_HEAD = ("reward", "terminated", "truncated", "is_success", "rms_tracking_error_m",
             "valid_action")
#: largest finite double: |v| <= it is False for NaN and ±inf (a test CasADi does not simplify)
_FINITE = 1.7976931348623157e308


def _all(flags: list[Any]) -> Any:
    """1 if all of the (non-empty list of) 0/1 expressions are 1."""
    out = flags[0]
    for f in flags[1:]:
        out = ca.logic_and(out, f)
    return out


def _any(flags: list[Any]) -> Any:
    """1 if any of the (non-empty list of) 0/1 expressions is 1."""
    out = flags[0]
    for f in flags[1:]:
        out = ca.logic_or(out, f)
    return out


class ControlStep:
    """The symbolic control step of a task's environment (see the module docstring).

    Args:
        task: the task (one instance; ``c`` selects the instance of each row).
        config: the environment options.
        n_substeps: RK4 substeps per control interval.
        n_steps: control steps of an episode (the time limit).
        delay_steps: control steps of the exoskeleton's delay (0: none).
        outputs: the model outputs the observation and the target need.
    """

    def __init__(self, task: Task, config: EnvConfig, n_substeps: int, n_steps: int,
                 delay_steps: int, outputs: tuple[str, ...]) -> None:
        self.task, self.config, self.outputs = task, config, outputs
        self.n_steps, self.delay_steps = n_steps, delay_steps
        model = self.model = task.model
        self.muscles = model.muscle_controls
        self.running_terms = tuple(t for t in task.terms if t.integrand is not None)
        self.rate_terms = tuple(t for t in task.terms if t.control_rate)
        n_delay = len(model.delays)
        #: (name, size) of the parts of ``z``
        self.z_parts = (("x", model.nx), ("u", model.nu), *((e, 1) for e in EPISODE),
                        ("history", (delay_steps + 1) * n_delay))
        self.offsets: dict[str, slice] = {}
        start = 0
        for name, size in self.z_parts:
            self.offsets[name] = slice(start, start + size)
            start += size
        self.nz = start
        self.n_actions = 1 if config.action_mode == "increment" else len(self.muscles)
        target = task.target
        self.scale = DISTANCE_SCALE[target.kind] if target is not None else 1.0
        terms = [f"cost_{t.name}" for t in self.running_terms]
        terms += [f"cost_{t.name}" for t in self.rate_terms]
        terms.append("running_cost")
        if target is not None:
            terms.append("distance")
        if task.reference is not None:
            terms.append("tracking_error_m")
        #: the names of the ``info`` entries (:data:`INFO_HEAD`, then the per-step terms)
        self.info_names = (*INFO_HEAD, *terms)
        self.physics = step_function(task, config.control_dt, n_substeps, outputs)
        self.sym = ca.SX if self.physics.is_a("SXFunction") else ca.MX
        self.step = self._step()
        self.observe = self._observe()

    # ----------------------------------------------------------------- pieces

    def _inputs(self) -> tuple[Any, Any, Any]:
        sym = self.sym
        return (sym.sym("z", self.nz), sym.sym("p", self.model.n_params),
                sym.sym("c", len(self.task.instance_names)))

    def part(self, z: Any, name: str) -> Any:
        """The part ``name`` of ``z`` (:attr:`z_parts`)."""
        return z[self.offsets[name]]

    def excitations(self, a: Any, u: Any) -> Any:
        """The controls of the interval: the held ``u`` with the muscles' excitations from the
        action ``a`` (``continuous``: the action map of a clipped to [-1, 1]; ``levels``:
        level / LEVELS; ``increment``: ± INCREMENT on one muscle, within [0, 1])."""
        mode, out = self.config.action_mode, [u[i] for i in range(self.model.nu)]
        for j, col in enumerate(self.muscles):
            if mode == "continuous":
                if self.config.action_map == "sigmoid":
                    aj = ca.fmin(ca.fmax(a[j], -1.0), 1.0)
                    out[col] = 1.0 / (1.0 + ca.exp(-5.0 * (aj - 0.5)))
                else:
                    out[col] = ca.fmin(ca.fmax((a[j] + 1.0) / 2.0, 0.0), 1.0)
            elif mode == "levels":
                out[col] = a[j] / LEVELS
            else:
                delta = INCREMENT * (a[0] == 2 * j + 1) - INCREMENT * (a[0] == 2 * j + 2)
                out[col] = ca.fmin(1.0, ca.fmax(0.0, u[col] + delta))
        return ca.vertcat(*out)

    def terminal_cost(self, x: Any, p: Any, c: Any) -> Any:
        """The task's weighted terminal costs (``weight × E(x, p, c)`` of every term with a
        terminal part, e.g. the final rest) at the state ``x``."""
        total = 0
        for term in self.task.terms:
            if term.terminal is not None:
                total = total + term.weight * term.terminal(x, p, c)
        return total

    def valid_action(self, a: Any) -> Any:
        """1 if the action ``a`` is valid: finite (``continuous``), or integers in
        ``[0, LEVELS - 1]`` (``levels``) or ``[0, 2 n_muscles]`` (``increment``)."""
        mode = self.config.action_mode
        if mode == "continuous":
            return _all([ca.fabs(a[j]) <= _FINITE for j in range(self.n_actions)])
        high = LEVELS - 1 if mode == "levels" else 2 * len(self.muscles)
        return _all([ca.logic_and(ca.logic_and(a[j] >= 0, a[j] <= high), a[j] == ca.floor(a[j]))
                     for j in range(self.n_actions)])

    def observation(self, x: Any, u: Any, y: Any, r: Any, t: Any, c: Any) -> Any:
        """The observation of a row (every entry of order one): coordinates [rad], speeds / 10
        [rad/s], activations, tendon forces, the held excitations (``increment`` mode,
        ``observe_excitation``, or without activation dynamics), the target or the
        reference, the time fraction."""
        m, task = self.model, self.task
        parts = [x[i] for i in m.coordinates] + [x[i] / 10.0 for i in m.speeds]
        parts += [x[i] for i in m.activation_states] + [x[i] for i in m.tendon_states]
        if self.config.action_mode == "increment" or not m.activation_states \
                or self.config.observe_excitation:
            parts += [u[i] for i in self.muscles]
        target = task.target
        if target is not None:
            lo, hi = target.instance_slice
            goal = c[lo:hi]
            if target.kind == "state":
                value = ca.vertcat(*[x[m.state_index(n)] for n in target.names])
                parts.append(goal)
            else:
                value = ca.vertcat(*[y[self.outputs.index(n)] for n in target.names])
                parts += [value / 0.5, goal / 0.5]
            parts.append((value - goal) / self.scale)
        if task.reference is not None:
            meta = task.metadata
            centre = meta.get("centre_m", (0.0, 0.0))
            radius, period = float(meta.get("radius_m", 1.0)), float(meta.get("period_s", 1.0))
            phi = c[0] + 2 * math.pi * t / period
            hand = ca.vertcat(*[y[self.outputs.index(n)] for n in ("hand_x", "hand_y")])
            ref = r[:2]
            parts += [(ref[k] - centre[k]) / radius for k in range(2)]
            parts += [ca.cos(phi), ca.sin(phi), (hand - ref) / 0.05]
        parts.append(t / task.duration)
        return ca.vertcat(*parts)

    # ----------------------------------------------------------------- the functions

    def _step(self) -> ca.Function:
        cfg, task, m, sym = self.config, self.task, self.model, self.sym
        z, p, c = self._inputs()
        a = sym.sym("a", self.n_actions)
        x, u = self.part(z, "x"), self.part(z, "u")
        t, k, has_prev, dwell, succeeded, sq_err = (self.part(z, e) for e in EPISODE)
        history = self.part(z, "history")
        n_delay = len(m.delays)
        u_next = self.excitations(a, u)
        x_next, q, y, r = self.physics.call([x, u_next, p, t, c, history[:n_delay]])
        dt = cfg.control_dt
        t_next, k_next = t + dt, k + 1
        weighted = [q[i] * term.weight for i, term in enumerate(self.running_terms)]
        running_cost = 0
        for w in weighted:
            running_cost = running_cost + w
        rate_cost: list[Any] = []
        if self.rate_terms:
            rate = ca.if_else(has_prev, ca.sumsqr(u_next - u), 0) / dt
            rate_cost = [sum(t.weight for t in self.rate_terms) * rate] * len(self.rate_terms)
            running_cost = running_cost + rate_cost[0]
        coords = ca.vertcat(*[x_next[i] for i in m.coordinates])
        finite = [ca.fabs(x_next[i]) <= _FINITE for i in range(m.nx)]
        out_of_range = _any([ca.logic_not(f) for f in finite]
                            + [coords[j] < task.lower[i] for j, i in enumerate(m.coordinates)]
                            + [coords[j] > task.upper[i] for j, i in enumerate(m.coordinates)])
        target = task.target
        distance, in_band, success, dwell_next, succeeded_next = None, 0, 0, 0, succeeded
        previous_distance, speed = None, ca.DM.zeros(0, 1)
        if target is not None:
            lo, hi = target.instance_slice
            if target.kind == "state":
                value = ca.vertcat(*[x_next[m.state_index(n)] for n in target.names])
                speed = ca.vertcat(*[x_next[m.state_index(n)] for n in target.speed_names])
                before = ca.vertcat(*[x[m.state_index(n)] for n in target.names])
            else:
                value = ca.vertcat(*[y[self.outputs.index(n)] for n in target.names])
                speed = ca.vertcat(*[y[self.outputs.index(n)] for n in target.speed_names])
                y_before = m.output_function(x, u, p)
                before = ca.vertcat(*[y_before[m.output_index(n)] for n in target.names])
            distance = ca.sqrt(ca.sumsqr(value - c[lo:hi]))
            previous_distance = ca.sqrt(ca.sumsqr(before - c[lo:hi]))
            in_band = ca.logic_and(distance <= target.tolerance,
                                   ca.sumsqr(speed) < target.speed_tolerance**2)
            dwell_next = ca.if_else(in_band, dwell + 1, 0)
            # the step on which the dwell first reaches DWELL_STEPS (its bonus is paid once,
            # also when the episode runs on); `succeeded` remembers it for is_success
            success = ca.logic_and(dwell_next == DWELL_STEPS, ca.logic_not(succeeded))
            succeeded_next = ca.logic_or(succeeded, success)
        tracking = None
        if task.reference is not None:
            hand = ca.vertcat(*[y[self.outputs.index(n)] for n in ("hand_x", "hand_y")])
            tracking = ca.sqrt(ca.sumsqr(hand - r[:2]))
            sq_err = sq_err + tracking**2
        joint_ref = coords if task.joint_reference is None else \
            r[2 if task.reference is not None else 0:]
        time_up = k_next >= self.n_steps
        outcome = StepOutcome(
            control_dt=dt, running_cost=running_cost, distance=distance,
            distance_scale=self.scale, in_band=in_band, success=success, failed=out_of_range,
            timeout=ca.logic_and(time_up, ca.logic_not(succeeded_next)), tracking=tracking,
            coordinates=coords, joint_reference=joint_ref,
            speeds=ca.vertcat(*[x_next[i] for i in m.speeds]),
            levels=LEVELS * ca.vertcat(*[u_next[i] for i in self.muscles]),
            # what the ``ocp`` reward adds (expressions the other rewards leave unused, so
            # their compiled step does not contain them)
            previous_distance=previous_distance, target_speed=ca.sqrt(ca.sumsqr(speed)),
            tolerance=float(target.tolerance) if target is not None else 1.0,
            speed_tolerance=float(target.speed_tolerance) if target is not None else 1.0,
            time_up=time_up, terminal_cost=self.terminal_cost(x_next, p, c),
            discount=cfg.discount, shaping_weight=cfg.shaping_weight,
            terminal_weight=cfg.terminal_weight)
        reward = REWARDS[cfg.reward](outcome)
        terminated = ca.logic_or(out_of_range, success) if cfg.terminate_on_success \
            else out_of_range
        if cfg.reward in FULL_HORIZON:  # the finite horizon's end is its terminal state
            terminated = ca.logic_or(terminated, time_up)
        truncated = ca.logic_and(time_up, ca.logic_not(terminated))
        rms = ca.sqrt(sq_err / ca.fmax(k_next, 1))
        is_success = succeeded_next if target is not None else \
            ca.logic_and(rms < 0.01, ca.logic_not(out_of_range))
        terms = [*weighted, *rate_cost, running_cost]
        terms += [distance] if distance is not None else []
        terms += [tracking] if tracking is not None else []
        if self.delay_steps:
            history = ca.vertcat(history[n_delay:], *[x_next[link.state] for link in m.delays])
        z_next = ca.vertcat(x_next, u_next, t_next, k_next, 1, dwell_next, succeeded_next,
                            sq_err, history)
        obs = self.observation(x_next, u_next, y, r, t_next, c)
        info = ca.vertcat(reward, terminated, truncated, is_success, rms, self.valid_action(a),
                          *terms)
        return ca.Function("env_control_step", [z, a, p, c], [z_next, obs, info],
                           ["z", "a", "p", "c"], ["z_next", "obs", "info"], FUNCTION_OPTIONS)

    def _observe(self) -> ca.Function:
        z, p, c = self._inputs()
        x, u, t = self.part(z, "x"), self.part(z, "u"), self.part(z, "t")
        y_all = self.model.output_function(x, u, p)
        y = ca.vertcat(*[y_all[self.model.output_index(n)] for n in self.outputs])
        obs = self.observation(x, u, y, references(self.task, t, c), t, c)
        return ca.Function("env_observe", [z, p, c], [obs], ["z", "p", "c"], ["obs"],
                           FUNCTION_OPTIONS)


__all__ = ["DISTANCE_SCALE", "EPISODE", "INFO_HEAD", "ControlStep"]
