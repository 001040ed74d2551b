"""Measure the largest stable, accurate RK4 step of each compliant model:
``python docs/measure_rk4_steps.py`` prints the table of docs/validation.md (and JSON lines).

For each model (hopper, compliant elbow, compliant arm) and curve family, the reference
movement below is run for 1 s with controls held over 1 ms intervals, by CVODES (rtol = atol =
1e-10) and by RK4 with ``2^k`` substeps per interval (steps 1 ms / 2^k). The error of a run is
``max_t max_i |x_i - x_ref,i| / max_t |x_ref,i|`` over the 1 ms grid; a step passes when the run
stays finite and the error of the positions (``height`` or the joint angles) is at most 1e-3.
The table lists the largest step that passes (the ladder is searched from 1 ms down; 1 ms is the
longest step considered), the error of all states there, and the largest *stable* step (finite,
all-state error below 0.1).
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from brachium import models, simulate
from brachium.models.excitation import SquareWave, case
from brachium.models.integrators import rk4_step

DT = 1e-3
DURATION = 1.0
TOLERANCE = 1e-3
LADDER = tuple(2**k for k in range(0, 10))
FAMILIES = ("ko2018", "degroote2016", "noorani2025")
#: the elbow's reference movement (with gravity 9.81): biceps and triceps alternating at 2 Hz,
#: both silent 20 % of the time
ELBOW_MOVE = SquareWave(peak=[0.1, 0.05], delay=[0.0, 0.5], duty=0.4, frequency=2.0)


def reference_runs(geometry: str = "seed"):
    """(label, model, excitation) for every model and curve family."""
    extra = {} if geometry == "seed" else {"geometry": geometry}
    for curves in FAMILIES:
        if geometry == "seed":
            yield "hopper", curves, models.hopper(curves=curves), case("hop")
        yield "elbow", curves, models.elbow(curves=curves, tendon="compliant", gravity=9.81,
                                           **extra), \
            ELBOW_MOVE
        yield "arm", curves, models.arm(curves=curves, tendon="compliant", **extra), case("fig6")


def rk4_error(model, excitation, ref: np.ndarray, n_substeps: int) -> tuple[float, float]:
    """Relative max errors (positions, all states) of RK4 with ``n_substeps`` steps per 1 ms
    interval (inf if unstable)."""
    n = int(round(DURATION / DT))
    u = np.asarray(excitation(DT * np.arange(n)), dtype=float)
    roll = rk4_step(model, DT / n_substeps).mapaccum(n * n_substeps)
    x = np.asarray(roll(model.x0, np.repeat(u, n_substeps, axis=0).T,
                        np.tile(model.p_default, (n * n_substeps, 1)).T)).T
    x = np.vstack([model.x0, x[n_substeps - 1:: n_substeps]])
    if not np.all(np.isfinite(x)):
        return float("inf"), float("inf")
    scale = np.maximum(np.max(np.abs(ref), axis=0), 1e-12)
    err = np.max(np.abs(x - ref) / scale, axis=0)
    positions = [i for i, s in enumerate(model.states) if s == "height" or s.startswith("theta")]
    return float(np.max(err[positions])), float(np.max(err))


def measure(geometry: str = "seed") -> list[dict]:
    rows = []
    for name, curves, model, excitation in reference_runs(geometry):
        t0 = time.perf_counter()
        ref = simulate(model, None, excitation, DURATION, dt=DT, method="cvodes",
                       rtol=1e-10, atol=1e-10)
        assert ref.complete, ref.metadata.get("error")
        errors = {}
        best = None
        for n_sub in LADDER:
            errors[DT / n_sub] = rk4_error(model, excitation, ref.x, n_sub)
            if errors[DT / n_sub][0] <= TOLERANCE:
                best = DT / n_sub
                break
        row = {"model": name, "curves": curves, "geometry": geometry, "max_step": best,
               "errors_at_max_step": errors.get(best), "errors_at_1ms": errors[DT],
               "largest_stable_step": max((h for h, e in errors.items() if e[1] < 0.1),
                                          default=None),
               "seconds": round(time.perf_counter() - t0, 1)}
        print(json.dumps(row), flush=True)
        rows.append(row)
    return rows


if __name__ == "__main__":
    measure(sys.argv[1] if len(sys.argv) > 1 else "seed")
