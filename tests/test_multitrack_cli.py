"""Training on random and perturbed tracks and racing many tracks from the command line, tiny budgets."""

import csv
import json
import shutil
from pathlib import Path

import pytest
import yaml

from droneracing.core.track import TRACK_DIR as DATA
from droneracing.interfaces.cli import main

TINY = ["--num-envs", "16", "--num-steps", "8", "--num-minibatches", "2", "--num-epochs", "1", "--hidden", "16,16",
        "--eval-every", "2", "--eval-laps", "1", "--eval-max-lap-s", "3", "--validation-tracks", "4",
        "--track-bank", "8", "--random-gates", "5", "--quiet", "--no-evaluate"]


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_random_tracks_train_validate_and_race_many(tmp_path, capsys, monkeypatch):
    run = tmp_path / "uni"
    config = tmp_path / "exp.yaml"
    config.write_text(yaml.safe_dump({"curriculum_start": 0.5, "curriculum_step": 0.5, "curriculum_raise_below": 1.0,
                                      "curriculum_lower_above": 1.0, "max_episode_steps": 50}))
    assert main(["train", "--random-tracks", "--curriculum", "--config", str(config), "--out", str(run),
                 "--steps", "512", *TINY]) == 0
    saved = json.loads((run / "config.json").read_text())["config"]
    assert saved["env"]["track_sampler"] == "random" and saved["curriculum"]["curriculum"]  # file + options
    assert saved["env"]["max_episode_steps"] == 50 and saved["ppo"]["gamma"] == 0.99  # the file over the recipe
    evals = _rows(run / "evals.csv")
    assert list(evals[0]) == ["wall_s", "steps", "crash_ratio", "success_rate", "lap_time_s", "gates_passed",
                              "min_margin_m", "level", "best_crash_ratio"]
    levels = [float(r["level"]) for r in evals]
    assert len(evals) == 2 and set(levels) <= {0.5, 1.0}  # from the start level, up by 0.5 when crashes are fewer
    header = _rows(run / "metrics.csv")[0]
    assert float(header["tracks/length_m"]) > 50.0
    assert json.loads((run / "checkpoint.json").read_text())["best_crash_ratio"] is not None
    from droneracing.runs import export
    from droneracing.runs.run import export_run
    meta = export.read_metadata(export_run(run, "npz"))  # the course and quadrotor it trained on, not split_s's
    assert meta["track"]["sampler"] == "random" and meta["track"]["name"].startswith("random courses (5 gates")
    assert meta["thrust_to_weight"] == pytest.approx(6.4) and "Split" not in meta["track"]["yaml"]

    assert main(["evaluate", str(run), "--random-tracks", "6", "--seed", "3"]) == 0
    out = run / "eval_random_6_seed3"
    s = json.loads((out / "summary.json").read_text())
    assert s["tracks"] == 6 and len(s["races"]) == 6
    assert s["success_rate"] == pytest.approx(sum(r["success"] for r in s["races"]) / 6)  # the races' own record
    assert s["crashes_per_1000"] == pytest.approx(1000 * sum(r["crashed"] for r in s["races"]) / 6)
    assert len(_rows(out / "tracks.csv")) == 6 and (out / "races.png").stat().st_size > 10_000
    assert "config" in s and "git" in s
    assert main(["evaluate", str(run), "--random-tracks", "6", "--seed", "3", "--level", "0"]) == 0  # straight courses
    straight = json.loads((run / "eval_random_6_seed3_level0" / "summary.json").read_text())
    assert straight["config"]["level"] == 0.0 and straight["tracks"] == 6
    assert s["policy_file"] == "best.msgpack"
    assert main(["evaluate", str(run), "--random-tracks", "6", "--seed", "3", "--policy", "last"]) == 0
    last = json.loads((run / "eval_random_6_seed3_last" / "summary.json").read_text())
    assert last["policy_file"] == "last.msgpack" and last["tracks"] == 6  # beside the best's, not over it

    tracks = tmp_path / "tracks"
    tracks.mkdir()
    shutil.copy(DATA / "split_s.yaml", tracks / "a_split_s.yaml")
    shutil.copy(DATA / "alphapilot.yaml", tracks / "b_alphapilot.yml")
    course = {"closed": False, "thrust_to_weight": 6.4, "gates": [{"position": [4, 0, 3], "yaw_deg": 0},
                                                                   {"position": [12, 2, 3], "yaw_deg": 10}]}
    (tracks / "c_course.yaml").write_text(yaml.safe_dump(course))
    capsys.readouterr()
    assert main(["evaluate", str(run), "--tracks", str(tracks), "--laps", "1", "--out", str(tmp_path / "ev")]) == 0
    printed = capsys.readouterr().out
    rows = {r["name"]: r for r in _rows(tmp_path / "ev" / "tracks.csv")}
    assert set(rows) == {"a_split_s.yaml", "b_alphapilot.yml", "c_course.yaml"}
    assert rows["c_course.yaml"]["closed"] == "False" and rows["b_alphapilot.yml"]["gates"] == "11"
    assert rows["a_split_s.yaml"]["file_twr_differs"] == "3.3" and rows["c_course.yaml"]["file_twr_differs"] == ""
    assert "a_split_s.yaml" in printed and "not their files' own" in printed

    # Table III from these runs (no training): the table and its JSON, each run with its command. The
    # time-optimal plan of its course with a node per metre, not 3.3 (a tenth of the time; the planner is tested apart).
    from droneracing.baselines import timeopt
    from droneracing.experiments import tables
    monkeypatch.setattr(tables, "plan_time_optimal", lambda track, quad: timeopt.plan_time_optimal(
        track, quad, timeopt.TimeOptConfig(nodes_per_m=1.0)))
    for seed in (0, 1):  # the other rows' runs missing
        shutil.copytree(run, tmp_path / "t3" / "safety_curriculum" / f"seed{seed}",
                        ignore=shutil.ignore_patterns("eval_*"))
    assert main(["reproduce", "table3", "--runs", str(tmp_path / "t3"), "--samples", "6", "--optimal", "1",
                 "--seeds", "2"]) == 0
    table = json.loads((tmp_path / "t3" / "table3.json").read_text())
    planned = json.loads((tmp_path / "t3" / "time_optimal_courses.json").read_text())["courses"]
    assert [c["index"] for c in planned] == [0] and all(2.0 < c["time_s"] < 15.0 for c in planned)  # planned once
    assert "x time-optimal" in (tmp_path / "t3" / "table3.md").read_text()
    assert [r["paper_crashes_per_1000"] for r in table["rows"]] == [26, 47, 71]
    assert all(r["command"].startswith("droneracing train") for r in table["runs"])
    assert [r["seeds_trained"] for r in table["rows"]] == [2, 0, 0] and table["test_seed"] == 1
    both = table["rows"][0]  # two copies of one run on the same courses: the same figures
    assert both["crashes_per_1000_seeds"] == [both["crashes_per_1000"]] * 2
    assert sum(both["crash_kinds"].values()) == round(2 * 6 * both["crashes_per_1000"] / 1000)  # summed over seeds
    text = (tmp_path / "t3" / "table3.md").read_text()
    assert "| no | yes | not trained | | 47 |" in text and "| yes | yes |" in text and "2 of 2 |" in text
    assert "| plain | 1 | not trained |" in text and [r["trained"] for r in table["runs"]] == [True] * 2 + [False] * 4


