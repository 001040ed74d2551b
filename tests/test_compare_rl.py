"""RL against the optimum: a briefly trained elbow policy compared with the OCP on the same
instances (skipped without the rl extra)."""

from __future__ import annotations

import math

import pytest

from brachium.compare import compare

pytest.importorskip("stable_baselines3")
rl = pytest.importorskip("brachium.rl")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo")
    rl.train("brachium/ElbowReach-v0", algo="ppo", timesteps=2048, out=out, progress=False)
    return out


def test_a_policy_against_the_optimum(run_dir, tmp_path):
    comparison = compare("reach", run_dir, instances=2, seed=3, out=tmp_path,
                         scheme="trapezoidal", nodes=50, progress=False)
    summary = comparison.summary()
    assert comparison.labels[0] == "OCP" and len(comparison.scores) == 2
    # the optimum reaches every target and satisfies its constraints; the rollout is scored
    # by the same functions on the same instances
    assert summary["success"]["reference_mean"] == 1.0
    assert summary["max_constraint_violation"]["reference_max"] < 1e-6
    for score in comparison.scores:
        assert score.reference["violation_initial_state"] < 1e-9
        assert score.candidate["violation_initial_state"] < 1e-6  # same start state
        assert math.isfinite(score.candidate["objective"])
    assert math.isfinite(summary["effort"]["ratio"])
    text = (tmp_path / "report.md").read_text()
    assert "against OCP" in text and "## Metrics" in text and "## Optimality gap" in text
    # a rerun reuses the stored optima
    again = compare("reach", run_dir, instances=2, seed=3, out=tmp_path,
                    scheme="trapezoidal", nodes=50, progress=False)
    assert again.settings["ocp_solved"] == 0


def test_a_real_policy_beside_itself_as_two_controllers(run_dir, tmp_path):
    """The same PPO run under two labels (``policies`` as a mapping): two controllers on the
    same instances whose deterministic rollouts score identically, with the pooled figures,
    intervals and the conditioned gap in the headline (no second training: the stand-in
    tests of test_compare_metrics cover seeds of different values)."""
    comparison = compare("reach", policies={"PPO": run_dir, "AGAIN": [run_dir]}, instances=3,
                         seed=3, out=tmp_path, scheme="trapezoidal", nodes=50, progress=False)
    assert comparison.controllers == ["PPO", "AGAIN"]
    assert [r.seed for r in comparison.runs] == [0, 0]
    first, second = comparison.summary("PPO"), comparison.summary("AGAIN")
    for key in ("objective", "effort", "final_angle_error_deg", "success"):
        assert first[key]["candidate_mean"] == second[key]["candidate_mean"], key
    objective = first["objective"]
    assert objective["candidate_ci_low"] <= objective["candidate_iqm"] <= \
        objective["candidate_ci_high"]
    gap = comparison.gap("PPO")
    again = comparison.gap("AGAIN")
    assert [gap[k] for k in ("gap_median", "gap_iqm", "absolute_median")] == \
        [again[k] for k in ("gap_median", "gap_iqm", "absolute_median")]
    assert gap["floor"] == pytest.approx(sum(s.reference["objective"]
                                             for s in comparison.scores) / 3)
    text = (tmp_path / "report.md").read_text()
    assert "PPO reaches" in text and "AGAIN reaches" in text
    assert f"has median {gap['gap_median']:.3g}" in text
    print("headline:", text.split("## Result")[1].split("\n\n")[1])
