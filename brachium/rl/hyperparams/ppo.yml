# PPO (Schulman et al. 2017, arXiv 1707.06347) on the brachium environments, rl-zoo3 layout:
# `default` applies to every environment, an environment's entry overrides it, and
# `--hp key=value` overrides both. Keys other than n_envs, n_timesteps, policy, normalize,
# env_kwargs, eval_freq, n_eval_episodes, checkpoint_freq and bc_* are PPO's own arguments.
default:
  n_envs: 16
  n_timesteps: !!float 3e5
  policy: MlpPolicy
  normalize: true
  n_steps: 128          # 16 x 128 = 2048 transitions per update
  batch_size: 256       # divides n_steps x n_envs
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: {net_arch: [64, 64], log_std_init: -0.5}
  n_eval_episodes: 20
  bc_epochs: 200
  bc_lr: !!float 1e-3
  bc_batch_size: 256

# ElbowReach-v0 (physiological passive preset, jerk and final-rest costs): the OCP's own
# problem as the reward (reward=ocp, full-horizon episodes, final-state weight 5), MyoSuite's
# sigmoid action map and a smaller initial exploration noise (log-std -1.5), found by hand
# (docs/rl.md, "Learners on the optimiser's task"); then the PPO settings below by
# `brachium tune brachium/ElbowReach-v0 --algo ppo --trials 12 --timesteps 300000 --seed 0`
# (best: trial 0, mean evaluation reward 1.52) and measured over 5 seeds on 100 unseen
# instances (docs/rl.md, "A tuned PPO on ElbowReach-v0", 2026-12-18): held at the end 97-99 %
# per seed, median effort 1.7-4.5x the OCP's (IQM 2.0 [1.73, 3.72]; the hand-found settings
# with the defaults' PPO settings: 98-100 %, IQM 2.75). Then, for seed 3's effort (4.46x),
# 450 000 transitions with the tuned rate decaying linearly to 0 (docs/rl.md, "PPO: a
# decaying learning rate", 2026-12-25): held 97-100 %, effort 1.6-2.9x on every seed on the
# same 100 instances (on a second unseen set, seed 2026: held 98-100 %, seed 3 at 3.84x).
# action_map applies to continuous actions only.
brachium/ElbowReach-v0:
  n_timesteps: !!float 4.5e5
  env_kwargs: {reward: ocp, action_map: sigmoid, terminal_weight: 5.0}
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.5}
  learning_rate: lin_0.00022373901095679743
  batch_size: 128
  gamma: 0.98
  gae_lambda: 0.98
  clip_range: 0.3
  ent_coef: 2.668187524237041e-08

# ArmReach-v0 (physiological passive preset): the elbow's settings with a final-state weight
# of 20. Found by hand on seed 0, 1e6 transitions (docs/rl.md, "Learners on the optimiser's
# task", "Measured: PPO on ArmReach-v0, SAC on ElbowReach-v0"): held at the end on 100 unseen
# instances 74 % with weight 5, 83 % with 20 (seed 1: 57 %), median effort 9x the OCP's.
# Misses issue 19's 90 %: most misses end 1-4 cm from the target (the band is 1 cm); more
# transitions were not tried.
brachium/ArmReach-v0:
  n_timesteps: !!float 1e6
  env_kwargs: {reward: ocp, action_map: sigmoid, terminal_weight: 20.0}
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.5}

brachium/ArmCircle-v0:
  n_timesteps: !!float 1e6
  policy_kwargs: {net_arch: [128, 128], log_std_init: -1.0}
