"""The control layer: the closed-loop runner reproduces an open-loop optimum on the nominal
plant, perturbations change what they must, and MPC holds the target where open-loop replay
does not."""

from __future__ import annotations

import math

import numpy as np
import pytest

from brachium.control import (
    OpenLoop,
    closed_loop,
    exoskeleton,
    grid_optimum,
    hand_pulse,
    instance_tasks,
    mismatch,
    observation_noise,
)
from brachium.control.mpc import MPC, MPCOptions
from brachium.errors import BrachiumError, ParameterError
from brachium.tasks.metrics import trajectory_metrics

OPTIONS = {"duration": 0.3}
INSTANCE = {"initial_deg": 60.0, "target_deg": 100.0}


@pytest.fixture(scope="module")
def optimum():
    """The reach's optimum on the 10 ms control grid (the environment's integrator)."""
    (task,) = instance_tasks("reach", [INSTANCE], OPTIONS)
    solution = grid_optimum(task, 0.01)
    assert solution.success
    return task, solution


@pytest.fixture(scope="module")
def replay(optimum):
    _, solution = optimum
    return OpenLoop(trajectories=[solution.trajectory])


def test_open_loop_replay_reproduces_the_optimum(optimum, replay):
    """Multiple shooting with the environment's substeps is the plant's integrator: the
    replay's states are the optimum's to its dynamic consistency and every metric agrees."""
    task, solution = optimum
    result = closed_loop(replay, "reach", [INSTANCE], task_options=OPTIONS)
    traj = result.trajectories[0]
    assert traj.complete and len(traj.t) == 31
    error = np.max(np.abs(traj.x - solution.trajectory.x))
    assert error < max(solution.dynamic_consistency_error, 1e-6)
    own = trajectory_metrics(task, solution.trajectory)
    got = result.metrics[0]
    assert got["success"] == own["success"] == 1.0
    assert got["objective"] == pytest.approx(own["objective"], rel=1e-6)
    assert got["effort"] == pytest.approx(own["effort"], rel=1e-6)


def test_a_hand_pulse_pushes_the_forearm_and_spoils_the_open_loop_reach(optimum, replay):
    """A force up (+y) on the hand flexes the elbow (τ = l F_y sin θ > 0): during the pulse
    the forearm runs ahead of the nominal, and the replay misses the target; a zero force
    changes nothing."""
    nominal = closed_loop(replay, "reach", [INSTANCE], task_options=OPTIONS).trajectories[0]
    pushed = closed_loop(replay, "reach", [INSTANCE], task_options=OPTIONS,
                         perturbation=hand_pulse(25.0, 90.0, 0.1))
    traj = pushed.trajectories[0]
    k = 20  # the end of the pulse (0.1 s + 100 ms)
    assert traj["theta_elbow"][k] > nominal["theta_elbow"][k] + math.radians(2)
    lever = 0.2525 * np.sin(traj["theta_elbow"][10:20])
    assert traj["tau_hand_elbow"][10:20] == pytest.approx(25.0 * lever, rel=1e-12)
    assert traj["tau_hand_elbow"][20] == 0.0
    assert pushed.metrics[0]["success"] == 0.0
    assert pushed.metrics[0]["final_angle_error_deg"] > 5.0
    zero = closed_loop(replay, "reach", [INSTANCE], task_options=OPTIONS,
                       perturbation=hand_pulse(0.0, 90.0, 0.1)).trajectories[0]
    assert np.array_equal(zero.x, nominal.x)


def test_noise_is_seeded_and_mismatch_changes_the_plant(replay):
    """Noise reaches only what the controller sees (open loop ignores it: same states); a
    weaker plant (f_max −20 %) starts from its own rest and misses the target."""
    nominal = closed_loop(replay, "reach", [INSTANCE], task_options=OPTIONS)
    noisy = closed_loop(replay, "reach", [INSTANCE], task_options=OPTIONS,
                        perturbation=observation_noise(0.05, seed=1))
    assert np.array_equal(noisy.trajectories[0].x, nominal.trajectories[0].x)
    weak = closed_loop(replay, "reach", [INSTANCE], task_options=OPTIONS,
                       perturbation=mismatch(f_max_scale=0.8))
    assert not np.allclose(weak.trajectories[0].x[0], nominal.trajectories[0].x[0])
    assert weak.metrics[0]["final_angle_error_deg"] > 1.0
    with pytest.raises(ParameterError, match=r"f_max_scale must lie in \[0.8, 1.2\]"):
        mismatch(f_max_scale=1.5)
    with pytest.raises(ParameterError, match=r"pulse force must lie in \[0.5, 25\] N"):
        hand_pulse(40.0, 0.0, 0.1)


