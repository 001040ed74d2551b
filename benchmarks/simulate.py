"""Simulation speed of the compiled models (brachium.models.compiled) and MuJoCo, as JSON lines.

Run: ``python benchmarks/simulate.py`` (about a minute). Every line is one JSON object::

    {"benchmark": ..., "median_s" | "value": ..., "unit": ..., "target": ..., "n_repeats": ...}

The process is pinned to one CPU core. Compiled libraries come from the usual cache
(``$BRACHIUM_CACHE_DIR`` or ``~/.cache/brachium/compiled``); the cold/warm compile times are
measured in a fresh temporary cache.
"""

from __future__ import annotations

import math
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np
from benchmark_common import emit
from benchmark_common import machine_info as common_machine_info

import brachium.models as bm
from brachium.models.arm import ARM_MUSCLES
from brachium.models.compiled import compile_model
from brachium.models.integrators import rk4_step
from brachium.models.kernels import CFLAGS
from brachium.models.mjcf import arm_mjcf
from brachium.models.rollout import compile_rollout

DT = 1e-3
N_STEPS = 1000  # 1 s



#: the best (minimum) time of the last median_time call [s]: on a shared machine the median
#: carries the other jobs' load, the minimum is closer to what the code can do
LAST_BEST: list[float] = [float("nan")]


def median_time(fn: Callable[[], Any], *, repeats: int, number: int = 1) -> float:
    """Median over ``repeats`` of the mean wall time [s] of ``number`` calls of ``fn``
    (the minimum is left in ``LAST_BEST[0]``)."""
    fn()  # warm up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    LAST_BEST[0] = min(times)
    return statistics.median(times)


def machine_info() -> dict[str, Any]:
    """CPU model, core count, versions."""
    import mujoco

    return common_machine_info(casadi=ca.__version__, numpy=np.__version__,
                               mujoco=mujoco.__version__, cflags=" ".join(CFLAGS))


def excitations(model: bm.Model) -> np.ndarray:
    """Prescribed controls (N_STEPS, nu), zero-order hold: sinusoids inside the bounds."""
    t = np.arange(N_STEPS) * DT
    if model.name == "arm_bare":  # joint torques [N m]
        return np.column_stack([4.0 * np.sin(2 * math.pi * t), 2.0 * np.cos(2 * math.pi * t)])
    phase = np.arange(model.nu)[None, :] * math.pi / 2  # activations in [0.1, 0.9]
    wave = 0.5 + 0.5 * np.sin(2 * math.pi * 1.5 * t[:, None] + phase)
    return model.u_lb + (model.u_ub - model.u_lb) * (0.1 + 0.8 * wave)


# --------------------------------------------------------------------------- MuJoCo


def mujoco_benchmarks(brachium_bare_s: float, X_brachium: np.ndarray, U: np.ndarray) -> None:
    """1 s of the bare arm in MuJoCo (Python loop of mj_step and mujoco.rollout)."""
    import mujoco
    from mujoco import rollout

    m = mujoco.MjModel.from_xml_string(arm_mjcf(timestep=DT))
    d = mujoco.MjData(m)
    x0 = X_brachium[0]

    def reset() -> None:
        mujoco.mj_resetData(m, d)
        d.qpos[:] = x0[:2]
        d.qvel[:] = x0[2:]

    def loop() -> None:
        reset()
        for k in range(N_STEPS):
            d.ctrl[:] = U[k]
            mujoco.mj_step(m, d)

    t_loop = median_time(loop, repeats=15)
    loop()
    q_loop = np.concatenate([d.qpos, d.qvel])
    emit(benchmark="mujoco_bare_arm_1s_python_loop", median_s=t_loop, unit="s", target=None,
         n_repeats=15, note="mj_step in a Python loop, torque motors, RK4, dt 1 ms")

    reset()
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state0, spec)
    ctrl = U[None, :, :]
    state_out = np.empty((1, N_STEPS, state0.size))
    with rollout.Rollout(nthread=0) as roller:

        def run() -> None:
            roller.rollout(m, d, state0[None, :], ctrl, state=state_out)

        t_roll = median_time(run, repeats=30)
    emit(benchmark="mujoco_bare_arm_1s_rollout", median_s=t_roll, unit="s", target=None,
         n_repeats=30, note="mujoco.rollout (C loop, one thread), torque motors")
    q_roll = state_out[0, -1, 1:1 + m.nq + m.nv]
    emit(benchmark="brachium_vs_mujoco_bare_arm_1s_ratio", value=brachium_bare_s / t_roll,
         unit="brachium/mujoco wall time", target=None, n_repeats=30,
         note="compiled mapaccum rollout vs mujoco.rollout; < 1 means brachium is faster")
    emit(benchmark="brachium_vs_mujoco_bare_arm_1s_state_difference",
         value=float(np.max(np.abs(q_roll - X_brachium[-1]))), unit="max |Δx| at t = 1 s",
         target=1e-6, n_repeats=1,
         loop_vs_rollout=float(np.max(np.abs(q_loop - q_roll))),
         note="same model in both engines: agreement checks the MJCF, not the timing")


