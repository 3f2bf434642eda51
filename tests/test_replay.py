"""The replay page: figure data from run directories, clear errors, and the page drawn in headless Chromium."""

import io
import re
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from droneracing.core.files import write_json, write_trajectory_csv
from droneracing.core.track import get_track
from droneracing.interfaces.cli import main
from droneracing.interfaces.replay import (
    build_figure,
    gate_corners,
    gate_passages,
    load_runs,
    marker_positions,
    write_replay,
)

SEGMENT_S = 3.0  # synthetic laps: each gate's entry point is 3 s after the previous one's
CHROMIUM, CHROMEDRIVER = Path("/usr/bin/chromium"), Path("/usr/bin/chromedriver")


def lap_path(track, laps=1, segment_s=SEGMENT_S, dt=0.25):
    """t (N,), pos (N, 3): a closed path through every gate centre along its normal, gate i's entry
    (0.5 m before the plane) at t = segment_s i and its exit (0.5 m past it) 1 s later."""
    pos, normal, g = np.asarray(track.pos), np.asarray(track.normal), track.num_gates
    knots_t, knots_p = [], []
    for lap in range(laps):
        for i in range(g):
            t0 = segment_s * (lap * g + i)
            knots_t += [t0, t0 + 1.0]
            knots_p += [pos[i] - 0.5 * normal[i], pos[i] + 0.5 * normal[i]]
    knots_t.append(segment_s * laps * g)
    knots_p.append(knots_p[0])
    t = np.arange(0.0, knots_t[-1] + 1e-9, dt)
    p = np.stack([np.interp(t, knots_t, np.asarray(knots_p)[:, j]) for j in range(3)], axis=1)
    return t, p


def make_dir(path, track_name, method, t, pos, vel, **summary):
    """A run directory with trajectory.csv and summary.json."""
    states = np.concatenate([pos, np.tile([1.0, 0, 0, 0], (len(t), 1)), vel, np.zeros((len(t), 3))], axis=1)
    write_trajectory_csv(path / "trajectory.csv", t, states, np.full((len(t), 4), 2.0))
    write_json(path / "summary.json", {"track": track_name, "method": method, **summary})
    return path


@pytest.fixture
def runs(tmp_path):
    """A planned lap (no splits in its summary) and an RL-style run of two laps with recorded splits."""
    track, _ = get_track("split_s")
    t, pos = lap_path(track)
    vel = np.stack([np.linspace(0.0, 12.0, len(t)), np.zeros(len(t)), np.full(len(t), 5.0)], axis=1)
    plan = make_dir(tmp_path / "plan", "split_s", "time-optimal", t, pos, vel, lap_time_s=t[-1],
                    planned_lap_time_s=t[-1], closed=True)
    t2, pos2 = lap_path(track, laps=2, segment_s=2.0)  # faster: the markers part
    vel2 = np.stack([np.zeros(len(t2)), np.linspace(20.0, 1.0, len(t2)), np.zeros(len(t2))], axis=1)
    splits = [[1.5, 2.0, 3.0], [1.0] * track.num_gates, [2.0] * track.num_gates]  # the first lap is short
    rl = make_dir(tmp_path / "rl", "split_s", "ppo", t2, pos2, vel2, lap_time_s=9.5, split_times_s=splits)
    return track, plan, rl


def test_gate_corners_frame_the_opening():
    track, _ = get_track("split_s")
    for i in range(track.num_gates):
        c = gate_corners(track, i)
        assert c.shape == (5, 3) and np.allclose(c[0], c[-1])
        off = c[:4] - np.asarray(track.pos[i])
        # Each corner sits half a side along two in-plane axes: |off| = size / sqrt(2), off . normal = 0.
        assert np.allclose(np.linalg.norm(off, axis=1), float(track.size[i]) / np.sqrt(2), atol=1e-5)
        assert np.allclose(off @ np.asarray(track.normal[i]), 0.0, atol=1e-5)


def test_splits_from_summary_and_from_a_planned_lap(runs):
    track, plan, rl = runs
    (p, r), _, _ = load_runs([plan, rl])
    # Planned lap: the summary has no splits; gate to gate is 3 s by construction, 3 G s a lap.
    assert p.lap_note == "planned lap"
    assert np.allclose(p.splits, SEGMENT_S, atol=1e-3) and len(p.splits) == track.num_gates
    # RL run: the first complete lap of split_times_s (lap 2 of 3; lap 1 has three splits only).
    assert r.splits == [1.0] * track.num_gates and r.lap_note == "lap 2 of 3"
    passes = gate_passages(track, r.t, r.pos)
    assert [g for _, g in passes] == list(range(track.num_gates)) * 2
    assert np.allclose([t for t, _ in passes][:3], [0.5, 2.5, 4.5], atol=1e-6)


