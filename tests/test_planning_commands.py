"""plan / compare subcommands end to end on a tiny track file, and compare on an RL run."""

import argparse
import json

import numpy as np
import pytest

from droneracing.baselines.flown import PlanRequest, plan_and_fly
from droneracing.core.files import TRAJECTORY_COLUMNS, read_trajectory_csv, write_json, write_trajectory_csv
from droneracing.core.track import TrackError, make_track, track_to_yaml
from droneracing.interfaces.cli import main
from droneracing.interfaces.plan_commands import add_compare_parser, add_plan_parser, compare_runs


def _parser():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(required=True)
    add_plan_parser(sub)
    add_compare_parser(sub)
    return ap


def _run(*argv):
    """The command's result (summary or table); the CLI itself returns exit codes."""
    args = _parser().parse_args(list(argv))
    if argv[0] == "plan":
        return plan_and_fly(PlanRequest(**{k: v for k, v in vars(args).items() if k != "func"}))
    return compare_runs(args)


def _fake_ppo_run(path, lap, crashed):
    """A run directory as droneracing.learning writes it (summary fields of rollout.summarize)."""
    write_json(path / "summary.json", {"track": "tiny.yaml", "method": "ppo", "lap_time_s": lap,
                                       "lap_times_s": [] if lap is None else [lap], "laps_requested": 4,
                                       "laps_completed": 0 if lap is None else 4, "crashed": crashed,
                                       "gates_passed": 3, "safety_margin_m": None, "seed": 0})
    write_trajectory_csv(path / "trajectory.csv", np.arange(3) * 0.02,
                         np.tile(np.r_[np.zeros(3), 1, np.zeros(9)], (3, 1)),
                         np.zeros((3, 4)))


@pytest.mark.slow
def test_plan_flies_closed_loop_and_compare_reads_plans_and_ppo(tmp_path):
    track = make_track([[0.0, 0, 2], [6, 2, 3], [8, 9, 2], [1, 10, 4]], yaw=[0.3, 1.2, 2.5, -2.6],
                       start_pos=[-3.0, -1.0, 2.0])
    path = tmp_path / "tiny.yaml"
    path.write_text(track_to_yaml(track, "tiny", thrust_to_weight=3.3))
    for method in ("time-optimal", "min-snap"):
        _run("plan", "--method", method, "--track", str(path), "--out", str(tmp_path / method), "--laps", "2")
    s = json.loads((tmp_path / "time-optimal" / "summary.json").read_text())
    for key in ("track", "method", "lap_time_s", "planned_lap_time_s", "tracked_lap_time_s", "tracked_lap_times_s",
                "tracked_crashed", "tracked_gates_passed", "tracked_safety_margin_m", "max_gate_error_m",
                "compute_time_s", "solver_status", "config", "versions", "seed"):
        assert key in s, key
    assert s["lap_time_s"] == s["planned_lap_time_s"]
    # 15% thrust kept for feedback: a slower reference, flown without a crash, laps as planned.
    assert s["tracked_reference_lap_time_s"] > s["planned_lap_time_s"]
    assert not s["tracked_crashed"] and len(s["tracked_lap_times_s"]) == 2
    assert s["tracked_gates_passed"] == 2 * 4 + 1  # lead-in to gate 1, then two laps
    np.testing.assert_allclose(s["tracked_lap_times_s"], s["tracked_reference_lap_time_s"], rtol=0.02)
    # gate-to-gate splits of each flying lap: one per gate, adding up to the lap time
    assert [len(lap) for lap in s["tracked_split_times_s"]] == [4, 4]
    np.testing.assert_allclose([sum(lap) for lap in s["tracked_split_times_s"]], s["tracked_lap_times_s"], atol=1e-4)
    # The judge's rule: crossings inside the opening less the body (0.5665 m on either axis), plus drift;
    # the plan itself touches no frame, and its lap from rest is planned too.
    assert s["max_gate_error_m"] <= 0.5665 * np.sqrt(2) + 0.02 and s["safety_margin_m"] >= -1e-3
    assert s["from_rest_s"] > 0 and s["from_rest_solver_status"] == "Solve_Succeeded"
    assert s["tracked_from_rest_s"] > s["tracked_lap_times_s"][0] > 0
    tracked = read_trajectory_csv(tmp_path / "time-optimal" / "tracked_trajectory.csv")
    assert list(tracked) == TRAJECTORY_COLUMNS
    np.testing.assert_allclose([tracked["px"][0], tracked["py"][0], tracked["vx"][0]], [-3.0, -1.0, 0.0], atol=1e-5)

    (tmp_path / "ppo_a").mkdir(), (tmp_path / "ppo_b").mkdir()
    _fake_ppo_run(tmp_path / "ppo_a", None, True)
    _fake_ppo_run(tmp_path / "ppo_b", 1.25 * s["lap_time_s"], False)
    table = _run("compare", *(str(tmp_path / d) for d in ("time-optimal", "min-snap", "ppo_a", "ppo_b")),
                 "--out", str(tmp_path / "cmp"))
    cells = table["tiny"]  # the RL run's "tiny.yaml" and the plans' "tiny" are one track
    assert cells["time-optimal"]["ratio"] == 1.0 and cells["min-snap"]["ratio"] > 1.0
    assert cells["time-optimal (tracked)"]["lap_time_s"] == pytest.approx(s["tracked_lap_time_s"])
    assert cells["ppo"]["ratio"] == pytest.approx(1.25)  # the crashed run does not hide the good one
    md = (tmp_path / "cmp" / "comparison.md").read_text()
    assert "(1.250)" in md and "time-optimal (tracked)" in md
    assert (tmp_path / "cmp" / "comparison.png").exists()
    assert main(["compare", str(tmp_path / "ppo_a"), str(tmp_path / "min-snap")]) == 0  # the real entry point
    only_crash = _run("compare", str(tmp_path / "ppo_a"))
    assert only_crash["tiny"]["ppo"] == {**only_crash["tiny"]["ppo"], "lap_time_s": None, "crashed": True}


