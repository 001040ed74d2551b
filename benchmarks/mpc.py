"""MPC step times and the nominal closed-loop objective, as JSON lines.

Run: ``python benchmarks/mpc.py`` (a few minutes the first time: the compiled NLPs are built
into the disk cache; ``--cases reach`` for the elbow only). Every case is a closed-loop run
(:func:`brachium.control.closed_loop`) of the MPC on the nominal plant at a 10 ms control
interval, with a horizon that shrinks to the task's end (one node per control interval), a
real-time iteration per step (one SQP step, the QP's matrices from the mapped stage function
of :mod:`brachium.control.rti` compiled to C, ``osqp``; ``--qp-solver qrqp`` or ``hpipm``,
the latter only without a smoothness term, i.e. not on the elbow reach), and 2 RK4
substeps per interval in the prediction (the plant takes the environments' 10).
Lines:

- ``machine``: CPU, cores, load average at the start;
- ``mpc_step``: case, solver, the control step's median / p95 / max [s] over every step (the
  solve alone: the first solve of the episode, to convergence, is the reset's and reported as
  ``reset_s``), the real-time factor ``control_dt / median``; the same of the solve's CPU
  time (``cpu_median_s``, ...: the thread's, what a step costs on a free core; on a shared
  machine the wall time also holds the waits for one); targets: elbow median <= 5 ms,
  p95 <= 10 ms, arm point-to-point median <= 10 ms;
- ``mpc_objective``: the closed-loop objective (the one scoring path) over the open-loop
  optimum's on the same grid (:func:`brachium.control.grid_optimum`), target within 5 %.
"""

from __future__ import annotations

import argparse
import os

import numpy as np
from benchmark_common import emit, machine_info

from brachium.control import MPC, MPCOptions, closed_loop, grid_optimum, timing_summary
from brachium.control.runner import instance_tasks
from brachium.tasks.metrics import trajectory_metrics

CASES = {
    "reach": ("reach", {"initial_deg": 45.0, "target_deg": 110.0}, {"duration": 0.5}),
    "point-to-point": ("point-to-point", {"start": (0.25, -0.35), "end": (0.35, -0.2)}, {}),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="reach,point-to-point")
    parser.add_argument("--solver", default="rti")
    parser.add_argument("--qp-solver", default="osqp")
    parser.add_argument("--substeps", type=int, default=2)
    parser.add_argument("--interpreted", action="store_true",
                        help="CasADi's virtual machine instead of compiled C")
    args = parser.parse_args()
    emit(**machine_info(load_average=os.getloadavg()))
    for case in args.cases.split(","):
        family, instance, options = CASES[case]
        mpc = MPC(MPCOptions(solver=args.solver, qp_solver=args.qp_solver,
                             substeps=args.substeps, compiled=not args.interpreted))
        result = closed_loop(mpc, family, [instance], task_options=options)
        timing = timing_summary(result.step_times_s, 0.01)
        cpu = timing_summary(np.asarray(mpc.solve_cpu_times), 0.01)
        emit(benchmark="mpc_step", case=case, solver=args.solver, qp_solver=args.qp_solver,
             substeps=args.substeps, compiled=not args.interpreted,
             reset_s=result.reset_time_s, load_average=os.getloadavg(), **timing,
             **{f"cpu_{k}": v for k, v in cpu.items() if k != "steps"})
        (task,) = instance_tasks(family, [instance], options)
        optimum = grid_optimum(task, 0.01)
        reference = trajectory_metrics(task, optimum.trajectory)["objective"]
        got = result.metrics[0]["objective"]
        emit(benchmark="mpc_objective", case=case, closed_loop=got, open_loop=reference,
             ratio=got / reference, success=result.metrics[0]["success"],
             open_loop_success=optimum.success)


if __name__ == "__main__":
    main()
