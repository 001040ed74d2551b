# Double DQN (van Hasselt et al. 2016) with Noorani et al. 2025's settings: two hidden
# layers of 64, learning rate 2e-4, a soft target update every 4 steps, ε from 1 to 0.01
# decayed by 0.998 per episode, the `increment` actions (nothing, biceps ±0.5 %, triceps ±0.5 %).
# Not given by the paper, so SB3's / the cited DQN tutorial's values: τ = 1e-3 per soft update,
# a 1e5 replay buffer, batches of 64, γ = 0.99. SB3 counts train_freq and
# target_update_interval in calls of the VecEnv: with 4 rows, one gradient step per 4
# transitions (Noorani et al. 2025: one every 4 steps) and a soft update every call (= 4 transitions).
# With reward=noorani2025 the environment's episodes are the paper's (up to 1000 steps, 10 s):
# `brachium train brachium/ElbowReach-v0 --algo ddqn --option reward=noorani2025 target_deg=110`.
# How these were checked (`python benchmarks/rl.py ddqn-target --seed S`, docs/rl.md "Double
# DQN on Noorani et al. 2025's task"): the paper's criterion, 80 % success over 100 training
# episodes, was met at the first full window (episode 100) for seeds 0, 1, 2 on that task, and
# by the uniform random policy as well (the physiological preset's rest angle, 107°, lies in
# the 110° target's band); at a 30° target (random policy: 33-39 %) at episodes 136, 121 and
# 123. 3-step returns (--hp n_steps=3) met it as early at 30° and gave better greedy policies
# there, but later on the packaged 110° task (episodes 184, 270, 203 for seeds 0-2), so the
# paper's one-step target stays: on this model the criterion leaves nothing to tune.
default:
  n_envs: 4
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  normalize: false
  env_kwargs: {action_mode: increment}
  learning_rate: !!float 2e-4
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 64
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  target_update_interval: 4
  tau: 0.001
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.01
  exploration_decay: 0.998
  policy_kwargs: {net_arch: [64, 64]}
  n_eval_episodes: 20
