"""The command line in a subprocess: track listing, drawing, and clear errors."""

import subprocess
import sys


def run(*args):
    return subprocess.run([sys.executable, "-m", "droneracing", *args], capture_output=True, text=True,
                          timeout=300)


def test_tracks_lists_the_builtins():
    out = run("tracks")
    assert out.returncode == 0
    lines = out.stdout.splitlines()
    assert any(line.split()[:2] == ["alphapilot", "11"] for line in lines)
    assert any(line.split()[:2] == ["split_s", "7"] for line in lines)
    assert any(line.split()[:2] == ["airsim", "21"] for line in lines)


def test_show_track_writes_a_png(tmp_path):
    out = run("show-track", "split_s", "--out", str(tmp_path / "t.png"))
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "t.png").read_bytes()[:4] == b"\x89PNG"


def test_bad_track_file_is_one_clear_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("gates:\n  - {position: [0, 0, 1], yaw_deg: 0}\n")
    out = run("show-track", str(bad), "--out", str(tmp_path / "t.png"))
    assert out.returncode == 2
    assert "Traceback" not in out.stderr and "at least two gates" in out.stderr and str(bad) in out.stderr


def test_only_input_errors_become_one_line_and_debug_shows_every_traceback(capsys):
    import numpy as np
    import pytest

    from droneracing.core.track import TrackError, make_track
    from droneracing.interfaces.cli import _ours, main
    try:
        np.zeros(-1)  # a bug's ValueError, raised outside droneracing
    except ValueError as err:
        assert not _ours(err)
    try:
        make_track([[0.0, 0.0, 2.0]], yaw=[0.0])  # a bad track: droneracing names the field
    except TrackError as err:
        assert _ours(err)
    assert main(["show-track", "no_such_track"]) == 2
    assert "unknown track 'no_such_track'" in capsys.readouterr().err
    with pytest.raises(TrackError):
        main(["--debug", "show-track", "no_such_track"])
