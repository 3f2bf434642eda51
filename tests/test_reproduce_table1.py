"""``droneracing reproduce table1``: both planners and the PPO seeds of a track, tabulated."""

import json
from pathlib import Path

import pytest

from droneracing.core.files import write_json
from droneracing.experiments.table1 import seed_stats
from droneracing.experiments.table_runs import over_seeds, seeds_cell, spread
from droneracing.interfaces.cli import main

TINY = ["--num-envs", "16", "--num-steps", "8", "--num-minibatches", "2", "--num-epochs", "1", "--hidden", "16,16",
        "--eval-every", "2", "--eval-laps", "1", "--eval-max-lap-s", "3", "--quiet", "--no-evaluate"]


def test_seed_statistics_count_a_failed_seed_as_the_slowest():
    assert seed_stats([1.02, None, 1.04]) == {"seeds": 3, "crash_free": 2, "median_ratio": 1.04, "best_ratio": 1.02,
                                              "worst_ratio": None}
    assert seed_stats([1.0, None, None])["median_ratio"] is None  # most seeds failed
    assert seed_stats([1.0, 1.1])["median_ratio"] == pytest.approx(1.05)
    assert seed_stats([1.0, None])["median_ratio"] is None
    assert seed_stats([])["median_ratio"] is None


def test_figures_over_seeds_give_the_median_the_worst_and_each_seed():
    assert over_seeds([41, 27, 19]) == {"median": 27, "best": 19, "worst": 41, "seeds": [41, 27, 19]}
    assert over_seeds([0.95, 0.99, 0.97], higher_is_worse=False)["worst"] == 0.95  # a success rate
    assert over_seeds([9.7, None, 11.9])["median"] == 11.9 and over_seeds([9.7, None, 11.9])["worst"] is None
    assert over_seeds([9.7, None])["median"] is None  # the median falls on a seed without the figure
    assert spread("crashes", [3, 1]) == {"crashes": 2.0, "crashes_worst": 3, "crashes_seeds": [3, 1]}
    assert seeds_cell([41, 27, 19], ".0f") == "27 (41 / 27 / 19)" and seeds_cell([5.0], ".1f") == "5.0"
    assert seeds_cell([9.73, None, 11.88], ".2f") == "11.88 (9.73 / - / 11.88)"


# The plans of Split-S as `droneracing plan` writes them (benchmarks/results/planners_builtin.json's figures):
# the table reads plans already on disk, so its test does not solve them again (test_judge and
# test_planning_commands plan and fly under the judge's rule).
PLANS = {"time-optimal": {"lap_time_s": 5.755, "from_rest_s": 6.036, "tracked_lap_time_s": 6.380,
                          "tracked_from_rest_s": 6.62, "tracked_crashed": False},
         "min-snap": {"lap_time_s": 8.39, "tracked_lap_time_s": 8.62, "tracked_crashed": False}}


def test_table1_tabulates_the_plans_and_the_seeds(tmp_path, capsys):
    runs = tmp_path / "t1"
    for method, figures in PLANS.items():
        write_json(runs / "plans" / f"split_s_{method}" / "summary.json",
                   {"track": "split_s", "method": method, "solver_status": "Solve_Succeeded", "crashed": False,
                    **figures})
    assert main(["train", "--track", "split_s", "--out", str(runs / "split_s" / "seed0"), "--steps", "256",
                 *TINY]) == 0
    assert main(["reproduce", "table1", "--runs", str(runs), "--tracks", "split_s", "--seeds", "2"]) == 0
    data = json.loads((runs / "table1.json").read_text())
    split = data["tracks"]["split_s"]
    assert (split["time_optimal_s"], split["min_snap_s"], split["time_optimal_from_rest_s"]) == (5.755, 8.39, 6.036)
    assert split["time_optimal_tracked_s"] == 6.380 and split["paper"]["ppo"] == 6.50
    assert [r["trained"] for r in data["runs"]] == [True, False] and data["runs"][1]["seed"] == 1
    made = json.loads((runs / "split_s" / "seed0" / "config.json").read_text())["commands"]
    assert len(made) == 1 and made[0].startswith("droneracing train --track split_s --out") and "--steps 256" in made[0]
    assert data["runs"][0]["command"] == made[0]  # the command that made the run
    assert data["runs"][1]["command"].startswith("droneracing train --out")  # the one --train would run
    assert data["runs"][0]["git"] is not None and data["runs"][0]["train_steps"] >= 256
    assert split["seeds"] == 2 and split["crash_free"] <= 1 and not split["met"]  # a seed missing counts as failed
    text = (runs / "table1.md").read_text()
    assert "| min-snap |" in text and "| split_s | 1 | not trained |" in text and "6.50 (1.052)" in text
    planned = (runs / "plans" / "split_s_time-optimal" / "summary.json").stat().st_mtime
    raced = (runs / "split_s" / "seed0" / "summary.json").stat().st_mtime
    assert main(["reproduce", "table1", "--runs", str(runs), "--tracks", "split_s", "--seeds", "1"]) == 0
    assert (runs / "plans" / "split_s_time-optimal" / "summary.json").stat().st_mtime == planned  # planned once
    assert (runs / "split_s" / "seed0" / "summary.json").stat().st_mtime == raced  # raced once per checkpoint
    assert json.loads((runs / "table1.json").read_text())["tracks"]["split_s"]["seeds"] == 1
    assert "Table I" in capsys.readouterr().out


