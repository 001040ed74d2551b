"""The RL environments: gymnasium/SB3 contracts, seeding, rewards = cost terms, the batched
VecEnv = DummyVecEnv, and an OCP solution replayed through the environment."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.vec_env import DummyVecEnv

import brachium.rl  # noqa: F401 - registers the environments
from brachium import ocp, tasks
from brachium.errors import ParameterError, UnknownOptionError
from brachium.rl import ENVIRONMENTS, make_vec_env
from brachium.rl.config import make_config
from brachium.rl.environments import ArmCircleEnv, ElbowReachEnv

CASES = [(env_id, mode) for env_id in ENVIRONMENTS
         for mode in ("continuous", "increment", "levels")]


@pytest.mark.parametrize(("env_id", "mode"), CASES)
def test_gymnasium_and_sb3_checkers_pass(env_id, mode):
    env = gym.make(env_id, action_mode=mode).unwrapped
    check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=False)


def test_seeded_resets_repeat_and_differ():
    env = gym.make("brachium/ElbowReach-v0")
    a = env.reset(seed=7)
    b = env.reset(seed=7)
    c = env.reset(seed=8)
    assert a[1]["instance"] == b[1]["instance"]
    assert np.array_equal(a[0], b[0])
    assert a[1]["instance"] != c[1]["instance"]
    fixed = gym.make("brachium/ElbowReach-v0", initial_deg=45, target_deg=110, duration=0.5)
    obs, info = fixed.reset(seed=1)
    assert info["instance"] == {"initial_deg": 45.0, "target_deg": 110.0}
    assert obs[0] == pytest.approx(np.radians(45), abs=1e-6)


def test_effort_reward_term_is_the_cost_integral():
    """Constant excitations over an interval: ∫ Σu² dt = Σu² × dt exactly."""
    env = gym.make("brachium/ElbowReach-v0", initial_deg=60, target_deg=100)
    env.reset(seed=0)
    action = np.array([0.2, -0.6], dtype=np.float32)
    _, reward, _, _, info = env.step(action)
    u = (action.astype(float) + 1) / 2
    assert info["cost_effort"] == pytest.approx(np.sum(u**2) * 0.01, rel=1e-9)
    assert info["cost_smoothness"] == 0.0  # no previous control on the first step
    _, _, _, _, info2 = env.step(-action)
    du = (-action.astype(float) + 1) / 2 - u
    assert info2["cost_smoothness"] == pytest.approx(1e-4 * np.sum(du**2) / 0.01, rel=1e-9)
    assert reward == pytest.approx(-info["running_cost"] - info["distance"] * 0.01, rel=1e-9)


@pytest.mark.parametrize("env_id", list(ENVIRONMENTS))
def test_vec_env_equals_dummy_vec_env(env_id):
    n = 3
    mode = "increment" if env_id == "brachium/ElbowReach-v0" else "continuous"
    short = {"revolutions": 0.2} if env_id == "brachium/ArmCircle-v0" else {"duration": 0.2}
    vec = make_vec_env(env_id, n, seed=11, action_mode=mode, **short)
    dummy = DummyVecEnv([lambda: gym.make(env_id, action_mode=mode, **short)
                         for _ in range(n)])
    dummy.seed(11)
    assert np.array_equal(vec.reset(), dummy.reset())
    vec.action_space.seed(3)
    finished = 0
    for _ in range(60):  # three episodes of 20 steps per row: auto-resets included
        actions = np.array([vec.action_space.sample() for _ in range(n)])
        o1, r1, d1, i1 = vec.step(actions)
        o2, r2, d2, i2 = dummy.step(actions)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2)
        for a, b in zip(i1, i2, strict=True):
            assert a["TimeLimit.truncated"] == b["TimeLimit.truncated"]
            if "terminal_observation" in b:
                finished += 1
                assert np.array_equal(a["terminal_observation"], b["terminal_observation"])
    assert finished >= n * 2


def test_ocp_solution_replayed_through_the_environment():
    """Multiple shooting with 10 RK4 substeps per 10 ms interval is the environment's own
    integrator: the replay reproduces the optimum and its running cost."""
    task = tasks.reach(initial_deg=45, target_deg=110, duration=0.5)
    sol = ocp.solve(task, ocp.transcription("multiple-shooting", 50, substeps=10))
    assert sol.success
    env = gym.make("brachium/ElbowReach-v0", initial_deg=45, target_deg=110, duration=0.5,
                   terminate_on_success=False)
    env.reset(seed=0)
    traj = sol.trajectory
    states, running = [], 0.0
    for k in range(50):
        _, _, terminated, truncated, info = env.step(2 * traj.u[k] - 1)
        states.append(env.unwrapped.batch.x[0].copy())
        running += info["running_cost"]
    assert truncated and not terminated
    error = np.max(np.abs(np.array(states) - traj.x[1:]))
    assert error < max(sol.dynamic_consistency_error, 1e-6)
    # every running term with its weight: effort, smoothness and (default since the movement
    # shape validation) jerk; the final-rest term is terminal and not in the running cost
    ocp_running = sum(term.weight * sol.cost_terms[term.name] for term in task.terms
                      if term.integrand is not None or term.control_rate)
    assert running == pytest.approx(ocp_running, rel=1e-2)


def test_bad_options_are_refused():
    with pytest.raises(UnknownOptionError, match="Did you mean 'increment'"):
        ElbowReachEnv(action_mode="incremnt")
    with pytest.raises(UnknownOptionError, match="task family"):
        make_config("reech")
    with pytest.raises(ParameterError, match="multiple of substep_dt"):
        ElbowReachEnv(control_dt=0.0105, substep_dt=1e-3)
    with pytest.raises(ParameterError, match="target_deg must lie in"):
        ElbowReachEnv(target_deg=170)
    with pytest.raises(ParameterError, match="noorani2025"):
        ArmCircleEnv(reward="noorani2025")
    with pytest.raises(UnknownOptionError, match="environment"):
        make_vec_env("brachium/ElbowReech-v0", 2)
    with pytest.raises(UnknownOptionError, match="Did you mean 'target_deg'"):
        ElbowReachEnv(target_dg=100)


def test_many_substeps_run_as_a_loop_with_the_same_numbers(monkeypatch):
    """Beyond UNROLL_SUBSTEPS the interval is a mapaccum loop (compliant tendons need hundreds
    of substeps): the same arithmetic as the flat expression."""
    import brachium.rl.step as core

    task = tasks.reach(metabolic_weight=1.0)
    flat = core.step_function(task, 0.01, 12, ())
    monkeypatch.setattr(core, "UNROLL_SUBSTEPS", 4)
    loop = core.step_function(task, 0.01, 12, ())
    args = (task.model.state(**task.initial_state), [0.3, 0.6], task.model.p_default, 0.05,
            task.instance, [0.0])
    for a, b in zip(flat(*args), loop(*args), strict=True):
        assert np.allclose(np.asarray(a), np.asarray(b), rtol=1e-13, atol=1e-15)
    assert np.asarray(flat(*args)[1]).size == 3  # effort, metabolic and jerk integrals


@pytest.mark.parametrize("env_id", ["brachium/ElbowReach-v0", "brachium/ArmCircle-v0"])
def test_simd_rows_equal_the_scalar_environment(env_id):
    """From 4 rows up the batch runs the SIMD kernel: within 1e-12 of the single env."""
    n = 8
    vec = make_vec_env(env_id, n, seed=5)
    if vec.batch.step_fn.simd_width < 2:
        pytest.skip("no SIMD kernel on this machine")
    dummy = DummyVecEnv([lambda: gym.make(env_id) for _ in range(n)])
    dummy.seed(5)
    assert np.array_equal(vec.reset(), dummy.reset())
    actions = np.random.default_rng(2).uniform(-1, 1, (40, n, vec.action_space.shape[0]))
    worst = 0.0
    for a in actions:
        o1, r1, d1, _ = vec.step(a.astype(np.float32))
        o2, r2, d2, _ = dummy.step(a.astype(np.float32))
        assert np.array_equal(d1, d2)
        worst = max(worst, float(np.max(np.abs(o1 - o2))), float(np.max(np.abs(r1 - r2))))
    assert worst < 1e-5  # float32 observations; the states agree to ~1e-14 relative
    rows = vec.batch.x
    singles = np.array([env.unwrapped.batch.x[0] for env in dummy.envs])
    assert np.max(np.abs(rows - singles) / (1 + np.abs(singles))) < 1e-12


@pytest.mark.parametrize(("blocked", "statement"), [
    (("torch", "stable_baselines3"), "import brachium.rl.training"),
    (("gymnasium",), "from brachium.rl.environments import ElbowReachEnv"),
    (("stable_baselines3",), "import brachium.rl; brachium.rl.make_vec_env("
                             "'brachium/ElbowReach-v0', 2)"),
])
def test_a_missing_rl_extra_names_its_install_command(blocked, statement):
    """Without the rl extra, ``import brachium.rl`` works (nothing to register) and the
    environments and training raise MissingExtraError naming ``pip install 'brachium[rl]'``."""
    import subprocess
    import sys

    code = (f"import sys\nfor m in {blocked!r}: sys.modules[m] = None\n"
            "import brachium.rl\nfrom brachium.errors import MissingExtraError\n"
            f"try:\n    {statement}\nexcept MissingExtraError as e:\n    print(e)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=True)
    assert "pip install 'brachium[rl]'" in done.stdout


def test_registration_by_import_of_brachium_rl_not_of_brachium():
    """gymnasium's convention for a third-party package: importing brachium.rl registers the
    ids (``import brachium`` does not import it); ``module:id`` imports it for gym.make."""
    import subprocess
    import sys

    code = ("import sys, gymnasium as gym, brachium\nassert 'brachium.rl' not in sys.modules\n"
            "env = gym.make('brachium.rl:brachium/ArmReach-v0')\n"
            "print(type(env.unwrapped).__name__, env.unwrapped.config.task_options)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=True)
    assert done.stdout.split()[0] == "ArmReachEnv"
    assert gym.spec("brachium/ElbowReach-v0").entry_point == \
        "brachium.rl.environments:ElbowReachEnv"
    assert type(gym.make("brachium/ArmCircle-v0").unwrapped) is ArmCircleEnv


REFERENCE = Path(__file__).parent / "data" / "rl_reference.npz"


def _reference_script():
    """tests/data/rl_reference.py, the script that recorded the reference: its CASES (env id,
    action mode, reward) and KEYS (the info terms compared) are the test's."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("rl_reference", REFERENCE.with_suffix(".py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_RECORDER = _reference_script()
