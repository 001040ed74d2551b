"""Exoskeleton sweeps: the same table on a process pool and on a real Dask cluster, resume,
failing points, and a killed worker.

The grid is 2 gains × 2 delays × 2 gravities of the elbow reach, trapezoidal with 20 intervals
on 0.5 s (state spacing 25 ms, so a 25 ms delay is one step): about 0.15 s per point.
"""

from __future__ import annotations

import json
import math
import os
import threading
import time
from pathlib import Path

import pytest
from test_cli_validation import default_sigint

import brachium
from brachium.compare.sweep import run_sweep
from brachium.errors import MissingExtraError, OutputDirectoryError, ParameterError

GRID = dict(task="reach", exo_joints=("elbow",), exo_gains=(0, 5), exo_delays=(0, 0.025),
            params={"gravity": (0, 9.81)}, scheme="trapezoidal", nodes=20, progress=False)
REPO = str(Path(brachium.__file__).resolve().parent.parent)
VOLATILE = {"wall_s", "solve_time_s"}


def table(out: Path) -> dict[str, dict]:
    rows = json.loads((out / "results.json").read_text())["rows"]
    return {row["key"]: {k: v for k, v in row.items() if k not in VOLATILE} for row in rows}


@pytest.fixture(scope="module")
def pool_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("pool")
    result = run_sweep(out=out, executor="local:2", **GRID)
    return out, result


def test_the_process_pool_solves_every_point(pool_sweep):
    out, result = pool_sweep
    assert (result.computed, result.reused, result.failed) == (8, 0, 0)
    rows = table(out)
    assert len(rows) == 8 and all(r["status"] == "ok" for r in rows.values())
    # gain 0: the delay changes nothing; a gain changes the optimum
    # (to Ipopt's tolerance: the jerk term of the default reach leaves 8e-10 between them)
    assert rows["elbow_g0_d0_gravity0"]["objective"] == pytest.approx(
        rows["elbow_g0_d0.025_gravity0"]["objective"], rel=1e-7)
    assert rows["elbow_g5_d0.025_gravity0"]["objective"] > \
        1.5 * rows["elbow_g0_d0_gravity0"]["objective"]
    for name in ("results.csv", "report.md", "report.html",
                 "figures/heatmap_metabolic_cost_w_per_kg_gravity0.png"):
        assert (out / name).exists(), name
    assert len((out / "results.csv").read_text().splitlines()) == 9
    assert (out / "points" / "elbow_g5_d0.025_gravity9.81" / "trajectory.npz").exists()


def test_resume_skips_stored_points_and_is_fast(pool_sweep, tmp_path):
    out, _ = pool_sweep
    before = table(out)
    start = time.perf_counter()
    again = run_sweep(out=out, executor="local:2", report=False, **GRID)
    elapsed = time.perf_counter() - start
    assert (again.computed, again.reused) == (0, 8)
    assert elapsed < 1.0, elapsed  # no pool, no solve: reading 8 small files
    assert table(out) == before
    # a grown grid computes only the new points
    grown = run_sweep(out=out, executor="local:2", report=False,
                      **{**GRID, "exo_gains": (0, 5, 10)})
    assert (grown.computed, grown.reused) == (4, 8)


def test_other_settings_in_the_same_directory_are_refused(pool_sweep, tmp_path):
    out, _ = pool_sweep
    with pytest.raises(OutputDirectoryError, match="nodes"):
        run_sweep(out=out, executor="local:2", **{**GRID, "nodes": 40})


