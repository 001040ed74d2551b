"""The fast paths of trajectory optimisation: compiled NLP functions from the disk cache and the
compiled re-integration behind the dynamic-consistency figure. Same numbers as the slow paths."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from ocp_problems import double_integrator_task

import brachium.models as bm
from brachium import ocp, tasks
from brachium.errors import ParameterError
from brachium.models import schedule_rollout
from brachium.models.schedule_rollout import compile_schedule_rollout
from brachium.models.simulate import simulate
from brachium.ocp.nlp import NLP_CFLAGS


@pytest.fixture
def calls(tmp_path, monkeypatch, compiler_calls) -> list[list[str]]:
    """A private cache; the compiler invocations."""
    monkeypatch.setenv("BRACHIUM_CACHE_DIR", str(tmp_path))
    return compiler_calls


@pytest.mark.parametrize("scheme", ["hermite-simpson", "trapezoidal"])
def test_compiled_nlp_same_solution_and_cached(scheme, calls) -> None:
    task, exact = double_integrator_task()
    plain = ocp.solve(task, ocp.transcription(scheme, 16))
    assert plain.objective == pytest.approx(exact, rel=0.06)
    compiled = ocp.solve(task, ocp.transcription(scheme, 16),
                         options=ocp.SolverOptions(compiled=True))
    nlp_builds = [c for c in calls if NLP_CFLAGS[0] in c]
    assert len(nlp_builds) == 1
    assert compiled.success and compiled.iterations == plain.iterations
    assert compiled.objective == pytest.approx(plain.objective, rel=1e-12)
    np.testing.assert_allclose(compiled.trajectory.x, plain.trajectory.x, rtol=1e-9, atol=1e-12)
    # the same problem built again (a new model object, a new MX graph): no build
    task2, _ = double_integrator_task()
    again = ocp.solve(task2, ocp.transcription(scheme, 16),
                      options=ocp.SolverOptions(compiled=True))
    assert len([c for c in calls if NLP_CFLAGS[0] in c]) == 1
    assert again.objective == compiled.objective and again.iterations == compiled.iterations
    # another mesh is another problem
    ocp.solve(task2, ocp.transcription(scheme, 8), options=ocp.SolverOptions(compiled=True))
    assert len([c for c in calls if NLP_CFLAGS[0] in c]) == 2


def test_compiled_nlp_without_compiler_falls_back(calls, monkeypatch) -> None:
    task, _ = double_integrator_task()
    plain = ocp.solve(task, ocp.transcription("hermite-simpson", 16))
    monkeypatch.setenv("PATH", "")
    monkeypatch.delenv("CC", raising=False)
    with pytest.warns(RuntimeWarning, match="no C compiler"):
        sol = ocp.solve(task, ocp.transcription("hermite-simpson", 16),
                        options=ocp.SolverOptions(compiled=True))
    assert sol.objective == plain.objective and sol.iterations == plain.iterations
    # the default solve needs no compiler: the consistency check falls back to CVODES quietly
    monkeypatch.setattr(schedule_rollout, "_schedule_rollouts", {})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        quiet = ocp.solve(task, ocp.transcription("hermite-simpson", 16))
    assert quiet.objective == plain.objective
    assert quiet.dynamic_consistency_error == pytest.approx(plain.dynamic_consistency_error,
                                                            abs=1e-6)


def test_schedule_rollout_equals_simulate_rk4(calls) -> None:
    """The compiled rollout with time-varying controls and parameters is simulate's RK4."""
    model = bm.arm()
    dt, n = 2e-3, 150
    t = dt * np.arange(n + 1)
    rng = np.random.default_rng(3)
    U = 0.1 + 0.5 * rng.random((n, model.nu))
    g = model.parameter_index("gravity")

    def gravity(tt: np.ndarray) -> np.ndarray:
        return 9.81 + 2.0 * np.sin(7.0 * np.asarray(tt))

    ref = simulate(model, model.x0, U, n * dt, dt=dt, method="rk4", n_substeps=1,
                   parameters={"gravity": gravity})
    P = np.tile(model.p_default, (n, 1))
    P[:, g] = gravity(t[:-1] + dt / 2)
    roll = compile_schedule_rollout(model)
    assert roll.backend == "c"
    np.testing.assert_allclose(roll(model.x0, U, P, dt), ref.x, rtol=1e-12, atol=1e-12)
    ref2 = simulate(model, model.x0, U, n * dt, dt=dt, method="rk4", n_substeps=2,
                    parameters={"gravity": gravity})
    np.testing.assert_allclose(roll(model.x0, U, P, dt, 2), ref2.x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(roll(model.x0, U[:10], model.p_default, dt),
                               simulate(model, model.x0, U[:10], 10 * dt, dt=dt,
                                        n_substeps=1).x,
                               rtol=1e-12, atol=1e-12)
    with pytest.raises(ParameterError, match=r"U\[0, 0\] \(a_AD\) = 2.0 is outside"):
        roll(model.x0, np.full((3, model.nu), 2.0), model.p_default, dt)
    # substeps rolled in C: equal to simulate's substeps and to the VM's unrolled ones
    stiff = bm.arm(tendon="compliant", curves="degroote2016", activation_dynamics=True)
    x0 = stiff.x0
    U3 = np.full((20, stiff.nu), 0.3)
    ref = simulate(stiff, x0, U3, 20 * dt, dt=dt, method="rk4", n_substeps=4)
    fast = compile_schedule_rollout(stiff)(x0, U3, stiff.p_default, dt, 4)
    np.testing.assert_allclose(fast, ref.x, rtol=1e-12, atol=1e-12)
    vm = compile_schedule_rollout(stiff, backend="casadi")
    assert vm.backend == "casadi"
    np.testing.assert_allclose(vm(x0, U3, stiff.p_default, dt, 4), fast, rtol=1e-12, atol=1e-12)


def test_dynamic_consistency_measures_collocation_not_integrator() -> None:
    """On the reach, the compiled RK4 figure matches CVODES at tight tolerances."""
    task = tasks.reach()
    scheme = ocp.transcription("hermite-simpson", 50)
    sol = ocp.solve(task, scheme)
    assert 0 < sol.dynamic_consistency_error < 1e-4
    traj = sol.trajectory
    model = task.model
    grid = scheme.grid()
    T = float(traj.t[-1])
    n_fine = 20 * len(grid.tau_u)
    dt = T / n_fine

    def excitation(tt: np.ndarray) -> np.ndarray:
        tau = np.asarray(tt) + dt / 2
        return np.column_stack([np.interp(tau, traj.t, traj.u[:, i]) for i in range(model.nu)])

    t = dt * np.arange(n_fine + 1)
    P = task.parameter_values(t[:-1] + dt / 2)
    rk4 = compile_schedule_rollout(model)(traj.x[0], excitation(t[:-1]), P, dt)
    tight = simulate(model, traj.x[0], excitation, T, dt=dt, method="cvodes", rtol=1e-12,
                     atol=1e-12, parameters={n: float(P[0, i])
                                             for i, n in enumerate(model.parameters)})
    scale = ocp.problem.bound_scale(task.lower, task.upper)
    assert np.max(np.abs(rk4 - tight.x) / scale) < 1e-7