@pytest.fixture(scope="module")
def mpc_nominal():
    mpc = MPC(MPCOptions(solver="rti", substeps=2))
    return mpc, closed_loop(mpc, "reach", [INSTANCE], task_options=OPTIONS)


def test_mpc_on_the_nominal_plant_reaches_the_open_loop_optimum(optimum, mpc_nominal):
    """Real-time iterations with a horizon shrinking to the task's end: the target held at
    the end, the objective within 1 % of the open-loop optimum (issue target: 5 %)."""
    task, solution = optimum
    mpc, result = mpc_nominal
    own = trajectory_metrics(task, solution.trajectory)
    got = result.metrics[0]
    assert got["success"] == 1.0
    assert got["final_angle_error_deg"] < 0.1
    assert got["objective"] == pytest.approx(own["objective"], rel=0.01)
    assert len(mpc.solve_times) == 30 and len(result.step_times_s) == 30


def test_mpcs_sharing_their_first_solves_repeat_the_closed_loop(mpc_nominal):
    """The robustness suite gives each job of a worker a new MPC sharing the first solves: a
    second MPC with the first one's solves takes the stored solve (no new one) and gives the
    same closed loop."""
    mpc, first = mpc_nominal
    (stored,) = mpc._starts.values()
    stored["marker"] = marker = object()
    other = MPC(mpc.options, starts=mpc._starts)
    again = closed_loop(other, "reach", [INSTANCE], task_options=OPTIONS)
    assert len(mpc._starts) == 1 and other._rows[0]["marker"] is marker
    assert np.array_equal(again.trajectories[0].x, first.trajectories[0].x)
    assert again.metrics[0]["objective"] == first.metrics[0]["objective"]


@pytest.mark.slow
def test_mpc_holds_the_target_through_a_pulse():
    """A 5 N upward pulse mid-reach spoils the replay; MPC (Ipopt, warm) recovers and holds
    the target."""
    options = {"duration": 0.4}
    replay = OpenLoop(lambda t: grid_optimum(t, 0.01).trajectory)
    pulse = hand_pulse(5.0, 90.0, 0.1)
    open_loop = closed_loop(replay, "reach", [INSTANCE], task_options=options,
                            perturbation=pulse)
    mpc = MPC(MPCOptions(solver="ipopt", substeps=2))
    result = closed_loop(mpc, "reach", [INSTANCE], task_options=options, perturbation=pulse)
    assert open_loop.metrics[0]["success"] == 0.0
    assert result.metrics[0]["success"] == 1.0
    assert result.metrics[0]["final_angle_error_deg"] < 0.1


def test_mpc_with_ipopt_and_a_receding_horizon(optimum):
    """Ipopt warm-started at every step on a 0.1 s horizon (10 nodes, a terminal cost to the
    nominal optimum's state until the horizon reaches the end): within 5 %."""
    task, solution = optimum
    mpc = MPC(MPCOptions(horizon_s=0.1, solver="ipopt", substeps=2))
    result = closed_loop(mpc, "reach", [INSTANCE], task_options=OPTIONS)
    own = trajectory_metrics(task, solution.trajectory)
    assert result.metrics[0]["success"] == 1.0
    assert result.metrics[0]["objective"] == pytest.approx(own["objective"], rel=0.05)


def test_mpc_options_are_checked(optimum):
    task, _ = optimum
    with pytest.raises(ParameterError, match=r"--horizon 0\.5 s is longer than the task"):
        MPC(MPCOptions(horizon_s=0.5)).reset([task], 0.01)
    with pytest.raises(ParameterError, match="--mpc-nodes must be"):
        MPCOptions(nodes=0)
    with pytest.raises(ParameterError, match="--mpc-nodes 7"):
        MPC(MPCOptions(nodes=7)).reset([task], 0.01)
    with pytest.raises(BrachiumError, match="--mpc-solver 'snopt'; accepted: ipopt, rti"):
        MPCOptions(solver="snopt")


def test_the_command_and_the_library_share_the_mpcs_defaults():
    # `brachium robustness` and MPCOptions() run the same MPC when nothing is chosen
    import argparse

    from brachium.cli import robustness

    args = robustness.add_parser(argparse.ArgumentParser().add_subparsers()).parse_args(
        ["--controller", "mpc", "--out", "x"])
    default = MPCOptions()
    assert (args.mpc_solver, args.qp_solver, args.mpc_substeps, args.horizon, args.mpc_nodes) \
        == (default.solver, default.qp_solver, default.substeps, default.horizon_s,
            default.nodes) == ("ipopt", "osqp", 2, None, None)


