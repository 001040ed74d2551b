"""Compiled export of the symbolic models (brachium.models.compiled, rollout, kernels)."""

from __future__ import annotations

import numpy as np
import pytest

import brachium.models as bm
from brachium.errors import MissingExtraError, ParameterError, UnknownOptionError
from brachium.models.compiled import compile_model
from brachium.models.integrators import rk4_step
from brachium.models.rollout import compile_rollout

DT = 1e-3
#: a compiler failure falls back with a RuntimeWarning: make that a test failure
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")


@pytest.fixture(scope="module", autouse=True)
def _module_cache(tmp_path_factory: pytest.TempPathFactory):
    """Never touch the user's cache: one cache directory for the whole module."""
    with pytest.MonkeyPatch.context() as mpatch:
        mpatch.setenv("BRACHIUM_CACHE_DIR", str(tmp_path_factory.mktemp("cache")))
        yield


@pytest.fixture(scope="module")
def rigid() -> bm.Model:
    return bm.arm()


@pytest.fixture(scope="module")
def compliant() -> bm.Model:
    return bm.arm(tendon="compliant", curves="degroote2016", activation_dynamics=True)


@pytest.fixture(scope="module")
def bare() -> bm.Model:
    return bm.arm(muscles=False)


def reference_step(model: bm.Model, x, u, p, dt: float, n_substeps: int = 1) -> np.ndarray:
    """RK4 on CasADi's virtual machine, written independently of export.rk4_step."""
    h = dt / n_substeps
    f = model.dynamics

    def rhs(z):
        return np.asarray(f(z, u, p)).reshape(-1)

    x = np.asarray(x, dtype=float)
    with np.errstate(invalid="ignore", over="ignore"):
        for _ in range(n_substeps):
            k1 = rhs(x)
            k2 = rhs(x + h / 2 * k1)
            k3 = rhs(x + h / 2 * k2)
            k4 = rhs(x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def random_states(model: bm.Model, rng: np.random.Generator, n: int) -> np.ndarray:
    """Random states inside the physical bounds (velocities within ±5 rad/s)."""
    lb, ub = model.x_lb.copy(), model.x_ub.copy()
    lb[2:4], ub[2:4] = -5.0, 5.0
    if model.nx > 4:  # compliant tendon: normalised tendon forces in [0, 1.5]
        ub[5::2] = 1.5
    return lb + (ub - lb) * rng.random((n, model.nx))


def random_controls(model: bm.Model, rng: np.random.Generator, n: int) -> np.ndarray:
    return model.u_lb + (model.u_ub - model.u_lb) * rng.random((n, model.nu))


def assert_close(a, b) -> None:
    """Equal to 1e-12 (relative, with 1e-12 absolute near zero); NaN where the other is NaN."""
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, equal_nan=True)


@pytest.mark.parametrize("which, n_substeps", [("rigid", 1), ("compliant", 2)])
def test_step_matches_symbolic(which, n_substeps, request) -> None:
    model = request.getfixturevalue(which)
    outputs = ["hand_x", "hand_y", "force_BB", "energy"]
    c = compile_model(model, dt=DT, n_substeps=n_substeps, outputs=outputs)
    assert c.backend == "c" and c.library_path is not None and c.library_path.exists()
    assert (c.dt, c.n_substeps, c.output_names) == (DT, n_substeps, tuple(outputs))
    rng = np.random.default_rng(1)
    idx = [model.output_index(n) for n in outputs]
    p = model.p_default.copy()
    p[model.parameter_index("hand_force_x")] = 3.0
    n_finite = 0
    for x, u in zip(random_states(model, rng, 12), random_controls(model, rng, 12), strict=True):
        ref = reference_step(model, x, u, p, DT, n_substeps)
        # the stiff compliant tendon can blow up RK4 from far-from-equilibrium random states:
        # then both give NaN in the same places
        n_finite += bool(np.all(np.isfinite(ref)))
        assert_close(c.step(x, u, p), ref)
        x_next, y_next = c.step_outputs(x, u, p)
        assert_close(x_next, ref)
        y_ref = np.asarray(model.output_function(ref, u, p)).reshape(-1)[idx]
        assert_close(y_next, y_ref)
        assert_close(c.dynamics(x, u, p), np.asarray(model.dynamics(x, u, p)).reshape(-1))
        y = np.asarray(model.output_function(x, u, p)).reshape(-1)[idx]
        assert_close(c.outputs(x, u, p), y)
    assert n_finite >= 8
    # p=None means the model's defaults
    x, u = model.x0, np.full(model.nu, 0.3)
    assert_close(c.step(x, u), reference_step(model, x, u, model.p_default, DT, n_substeps))


