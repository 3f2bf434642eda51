"""Track files: the built-in tracks, our format, Flightmare's format, and clear errors."""

import math

import numpy as np
import pytest
import yaml

from droneracing.core.track import (
    TrackError,
    builtin_tracks,
    get_track,
    load_track,
    make_track,
    track_length,
    track_to_yaml,
)


def test_builtin_tracks_match_the_paper():
    assert builtin_tracks() == ["airsim", "alphapilot", "split_s"]
    counts = {"alphapilot": 11, "split_s": 7, "airsim": 21}
    twr = {"alphapilot": 6.4, "split_s": 3.3, "airsim": 6.4}
    for name, n in counts.items():
        track, meta = get_track(name)
        assert track.num_gates == n and track.closed
        assert meta["thrust_to_weight"] == twr[name]
        np.testing.assert_allclose(np.linalg.norm(track.normal, axis=1), 1.0, atol=1e-6)
    sp, _ = get_track("split_s")
    np.testing.assert_allclose(sp.pos[1], [9.09, 6.26, 1.08], atol=1e-5)
    np.testing.assert_allclose(sp.normal[2], [math.cos(math.radians(-144)), math.sin(math.radians(-144)), 0], atol=1e-6)
    assert float(np.min(get_track("airsim")[0].pos[:, 2])) == pytest.approx(2.0, abs=1e-4)


def test_yaml_round_trip(tmp_path):
    track, _ = get_track("alphapilot")
    path = tmp_path / "t.yaml"
    path.write_text(track_to_yaml(track, name="copy"))
    again, meta = load_track(path)
    np.testing.assert_allclose(again.pos, track.pos, atol=1e-4)
    np.testing.assert_allclose(again.rot, track.rot, atol=1e-5)
    assert meta["name"] == "copy" and track_length(again) == pytest.approx(track_length(track), rel=1e-5)


def test_flightmare_layout_with_traversal_axis(tmp_path):
    # Gate frame rotated +90 deg about z: its -x axis points along -y, its -y axis along +x.
    q = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]
    data = {"start_pos": [0.0, 0.0, 1.0], "gates": {
        "Gate1": {"position": [5.0, 0.0, 2.0], "rotation": q, "scale": [1, 1, 1]},
        "Gate2": {"position": [10.0, 5.0, 2.0], "rotation": q, "scale": [1, 1, 1]}}}
    path = tmp_path / "fm.yaml"
    path.write_text(yaml.safe_dump(data))
    t, _ = load_track(path, traversal_axis="-x")
    np.testing.assert_allclose(t.normal[0], [0.0, -1.0, 0.0], atol=1e-6)
    t, _ = load_track(path, traversal_axis="-y")
    np.testing.assert_allclose(t.normal[0], [1.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(t.start_pos, [0.0, 0.0, 1.0])


@pytest.mark.parametrize("gates, message", [
    ([{"name": "A", "yaw_deg": 0}, {"position": [5, 0, 2], "yaw_deg": 0}], "gate 1 (A): missing field 'position'"),
    ([{"position": [0, 0], "yaw_deg": 0}, {"position": [5, 0, 2], "yaw_deg": 0}],
     "gate 1: field 'position' must be a list of 3"),
    ([{"position": [0, 0, ".nan"], "yaw_deg": 0}, {"position": [5, 0, 2], "yaw_deg": 0}], "gate 1: field 'position'"),
    ([{"position": [0, 0, 2], "yaw_deg": 0}], "at least two gates"),
    ([{"position": [0, 0, 2], "yaw_deg": 0}, {"position": [0.5, 0, 2], "yaw_deg": 0}],
     "gates 1 and 2 are 0.500 m apart"),
    ([{"position": [0, 0, 2]}, {"position": [5, 0, 2], "yaw_deg": 0}], "gate 1: missing field 'yaw_deg'"),
])
def test_bad_track_files_fail_with_a_clear_message(tmp_path, gates, message):
    path = tmp_path / "bad.yaml"
    text = yaml.safe_dump({"gates": gates}).replace("'.nan'", ".nan")
    path.write_text(text)
    with pytest.raises(TrackError) as err:
        load_track(path)
    assert str(path) in str(err.value) and message in str(err.value)


def test_unknown_track_names_the_choices():
    with pytest.raises(TrackError, match="built-in tracks are airsim, alphapilot, split_s"):
        get_track("monza")


def test_open_course_start_defaults_behind_the_first_gate():
    t = make_track([[0.0, 0.0, 2.0], [10.0, 0.0, 2.0]], yaw=[0.0, 0.0], closed=False)
    np.testing.assert_allclose(t.start_pos, [-2.0, 0.0, 2.0], atol=1e-6)
    assert float(t.start_yaw) == pytest.approx(0.0)
    assert track_length(t) == pytest.approx(12.0)
