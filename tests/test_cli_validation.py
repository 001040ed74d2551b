"""Every command refuses bad values of every option class before doing any work.

Each case asserts: exit status 2, exactly one line on stderr naming the option, no traceback,
and no output directory (nor any sibling of it) created.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from brachium import runs as runs_module
from brachium.cli import main, optimise_main

SIM = ["simulate", "--model", "arm", "--duration", "0.01"]
OPT = ["optimise", "reach", "--nodes", "10", "--quiet", "--no-figures"]
STIFF = ["stiffness", "--posture", "literature", "--no-figures"]
NF = ["natural-frequencies"]
TRAIN = ["train", "brachium/ElbowReach-v0", "--algo", "ppo", "--timesteps", "256",
         "--no-progress"]
EVAL = ["evaluate", "no-such-run", "--episodes", "2"]
COMPARE = ["compare", "--task", "reach", "--instances", "1", "--nodes", "10", "--no-progress"]
SWEEP = ["sweep", "--task", "reach", "--exo-joint", "elbow", "--exo-delay", "0", "--nodes",
         "10", "--no-progress"]

# (label, command line without --out, text the one error line must contain)
CASES = [
    # unknown names
    ("sim-model", [*SIM, "--model", "leg"], "--model"),
    ("sim-case", [*SIM, "--case", "fig9"], "--case"),
    ("sim-curves", [*SIM, "--curves", "hill"], "--curves"),
    ("sim-tendon", [*SIM, "--tendon", "elastic"], "--tendon"),
    ("sim-method", [*SIM, "--method", "euler"], "--method"),
    ("sim-geometry", [*SIM, "--geometry", "calibrate"], "--geometry"),
    ("sim-geometry-hopper", [*SIM, "--model", "hopper", "--geometry", "calibrated"],
     "--geometry"),
    ("opt-geometry", [*OPT, "--geometry", "fitted"], "--geometry"),
    ("st-geometry", [*STIFF, "--geometry", "seeds"], "--geometry"),
    ("sim-unknown-option", [*SIM, "--gravity", "1"], "--gravity"),
    ("opt-task", ["optimise", "circl", "--quiet"], "task"),
    ("opt-scheme", [*OPT, "--scheme", "rk45"], "scheme"),
    ("opt-dynamics", [*OPT, "--dynamics", "implicitt"], "--dynamics"),
    ("opt-hessian", [*OPT, "--hessian", "bfgs"], "--hessian"),
    ("opt-guess", [*OPT, "--guess", "random"], "--guess"),
    ("opt-effort", [*OPT, "--effort", "excitation4"], "--effort"),
    ("opt-exo-joint", [*OPT, "--exo-joint", "knee"], "--exo-joint"),
    ("st-model", [*STIFF, "--model", "elbow"], "--model"),
    ("st-posture", [*STIFF, "--posture", "literatur"], "--posture"),
    ("st-curves", [*STIFF, "--curves", "hill"], "--curves"),
    ("nf-preset", [*NF, "--preset", "table3"], "--preset"),
    ("nf-model", [*NF, "--model", "elbow"], "--model"),
    # zero
    ("sim-duration-0", [*SIM, "--duration", "0"], "--duration"),
    ("sim-dt-0", [*SIM, "--dt", "0"], "--dt"),
    ("opt-period-0", ["optimise", "circle", "--period", "0", "--quiet"], "--period"),
    ("opt-duration-0", [*OPT, "--duration", "0"], "--duration"),
    ("opt-nodes-0", [*OPT, "--nodes", "0"], "--nodes"),
    ("opt-tol-0", [*OPT, "--tol", "0"], "--tol"),
    ("opt-radius-0", ["optimise", "circle", "--radius", "0"], "--radius"),
    ("st-duration-0", [*STIFF, "--duration", "0"], "--duration"),
    ("st-dt-0", [*STIFF, "--dt", "0"], "--dt"),
    ("st-directions-0", [*STIFF, "--directions", "0"], "--directions"),
    ("st-forces-0", [*STIFF, "--forces", "0"], "--forces"),
    ("nf-angles-0-0", [*NF, "--initial-angles-deg", "0,0"], "--initial-angles-deg"),
    # negative
    ("sim-duration-neg", [*SIM, "--duration", "-1"], "--duration"),
    ("sim-dt-neg", [*SIM, "--dt", "-0.001"], "--dt"),
    ("sim-excitation-neg", [*SIM, "--excitation", "-0.1,0,0,0"], "--excitation"),
    ("opt-tracking-neg", ["optimise", "circle", "--tracking-weight", "-1"], "--tracking-weight"),
    ("opt-effort-neg", [*OPT, "--effort-weight", "-1"], "--effort-weight"),
    ("opt-smooth-neg", [*OPT, "--smoothness-weight", "-1e-4"], "--smoothness-weight"),
    ("opt-metabolic-neg", [*OPT, "--metabolic-weight", "-2"], "--metabolic-weight"),
    ("opt-max-iter-neg", [*OPT, "--max-iter", "-1"], "--max-iter"),
    ("opt-exo-gain-neg", [*OPT, "--exo-joint", "elbow", "--exo-gain", "-1"], "--exo-gain"),
    ("opt-exo-delay-neg", [*OPT, "--exo-joint", "elbow", "--exo-delay", "-0.02"],
     "--exo-delay"),
    ("opt-hold-neg", [*OPT, "--hold", "-0.1"], "--hold"),
    ("st-forces-neg", [*STIFF, "--forces", "0.5,-1"], "--forces"),
    ("st-cocontraction-neg", [*STIFF, "--co-contraction", "-0.1"], "--co-contraction"),
    ("st-dt-neg", [*STIFF, "--dt", "-1"], "--dt"),
    # NaN
    ("sim-duration-nan", [*SIM, "--duration", "nan"], "--duration"),
    ("sim-dt-nan", [*SIM, "--dt", "nan"], "--dt"),
    ("sim-excitation-nan", [*SIM, "--excitation", "nan,0,0,0"], "--excitation"),
    ("sim-angles-nan", [*SIM, "--initial-angles-deg", "nan,90"], "--initial-angles-deg"),
    ("opt-weight-nan", [*OPT, "--effort-weight", "nan"], "--effort-weight"),
    ("opt-tol-nan", [*OPT, "--tol", "nan"], "--tol"),
    ("opt-target-nan", [*OPT, "--target-deg", "nan"], "--target-deg"),
    ("st-gravity-nan", [*STIFF, "--gravity", "nan"], "--gravity must be finite, got 'nan'"),
    ("st-forces-nan", [*STIFF, "--forces", "1,nan"], "--forces"),
    ("nf-angles-nan", [*NF, "--initial-angles-deg", "nan,90"], "--initial-angles-deg"),
    # infinities
    ("sim-duration-inf", [*SIM, "--duration", "inf"], "--duration"),
    ("sim-dt-inf", [*SIM, "--dt", "inf"], "--dt"),
    ("opt-tracking-inf", ["optimise", "circle", "--tracking-weight", "inf"],
     "--tracking-weight"),
    ("opt-duration-neg-inf", [*OPT, "--duration", "-inf"], "--duration"),
    ("st-gravity-inf", [*STIFF, "--gravity", "-inf"], "--gravity"),
    ("st-forces-inf", [*STIFF, "--forces", "inf"], "--forces"),
    # huge
    ("sim-duration-huge", [*SIM, "--duration", "1e9"], "--duration"),
    ("sim-steps-huge", [*SIM, "--duration", "1e4", "--dt", "1e-4"], "--duration"),
    ("sim-dt-huge", [*SIM, "--dt", "1e9"], "--dt"),
    ("sim-excitation-huge", [*SIM, "--excitation", "2,0,0,0"], "--excitation"),
    ("sim-angles-huge", [*SIM, "--initial-angles-deg", "1e9,0"], "--initial-angles-deg"),
    ("opt-nodes-huge", [*OPT, "--nodes", "1000000"], "--nodes"),
    ("opt-max-iter-float", [*OPT, "--max-iter", "1e9"], "--max-iter"),
    ("opt-weight-huge", [*OPT, "--effort-weight", "1e300"], "--effort-weight"),
    ("opt-radius-huge", ["optimise", "circle", "--radius", "1e9"], "--radius"),
    ("st-forces-huge", [*STIFF, "--forces", "1e9"], "--forces"),
    ("st-directions-huge", [*STIFF, "--directions", "1000"], "--directions"),
    ("st-dt-huge", [*STIFF, "--dt", "1"], "--dt"),
    ("st-gravity-huge", [*STIFF, "--gravity", "1e9"], "--gravity"),
    ("st-cocontraction-huge", [*STIFF, "--co-contraction", "2"], "--co-contraction"),
    ("nf-angles-huge", [*NF, "--initial-angles-deg", "1e9,0"], "--initial-angles-deg"),
    # steps that do not fit
    ("sim-dt-not-dividing", [*SIM, "--duration", "1", "--dt", "0.3"], "does not divide"),
    ("sim-dt-over-duration", [*SIM, "--duration", "0.01", "--dt", "0.02"], "--dt"),
    ("st-dt-not-dividing", [*STIFF, "--dt", "0.003"], "--dt 0.003 s does not divide"),
    # a feature the scheme cannot honour
    ("opt-exo-delay-radau", [*OPT, "--scheme", "radau", "--exo-joint", "elbow", "--exo-gain",
                             "1", "--exo-delay", "0.02"], "scheme 'radau'"),
    # malformed lists
    ("sim-excitation-empty-item", [*SIM, "--excitation", "0.1,,0.2,0.3"], "item 2 is empty"),
    ("sim-excitation-trailing", [*SIM, "--excitation", "0.1,0.2,0.3,0.4,"], "--excitation"),
    ("sim-excitation-text", [*SIM, "--excitation", "a,b,c,d"], "--excitation"),
    ("sim-excitation-count", [*SIM, "--excitation", "0.1,0.2"], "--excitation needs 4"),
    ("sim-angles-count", [*SIM, "--initial-angles-deg", "10"], "--initial-angles-deg"),
    ("opt-centre-count", ["optimise", "circle", "--centre", "0.3"], "--centre"),
    ("opt-centre-empty", ["optimise", "circle", "--centre", "0.3,,-0.3"], "--centre"),
    ("opt-start-text", ["optimise", "point-to-point", "--start", "a,b"], "--start"),
    ("st-forces-empty", [*STIFF, "--forces", "1,,2"], "item 2 is empty"),
    ("st-forces-text", [*STIFF, "--forces", "one"], "--forces"),
    ("st-posture-three", [*STIFF, "--posture", "1,2,3"], "--posture"),
    ("st-posture-empty", [*STIFF, "--posture", "literature,,eating"], "--posture"),
    ("nf-angles-empty", [*NF, "--initial-angles-deg", "0,,90"], "--initial-angles-deg"),
    ("nf-angles-count", [*NF, "--initial-angles-deg", "0"], "--initial-angles-deg"),
    # train: every --hp value (YAML, type, range), --option values, seeds, compatibility
    ("tr-hp-yaml", [*TRAIN, "--hp", "policy_kwargs={net_arch: [32"], "--hp policy_kwargs"),
    ("tr-hp-text", [*TRAIN, "--hp", "learning_rate=abc"], "--hp learning_rate"),
    ("tr-hp-zero-steps", [*TRAIN, "--hp", "n_steps=0"], "--hp n_steps"),
    ("tr-hp-negative-rate", [*TRAIN, "--hp", "learning_rate=-1"], "--hp learning_rate"),
    ("tr-hp-nan-gamma", [*TRAIN, "--hp", "gamma=nan"], "--hp gamma"),
    ("tr-hp-empty", [*TRAIN, "--hp", "gamma="], "--hp gamma"),
    ("tr-hp-arch", [*TRAIN, "--hp", "policy_kwargs={net_arch: [0]}"], "--hp policy_kwargs"),
    ("tr-hp-unknown", [*TRAIN, "--hp", "n_stepz=3"], "n_steps"),
    ("tr-hp-normalize-key", [*TRAIN, "--hp", "normalize={norm_obs:false}"],
     "--hp normalize has the key 'norm_obs:false'"),
    ("tr-option-nan", [*TRAIN, "--option", "target_deg=nan"], "--option: target_deg"),
    ("tr-option-range", [*TRAIN, "--option", "target_deg=1000"], "--option: target_deg"),
    ("tr-option-empty", [*TRAIN, "--option", "target_deg="], "--option target_deg"),
    ("tr-option-unknown", [*TRAIN, "--option", "targt_deg=10"], "target_deg"),
    ("tr-seed-huge", [*TRAIN, "--seed", "4294967296"], "--seed"),
    ("tr-seed-negative", [*TRAIN, "--seed", "-1"], "--seed"),
    ("tr-timesteps-zero", [*TRAIN, "--timesteps", "0"], "--timesteps"),
    ("tr-algo", [*TRAIN, "--algo", "foo"], "unknown algorithm 'foo'"),
    ("tr-teacher-ddqn", [*TRAIN, "--algo", "ddqn", "--action-mode", "increment",
                         "--teacher-ocp", "1"], "ppo and sac, not 'ddqn'"),
    ("tr-action-space", [*TRAIN, "--algo", "sac", "--action-mode", "levels"],
     "cannot take the MultiDiscrete"),
    ("tr-env", ["train", "brachium/ElbowReech-v0", "--algo", "ppo"], "Did you mean"),
    # evaluate
    ("ev-episodes-zero", [*EVAL, "--episodes", "0"], "--episodes"),
    ("ev-seed-negative", [*EVAL, "--seed", "-1"], "--seed"),
    ("ev-seed-huge", [*EVAL, "--seed", "4294967296"], "--seed"),
    ("ev-no-run", EVAL, "no-such-run"),
    # compare
    ("cmp-seed-negative", [*COMPARE, "--seed", "-1"], "--seed"),
    ("cmp-scheme", [*COMPARE, "--scheme", "foo"], "--scheme"),
    ("cmp-instances-zero", [*COMPARE, "--instances", "0"], "--instances"),
    ("cmp-task", [*COMPARE, "--task", "jump"], "--task"),
    # sweep: list items, and --with-rl checked before any OCP
    ("sw-gain-empty-item", [*SWEEP, "--exo-gain", "0,,10"], "item 2 is empty"),
    ("sw-gain-repeated", [*SWEEP, "--exo-gain", "10,10"], "--exo-gain gives 10 more than once"),
    ("sw-delay-repeated", [*SWEEP, "--exo-delay", "0,0"], "--exo-delay gives 0 more than once"),
    ("sw-rl-algo", [*SWEEP, "--with-rl", "--algo", "foo"], "--algo foo"),
    ("sw-rl-seed", [*SWEEP, "--with-rl", "--seed", "-1"], "--seed"),
]


def _run(argv: list[str], out) -> int:
    if argv[0] == "natural-frequencies":
        return main(argv)
    return main([*argv, "--out", str(out)])


def _assert_one_line_naming(err: str, text: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert text in lines[0], lines[0]


@pytest.mark.parametrize(("argv", "text"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_value_exit_2_one_line_nothing_written(argv, text, tmp_path, capsys):
    out = tmp_path / "runs" / "out"
    assert _run(argv, out) == 2
    captured = capsys.readouterr()
    _assert_one_line_naming(captured.err, text)
    assert not (tmp_path / "runs").exists()


def test_negative_numbers_in_lists_need_no_equals_sign(tmp_path):
    out = tmp_path / "bare"
    assert main(["simulate", "--model", "arm", "--no-muscles", "--initial-angles-deg", "-10,90",
                 "--duration", "0.01", "--out", str(out)]) == 0
    assert main(["stiffness", "--posture", "literature", "--forces", "0.5", "--gravity", "-1e-3",
                 "--no-figures", "--out", str(tmp_path / "k")]) == 0


COMMANDS = {
    "simulate": [*SIM],
    "optimise": [*OPT],
    "stiffness": [*STIFF],
    "train": [*TRAIN],
    "evaluate": [*EVAL],
    "compare": [*COMPARE],
    "sweep": [*SWEEP],
}


def _unusable(kind: str, tmp_path, monkeypatch):
    if kind == "existing-file":
        path = tmp_path / "a-file"
        path.write_text("not a directory")
        return path, "exists and is not a directory"
    if kind == "parent-is-file":
        (tmp_path / "a-file").write_text("x")
        return tmp_path / "a-file" / "out", "is a file"
    if kind == "under-proc":  # the permission bits allow it (as root), the kernel does not
        return Path("/proc") / f"brachium-test-{tmp_path.name}" / "out", "cannot"
    if kind == "foreign-directory":
        path = tmp_path / "home"
        path.mkdir()
        (path / "thesis.tex").write_text("precious")
        return path, "not a brachium run directory"
    parent = tmp_path / "read-only"
    parent.mkdir()
    real = runs_module.os.access
    monkeypatch.setattr(runs_module.os, "access",
                        lambda p, mode: False if str(p) == str(parent) else real(p, mode))
    return parent / "out", "cannot write"


@pytest.mark.parametrize("kind", ["existing-file", "parent-is-file", "foreign-directory",
                                  "read-only-parent", "under-proc"])
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_unusable_out_exit_2_before_any_work(command, kind, tmp_path, monkeypatch, capsys):
    out, text = _unusable(kind, tmp_path, monkeypatch)
    before = sorted(p.name for p in tmp_path.rglob("*"))
    assert main([*COMMANDS[command], "--out", str(out)]) == 2
    err = capsys.readouterr().err
    _assert_one_line_naming(err, text)
    assert "--out" in err
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


def test_read_only_directory_for_real(tmp_path, capsys):
    import os

    if os.geteuid() == 0:
        pytest.skip("root writes into read-only directories (covered by the patched test)")
    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o555)
    try:
        assert main([*SIM, "--out", str(parent / "out")]) == 2
        _assert_one_line_naming(capsys.readouterr().err, "cannot write")
    finally:
        parent.chmod(0o755)


def test_optimise_trajectory_entry_point_refuses_zero_period(tmp_path, capsys):
    assert optimise_main(["circle", "--period", "0", "--out", str(tmp_path / "o")]) == 2
    _assert_one_line_naming(capsys.readouterr().err, "--period must be in (0, 10000] [s]")
    assert not (tmp_path / "o").exists()


ENTRY = {"brachium": "from brachium.cli import main",
         "optimise-trajectory": "from brachium.cli import optimise_main as main"}


def default_sigint() -> None:
    """``preexec_fn`` of a child that a test signals: SIGINT back to Python's default.

    A test started from a non-interactive shell in the background (``make test &`` in a
    script) inherits SIGINT ignored, and brachium keeps an ignored SIGINT ignored (as Python
    does), so without this the child would not see the test's Ctrl-C at all."""
    import signal

    signal.signal(signal.SIGINT, signal.default_int_handler)


def subprocess_env() -> dict[str, str]:
    """The environment for a subprocess that imports this tree's brachium."""
    import os
    from pathlib import Path

    import brachium

    root = str(Path(brachium.__file__).resolve().parents[1])
    return {**os.environ, "PYTHONPATH": root + os.pathsep + os.environ.get("PYTHONPATH", "")}


@pytest.mark.parametrize("argv", [
    ["brachium", "simulate", "--duration", "nan", "--out", "{out}"],
    ["brachium", "stiffness", "--forces", "1e9", "--out", "{out}"],
    ["optimise-trajectory", "--max-iter", "-1", "--out", "{out}"],
], ids=["simulate-nan", "stiffness-huge-force", "optimise-max-iter"])
def test_commands_in_a_subprocess(argv, tmp_path):
    out = tmp_path / "out"
    code = f"import sys; {ENTRY[argv[0]]}; sys.exit(main())"
    cmd = [sys.executable, "-c", code, *(a.format(out=out) for a in argv[1:])]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=60,
                            env=subprocess_env())
    assert result.returncode == 2
    _assert_one_line_naming(result.stderr, argv[2] if argv[0] == "brachium" else argv[1])
    assert not out.exists()