def test_rolled_substeps_equal_unrolled(compliant) -> None:
    """The library loops its substeps (a CasADi fold over one RK4 substep); the SIMD kernel
    and CasADi's virtual machine unroll them into one expression: the same numbers."""
    c = compile_model(compliant, dt=DT, n_substeps=2, outputs=["hand_x", "hand_y"])
    assert not c._step_fn.is_a("SXFunction")
    unrolled = c._step_function(rolled=False)
    assert unrolled.is_a("SXFunction")
    rng = np.random.default_rng(8)
    X = compliant.x0 + 1e-3 * rng.standard_normal((9, compliant.nx))
    U = random_controls(compliant, rng, 9)
    loop = [c.step_outputs(x, u) for x, u in zip(X, U, strict=True)]
    for (x_next, y_next), x, u in zip(loop, X, U, strict=True):
        ref = unrolled(x, u, compliant.p_default)
        assert_close(x_next, np.asarray(ref[0]).reshape(-1))
        assert_close(y_next, np.asarray(ref[1]).reshape(-1))
    assert c.simd
    x_batch, y_batch = c.step_batch_outputs(X, U)
    assert_close(x_batch, np.array([a for a, _ in loop]))
    assert_close(y_batch, np.array([b for _, b in loop]))


def test_batch_equals_loop(rigid) -> None:
    rng = np.random.default_rng(2)
    n = 16
    c = compile_model(rigid, dt=DT, outputs=["hand_x"], batch=n)
    X, U = random_states(rigid, rng, n), random_controls(rigid, rng, n)
    P = np.tile(rigid.p_default, (n, 1))
    P[:, rigid.parameter_index("gravity")] = rng.uniform(0.0, 20.0, n)
    loop = np.array([c.step(x, u, p) for x, u, p in zip(X, U, P, strict=True)])
    assert_close(c.step_batch(X, U, P), loop)
    Xn, Y = c.step_batch_outputs(X, U, P)
    assert_close(Xn, loop)
    # some random states diverge to NaN within the step: the unchecked path propagates them
    unchecked = compile_model(rigid, dt=DT, outputs=["hand_x"], batch=n, checked=False)
    assert_close(Y[:, 0], [unchecked.outputs(x, u, p)[0]
                           for x, u, p in zip(loop, U, P, strict=True)])
    # shared P of shape (np,) and the default P
    shared = np.array([c.step(x, u) for x, u in zip(X, U, strict=True)])
    assert_close(c.step_batch(X, U, rigid.p_default), shared)
    assert_close(c.step_batch(X, U), shared)
    with pytest.raises(ParameterError, match="batch=16"):
        c.step_batch(X[:3], U[:3])


def test_batch_any_n_compiled_on_demand(bare) -> None:
    rng = np.random.default_rng(3)
    c = compile_model(bare, dt=DT, n_substeps=3)
    for n in (1, 5):
        X, U = random_states(bare, rng, n), random_controls(bare, rng, n)
        loop = np.array([c.step(x, u) for x, u in zip(X, U, strict=True)])
        assert_close(c.step_batch(X, U), loop)
        fixed = compile_model(bare, dt=DT, n_substeps=3, batch=n)  # map in the same library
        assert fixed.backend == "c"
        assert_close(fixed.step_batch(X, U), loop)


