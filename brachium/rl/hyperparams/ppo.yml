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

brachium/ElbowReach-v0:
  n_timesteps: !!float 3e5

brachium/ArmReach-v0:
  n_timesteps: !!float 1e6

brachium/ArmCircle-v0:
  n_timesteps: !!float 1e6
  policy_kwargs: {net_arch: [128, 128], log_std_init: -1.0}
