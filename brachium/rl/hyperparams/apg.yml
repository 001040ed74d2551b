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
  # initial_policy: `fixed` (initial_excitation whatever the observation) or `hold`: the
  # initial MLP fitted (L-BFGS on `hold_pairs` sampled observations) to the excitation that
  # keeps each muscle's current activation, at least `hold_floor`, so that the policy starts
  # at rest where the reach starts instead of jumping from the holding excitation (the jump
  # is most of the jerk between the policy and the optimum). Measured on 3 seeds (docs/rl.md,
  # "Starting from rest"): floor 0.02 lowers the median gap 0.91 -> 0.66 but leaves one seed
  # holding 73 % (the muscle that starts inactive keeps a saturated output); floor 0.05 holds
  # (99-100 %) but keeps the gap (0.93 pooled). So `fixed` stays the packaged start. (Commented out,
  # as the defaults, so that runs written before these keys keep their identity and resume.)
  # initial_policy: fixed
  # hold_pairs: 2048
  # hold_floor: 0.02
  eval_freq: 50             # iterations between evaluations on held-out instances
  n_eval_episodes: 32
  checkpoint_freq: 25       # iterations between checkpoints

brachium/ElbowReach-v0: {}
