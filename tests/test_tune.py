"""brachium tune: an Optuna study that resumes, trials that are ordinary runs, the best entry."""

from __future__ import annotations

import math

import pytest
import yaml

pytest.importorskip("optuna")
pytest.importorskip("stable_baselines3")


def test_tune_runs_trials_resumes_the_study_and_writes_the_best_entry(tmp_path):
    from brachium.cli import main
    from brachium.rl.agents import hyperparameters
    from brachium.rl.tuning import study

    out = tmp_path / "tune"
    argv = ["tune", "brachium/ElbowReach-v0", "--algo", "ppo", "--timesteps", "128",
            "--n-envs", "2", "--hp", "n_eval_episodes=2", "eval_freq=128", "--out", str(out)]
    assert main([*argv, "--trials", "1"]) == 0
    first = study(out, "brachium/ElbowReach-v0", "ppo")
    params = [t.params for t in first.trials]
    assert len(params) == 1 and all(t.value is not None for t in first.trials)
    assert main([*argv, "--trials", "2"]) == 0  # resumes: one more trial, the first kept
    again = study(out, "brachium/ElbowReach-v0", "ppo")
    assert [t.params for t in again.trials][:1] == params and len(again.trials) == 2
    best = max(again.trials, key=lambda t: t.value)
    text = (out / "best.yml").read_text()
    entry = yaml.safe_load(text)["brachium/ElbowReach-v0"]
    assert f"trial {best.number}," in text and math.isclose(entry["learning_rate"],
                                                            best.params["learning_rate"])
    assert entry["n_eval_episodes"] == 2  # held fixed, recorded with the tuned ones
    assert (entry["n_steps"] * 2) % entry["batch_size"] == 0  # the minibatch divides a rollout
    hyperparameters("brachium/ElbowReach-v0", "ppo", entry)  # a valid hyperparameter entry
    assert (out / "trials" / f"{best.number:04d}" / "model.zip").exists()


def test_tune_refuses_bad_options_before_any_work(tmp_path, capsys):
    from brachium.cli import main

    out = tmp_path / "tune"
    for extra, option in ((["--algo", "a2c"], "--algo"), (["--algo", "ppo", "--trials", "0"],
                                                          "--trials"),
                          (["--algo", "ppo", "--hp", "no_such_key=1"], "no_such_key"),
                          (["--algo", "ppo", "--executor", "pool"], "--executor")):
        code = main(["tune", "brachium/ElbowReach-v0", "--timesteps", "256", *extra,
                     "--out", str(out)])
        assert code == 2 and option in capsys.readouterr().err
        assert not out.exists()


def test_the_median_pruner_waits_for_five_trials_and_a_third_of_each(tmp_path):
    import optuna

    from brachium.rl.tuning import PRUNER_STARTUP_TRIALS, study

    s = study(tmp_path, "brachium/ElbowReach-v0", "ppo", timesteps=300)
    for k in range(PRUNER_STARTUP_TRIALS + 1):
        trial = s.ask()
        for step in (60, 120, 180):
            trial.report(10.0 + k, step)
        if k == PRUNER_STARTUP_TRIALS - 1:  # the fifth finished trial makes the pruner act
            s.tell(trial, 10.0 + k)
            break
        s.tell(trial, 10.0 + k)
        probe = s.ask()  # fewer than five finished: never pruned
        probe.report(-1e9, 120)
        assert not probe.should_prune()
        s.tell(probe, state=optuna.trial.TrialState.FAIL)
    low = s.ask()
    low.report(-1e9, 60)   # within the first third (100 of 300 transitions): kept
    assert not low.should_prune()
    low.report(-1e9, 120)  # after it, below the median of the others at 120: pruned
    assert low.should_prune()
    high = s.ask()
    high.report(1e9, 120)
    assert not high.should_prune()
