"""The learning algorithms: SB3's PPO, SAC and DQN, and double DQN.

Double DQN (van Hasselt, Guez & Silver, "Deep reinforcement learning with double Q-learning",
AAAI 2016) replaces DQN's target ``r + γ max_a Q_target(s', a)`` by
``r + γ Q_target(s', argmax_a Q_online(s', a))``: the online network chooses the action, the
target network values it, which removes the max operator's overestimation bias. SB3's ``DQN``
is the vanilla one (its docs; issues #487 and #1737), so :class:`DoubleDQN` subclasses it and
overrides :meth:`DoubleDQN.train`. Noorani et al. 2025 train this agent on the elbow.

Hyperparameters per (environment, algorithm) live in YAML files shipped in the package
(``brachium/rl/hyperparams/<algo>.yml``, rl-zoo3's layout: one mapping per environment id with
``n_envs``, ``n_timesteps``, ``policy``, ``policy_kwargs``, ``normalize``, ``env_kwargs`` and the
algorithm's own keyword arguments), read by :func:`hyperparameters`.
"""

from __future__ import annotations

from collections.abc import Mapping
from importlib import resources
from typing import Any

import numpy as np
import torch as th
import yaml
from gymnasium import spaces
from stable_baselines3 import DQN, PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from brachium.errors import BrachiumError, ParameterError, check_choice, check_int, unknown_option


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


#: the algorithms by name
ALGOS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC, "dqn": DQN, "ddqn": DoubleDQN}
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


def check_action_space(algo: str, space: spaces.Space, action_mode: str) -> None:
    """Raise :class:`AlgorithmError` (one line, naming both) if ``algo`` cannot take
    ``space`` (the ``action_mode``'s space)."""
    algorithm(algo)
    if not isinstance(space, ACCEPTS[algo]):
        modes = sorted({_MODE_OF[kind] for kind in ACCEPTS[algo]})
        raise AlgorithmError(
            f"algorithm {algo!r} cannot take the {type(space).__name__} actions of "
            f"action_mode={action_mode!r}; use action_mode "
            f"{' or '.join(repr(m) for m in modes)} with {algo!r}")


# --------------------------------------------------------------------------- hyperparameters

#: keys of a hyperparameter entry read by the training loop (the others go to the algorithm)
TRAIN_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_kwargs", "eval_freq",
              "n_eval_episodes", "checkpoint_freq", "bc_epochs", "bc_lr", "bc_batch_size")
ACTIVATIONS = {"relu": th.nn.ReLU, "tanh": th.nn.Tanh, "elu": th.nn.ELU,
               "leaky_relu": th.nn.LeakyReLU}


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
    for key in ("n_envs", "n_timesteps"):
        if key in hp:
            hp[key] = check_int(f"hyperparameter {key}", hp[key], low=1)
    return hp


def parse_value(text: str) -> Any:
    """A ``--hp key=value`` or ``--option key=value`` value (the parser of
    :func:`brachium.cli.args.key_values`): YAML (numbers, booleans, lists, flow mappings), with
    ``1e-3``-style floats that YAML 1.1 reads as strings converted."""
    value = yaml.safe_load(text)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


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


__all__ = ["ACCEPTS", "ALGOS", "TRAIN_KEYS", "AlgorithmError", "DoubleDQN", "algorithm",
           "check_action_space", "hyperparameters", "parse_value",
           "policy_kwargs", "schedule"]
