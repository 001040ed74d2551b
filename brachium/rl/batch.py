"""N independent episodes of one task, stepped together.

One :class:`Batch` holds N rows (states, held excitations, times, task instances, delay
histories) and advances all of them with **one call** of the compiled control-interval function
(:func:`brachium.rl.step.step_function`, compiled for N rows). The single environments
(:mod:`brachium.rl.env`) are a Batch of one row; the SB3 VecEnv
(:class:`brachium.rl.vec_env.BatchedVecEnv`) a Batch of N rows: both run the same code, which is
why they agree step for step. A step's reward is one function of :mod:`brachium.rl.rewards`,
given the step's :class:`~brachium.rl.rewards.StepOutcome`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from brachium.errors import ParameterError
from brachium.models.export import CompiledRows
from brachium.rl.config import DWELL_STEPS, INCREMENT, LEVELS, EnvConfig, substeps_of
from brachium.rl.rewards import REWARDS, StepOutcome
from brachium.rl.step import references, step_function
from brachium.tasks import Family, Task, family

#: the scale [rad or m] of the normalised target distance, by target kind
DISTANCE_SCALE = {"state": 1.0, "output": 0.1}


class Batch:
    """N episodes of one task stepped together (see the module docstring).

    The rows' state lives in arrays of N rows: ``x`` states, ``u`` held controls, ``t`` times
    [s], ``k`` control steps taken, ``c`` task instances, ``y`` observed outputs, ``r`` the
    task's references, ``dwell`` consecutive steps in the target band, ``history`` the delayed
    joint angles [rad].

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
        # the frame of a periodic hand reference (the circle): centre [m], radius [m] and
        # period [s] from the task's provenance metadata, which normalise its observation
        meta = self.task.metadata
        self._reference_frame = (np.array(meta.get("centre_m", (0.0, 0.0))),
                                 float(meta.get("radius_m", 1.0)),
                                 float(meta.get("period_s", 1.0)))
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
        outcome = StepOutcome(
            control_dt=dt, running_cost=running_cost, distance=distance,
            distance_scale=self.scale, in_band=in_band, success=success, failed=out_of_range,
            timeout=(self.k >= self.n_steps) & ~self.succeeded, tracking=tracking,
            coordinates=x_next[:, self._coords], joint_reference=self._joint_reference(),
            speeds=x_next[:, self._speeds], levels=LEVELS * self.u[:, self._muscle_idx])
        reward = REWARDS[cfg.reward](outcome)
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
            centre, radius, period = self._reference_frame
            phi = self.c[rows, 0] + 2 * math.pi * self.t[rows] / period
            hand = self.y[rows][:, self._hand_rows]
            parts += [(ref[rows] - centre) / radius, np.column_stack([np.cos(phi), np.sin(phi)]),
                      (hand - ref[rows]) / 0.05]
        parts.append((self.t[rows] / self.task.duration)[:, None])
        return np.hstack(parts).astype(np.float32)


__all__ = ["DISTANCE_SCALE", "Batch"]
