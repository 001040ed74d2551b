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

# ElbowReach-v0: the PPO entry's task (reward=ocp, sigmoid map, final-state weight 5); [128, 128]
# networks, 8 rows and 4 gradient steps per call (one update per 2 transitions), rewards (not
# observations) normalised, the entropy coefficient learnt from 0.1 (towards an entropy of
# -6), gamma 0.98 (the tuned PPO's); 5-step returns (SB3's NStepReplayBuffer; the ocp
# horizon is a termination, so they stop there), a constant learning rate 3e-4 and 180 000
# transitions. Found by hand on seed 0 (docs/rl.md, "SAC, fourth round"), one change at a
# time from the entry before it (lin_1e-3, 1-step returns, 120 000 transitions: held 49/87/98
# % on seeds 0-2, effort 3.1/12.3/2.05x the OCP's; its misses sat at the band's edge, ~5-7 deg
# late): constant 3e-4 held 67 % on seed 0,
# with n_steps 5 91 % (n_steps 10: 79 %), with 180 000 transitions 97 %; then seeds 1-4 with
# the same values (`--hp`/`--timesteps`; config.json hyperparameters equal).
# With [64, 64] networks, on 100 unseen instances (`brachium evaluate RUN --episodes 100
# --seed 12345`): held at the end 97/100/94/74/99 % on seeds 0-4 (IQM 96.7 % [80.7, 99.7]),
# effort 1.75/2.58/3.34/3.07/2.52x the OCP's, 452-585 s of CPU per seed: missed issue 19's SAC
# target (>= 95 % for each seed) on seeds 2 and 3, by late arrivals just outside the 5 deg
# band and, seed 3, the biceps off for targets 113-127 deg. Then (docs/rl.md, "SAC, fifth
# round", 2026-12-25) [128, 128] networks: held 98-100 % on each of seeds 0-4 on two unseen
# sets (seeds 12345 and 2026), but by co-contraction: effort IQM 10.6x / 11.8x the OCP's; and
# with them a target entropy of -6 (SB3's auto: -2): held 100/100/99/100/96 % and 100/100/100/
# 100/97 % on the two sets, effort 8.2/3.0/13.5/9.3/2.35x and 9.8/3.8/13.8/5.9/2.3x (IQM 6.8x,
# 6.5x), 672-947 s of CPU per seed (alone: 677 s of wall). Shipped for the hold, the
# optimiser's constraint; the fourth round's entry is `--hp 'policy_kwargs={net_arch: [64,
# 64]}' target_entropy=auto`.
# Earlier rounds (docs/rl.md, "SAC on ElbowReach-v0 over five seeds", "SAC, third round"):
# gamma 0.99, batch 1024 with fewer updates, terminal_weight 20, target_entropy -6 and gSDE
# were worse on seed 0 (with [64, 64], 1-step returns and 120 000 transitions); SAC started
# from the gradient-trained policy (--init-from, WarmStartSAC) keeps it only at
# actor_learning_rate 1e-7 (a documented command there).
brachium/ElbowReach-v0:
  n_envs: 8
  n_timesteps: 180000
  env_kwargs: {reward: ocp, action_map: sigmoid, terminal_weight: 5.0}
  normalize: {norm_obs: false}
  policy_kwargs: {net_arch: [128, 128]}
  learning_rate: !!float 3e-4
  buffer_size: 200000
  gradient_steps: 4
  n_steps: 5
  gamma: 0.98
  ent_coef: auto_0.1
  target_entropy: -6