def muscled_arm_mjcf() -> str:
    """The Table II arm with MuJoCo ``<muscle>`` actuators on fixed tendons.

    Each tendon's length is ``-r q`` with r the muscle's moment arm at the default posture
    (θ = 0, 90°) from brachium's model (constant for AD and PD, as in brachium; the elbow
    muscles' moment arms vary with the angle in brachium but are fixed here), force = F_max,
    MuJoCo's own force–length–velocity curves and activation dynamics (10 ms / 40 ms). A
    timing workload of the same size, not the same muscle model.
    """
    arm = bm.arm(activation_dynamics=True)
    y = np.asarray(arm.output_function(arm.x0, np.zeros(arm.nu), arm.p_default)).ravel()
    tendons, actuators = [], []
    for m in ("AD", "PD", "BB", "TB"):
        r = float(y[arm.output_index(f"moment_arm_{m}")])
        joint = "shoulder" if m in ("AD", "PD") else "elbow"
        span = sorted([-r * -math.pi / 2, -r * math.pi])
        f_max = next(mp.f_max for mp in ARM_MUSCLES if mp.name == m)
        tendons.append(f'<fixed name="{m}"><joint joint="{joint}" coef="{-r}"/></fixed>')
        actuators.append(f'<muscle name="{m}" tendon="{m}" force="{f_max}" '
                         f'lengthrange="{span[0]} {span[1]}"/>')
    bare = arm_mjcf(timestep=DT)
    return bare.replace("  <actuator>\n", "  <tendon>\n    " + "\n    ".join(tendons)
                        + "\n  </tendon>\n  <actuator>\n    " + "\n    ".join(actuators)
                        + "\n").replace(
        '    <motor name="tau_shoulder" joint="shoulder" gear="1"/>\n'
        '    <motor name="tau_elbow" joint="elbow" gear="1"/>\n', "")


def mujoco_muscled_benchmark(brachium_muscled_s: float, U: np.ndarray) -> None:
    """1 s of the four-muscle arm in MuJoCo (``mujoco.rollout``) against brachium's."""
    import mujoco
    from mujoco import rollout

    m = mujoco.MjModel.from_xml_string(muscled_arm_mjcf())
    d = mujoco.MjData(m)
    d.qpos[:] = [0.0, math.pi / 2]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state0, spec)
    state_out = np.empty((1, N_STEPS, state0.size))
    with rollout.Rollout(nthread=0) as roller:

        def run() -> None:
            roller.rollout(m, d, state0[None, :], U[None, :, :], state=state_out)

        t_roll = median_time(run, repeats=30)
    emit(benchmark="mujoco_muscled_arm_1s_rollout", median_s=t_roll, unit="s", target=None,
         n_repeats=30, note="mujoco.rollout, 4 <muscle> actuators on fixed tendons, RK4, 1 ms")
    emit(benchmark="brachium_vs_mujoco_muscled_arm_1s_ratio", value=brachium_muscled_s / t_roll,
         unit="brachium/mujoco wall time", target=1.0, n_repeats=30,
         note="brachium arm(activation_dynamics=True) compiled rollout vs mujoco.rollout of a "
              "muscled arm of the same size; < 1 means brachium is faster")


