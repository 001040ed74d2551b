"""``--compiled`` on optimise-trajectory, compare and sweep: the compiled NLP's optimum is the
virtual machine's, and without a compiler the commands fall back with a warning."""

from __future__ import annotations

import json

import pytest

from brachium.cli import main
from brachium.models.compile_cache import find_compiler

needs_compiler = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
OPT = ["optimise", "reach", "--nodes", "12", "--quiet", "--no-figures"]


@pytest.fixture(autouse=True)
def _own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("BRACHIUM_CACHE_DIR", str(tmp_path / "cache"))


def _summary(path) -> dict:
    return json.loads((path / "summary.json").read_text())


@needs_compiler
def test_optimise_compiled_equals_the_virtual_machine(tmp_path) -> None:
    assert main([*OPT, "--out", str(tmp_path / "vm")]) == 0
    assert main([*OPT, "--compiled", "--out", str(tmp_path / "c")]) == 0
    vm, compiled = _summary(tmp_path / "vm"), _summary(tmp_path / "c")
    assert vm["compiled"] is False and compiled["compiled"] is True
    assert compiled["success"] and vm["success"]
    assert compiled["objective"] == pytest.approx(vm["objective"], rel=1e-8)
    assert list((tmp_path / "cache").glob("*.so"))  # the library is in the cache


def test_optimise_compiled_without_compiler_falls_back(tmp_path, monkeypatch, capsys) -> None:
    assert main([*OPT, "--out", str(tmp_path / "vm")]) == 0
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    monkeypatch.setenv("CC", str(tmp_path / "missing" / "cc"))
    with pytest.warns(RuntimeWarning, match=r"no C compiler found \(\$CC, cc, gcc, clang\); "
                                            "using CasADi's virtual machine"):
        assert main([*OPT, "--compiled", "--out", str(tmp_path / "c")]) == 0
    fallback, vm = _summary(tmp_path / "c"), _summary(tmp_path / "vm")
    assert fallback["compiled"] is False
    assert fallback["objective"] == vm["objective"]


@needs_compiler
def test_compare_and_sweep_compiled_solve_the_same_optima(tmp_path) -> None:
    compare = ["compare", "--task", "reach", "--instances", "1", "--nodes", "16",
               "--no-progress"]
    assert main([*compare, "--out", str(tmp_path / "vm")]) == 0
    assert main([*compare, "--compiled", "--out", str(tmp_path / "c")]) == 0
    solutions = [json.loads((tmp_path / d / "ocp" / "instance_000" / "solution.json"
                             ).read_text()) for d in ("vm", "c")]
    assert [s["compiled"] for s in solutions] == [False, True]
    assert solutions[1]["objective"] == pytest.approx(solutions[0]["objective"], rel=1e-8)
    sweep = ["sweep", "--task", "reach", "--exo-joint", "elbow", "--exo-gain", "0,1",
             "--exo-delay", "0", "--scheme", "trapezoidal", "--nodes", "16", "--executor",
             "local:1", "--no-progress"]
    assert main([*sweep, "--out", str(tmp_path / "svm")]) == 0
    assert main([*sweep, "--compiled", "--out", str(tmp_path / "sc")]) == 0
    rows = [json.loads((tmp_path / d / "results.json").read_text())["rows"]
            for d in ("svm", "sc")]
    assert [r["compiled"] for r in rows[1]] == [True, True]
    for vm, compiled in zip(rows[0], rows[1], strict=True):
        assert compiled["solver_objective"] == pytest.approx(vm["solver_objective"], rel=1e-8)
    # a compiled rerun reuses the points of a virtual-machine run: the same settings
    assert main([*sweep, "--compiled", "--out", str(tmp_path / "svm")]) == 0