REFERENCE_CASES, REFERENCE_KEYS = _RECORDER.CASES, _RECORDER.KEYS


@pytest.mark.parametrize("case", range(len(REFERENCE_CASES)))
def test_environments_reproduce_the_reference_rollouts(case):
    """The compiled control step changes no number: the single env (80 steps with resets,
    every info key) and the VecEnv of 5 rows on the SIMD kernel (30 steps, auto-resets,
    terminal observations) against rollouts recorded on main 8dd14f1 before it
    (tests/data/rl_reference.py)."""
    env_id, mode, reward = REFERENCE_CASES[case]
    ref = np.load(REFERENCE)
    p = f"c{case}_"
    short = {"revolutions": 0.3} if "Circle" in env_id else {"duration": 0.3}
    env = gym.make(env_id, action_mode=mode, reward=reward, **short)
    obs, _ = env.reset(seed=case)
    observations, rewards, flags, infos = [obs], [], [], []
    for a in ref[p + "single_actions"]:
        action = a.astype(np.float32) if mode == "continuous" else a.astype(np.int64)
        obs, r, terminated, truncated, info = env.step(action if mode != "increment"
                                                       else int(action[0]))
        observations.append(obs)
        rewards.append(r)
        flags.append((terminated, truncated))
        infos.append([float(info.get(key, np.nan)) for key in REFERENCE_KEYS])
        if terminated or truncated:
            observations.append(env.reset()[0])
    assert np.allclose(observations, ref[p + "single_obs"], rtol=0, atol=1e-6)
    assert np.allclose(rewards, ref[p + "single_reward"], rtol=1e-12, atol=1e-13)
    assert np.array_equal(np.array(flags)[:, 0], ref[p + "single_terminated"])
    assert np.array_equal(np.array(flags)[:, 1], ref[p + "single_truncated"])
    assert np.allclose(infos, ref[p + "single_info"], rtol=1e-12, atol=1e-13, equal_nan=True)
    n = 5
    vec = make_vec_env(env_id, n, seed=case, action_mode=mode, reward=reward, **short)
    observations, rewards, dones, terminal = [vec.reset()], [], [], []
    for a in ref[p + "vec_actions"]:
        action = a.astype(np.float32) if mode == "continuous" else a.astype(np.int64)
        o, r, d, i = vec.step(action.reshape(n) if mode == "increment" else action)
        observations.append(o)
        rewards.append(r)
        dones.append(d)
        terminal.append([i[k]["terminal_observation"] if d[k] else np.full(o.shape[1], np.nan)
                         for k in range(n)])
    assert np.allclose(observations, ref[p + "vec_obs"], rtol=0, atol=1e-6)
    assert np.allclose(rewards, ref[p + "vec_reward"], rtol=1e-6, atol=1e-7)  # float32
    assert np.array_equal(dones, ref[p + "vec_done"])
    assert np.allclose(terminal, ref[p + "vec_terminal"], rtol=0, atol=1e-6, equal_nan=True)


