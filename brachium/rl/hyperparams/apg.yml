# The analytic-policy-gradient learner (`--algo apg`), rl-zoo3's layout: `default` applies to
# every environment, an environment's entry overrides it, `--hp key=value` overrides both.
# Iterations, batch, evaluation and checkpoint frequencies count gradient steps (one gradient
# = `batch_size` whole episodes through the compiled closed loop).
default:
  n_iterations: 600
  batch_size: 16            # instances per gradient, resampled every iteration
  net_arch: [32, 32]        # tanh hidden layers; tanh output (actions in (-1, 1))
  learning_rate: !!float 1e-2
  final_learning_rate: !!float 1e-3   # cosine decay to it over n_iterations
  max_grad_norm: 10.0       # the gradient is clipped to this norm
  terminal_weight: 0.1      # w_T on (final error / tolerance)^2 + (final speed / tolerance)^2
  # terminal_weight_start: a continuation from this w_T to terminal_weight (off)
  # anneal_fraction: 0.5     # ... over this fraction of the iterations
  terminal_shape: quadratic # or log: w_T ln(1 + E_T)
  range_weight: 1000.0      # w_R on the integral of the squared joint-range excess [1/(rad^2 s)]
  initial_excitation: 0.05  # the fixed initial policy's excitation in every muscle
  # initial_policy: hold fits the initial MLP (L-BFGS on `hold_pairs` sampled observations)
  # to the excitation that keeps each muscle's current activation, so that the policy
  # starts where the reach starts, at rest, instead of jumping from the holding excitation
  # (docs/rl.md, "Starting from rest": the jump is most of the jerk that separates the policy
  # from the optimum); `fixed`: initial_excitation whatever the observation
  initial_policy: hold
  hold_pairs: 2048
  hold_floor: 0.02          # the least excitation the hold fit targets (0.005 left a muscle's
                            # tanh output saturated where it starts at zero: 72 % held)
  eval_freq: 50             # iterations between evaluations on held-out instances
  n_eval_episodes: 32
  checkpoint_freq: 25       # iterations between checkpoints

brachium/ElbowReach-v0: {}
