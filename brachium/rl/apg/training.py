"""Training runs of the analytic-policy-gradient learner (``brachium train ENV --algo apg``).

Adam (Kingma & Ba 2015) on θ with the gradient of the closed-loop loss
(:mod:`brachium.rl.apg.graph`) over a batch of task instances **resampled every iteration**
(iteration i draws its batch with ``numpy.random.default_rng([seed, i])``, so a resumed run
sees the same batches), full-horizon back-propagation through time (Wiedemann et al. 2023's
APG; docs/rl.md measures why the short windows with a learnt value of SHAC, Xu et al. 2022,
are not needed here), the gradient clipped to ``max_grad_norm``, the learning rate decayed on
a cosine from ``learning_rate`` to ``final_learning_rate``.

The run directory is laid out like the SB3 agents' (:mod:`brachium.rl.training`)::

    config.json            versions, seed, iterations, hyperparameters, env id and options, status
    summary.json           iterations, wall time, last evaluation, interrupted / complete
    progress.csv           time/*, train/* (loss, objective, terminal, grad_norm), rollout/*
                           (−loss as the episode return) and eval/* (success_rate: held at
                           the end on held-out instances, mean_reward = −loss)
    policy.npz             the final parameters and layer sizes
    checkpoints/           apg_<iteration>.npz: parameters, Adam's moments (the newest two)
    figures/learning_curve.png

Ctrl-C saves a checkpoint of the last completed iteration, marks the run ``interrupted`` and
re-raises; rerunning the same command resumes from it to the same parameters as an
uninterrupted run (tested); a finished run is returned as is; a directory holding another run
is refused. :func:`brachium.rl.evaluation.load_policy` gives its
:class:`~brachium.rl.evaluation.TrainedPolicy`, so ``brachium evaluate`` and ``brachium
compare`` take the run unchanged.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import time
from collections.abc import Callable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from brachium.atomic import jsonable, package_version, write_file, write_json
from brachium.errors import (
    BrachiumError,
    OutputDirectoryError,
    ParameterError,
    check_choice,
    check_int,
    unknown_option,
)
from brachium.rl.apg.graph import ClosedLoop, LossWeights, check_differentiable
from brachium.rl.apg.policy import (
    check_ramp_spread,
    fit_parameters,
    initial_parameters,
    zero_residual,
)

ALGO = "apg"
#: the hyperparameters (defaults and meaning: brachium/rl/hyperparams/apg.yml)
KEYS = ("n_iterations", "batch_size", "net_arch", "learning_rate", "final_learning_rate",
        "max_grad_norm", "terminal_weight", "range_weight", "initial_excitation", "eval_freq",
        "n_eval_episodes", "checkpoint_freq", "backend", "terminal_shape",
        "terminal_weight_start", "anneal_fraction", "initial_policy", "hold_pairs",
        "hold_floor", "policy_output", "rate_step", "rate_floor", "jerk_scale_start",
        "start_ramp_s", "start_ramp_spread")
#: the initial policies (``initial_policy``): ``fixed`` the excitation ``initial_excitation``
#: whatever the observation; ``hold`` fitted to keep the current activations
#: (:meth:`ClosedLoop.hold_pairs`)
INITIAL_POLICIES = ("fixed", "hold")
#: the policy's outputs (``policy_output``): ``action`` the action itself; ``residual`` a
#: bounded change of each excitation from the observed activation, zero at the start
#: (:func:`brachium.rl.apg.policy.residual_excitation`); ``rate`` the change of each
#: excitation's logit from the previous step's excitation, zero at the start
#: (:func:`brachium.rl.apg.policy.rate_excitation`; the environment then observes the held
#: excitations, ``observe_excitation=True``)
POLICY_OUTPUTS = ("action", "residual", "rate")
POLICY_FILE = "policy.npz"
#: Adam's moment decay rates and ε (Kingma & Ba 2015)
ADAM = (0.9, 0.999, 1e-8)


def hyperparameters(env_id: str, overrides: Mapping[str, Any] | None = None
                    ) -> dict[str, Any]:
    """The file's ``default`` entry, updated by ``env_id``'s entry and ``overrides`` (keys
    checked against :data:`KEYS`)."""
    text = resources.files("brachium.rl").joinpath("hyperparams/apg.yml").read_text()
    table = yaml.safe_load(text) or {}
    hp = {**table.get("default", {}), **(table.get(env_id) or {}), **dict(overrides or {})}
    for key in hp:
        if key not in KEYS:
            raise unknown_option("hyperparameter of apg", key, KEYS)
    for key in ("n_iterations", "batch_size", "eval_freq", "n_eval_episodes",
                "checkpoint_freq"):
        hp[key] = check_int(f"hyperparameter {key}", hp[key], low=1)
    hp["net_arch"] = [check_int("hyperparameter net_arch", w, low=1) for w in hp["net_arch"]]
    for key in ("learning_rate", "final_learning_rate", "max_grad_norm", "terminal_weight",
                "range_weight", "initial_excitation"):
        hp[key] = float(hp[key])
    if "initial_policy" in hp:
        hp["initial_policy"] = check_choice("hyperparameter initial_policy",
                                            str(hp["initial_policy"]), INITIAL_POLICIES)
    if "policy_output" in hp:
        hp["policy_output"] = check_choice("hyperparameter policy_output",
                                           str(hp["policy_output"]), POLICY_OUTPUTS)
        if hp["policy_output"] in ("residual", "rate"):
            # the residual's and the rate's start is their own (a zero change: the hold
            # exact); the file's initial_policy is for the plain output, an explicit hold is
            # refused
            if str((overrides or {}).get("initial_policy", "fixed")) == "hold":
                raise ParameterError(
                    f"hyperparameter initial_policy='hold' fits the plain output; "
                    f"policy_output={hp['policy_output']} starts from a zero change (the "
                    f"hold exact), so leave initial_policy out")
            hp["initial_policy"] = "fixed"
            # the same for the file's ramp-in (a blend of the plain output)
            given = [k for k in ("start_ramp_s", "start_ramp_spread")
                     if (overrides or {}).get(k) is not None]
            if given:
                raise ParameterError(
                    f"hyperparameter {given[0]} shapes a ramp-in, a blend of the plain output "
                    f"with the observed activations; policy_output={hp['policy_output']} "
                    f"starts from a zero change (the hold exact), so leave {given[0]} out")
            hp.pop("start_ramp_s", None)
            hp.pop("start_ramp_spread", None)
    if "rate_step" in hp:
        hp["rate_step"] = float(hp["rate_step"])
        if not 0 < hp["rate_step"] <= 20:
            raise ParameterError(f"hyperparameter rate_step must lie in (0, 20] (the change "
                                 f"of the excitation's logit per step), got {hp['rate_step']}")
    if "rate_floor" in hp:
        hp["rate_floor"] = float(hp["rate_floor"])
        if not 0 < hp["rate_floor"] < 0.5:
            raise ParameterError(f"hyperparameter rate_floor must lie in (0, 0.5), got "
                                 f"{hp['rate_floor']}")
    if "hold_floor" in hp:
        hp["hold_floor"] = float(hp["hold_floor"])
        if not 0 < hp["hold_floor"] < 1:
            raise ParameterError(f"hyperparameter hold_floor must lie in (0, 1), got "
                                 f"{hp['hold_floor']}")
    if "hold_pairs" in hp:
        hp["hold_pairs"] = check_int("hyperparameter hold_pairs", hp["hold_pairs"], low=1)
    if hp.get("start_ramp_spread") is not None:
        hp["start_ramp_spread"] = check_ramp_spread(hp["start_ramp_spread"])
        if hp.get("start_ramp_s") is None:
            # a learnt pace needs the ramp-in: given without one it is refused, the file's
            # is dropped with the file's ramp-in (--hp start_ramp_s=null)
            if float((overrides or {}).get("start_ramp_spread") or 0.0) > 0:
                raise ParameterError("hyperparameter start_ramp_spread learns the pace of a "
                                     "ramp-in; give start_ramp_s (its time constant at the "
                                     "start, s) too")
            hp.pop("start_ramp_spread")
    for key in ("terminal_weight_start", "anneal_fraction", "jerk_scale_start",
                "start_ramp_s"):
        if hp.get(key) is not None:
            hp[key] = float(hp[key])
            if hp[key] <= 0:
                raise ParameterError(f"hyperparameter {key} must be > 0, got {hp[key]}")
    return hp


def plan(env_id: str, *, timesteps: int | None = None, seed: int = 0,
         hp: Mapping[str, Any] | None = None, **env_options: Any) -> dict[str, Any]:
    """The validated settings of a run (nothing written or compiled). ``timesteps``, if
    given, sets the iterations: ⌈timesteps / (batch_size × steps per episode)⌉."""
    from brachium.rl import ENVIRONMENTS, environment_config

    if env_id not in ENVIRONMENTS:
        raise unknown_option("environment", env_id, ENVIRONMENTS)
    params = hyperparameters(env_id, hp)
    seed = check_int("seed", seed, low=0)
    if params.get("policy_output") == "rate":
        # the rate policy acts on the previous excitations: the environment observes them
        if env_options.get("observe_excitation", True) is not True:
            raise ParameterError("policy_output=rate needs the environment option "
                                 "observe_excitation=True (the policy acts on the previous "
                                 f"excitations), got {env_options['observe_excitation']!r}")
        env_options = {**env_options, "observe_excitation": True}
    config = environment_config(env_id, env_options)
    check_differentiable(config)
    if timesteps is not None:
        timesteps = check_int("timesteps", timesteps, low=1)
        from brachium.tasks import family

        task = family(config.family).build(**dict(config.task_options), **dict(config.fixed))
        steps = max(1, round(task.duration / config.control_dt))
        params["n_iterations"] = max(1, math.ceil(timesteps / (params["batch_size"] * steps)))
    return {"env_id": env_id, "algo": ALGO, "seed": int(seed),
            "n_iterations": params["n_iterations"], "hyperparameters": jsonable(params),
            "env_options": jsonable(dict(env_options))}


def _identity(run: Mapping[str, Any]) -> dict[str, Any]:
    keys = ("env_id", "algo", "seed", "n_iterations", "hyperparameters", "env_options")
    return {k: run.get(k) for k in keys}


def _previous(out: Path, run: Mapping[str, Any]) -> dict[str, Any] | None:
    if not out.exists():
        return None
    if not out.is_dir():
        raise OutputDirectoryError(f"--out {out} is a file, not a run directory")
    path = out / "config.json"
    if not path.exists():
        if any(out.iterdir()):
            raise OutputDirectoryError(f"--out {out} is not empty and holds no training run "
                                       "(no config.json); choose another directory")
        return None
    from brachium.runs import previous_config

    return previous_config(out, run, _identity)


def closed_loop(run: Mapping[str, Any]) -> ClosedLoop:
    """The :class:`ClosedLoop` of a run's environment, policy size and loss weights."""
    from brachium.rl import environment_config

    config = environment_config(run["env_id"], run["env_options"])
    hp = run["hyperparameters"]
    return ClosedLoop(config, hp["net_arch"],
                      LossWeights(hp["terminal_weight"], hp["range_weight"],
                                  str(hp.get("terminal_shape", "quadratic"))),
                      residual=hp.get("policy_output", "action") == "residual",
                      rate=(float(hp.get("rate_step", 1.0)), float(hp.get("rate_floor", 1e-3)))
                      if hp.get("policy_output", "action") == "rate" else None,
                      scaled_terms=("jerk",) if hp.get("jerk_scale_start") is not None else (),
                      ramp_s=hp.get("start_ramp_s"),
                      ramp_spread=float(hp.get("start_ramp_spread") or 0.0))