def test_open_track_splits_end_at_the_last_gate(five_gates, tmp_path):
    from droneracing.core.track import make_track, track_to_yaml
    track = make_track(np.asarray(five_gates.pos), rot=np.asarray(five_gates.rot), size=1.6, closed=False)
    (tmp_path / "open.yaml").write_text(track_to_yaml(track, "open"))
    t, pos = lap_path(track)
    plan = make_dir(tmp_path / "plan", str(tmp_path / "open.yaml"), "min-snap", t, pos, np.ones((len(t), 3)),
                    lap_time_s=12.0, planned_lap_time_s=12.0, closed=False)
    (run,), track, _ = load_runs([plan])
    assert np.allclose(run.splits, [SEGMENT_S] * 4, atol=1e-3)  # G1 -> G2, ..., G4 -> G5: no way back
    table = build_figure([run], track, "open", num_frames=5).data[-1]
    assert list(table.cells.values[0]) == ["G1 → G2", "G2 → G3", "G3 → G4", "G4 → G5", "lap (sum)"]
    assert table.cells.values[1][-1] == "12.000"


@pytest.mark.parametrize("rows, field", [(1, "at least two rows"), (3, "column 'pz'")])
def test_unusable_trajectory_is_named(runs, rows, field):
    _, plan, _ = runs
    lines = (plan / "trajectory.csv").read_text().splitlines()[:rows + 1]
    if rows > 1:
        cells = lines[2].split(",")
        cells[3] = "nan"
        lines[2] = ",".join(cells)
    (plan / "trajectory.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=field) as err:
        load_runs([plan])
    assert "trajectory.csv" in str(err.value)


def test_figure_data(runs):
    track, plan, rl = runs
    loaded, track, _ = load_runs([plan, rl])
    fig = build_figure(loaded, track, "test", num_frames=50)
    gates = [d for d in fig.data if d.name == "gates"]
    assert len(gates) == track.num_gates
    lines = [d for d in fig.data if d.type == "scatter3d" and d.mode == "lines" and d.name != "gates"]
    assert [d.legendgroup for d in lines] == ["run0", "run1"]
    vmax = max(float(np.max(r.speed)) for r in loaded)
    assert np.isclose(vmax, 20.0)  # the RL run's |v| starts at 20 m/s
    for d, r in zip(lines, loaded):
        assert np.allclose(d.line.color, r.speed) and d.line.cmin == 0.0 and np.isclose(d.line.cmax, vmax)
    assert np.allclose(lines[0].line.color[[0, -1]], [5.0, np.hypot(12.0, 5.0)], atol=1e-4)
    assert [d.line.showscale for d in lines] == [True, False]  # one colour bar for the shared scale
    assert len(fig.frames) == 50 and len(fig.layout.sliders[0].steps) == 50
    markers = [i for i, d in enumerate(fig.data) if d.type == "scatter3d" and d.mode == "markers"]
    assert all(list(f.traces) == markers for f in fig.frames)
    times = np.linspace(0.0, loaded[1].t[-1], 50)
    for k, r in enumerate(loaded):
        end = fig.frames[-1].data[k]
        assert np.allclose([end.x[0], end.y[0], end.z[0]], marker_positions(r, times)[-1])
    assert np.allclose([fig.frames[-1].data[0].x[0]], loaded[0].pos[-1, 0])  # the shorter plan holds its end
    table = fig.data[-1]
    assert table.type == "table" and list(table.cells.values[2][:2]) == ["1.000", "1.000"]


def test_runs_on_different_tracks_are_refused(runs, tmp_path, capsys):
    track, plan, _ = runs
    other, _ = get_track("airsim")
    t, pos = lap_path(other)
    away = make_dir(tmp_path / "away", "airsim", "ppo", t, pos, np.ones((len(t), 3)), lap_time_s=1.0)
    assert main(["replay", str(plan), str(away), "--out", str(tmp_path / "x.html")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(away) in err[0] and "track" in err[0]
    assert not (tmp_path / "x.html").exists()
    assert main(["replay", str(tmp_path / "missing"), "--out", str(tmp_path / "x.html")]) == 2
    assert "missing" in capsys.readouterr().err


def test_cli_writes_one_self_contained_page(runs, tmp_path):
    _, plan, rl = runs
    out = tmp_path / "race.html"
    assert main(["replay", str(plan), str(rl), "--out", str(out), "--title", "Test race"]) == 0
    html = out.read_text()
    assert "Test race" in html and "Plotly.newPlot" in html
    assert re.search(r"<script[^>]*\bsrc=", html) is None  # nothing loaded from elsewhere: plotly.js is inline
    assert 3e6 < len(html) < 8e6  # plotly.js inlined (a few MB), the runs themselves small
    assert "time-optimal" in html and "ppo" in html


def _count(img, rgb, tol=40):
    """Pixels within ``tol`` of ``rgb`` in every channel."""
    return int(np.sum(np.all(np.abs(img[..., :3].astype(int) - rgb) <= tol, axis=-1)))


def _viridis_mask(img):
    """Pixels near a colour of the speed scale (and not grey)."""
    from matplotlib import colormaps
    ref = (colormaps["viridis"](np.linspace(0, 1, 24))[:, :3] * 255).astype(int)
    px = img[..., :3].astype(int)
    near = np.min(np.max(np.abs(px[..., None, :] - ref), axis=-1), axis=-1) <= 18
    return near & (np.ptp(px, axis=-1) > 40)


def test_page_draws_and_animates_in_chromium(runs, tmp_path):
    if not CHROMIUM.exists():
        pytest.skip("no /usr/bin/chromium (Debian packages chromium and chromium-driver)")
    from PIL import Image
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    _, plan, rl = runs
    page = write_replay([plan, rl], tmp_path / "race.html", num_frames=40)
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    profile = tempfile.mkdtemp(prefix="chromium-profile-")
    for arg in ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={profile}",
                "--window-size=1200,700"]:
        options.add_argument(arg)
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
    def shot():
        return np.asarray(Image.open(io.BytesIO(driver.get_screenshot_as_png())).convert("RGB"))
    marker = "var g = document.getElementById('replay'); var d = g._fullData[g._fullData.length - 3];" \
             "return [d.x[0], d.y[0], d.z[0]];"  # the plan's marker (traces: ..., markers, table)
    restyle = "var done = arguments[arguments.length - 1]; var g = document.getElementById('replay');" \
              "Plotly.restyle(g, {visible: false}, arguments[0]).then(function () {" \
              "requestAnimationFrame(function () { requestAnimationFrame(function () { done(true); }); }); });"
    try:
        driver.get(page.resolve().as_uri())
        WebDriverWait(driver, 20).until(lambda d: d.execute_script(
            "var g = document.getElementById('replay'); return !!(g && g._fullLayout && g._fullLayout.scene"
            " && document.querySelector('.gl-container canvas'));"))
        time.sleep(0.5)  # the WebGL scene draws on the next animation frames
        before = shot()
        names = driver.execute_script("return document.getElementById('replay').data.map(function (d) {"
                                      " return [d.name, d.mode, d.legendgroup]; });")
        gate_idx = [i for i, (name, mode, _) in enumerate(names) if name == "gates"]
        line_idx = [i for i, (name, mode, group) in enumerate(names) if mode == "lines" and name != "gates"]
        orange, speed = _count(before, (255, 127, 14)), int(_viridis_mask(before).sum())
        assert orange > 400, f"gate frames not drawn ({orange} orange pixels)"
        driver.execute_async_script(restyle, gate_idx + line_idx)
        hidden = shot()
        # Hiding the gates and paths takes their pixels away; the colour bar's stay.
        assert _count(hidden, (255, 127, 14)) < orange / 4
        assert speed - _viridis_mask(hidden).sum() > 1000, "trajectories not drawn"
        driver.execute_async_script(restyle.replace("false", "true"), gate_idx + line_idx)

        start = driver.execute_script(marker)
        frame0 = shot()
        grip = driver.find_element(By.CSS_SELECTOR, ".slider-grip-rect")
        ActionChains(driver).click_and_hold(grip).move_by_offset(250, 0).release().perform()
        time.sleep(0.5)
        moved = driver.execute_script(marker)
        assert np.linalg.norm(np.subtract(moved, start)) > 1.0, "the slider did not move the marker"
        def red(img):
            return np.all(np.abs(img.astype(int) - (214, 39, 40)) <= 30, axis=-1)
        assert np.sum(red(frame0) ^ red(shot())) > 30, "the drawn marker did not move"

        buttons = driver.find_elements(By.CSS_SELECTOR, ".updatemenu-button")
        buttons[0].click()  # play
        time.sleep(1.5)
        buttons[1].click()  # pause
        played = driver.execute_script(marker)
        assert np.linalg.norm(np.subtract(played, moved)) > 0.5, "play did not move the marker"
        Image.fromarray(before).save(tmp_path / "replay.png")
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)