def test_an_unmodelled_exoskeleton_pulls_with_its_delay(replay):
    """The exo perturbation adds τ = K (θ_target − θ(t − δ)) to the plant: at every sample
    after the delay the output torque is that of the angle δ earlier, and the replay, which
    does not know it, misses the target."""
    result = closed_loop(replay, "reach", [INSTANCE], task_options=OPTIONS,
                         perturbation=exoskeleton(5.0, 0.05))
    traj = result.trajectories[0]
    expected = 5.0 * (math.radians(INSTANCE["target_deg"]) - traj["theta_elbow"][:-5])
    assert traj["tau_exo_elbow"][5:] == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert result.metrics[0]["final_angle_error_deg"] > 5.0


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    """A briefly trained PPO run on the elbow reach (its figures need not be good)."""
    pytest.importorskip("stable_baselines3")
    from brachium.rl import train

    return train("brachium/ElbowReach-v0", algo="ppo", out=tmp_path_factory.mktemp("ppo"),
                 timesteps=256, n_envs=4, seed=1, progress=False,
                 hp={"n_steps": 64, "batch_size": 64, "n_epochs": 1, "n_eval_episodes": 2,
                     "eval_freq": 10_000, "checkpoint_freq": 10_000})


def test_a_zero_perturbation_reproduces_evaluate(ppo_run, tmp_path):
    """The runner with a PolicyController and no perturbation scores the very episodes
    ``brachium evaluate`` scores (same policy, same instances drawn with the same seed): the
    same held success, final error, effort and objective per episode, and the same states.
    """
    from brachium.control import PolicyController
    from brachium.rl.evaluation import evaluate
    from brachium.trajectory import Trajectory

    metrics = evaluate(ppo_run, episodes=4, seed=5, out=tmp_path / "eval")
    controller = PolicyController(ppo_run)
    assert controller.task_options == {"duration": 1.0}
    with pytest.raises(ParameterError, match=r"was made for duration=1\.0, the run has "
                       r"duration=0\.5"):  # the registered environment's own duration
        closed_loop(controller, controller.family, metrics["instances"],
                    task_options={"duration": 0.5})
    result = closed_loop(controller, controller.family, metrics["instances"],
                         task_options=controller.task_options)
    for i, (got, want) in enumerate(zip(result.metrics, metrics["episodes_detail"],
                                        strict=True)):
        saved = Trajectory.load(tmp_path / "eval" / "trajectories" / f"episode_{i:04d}")
        np.testing.assert_allclose(result.trajectories[i].x, saved.x, rtol=0, atol=1e-9)
        for key in ("success", "reached", "final_angle_error_deg", "effort", "objective"):
            assert got[key] == pytest.approx(want[key], rel=1e-9, abs=1e-12), (i, key)


