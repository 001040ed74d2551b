"""The batched core of the environments: N independent episodes of one task, stepped together.

One :class:`Batch` holds N rows (states, held excitations, times, task instances, delay
histories) and advances all of them with **one call** of a compiled function per control
interval (:func:`step_function`): ``control_dt / substep_dt`` RK4 substeps of the model, the
task's running-cost integrands integrated with the same stages (the reward's quadrature), and
the observed outputs at the new state. The single environment (:class:`brachium.rl.env.TaskEnv`)
is a Batch of one row; the SB3 VecEnv (:class:`brachium.rl.vec_env.BatchedVecEnv`) a Batch of N
rows: both run the same code, which is why they agree step for step.

The task instance ``c`` (target, phase), the base parameters (gravity, exoskeleton gain) and the
delayed joint angles are **inputs** of the compiled function, so one function serves every
episode, every row and every exoskeleton setting.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from brachium.errors import ParameterError, check_choice, check_positive, unknown_option
from brachium.models.export import CompiledRows
from brachium.models.integrators import rk4_expression
from brachium.models.model import Model
from brachium.models.stepping import safe_rk4_substeps
from brachium.tasks import Family, Task, family

ACTION_MODES = ("continuous", "increment", "levels")
REWARDS = ("task", "noorani2025", "ko2018")
#: excitation change per step of the ``increment`` mode (seed 2: ±0.5 %)
INCREMENT = 0.005
#: number of excitation levels of the ``levels`` mode (seed 1's code: 0, 0.1, ..., 0.9)
LEVELS = 10
#: consecutive control steps inside the target band that make a success (seed 2)
DWELL_STEPS = 10
#: shaping of the ``task`` reward (documented in docs/rl.md)
DISTANCE_WEIGHT = 1.0  # per second, on the distance normalised by DISTANCE_SCALE
SUCCESS_BONUS = 1.0
FAILURE_PENALTY = 1.0
#: substeps up to which one control interval is one flat expression (beyond: a loop)
UNROLL_SUBSTEPS = 16
#: the scale [rad or m] of the normalised target distance, by target kind
DISTANCE_SCALE = {"state": 1.0, "output": 0.1}


@dataclass(frozen=True)
class EnvConfig:
    """The options of an environment, validated.

    Attributes:
        family: task family name.
        action_mode: ``continuous``, ``increment`` or ``levels``.
        reward: ``task``, ``noorani2025`` or ``ko2018``.
        control_dt: control interval [s].
        substep_dt: RK4 step inside one control interval [s]; None: the fewest substeps within
            the model's measured safe step (:func:`brachium.models.stepping.safe_rk4_substeps`:
            1 ms for rigid tendons, shorter for compliant ones).
        fixed: instance options held fixed (the others drawn at every reset).
        task_options: the remaining options of the family's builder (duration, weights,
            exoskeleton...).
        terminate_on_success: end the episode on success (False: run to the time limit).
    """

    family: str
    action_mode: str
    reward: str
    control_dt: float
    substep_dt: float | None
    fixed: tuple[tuple[str, Any], ...]
    task_options: tuple[tuple[str, Any], ...]
    terminate_on_success: bool = True


def make_config(family_name: str, *, action_mode: str = "continuous", reward: str = "task",
                control_dt: float = 0.01, substep_dt: float | None = None,
                terminate_on_success: bool = True, **options: Any) -> EnvConfig:
    """Validate options into an :class:`EnvConfig` (clear errors naming the option)."""
    fam = family(family_name)
    check_choice("action_mode", action_mode, ACTION_MODES)
    check_choice("reward", reward, REWARDS)
    control_dt = check_positive("control_dt", control_dt, "s")
    if substep_dt is not None:
        substep_dt = check_positive("substep_dt", substep_dt, "s")
        n_sub = control_dt / substep_dt
        if abs(n_sub - round(n_sub)) > 1e-9 or round(n_sub) < 1:
            raise ParameterError(f"control_dt ({control_dt} s) must be a whole multiple of "
                                 f"substep_dt ({substep_dt} s)")
    if reward == "noorani2025" and family_name != "reach":
        raise ParameterError("reward='noorani2025' (seed 2) is defined for the reach task "
                             f"(brachium/ElbowReach-v0), not {family_name!r}")
    accepted = set(inspect.signature(fam.build).parameters)
    for key in options:
        if key not in accepted:
            raise unknown_option(f"option of the {family_name} environment", key,
                                 [*accepted, "action_mode", "reward", "control_dt",
                                  "substep_dt", "terminate_on_success"])
    fixed = {k: options.pop(k) for k in list(options) if k in fam.instance_options}
    return EnvConfig(family_name, action_mode, reward, control_dt, substep_dt,
                     tuple(sorted(fixed.items())), tuple(sorted(options.items())),
                     bool(terminate_on_success))


# --------------------------------------------------------------------------- compiled step


def substeps_of(config: EnvConfig, model: Model) -> int:
    """RK4 substeps per control interval: ``control_dt / substep_dt``, or with
    ``substep_dt=None`` the model's safe number
    (:func:`brachium.models.stepping.safe_rk4_substeps`)."""
    if config.substep_dt is None:
        return safe_rk4_substeps(model, config.control_dt)
    return int(round(config.control_dt / config.substep_dt))


def step_function(task: Task, control_dt: float, n_substeps: int,
                  outputs: tuple[str, ...]) -> ca.Function:
    """``(x, u, p0, t0, c, d) -> (x_next, q, y, r)`` over one control interval.

    ``p0`` the base parameters, ``d`` the delayed values of the model's delay links (used when
    ``p0``'s delay switch is 1); the exoskeleton references ``exo_ref_<j>`` follow the task's
    ``joint_reference(t, c)`` at every stage; ``q`` the running-cost integrals (unweighted, in
    the order of the task's terms with an integrand); ``y`` the ``outputs`` at the new state;
    ``r`` the task's references at the new time (:func:`references`).
    """
    model = task.model
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    p0 = ca.SX.sym("p0", model.n_params)
    t0 = ca.SX.sym("t0")
    c = ca.SX.sym("c", len(task.instance_names))
    d = ca.SX.sym("d", len(model.delays))
    running = [term.integrand for term in task.terms if term.integrand is not None]

    def params(t: ca.SX) -> ca.SX:
        p = ca.SX(p0)
        if task.joint_reference is not None:
            q_ref = task.joint_reference(t, c)
            for j, joint in enumerate(model.joints):
                name = f"exo_ref_{joint}"
                if name in model.parameters and j < q_ref.shape[0]:
                    p[model.parameter_index(name)] = q_ref[j]
        for k, link in enumerate(model.delays):
            p[link.parameter] = d[k]
        return p

    def rhs(t: ca.SX, z: ca.SX) -> ca.SX:
        xz, p = z[: model.nx], params(t)
        return ca.vertcat(model.dynamics(xz, u, p), *[L(t, xz, u, p, c) for L in running])

    z0 = ca.vertcat(x, ca.SX.zeros(len(running)))
    names_in, names_out = ["x", "u", "p0", "t0", "c", "d"], ["x_next", "q", "y", "r"]
    x_end, t_end = ca.SX.sym("x_end", model.nx), ca.SX.sym("t_end")
    y_all = model.output_function(x_end, u, params(t_end))
    finish = ca.Function("finish", [x_end, u, p0, t_end, c, d],
                         [ca.vertcat(*[y_all[model.output_index(n)] for n in outputs]),
                          references(task, t_end, c)])
    if n_substeps <= UNROLL_SUBSTEPS:  # one flat expression: the fastest code
        z = rk4_expression(rhs, z0, t0, control_dt, n_substeps)
        y, r = finish(z[: model.nx], u, p0, t0 + control_dt, c, d)
        return ca.Function("env_step", [x, u, p0, t0, c, d], [z[: model.nx], z[model.nx:], y, r],
                           names_in, names_out)
    # many substeps (stiff compliant tendons): a loop over one substep in the generated code,
    # which compiles in seconds where the unrolled expression takes minutes
    h = control_dt / n_substeps
    zs, ts = ca.SX.sym("z", z0.shape[0]), ca.SX.sym("t")
    one = ca.Function("substep", [zs, ts, u, p0, c, d], [rk4_expression(rhs, zs, ts, h, 1),
                                                         ts + h])
    loop = one.mapaccum("substeps", n_substeps, [0, 1], [0, 1])
    xm, um, pm, tm, cm, dm = (ca.MX.sym(n, v.sparsity()) for n, v in
                              zip(names_in, (x, u, p0, t0, c, d), strict=True))
    zz, _ = loop(ca.vertcat(xm, ca.MX.zeros(len(running))), tm, um, pm, cm, dm)
    z_end = zz[:, -1]
    y, r = finish(z_end[: model.nx], um, pm, tm + control_dt, cm, dm)
    return ca.Function("env_step", [xm, um, pm, tm, cm, dm],
                       [z_end[: model.nx], z_end[model.nx:], y, r], names_in, names_out)


def references(task: Task, t: Any, c: Any) -> Any:
    """The hand reference (2 entries, if the task has one) and the joint reference (one entry
    per coordinate, if any) at time ``t`` for instance ``c``, stacked."""
    parts = []
    if task.reference is not None:
        parts.append(task.reference(t, c))
    if task.joint_reference is not None:
        parts.append(task.joint_reference(t, c))
    return ca.vertcat(*parts) if parts else ca.DM.zeros(0, 1)


# --------------------------------------------------------------------------- the batch


class Batch:
    """N episodes of one task stepped together (see the module docstring).

    Args:
        config: the environment options.
        n: number of rows.
        backend: compile backend (``auto``, ``c``, ``casadi``).
    """

    def __init__(self, config: EnvConfig, n: int, backend: str = "auto") -> None:
        self.config = config
        self.n = n
        self.family: Family = family(config.family)
        self.task: Task = self.family.build(**dict(config.task_options), **dict(config.fixed))
        model = self.task.model
        self.model = model
        self.n_steps = int(round(self.task.duration / config.control_dt))
        if self.n_steps < 1:
            raise ParameterError(f"the episode ({self.task.duration} s) is shorter than one "
                                 f"control interval ({config.control_dt} s)")
        self.n_substeps = substeps_of(config, model)
        self.running_terms = tuple(t for t in self.task.terms if t.integrand is not None)
        self.rate_terms = tuple(t for t in self.task.terms if t.control_rate)
        self.weights = np.array([t.weight for t in self.running_terms])
        self.muscles = model.muscle_controls
        if not self.muscles:
            raise ParameterError(f"model {model.name!r} has no muscles to act on")
        self.outputs = self._observed_outputs()
        fn = step_function(self.task, config.control_dt, self.n_substeps, self.outputs)
        # one C call for all rows: vector instructions across rows where available (N >= 4)
        self.step_fn = CompiledRows(fn, n, backend)
        t, c = ca.SX.sym("t"), ca.SX.sym("c", len(self.task.instance_names))
        self._references = ca.Function("references", [t, c], [references(self.task, t, c)])
        delay = self.task.exo_delay
        self.delay_steps = 0
        if delay > 0:
            m = delay / config.control_dt
            if abs(m - round(m)) > 1e-9:
                raise ParameterError(f"exo_delay ({delay} s) must be a multiple of control_dt "
                                     f"({config.control_dt} s) in the RL environments")
            self.delay_steps = round(m)
        self.p0 = self.task.parameter_values(np.array([0.0]))[0]
        if self.delay_steps:
            self.p0[model.delay_switch] = 1.0
        target = self.task.target
        self.scale = DISTANCE_SCALE[target.kind] if target is not None else 1.0
        self._coords = np.array(model.coordinates, dtype=np.int64)
        self._speeds = np.array(model.speeds, dtype=np.int64)
        self._acts = np.array(model.activation_states, dtype=np.int64)
        self._tendons = np.array(model.tendon_states, dtype=np.int64)
        self._muscle_idx = np.array(self.muscles, dtype=np.int64)
        self._delay_states = np.array([link.state for link in model.delays], dtype=np.int64)
        self._lo = self.task.lower[self._coords]
        self._hi = self.task.upper[self._coords]
        self._rate_weight = sum(t.weight for t in self.rate_terms)
        self._term_names = [f"cost_{t.name}" for t in self.running_terms]
        if target is not None:
            if target.kind == "state":
                self._target_rows = np.array([model.state_index(n) for n in target.names])
                self._speed_rows = np.array([model.state_index(n) for n in target.speed_names])
            else:
                self._target_rows = np.array([self.outputs.index(n) for n in target.names])
                self._speed_rows = np.array([self.outputs.index(n)
                                             for n in target.speed_names])
        self._hand_rows = np.array([self.outputs.index(n) for n in ("hand_x", "hand_y")]) \
            if "hand_x" in self.outputs else None
        self._alloc()

    # ----------------------------------------------------------------- set-up helpers

    def _observed_outputs(self) -> tuple[str, ...]:
        names = []
        if self.task.target is not None and self.task.target.kind == "output":
            names += [*self.task.target.names, *self.task.target.speed_names]
        if self.task.reference is not None:
            names += ["hand_x", "hand_y"]
        return tuple(dict.fromkeys(names))

    def _alloc(self) -> None:
        n, m = self.n, self.model
        self.x = np.tile(m.x0, (n, 1))
        self.u = np.zeros((n, m.nu))
        self.u_prev = np.zeros((n, m.nu))
        self.has_prev = np.zeros(n, dtype=bool)
        self.t = np.zeros(n)
        self.k = np.zeros(n, dtype=np.int64)
        self.c = np.tile(self.task.instance, (n, 1))
        self.p = np.tile(self.p0, (n, 1))
        self.y = np.zeros((n, len(self.outputs)))
        self.r = np.zeros((n, self._references.size1_out(0)))
        self.dwell = np.zeros(n, dtype=np.int64)
        self.succeeded = np.zeros(n, dtype=bool)
        self.sq_err = np.zeros(n)
        self.history = np.zeros((n, self.delay_steps + 1, len(m.delays)))
        self.instances: list[dict[str, Any]] = [{} for _ in range(n)]

    @property
    def n_observations(self) -> int:
        """Length of an observation vector."""
        return self.observe(np.arange(1)).shape[1]

    # ----------------------------------------------------------------- reset

    def reset_rows(self, rows: np.ndarray, rngs: list[np.random.Generator],
                   fixed: list[Mapping[str, Any] | None]) -> None:
        """Start new episodes in ``rows``: instance options drawn with each row's generator
        (those in the config's ``fixed`` or in ``fixed[i]`` kept)."""
        for i, rng, extra in zip(rows, rngs, fixed, strict=True):
            keep = {**dict(self.config.fixed), **dict(extra or {})}
            options = self.family.sample(rng, self.model, keep)
            x0, c = self.family.start(self.task, options)
            self.instances[i] = options
            self.x[i] = x0
            self.c[i] = c
            self.u[i] = 0.0
            self.u_prev[i] = 0.0
            self.has_prev[i] = False
            self.t[i] = 0.0
            self.k[i] = 0
            self.dwell[i] = 0
            self.succeeded[i] = False
            self.sq_err[i] = 0.0
            self.history[i] = self._delayed_now(i)
            self.r[i] = np.asarray(self._references(0.0, c)).ravel()
        self._outputs_at(rows)

    def _delayed_now(self, i: int) -> np.ndarray:
        return self.x[i, self._delay_states]

    def _outputs_at(self, rows: np.ndarray) -> None:
        if not len(self.outputs):
            return
        # outputs at the start: evaluate the model's output function once per reset row
        m = self.model
        for i in rows:
            y = np.asarray(m.output_function(self.x[i], self.u[i], self.p[i])).ravel()
            self.y[i] = y[[m.output_index(n) for n in self.outputs]]

    # ----------------------------------------------------------------- actions

    def excitations(self, actions: np.ndarray) -> np.ndarray:
        """Controls (n, nu) from the agent's actions (the held command for ``increment``)."""
        mode = self.config.action_mode
        u = self.u.copy()
        idx = self._muscle_idx
        if mode == "continuous":
            a = np.asarray(actions, dtype=float).reshape(self.n, len(idx))
            u[:, idx] = np.clip((a + 1.0) / 2.0, 0.0, 1.0)
        elif mode == "levels":
            a = np.asarray(actions, dtype=np.int64).reshape(self.n, len(idx))
            u[:, idx] = np.clip(a, 0, LEVELS - 1) / LEVELS
        else:
            a = np.asarray(actions, dtype=np.int64).reshape(self.n)
            muscle = (a - 1) // 2
            sign = np.where((a - 1) % 2 == 0, 1.0, -1.0)
            for i in np.nonzero(a > 0)[0]:
                col = idx[muscle[i]]
                u[i, col] = min(1.0, max(0.0, u[i, col] + sign[i] * INCREMENT))
        return u

    # ----------------------------------------------------------------- step

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                   np.ndarray, list[dict[str, Any]]]:
        """Advance every row one control interval.

        Returns ``(obs, reward, terminated, truncated, infos)``.
        """
        cfg = self.config
        dt = cfg.control_dt
        u = self.excitations(actions)
        d = self.history[:, 0, :] if self.delay_steps else self.history[:, -1, :]
        x_next, q, y, r = self.step_fn.rows(self.x, u, self.p, self.t, self.c, d)
        weighted = q * self.weights  # (n, n_running)
        rate = np.zeros(self.n)
        if self.rate_terms:
            du = np.where(self.has_prev[:, None], u - self.u_prev, 0.0)
            rate = np.sum(du**2, axis=1) / dt
        self.u_prev = u
        self.u = u
        self.has_prev[:] = True
        self.x = x_next
        self.y = y
        self.r = r
        self.t = self.t + dt
        self.k += 1
        if self.delay_steps:
            self.history = np.roll(self.history, -1, axis=1)
            self.history[:, -1, :] = x_next[:, self._delay_states]
        running_cost = weighted.sum(axis=1) + self._rate_weight * rate

        finite = np.all(np.isfinite(x_next), axis=1)
        q_now = x_next[:, self._coords]
        out_of_range = ~finite | np.any((q_now < self._lo) | (q_now > self._hi), axis=1)
        distance, in_band = self._target_distance()
        self.dwell = np.where(in_band, self.dwell + 1, 0)
        # success: the step on which the dwell first reaches DWELL_STEPS (its bonus is paid
        # once, also when the episode runs on); `succeeded` remembers it for is_success
        success = (self.dwell == DWELL_STEPS) & ~self.succeeded if self.task.target is not \
            None else np.zeros(self.n, dtype=bool)
        self.succeeded |= success
        tracking = self._tracking_error()
        if tracking is not None:
            self.sq_err += tracking**2
        reward = self._reward(running_cost, distance, in_band, success, out_of_range,
                              tracking)
        terminated = out_of_range | (success & cfg.terminate_on_success)
        truncated = (self.k >= self.n_steps) & ~terminated
        done = terminated | truncated
        infos: list[dict[str, Any]] = []
        names = self._term_names
        w_list, rate_list = weighted.tolist(), (self._rate_weight * rate).tolist()
        rate_names = [f"cost_{t.name}" for t in self.rate_terms]
        for i in range(self.n):
            info: dict[str, Any] = dict(zip(names, w_list[i], strict=True))
            for name in rate_names:
                info[name] = rate_list[i]
            info["running_cost"] = float(running_cost[i])
            if distance is not None:
                info["distance"] = float(distance[i])
            if tracking is not None:
                info["tracking_error_m"] = float(tracking[i])
            if done[i]:
                if self.task.target is not None:
                    info["is_success"] = bool(self.succeeded[i])
                else:
                    rms = math.sqrt(self.sq_err[i] / max(self.k[i], 1))
                    info["rms_tracking_error_m"] = rms
                    info["is_success"] = bool(rms < 0.01 and not out_of_range[i])
            infos.append(info)
        obs = self.observe(np.arange(self.n))
        return obs, reward, terminated, truncated, infos

    # ----------------------------------------------------------------- task quantities

    def _target_distance(self) -> tuple[np.ndarray | None, np.ndarray]:
        target = self.task.target
        if target is None:
            return None, np.zeros(self.n, dtype=bool)
        lo, hi = target.instance_slice
        source = self.x if target.kind == "state" else self.y
        diff = source[:, self._target_rows] - self.c[:, lo:hi]
        distance = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        speed = source[:, self._speed_rows]
        in_band = (distance <= target.tolerance) & \
            (np.einsum("ij,ij->i", speed, speed) < target.speed_tolerance**2)
        return distance, in_band

    def reference(self) -> np.ndarray | None:
        """The hand reference (n, 2) [m] at the rows' current times, or None."""
        if self.task.reference is None:
            return None
        return self.r[:, :2]

    def _tracking_error(self) -> np.ndarray | None:
        ref = self.reference()
        if ref is None:
            return None
        diff = self.y[:, self._hand_rows] - ref
        return np.sqrt(np.einsum("ij,ij->i", diff, diff))

    def _reward(self, running_cost: np.ndarray, distance: np.ndarray | None,
                in_band: np.ndarray, success: np.ndarray, failed: np.ndarray,
                tracking: np.ndarray | None) -> np.ndarray:
        cfg = self.config
        dt = cfg.control_dt
        if cfg.reward == "task":
            r = -running_cost
            if distance is not None:
                r = r - DISTANCE_WEIGHT * distance / self.scale * dt
                r = r + SUCCESS_BONUS * success
            return r - FAILURE_PENALTY * failed
        if cfg.reward == "noorani2025":  # seed 2, angles in rad
            err = distance
            omega = self.x[:, self.model.state_index("omega_elbow")]
            r = -0.1 * err**2 - 0.1 * omega**2 + 1.0 * in_band
            timeout = (self.k >= self.n_steps) & ~self.succeeded
            return r + 50.0 * success - 10.0 * (failed | timeout)
        # ko2018: seed 1's released code
        q = self.x[:, self._coords]
        q_ref = self._joint_reference()
        levels = LEVELS * self.u[:, self._muscle_idx]
        r = np.exp(-10.0 * np.sum((q - q_ref) ** 2, axis=1)) - 1e-4 * np.sum(levels**2, axis=1)
        if tracking is not None:
            r = r + np.exp(-50.0 * tracking**2)
        elif distance is not None:
            r = r + np.exp(-50.0 * distance**2)
        return r - FAILURE_PENALTY * failed

    def _joint_reference(self) -> np.ndarray:
        if self.task.joint_reference is None:
            return self.x[:, self._coords]
        offset = 2 if self.task.reference is not None else 0
        return self.r[:, offset:]

    # ----------------------------------------------------------------- observation

    def observe(self, rows: np.ndarray) -> np.ndarray:
        """Observation vectors (len(rows), n_obs), every entry of order one: coordinates
        [rad], speeds / 10 [rad/s], activations, tendon forces, the held excitations
        (``increment`` mode), the task's target or reference, and the time fraction."""
        x = self.x[rows]
        parts = [x[:, self._coords], x[:, self._speeds] / 10.0, x[:, self._acts],
                 x[:, self._tendons]]
        if self.config.action_mode == "increment" or not len(self._acts):
            parts.append(self.u[rows][:, self._muscle_idx])
        target = self.task.target
        if target is not None:
            lo, hi = target.instance_slice
            goal = self.c[rows, lo:hi]
            if target.kind == "state":
                value = x[:, self._target_rows]
            else:
                value = self.y[rows][:, self._target_rows]
                parts.append(value / 0.5)
            parts += [goal if target.kind == "state" else goal / 0.5,
                      (value - goal) / self.scale]
        ref = self.reference()
        if ref is not None:
            meta = self.task.metadata
            centre = np.array(meta.get("centre_m", (0.0, 0.0)))
            radius = float(meta.get("radius_m", 1.0))
            period = float(meta.get("period_s", 1.0))
            phi = self.c[rows, 0] + 2 * math.pi * self.t[rows] / period
            hand = self.y[rows][:, self._hand_rows]
            parts += [(ref[rows] - centre) / radius, np.column_stack([np.cos(phi), np.sin(phi)]),
                      (hand - ref[rows]) / 0.05]
        parts.append((self.t[rows] / self.task.duration)[:, None])
        return np.hstack(parts).astype(np.float32)