def terminal_weight(hp: Mapping[str, Any], iteration: int) -> float:
    """w_T at ``iteration``: a continuation (homotopy) from ``terminal_weight_start`` to
    ``terminal_weight``, geometric over the first ``anneal_fraction`` of the iterations,
    then constant (without ``terminal_weight_start``: ``terminal_weight`` throughout). A small
    start lets the effort shape the early policy (the arm's passive swing, as in the OCP)
    before the final-state term takes over."""
    return _continuation(hp, iteration, hp.get("terminal_weight_start"),
                         float(hp["terminal_weight"]))


def jerk_scale(hp: Mapping[str, Any], iteration: int) -> float:
    """The multiplier of the task's jerk weight in the loss at ``iteration``: from
    ``jerk_scale_start`` to 1, geometric over the first ``anneal_fraction`` of the
    iterations (a continuation: a large jerk weight first, so that the early policy learns
    to start smoothly from the holding activations, then the task's own weight; the
    objective reported and scored is always the task's)."""
    return _continuation(hp, iteration, hp.get("jerk_scale_start"), 1.0)


def _continuation(hp: Mapping[str, Any], iteration: int, w0: Any, w1: float) -> float:
    """w0 → w1 geometric over the first ``anneal_fraction`` of ``n_iterations``, then w1
    (w1 throughout without w0)."""
    if w0 is None or float(w0) == w1:
        return w1
    span = max(float(hp.get("anneal_fraction", 0.5)) * int(hp["n_iterations"]), 1.0)
    f = min(iteration / span, 1.0)
    return float(w0) * (w1 / float(w0)) ** f