@pytest.mark.parametrize("past_end", [0, 4])
def test_the_real_time_iterations_qp_is_the_nlps_own(optimum, past_end):
    """The QP data the real-time iteration evaluates stage by stage (mapped SX blocks
    scattered into sparse matrices) equal the derivatives of the whole MX NLP at a random
    point: cost, gradient, defects, their Jacobian; the Hessian of the Lagrangian plus a
    multiple of the identity that puts every Gershgorin disc at or right of the margin.
    ``past_end`` intervals of length 0 at the horizon's end (a horizon shrunk to the task's
    end) take the skip branch instead of the RK4, with the same derivatives."""
    import casadi as ca

    from brachium.control.mpc import mpc_nlp
    from brachium.control.rti import CONVEXIFY_MARGIN, qp_function

    task, _ = optimum
    nlp = mpc_nlp(task, MPCOptions(horizon_s=0.1, substeps=2), 0.01)
    rng = np.random.default_rng(4)
    w = rng.uniform(0.2, 0.8, nlp.w.shape[0])
    P = np.zeros(nlp.p.shape[0])
    P[0], P[1:1 + nlp.nodes] = 0.05, 0.01  # t0 and the interval lengths
    P[1 + nlp.nodes - past_end:1 + nlp.nodes] = 0.0
    P[1 + nlp.nodes:1 + nlp.nodes + len(task.instance)] = task.instance
    P[-1] = 3.0  # the reference weight (a terminal term through `rest`)
    lam = rng.normal(0.0, 1.0, nlp.g.shape[0])
    f, grad, g, jac, hess = qp_function(nlp.staged)(w, P, lam)
    lam_s = ca.MX.sym("lam", nlp.g.shape[0])
    exact = ca.Function("exact", [nlp.w, nlp.p, lam_s], [
        nlp.f, ca.gradient(nlp.f, nlp.w), nlp.g, ca.jacobian(nlp.g, nlp.w),
        ca.hessian(nlp.f + ca.dot(lam_s, nlp.g), nlp.w)[0]])(w, P, lam)
    if past_end:  # the skipped intervals: end state = start state, no cost, no curvature
        n_x = nlp.x_scale.size
        tail = slice(n_x * (nlp.nodes - past_end), n_x * nlp.nodes)
        np.testing.assert_array_equal(np.array(g).ravel()[tail],
                                      (w[n_x:n_x * (nlp.nodes + 1)] - w[:n_x * nlp.nodes])[tail])
    for got, want in zip((f, grad, g, jac), exact[:4], strict=True):
        np.testing.assert_allclose(np.array(ca.densify(got)), np.array(ca.densify(want)),
                                   rtol=1e-10, atol=1e-12)
    H, H_exact = np.array(ca.densify(hess)), np.array(ca.densify(exact[4]))
    shift = np.diag(H - H_exact)
    assert np.allclose(H - H_exact, np.diag(shift), atol=1e-10)
    assert np.ptp(shift) < 1e-10 and shift[0] >= 0
    gershgorin = np.diag(H) - (np.abs(H).sum(axis=1) - np.abs(np.diag(H)))
    assert gershgorin.min() >= CONVEXIFY_MARGIN - 1e-9
    if shift[0] > 0:  # the smallest shift that does it
        assert gershgorin.min() == pytest.approx(CONVEXIFY_MARGIN, abs=1e-9)


@pytest.mark.parametrize("active", [5, 3, 1])
def test_the_stage_ordered_qp_solves_the_mpcs_qp(active):
    """HPIPM on the QP rearranged in stage order (node 0's state and the excitations of the
    length-0 intervals eliminated, those intervals' defects telescoped into one stage) gives
    the step and the multipliers of the full QP's KKT system, solved directly: a random
    multiple-shooting QP of the MPC's layout (5 intervals, 2 states, 1 excitation), node 0
    fixed, one state fixed at node ``active``, a terminal block at node 5."""
    import casadi as ca

    from brachium.control.stage_qp import StageQP
    from brachium.errors import ParameterError

    N, nx, nu = 5, 2, 1
    n_w, n_g = nx * (N + 1) + nu * N, nx * N
    rng = np.random.default_rng(7)

    def x(k):
        return list(range(k * nx, (k + 1) * nx))

    def u(k):
        return list(range(nx * (N + 1) + k * nu, nx * (N + 1) + (k + 1) * nu))

    H = np.zeros((n_w, n_w))
    for k in range(N + 1):
        z = x(k) + (u(k) if k < N else [])
        if k < active or k == N:  # the intervals of length > 0 and the terminal term
            M = rng.normal(size=(len(z), len(z)))
            H[np.ix_(z, z)] = M @ M.T + 0.5 * np.eye(len(z))
        else:
            H[z, z] = 1e-7  # the regularisation's shift only
    A = np.zeros((n_g, n_w))
    for k in range(N):
        rows = list(range(k * nx, (k + 1) * nx))
        A[np.ix_(rows, x(k + 1))] = np.eye(nx)
        if k < active:
            A[np.ix_(rows, x(k) + u(k))] = -rng.normal(size=(nx, nx + nu))
        else:  # the skip branch: exactly -I on the state, 0 on the excitation
            A[np.ix_(rows, x(k))] = -np.eye(nx)
    h_sp = ca.sparsify(ca.DM(H)).sparsity()
    a_pattern = A.copy()
    for k in range(active, N):  # the excitations' structural zeros of the skip branch
        a_pattern[k * nx:(k + 1) * nx, u(k)] = 1.0
    a_sp = ca.sparsify(ca.DM(a_pattern)).sparsity()

    def nonzeros(M, pattern):  # M's entries at the pattern's nonzeros (column-major)
        colind, row = pattern.colind(), pattern.row()
        return np.array([M[row[e], c] for c in range(n_w) for e in range(colind[c],
                                                                       colind[c + 1])])

    h_nz, a_nz = nonzeros(H, h_sp), nonzeros(A, a_sp)
    grad, b = rng.normal(size=n_w), rng.normal(size=n_g)
    chain = [i for k in range(active + 1, N) for i in x(k)]
    grad[chain] = 0.0  # the length-0 intervals' states between node `active` and N: no cost
    lbx, ubx = np.full(n_w, -1e3), np.full(n_w, 1e3)
    fixed = x(0) + [x(active)[0]] + [i for k in range(active, N) for i in u(k)]
    values = rng.normal(size=len(fixed))
    lbx[fixed] = ubx[fixed] = values
    # the full QP's KKT system with the fixed variables as equalities
    E = np.eye(n_w)[fixed]
    K = np.block([[H, A.T, E.T], [A, np.zeros((n_g, n_g + len(fixed)))],
                  [E, np.zeros((len(fixed), n_g + len(fixed)))]])
    sol = np.linalg.solve(K, np.concatenate([-grad, b, values]))
    d_ref, lam_ref, mu_ref = sol[:n_w], sol[n_w:n_w + n_g], sol[n_w + n_g:]

    qp = StageQP(h_sp, a_sp, N, nx, nu, {"error_on_fail": False})
    d, lam_g, lam_x, stats = qp.solve(h_nz, grad, a_nz, b, lbx, ubx, active)
    assert stats["success"]
    scale = np.abs(d_ref).max()
    np.testing.assert_allclose(d, d_ref, atol=1e-6 * scale)
    np.testing.assert_allclose(lam_g, lam_ref, atol=1e-5 * np.abs(lam_ref).max())
    np.testing.assert_allclose(lam_x[fixed], mu_ref, atol=1e-5 * np.abs(mu_ref).max())
    with pytest.raises(ParameterError, match=r"active intervals must lie in \[1, 5\], got 0"):
        qp.solve(h_nz, grad, a_nz, b, lbx, ubx, 0)
    if chain:
        grad[chain[0]] = 1.0
        with pytest.raises(ParameterError, match="no cost on the states of nodes"):
            qp.solve(h_nz, grad, a_nz, b, lbx, ubx, active)
    coupled = H.copy()
    coupled[u(0)[0], u(1)[0]] = coupled[u(1)[0], u(0)[0]] = 0.1  # a smoothness term's entry
    with pytest.raises(ParameterError, match="Hessian of blocks per stage"):
        StageQP(ca.sparsify(ca.DM(coupled)).sparsity(), a_sp, N, nx, nu, {})


