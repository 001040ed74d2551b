"""OCP solutions as teachers for reinforcement learning.

:func:`teacher_demonstrations` solves the optimal-control problem of M task instances drawn
from an environment's own distribution and returns the optimal Trajectories on the
environment's control grid. The OCP is transcribed by multiple shooting with one interval per
control step and ``control_dt / substep_dt`` RK4 substeps, which is exactly the environment's
integrator: replaying a demonstration's excitations through the environment reproduces it
(to the solver's tolerance), so the (observation, action) pairs behaviour cloning learns from
are the optimum's own. Each solve is warm-started from the previous instance's solution. A
reach holds its target for the last ``DWELL_STEPS × control_dt`` seconds (unless the options
set ``hold``), so that the demonstrations show the dwell an RL success needs.

This lives above ``ocp`` and ``rl`` (it needs both); ``brachium.rl.train(...,
demonstrations=...)`` consumes the result.
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Any

import numpy as np

from brachium import ocp
from brachium.errors import check_int, unknown_option
from brachium.rl import ENVIRONMENTS, environment_config
from brachium.rl.config import DWELL_STEPS, substeps_of
from brachium.tasks import FAMILIES, from_start
from brachium.trajectory import Trajectory


def teacher_demonstrations(env_id: str, m: int, *, seed: int = 0, verbose: bool = False,
                           **env_options: Any) -> list[Trajectory]:
    """Optimal Trajectories of ``m`` instances of ``env_id``'s task, on its control grid.

    Args:
        env_id: a registered environment (``brachium/ElbowReach-v0``, ...).
        m: number of instances (>= 1).
        seed: seed of the instance draws.
        verbose: one line per solve on stderr.
        env_options: the environment's options (fixed instance options stay fixed).

    Returns:
        The converged solutions (failed solves are skipped and reported on stderr), each with
        ``metadata["instance"]`` and the environment's start state as its initial state.
    """
    if env_id not in ENVIRONMENTS:
        raise unknown_option("environment", env_id, ENVIRONMENTS)
    m = check_int("--teacher-ocp", m, 1)
    config = environment_config(env_id, env_options)
    family_name = config.family
    family = FAMILIES[family_name]
    task_options = dict(config.task_options)
    if family_name == "reach":  # hold the target for the dwell that makes an RL success
        task_options.setdefault("hold", DWELL_STEPS * config.control_dt)
    base = family.build(**task_options, **dict(config.fixed))
    n_steps = int(round(base.duration / config.control_dt))
    scheme = ocp.transcription("multiple-shooting", n_steps,
                               substeps=substeps_of(config, base.model))
    rng = np.random.default_rng(seed)
    demos: list[Trajectory] = []
    previous: Trajectory | str = "task"
    for i in range(m):
        options = family.sample(rng, base.model, dict(config.fixed))
        # the environment's start state, exactly (a periodic circle would start elsewhere)
        task = from_start(family, family.build(**task_options, **options), options)
        sol = ocp.solve(task, scheme, guess=previous)
        if not sol.success and not isinstance(previous, str):  # the neighbour misled it
            sol = ocp.solve(task, scheme, guess="task")
        if verbose or not sol.success:
            print(f"teacher {i + 1}/{m} {options}: {sol.status}, {sol.iterations} iterations, "
                  f"objective {sol.objective:.4g}", file=sys.stderr)
        if not sol.success:
            continue
        traj = sol.trajectory
        demos.append(dataclasses.replace(
            traj, metadata={**dict(traj.metadata), "instance": options, "env_id": env_id}))
        previous = traj
    return demos
