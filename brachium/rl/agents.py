"""The learning algorithms: SB3's PPO, SAC and DQN, and double DQN.

Double DQN (van Hasselt, Guez & Silver, "Deep reinforcement learning with double Q-learning",
AAAI 2016) replaces DQN's target ``r + γ max_a Q_target(s', a)`` by
``r + γ Q_target(s', argmax_a Q_online(s', a))``: the online network chooses the action, the
target network values it, which removes the max operator's overestimation bias. SB3's ``DQN``
is the vanilla one (its docs; issues #487 and #1737), so :class:`DoubleDQN` subclasses it and
overrides :meth:`DoubleDQN.train`. Noorani et al. 2025 train this agent on the elbow.

:class:`WarmStartSAC` is SB3's SAC (Haarnoja et al. 2018, arXiv 1812.05905) with two options
for a run that starts from a trained policy (``--init-from``): the ``learning_starts``
warm-up transitions collected by the initial policy instead of uniform random actions, and
critic-only gradient steps (the actor's learning rate 0) until ``actor_starts`` transitions.

Hyperparameters per (environment, algorithm) live in YAML files shipped in the package
(``brachium/rl/hyperparams/<algo>.yml``, rl-zoo3's layout: one mapping per environment id with
``n_envs``, ``n_timesteps``, ``policy``, ``policy_kwargs``, ``normalize``, ``env_kwargs`` and the
algorithm's own keyword arguments), read by :func:`hyperparameters`.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Iterator, Mapping
from importlib import resources
from typing import Any

import numpy as np
import torch as th
import yaml
from gymnasium import spaces
from stable_baselines3 import DQN, PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from brachium.errors import BrachiumError, ParameterError, check_choice, unknown_option


class AlgorithmError(BrachiumError, ValueError):
    """An algorithm that cannot take the environment's action space."""


