"""Write rl_reference.npz: rollouts of the environments as they were before the compiled control
step (recorded on main 383e5eb, the last commit with the Python step and already the
physiological reach and point-to-point tasks; ``test_environments_reproduce_the_reference_rollouts``
replays them). Run from a checkout of that commit: ``python tests/data/rl_reference.py
OUT.npz``. The two ArmCircle cases were re-recorded the same way when the circle's Table II arm
moved to the physiological passive preset: on 383e5eb with ``circle.default_model`` given
``passive="physiological"`` (``"seed"`` for lan2008), the only change."""

import sys

import gymnasium as gym
import numpy as np

from brachium.rl import make_vec_env

CASES = [("brachium/ElbowReach-v0", "continuous", "task"),
         ("brachium/ElbowReach-v0", "increment", "noorani2025"),
         ("brachium/ElbowReach-v0", "levels", "ko2018"),
         ("brachium/ArmReach-v0", "continuous", "task"),
         ("brachium/ArmReach-v0", "increment", "task"),
         ("brachium/ArmReach-v0", "levels", "ko2018"),
         ("brachium/ArmCircle-v0", "continuous", "task"),
         ("brachium/ArmCircle-v0", "levels", "ko2018")]
KEYS = ["cost_effort", "cost_smoothness", "cost_tracking", "running_cost", "distance",
        "tracking_error_m", "is_success", "rms_tracking_error_m"]


def record(j: int, env_id: str, mode: str, reward: str) -> dict[str, np.ndarray]:
    """80 single-env steps (resets included) and 30 steps of a 5-row VecEnv of case ``j``."""
    short = {"revolutions": 0.3} if "Circle" in env_id else {"duration": 0.3}
    env = gym.make(env_id, action_mode=mode, reward=reward, **short)
    env.action_space.seed(j)
    obs, _ = env.reset(seed=j)
    o, r, te, tr, info_rows, acts = [obs], [], [], [], [], []
    for _ in range(80):
        a = env.action_space.sample()
        acts.append(np.atleast_1d(a).astype(float))
        obs, rew, terminated, truncated, info = env.step(a)
        o.append(obs)
        r.append(rew)
        te.append(terminated)
        tr.append(truncated)
        info_rows.append([float(info.get(key, np.nan)) for key in KEYS])
        if terminated or truncated:
            o.append(env.reset()[0])
    p = f"c{j}_"
    out = {p + "single_obs": np.array(o), p + "single_reward": np.array(r),
           p + "single_terminated": np.array(te), p + "single_truncated": np.array(tr),
           p + "single_info": np.array(info_rows), p + "single_actions": np.array(acts)}
    n = 5
    vec = make_vec_env(env_id, n, seed=j, action_mode=mode, reward=reward, **short)
    vec.action_space.seed(j)
    o, r, d, acts, terminal = [vec.reset()], [], [], [], []
    for _ in range(30):
        a = np.array([vec.action_space.sample() for _ in range(n)])
        acts.append(a.reshape(n, -1).astype(float))
        obs, rew, done, infos = vec.step(a)
        o.append(obs)
        r.append(rew)
        d.append(done)
        terminal.append([infos[i]["terminal_observation"] if done[i]
                         else np.full(obs.shape[1], np.nan, np.float32) for i in range(n)])
    return out | {p + "vec_obs": np.array(o), p + "vec_reward": np.array(r),
                  p + "vec_done": np.array(d), p + "vec_actions": np.array(acts),
                  p + "vec_terminal": np.array(terminal)}


if __name__ == "__main__":
    data: dict[str, np.ndarray] = {}
    for j, case in enumerate(CASES):
        data |= record(j, *case)
    np.savez_compressed(sys.argv[1], **data)
