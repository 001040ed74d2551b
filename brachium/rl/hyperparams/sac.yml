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

# ElbowReach-v0: the PPO entry's task (reward=ocp, sigmoid map, final-state weight 5); [64, 64]
# networks, 8 rows and 4 gradient steps per call (one update per 2 transitions), rewards (not
# observations) normalised, the entropy coefficient learnt from 0.1, the learning rate decayed
# linearly from 1e-3 to 0 over the 120 000 transitions (docs/rl.md, "Measured: PPO on
# ArmReach-v0, SAC on ElbowReach-v0": with gamma 0.99 held 95/73/62 % on seeds 0-2); gamma 0.98
# as the tuned PPO entry, found by hand (docs/rl.md, "SAC on ElbowReach-v0 over five seeds"):
# held at the end on 100 unseen instances 49/87/98 % on seeds 0-2, effort 3.1/12.3/2.05x the
# OCP's, 445-503 s of CPU per seed. Misses issue 19's SAC target (>= 95 % for each seed): the
# seeds settle on different strategies (late at the ends of the range, or co-contracting);
# batch 1024 with one gradient step per 8 transitions (180 000) gave 77/58 % on seeds 0-1,
# terminal_weight 20 and target_entropy -6 46 % and 27 % on seed 0.
# Third round (docs/rl.md, "SAC, third round"): unchanged; gSDE (use_sde) held 36 % on seed 0,
# and SAC started from the gradient-trained policy (--init-from, WarmStartSAC's critic-only
# warm-up) does not keep it: 100 % -> 52-68 % within 40 000 transitions of its actor's updates
# at actor_learning_rate 1e-6 or more; at 1e-7 it holds 100 % on 5 seeds (the teacher's result,
# a documented command there, not this entry).
brachium/ElbowReach-v0:
  n_envs: 8
  n_timesteps: 120000
  env_kwargs: {reward: ocp, action_map: sigmoid, terminal_weight: 5.0}
  normalize: {norm_obs: false}
  policy_kwargs: {net_arch: [64, 64]}
  learning_rate: lin_1e-3
  buffer_size: 200000
  gradient_steps: 4
  gamma: 0.98
  ent_coef: auto_0.1
