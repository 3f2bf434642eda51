"""benchmarks/record_run.py: a run directory's evaluations summarized, with the run's provenance."""

import importlib.util
import json
from pathlib import Path

SPEC = importlib.util.spec_from_file_location("record_run", Path(__file__).parents[1] / "benchmarks" / "record_run.py")
record_run = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(record_run)

HEADER = "wall_s,steps,lap_time_s,crashed,gates_passed,laps_completed,best_lap_time_s\n"


def _run(tmp_path: Path, rows: list[str]) -> Path:
    run = tmp_path / "run"
    run.mkdir()
    config = {"env": {"track": "split_s"}, "evaluation": {"eval_laps": 4}}
    trained_on = [{"commit": "abc", "dirty": False, "from_steps": 0},
                  {"commit": "def", "dirty": True, "from_steps": 50}]
    (run / "config.json").write_text(json.dumps({"config": config, "commands": ["droneracing train --track split_s"],
                                                 "trained_on": trained_on, "git": trained_on[1], "seed": 3}))
    (run / "evals.csv").write_text(HEADER + "".join(r + "\n" for r in rows))
    return run


def test_counts_gates_laps_and_races_and_names_the_first_training(tmp_path, capsys):
    run = _run(tmp_path, ["10,100,,1,3,0,", "20,200,,1,7,0,", "30,300,9.5,1,9,1,9.5", "40,400,8.0,0,28,4,8.0",
                          "50,500,7.5,0,28,4,7.5"])
    out = tmp_path / "r.json"
    assert record_run.main([str(run), "--what", "a test", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    r = data["result"]
    assert r["gates"] == 7 and r["evaluations"] == 5 and r["evaluations_passing_every_gate"] == 4
    assert r["first_every_gate_at_steps"] == 200 and r["evaluations_with_a_lap"] == 3
    assert r["crash_free_races"] == 2 and r["first_race_at_steps"] == 400 and r["best_lap_time_s"] == 7.5
    assert r["train_steps"] == 500 and "final_evaluation" not in r
    assert data["git"]["commit"] == "abc" and data["seed"] == 3 and data["what"] == "a test"


def test_a_directory_that_is_not_a_run_is_one_line_and_status_2(tmp_path, capsys):
    assert record_run.main([str(tmp_path), "--what", "x", "--out", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "config.json: not found" in err and not (tmp_path / "r.json").exists()


def test_a_run_validated_on_many_tracks_records_its_validation_and_test_evaluations(tmp_path):
    header = "wall_s,steps,crash_ratio,success_rate,lap_time_s,gates_passed,min_margin_m,level,best_crash_ratio\n"
    run = _run(tmp_path, [])
    (run / "evals.csv").write_text(header + "10,100,1.0,0.0,,0.5,0.1,0.2,1.0\n20,200,0.3,0.7,12.5,9.1,0.3,1.0,0.3\n"
                                   "30,300,0.4,0.6,11.0,8.8,0.3,1.0,0.3\n40,400,0.3,0.7,12.0,9.0,0.3,1.0,0.3\n")
    (run / "eval_random_5_seed1").mkdir()
    (run / "eval_random_5_seed1" / "summary.json").write_text(json.dumps(
        {"tracks": 5, "success_rate": 0.8, "crashes_per_1000": 200.0, "races": [{"index": 0}], "train_config": {}}))
    out = tmp_path / "r.json"
    assert record_run.main([str(run), "--what", "random tracks", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    r = data["result"]
    # the trainer's rule: the lowest crash ratio, then the faster mean lap (12.0 s at 400 against 12.5 s at 200)
    assert r["best_validation_crash_ratio"] == 0.3 and r["best_validation_at_steps"] == 400
    assert r["first_full_level_at_steps"] == 200 and r["train_steps"] == 400 and r["evaluations"] == 4
    assert r["test_evaluations"] == {"eval_random_5_seed1": {"tracks": 5, "success_rate": 0.8,
                                                             "crashes_per_1000": 200.0}}
    assert data["evaluations"][0]["lap_time_s"] is None and data["git"]["commit"] == "abc"
