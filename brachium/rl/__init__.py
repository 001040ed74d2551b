"""Reinforcement learning on the compiled models (gymnasium environments, an SB3 VecEnv,
agents, training runs, rollouts and behaviour cloning from OCP solutions).

The environments are registered with gymnasium when brachium is imported (if gymnasium is
installed: the ``rl`` extra). The training side (:func:`train`, :func:`evaluate`,
:func:`load_policy`, :func:`rollout`, :func:`demonstration_pairs`, :func:`behaviour_clone`)
is imported on first use, so ``import brachium`` does not import torch.
"""

from __future__ import annotations

import sys
import types
from typing import Any

#: registered environment ids: (family, default options)
ENVIRONMENTS: dict[str, tuple[str, dict[str, Any]]] = {
    "brachium/ElbowReach-v0": ("reach", {"duration": 1.0}),
    "brachium/ArmReach-v0": ("point-to-point", {"duration": 1.0}),
    "brachium/ArmCircle-v0": ("circle", {}),
}


def register() -> None:
    """Register the environments with gymnasium (idempotent)."""
    import gymnasium

    for env_id, (fam, defaults) in ENVIRONMENTS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point="brachium.rl.env:TaskEnv",
                               kwargs={"family": fam, **defaults})


def make_vec_env(env_id: str, n_envs: int, seed: int | None = None, **options: Any) -> Any:
    """The batched SB3 VecEnv of ``env_id`` with ``n_envs`` rows, seeded ``seed + i``."""
    from brachium.errors import unknown_option
    from brachium.rl.vec_env import BatchedVecEnv

    if env_id not in ENVIRONMENTS:
        raise unknown_option("environment", env_id, ENVIRONMENTS)
    fam, defaults = ENVIRONMENTS[env_id]
    venv = BatchedVecEnv(fam, n_envs, **{**defaults, **options})
    if seed is not None:
        venv.seed(seed)
    return venv


#: lazily imported names: name -> module
_LAZY = {"train": "brachium.rl.train", "evaluate": "brachium.rl.evaluation",
         "load_policy": "brachium.rl.evaluation", "rollout": "brachium.rl.evaluation",
         "TrainedPolicy": "brachium.rl.evaluation", "demonstration_pairs": "brachium.rl.imitation",
         "behaviour_clone": "brachium.rl.imitation", "ALGOS": "brachium.rl.agents",
         "DoubleDQN": "brachium.rl.agents", "hyperparameters": "brachium.rl.agents"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'brachium.rl' has no attribute {name!r}")


class _Package(types.ModuleType):
    """``brachium.rl.train`` is the function, also after its module (of the same name) was
    imported, which would otherwise bind the module over it. Import the module's other names
    with ``from brachium.rl.train import ...``."""

    @property
    def train(self) -> Any:
        return __getattr__("train")

    @train.setter
    def train(self, value: Any) -> None:  # the import system binding the submodule
        pass


sys.modules[__name__].__class__ = _Package


__all__ = ["ALGOS", "ENVIRONMENTS", "DoubleDQN", "TrainedPolicy", "behaviour_clone",
           "demonstration_pairs", "evaluate", "hyperparameters", "load_policy", "make_vec_env",
           "register", "rollout", "train"]