def test_bad_options_are_named(tmp_path):
    with pytest.raises(ParameterError, match=r"--exo-delay 0\.01"):
        run_sweep(out=tmp_path, **{**GRID, "exo_delays": (0, 0.01)})
    with pytest.raises(ParameterError, match="--exo-joint shoulder"):
        run_sweep(out=tmp_path, **{**GRID, "exo_joints": ("shoulder",)})
    with pytest.raises(ParameterError, match="--param mass"):
        run_sweep(out=tmp_path, **{**GRID, "params": {"mass": (1, 2)}})
    with pytest.raises(ParameterError, match="--exo-joint"):  # a string, not a sequence
        run_sweep(out=tmp_path, **{**GRID, "exo_joints": "elbow"})
    with pytest.raises(ParameterError, match="--nodes must be an integer >= 2"):
        run_sweep(out=tmp_path, **{**GRID, "nodes": 2.5})
    with pytest.raises(ParameterError, match="--executor"):
        run_sweep(out=tmp_path, executor="threads", **GRID)
    assert not any(tmp_path.iterdir())  # nothing written


def test_a_failing_point_is_recorded_and_the_sweep_goes_on(tmp_path):
    # gravity 100 m/s² is more than the elbow's muscles can hold: the start at rest is
    # refused by name before any solve
    result = run_sweep(out=tmp_path, executor="local:2", max_iter=100,
                       **{**GRID, "exo_gains": (0,), "exo_delays": (0,),
                          "params": {"gravity": (0, 100)}})
    rows = table(tmp_path)
    assert result.failed == 1 and len(rows) == 2
    bad, good = rows["elbow_g0_d0_gravity100"], rows["elbow_g0_d0_gravity0"]
    assert bad["status"] == "error" and "initial_deg" in bad["error"]
    assert good["status"] == "ok"
    assert "Failed points" in (tmp_path / "report.md").read_text()
    # a rerun keeps the failure unless asked to retry it
    assert run_sweep(out=tmp_path, executor="local:2", max_iter=100, report=False,
                     **{**GRID, "exo_gains": (0,), "exo_delays": (0,),
                        "params": {"gravity": (0, 100)}}).computed == 0