@pytest.mark.slow
def test_gate_randomization_trains_and_races_perturbed_tracks(tmp_path):
    run = tmp_path / "ap"
    assert main(["train", "--track", "alphapilot", "--randomize-gates", "0.5", "--out", str(run), "--steps", "256",
                 *TINY]) == 0
    saved = json.loads((run / "config.json").read_text())["config"]
    assert saved["env"]["track_sampler"] == "perturbed" and saved["env"]["track_level"] == 0.5
    assert main(["evaluate", str(run), "--randomize-gates", "1.0", "--samples", "5", "--laps", "1"]) == 0
    s = json.loads((run / "eval_gates_1_5_seed1" / "summary.json").read_text())
    assert s["tracks"] == 5 and all(r["gates"] == 11 and r["closed"] for r in s["races"])
    assert sum(s["crash_gates"].values()) == s["crashes"] == s["first_lap_crashes"]  # one lap: every crash in it
    assert (run / "eval_gates_1_5_seed1" / "races.png").is_file()
    # The same five courses as files: `evaluate --tracks` of them races as `--randomize-gates` did.
    files = tmp_path / "perturbed"
    assert main(["sample-tracks", "--track", "alphapilot", "--randomize-gates", "1.0", "--samples", "5",
                 "--out", str(files)]) == 0
    assert main(["evaluate", str(run), "--tracks", str(files), "--laps", "1", "--out", str(tmp_path / "ev")]) == 0
    by_file = {r["name"]: r for r in _rows(tmp_path / "ev" / "tracks.csv")}
    for r in _rows(run / "eval_gates_1_5_seed1" / "tracks.csv"):
        f = by_file[r["name"] + ".yaml"]
        assert (f["crashed"], f["crash"], f["gates_passed"]) == (r["crashed"], r["crash"], r["gates_passed"])
        assert float(f["duration_s"]) == pytest.approx(float(r["duration_s"]), abs=0.05)

    # Table II from a randomized and a nominal run (no training): four levels, the nominal cost.
    t2 = tmp_path / "t2"
    shutil.copytree(run, t2 / "randomized" / "seed0", ignore=shutil.ignore_patterns("eval_*"))
    assert main(["train", "--track", "alphapilot", "--out", str(t2 / "nominal" / "seed0"), "--steps", "256",
                 *TINY]) == 0
    assert main(["reproduce", "table2", "--runs", str(t2), "--samples", "3", "--seeds", "2"]) == 2  # seed 1 missing
    assert main(["reproduce", "table2", "--runs", str(t2), "--samples", "3", "--seeds", "1"]) == 0
    table = json.loads((t2 / "table2.json").read_text())
    assert [r["level"] for r in table["rows"]] == [0.0, 0.5, 0.75, 1.0]
    assert [r["paper_crashes_per_1000"] for r in table["rows"]] == [0, 0, 2, 25]
    assert all(r["crashes_per_1000"] in (0.0, 1000 / 3, 2000 / 3, 1000.0) for r in table["rows"])  # of 3 tracks
    assert set(table["nominal_lap_s"]) == {"randomized", "nominal"} and len(table["nominal_lap_s"]["nominal"]) == 1
    laps = table["nominal_lap_s"]
    if laps["randomized"][0] and laps["nominal"][0]:  # the cost of the same seed's two runs
        assert table["nominal_cost_pct"] == pytest.approx(100 * (laps["randomized"][0] / laps["nominal"][0] - 1))
    assert [(r["run"], r["seed"]) for r in table["runs"]] == [("nominal", 0), ("randomized", 0)]
    assert table["runs"][0]["command"].startswith("droneracing train --track alphapilot")
    assert "| 0.75 |" in (t2 / "table2.md").read_text() and "of them in the first lap" in (t2 / "table2.md").read_text()
    assert all(0.0 <= r["first_lap_crashes_per_1000"] <= r["crashes_per_1000"] for r in table["rows"])