def test_reset_and_rollout_instance_options_are_checked():
    """reset(options=...) and rollout instances (both through Batch.reset_rows): unknown key,
    non-finite value, value outside the family's range: one line naming key, value, range."""
    env = gym.make("brachium/ElbowReach-v0")
    with pytest.raises(ParameterError, match=r"target_deg=1000: target_deg must lie in "
                                             r"\[\d+\.\d+, \d+\.\d+\] deg, got 1000.0 deg"):
        env.reset(seed=0, options={"target_deg": 1000})
    with pytest.raises(ParameterError, match=r"reset option target_deg must be a finite number.*"
                                             "got nan"):
        env.reset(options={"target_deg": float("nan")})
    with pytest.raises(UnknownOptionError, match=r"reset option .* 'foo'; accepted: initial_deg, "
                                                 "target_deg"):
        env.reset(options={"foo": 1})
    with pytest.raises(UnknownOptionError, match="Did you mean 'target_deg'"):
        env.reset(options={"target_dg": 100})
    assert env.reset(options={"target_deg": 100})[1]["instance"]["target_deg"] == 100.0
    arm = make_vec_env("brachium/ArmReach-v0", 2, seed=0).batch
    with pytest.raises(ParameterError, match=r"end=\(5, 5\): hand position \(5.000, 5.000\) m"):
        arm.reset_rows(np.arange(2), [np.random.default_rng(0)] * 2, [{"end": (5, 5)}, None])
    with pytest.raises(ParameterError, match=r"start must be a finite number .*got 'near'"):
        arm.reset_rows(np.arange(1), [np.random.default_rng(0)], [{"start": "near"}])