class DoubleDQN(DQN):
    """DQN with the double-Q target (van Hasselt et al. 2016), otherwise SB3's DQN.

    Args:
        exploration_decay: if given, ε = max(``exploration_final_eps``,
            ``exploration_initial_eps`` × decay^episodes), decayed per finished episode as in
            Noorani et al. 2025 (0.998), instead of SB3's linear schedule over the training
            fraction.
        *args, **kwargs: those of :class:`stable_baselines3.DQN`.
    """

    def __init__(self, *args: Any, exploration_decay: float | None = None,
                 **kwargs: Any) -> None:
        if exploration_decay is not None and not 0 < exploration_decay <= 1:
            raise ParameterError(f"exploration_decay must lie in (0, 1], got "
                                 f"{exploration_decay}")
        self.exploration_decay = exploration_decay
        super().__init__(*args, **kwargs)

    def _on_step(self) -> None:
        super()._on_step()
        if self.exploration_decay is not None:
            self.exploration_rate = max(
                self.exploration_final_eps,
                self.exploration_initial_eps * self.exploration_decay**self._episode_num)
            self.logger.record("rollout/exploration_rate", self.exploration_rate)

    def td_target(self, replay_data: ReplayBufferSamples) -> th.Tensor:
        """The double-Q TD target (batch, 1) of a replay sample: ``r + (1 - done) γ_k
        Q_target(s', argmax_a Q_online(s', a))``, γ_k the sample's ``discounts`` (n-step
        replay) when the buffer gives them, else γ."""
        discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
        with th.no_grad():
            best = self.q_net(replay_data.next_observations).argmax(dim=1, keepdim=True)
            next_q = th.gather(self.q_net_target(replay_data.next_observations), 1, best)
            return replay_data.rewards + (1 - replay_data.dones) * discounts * next_q

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """SB3's ``DQN.train`` with :meth:`td_target` as the target (Huber loss, gradient
        clipping, learning-rate schedule and logging unchanged)."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        losses = []
        for _ in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            target_q_values = self.td_target(replay_data)
            current_q_values = th.gather(self.q_net(replay_data.observations), dim=1,
                                         index=replay_data.actions.long())
            loss = th.nn.functional.smooth_l1_loss(current_q_values, target_q_values)
            losses.append(loss.item())
            self.policy.optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", float(np.mean(losses)))


#: how SAC's ``learning_starts`` warm-up transitions are chosen
WARMUP_ACTIONS = ("uniform", "policy")


class WarmStartSAC(SAC):
    """SB3's SAC, with its defaults SB3's SAC exactly; for a run from a trained policy:

    Args:
        warmup_actions: ``uniform`` (SB3: the ``learning_starts`` warm-up transitions from
            uniform random actions) or ``policy`` (from the current, i.e. initial, stochastic
            policy: the replay holds the initial policy's transitions).
        actor_starts: transitions before the actor's first change: until then the gradient
            steps train the critic (and the entropy coefficient) with the actor's learning
            rate 0, so the critic learns the initial policy's values before the actor follows
            its gradient. 0: the actor learns from the first gradient step (SB3).
        actor_learning_rate: the actor's constant learning rate (from ``actor_starts`` on);
            None: SB3's, the ``learning_rate`` schedule of the critics.
        *args, **kwargs: those of :class:`stable_baselines3.SAC`.
    """

    def __init__(self, *args: Any, warmup_actions: str = "uniform", actor_starts: int = 0,
                 actor_learning_rate: float | None = None, **kwargs: Any) -> None:
        self.warmup_actions = check_choice("warmup_actions", warmup_actions, WARMUP_ACTIONS)
        if isinstance(actor_starts, bool) or not isinstance(actor_starts, int) or \
                actor_starts < 0:
            raise ParameterError(f"actor_starts must be an integer >= 0 (transitions), got "
                                 f"{actor_starts!r}")
        self.actor_starts = actor_starts
        if actor_learning_rate is not None and (isinstance(actor_learning_rate, bool) or not (
                isinstance(actor_learning_rate, int | float) and 0 < actor_learning_rate <= 10)):
            raise ParameterError(f"actor_learning_rate must be a number in (0, 10] or None, "
                                 f"got {actor_learning_rate!r}")
        self.actor_learning_rate = actor_learning_rate
        super().__init__(*args, **kwargs)

    def _sample_action(self, learning_starts: int, action_noise: Any = None,
                       n_envs: int = 1) -> tuple[np.ndarray, np.ndarray]:
        if self.warmup_actions == "policy":
            learning_starts = 0  # SB3 samples the policy from learning_starts on
        return super()._sample_action(learning_starts, action_noise, n_envs)

    def _update_learning_rate(self, optimizers: Any) -> None:
        super()._update_learning_rate(optimizers)
        rate = self.actor_learning_rate
        if self.num_timesteps < self.actor_starts:  # the critic alone (Adam: a 0 step)
            rate = 0.0
        if rate is not None:
            for group in self.actor.optimizer.param_groups:
                group["lr"] = float(rate)


#: the algorithms by name
ALGOS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": WarmStartSAC, "dqn": DQN,
                                         "ddqn": DoubleDQN}
#: the action spaces each algorithm takes
ACCEPTS: dict[str, tuple[type[spaces.Space], ...]] = {
    "ppo": (spaces.Box, spaces.Discrete, spaces.MultiDiscrete),
    "sac": (spaces.Box,),
    "dqn": (spaces.Discrete,),
    "ddqn": (spaces.Discrete,),
}
#: the action mode to choose for each space kind (for the error message)
_MODE_OF = {spaces.Box: "continuous", spaces.Discrete: "increment",
            spaces.MultiDiscrete: "levels"}


def algorithm(name: str) -> type[BaseAlgorithm]:
    """The SB3 class of algorithm ``name`` (UnknownOptionError with a suggestion otherwise)."""
    return ALGOS[check_choice("algorithm", name, ALGOS)]


#: SB3's warning when a saved n-step model is rebuilt: spurious there (see :func:`load_model`)
_N_STEP_REBUILD = (r"`n_steps=\d+` is ignored because a custom `replay_buffer_class` "
                   r"\(`NStepReplayBuffer`\) was passed")


def load_model(name: str, path: Any, **kwargs: Any) -> BaseAlgorithm:
    """SB3's ``load`` of a saved model of algorithm ``name`` (``kwargs``: SB3's, e.g. ``env``).

    A saved n-step SAC or DQN model names SB3's ``NStepReplayBuffer`` as its buffer class, with
    its ``n_steps`` and ``gamma`` in ``replay_buffer_kwargs``; rebuilding it, SB3 warns that
    ``n_steps`` "is ignored", although the buffer it rebuilds is that same n-step one. That one
    warning is silenced here; every other warning of the load is kept."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=_N_STEP_REBUILD, category=UserWarning)
        return algorithm(name).load(path, **kwargs)


