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
  # policy_output: `action` (the tanh output is the action) or `residual`: a bounded change
  # of each excitation from the observed activation, zero at the start (the hold exact, so
  # initial_policy is not used). Measured worse on ElbowReach-v0 (docs/rl.md, "A residual
  # output, and smaller batches"; seed 0, lr 3e-3 -> 3e-4: median gap 4.2, the start's jerk
  # not removed; lr 1e-2 diverges), and PPO cannot start from it (--init-from refuses it).
  # policy_output: action
  # ... or `rate`: the change of each excitation's logit from the previous step's excitation
  # (observed: the environment option observe_excitation is set), logit(u) = logit(r) +
  # rate_step * d, r the previous excitation (the activation at t = 0) kept in [rate_floor,
  # 1 - rate_floor]; zero at the start (the hold exact). Measured worse on ElbowReach-v0
  # (docs/rl.md, "The start's jerk"; seed 0, rate_step 0.5: median gap 1.03, the release of
  # the holding muscle spread over five steps at the largest rate, not slowed).
  # rate_step: 1.0
  # rate_floor: 0.001
  # jerk_scale_start: a continuation of the jerk term's weight in the loss, from this multiple
  # of the task's weight to 1 over anneal_fraction of the iterations (the objective scored is
  # the task's). Measured (seed 0): 10 -> gap 0.41 against 0.43 without, 100 -> see docs/rl.md.
  # start_ramp_s: a ramp-in, u = a + (1 - exp(-t / start_ramp_s)) (pi - a), a the observed
  # activation, pi the plain output's excitation: the start held whatever the policy
  # (ElbowReach-v0 ships it, below; off by default: the arm tasks were not measured with it).
  # start_ramp_spread: s > 0 learns the ramp's pace: each muscle's time constant
  # tau_i = start_ramp_s * exp(s tanh(c_i + v_i . obs)), n_act x (n_obs + 1) parameters after
  # the MLP's, zero at the start (tau_i = start_ramp_s); they act only on the ramp, so Adam
  # learns the start at its full rate (docs/rl.md, "A learnt ramp pace"). 0 or absent: none.
  eval_freq: 50             # iterations between evaluations on held-out instances
  n_eval_episodes: 32
  checkpoint_freq: 25       # iterations between checkpoints

# ElbowReach-v0 (issue 20, docs/rl.md "A residual output, and smaller batches"): a quarter of
# the batch for four times the iterations, from the hold start: the same 9 600 episodes and
# about the CPU of the default's 16 x 600 from the fixed start (143 s against 124-134 s). On
# the 50 unseen instances of docs/compare.md the median optimality gap is 0.56 [0.45, 0.78]
# (3 seeds pooled) against 0.91 [0.79, 1.07], every seed holding 100 % of 100 unseen
# instances. Found on seed 0 (median gap): the residual output 4.2; batch 8 x 1 200 from the
# fixed start 0.72, from the hold start 0.47 (3 seeds: 0.59 [0.50, 0.79]); 4 x 2 400 from the
# hold start 0.43.
#
# Then (docs/rl.md, "The start's jerk"): a ramp-in of 0.1 s (the optimum's ramp from the hold).
# The remaining excess was the start's jerk: the policy released the holding muscle within a
# control step or two (the first step alone 0.27 J_floor) because every parameter acts on
# every step and the last steps' gradient (final rest, w_T) is 1 000x the first steps', so
# the start was learnt at a thousandth of the rate. With the ramp the start is held by
# construction: median gap 0.27 [0.25, 0.30] pooled over 3 seeds (0.28, 0.24, 0.28; IQM 0.28
# [0.25, 0.32]), every seed holding 100 % of the 50 and of 100 unseen instances, 106-136 s of
# CPU. Found on seed 0 against the rate output (1.03), a smaller learning rate (0.84) and a
# continuation of the jerk's weight (0.41), the shipped entry before giving 0.43. A ramp of
# 0.2 s gave 0.23 [0.20, 0.28] over 3 seeds (0.20, 0.20, 0.32), inside the intervals, with 15 %
# more effort and a heavier tail: not shipped yet (docs/rl.md).
#
# Then (docs/rl.md, "A learnt ramp pace", 2026-12-25): the ramp's pace learnt per muscle and
# observation (start_ramp_spread 1.5: tau_i within e^1.5 of 0.1 s), batch 8 and w_T 0.05.
# 5 seeds pooled, median gap on the 50 of docs/compare.md (which chose the settings) 0.185
# [0.166, 0.214], on three fresh sets 0.179, 0.312 and 0.132 (100, 100 and 300 instances; the
# entry before 0.296, 0.226, 0.360, 0.188: the level moves with the set's J_floor, the order
# does not); every seed holds 100 % of every set; 152-169 s of CPU per run. Found on the 50:
# the learnt pace alone 0.296 -> 0.224, with batch 8 0.214, and w_T 0.05 0.185; spread 1, 2,
# 3 on seed 0: 0.24, 0.30, 0.60 (1.5: 0.23); tau 0.15 s with the pace 0.22; 4 000 iterations
# at batch 4 on seed 3: 0.31; [64, 64] at batch 8 x 1 800 on seed 2: 0.25. w_T 0.03 is lower
# on every set (0.165, 0.153, 0.266, 0.112) but holds 98.3 % on one seed of the 300, ending
# in the band rather than on the target: not shipped.
brachium/ElbowReach-v0:
  n_iterations: 2400
  batch_size: 8
  terminal_weight: 0.05
  initial_policy: hold
  hold_pairs: 2048
  hold_floor: 0.02
  start_ramp_s: 0.1
  start_ramp_spread: 1.5