def learning_rate(hp: Mapping[str, Any], iteration: int) -> float:
    """The cosine schedule at ``iteration`` (0-based) of ``n_iterations``."""
    n = max(int(hp["n_iterations"]) - 1, 1)
    lo, hi = hp["final_learning_rate"], hp["learning_rate"]
    return lo + 0.5 * (hi - lo) * (1 + math.cos(math.pi * min(iteration, n) / n))


def _checkpoints(out: Path) -> list[tuple[int, Path]]:
    found = []
    for path in (out / "checkpoints").glob("apg_*.npz"):
        try:
            found.append((int(path.stem.split("_")[1]), path))
        except ValueError:
            continue
    return sorted(found)


def _save_checkpoint(out: Path, state: Mapping[str, Any]) -> None:
    directory = out / "checkpoints"
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"apg_{int(state['iteration']):06d}.npz"
    write_file(path, lambda f: np.savez(f, **{k: np.asarray(v) for k, v in state.items()}))
    for _, old in _checkpoints(out)[:-2]:
        old.unlink(missing_ok=True)


def _write_progress(out: Path, rows: list[dict[str, float]]) -> None:
    fields: list[str] = []
    for row in rows:
        fields += [k for k in row if k not in fields]
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=fields)
    writer.writeheader()
    writer.writerows(rows)
    write_file(out / "progress.csv", text.getvalue().encode())


