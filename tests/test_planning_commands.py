"""plan / compare subcommands end to end on a tiny track file."""

import argparse
import json

import pytest

from droneracing.planning.commands import add_compare_parser, add_plan_parser
from droneracing.planning.io import CSV_COLUMNS, read_trajectory_csv
from droneracing.track import make_track, track_to_yaml


def _parser():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(required=True)
    add_plan_parser(sub)
    add_compare_parser(sub)
    return ap


def test_plan_and_compare(tmp_path):
    track = make_track([[0.0, 0, 2], [6, 2, 3], [8, 9, 2], [1, 10, 4]], yaw=[0.3, 1.2, 2.5, -2.6])
    path = tmp_path / "tiny.yaml"
    path.write_text(track_to_yaml(track, "tiny", thrust_to_weight=3.3))
    for method in ("time-optimal", "min-snap"):
        args = _parser().parse_args(["plan", "--method", method, "--track", str(path), "--out", str(tmp_path / method)])
        args.func(args)
    s = json.loads((tmp_path / "time-optimal" / "summary.json").read_text())
    for key in ("track", "method", "lap_time_s", "lap_times_s", "crashed", "gates_passed", "safety_margin_m",
                "compute_time_s", "solver_status", "iterations", "max_gate_error_m", "config", "versions", "seed"):
        assert key in s
    assert list(read_trajectory_csv(tmp_path / "min-snap" / "trajectory.csv")) == CSV_COLUMNS
    args = _parser().parse_args(["compare", str(tmp_path / "time-optimal"), str(tmp_path / "min-snap"),
                                 "--out", str(tmp_path / "cmp")])
    table = args.func(args)
    assert table["tiny"]["time-optimal"]["ratio"] == 1.0
    assert table["tiny"]["min-snap"]["ratio"] > 1.0
    assert (tmp_path / "cmp" / "comparison.png").exists()


def test_bad_inputs_exit_with_message(tmp_path):
    with pytest.raises(SystemExit, match="unknown track"):
        args = _parser().parse_args(["plan", "--method", "min-snap", "--track", "nowhere", "--out", str(tmp_path)])
        args.func(args)
    with pytest.raises(SystemExit, match="does not exist"):
        args = _parser().parse_args(["compare", str(tmp_path / "missing")])
        args.func(args)
