# SAC (Haarnoja et al. 2018, arXiv 1812.05905) on the brachium environments (rl-zoo3 layout,
# see ppo.yml). Observations are already of order one, so no VecNormalize by default.
default:
  n_envs: 4
  n_timesteps: !!float 1e5
  policy: MlpPolicy
  normalize: false
  learning_rate: !!float 1e-3
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 256
  tau: 0.01
  gamma: 0.99
  train_freq: 1         # one gradient step per call, i.e. per n_envs transitions
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs: {net_arch: [256, 256]}
  n_eval_episodes: 20
  bc_epochs: 200
  bc_lr: !!float 1e-3
  bc_batch_size: 256

brachium/ElbowReach-v0:
  n_timesteps: !!float 5e4