def _check_kind(algo: str, kind: type[spaces.Space], action_mode: str) -> None:
    algorithm(algo)
    if not issubclass(kind, ACCEPTS[algo]):
        modes = sorted({_MODE_OF[accepted] for accepted in ACCEPTS[algo]})
        raise AlgorithmError(
            f"algorithm {algo!r} cannot take the {kind.__name__} actions of "
            f"action_mode={action_mode!r}; use action_mode "
            f"{' or '.join(repr(m) for m in modes)} with {algo!r}")


def check_action_space(algo: str, space: spaces.Space, action_mode: str) -> None:
    """Raise :class:`AlgorithmError` (one line, naming both) if ``algo`` cannot take
    ``space`` (the ``action_mode``'s space)."""
    _check_kind(algo, type(space), action_mode)


def check_action_mode(algo: str, action_mode: str) -> None:
    """:func:`check_action_space` for the space of ``action_mode`` (continuous: Box,
    increment: Discrete, levels: MultiDiscrete), without building an environment."""
    kinds = {mode: kind for kind, mode in _MODE_OF.items()}
    _check_kind(algo, kinds[action_mode], action_mode)


# --------------------------------------------------------------------------- hyperparameters

#: keys of a hyperparameter entry read by the training loop (the others go to the algorithm)
TRAIN_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_kwargs", "eval_freq",
              "n_eval_episodes", "checkpoint_freq", "bc_epochs", "bc_lr", "bc_batch_size")
ACTIVATIONS = {"relu": th.nn.ReLU, "tanh": th.nn.Tanh, "elu": th.nn.ELU,
               "leaky_relu": th.nn.LeakyReLU}


#: torch's intra-op threads while an agent trains. The policies are MLPs of a few thousand
#: parameters, too small to gain from threads; on a loaded machine (several seeds or trials at
#: once, each with torch's default of one thread per core) the threads wait for each other:
#: measured on 2 cores at load average 12, one Adam step of a 64×64 MLP on 256 samples took
#: 18 ms with one thread and 790 ms with two.
TORCH_THREADS = 1


@contextlib.contextmanager
def torch_threads(n: int = TORCH_THREADS) -> Iterator[int]:
    """Run the block with ``n`` torch intra-op threads; the previous number is restored."""
    before = th.get_num_threads()
    th.set_num_threads(n)
    try:
        yield n
    finally:
        th.set_num_threads(before)


def hyperparameter_file(algo: str) -> str:
    """The text of ``hyperparams/<algo>.yml`` shipped in the package."""
    algorithm(algo)
    return resources.files("brachium.rl").joinpath(f"hyperparams/{algo}.yml").read_text()


def hyperparameters(env_id: str, algo: str, overrides: Mapping[str, Any] | None = None
                    ) -> dict[str, Any]:
    """The hyperparameters of ``algo`` on ``env_id``: the file's ``default`` entry, updated by
    the environment's entry, updated by ``overrides`` (keys checked against the algorithm's
    constructor and :data:`TRAIN_KEYS`)."""
    table = yaml.safe_load(hyperparameter_file(algo)) or {}
    hp: dict[str, Any] = {**table.get("default", {}), **table.get(env_id, {})}
    for key, value in (overrides or {}).items():
        if key == "policy_kwargs" and isinstance(value, Mapping):
            value = {**hp.get("policy_kwargs", {}), **value}
        hp[key] = value
    import inspect

    accepted = set().union(*(inspect.signature(c.__init__).parameters
                             for c in ALGOS[algo].__mro__[:2] if "__init__" in vars(c)))
    accepted -= {"self", "env", "policy", "args", "kwargs", "_init_setup_model"}
    for key in hp:
        if key not in accepted and key not in TRAIN_KEYS:
            raise unknown_option(f"hyperparameter of {algo}", key, [*accepted, *TRAIN_KEYS])
    check_hyperparameters(hp)
    for key in ("n_envs", "n_timesteps"):
        if key in hp:
            hp[key] = int(hp[key])
    return hp