def test_step_counts_beyond_the_limits_are_refused_at_construction():
    """No 15 GB hang: substeps per interval and steps per episode are bounded; a duration that
    is not a whole number of control intervals is refused, naming the count."""
    with pytest.raises(ParameterError, match=r"at most 10000 RK4 substeps .* got 1e\+07 "
                                             r"\(control_dt 0.01 s, substep_dt 1e-09 s\)"):
        gym.make("brachium/ElbowReach-v0", substep_dt=1e-9)
    with pytest.raises(ParameterError, match=r"1 to 100000 control intervals, got duration / "
                                             r"control_dt = 1.0 s / 1e-06 s = 1e\+06"):
        gym.make("brachium/ElbowReach-v0", control_dt=1e-6)
    with pytest.raises(ParameterError, match=r"\(0.505 s\) must be a whole number of control "
                                             r"intervals \(control_dt = 0.01 s\), got 50.5"):
        gym.make("brachium/ElbowReach-v0", duration=0.505)
    with pytest.raises(ParameterError, match="terminate_on_success must be True or False, got "
                                             "'no'"):
        gym.make("brachium/ElbowReach-v0", terminate_on_success="no")
    with pytest.raises(UnknownOptionError, match="info_level 'all'"):
        gym.make("brachium/ElbowReach-v0", info_level="all")


