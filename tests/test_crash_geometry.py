"""benchmarks/crash_geometry.py: the geometry of each gate encounter of a race on an open course."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

SPEC = importlib.util.spec_from_file_location("crash_geometry",
                                              Path(__file__).parents[1] / "benchmarks" / "crash_geometry.py")
crash_geometry = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(crash_geometry)


def _yaw(deg):
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def test_each_reached_gate_gets_its_leg_climb_turns_and_yaw_offset():
    start = np.array([0.0, 0.0, 5.0])
    # gate 0 straight ahead, gate 1 after a 90 deg left turn and a 5 m drop over 10 m, gate 2 never reached
    pos = np.array([[10.0, 0.0, 5.0], [10.0, 10.0, 0.0], [10.0, 30.0, 0.0]])
    rot = np.stack([_yaw(0), _yaw(60), _yaw(90)])
    rows = crash_geometry.encounters(pos, rot, start, passed=1, crashed=True)
    assert len(rows) == 2  # the gate passed and the one crashed on the way to
    f = [dict(zip(crash_geometry.FEATURES, r)) for r in rows]
    assert f[0]["leg_m"] == pytest.approx(10.0) and f[0]["climb_deg"] == pytest.approx(0.0)
    assert f[0]["turn_deg"] == pytest.approx(90.0) and f[0]["gate_yaw_off_deg"] == pytest.approx(0.0)
    assert f[1]["leg_m"] == pytest.approx(np.hypot(10.0, 5.0)) and f[1]["leg_before_m"] == pytest.approx(10.0)
    assert f[1]["climb_deg"] == pytest.approx(-np.degrees(np.arctan2(5.0, 10.0)))
    assert f[1]["turn_before_deg"] == pytest.approx(90.0) and f[1]["gate_yaw_off_deg"] == pytest.approx(30.0)
    assert f[1]["height_m"] == pytest.approx(0.0)
    assert len(crash_geometry.encounters(pos, rot, start, passed=3, crashed=False)) == 3  # a finished race


def test_an_evaluation_of_perturbed_tracks_is_refused_in_one_line(tmp_path):
    (tmp_path / "summary.json").write_text('{"config": {"random_tracks": null, "randomize_gates": 1.0}}')
    assert crash_geometry.main([str(tmp_path)]) == 2