def parse_value(text: str) -> Any:
    """A ``--hp key=value`` or ``--option key=value`` value (the parser of
    :func:`brachium.cli.args.key_values`): YAML (numbers, booleans, lists, flow mappings), with
    ``1e-3``-style floats that YAML 1.1 reads as strings converted. ParameterError for an
    empty value or YAML that does not parse (``{net_arch: [32``)."""
    if not text.strip():
        raise ParameterError("must have a value after '=' (YAML: a number, true/false, a "
                             "list or a mapping), got ''")
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        problem = " ".join(str(getattr(exc, "problem", None) or exc).split())
        raise ParameterError(f"must be a YAML value, got {text!r} ({problem})") from None
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def _real(low: float, high: float, *, low_open: bool = False, high_open: bool = False,
          schedule_ok: bool = False) -> Any:
    """A check of a real hyperparameter in the interval (``lin_<v>`` allowed with
    ``schedule_ok``); returns an error text or None."""

    def check(value: Any) -> str | None:
        if schedule_ok and isinstance(value, str) and value.startswith("lin_"):
            try:
                value = float(value.removeprefix("lin_"))
            except ValueError:
                return "must be a number or lin_<number>"
        if isinstance(value, bool) or not isinstance(value, int | float):
            return "must be a number" + (" or lin_<number>" if schedule_ok else "")
        if not math.isfinite(value):
            return "must be finite"
        below = value <= low if low_open else value < low
        above = value >= high if high_open else value > high
        if below or above:
            return (f"must be in {'(' if low_open else '['}{low:g}, {high:g}"
                    f"{')' if high_open else ']'}")
        return None

    return check


def _whole(low: int, high: int = 10**12, *, also: tuple[int, ...] = ()) -> Any:
    """A check of an integer hyperparameter in ``[low, high]`` (or one of ``also``)."""

    def check(value: Any) -> str | None:
        if isinstance(value, float) and math.isfinite(value) and value.is_integer():
            value = int(value)  # YAML reads 3e5 as a float
        if isinstance(value, bool) or not isinstance(value, int):
            return "must be an integer"
        if value in also:
            return None
        if not low <= value <= high:
            extra = "".join(f" or {v}" for v in also)
            return f"must be an integer in [{low}, {high}]{extra}"
        return None

    return check


def _train_freq(value: Any) -> str | None:
    if isinstance(value, list | tuple) and len(value) == 2:
        return _whole(1)(value[0]) or (None if value[1] in ("step", "episode")
                                       else "unit must be 'step' or 'episode'")
    return _whole(1)(value)


def _ent_coef(value: Any) -> str | None:
    if isinstance(value, str) and value.startswith("auto"):
        rest = value.removeprefix("auto").removeprefix("_")
        try:
            ok = rest == "" or float(rest) > 0
        except ValueError:
            ok = False
        return None if ok else "must be a number >= 0, auto or auto_<number > 0>"
    return _real(0, 1e6)(value)


#: the keys a ``normalize`` mapping may hold: VecNormalize's own arguments (``gamma`` is the
#: agent's)
NORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "epsilon")


def _normalize(value: Any) -> str | None:
    if not isinstance(value, bool | Mapping):
        return "must be true, false or a mapping"
    unknown = [k for k in value if k not in NORMALIZE_KEYS] if isinstance(value, Mapping) else []
    if unknown:  # e.g. {norm_obs:false} without a space is YAML's key 'norm_obs:false'
        return (f"has the key {unknown[0]!r}; allowed: {', '.join(NORMALIZE_KEYS)} "
                "(YAML needs a space after the colon: {norm_obs: false})")
    return None