# --------------------------------------------------------------------------- main


def main() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    emit(**machine_info())
    arm, bare = bm.arm(), bm.arm(muscles=False)

    # compile times in a fresh cache (cold: codegen + cc; warm: codegen + hash + dlopen)
    old = os.environ.get("BRACHIUM_CACHE_DIR")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["BRACHIUM_CACHE_DIR"] = tmp
        t0 = time.perf_counter()
        compile_model(arm, dt=DT)
        cold = time.perf_counter() - t0
        warm = median_time(lambda: compile_model(arm, dt=DT), repeats=5)
    if old is None:
        del os.environ["BRACHIUM_CACHE_DIR"]
    else:
        os.environ["BRACHIUM_CACHE_DIR"] = old
    emit(benchmark="compile_arm_cold", median_s=cold, unit="s", target=None, n_repeats=1)
    emit(benchmark="compile_arm_warm_cache", median_s=warm, unit="s", target=None, n_repeats=5)

    # 1 s of simulation, one C call of a mapaccum rollout
    results = {}
    arm_act = bm.arm(activation_dynamics=True)
    for name, model in (("arm", arm), ("arm_bare", bare), ("arm_activation", arm_act)):
        roll = compile_rollout(model, dt=DT, n_steps=N_STEPS)
        U = excitations(model)
        X = roll(model.x0, U)
        assert np.all(np.isfinite(X)), name
        t = median_time(lambda roll=roll, model=model, U=U: roll(model.x0, U), repeats=101)
        results[name] = (t, X, U)
        emit(benchmark=f"{name}_1s_rk4_1ms_rollout", median_s=t, best_s=LAST_BEST[0], unit="s",
             target=8e-4 if name == "arm" else None, n_repeats=101,
             note="one C call of a CasADi mapaccum over 1000 RK4 steps")

    # the same 1 s as Python loops (compiled step via ctypes, CasADi's own call)
    c = compile_model(arm, dt=DT)
    U = results["arm"][2]

    def loop_compiled() -> np.ndarray:
        x = arm.x0
        for k in range(N_STEPS):
            x = c.step(x, U[k])
        return x

    x_end = loop_compiled()
    assert np.allclose(x_end, results["arm"][1][-1], rtol=1e-12, atol=1e-12)
    t = median_time(loop_compiled, repeats=21)
    emit(benchmark="arm_1s_rk4_1ms_python_loop_compiled_step", median_s=t, unit="s",
         target=None, n_repeats=21)
    f_casadi = rk4_step(arm, DT)
    pd = arm.p_default

    def loop_casadi() -> None:
        x = arm.x0
        for k in range(N_STEPS):
            x = f_casadi(x, U[k], pd)

    t = median_time(loop_casadi, repeats=5)
    emit(benchmark="arm_1s_rk4_1ms_python_loop_casadi_call", median_s=t, unit="s",
         target=None, n_repeats=5)

    # per-call latency of one step
    x0, u0 = arm.x0, U[0]
    t = median_time(lambda: c.step(x0, u0), repeats=21, number=20000)
    emit(benchmark="arm_step_latency_ctypes", median_s=t, unit="s per call", target=5e-6,
         n_repeats=21, note="CompiledModel.step incl. size checks, copies, lock")
    kernel = c._step  # the bare C call on the preallocated buffers, for reference
    t = median_time(kernel, repeats=21, number=20000)
    emit(benchmark="arm_step_latency_raw_c_call", median_s=t, unit="s per call", target=None,
         n_repeats=21, note="ctypes call only (compute + ~0.5 µs ctypes)")
    t = median_time(lambda: f_casadi(x0, u0, pd), repeats=11, number=2000)
    emit(benchmark="arm_step_latency_casadi_call", median_s=t, unit="s per call", target=None,
         n_repeats=11, note="casadi.Function.__call__ of the same SX stepper")
    cb = compile_model(bare, dt=DT)
    ub = results["arm_bare"][2][0]
    t = median_time(lambda: cb.step(bare.x0, ub), repeats=21, number=20000)
    emit(benchmark="arm_bare_step_latency_ctypes", median_s=t, unit="s per call", target=5e-6,
         n_repeats=21)

    # batched steps per second: SIMD kernel and CasADi's serial map on one core, then SIMD
    # split over both cores
    rng = np.random.default_rng(0)
    for name, model in (("arm", arm), ("arm_bare", bare)):
        for n in (1, 64, 256, 1024):
            X = np.tile(model.x0, (n, 1)) + 0.1 * rng.standard_normal((n, model.nx))
            Ub = model.u_lb + (model.u_ub - model.u_lb) * rng.random((n, model.nu))
            number = max(10, 20000 // n)
            rates = {}
            for kind, opts in (("simd", {"simd": True}), ("serial", {"simd": False})):
                cm = compile_model(model, dt=DT, batch=n, **opts)
                t = median_time(lambda cm=cm, X=X, Ub=Ub: cm.step_batch(X, Ub), repeats=11,
                                number=number)
                rates[kind] = n / t
                emit(benchmark=f"{name}_batched_rk4_steps_per_s_N{n}_{kind}", value=n / t,
                     best=n / LAST_BEST[0], unit="steps/s",
                     target=2e6 if (n, name, kind) == (256, "arm", "simd") else None,
                     n_repeats=11, median_s=t, simd_width=cm.simd_width,
                     note="step_batch, one core; simd: brachium.models.simd kernel, serial: "
                          "one C call of CasADi's Function.map(N)")
            emit(benchmark=f"{name}_batched_simd_speedup_N{n}",
                 value=rates["simd"] / rates["serial"], unit="simd/serial steps per second",
                 target=None, n_repeats=11)
    cores = getattr(os, "sched_getaffinity", lambda _: set())(0)
    all_cores = set(range(os.cpu_count() or 1))
    if hasattr(os, "sched_setaffinity") and len(all_cores) > 1:
        os.sched_setaffinity(0, all_cores)
        for n in (256, 1024):
            X = np.tile(arm.x0, (n, 1)) + 0.1 * rng.standard_normal((n, arm.nx))
            Ub = arm.u_lb + (arm.u_ub - arm.u_lb) * rng.random((n, arm.nu))
            cm = compile_model(arm, dt=DT, batch=n, threads=len(all_cores))
            t = median_time(lambda cm=cm, X=X, Ub=Ub: cm.step_batch(X, Ub), repeats=11,
                            number=max(10, 20000 // n))
            emit(benchmark=f"arm_batched_rk4_steps_per_s_N{n}_simd_{len(all_cores)}_threads",
                 value=n / t, best=n / LAST_BEST[0], unit="steps/s",
                 target=3.5e6 if n == 256 else None,
                 n_repeats=11, median_s=t, simd_width=cm.simd_width,
                 note="step_batch split over threads (ctypes releases the GIL); the host's "
                      "other load shares these cores")
        os.sched_setaffinity(0, cores)

    # MuJoCo side by side (bare arm, torque motors)
    t_bare, X_bare, U_bare = results["arm_bare"]
    mujoco_benchmarks(t_bare, X_bare, U_bare)
    t_act, _, U_act = results["arm_activation"]
    mujoco_muscled_benchmark(t_act, U_act)


if __name__ == "__main__":
    sys.exit(main())