def test_bad_actions_are_refused():
    env = gym.make("brachium/ElbowReach-v0")
    env.reset(seed=0)
    with pytest.raises(ParameterError, match=r"action \[nan, 0.5\] refused: a continuous "
                                             r"action has 2 finite entries \(clipped to "
                                             r"\[-1, 1\]\)"):
        env.step(np.array([np.nan, 0.5], dtype=np.float32))
    with pytest.raises(ParameterError, match=r"action of shape \(3,\) refused: a continuous "
                                             "action has 2 finite entries"):
        env.step(np.zeros(3, dtype=np.float32))
    x = env.unwrapped.batch.x.copy()
    assert np.array_equal(env.unwrapped.batch.x, x)  # a refused action takes no step
    inc = gym.make("brachium/ElbowReach-v0", action_mode="increment")
    inc.reset(seed=0)
    with pytest.raises(ParameterError, match=r"action \[99.0\] refused: an increment action "
                                             r"is one integer in \[0, 4\]"):
        inc.step(99)
    with pytest.raises(ParameterError, match=r"action \[1.5\] refused"):
        inc.step(1.5)
    vec = make_vec_env("brachium/ArmReach-v0", 3, seed=0, action_mode="levels")
    vec.reset()
    with pytest.raises(ParameterError, match=r"action \[0.0, 1.0, 10.0, 2.0\] \(row 1\) "
                                             r"refused: a levels action has 4 integers in "
                                             r"\[0, 9\]"):
        vec.step(np.array([[0, 0, 0, 0], [0, 1, 10, 2], [1, 1, 1, 1]]))


@pytest.mark.parametrize(("action_map", "expected"), [
    ("linear", [0.0, 0.25, 0.5, 0.75, 1.0]),
    # MyoSuite's 1 / (1 + exp(-5 (a - 0.5))): 7.6 % at a = 0, a clipped to [-1, 1]
    ("sigmoid", [5.5277863692359955e-4, 0.0066928509242848554, 0.07585818002124355, 0.5,
                 0.9241418199787566]),
])
def test_action_maps(action_map, expected):
    env = gym.make("brachium/ArmReach-v0", action_map=action_map)
    env.reset(seed=0)
    for a in ([-1.0, -0.5, 0.0, 0.5], [1.0, 3.0, -7.0, 0.0]):
        env.step(np.array(a, dtype=np.float32))
        u = env.unwrapped.batch.u[0, list(env.unwrapped.batch.muscles)]
        want = [expected[{-1.0: 0, -0.5: 1, 0.0: 2, 0.5: 3, 1.0: 4}[min(max(v, -1), 1)]]
                for v in a]
        assert u == pytest.approx(want, rel=1e-12, abs=1e-15)
    with pytest.raises(ParameterError, match="action_map='sigmoid' maps continuous actions"):
        gym.make("brachium/ArmReach-v0", action_map="sigmoid", action_mode="levels")


