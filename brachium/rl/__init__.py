"""Reinforcement learning on the compiled models (gymnasium environments, an SB3 VecEnv,
agents, training runs, rollouts and behaviour cloning from OCP solutions).

Importing this package registers the environments with gymnasium (when gymnasium, of the ``rl``
extra, is installed), gymnasium's convention for a third-party package::

    import gymnasium as gym
    import brachium.rl

    gym.register_envs(brachium.rl)           # optional: marks the import as used
    env = gym.make("brachium/ElbowReach-v0")

``gym.make("brachium.rl:brachium/ElbowReach-v0")`` imports it for you. ``import brachium`` does
not import this package. The training side (:func:`train`, :func:`evaluate`,
:func:`load_policy`, :func:`rollout`, :func:`demonstration_pairs`, :func:`behaviour_clone`) is
imported on first use, so importing this package does not import torch.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any

#: registered environment ids: (family, default options; :func:`environment_options` adds
#: the reward's own defaults)
ENVIRONMENTS: dict[str, tuple[str, dict[str, Any]]] = {
    "brachium/ElbowReach-v0": ("reach", {"duration": 1.0}),
    "brachium/ArmReach-v0": ("point-to-point", {"duration": 1.0}),
    "brachium/ArmCircle-v0": ("circle", {}),
}

#: the class of each id in :mod:`brachium.rl.environments`
_CLASSES = {"brachium/ElbowReach-v0": "ElbowReachEnv", "brachium/ArmReach-v0": "ArmReachEnv",
            "brachium/ArmCircle-v0": "ArmCircleEnv"}


def environment_options(env_id: str, options: Mapping[str, Any]) -> tuple[str, dict[str, Any]]:
    """The family of ``env_id`` and its options: the id's defaults (:data:`ENVIRONMENTS`),
    then the reward's own episode length where it has one
    (:data:`brachium.rl.rewards.EPISODE_STEPS`: ``noorani2025`` runs episodes of up to 1000
    control steps, Noorani et al. 2025; ``duration`` = steps × ``control_dt`` [s]), then
    ``options``. Unknown ids: UnknownOptionError with the closest match."""
    from brachium.errors import unknown_option
    from brachium.rl.config import CONTROL_DT
    from brachium.rl.rewards import EPISODE_STEPS

    if env_id not in ENVIRONMENTS:
        raise unknown_option("environment", env_id, ENVIRONMENTS)
    fam, defaults = ENVIRONMENTS[env_id]
    merged = {**defaults}
    steps = EPISODE_STEPS.get(options.get("reward"))  # type: ignore[arg-type]
    if steps is not None and "duration" in merged:
        merged["duration"] = steps * float(options.get("control_dt", CONTROL_DT))
    return fam, {**merged, **options}


def environment_config(env_id: str, options: Mapping[str, Any]) -> Any:
    """The validated :class:`~brachium.rl.config.EnvConfig` of ``env_id`` with ``options``
    (:func:`environment_options`; its family is ``config.family``)."""
    from brachium.rl.config import make_config

    fam, merged = environment_options(env_id, options)
    return make_config(fam, **merged)


def register() -> None:
    """Register the environments with gymnasium (idempotent; done on import)."""
    import gymnasium

    for env_id in ENVIRONMENTS:
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id,
                               entry_point=f"brachium.rl.environments:{_CLASSES[env_id]}")


def make_vec_env(env_id: str, n_envs: int, seed: int | None = None, **options: Any) -> Any:
    """The batched SB3 VecEnv of ``env_id`` with ``n_envs`` rows, seeded ``seed + i``."""
    from brachium.errors import require_extra

    vec_env = require_extra("brachium.rl.vec_env", "rl", feature="brachium.rl.make_vec_env")
    BatchedVecEnv = vec_env.BatchedVecEnv
    fam, merged = environment_options(env_id, options)
    venv = BatchedVecEnv(fam, n_envs, **merged)
    if seed is not None:
        venv.seed(seed)
    return venv


#: lazily imported names: name -> module
_LAZY = {"train": "brachium.rl.training", "evaluate": "brachium.rl.evaluation",
         "load_policy": "brachium.rl.evaluation", "rollout": "brachium.rl.evaluation",
         "TrainedPolicy": "brachium.rl.evaluation",
         "demonstration_pairs": "brachium.rl.imitation",
         "behaviour_clone": "brachium.rl.imitation", "ALGOS": "brachium.rl.agents",
         "DoubleDQN": "brachium.rl.agents", "hyperparameters": "brachium.rl.agents",
         "ElbowReachEnv": "brachium.rl.environments", "ArmReachEnv": "brachium.rl.environments",
         "ArmCircleEnv": "brachium.rl.environments"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:  # without the rl extra: MissingExtraError with the install command
        from brachium.errors import require_extra

        return getattr(require_extra(_LAZY[name], "rl", feature=f"brachium.rl.{name}"), name)
    raise AttributeError(f"module 'brachium.rl' has no attribute {name!r}")


try:  # gymnasium's convention: a package registers its environments when it is imported
    importlib.import_module("gymnasium")
except ModuleNotFoundError:  # without the rl extra: nothing to register with
    pass
else:
    register()


__all__ = ["ALGOS", "ENVIRONMENTS", "ArmCircleEnv", "ArmReachEnv", "DoubleDQN",
           "ElbowReachEnv", "TrainedPolicy", "behaviour_clone", "demonstration_pairs",
           "environment_config", "environment_options", "evaluate", "hyperparameters",
           "load_policy", "make_vec_env", "register", "rollout", "train"]
