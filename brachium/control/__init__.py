"""Controllers and the one closed-loop runner, between {``ocp``, ``rl``} and ``compare``.

A controller (:class:`Controller`: open-loop OCP replay :class:`OpenLoop`, a trained run
:class:`PolicyController`, the receding-horizon optimum :class:`MPC`) is reset with the task
instances and asked for the actions at every control step; :func:`closed_loop` rolls any of
them out on the environments' compiled batched step with a :class:`Perturbation` of the
plant, and scores every rollout with :func:`brachium.tasks.metrics.trajectory_metrics`.
"""

from __future__ import annotations

from brachium.control.controller import (
    Controller,
    OpenLoop,
    PolicyController,
    excitation_action,
    excitations_on_grid,
)
from brachium.control.mpc import MPC, MPCOptions
from brachium.control.optimum import grid_optimum, grid_substeps
from brachium.control.perturbations import (
    KINDS,
    NOMINAL,
    Perturbation,
    exoskeleton,
    hand_pulse,
    mismatch,
    observation_noise,
)
from brachium.control.runner import ClosedLoop, closed_loop, instance_tasks, timing_summary

__all__ = ["KINDS", "MPC", "NOMINAL", "ClosedLoop", "Controller", "MPCOptions", "OpenLoop",
           "Perturbation",
           "PolicyController", "closed_loop", "excitation_action", "excitations_on_grid",
           "exoskeleton", "grid_optimum", "grid_substeps", "hand_pulse", "instance_tasks",
           "mismatch", "observation_noise", "timing_summary"]
