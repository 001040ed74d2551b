"""A third learner: deterministic MLP policies trained through the model's own derivatives.

Analytic policy gradients (APG; e.g. Wiedemann et al. 2023, "Training efficient controllers
via analytic policy gradient"; the short-horizon variant with a learnt value is SHAC, Xu et
al. 2022, "Accelerated policy learning with parallel differentiable simulation", ICLR): the
closed loop of an MLP policy and the compiled arm is one CasADi graph
(:mod:`brachium.rl.apg.graph`), its loss the task's own objective along the rollout plus terms
standing for the OCP's final-state constraint and state bounds, its gradient CasADi's reverse
mode through every RK4 substep, compiled to C; Adam over resampled instance batches trains it
into a run directory laid out like the SB3 agents' (:mod:`brachium.rl.apg.training`), which
``brachium evaluate`` and ``brachium compare`` read through
:func:`brachium.rl.evaluation.load_policy`. ``brachium train ENV --algo apg``.

Only ``action_mode='continuous'`` has a gradient; ``increment`` and ``levels`` are refused
(:class:`~brachium.rl.apg.graph.NoGradientError`).
"""

from __future__ import annotations

from brachium.rl.apg.graph import ClosedLoop, LossWeights, NoGradientError
from brachium.rl.apg.policy import Architecture, MLPPolicy

__all__ = ["Architecture", "ClosedLoop", "LossWeights", "MLPPolicy", "NoGradientError"]