def test_missing_dask_names_the_extra(monkeypatch, tmp_path):
    import builtins

    real_import = builtins.__import__

    def no_distributed(name, *args, **kwargs):
        if name == "distributed" or name.startswith("distributed."):
            raise ImportError("No module named 'distributed'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_distributed)
    with pytest.raises(MissingExtraError, match=r"brachium\[distributed\]"):
        run_sweep(out=tmp_path, executor="dask://127.0.0.1:1", **GRID)


@pytest.fixture(scope="module")
def cluster():
    pytest.importorskip("distributed")
    from brachium.compare.cluster import subprocess_cluster

    pythonpath = os.pathsep.join([REPO, os.environ.get("PYTHONPATH", "")])
    with subprocess_cluster(2, env={"PYTHONPATH": pythonpath}) as running:
        yield running


def test_dask_gives_the_same_table_as_the_process_pool(pool_sweep, cluster, tmp_path):
    out, _ = pool_sweep
    result = run_sweep(out=tmp_path, executor=cluster.executor, **GRID)
    assert (result.computed, result.failed) == (8, 0)
    pool = {k: v for k, v in table(out).items() if "_g10_" not in k}
    dask = table(tmp_path)
    assert dask.keys() == pool.keys()
    for key, row in dask.items():
        for column, value in row.items():
            expected = pool[key][column]
            if isinstance(value, float) and math.isfinite(value):
                assert value == pytest.approx(expected, rel=1e-9, abs=1e-15), (key, column)
            else:
                assert value == expected, (key, column)


def test_a_killed_worker_loses_no_finished_point(cluster, tmp_path):
    """Kill one of the two workers as soon as the first point is stored: Dask reruns its
    task elsewhere, every finished point stays on disk, and the table is complete."""
    points = tmp_path / "points"
    seen: dict[str, float] = {}

    def kill_after_first_point() -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            stored = list(points.glob("*.json")) if points.is_dir() else []
            if stored:
                seen.update({p.stem: p.stat().st_mtime_ns for p in stored})
                cluster.workers[1].kill()
                return
            time.sleep(0.005)

    watcher = threading.Thread(target=kill_after_first_point)
    watcher.start()
    grid = {**GRID, "exo_gains": (0, 2, 5, 8), "nodes": 40, "exo_delays": (0, 0.0125)}
    result = run_sweep(out=tmp_path, executor=cluster.executor, **grid)
    watcher.join()
    assert cluster.workers[1].poll() is not None, "the worker was not killed"
    assert 0 < len(seen) < 16, "the kill did not happen during the sweep"
    rows = table(tmp_path)
    assert len(rows) == 16 and result.computed == 16
    assert all(r["status"] == "ok" for r in rows.values()), \
        {k: r["error"] for k, r in rows.items() if r["status"] != "ok"}
    for key, mtime in seen.items():  # written once, never rewritten
        assert (points / f"{key}.json").stat().st_mtime_ns == mtime


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_a_killed_pool_worker_loses_no_point(tmp_path):
    """Kill a process-pool worker (a child of the forkserver) after the first point: its point
    is run again on a new worker, every finished point is kept."""
    import signal

    points = tmp_path / "points"
    seen: dict[str, float] = {}
    killed: list[int] = []

    def kill_a_worker() -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            stored = list(points.glob("*.json")) if points.is_dir() else []
            if stored:
                seen.update({p.stem: p.stat().st_mtime_ns for p in stored})
                servers = [p for p in _children(os.getpid()) if _children(p)]
                workers = [w for s in servers for w in _children(s)]
                if workers:
                    os.kill(workers[0], signal.SIGKILL)
                    killed.append(workers[0])
                return
            time.sleep(0.005)

    watcher = threading.Thread(target=kill_a_worker)
    watcher.start()
    grid = {**GRID, "exo_gains": (0, 2, 5, 8), "nodes": 40, "exo_delays": (0, 0.0125)}
    result = run_sweep(out=tmp_path, executor="local:2", report=False, **grid)
    watcher.join()
    assert killed and 0 < len(seen) < 16
    rows = table(tmp_path)
    assert len(rows) == 16 and all(r["status"] == "ok" for r in rows.values())
    assert result.computed == 16
    for key, mtime in seen.items():
        assert (points / f"{key}.json").stat().st_mtime_ns == mtime


def test_ctrl_c_leaves_every_finished_point_on_disk(tmp_path):
    """SIGINT to a sweep running in another process: it stops, exits non-zero, and every
    point it finished is on disk and in results.csv."""
    import signal
    import subprocess
    import sys

    script = (
        "from brachium.compare.sweep import run_sweep\n"
        "if __name__ == '__main__':\n"
        f"    run_sweep(out={str(tmp_path)!r}, executor='local:1', task='reach',\n"
        "              exo_joints=('elbow',), exo_gains=(0, 2, 4, 6, 8, 10),\n"
        "              exo_delays=(0, 0.0125),\n"
        "              scheme='trapezoidal', nodes=40, progress=False)\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([REPO, os.environ.get("PYTHONPATH",
                                                                               "")])}
    process = subprocess.Popen([sys.executable, "-c", script], env=env,
                               stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint)
    points = tmp_path / "points"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and process.poll() is None:
        if points.is_dir() and list(points.glob("*.json")):
            break
        time.sleep(0.005)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode != 0 and "KeyboardInterrupt" in stderr
    stored = sorted(p.stem for p in points.glob("*.json"))
    assert 0 < len(stored) < 12
    for key in stored:
        record = json.loads((points / f"{key}.json").read_text())
        assert record["status"] == "ok"
        assert (points / key / "trajectory.npz").exists()
    assert sorted(table(tmp_path)) == stored
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["command"] == "sweep" and summary["interrupted"] is True
    assert summary["complete"] is False and summary["stored"] == len(stored)


def test_with_rl_without_the_rl_extra_names_it(monkeypatch, tmp_path):
    import sys

    monkeypatch.delattr(brachium, "rl", raising=False)
    monkeypatch.setitem(sys.modules, "brachium.rl", None)  # as if it could not be imported
    with pytest.raises(MissingExtraError, match=r"brachium\[rl\]"):
        run_sweep(out=tmp_path, with_rl=True, **GRID)
    assert not any(tmp_path.iterdir())