def _policy_kwargs(value: Any) -> str | None:
    if not isinstance(value, Mapping):
        return "must be a mapping, e.g. {net_arch: [64, 64]}"
    arch = value.get("net_arch")
    layers = list(arch.values()) if isinstance(arch, Mapping) else [arch]
    for layer in layers if arch is not None else []:
        if not isinstance(layer, list) or not layer or \
                any(_whole(1, 100_000)(n) is not None for n in layer):
            return f"net_arch must be a list of layer sizes (integers >= 1), got {arch!r}"
    if "activation_fn" in value and value["activation_fn"] not in ACTIVATIONS:
        return (f"activation_fn must be one of {', '.join(ACTIVATIONS)}, got "
                f"{value['activation_fn']!r}")
    return None


#: the checks of the hyperparameters' values: key -> value -> error text or None
HYPERPARAMETER_CHECKS: dict[str, Any] = {
    "learning_rate": _real(0, 10, low_open=True, schedule_ok=True),
    "clip_range": _real(0, 10, low_open=True, schedule_ok=True),
    "gamma": _real(0, 1), "gae_lambda": _real(0, 1), "tau": _real(0, 1, low_open=True),
    "ent_coef": _ent_coef, "vf_coef": _real(0, 1e6), "max_grad_norm": _real(0, 1e6, low_open=True),
    "exploration_fraction": _real(0, 1), "exploration_initial_eps": _real(0, 1),
    "exploration_final_eps": _real(0, 1), "exploration_decay": _real(0, 1, low_open=True),
    "bc_lr": _real(0, 10, low_open=True),
    # n_steps: PPO's rollout per row, or the n-step return of DQN and SAC (1: one step)
    "n_steps": _whole(1), "batch_size": _whole(1), "n_epochs": _whole(1),
    "buffer_size": _whole(1), "learning_starts": _whole(0), "train_freq": _train_freq,
    "gradient_steps": _whole(1, also=(-1,)), "target_update_interval": _whole(1),
    "n_envs": _whole(1, 4096), "n_timesteps": _whole(1), "eval_freq": _whole(1),
    "n_eval_episodes": _whole(1, 100_000), "checkpoint_freq": _whole(1),
    "bc_epochs": _whole(0, 1_000_000), "bc_batch_size": _whole(1),
    "normalize": _normalize, "policy_kwargs": _policy_kwargs,
    "actor_starts": _whole(0), "actor_learning_rate": _real(0, 10, low_open=True),
    "warmup_actions": lambda v: None if v in WARMUP_ACTIONS else
    f"must be one of {', '.join(WARMUP_ACTIONS)}",
}


def check_hyperparameters(hp: Mapping[str, Any], *, option: str = "hyperparameter") -> None:
    """Raise :class:`ParameterError` (one line, naming ``option`` and the key) for a value
    of the wrong type or outside its range (:data:`HYPERPARAMETER_CHECKS`); any other
    number must be finite."""
    for key, value in hp.items():
        check = HYPERPARAMETER_CHECKS.get(key)
        problem = check(value) if check is not None else (
            "must be finite" if isinstance(value, float) and not math.isfinite(value) else None)
        if problem is not None:
            raise ParameterError(f"{option} {key} {problem}, got {value!r}")


def schedule(value: Any) -> Any:
    """rl-zoo3's ``lin_<v>``: a linear schedule from ``v`` at the start to 0 at the end
    (SB3 calls it with the remaining progress, 1 → 0); anything else unchanged."""
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value.removeprefix("lin_"))

        def linear(progress_remaining: float) -> float:
            return progress_remaining * start

        return linear
    return value


def policy_kwargs(raw: Mapping[str, Any] | None) -> dict[str, Any]:
    """``policy_kwargs`` from YAML: ``activation_fn`` by name (relu, tanh, elu, leaky_relu)."""
    out = dict(raw or {})
    if isinstance(out.get("activation_fn"), str):
        out["activation_fn"] = ACTIVATIONS[check_choice("activation_fn", out["activation_fn"],
                                                        ACTIVATIONS)]
    return out


__all__ = ["ACCEPTS", "ALGOS", "TORCH_THREADS", "TRAIN_KEYS", "WARMUP_ACTIONS",
           "AlgorithmError", "DoubleDQN", "WarmStartSAC",
           "algorithm", "check_action_mode", "check_action_space", "check_hyperparameters",
           "hyperparameters", "parse_value", "policy_kwargs", "schedule", "torch_threads"]