def test_casadi_fallback_same_numbers(rigid, monkeypatch) -> None:
    rng = np.random.default_rng(4)
    X, U = random_states(rigid, rng, 4), random_controls(rigid, rng, 4)
    fast = compile_model(rigid, dt=DT, outputs=["hand_y"])
    fast_batch = fast.step_batch(X, U)  # compiles the mapped stepper while cc still works
    monkeypatch.setenv("PATH", "")
    monkeypatch.delenv("CC", raising=False)
    with pytest.warns(RuntimeWarning, match="falling back to CasADi's virtual machine"):
        slow = compile_model(rigid, dt=DT, outputs=["hand_y"])
    assert slow.backend == "casadi" and slow.library_path is None
    for x, u in zip(X, U, strict=True):
        assert_close(slow.step(x, u), fast.step(x, u))
        assert_close(slow.step_outputs(x, u)[1], fast.step_outputs(x, u)[1])
        assert_close(slow.dynamics(x, u), fast.dynamics(x, u))
        assert_close(slow.outputs(x, u), fast.outputs(x, u))
    assert_close(slow.step_batch(X, U), fast_batch)
    with pytest.raises(MissingExtraError, match="needs a C compiler"):
        compile_model(rigid, dt=DT, backend="c")
    explicit = compile_model(rigid, dt=DT, backend="casadi")  # no warning: asked for
    assert explicit.backend == "casadi"


def test_rollout_equals_steps(rigid) -> None:
    n_steps = 50
    roll = compile_rollout(rigid, dt=DT, n_steps=n_steps, n_substeps=2)
    c = compile_model(rigid, dt=DT, n_substeps=2)
    rng = np.random.default_rng(5)
    U = random_controls(rigid, rng, n_steps)
    X = roll(rigid.x0, U)
    assert X.shape == (n_steps + 1, rigid.nx)
    x = rigid.x0.copy()
    assert_close(X[0], x)
    for k in range(n_steps):
        x = c.step(x, U[k])
        assert_close(X[k + 1], x)
    with pytest.raises(ParameterError, match=rf"\({n_steps}, 4\)"):
        roll(rigid.x0, U[:-1])


def test_bad_sizes(rigid) -> None:
    c = compile_model(rigid, dt=DT, outputs=["hand_x"])
    x, u = rigid.x0, np.zeros(4)
    with pytest.raises(ParameterError, match="x of model 'arm' must have 4 entries"):
        c.step(x[:3], u)
    with pytest.raises(ParameterError, match="u of model 'arm' must have 4 entries"):
        c.step(x, np.zeros(5))
    with pytest.raises(ParameterError, match="p of model 'arm' must have 10 entries"):
        c.dynamics(x, u, [9.81])
    with pytest.raises(ParameterError, match=r"shape \(N, 4\)"):
        c.step_batch(np.zeros((3, 5)), np.zeros((3, 4)))
    with pytest.raises(ParameterError, match=r"shape \(3, 4\)"):
        c.step_batch(np.zeros((3, 4)), np.zeros((2, 4)))
    with pytest.raises(ParameterError, match=r"\(10,\) or \(3, 10\)"):
        c.step_batch(np.zeros((3, 4)), np.zeros((3, 4)), np.zeros((2, 10)))
    with pytest.raises(ParameterError, match="dt must be positive"):
        compile_model(rigid, dt=0.0)
    with pytest.raises(ParameterError, match="n_substeps"):
        compile_model(rigid, dt=DT, n_substeps=0)
    with pytest.raises(ParameterError, match="without outputs"):
        compile_model(rigid, dt=DT).step_outputs(x, u)
    # lists are accepted
    assert_close(c.step(list(x), [0.0] * 4), c.step(x, u))


def test_unknown_options(rigid) -> None:
    with pytest.raises(UnknownOptionError, match="Did you mean 'casadi'"):
        compile_model(rigid, dt=DT, backend="casadii")
    with pytest.raises(UnknownOptionError, match="hand_x"):
        compile_model(rigid, dt=DT, outputs=["hand_z"])