def test_info_levels_and_reused_vec_env_infos():
    """The single env keeps today's info keys by default; info_level='episode' drops the
    per-step terms. The VecEnv reuses its N dicts and by default holds only what SB3 reads,
    with info_level='terms' the single env's terms."""
    env = gym.make("brachium/ElbowReach-v0", duration=0.1)
    lean = gym.make("brachium/ElbowReach-v0", duration=0.1, info_level="episode")
    env.reset(seed=3)
    lean.reset(seed=3)
    a = np.array([0.2, -0.4], dtype=np.float32)
    full_info, lean_info = env.step(a)[4], lean.step(a)[4]
    assert set(full_info) == {"cost_effort", "cost_smoothness", "cost_jerk", "running_cost",
                              "distance"}
    assert lean_info == {}
    for _ in range(9):
        *_, truncated, full_info = env.step(a)
        *_, lean_info = lean.step(a)
    assert truncated and lean_info == {"is_success": full_info["is_success"]}
    vec = make_vec_env("brachium/ElbowReach-v0", 2, seed=3, duration=0.1)
    terms = make_vec_env("brachium/ElbowReach-v0", 2, seed=3, duration=0.1, info_level="terms")
    vec.reset()
    terms.reset()
    first = vec.step(np.stack([a, a]))[3]
    assert first == [{"TimeLimit.truncated": False}] * 2
    info_terms = terms.step(np.stack([a, a]))[3]
    env.reset(seed=3)
    assert info_terms[0].pop("TimeLimit.truncated") is False
    assert info_terms[0] == pytest.approx(env.step(a)[4], rel=1e-12)
    for _ in range(9):
        infos = vec.step(np.stack([a, a]))[3]
    assert infos is first and infos[0]["TimeLimit.truncated"] is True
    assert set(infos[0]) == {"TimeLimit.truncated", "terminal_observation", "is_success"}
    assert vec.step(np.stack([a, a]))[3][1] == {"TimeLimit.truncated": False}


@pytest.mark.parametrize("reward", ["task", "ocp"])
def test_run_episodes_equals_stepping_by_hand(reward: str) -> None:
    # the one closed-loop loop (evaluate, compare, control.closed_loop) against the same rows
    # stepped one call at a time: returns, dwell, lengths; a full-horizon reward terminates
    # at the horizon, which is no failure, while a row pushed out of the joint range fails
    from brachium.rl.batch import Batch

    config = make_config("reach", reward=reward, terminate_on_success=False, duration=0.3)
    instances = [{"initial_deg": 40.0, "target_deg": 60.0},
                 {"initial_deg": 100.0, "target_deg": 30.0},
                 {"initial_deg": 130.0, "target_deg": 90.0}]
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (30, 3, 2))
    actions[:, 2] = [1.0, -1.0]  # biceps full, triceps off: row 2 leaves the range

    def fresh() -> Batch:
        batch = Batch(config, 3)
        batch.reset_rows(np.arange(3), [np.random.default_rng(0)] * 3, instances)
        return batch

    batch = fresh()
    episodes = batch.run_episodes(lambda k: actions[k])
    by_hand = fresh()
    returns, length = np.zeros(3), np.full(3, 30)
    alive = np.ones(3, dtype=bool)
    for k in range(30):
        _, reward_k, terminated, truncated, _ = by_hand.step(actions[k])
        returns += np.where(alive, reward_k, 0.0)
        length[alive & (terminated | truncated)] = k + 1
        alive &= ~(terminated | truncated)
    assert np.array_equal(episodes.length, length)
    assert np.allclose(episodes.returns, returns, rtol=1e-12, atol=0)
    assert episodes.failed.tolist() == [False, False, True] and length[2] < 30
    assert episodes.x.shape[0] == episodes.u.shape[0] + 1 == int(length.max()) + 1