def test_a_sweep_with_rl(tmp_path):
    """A real (tiny) PPO training at one point, compared with the optimum."""
    pytest.importorskip("stable_baselines3")
    with pytest.raises(ParameterError, match=r"--exo-delay 0\.025.*control interval"):
        run_sweep(out=tmp_path, with_rl=True, **GRID)  # the env delays by 10 ms steps
    result = run_sweep(out=tmp_path, executor="local:1", with_rl=True, timesteps=2048,
                       **{**GRID, "exo_gains": (0,), "exo_delays": (0,), "params": None})
    (row,) = result.rows
    assert row["status"] == "ok" and row["rl_status"] == "ok", row.get("rl_error")
    assert math.isfinite(row["rl_objective"]) and math.isfinite(row["ratio_effort"])
    assert row["ocp_start_success"] == 1.0


def test_the_command_line_options_reach_run_sweep(tmp_path):
    import argparse

    from brachium.cli.sweep import add_sweep_arguments, run_sweep_from_args

    parser = argparse.ArgumentParser()
    add_sweep_arguments(parser)
    args = parser.parse_args(["--task", "reach", "--exo-joint", "elbow", "--exo-gain",
                              "elbow=0,5", "--exo-delay", "0", "--scheme", "trapezoidal",
                              "--nodes", "20", "--executor", "local:1", "--no-progress",
                              "--out", str(tmp_path)])
    result = run_sweep_from_args(args)
    assert [r["key"] for r in result.rows] == ["elbow_g0_d0", "elbow_g5_d0"]
    with pytest.raises(ParameterError, match="--exo-gain"):
        run_sweep_from_args(parser.parse_args(["--exo-gain", "a,b", "--out", str(tmp_path)]))
    with pytest.raises(ParameterError, match="--param gravity must be a number"):
        run_sweep_from_args(parser.parse_args(["--param", "gravity=x", "--out", str(tmp_path)]))


def test_an_rl_point_with_a_stand_in_policy(monkeypatch, tmp_path):
    """solve_point's RL branch in this process: train is called with the point's
    environment options, the rollout is scored against the optimum from its start state."""
    pytest.importorskip("stable_baselines3")
    import importlib

    from test_compare_metrics import _constant_rollout, _ConstantPolicy

    import brachium.rl as rl
    from brachium.compare.sweep import PointJob, RLSettings, SweepPoint, solve_point
    from brachium.tasks import FAMILIES

    calls = []

    def train(env_id, algo, timesteps, out, **options):
        calls.append((env_id, algo, timesteps, out, options))

    # rl.train is the function of brachium.rl.training, looked up at each call
    monkeypatch.setattr(importlib.import_module("brachium.rl.training"), "train", train)
    monkeypatch.setattr(rl, "load_policy", lambda run_dir: _ConstantPolicy(), raising=False)
    monkeypatch.setattr(rl, "rollout", _constant_rollout, raising=False)
    point = SweepPoint("elbow", 5.0, 0.05)
    spec = FAMILIES["reach"].build(target_deg=100.0).spec.replace(
        exo_joint="elbow", exo_gain=5.0, exo_delay=0.05)
    job = PointJob(point, spec, "trapezoidal", 20, 200, 1e-8, "reach",
                   RLSettings("ppo", 1000, 3), str(tmp_path / "rl"))
    record = solve_point(job)["record"]
    assert record["status"] == "ok" and record["rl_status"] == "ok", record.get("rl_error")
    ((env_id, algo, steps, out, options),) = calls
    assert out == str(tmp_path / "rl")
    assert (env_id, algo, steps) == ("brachium/ElbowReach-v0", "ppo", 1000)
    assert options["exo_joint"] == "elbow" and options["exo_gain"] == 5.0
    assert options["exo_delay"] == 0.05 and options["target_deg"] == 100.0
    assert options["duration"] == 0.5
    assert record["ocp_start_success"] == 1.0 and record["rl_success"] == 0.0
    assert record["ratio_effort"] == pytest.approx(record["rl_effort"]
                                                   / record["ocp_start_effort"])