def test_bad_inputs_exit_with_message(tmp_path):
    with pytest.raises(TrackError, match="unknown track"):
        _run("plan", "--method", "min-snap", "--track", "nowhere", "--out", str(tmp_path))
    with pytest.raises(ValueError, match="no summary.json"):
        _run("compare", str(tmp_path / "missing"))
    assert main(["compare", str(tmp_path / "missing")]) == 2  # the CLI reports it and exits 2


def test_compare_keys_a_track_by_its_files_name_and_names_each_cells_seed(tmp_path):
    """A plan records the name its track file gives; a run that recorded the file's path (as older runs
    did) lands in the same column, and a trained policy's cell says which seed it is."""
    track = tmp_path / "bar.yaml"
    track.write_text(track_to_yaml(make_track([[0.0, 0, 2], [6, 2, 3]], yaw=[0.0, 0.3], closed=False), "foo"))
    write_json(tmp_path / "plan" / "summary.json", {"track": "foo", "method": "time-optimal", "lap_time_s": 2.0,
                                                    "crashed": False, "seed": 0})
    for seed, lap in ((1, 2.4), (2, 2.2)):
        write_json(tmp_path / f"ppo{seed}" / "summary.json", {"track": str(track), "method": "ppo",
                                                               "lap_time_s": lap, "crashed": False, "seed": seed})
    table = _run("compare", *(str(tmp_path / d) for d in ("plan", "ppo1", "ppo2")))
    assert list(table) == ["foo"] and table["foo"]["ppo"]["lap_time_s"] == 2.2 and table["foo"]["ppo"]["seed"] == 2
    from droneracing.interfaces.plan_commands import to_markdown
    assert "2.20 (1.100), seed 2" in to_markdown(table) and "seed 0" not in to_markdown(table)
