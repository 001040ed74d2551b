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
  initial_excitation: 0.05  # the initial policy's excitation in every muscle
  eval_freq: 50             # iterations between evaluations on held-out instances
  n_eval_episodes: 32
  checkpoint_freq: 25       # iterations between checkpoints

brachium/ElbowReach-v0: {}