def test_the_real_time_iteration_with_hpipm_follows_the_one_with_osqp(monkeypatch):
    """On the reach without a smoothness term (which couples stages), the real-time
    iteration with HPIPM on the stage-ordered QP gives the closed loop of the one with osqp
    on the whole QP (the same SQP steps, to the QP solvers' tolerances); an HPIPM stopped at
    one iteration fails every QP, and its osqp fallback then gives osqp's closed loop
    exactly; with the smoothness term HPIPM is refused, naming the fix."""
    from brachium.control import mpc as mpc_module

    options = {**OPTIONS, "smoothness_weight": 0.0}
    runs = {}
    for qp in ("osqp", "hpipm"):
        mpc = MPC(MPCOptions(solver="rti", qp_solver=qp, substeps=2))
        runs[qp] = closed_loop(mpc, "reach", [INSTANCE], task_options=options)
        assert runs[qp].metrics[0]["success"] == 1.0
        if qp == "hpipm":  # HPIPM's status 0: solved (1: its iteration limit)
            assert mpc.statuses.count("0") >= 0.9 * len(mpc.statuses), mpc.statuses
    np.testing.assert_allclose(runs["hpipm"].trajectories[0].x, runs["osqp"].trajectories[0].x,
                               atol=1e-5)
    assert runs["hpipm"].metrics[0]["objective"] == pytest.approx(
        runs["osqp"].metrics[0]["objective"], rel=1e-4)
    monkeypatch.setitem(mpc_module.HPIPM_OPTIONS, "iter_max", 1)
    mpc = MPC(MPCOptions(solver="rti", qp_solver="hpipm", substeps=2))
    failing = closed_loop(mpc, "reach", [INSTANCE], task_options=options)
    assert all(s.startswith("1; osqp: ") for s in mpc.statuses[1:]), mpc.statuses
    np.testing.assert_array_equal(failing.trajectories[0].x, runs["osqp"].trajectories[0].x)
    with pytest.raises(ParameterError, match="smoothness term couples consecutive excitations"):
        closed_loop(MPC(MPCOptions(solver="rti", qp_solver="hpipm", substeps=2)), "reach",
                    [INSTANCE], task_options=OPTIONS)