@pytest.mark.slow
def test_tables_4_and_5_from_a_randomized_run_and_the_runs_they_train(tmp_path):
    runs = tmp_path / "t2"
    assert main(["train", "--track", "alphapilot", "--randomize-gates", "1.0", "--curriculum", "--out",
                 str(runs / "randomized" / "seed0"), "--steps", "256", *TINY]) == 0
    # Table V trains its two safety runs beside Table II's randomized run (its row d_max 0), from the last
    # policy of Table II's nominal run, which it trains first; Table IV's rows of 1 and 3 observed gates are
    # copies here (their options are tested apart), only the table is.
    tiny = tmp_path / "tiny.yaml"
    tiny.write_text(yaml.safe_dump({"num_envs": 16, "num_steps": 8, "num_minibatches": 2, "num_epochs": 1,
                                    "hidden": [16, 16], "eval_every": 2, "eval_laps": 1, "eval_max_lap_s": 3.0}))
    assert main(["reproduce", "table5", "--runs", str(runs), "--samples", "3", "--train", "--minutes", "0.02",
                 "--config", str(tiny), "--quiet", "--seeds", "1"]) == 0
    table = json.loads((runs / "table5.json").read_text())
    assert [r["d_max"] for r in table["rows"]] == [0.0, 2.5, 5.0] and table["rows"][0]["run"] == "randomized"
    for r, (safety, d_max) in zip(table["rows"][1:], [(0.1, 2.5), (0.1, 5.0)]):
        trained = json.loads((runs / r["run"] / "seed0" / "config.json").read_text())["config"]
        assert (trained["reward"]["safety"], trained["reward"]["d_max"]) == (safety, d_max)
        assert trained["ppo"]["init_policy"] == str(runs / "nominal" / "seed0" / "last.msgpack")
        assert r["crossings"] == 0 or 0.0 <= r["margin_mean_m"] <= 0.8 and r["margin_std_m"] >= 0.0  # 1.6 m gates
    assert [r["paper_crash_ratio_pct"] for r in table["rows"]] == [2.5, 0.8, 0.6]
    assert "| 2.5 |" in (runs / "table5.md").read_text() and "+-" in (runs / "table5.md").read_text()
    assert [(r["run"], r["seed"]) for r in table["runs"]] == [("nominal", 0), ("randomized", 0),
                                                               ("safety_dmax2.5", 0), ("safety_dmax5", 0)]
    for name in ("gates1", "gates3"):
        shutil.copytree(runs / "randomized" / "seed0", runs / name / "seed0", ignore=shutil.ignore_patterns("eval_*"))
    shared = runs / "eval_randomized_seed0_level_1" / "summary.json"  # Table V's race of the shared run
    before = shared.stat().st_mtime_ns
    assert main(["reproduce", "table4", "--runs", str(runs), "--samples", "3", "--seeds", "1"]) == 0
    table = json.loads((runs / "table4.json").read_text())
    assert [(r["gates_observed"], r["run"]) for r in table["rows"]] == [(1, "gates1"), (2, "randomized"), (3, "gates3")]
    for r in table["rows"]:  # each row's crash ratio is its seed's race of the 3 perturbed tracks
        raced = json.loads((runs / f"eval_{r['run']}_seed0_level_1" / "summary.json").read_text())
        assert r["crash_ratio_pct"] == pytest.approx(100.0 * raced["crashes"] / 3) and raced["tracks"] == 3
    assert "| 3 |" in (runs / "table4.md").read_text()
    assert shared.stat().st_mtime_ns == before  # raced once for both tables: same checkpoint, same tracks
    assert (runs / "eval_gates1_seed0_level_1" / "summary.json").is_file()
    from droneracing.experiments.table_runs import raced_many
    other = raced_many(runs / "randomized" / "seed0", shared.parent, randomize_gates=1.0, samples=4, seed=1)
    assert other["tracks"] == 4 and shared.stat().st_mtime_ns != before


def test_the_ablation_runs_train_with_their_rows_setting():

    from droneracing.experiments.ablations import TABLE4_RUNS, TABLE5_RUNS
    from droneracing.experiments.table_runs import resolved, train_request
    from droneracing.learning.request import resolve
    for gates, (_, options) in TABLE4_RUNS.items():
        cfg = resolve(train_request(Path("x"), resolved(options, Path("runs"), 0)))
        assert cfg.num_gates_observed == gates and cfg.track_sampler == "perturbed" and cfg.curriculum
        assert cfg.track_replay == 0.25 and cfg.schedule_clock == "full_level"  # --randomize-gates' settings
        assert cfg.policy_average == 0.995 and cfg.train_bounds_scale == 1.25
        assert cfg.init_policy == f"runs/{'nominal' if gates == 2 else f'nominal_gates{gates}'}/seed0/last.msgpack"
    for d_max, (_, options) in TABLE5_RUNS.items():
        cfg = resolve(train_request(Path("x"), resolved(options, Path("runs"), 0)))
        assert cfg.init_policy == "runs/nominal/seed0/last.msgpack"
        assert (cfg.safety > 0) == (d_max > 0) and (not d_max or cfg.d_max == d_max) and cfg.track_level == 1.0