def test_symbolic_step_is_casadi_function(rigid) -> None:
    """integrators.rk4_step (the one RK4 behind export) matches the independent RK4."""
    f = rk4_step(rigid, DT, 1)
    ref = reference_step(rigid, rigid.x0, np.full(4, 0.2), rigid.p_default, DT)
    assert_close(np.asarray(f(rigid.x0, np.full(4, 0.2), rigid.p_default)).reshape(-1), ref)


@pytest.mark.parametrize("which", ["rigid", "compliant", "bare"])
def test_simd_batch_matches_scalar(which, request) -> None:
    """The SIMD kernel (this CPU's width) equals the scalar stepper to 1e-12 relative."""
    model = request.getfixturevalue(which)
    c = compile_model(model, dt=DT, n_substeps=1, outputs=["hand_x", "hand_y"])
    assert c.simd and c.simd_width in (2, 4, 8)
    rng = np.random.default_rng(7)
    n = 37  # not a multiple of any width: the tail is exercised
    X, U = random_states(model, rng, n), random_controls(model, rng, n)
    P = np.tile(model.p_default, (n, 1))
    P[:, model.parameter_index("gravity")] = rng.uniform(0.0, 20.0, n)
    unchecked = compile_model(model, dt=DT, n_substeps=1, outputs=["hand_x", "hand_y"],
                              checked=False)
    loop = [unchecked.step_outputs(x, u, p) for x, u, p in zip(X, U, P, strict=True)]
    x_ref, y_ref = np.array([a for a, _ in loop]), np.array([b for _, b in loop])
    # rows that diverge within the step (|dx/dt| ~ 1e45 from extreme random states) end
    # non-finite on both paths, inf on one where NaN on the other, and their outputs are
    # trigonometric functions of ~1e20 rad: compared as "not finite" only
    sane = np.all(np.abs(x_ref) < 1e6, axis=1)
    assert sane.sum() >= n // 2

    def same(a, b) -> None:
        a, b = np.where(np.isfinite(a), a, np.nan), np.where(np.isfinite(b), b, np.nan)
        assert_close(a, b)

    for width in (1, c.simd_width):
        x_next, y_next, bad = c._call_batch(X, U, P, width=width)
        same(x_next, x_ref)
        assert_close(y_next[sane], y_ref[sane])
        assert not bad.any()
    # width 1 is the scalar code itself: bit for bit
    np.testing.assert_array_equal(c._call_batch(X, U, P, width=1)[0], x_ref)
    # shared parameters (row stride 0), the serial map, and two threads
    shared = np.array([unchecked.step(x, u) for x, u in zip(X, U, strict=True)])
    same(c.step_batch(X, U), shared)
    serial = compile_model(model, dt=DT, n_substeps=1, outputs=["hand_x", "hand_y"],
                           simd=False)
    assert not serial.simd and serial.simd_width == 0
    assert_close(serial.step_batch(X, U), shared)
    big = np.repeat(X, 8, axis=0), np.repeat(U, 8, axis=0)
    threaded = compile_model(model, dt=DT, n_substeps=1, threads=2)
    np.testing.assert_array_equal(threaded.step_batch(*big), c.step_batch(*big))


