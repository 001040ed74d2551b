"""Reinforcement learning on the compiled models (gymnasium environments, an SB3 VecEnv).

The environments are registered with gymnasium when brachium is imported (if gymnasium is
installed: the ``rl`` extra).
"""

from __future__ import annotations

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


__all__ = ["ENVIRONMENTS", "make_vec_env", "register"]
