"""N independent episodes of one task, stepped together by one compiled call.

One :class:`Batch` holds N rows and advances all of them with **one call** of the compiled
control step (:class:`brachium.rl.control.ControlStep`, compiled for N rows by
:class:`brachium.models.export.CompiledRows`): actions to excitations, the RK4 substeps, the
reward and its terms, the success dwell, the termination flags and the observation are all
computed in C; Python only checks the actions and copies the outputs into preallocated arrays.
The single environments (:mod:`brachium.rl.env`) are a Batch of one row; the SB3 VecEnv
(:class:`brachium.rl.vec_env.BatchedVecEnv`) a Batch of N rows: both run the same code, which is
why they agree step for step.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from brachium.errors import ParameterError, unknown_option
from brachium.models.export import CompiledRows
from brachium.rl.config import DWELL_STEPS, LEVELS, EnvConfig, episode_steps, substeps_of
from brachium.rl.control import EPISODE, INFO_HEAD, ControlStep
from brachium.tasks import Family, Task, family

_TERMS = len(INFO_HEAD)  # where the per-step terms start in a row of `info`
_VALID = INFO_HEAD.index("valid_action")


def _one_run(rows: np.ndarray | slice) -> np.ndarray | slice:
    """One row as a slice (indexing by it is a view, not numpy's gather and scatter: a single
    environment's reset), other rows as they are."""
    return slice(int(rows[0]), int(rows[0]) + 1) if not isinstance(rows, slice) and \
        len(rows) == 1 else rows


def _terms_dict(keys: tuple[str, ...]) -> Callable[[list[float]], dict[str, float]]:
    """``values -> {keys[j]: values[_TERMS + j]}`` (a row of ``info_values`` as a list): one
    dict display compiled for the batch's term names, as :mod:`dataclasses` compiles its
    methods (a third of the time of ``dict(zip(...))``, a single environment's every step)."""
    items = ", ".join(f"{key!r}: values[{_TERMS + j}]" for j, key in enumerate(keys))
    namespace: dict[str, Any] = {}
    exec(f"def terms(values):\n    return {{{items}}}\n", namespace)
    return namespace["terms"]


@dataclass
class Episodes:
    """The episodes of every row of a :class:`Batch`, from their start to their end
    (:meth:`Batch.run_episodes`).

    Attributes:
        x: the states (steps + 1, N, nx), from the start.
        u: the held controls of each step (steps, N, nu).
        length: each row's control steps (N,).
        failed: the rows whose episode ended by a failure (N,): a termination before the
            horizon (with ``terminate_on_success=False`` no success ends one), or at the
            horizon with the state out of the joint range or not finite (a full-horizon
            reward terminates there).
        returns: each row's sum of rewards (N,).
        reached: the success dwell at some time (N,) (a task with a target).
        success: the environment's success at the episode's end (N,): the dwell then (a
            target), the circle's RMS criterion (a tracking task).
    """

    x: np.ndarray
    u: np.ndarray
    length: np.ndarray
    failed: np.ndarray
    returns: np.ndarray
    reached: np.ndarray
    success: np.ndarray


class Batch:
    """N episodes of one task stepped together (see the module docstring).

    Each row's state lives in the compiled step's input buffer ``z`` (:class:`~brachium.rl.
    control.ControlStep`); the attributes ``x`` (states), ``u`` (held controls), ``t`` (times
    [s]), ``k`` (control steps taken), ``dwell`` (consecutive steps in the target band) and
    ``history`` (the delayed joint angles [rad], (N, delay_steps + 1, n_delays)) are views of
    it, ``c`` the task instances. After :meth:`advance`: ``obs`` (float32), ``reward``,
    ``terminated``, ``truncated`` and ``info_values`` (named by ``info_names``) hold the step's
    results, in arrays overwritten by the next step.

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
        model = self.model = self.task.model
        self.n_steps = episode_steps(self.task.duration, config.control_dt)
        self.n_substeps = substeps_of(config, model)
        self.muscles = model.muscle_controls
        if not self.muscles:
            raise ParameterError(f"model {model.name!r} has no muscles to act on")
        self.outputs = self._observed_outputs()
        delay = self.task.exo_delay
        self.delay_steps = 0
        if delay > 0:
            m = delay / config.control_dt
            if abs(m - round(m)) > 1e-9:
                raise ParameterError(f"exo_delay ({delay} s) must be a multiple of control_dt "
                                     f"({config.control_dt} s) in the RL environments")
            self.delay_steps = round(m)
        self.control = ControlStep(self.task, config, self.n_substeps, self.n_steps,
                                   self.delay_steps, self.outputs)
        # one C call for all rows: vector instructions across rows where available (N >= 4)
        self.step_fn = CompiledRows(self.control.step, n, backend)
        self._observer = CompiledRows(self.control.observe, n, backend)
        self.info_names = self.control.info_names
        self.p0 = self.task.parameter_values(np.array([0.0]))[0]
        if self.delay_steps:
            self.p0[model.delay_switch] = 1.0
        self._delay_states = np.array([link.state for link in model.delays], dtype=np.int64)
        self._checked: set[str] = set()  # instance options check_instance accepted
        # auto-reset lookahead: per row, the next episodes' (generator, its state before
        # the draw, options, x0, c), drawn for many rows at once (:meth:`auto_reset_rows`)
        self._ahead: list[list[tuple[np.random.Generator, Any, dict[str, Any], np.ndarray,
                                     np.ndarray]]] = [[] for _ in range(n)]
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
        n, m, parts = self.n, self.model, self.control.offsets
        z, self._a, p, c = self.step_fn.inputs
        self.z, self.c = z, c
        self._z_next, self._obs_out, self.info_values = self.step_fn.outputs
        self._oz, op, self._oc = self._observer.inputs
        p[:] = self.p0
        op[:] = self.p0
        z[:, parts["x"]] = m.x0
        self.x = z[:, parts["x"]]
        self.u = z[:, parts["u"]]
        self.t, self.k, self.dwell = (z[:, parts[e].start] for e in ("t", "k", "dwell"))
        self.history = z[:, parts["history"]].reshape(n, self.delay_steps + 1, len(m.delays))
        self.c[:] = self.task.instance
        self.obs = np.zeros((n, self._obs_out.shape[1]), dtype=np.float32)
        self.reward = self.info_values[:, 0]
        self._valid = self.info_values[:, _VALID]
        self._values = self.info_values[0]  # the first row's (a single environment's)
        self.instances: list[dict[str, Any]] = [{} for _ in range(n)]
        self._episode = slice(parts[EPISODE[0]].start, parts[EPISODE[-1]].stop)
        self._term_keys = self.info_names[_TERMS:]
        self._terms = _terms_dict(self._term_keys)
        mode, k = self.config.action_mode, self.control.n_actions
        self._action_what = {"continuous": f"a continuous action has {k} finite entries "
                                           "(clipped to [-1, 1])",
                             "levels": f"a levels action has {k} integers in [0, {LEVELS - 1}]",
                             "increment": f"an increment action is one integer in "
                                          f"[0, {2 * len(self.muscles)}]"}[mode]

    @property
    def n_observations(self) -> int:
        """Length of an observation vector."""
        return self.obs.shape[1]

    # ----------------------------------------------------------------- reset

    def check_instance(self, options: Mapping[str, Any]) -> None:
        """Refuse instance options (of a reset or a rollout) that are unknown, not finite or
        outside the family's range (the family builder's own checks), with a
        :class:`ParameterError` naming the option, its value and the allowed range."""
        names = self.family.instance_options
        memo = repr(sorted(options.items(), key=lambda item: str(item[0])))
        if memo in self._checked:  # the same options accepted before: the same verdict
            return
        for key, value in options.items():
            if key not in names:
                raise unknown_option(f"reset option of the {self.config.family} environment",
                                     key, names)
            try:
                numeric = not isinstance(value, str | bool) and np.isfinite(
                    np.asarray(value, dtype=float)).all()
            except (TypeError, ValueError):
                numeric = False
            if not numeric:
                raise ParameterError(f"reset option {key} must be a finite number (or pair of "
                                     f"numbers), got {value!r}")
        try:
            task_options = {k: v for k, v in self.config.task_options if k != "model"}
            self.family.build(self.model, **task_options,
                              **{**dict(self.config.fixed), **options})
        except (ParameterError, TypeError, ValueError) as exc:
            given = ", ".join(f"{k}={v!r}" for k, v in options.items())
            raise ParameterError(f"reset option {given}: {exc}") from None
        if len(self._checked) < 4096:
            self._checked.add(memo)

    def reset_rows(self, rows: np.ndarray, rngs: list[np.random.Generator],
                   fixed: list[Mapping[str, Any] | None]) -> None:
        """Start new episodes in ``rows``: instance options drawn with each row's generator
        (those in the config's ``fixed`` or in ``fixed[i]`` kept; ``fixed[i]`` checked by
        :meth:`check_instance`)."""
        keep = []
        for extra in fixed:
            if extra:
                self.check_instance(extra)
            keep.append({**dict(self.config.fixed), **dict(extra or {})})
        options = self.family.sample_rows(rngs, self.model, keep)
        x0, c = self.family.start_rows(self.task, options)  # all rows in one batched call
        for i, drawn in zip(rows.tolist(), options, strict=True):
            self.instances[i] = drawn
        self._start_rows(rows, x0, c)

    #: episodes per row drawn ahead by :meth:`auto_reset_rows`
    LOOKAHEAD = 4

    def auto_reset_rows(self, rows: np.ndarray, rngs: list[np.random.Generator],
                        ahead: int = LOOKAHEAD) -> None:
        """:meth:`reset_rows` of ``rows`` with no reset options (an auto-reset), from episodes
        drawn ahead: when one of them has none left, the next ``ahead`` episodes of
        every row short of them are drawn (``rngs``: every row's generator, one per row of the
        batch; each row's draws in its own order) and their start states held in one batched
        call, so that rows finishing a few at a time do not each pay a call. The same
        instances and start states as :meth:`reset_rows`; :meth:`discard_lookahead` gives
        the draws back to the generators."""
        which = rows.tolist()
        ahead_of = self._ahead

        def stale(i: int) -> bool:  # row i's generator was replaced: its draws are void
            return bool(ahead_of[i]) and ahead_of[i][0][0] is not rngs[i]

        if any(stale(i) for i in which):
            self.discard_lookahead()
        if any(not ahead_of[i] for i in which):
            if any(stale(i) for i in range(self.n)):  # every row, before any row draws
                self.discard_lookahead()
            self._draw_ahead(rngs, ahead)
        entries = [ahead_of[i].pop(0) for i in which]
        for i, entry in zip(which, entries, strict=True):
            self.instances[i] = entry[2]
        self._start_rows(rows, np.array([e[3] for e in entries]),
                         np.array([e[4] for e in entries]))

    def _draw_ahead(self, rngs: list[np.random.Generator], ahead: int) -> None:
        """Fill every row's lookahead to ``ahead`` episodes (``rngs[i]``: row i's)."""
        keep = dict(self.config.fixed)
        drawn: list[tuple[np.random.Generator, Any, dict[str, Any], int]] = []
        count = [len(a) for a in self._ahead]
        for _ in range(ahead):  # one draw per short row and round: each row in its order
            short = [i for i in range(self.n) if count[i] < ahead]
            if not short:
                break
            generators = [rngs[i] for i in short]
            states = [rng.bit_generator.state for rng in generators]
            options = self.family.sample_rows(generators, self.model, [keep] * len(short))
            for i, rng, state, o in zip(short, generators, states, options, strict=True):
                drawn.append((rng, state, o, i))
                count[i] += 1
        if not drawn:
            return
        x0, c = self.family.start_rows(self.task, [d[2] for d in drawn])  # all at once
        for (rng, state, options, i), x, ci in zip(drawn, x0, c, strict=True):
            self._ahead[i].append((rng, state, options, x, ci))

    def discard_lookahead(self) -> None:
        """Give back the episodes drawn ahead: each row's generator returns to its state before
        the first of them (a reset with options, or a new seed, then draws as it would have)."""
        for ahead in self._ahead:
            if ahead:
                ahead[0][0].bit_generator.state = ahead[0][1]
            ahead.clear()

    def _start_rows(self, rows: np.ndarray, x0: np.ndarray, c: np.ndarray) -> None:
        """Put ``rows`` at the start of an episode: states ``x0``, instances ``c``, zero
        episode counters and held controls, the delay history at ``x0``; and observe them."""
        rows = _one_run(rows)
        self.c[rows] = c
        self.z[rows, self._episode] = 0.0
        self.u[rows] = 0.0
        self.x[rows] = x0
        self.history[rows] = x0[:, None, self._delay_states]
        self.observe_rows(rows)

    def set_state(self, i: int, x: np.ndarray, observe: bool = True) -> None:
        """Put row ``i`` in state ``x`` (its delay history at ``x``'s joint angles) and, with
        ``observe``, compute its observation."""
        self.x[i] = x
        self.history[i] = self.x[i, self._delay_states]
        if observe:
            self.observe_rows(np.array([i]))

    def observe_rows(self, rows: np.ndarray | slice) -> None:
        """Compute the observations of ``rows`` from their state into :attr:`obs`: one compiled
        call by the scalar code (bit for bit a single environment's) on the rows gathered
        into the first rows of the observer's buffers."""
        rows = _one_run(rows)
        k = rows.stop - rows.start if isinstance(rows, slice) else len(rows)
        if not k:
            return
        self._oz[:k] = self.z[rows]
        self._oc[:k] = self.c[rows]
        self._observer.evaluate(0, k, scalar=True)
        self.obs[rows] = self._observer.outputs[0][:k]

    def observe(self, rows: np.ndarray) -> np.ndarray:
        """The current observations of ``rows`` (len(rows), n_obs), float32 (a copy)."""
        return self.obs[rows]

    # ----------------------------------------------------------------- step

    def _set_actions(self, actions: Any) -> None:
        """Write the agent's actions into the compiled step's input (refusing a wrong size)."""
        a = self._a
        arr = actions if isinstance(actions, np.ndarray) else np.asarray(actions)
        if arr.size != a.size:
            per_row = f"{self.n} rows: " if self.n > 1 else ""
            raise ParameterError(f"action of shape {arr.shape} refused: {per_row}"
                                 f"{self._action_what}")
        try:
            try:
                a[...] = arr
            except ValueError:  # the same entries in another shape: (N,) for (N, 1)
                a[...] = arr.reshape(a.shape)
        except (TypeError, ValueError):
            raise ParameterError(f"action {actions!r} refused: {self._action_what}") from None

    def advance(self, actions: Any) -> None:
        """Advance every row one control interval with ``actions`` ((N, n_actions), or any
        shape with that many entries). Results in :attr:`obs`, :attr:`reward`,
        :attr:`terminated`, :attr:`truncated`, :attr:`info_values`.

        Raises:
            ParameterError: an action of the wrong size, not finite (``continuous``), or not
                an integer of its discrete space (``levels``, ``increment``); the compiled
                step checks them, and a refused step changes no row.
        """
        self._set_actions(actions)
        self.step_fn.evaluate()
        if not self._valid.all():
            self._refuse_actions()
        self.z[...] = self._z_next
        self.obs[...] = self._obs_out

    def advance_row(self, action: Any) -> list[float]:
        """:meth:`advance` of a one-row batch (a single environment's step): the same
        operations, returning the row's :attr:`info_values` as a list (one conversion, from
        which the caller reads the reward, the flags and the terms)."""
        self._set_actions(action)
        self.step_fn.evaluate()
        values = self._values.tolist()
        if values[_VALID] == 0.0:
            self._refuse_actions()
        self.z[...] = self._z_next
        self.obs[...] = self._obs_out
        return values

    def _refuse_actions(self) -> None:
        """Raise the ParameterError of the first row whose action the compiled step refused
        (the step is then not taken: no row changes)."""
        i = int(np.flatnonzero(self._valid == 0.0)[0])
        where = f" (row {i})" if self.n > 1 else ""
        raise ParameterError(f"action {self._a[i].tolist()}{where} refused: "
                             f"{self._action_what}")

    @property
    def terminated(self) -> np.ndarray:
        """Rows whose episode the last step terminated (N,) bool (a new array)."""
        return self.info_values[:, 1] != 0.0

    @property
    def truncated(self) -> np.ndarray:
        """Rows whose episode the last step truncated (N,) bool (a new array)."""
        return self.info_values[:, 2] != 0.0

    def info(self, values: list[float], done: bool, level: str = "terms") -> dict[str, Any]:
        """The ``info`` dict of one row from its :attr:`info_values` (as a list): the per-step
        terms (``level="terms"``) and, at the end of an episode, ``is_success`` (and the
        circle's ``rms_tracking_error_m``)."""
        info = self._terms(values) if level == "terms" else {}
        if done:
            self.end_of_episode(values, info)
        return info

    def end_of_episode(self, values: list[float], info: dict[str, Any]) -> None:
        """Add the end-of-episode keys of one row's :attr:`info_values` to ``info``."""
        if self.task.target is None:
            info["rms_tracking_error_m"] = values[4]
        info["is_success"] = values[3] != 0.0

    def out_of_range(self) -> np.ndarray:
        """Rows (N,) whose state has left the task's joint range or is not finite (the
        environments' failure)."""
        q = self.x[:, list(self.model.coordinates)]
        lower = np.array([self.task.lower[i] for i in self.model.coordinates])
        upper = np.array([self.task.upper[i] for i in self.model.coordinates])
        return ~np.isfinite(self.x).all(1) | (q < lower).any(1) | (q > upper).any(1)

    def run_episodes(self, act: Callable[[int], Any]) -> Episodes:
        """Step every row from its current start to the end of its episode, with the actions
        ``act(k)`` of control step ``k`` (all rows'; a row whose episode has ended is still
        stepped until every row's has, and its figures are kept from its end): the one
        closed-loop loop of ``brachium evaluate``, ``compare`` and
        :func:`brachium.control.closed_loop`. Use ``terminate_on_success=False`` for episodes
        over the task's horizon."""
        n = self.n
        xs, us = [self.x.copy()], []
        returns = np.zeros(n)
        alive = np.ones(n, dtype=bool)
        length = np.full(n, self.n_steps)
        failed = np.zeros(n, dtype=bool)
        reached = np.zeros(n, dtype=bool)
        success = np.zeros(n, dtype=bool)
        has_target = self.task.target is not None
        for k in range(self.n_steps):
            self.advance(act(k))
            us.append(self.u.copy())
            xs.append(self.x.copy())
            returns += np.where(alive, self.reward, 0.0)
            reached |= alive & (self.dwell >= DWELL_STEPS)
            terminated, truncated = self.terminated, self.truncated
            ended = alive & (terminated | truncated)
            if ended.any():
                length[ended] = k + 1
                success[ended] = (self.dwell[ended] >= DWELL_STEPS) if has_target \
                    else self.info_values[ended, 3] != 0.0
                early = k + 1 < self.n_steps
                failed |= ended & terminated & (early | self.out_of_range())
            alive &= ~(terminated | truncated)
            if not alive.any():
                break
        return Episodes(np.array(xs), np.array(us), length, failed, returns, reached, success)

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          list[dict[str, Any]]]:
        """:meth:`advance`, returning copies ``(obs, reward, terminated, truncated, infos)``
        with every row's ``info`` dict (:meth:`info`, level ``terms``)."""
        self.advance(actions)
        terminated, truncated = self.terminated, self.truncated
        done = (terminated | truncated).tolist()
        infos = [self.info(v, d) for v, d in zip(self.info_values.tolist(), done, strict=True)]
        return self.obs.copy(), self.reward.copy(), terminated, truncated, infos


__all__ = ["Batch", "Episodes"]
