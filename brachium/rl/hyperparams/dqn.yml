# Vanilla DQN (Mnih et al. 2015) with Noorani et al. 2025's settings (see ddqn.yml) but SB3's linear
# ε schedule; it needs a Discrete action space: the `increment` action mode.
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
  exploration_fraction: 0.5
  policy_kwargs: {net_arch: [64, 64]}
  n_eval_episodes: 20
