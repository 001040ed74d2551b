"""Property test: every model gives finite derivatives and outputs for random states and
controls inside its bounds, and non-finite inputs are refused (issue 10).

The fast test draws 5 000 samples per model variant; the slow one 10^6 per default model and
prints the count and the time.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np
import pytest

from brachium import models, simulate
from brachium.errors import ParameterError

FAMILIES = ("ko2018", "degroote2016", "noorani2025")


def variants() -> list[tuple[str, dict]]:
    """(model name, keyword arguments) of every model variant."""
    out: list[tuple[str, dict]] = [("arm", {"muscles": False})]
    for curves in FAMILIES:
        out.append(("hopper", {"curves": curves}))
        for name in ("elbow", "arm"):
            for tendon in ("rigid", "compliant"):
                for geometry in ("seed", "calibrated"):
                    out.append((name, {"curves": curves, "tendon": tendon,
                                       "geometry": geometry}))
    out.append(("arm", {"tendon": "compliant", "activation_dynamics": True}))
    return out


def batched(model) -> ca.Function:
    """``(X, U, P) -> (dX, Y)`` column-wise: the model's dynamics and outputs."""
    x = ca.SX.sym("x", model.nx)
    u = ca.SX.sym("u", model.nu)
    p = ca.SX.sym("p", model.n_params)
    return ca.Function("f", [x, u, p], [model.dynamics(x, u, p),
                                        model.output_function(x, u, p)])


def random_inputs(model, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` states and controls uniform inside the model's bounds (columns), default p."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(model.x_lb[:, None], model.x_ub[:, None], (model.nx, n))
    U = rng.uniform(model.u_lb[:, None], model.u_ub[:, None], (model.nu, n))
    P = np.tile(model.p_default[:, None], (1, n))
    return X, U, P


def count_finite(model, n: int, seed: int = 0, chunk: int = 50_000) -> tuple[int, int]:
    """(samples with finite derivatives, samples with finite outputs) of ``n`` random ones."""
    fn = batched(model)
    ok_dx = ok_y = 0
    for start in range(0, n, chunk):
        m = min(chunk, n - start)
        X, U, P = random_inputs(model, m, seed + start)
        dX, Y = (np.asarray(v) for v in fn.map(m)(X, U, P))
        ok_dx += int(np.sum(np.all(np.isfinite(dX), axis=0)))
        ok_y += int(np.sum(np.all(np.isfinite(Y), axis=0)))
    return ok_dx, ok_y


@pytest.mark.parametrize(("name", "kwargs"), variants(),
                         ids=lambda v: v if isinstance(v, str) else
                         "-".join(str(x) for x in v.values()))
def test_random_states_in_bounds_give_finite_derivatives(name, kwargs):
    model = models.MODELS[name](**kwargs)
    n = 5_000
    ok_dx, ok_y = count_finite(model, n)
    assert ok_dx == n, f"{n - ok_dx} of {n} samples with non-finite derivatives"
    assert ok_y == n, f"{n - ok_y} of {n} samples with non-finite outputs"


@pytest.mark.slow
@pytest.mark.parametrize("name", ["hopper", "elbow", "arm"])
@pytest.mark.parametrize("tendon", ["rigid", "compliant"])
def test_a_million_random_states(name, tendon):
    model = models.MODELS[name](tendon=tendon)
    n = 1_000_000
    t0 = time.perf_counter()
    ok_dx, ok_y = count_finite(model, n, seed=1)
    wall = time.perf_counter() - t0
    print(f"\n{name} {tendon}: {ok_dx} of {n} finite derivatives, {ok_y} finite outputs, "
          f"{wall:.1f} s ({wall / n * 1e6:.2f} µs per sample)")
    assert ok_dx == n and ok_y == n


@pytest.mark.parametrize("name", ["hopper", "elbow", "arm"])
def test_non_finite_inputs_are_refused(name):
    model = models.MODELS[name]()
    x_bad = model.x0.copy()
    x_bad[0] = np.nan
    with pytest.raises(ParameterError, match="finite"):
        simulate(model, x_bad, None, 0.01)
    u_bad = np.zeros((10, model.nu))
    u_bad[3, 0] = np.nan
    with pytest.raises(ParameterError, match="finite"):
        simulate(model, None, u_bad, 0.01)
    with pytest.raises(ParameterError, match="finite"):
        simulate(model, None, None, 0.01, parameters={"gravity": np.inf})
