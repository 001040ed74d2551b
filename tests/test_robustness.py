"""``brachium robustness`` end to end on a tiny case (2 instances, 2 levels) and its resume."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest

from brachium.cli import main
from brachium.errors import ParameterError

ARGS = ["robustness", "--task", "reach", "--controller", "open-loop,mpc", "--perturbation",
        "pulse,noise", "--levels", "2", "--instances", "2", "--duration", "0.2",
        "--pulse-time", "0.05", "--seed", "3", "--no-progress"]


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    out = tmp_path_factory.mktemp("robustness") / "run"
    assert main([*ARGS, "--out", str(out)]) == 0
    return out


def test_the_suite_writes_its_table_timing_and_report(suite):
    with (suite / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 2 * 2 * 2
    assert list(rows[0]) == ["controller", "perturbation", "level", "magnitude", "instance",
                             "success", "reached", "final_error", "peak_error",
                             "recovery_time_s", "effort", "objective"]
    pulse = {float(r["magnitude"]) for r in rows if r["perturbation"] == "pulse"}
    assert sorted(pulse) == pytest.approx([0.5, 25.0])
    # open loop ignores what it observes: its two noise levels are the same runs
    ol = [r for r in rows if r["controller"] == "open-loop" and r["perturbation"] == "noise"]
    by_level = {lv: sorted(float(r["objective"]) for r in ol if r["level"] == lv)
                for lv in ("0", "1")}
    assert by_level["0"] == by_level["1"]
    # a 25 N pulse moves the open-loop reach further from its optimum than 0.5 N does
    peak = {lv: max(float(r["peak_error"]) for r in rows if r["controller"] == "open-loop"
                    and r["perturbation"] == "pulse" and r["level"] == lv) for lv in "01"}
    assert peak["1"] > 10 * peak["0"]
    timing = json.loads((suite / "timing.json").read_text())
    assert set(timing) - {"run_id"} == {"open-loop", "mpc"}
    assert 0 < timing["mpc"]["median_s"] <= timing["mpc"]["p95_s"] <= timing["mpc"]["max_s"]
    assert (suite / "report.md").read_text().count("figures/") == 2
    assert (suite / "report.html").exists()
    summary = json.loads((suite / "summary.json").read_text())
    cpu = [json.loads(p.read_text())["cpu_s"] for p in (suite / "points").glob("*.json")]
    assert len(cpu) == 8 and min(cpu) > 0  # each job's CPU seconds, and their sum
    assert summary["jobs_cpu_s"] == pytest.approx(sum(cpu), rel=1e-12)
    assert summary["wall_s"] > 0


def test_a_rerun_resumes_with_nothing_to_do(suite, capsys):
    before = (suite / "results.csv").read_text()
    assert main([*ARGS, "--out", str(suite)]) == 0
    out = capsys.readouterr().out
    assert "0 optima solved, 0 copied, 2 reused; 0 jobs computed, 8 reused" in out
    assert (suite / "results.csv").read_text() == before


def test_optima_on_a_pool_of_two_equal_the_sequential_ones_and_are_not_solved_again(tmp_path):
    """The nominal optima run one job per instance on the executor (here local:2): each
    equals the optimum solved in this process, and a rerun reuses them."""
    from brachium import control
    from brachium.compare.robustness import run_robustness
    from brachium.trajectory import Trajectory

    settings = dict(task="reach", controllers=("open-loop",), perturbations=("noise",),
                    levels=1, instances=2, seed=3, task_options={"duration": 0.2},
                    progress=False)
    out = tmp_path / "pool"
    first = run_robustness(executor="local:2", out=out, **settings)
    assert first.optima["optima_solved"] == 2 and first.optima["optima_unconverged"] == []
    drawn = json.loads((out / "robustness.json").read_text())["instances"]
    for i, task in enumerate(control.instance_tasks("reach", drawn, {"duration": 0.2})):
        here = control.grid_optimum(task, 0.01)
        there = Trajectory.load(out / "optima" / f"instance_{i:03d}")
        assert here.success and there.complete
        names = [n for n in here.trajectory.names if n.startswith(("theta_", "omega_", "u_"))]
        assert len(names) >= 4
        for name in names:
            assert there[name] == pytest.approx(here.trajectory[name], abs=1e-7)
        record = json.loads((out / "optima" / f"instance_{i:03d}.solve.json").read_text())
        assert record["objective"] == pytest.approx(here.objective, rel=1e-9)
    stamps = sorted(p.stat().st_mtime_ns for p in (out / "optima").iterdir())
    again = run_robustness(executor="local:2", out=out, **settings)
    assert again.optima == {"optima_solved": 0, "optima_reused": 2, "optima_copied": 0}
    assert sorted(p.stat().st_mtime_ns for p in (out / "optima").iterdir()) == stamps
    assert again.rows == first.rows
    # another run on the same instances (other controllers, one instance more) copies the two
    # stored optima, solves the third, and replays the same excitations
    more = run_robustness(out=tmp_path / "more", optima_from=out,
                          **{**settings, "instances": 3, "perturbations": ("pulse",)})
    assert {k: more.optima[k] for k in ("optima_solved", "optima_copied")} == \
        {"optima_solved": 1, "optima_copied": 2}
    for i in range(2):
        mine = Trajectory.load(tmp_path / "more" / "optima" / f"instance_{i:03d}")
        theirs = Trajectory.load(out / "optima" / f"instance_{i:03d}")
        assert np.array_equal(mine.t, theirs.t)
        for name in names:
            assert np.array_equal(mine[name], theirs[name])
    with pytest.raises(ParameterError, match=r"--optima-from .*: its seed is 3, this run's 4"):
        run_robustness(out=tmp_path / "other", optima_from=out, **{**settings, "seed": 4})
    assert not (tmp_path / "other").exists()


@pytest.mark.parametrize(("option", "value", "message"), [
    ("--perturbation", "pulse,wind", "unknown --perturbation 'wind'"),
    ("--controller", "open-loop,nowhere", "--controller 'nowhere'"),
    ("--levels", "0", "--levels must be"),
    ("--task", "hop", "unknown --task 'hop'"),
    ("--horizon", "0.5", "--horizon 0.5 s is longer than the task"),
])
def test_bad_options_exit_2_before_any_work(tmp_path, capsys, option, value, message):
    args = [a for a in ARGS]
    if option in args:
        i = args.index(option)
        args[i + 1] = value
    else:
        args += [option, value]
    assert main([*args, "--out", str(tmp_path / "x")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


@pytest.fixture(scope="module")
def cluster():
    pytest.importorskip("distributed")
    from brachium.compare.cluster import subprocess_cluster

    repo = str(Path(__file__).resolve().parents[1])
    path = os.pathsep.join([repo, os.environ.get("PYTHONPATH", "")])
    with subprocess_cluster(2, env={"PYTHONPATH": path}) as running:
        yield running


def test_a_dask_cluster_gives_the_process_pool_table(cluster, tmp_path):
    """The same command on a Dask cluster started on 127.0.0.1: the same table."""
    args = [a if a != "open-loop,mpc" else "open-loop" for a in ARGS]
    assert main([*args, "--out", str(tmp_path / "pool")]) == 0
    assert main([*args, "--executor", cluster.executor, "--out", str(tmp_path / "dask")]) == 0
    pool = (tmp_path / "pool" / "results.csv").read_text()
    dask = (tmp_path / "dask" / "results.csv").read_text()
    assert len(pool.splitlines()) == 1 + 2 * 2 * 2
    assert dask == pool