def test_checked_mode(rigid) -> None:
    """NaN/inf inputs and controls outside the bounds are refused, naming the value."""
    c = compile_model(rigid, dt=DT, outputs=["hand_x"])
    x, u = rigid.x0.copy(), np.full(4, 0.2)
    c.step(x, u)
    c.step(x, np.ones(4) + 1e-13)  # within BOUND_TOLERANCE, as in simulate
    bad_x = x.copy()
    bad_x[1] = np.nan
    with pytest.raises(ParameterError, match=r"x\[1\] \(theta_elbow\) = nan is not finite"):
        c.step(bad_x, u)
    with pytest.raises(ParameterError, match=r"u\[2\] \(a_BB\) = 1.5 is outside its bounds "
                                             r"\[0, 1\]"):
        c.step(x, [0.2, 0.2, 1.5, 0.2])
    with pytest.raises(ParameterError, match=r"u\[0\] \(a_AD\) = -0.1 is outside"):
        c.dynamics(x, [-0.1, 0.2, 0.2, 0.2])
    with pytest.raises(ParameterError, match=r"u\[3\] \(a_TB\) = inf is not finite"):
        c.outputs(x, [0.2, 0.2, 0.2, np.inf])
    p = rigid.p_default.copy()
    p[rigid.parameter_index("gravity")] = -np.inf
    with pytest.raises(ParameterError, match=r"p\[\d+\] \(gravity\) = -inf is not finite"):
        c.step_outputs(x, u, p)
    c.step(x, u)  # the default parameters are restored after a bad p
    X, U = np.tile(x, (5, 1)), np.full((5, 4), 0.2)
    U[3, 1] = 2.0
    with pytest.raises(ParameterError, match=r"U\[3, 1\] \(a_PD\) = 2.0 is outside"):
        c.step_batch(X, U)
    with pytest.raises(ParameterError, match=r"U\[3, 1\]"):
        compile_model(rigid, dt=DT, simd=False).step_batch(X, U)
    # the unchecked fast path propagates NaN and extrapolates outside the bounds
    fast = compile_model(rigid, dt=DT, checked=False)
    assert np.isnan(fast.step(bad_x, u)).all()
    assert np.isfinite(fast.step(x, [0.2, 0.2, 1.5, 0.2])).all()
    assert np.isnan(fast.step_batch(np.tile(bad_x, (3, 1)), np.full((3, 4), 0.2))).all()
    roll = compile_rollout(rigid, dt=DT, n_steps=5)
    U5 = np.full((5, 4), 0.2)
    U5[4, 0] = np.nan
    with pytest.raises(ParameterError, match=r"U\[4, 0\] \(a_AD\) = nan is not finite"):
        roll(x, U5)
    assert np.isnan(compile_rollout(rigid, dt=DT, n_steps=5, checked=False)(x, U5)[-1]).all()


def test_common_subexpressions_change_no_bit(monkeypatch) -> None:
    """CasADi's ``cse`` on the model's functions and on the environment's control step: the
    same numbers to the bit along an arm episode (states from the environment's own steps,
    random actions), with fewer operations than the same functions built without it."""
    import gymnasium as gym

    import brachium.models.model as model_module
    import brachium.rl  # noqa: F401 - registers the environments
    import brachium.rl.control as control_module
    import brachium.rl.step as step_module
    from brachium.models.arm import arm
    from brachium.rl.control import ControlStep

    env = gym.make("brachium/ArmReach-v0")
    env.reset(seed=0)
    batch = env.unwrapped.batch
    args = (batch.task, batch.config, batch.n_substeps, batch.n_steps, batch.delay_steps,
            batch.outputs)
    with_cse, model_cse = ControlStep(*args).step, arm()
    for module in (model_module, control_module, step_module):
        monkeypatch.setattr(module, "FUNCTION_OPTIONS", {})
    plain, model_plain = ControlStep(*args).step, arm()
    assert with_cse.n_instructions() < 0.6 * plain.n_instructions()
    assert model_cse.output_function.n_instructions() < \
        model_plain.output_function.n_instructions()

    z, p, c = batch.z[0].copy(), batch.step_fn.inputs[2][0].copy(), batch.c[0].copy()
    rng = np.random.default_rng(0)
    for _ in range(batch.n_steps):
        a = rng.uniform(-1, 1, with_cse.size1_in(1))
        out_cse = [np.asarray(v) for v in with_cse(z, a, p, c)]
        out_plain = [np.asarray(v) for v in plain(z, a, p, c)]
        for v_cse, v_plain in zip(out_cse, out_plain, strict=True):
            np.testing.assert_array_equal(v_cse, v_plain)
        x = z[: model_cse.nx]  # the bare arm's angles and speeds
        u = rng.uniform(0, 1, model_cse.nu)
        for name in ("dynamics", "output_function"):
            np.testing.assert_array_equal(
                np.asarray(getattr(model_cse, name)(x, u, model_cse.p_default)),
                np.asarray(getattr(model_plain, name)(x, u, model_plain.p_default)))
        z = out_cse[0].ravel()
    assert np.all(np.isfinite(z))
