"""The batched static optimisation (brachium.models.equilibrium.hold_postures): the same floats
as scipy's bvls and as one posture at a time."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from brachium.models import equilibrium
from brachium.models.equilibrium import PostureNotHeldError, hold_posture, hold_postures
from brachium.tasks.point_to_point import default_model as arm_model
from brachium.tasks.reach import default_model as elbow_model
from brachium.tasks.reach import rest_parameters


@pytest.mark.parametrize("m, n", [(1, 2), (2, 4), (2, 3)])
def test_bounded_least_squares_is_bvls_to_the_last_bit(m: int, n: int) -> None:
    # the equilibrium's problems: [W J; I] a = [W s; 0], 0 <= a <= 1, J of order 10²..10⁴,
    # some with parallel columns (antagonists on one joint) and some with a bound at 1
    rng = np.random.default_rng(m * 10 + n)
    lhs, rhs = [], []
    for i in range(200):
        jac = rng.normal(size=(m, n)) * 10 ** rng.uniform(2, 4)
        if i % 3 == 0:
            jac[:, 1] = -0.7 * jac[:, 0]
        s = jac @ rng.uniform(-0.3, 1.3 if i % 5 == 0 else 0.6, n)
        lhs.append(np.vstack([1e5 * jac, np.eye(n)]))
        rhs.append(np.concatenate([1e5 * s, np.zeros(n)]))
    lhs, rhs = np.array(lhs), np.array(rhs)
    results = [lsq_linear(a, b, bounds=(0.0, 1.0), method="bvls")
               for a, b in zip(lhs, rhs, strict=True)]
    expected = np.array([r.x for r in results])
    got = equilibrium._bounded_least_squares(lhs, rhs)
    assert np.any(got == 1.0) and np.any(got == 0.0) and np.any((got > 0) & (got < 1))
    assert np.all((got >= 0) & (got <= 1))
    # never worse than bvls, which can stop short of the optimum on a small cost change
    # (its status 2); where bvls reached it (the same cost) on a problem whose accelerations
    # can be matched (cost of order a², not W² q''²), the same floats
    cost = np.sum((np.einsum("kmn,kn->km", lhs, got) - rhs) ** 2, 1)
    cost_bvls = np.sum((np.einsum("kmn,kn->km", lhs, expected) - rhs) ** 2, 1)
    assert np.all(cost <= cost_bvls * (1 + 1e-12))
    reached = (cost >= cost_bvls * (1 - 1e-12)) & (cost_bvls < n)
    assert reached.sum() > 100
    assert np.array_equal(got[reached], expected[reached])


@pytest.mark.parametrize("family", ["reach", "point-to-point"])
def test_hold_postures_equals_one_posture_at_a_time(family: str) -> None:
    model = elbow_model() if family == "reach" else arm_model()
    rng = np.random.default_rng(3)
    x = np.tile(model.x0, (12, 1))
    coords = list(model.coordinates)
    lo, hi = model.x_lb[coords], model.x_ub[coords]
    x[:, coords] = rng.uniform(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo), (12, len(coords)))
    x[:, coords[:2]] = np.radians(rng.uniform(10, 80, (12, len(coords[:2]))))  # the tasks' range
    x[3, coords] = hi  # at the limits: not held
    p = rest_parameters(model)
    held = []
    for row in x:
        try:
            held.append(hold_posture(model, row, p))
        except PostureNotHeldError:
            held.append(None)
    ok = [h is not None for h in held]
    assert sum(ok) >= 6
    xs, us = hold_postures(model, x[ok], p)
    assert us is not None
    assert np.array_equal(xs, np.array([h[0] for h in held if h is not None]))
    assert np.array_equal(us, np.array([h[1] for h in held if h is not None]))
    # held: every state derivative zero with the returned excitations
    f = np.array([np.asarray(model.dynamics(xi, ui, p)).ravel() for xi, ui in zip(xs, us,
                                                                                strict=True)])
    assert np.max(np.abs(f)) < 1e-6
    assert hold_postures(model, x[ok], p, controls=False)[1] is None
    if not all(ok):
        first = ok.index(False)
        with pytest.raises(PostureNotHeldError) as info:
            hold_postures(model, x, p)
        assert info.value.row == first


def test_one_exact_step_where_the_accelerations_are_affine() -> None:
    # rigid tendons: q''(a) is affine, so the one step on unit differences is the solution the
    # general steps (differences over 1e-6, repeated to convergence) reach
    from brachium.models.elbow import elbow

    model = arm_model()
    assert equilibrium._layout(model).affine
    assert not equilibrium._layout(elbow(tendon="compliant")).affine
    rng = np.random.default_rng(5)
    x = np.tile(model.x0, (40, 1))
    x[:, list(model.coordinates)] = np.radians(rng.uniform(20, 80, (40, 2)))
    p = np.broadcast_to(rest_parameters(model), (40, model.n_params))
    a1, _, _, acc1 = equilibrium._gauss_newton(model, x, p, 1e-6, True)
    a2, _, _, acc2 = equilibrium._gauss_newton(model, x, p, 1e-6, False)
    held = np.max(np.abs(acc2), 1) <= 1e-6
    assert held.sum() >= 20 and np.any(a2[held] > 0.01)
    assert np.max(np.abs(a1[held] - a2[held])) < 1e-12
    assert np.max(np.abs(acc1[held])) < 1e-8


def test_faces_kept_without_the_enumeration_are_its_own(monkeypatch) -> None:
    # The arm's problems (weighted Jacobian of order 1e8): where the optimality test of the
    # best face without an upper bound fails but that face costs < 1, _optimal_faces keeps it
    # without enumerating every face; the enumeration picks the same face
    problems = []
    original = equilibrium._optimal_faces

    def spy(weighted: np.ndarray, target: np.ndarray) -> np.ndarray:
        problems.append((weighted, target))
        return original(weighted, target)

    monkeypatch.setattr(equilibrium, "_optimal_faces", spy)
    model = arm_model()
    rng = np.random.default_rng(11)
    x = np.tile(model.x0, (300, 1))
    x[:, list(model.coordinates)] = np.radians(rng.uniform([10, 30], [80, 120], (300, 2)))
    hold_postures(model, x, rest_parameters(model), controls=False)
    weighted, target = (np.concatenate(v) for v in zip(*problems, strict=True))
    n = weighted.shape[2]
    free, upper = equilibrium._faces(n)
    lower = equilibrium._lower_faces(n)
    a, cost = equilibrium._face_minimisers(weighted, target, free[lower], upper[lower])
    rows = np.arange(len(a))
    best = np.argmin(cost, 1)
    point = a[rows, best]
    gradient = point + np.einsum("kmn,km->kn", weighted,
                                 np.einsum("kmn,kn->km", weighted, point) - target)
    failed = ~np.all((free[lower][best] != 0) | (gradient > 0), axis=1)
    kept = failed & (cost[rows, best] < 1.0)
    assert kept.sum() >= 30  # the case occurs
    every = np.argmin(equilibrium._face_minimisers(weighted, target, free, upper)[1], 1)
    got = original(weighted, target)
    assert np.array_equal(got, every)
    assert np.array_equal(got[kept], lower[best[kept]])