def _read_progress_rows(out: Path, upto: int) -> list[dict[str, float]]:
    path = out / "progress.csv"
    if not path.exists() or not path.stat().st_size:
        return []
    with path.open(newline="") as f:
        rows = [{k: float(v) for k, v in r.items() if v not in ("", None)}
                for r in csv.DictReader(f)]
    return [r for r in rows if r.get("time/iterations", math.inf) <= upto]


def held(loop: ClosedLoop, s_end: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Per episode (rows of ``s_end``, ``c``): in the target band at the final time (the
    scoring path's ``success`` for a task without a hold window)."""
    target, model = loop.task.target, loop.model
    if target is None:
        return np.ones(len(s_end), dtype=bool)
    lo, hi = target.instance_slice
    if target.kind == "state":
        src, idx = s_end[:, slice(*loop._layout["x"])], model.state_index
    else:
        src, idx = s_end[:, slice(*loop._layout["y"])], loop.outputs.index
    value = src[:, [idx(n) for n in target.names]]
    dist = np.linalg.norm(value - c[:, lo:hi], axis=1)
    speed = np.linalg.norm(src[:, [idx(n) for n in target.speed_names]], axis=1) \
        if target.speed_names else np.zeros(len(dist))
    return (dist <= target.tolerance) & (speed <= target.speed_tolerance)


def train_apg(env_id: str, *, out: str | Path, timesteps: int | None = None,
              n_envs: int | None = None, seed: int = 0, hp: Mapping[str, Any] | None = None,
              demonstrations: Any = None, progress: bool = True,
              callback: Callable[[int, np.ndarray], None] | None = None,
              **env_options: Any) -> Path:
    """Train the MLP policy by analytic policy gradients into the run directory ``out``.

    Args:
        env_id: a registered environment.
        out: the run directory (see the module docstring); an interrupted run resumes.
        timesteps: sets the iterations from a transition budget (see :func:`plan`).
        n_envs: if given, the batch size (episodes per gradient; ``--n-envs``).
        seed: seeds θ's initialisation, the batches (``[seed, i]``) and the held-out
            evaluation instances (``seed + 10_000``).
        hp: hyperparameter overrides (:data:`KEYS`).
        progress: print one line per evaluation.
        callback: called as ``callback(iteration, theta)`` after each completed iteration
            (a test raises KeyboardInterrupt from it).
        demonstrations: not supported (behaviour cloning is ppo's and sac's): refused.
        **env_options: environment options (``continuous`` actions only).

    Returns:
        ``out``.

    Raises:
        NoGradientError: ``action_mode`` ``increment`` or ``levels``.
        BrachiumError: demonstrations or a callback that is not a callable.
    """
    if demonstrations is not None:
        raise BrachiumError("algorithm 'apg' does not take demonstrations (--teacher-ocp): "
                            "behaviour cloning is implemented for ppo and sac")
    if callback is not None and not callable(callback):
        raise BrachiumError("algorithm 'apg' takes a callable callback(iteration, theta), "
                            f"not {type(callback).__name__} (SB3 callbacks are ppo's, sac's, "
                            "dqn's)")
    if n_envs is not None:
        hp = {**dict(hp or {}), "batch_size": check_int("n_envs", n_envs, low=1)}
    run = plan(env_id, timesteps=timesteps, seed=seed, hp=hp, **env_options)
    out = Path(out)
    previous = _previous(out, run)
    status = (previous or {}).get("status", {})
    if status.get("complete") and (out / POLICY_FILE).exists():
        return out
    hp_ = run["hyperparameters"]
    loop = closed_loop(run)
    backend = str(hp_.get("backend", "auto"))
    out.mkdir(parents=True, exist_ok=True)
    started = time.time()
    t_compile = time.perf_counter()
    gradient = loop.compiled("gradient", hp_["batch_size"], backend)
    n_eval = hp_["n_eval_episodes"]
    forward = loop.compiled("forward", n_eval, backend)
    compile_s = time.perf_counter() - t_compile
    eval_opts = loop.sample(np.random.default_rng(seed + 10_000), n_eval)
    eval_x0, eval_c = loop.instances(eval_opts)
    # the loss functions' w input: w_T, then the jerk's multiplier when it is scheduled
    scaled = bool(loop.scaled_terms)

    def weights_in(w_t: float, scale: float = 1.0) -> np.ndarray:
        return np.array([w_t, scale]) if scaled else np.atleast_1d(w_t)

    w_final = weights_in(hp_["terminal_weight"])

    found = _checkpoints(out)
    if found:
        with np.load(found[-1][1]) as data:
            state = {k: data[k].copy() for k in data.files}
        iteration = int(state["iteration"])
    else:
        theta = initial_parameters(loop.arch, np.random.default_rng(seed),
                                   hp_["initial_excitation"], loop.config.action_map)
        if loop.arch.residual or loop.arch.rate is not None:
            theta = zero_residual(loop.arch, theta)
        elif hp_.get("initial_policy", "fixed") == "hold":
            # a ramp-in's plain output is fitted (the ramp holds the start by itself; a
            # learnt pace's parameters, after the MLP's, stay zero: the pace τ)
            n_mlp = loop.arch.n_mlp
            mlp, fit_mse = fit_parameters(dataclasses.replace(loop.arch, ramp=None),
                                          theta[:n_mlp], *loop.hold_pairs(
                np.random.default_rng([seed, 1]), int(hp_.get("hold_pairs", 2048)),
                float(hp_.get("hold_floor", 0.02))))
            theta = np.concatenate([mlp, theta[n_mlp:]])
            status = {**status, "hold_fit_mse": fit_mse}
        state = {"theta": theta, "m": np.zeros_like(theta), "v": np.zeros_like(theta),
                 "iteration": 0}
        iteration = 0
    rows = _read_progress_rows(out, iteration) if found else []
    config = {**run, "versions": {"brachium": package_version("brachium"),
                                  "numpy": np.__version__,
                                  "casadi": __import__("casadi").__version__},
              "architecture": {"n_obs": loop.arch.n_obs, "hidden": list(loop.arch.hidden),
                               "n_act": loop.arch.n_act, "n_params": loop.arch.n_params,
                               "residual": list(loop.arch.residual),
                               "rate": jsonable(dataclasses.asdict(loop.arch.rate))
                               if loop.arch.rate is not None else None,
                               "ramp": jsonable(dataclasses.asdict(loop.arch.ramp))
                               if loop.arch.ramp is not None else None},
              "backend": gradient.backend,
              "status": {"complete": False, "interrupted": False,
                         "wall_time_s": float(status.get("wall_time_s", 0.0)),
                         "compile_time_s": compile_s,
                         "hold_fit_mse": status.get("hold_fit_mse"),
                         "resumed_from": iteration if found else None}}
    write_json(out / "config.json", config)
    beta1, beta2, eps = ADAM
    n_steps = loop.n_steps
    batch = hp_["batch_size"]
    wall0 = config["status"]["wall_time_s"]

    def evaluate_now() -> dict[str, float]:
        _, episodes, s_end = forward.rows(state["theta"], eval_x0, eval_c, w_final)
        ok = held(loop, s_end, eval_c)
        return {"eval/mean_reward": -float(np.mean(episodes[:, 0])),
                "eval/objective": float(np.mean(episodes[:, 1])),
                "eval/terminal": float(np.mean(episodes[:, 2])),
                "eval/success_rate": float(np.mean(ok))}

    try:
        while iteration < run["n_iterations"]:
            rng = np.random.default_rng([seed, iteration])
            x0, c = loop.instances(loop.sample(rng, batch))
            loss, grad = gradient.rows(state["theta"], x0, c,
                                       weights_in(terminal_weight(hp_, iteration),
                                                  jerk_scale(hp_, iteration)))
            grad = grad.ravel()
            norm = float(np.linalg.norm(grad))
            if not math.isfinite(norm):
                raise FloatingPointError(f"apg: non-finite gradient at iteration {iteration}")
            g = grad * min(1.0, hp_["max_grad_norm"] / max(norm, 1e-300))
            lr = learning_rate(hp_, iteration)
            t = iteration + 1
            m = beta1 * state["m"] + (1 - beta1) * g
            v = beta2 * state["v"] + (1 - beta2) * g * g
            step = lr * (m / (1 - beta1**t)) / (np.sqrt(v / (1 - beta2**t)) + eps)
            state = {"theta": state["theta"] - step, "m": m, "v": v, "iteration": t}
            iteration = t
            row = {"time/iterations": t, "time/episodes": t * batch,
                   "time/total_timesteps": t * batch * n_steps,
                   "time/time_elapsed": wall0 + time.time() - started,
                   "train/loss": float(loss.ravel()[0]), "train/grad_norm": norm,
                   "train/terminal_weight": terminal_weight(hp_, iteration - 1),
                   "train/learning_rate": lr,
                   "rollout/ep_rew_mean": -float(loss.ravel()[0])}
            if scaled:
                row["train/jerk_scale"] = jerk_scale(hp_, iteration - 1)
            if t % hp_["eval_freq"] == 0 or t == run["n_iterations"]:
                row.update(evaluate_now())
                if progress:
                    print(f"apg {t}/{run['n_iterations']}: loss {row['train/loss']:.4g}, "
                          f"held {100 * row['eval/success_rate']:.0f} %, eval objective "
                          f"{row['eval/objective']:.4g}", flush=True)
            rows.append(row)
            if t % hp_["checkpoint_freq"] == 0:
                _save_checkpoint(out, state)
                _write_progress(out, rows)
            if callback is not None:
                callback(t, state["theta"])
    except KeyboardInterrupt:
        _save_checkpoint(out, state)
        _finish(out, config, rows, started, interrupted=True, iteration=iteration)
        raise
    write_file(out / POLICY_FILE, lambda f: np.savez(
        f, theta=state["theta"], n_obs=loop.arch.n_obs, hidden=np.array(loop.arch.hidden),
        n_act=loop.arch.n_act, residual=np.array(loop.arch.residual, dtype=int),
        **_rate_arrays(loop.arch)))
    _finish(out, config, rows, started, interrupted=False, iteration=iteration)
    return out


def _rate_arrays(arch: Any) -> dict[str, np.ndarray]:
    """A rate policy's :class:`~brachium.rl.apg.policy.RateOutput` or a ramp-in's
    :class:`~brachium.rl.apg.policy.RampIn` as ``policy.npz`` arrays (none for the others;
    :func:`brachium.rl.evaluation.load_apg_policy` reads them)."""
    rp = arch.ramp
    if rp is not None:
        return {"ramp_start": np.array(rp.start, dtype=int), "ramp_time": np.array(rp.time),
                "ramp_tau": np.array(rp.tau), "ramp_spread": np.array(rp.spread)}
    rt = arch.rate
    if rt is None:
        return {}
    return {"rate_previous": np.array(rt.previous, dtype=int),
            "rate_start": np.array(rt.start, dtype=int), "rate_time": np.array(rt.time),
            "rate_step": np.array(rt.step), "rate_floor": np.array(rt.floor)}


def _finish(out: Path, config: dict[str, Any], rows: list[dict[str, float]], started: float,
            *, interrupted: bool, iteration: int) -> None:
    from brachium.rl.learning_curve import learning_curve_figure

    wall = config["status"]["wall_time_s"] + time.time() - started
    config["status"].update(complete=not interrupted, interrupted=interrupted,
                            wall_time_s=wall, iterations=int(iteration))
    _write_progress(out, rows)
    try:
        learning_curve_figure(out, f"apg on {config['env_id']}")
    except Exception as error:  # a figure must not lose the run: recorded in config.json
        config["status"]["figure_error"] = repr(error)
    write_json(out / "config.json", config)
    summary = {"env_id": config["env_id"], "algo": ALGO, "seed": config["seed"],
               "iterations": int(iteration), "target_iterations": config["n_iterations"],
               "episodes": int(iteration) * config["hyperparameters"]["batch_size"],
               "wall_time_s": wall, "complete": not interrupted, "interrupted": interrupted}
    evals = [r for r in rows if "eval/success_rate" in r]
    if evals:
        summary["last_eval_success_rate"] = evals[-1]["eval/success_rate"]
        summary["last_eval_mean_reward"] = evals[-1]["eval/mean_reward"]
    write_json(out / "summary.json", summary)


__all__ = ["ALGO", "KEYS", "POLICY_FILE", "POLICY_OUTPUTS", "closed_loop", "held",
           "hyperparameters", "jerk_scale", "learning_rate", "plan", "train_apg"]