def test_table1_names_a_wrong_track_option(capsys):
    assert main(["reproduce", "table1", "--tracks", "split_s,moon"]) == 2
    assert "option --tracks" in capsys.readouterr().err


def test_a_plan_that_did_not_converge_is_named_not_tabulated(tmp_path, capsys):
    where = tmp_path / "plans" / "split_s_min-snap"
    where.mkdir(parents=True)
    (where / "summary.json").write_text(json.dumps({"lap_time_s": None,
                                                    "solver_status": "Maximum_Iterations_Exceeded"}))
    assert main(["reproduce", "table1", "--runs", str(tmp_path), "--tracks", "split_s"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "did not converge" in err[0] and "Maximum_Iterations_Exceeded" in err[0]


def test_ctrl_c_in_training_stops_the_table(tmp_path, monkeypatch, capsys):
    import droneracing.learning.request as request
    calls = []

    def interrupted(*a, **k):
        calls.append(a)
        raise KeyboardInterrupt  # what run_training does on Ctrl-C, after keeping its checkpoint
    monkeypatch.setattr(request, "run_training", interrupted)
    assert main(["reproduce", "table3", "--train", "--runs", str(tmp_path), "--minutes", "1", "--quiet"]) == 130
    assert len(calls) == 1 and "interrupted" in capsys.readouterr().err  # not the other runs, and no evaluation


def test_a_run_killed_before_its_first_checkpoint_is_not_trained(tmp_path):
    for name in ("safety_curriculum", "curriculum", "plain"):
        (tmp_path / name / "seed0").mkdir(parents=True)
        (tmp_path / name / "seed0" / "config.json").write_text("{}")  # what a run has before its first checkpoint
    assert main(["reproduce", "table3", "--runs", str(tmp_path), "--config", "exp.yaml"]) == 0
    table = json.loads((tmp_path / "table3.json").read_text())
    assert [r["trained"] for r in table["rows"]] == [False, False, False] and table["seeds"] == [0, 1, 2]
    made = table["runs"]
    assert [(r["run"], r["seed"]) for r in made[:4]] == [("safety_curriculum", 0), ("safety_curriculum", 1),
                                                          ("safety_curriculum", 2), ("curriculum", 0)]
    assert all("--config exp.yaml" in r["command"] and not r["trained"] for r in made) and len(made) == 9
    assert "--seed 2" in made[2]["command"] and str(tmp_path / "safety_curriculum" / "seed2") in made[2]["command"]
    assert "--curriculum false" in made[8]["command"]  # the plain row says so, whatever a config file holds
    assert "| no | no | not trained | | 71 | | | | | 0 of 3 |" in (tmp_path / "table3.md").read_text()


def test_table2_trains_each_run_to_its_step_budget_unless_given_minutes(tmp_path, monkeypatch):
    import droneracing.experiments.table_runs as table_runs
    import droneracing.experiments.tables as reproduce
    import droneracing.learning.request as request
    from droneracing.learning import checkpoint as ckpt
    calls, where = [], []

    def stopped(cfg, out, **kw):
        calls.append((cfg, kw))
        where.append(str(out))
        raise KeyboardInterrupt  # stop the table after its first run is started
    monkeypatch.setattr(request, "run_training", stopped)
    assert main(["reproduce", "table2", "--train", "--runs", str(tmp_path), "--quiet"]) == 130
    (cfg, kw), = calls
    assert where == [str(tmp_path / "nominal" / "seed0")] and kw["seed"] == 0  # the run the randomized one starts from
    assert kw["minutes"] is None and kw["steps"] is None and not kw["resume"]  # no wall-clock budget: total_steps
    assert cfg.track_sampler == "fixed" and cfg.total_steps == reproduce.NOMINAL_STEPS and not cfg.init_policy
    calls.clear()
    assert main(["reproduce", "table2", "--train", "--runs", str(tmp_path), "--minutes", "7", "--quiet"]) == 130
    assert calls[0][1]["minutes"] == 7.0

    # A run that has trained its total_steps is not trained again; one short of them is resumed.
    cfg = calls[0][0]
    monkeypatch.setattr(table_runs, "has_policy", lambda run: True)
    monkeypatch.setattr(ckpt, "load_config", lambda run: (cfg, {}))
    for done, trained in ((cfg.total_steps, False), (cfg.total_steps - 1, True)):
        calls.clear()
        monkeypatch.setattr(ckpt, "load_meta", lambda run, done=done: {"steps": done, "wall_s": 60.0})
        try:
            table_runs.train_run(tmp_path / "nominal", reproduce.TABLE2_RUNS["nominal"], None, 0, True, None)
        except KeyboardInterrupt:
            pass
        assert bool(calls) == trained and (not calls or calls[0][1]["resume"])
    assert "--minutes" not in table_runs.run_command(tmp_path / "new", {"track": "alphapilot"}, None, 0)


def test_a_randomized_run_fine_tunes_the_last_policy_of_its_seeds_nominal_run_trained_first(tmp_path, monkeypatch):
    import droneracing.experiments.table_runs as table_runs
    from droneracing.experiments.ablations import TABLE4_RUNS, TABLE5_RUNS
    from droneracing.experiments.tables import FINE_TUNE_STEPS, TABLE2_RUNS
    from droneracing.learning.request import resolve
    trained = []

    def train_run(run, options, minutes, seed, quiet, config):
        assert not any(isinstance(v, table_runs.PolicyOf) for v in options.values()) and seed == 2
        trained.append((run, options))
    monkeypatch.setattr(table_runs, "train_run", train_run)
    monkeypatch.setattr(table_runs, "has_policy", lambda run: any(r == run for r, _ in trained))
    spec = table_runs.TableSpec(runs=tmp_path, out=tmp_path, train=True, seed=2)
    spec.run("gates1", 2, TABLE4_RUNS[1][1])
    assert [r for r, _ in trained] == [tmp_path / "nominal_gates1" / "seed2", tmp_path / "gates1" / "seed2"]
    nominal, tuned = (resolve(table_runs.train_request(Path("x"), o)) for _, o in trained)
    assert nominal.num_gates_observed == tuned.num_gates_observed == 1 and nominal.track_sampler == "fixed"
    assert tuned.init_policy == str(tmp_path / "nominal_gates1" / "seed2" / "last.msgpack")
    assert tuned.track_sampler == "perturbed" and tuned.total_steps == FINE_TUNE_STEPS
    trained.clear()
    spec.run("safety_dmax5", 2, TABLE5_RUNS[5.0][1])  # Table V's runs start from Table II's nominal run
    assert [r.parent.name for r, _ in trained] == ["nominal", "safety_dmax5"]
    assert trained[0][1] == TABLE2_RUNS["nominal"]
    spec.run("safety_dmax5", 2, TABLE5_RUNS[5.0][1])  # started: trained on, its nominal run left alone
    assert [r.parent.name for r, _ in trained] == ["nominal", "safety_dmax5", "safety_dmax5"]
    # The table's run rows list the nominal runs before the runs that start from them, each once.
    monkeypatch.setattr(table_runs, "has_policy", lambda run: False)
    rows = spec.run_rows(dict(TABLE4_RUNS.values()))
    assert [r["run"] for r in rows if r["seed"] == 2] == ["nominal_gates1", "gates1", "nominal", "randomized",
                                                          "nominal_gates3", "gates3"]
    tuned = next(r for r in rows if r["run"] == "gates3")
    assert f"--init-policy {tmp_path / 'nominal_gates3' / 'seed2' / 'last.msgpack'}" in tuned["command"]
