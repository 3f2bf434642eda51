"""``droneracing replay``: one self-contained HTML page replaying runs and plans in 3D (plotly)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from droneracing.core.dynamics import BODY_RADIUS
from droneracing.core.files import atomic_write_text, read_summary, read_trajectory_csv
from droneracing.core.track import Track, TrackError, get_track
from droneracing.evaluation.rollout import group_laps, path_passages

GATE_COLOR = "#ff7f0e"  # orange: outside the speed colour scale, so gates and lines never blend
MARKER_COLORS = ["#d62728", "#111111", "#e377c2", "#8c564b", "#1f77b4", "#7f7f7f"]
MARKER_SYMBOLS = ["circle", "diamond", "square", "cross", "x", "circle-open"]
LINE_DASHES = ["solid", "dash", "dot", "longdash", "dashdot"]
COLORSCALE = "Viridis"


class Run(NamedTuple):
    """One trajectory to replay, with what its summary.json says about it."""

    label: str  # legend name: the summary's method (+ directory where two share one)
    path: Path  # the run or plan directory
    t: np.ndarray  # (N,) s
    pos: np.ndarray  # (N, 3) world frame, m
    speed: np.ndarray  # (N,) m/s
    splits: list[float]  # gate-to-gate times (s) of one lap: G1->G2, ..., last gate->G1 (NaN: not flown)
    lap_note: str  # which lap the splits are of, e.g. "lap 1 of 4" or "planned lap"
    lap_time: float | None  # s, the summary's lap time
    crashed: bool  # the summary says the flight ended in a crash


def _track_candidates(summary: dict) -> list[str]:
    """Track arguments a summary records: its 'track', then the command-line argument of a plan or run."""
    config = summary.get("config") if isinstance(summary.get("config"), dict) else {}
    found = [str(c) for c in (summary.get("track"), config.get("track_arg"), config.get("track")) if c]
    return list(dict.fromkeys(found))


def resolve_track(summary: dict, where: Path) -> tuple[Track, dict]:
    """The track a summary.json names (built-in name or file path), or a ValueError naming the file."""
    candidates = _track_candidates(summary)
    for name in candidates:
        try:
            return get_track(name)
        except TrackError:
            continue
    raise ValueError(f"{where}: field 'track' ({', '.join(candidates) or 'missing'}) names no built-in track "
                     "or readable track file; give one with --track")


def same_track(a: Track, b: Track) -> bool:
    """Two tracks with the same gates (positions, orientations, sizes)."""
    return a.num_gates == b.num_gates and all(
        np.allclose(np.asarray(x), np.asarray(y), atol=1e-4)
        for x, y in ((a.pos, b.pos), (a.rot, b.rot), (a.size, b.size)))


def gate_passages(track: Track, t: np.ndarray, pos: np.ndarray, radius: float = BODY_RADIUS) -> list[tuple[float, int]]:
    """(time, gate) of each gate passed in race order under the judge's rule
    (:func:`droneracing.evaluation.rollout.path_passages`), until the body touches a frame."""
    times, gates, _ = path_passages(track, t, pos, radius)
    return [(float(x), int(g)) for x, g in zip(times, gates)]


def planned_lap_splits(track: Track, t: np.ndarray, pos: np.ndarray, radius: float = BODY_RADIUS) -> list[list[float]]:
    """Gate-to-gate laps of a periodic planned lap (flown three times over, so any start point works)."""
    period = float(t[-1] - t[0])
    tt = np.concatenate([t, t[1:] + period, t[1:] + 2 * period])
    pp = np.concatenate([pos, pos[1:], pos[1:]])
    return _laps(gate_passages(track, tt, pp, radius))


def _laps(passages: list[tuple[float, int]]) -> list[list[float]]:
    """Split times grouped into laps from the first passage of gate 1 (droneracing.evaluation.rollout.group_laps)."""
    return group_laps([p[0] for p in passages], [p[1] for p in passages])


def num_splits(track: Track) -> int:
    """Gate-to-gate splits in a lap: back to gate 1 on a closed track, ending at the last gate on an open one."""
    return track.num_gates if track.closed else track.num_gates - 1


def _pick_lap(laps: list[list[float]], n: int) -> tuple[list[float], str]:
    """The first complete lap's ``n`` splits (NaN-padded where short) and a note on which lap it is."""
    full = [i for i, lap in enumerate(laps) if len(lap) == n]
    i = full[0] if full else 0
    lap = [float(v) for v in laps[i]][:n] if laps else []
    note = f"lap {i + 1} of {len(laps)}" if laps else "no gate passed"
    return lap + [float("nan")] * (n - len(lap)), note


def _read_path(csv: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """t (N,), pos (N, 3) and speed (N,) of a trajectory.csv; a ValueError naming the file if unusable."""
    d = read_trajectory_csv(csv)
    if len(d["t"]) < 2:
        raise ValueError(f"{csv}: needs at least two rows, has {len(d['t'])}")
    for name in ("t", "px", "py", "pz", "vx", "vy", "vz"):
        if not np.all(np.isfinite(d[name])):
            raise ValueError(f"{csv}: column '{name}' has non-finite values")
    if np.any(np.diff(d["t"]) <= 0):
        raise ValueError(f"{csv}: column 't' must increase row by row")
    speed = np.linalg.norm(np.stack([d["vx"], d["vy"], d["vz"]], axis=1), axis=1)
    return d["t"], np.stack([d["px"], d["py"], d["pz"]], axis=1), speed


def _no_single_race(directory: Path) -> None:
    """A ValueError saying where the races of a training run without a summary.json are."""
    try:
        sampler = json.loads((directory / "config.json").read_text()).get("config", {}).get("env", {}).get(
            "track_sampler", "fixed")
    except (ValueError, AttributeError, OSError):
        sampler = "fixed"
    if sampler == "random":
        evals = sorted(p.name for p in directory.glob("eval_*") if p.is_dir())
        where = f"its races are drawn in {directory}/{evals[0]}/races.png" if evals else \
            f"race it on many courses with droneracing evaluate {directory} --random-tracks 100"
        raise ValueError(f"{directory}: trained on random tracks, it has no one race to replay; {where}")
    raise ValueError(f"{directory}: no summary.json here yet; droneracing evaluate {directory} writes it")


def load_run(directory: str | Path, tracked: bool = False, track: Track | None = None) -> tuple[Run, Track, dict]:
    """Read a run or plan directory; ``tracked``: a plan's closed-loop flight instead of the plan."""
    directory = Path(directory)
    if not (directory / "summary.json").exists() and (directory / "config.json").exists():
        _no_single_race(directory)
    summary = read_summary(directory / "summary.json")
    if "method" not in summary:
        raise ValueError(f"{directory / 'summary.json'}: lacks field 'method'")
    meta: dict = {}
    if track is None:
        track, meta = resolve_track(summary, directory / "summary.json")
    use_tracked = tracked and (directory / "tracked_trajectory.csv").exists()
    csv = directory / ("tracked_trajectory.csv" if use_tracked else "trajectory.csv")
    if not csv.exists():
        raise ValueError(f"{directory}: no {csv.name} here (is it a run or plan directory?)")
    t, pos, speed = _read_path(csv)
    prefix, n = ("tracked_" if use_tracked else ""), num_splits(track)
    if isinstance(summary.get(prefix + "split_times_s"), list):
        splits, note = _pick_lap(summary[prefix + "split_times_s"], n)
    elif "planned_lap_time_s" in summary:
        laps = planned_lap_splits(track, t, pos) if track.closed else _laps(gate_passages(track, t, pos))
        splits, note = _pick_lap(laps, n)[0], "planned lap"
    else:
        splits, note = [float("nan")] * n, "splits not recorded"
    label = str(summary["method"]) + (" (tracked)" if use_tracked else "")
    lap = summary.get(prefix + "lap_time_s")
    run = Run(label, directory, t, pos, speed, splits, note, None if lap is None else float(lap),
              bool(summary.get(prefix + "crashed", False)))
    return run, track, meta


def load_runs(dirs: list[Path], tracked: bool = False, track_arg: str | None = None) -> tuple[list[Run], Track, dict]:
    """Every directory's run on one track; a ValueError naming the directories if their tracks differ."""
    fixed, meta = get_track(track_arg) if track_arg else (None, {})
    runs, tracks = [], []
    for d in dirs:
        run, track, m = load_run(d, tracked, fixed)
        runs.append(run), tracks.append(track)
        meta = meta or m
        if not same_track(tracks[0], track):
            raise ValueError(f"{d}: its track differs from that of {dirs[0]} (field 'track'); "
                             "replay runs of one track together")
    labels = [r.label for r in runs]
    runs = [r._replace(label=f"{r.label} [{r.path.name}]") if labels.count(r.label) > 1 else r for r in runs]
    return runs, tracks[0], meta


def gate_corners(track: Track, i: int) -> np.ndarray:
    """(5, 3) corners of gate ``i``'s square opening, world frame, closed (first corner repeated)."""
    h = 0.5 * float(track.size[i])
    yz = np.array([[h, h], [-h, h], [-h, -h], [h, -h], [h, h]])
    rot = np.asarray(track.rot[i])
    return np.asarray(track.pos[i]) + yz[:, :1] * rot[:, 1] + yz[:, 1:] * rot[:, 2]


def frame_times(runs: list[Run], num_frames: int) -> np.ndarray:
    """(F,) times of the animation frames, evenly spread over the longest run."""
    return np.linspace(0.0, max(float(r.t[-1]) for r in runs), max(2, num_frames))


def marker_positions(run: Run, times: np.ndarray) -> np.ndarray:
    """(F, 3) position of the run at each time (held at its last point once it has ended)."""
    return np.stack([np.interp(times, run.t, run.pos[:, j]) for j in range(3)], axis=1)


def _gate_traces(track: Track) -> list[Any]:
    """One closed square line per gate opening, plus a trace of gate labels above them."""
    import plotly.graph_objects as go  # the replay extra: imported only where a page is drawn
    traces = []
    for i in range(track.num_gates):
        c = gate_corners(track, i)
        traces.append(go.Scatter3d(x=c[:, 0], y=c[:, 1], z=c[:, 2], mode="lines", name="gates", legendgroup="gates",
                                   showlegend=i == 0, line=dict(color=GATE_COLOR, width=9), hoverinfo="text",
                                   text=f"G{i + 1}"))
    up = np.asarray(track.rot)[:, :, 2]
    top = np.asarray(track.pos) + (0.5 * np.asarray(track.size)[:, None] + 0.4) * up
    traces.append(go.Scatter3d(x=top[:, 0], y=top[:, 1], z=top[:, 2], mode="text", legendgroup="gates",
                               showlegend=False, text=[f"G{i + 1}" for i in range(track.num_gates)],
                               textfont=dict(color="#a04000", size=13), hoverinfo="skip"))
    return traces


def _lap_text(run: Run) -> str:
    lap = "no lap" if run.lap_time is None else f"{run.lap_time:.2f} s"
    return f"{run.label}: {lap}" + (" (crashed)" if run.crashed else "")


def _run_traces(runs: list[Run], vmax: float, right: float) -> tuple[list[Any], list[Any]]:
    """Per run: its path coloured by speed (one scale, one colour bar at ``right``) and its drone marker at t = 0."""
    import plotly.graph_objects as go  # the replay extra: imported only where a page is drawn
    lines, markers = [], []
    for k, r in enumerate(runs):
        colorbar = dict(title=dict(text="speed (m/s)", side="right"), x=right, xanchor="right", y=0.08,
                        yanchor="bottom", len=0.5, thickness=14)
        lines.append(go.Scatter3d(
            x=r.pos[:, 0], y=r.pos[:, 1], z=r.pos[:, 2], mode="lines", name=_lap_text(r), legendgroup=f"run{k}",
            line=dict(color=r.speed, colorscale=COLORSCALE, cmin=0.0, cmax=vmax, width=6,
                      dash=LINE_DASHES[k % len(LINE_DASHES)], showscale=k == 0, colorbar=colorbar),
            customdata=np.stack([r.t, r.speed], axis=1),
            hovertemplate=f"{r.label}<br>t = %{{customdata[0]:.2f}} s<br>%{{customdata[1]:.1f}} m/s<extra></extra>"))
        markers.append(go.Scatter3d(
            x=r.pos[:1, 0], y=r.pos[:1, 1], z=r.pos[:1, 2], mode="markers", name=f"{r.label} drone",
            legendgroup=f"run{k}", marker=dict(size=9, color=MARKER_COLORS[k % len(MARKER_COLORS)],
                                               symbol=MARKER_SYMBOLS[k % len(MARKER_SYMBOLS)],
                                               line=dict(color="white", width=1)),
            hovertemplate=f"{r.label}<extra></extra>"))
    return lines, markers


def _seconds(v: float) -> str:
    return "-" if not np.isfinite(v) else f"{v:.3f}"


def _split_table(runs: list[Run], track: Track) -> Any:
    """Gate-to-gate split times, one column per run."""
    import plotly.graph_objects as go  # the replay extra: imported only where a page is drawn
    g = track.num_gates
    rows = [f"G{i + 1} → G{(i + 1) % g + 1}" for i in range(num_splits(track))] + ["lap (sum)"]
    cols = [[_seconds(v) for v in r.splits] + [_seconds(float(np.sum(r.splits)))] for r in runs]
    head = ["split (s)"] + [f"{r.label.replace(' (', '<br>(').replace(' [', '<br>[')}<br>{r.lap_note}" for r in runs]
    fills = ["#e8e8e8"] + [MARKER_COLORS[k % len(MARKER_COLORS)] for k in range(len(runs))]
    return go.Table(columnwidth=[1.1] + [1.0] * len(runs),
                    header=dict(values=head, fill_color=fills, font=dict(color=["black"] + ["white"] * len(runs)),
                                align="center"),
                    cells=dict(values=[rows] + cols, align=["left"] + ["right"] * len(runs), height=24))


def _scene(track: Track, runs: list[Run]) -> dict:
    """Equal-aspect axes in metres, the ground at z = 0, looking at the track from its south side, above."""
    pts = np.concatenate([np.asarray(track.pos)] + [r.pos for r in runs])
    lo, hi = pts.min(axis=0) - 1.0, pts.max(axis=0) + 1.0
    lo[2], hi[2] = min(0.0, lo[2]), hi[2] + 0.5 * float(np.max(track.size))  # room for the gate labels
    def axis(i, name):
        return dict(title=name, range=[lo[i], hi[i]], backgroundcolor="#f4f4f4", gridcolor="#d0d0d0")
    return dict(xaxis=axis(0, "x (m)"), yaxis=axis(1, "y (m)"), zaxis=axis(2, "z (m)"), aspectmode="data",
                camera=dict(eye=dict(x=0.5, y=-1.75, z=1.2), center=dict(x=0, y=0, z=-0.1), up=dict(x=0, y=0, z=1)))


def build_figure(runs: list[Run], track: Track, title: str, num_frames: int = 200) -> Any:
    """The replay figure: gates, speed-coloured paths, split table, and frames moving one marker per run."""
    import plotly.graph_objects as go  # the replay extra: imported only where a page is drawn
    from plotly.subplots import make_subplots  # the replay extra
    table = min(0.45, 0.1 + 0.08 * len(runs))  # share of the width: a column per run
    right = 1.0 - table - 0.01
    fig = make_subplots(rows=1, cols=2, column_widths=[1.0 - table, table], horizontal_spacing=0.01,
                        specs=[[{"type": "scene"}, {"type": "table"}]])
    vmax = max(float(np.max(r.speed)) for r in runs)
    lines, markers = _run_traces(runs, vmax, right)
    for trace in _gate_traces(track) + lines + markers:
        fig.add_trace(trace, row=1, col=1)
    fig.add_trace(_split_table(runs, track), row=1, col=2)
    first_marker = len(fig.data) - 1 - len(runs)
    idx = list(range(first_marker, first_marker + len(runs)))
    times = frame_times(runs, num_frames)
    paths = [marker_positions(r, times) for r in runs]
    fig.frames = [go.Frame(name=str(f), traces=idx, data=[go.Scatter3d(x=p[f:f + 1, 0], y=p[f:f + 1, 1],
                                                                        z=p[f:f + 1, 2]) for p in paths])
                  for f in range(len(times))]
    step_ms = max(20, int(round(1000 * (times[1] - times[0]))))  # real time where the browser keeps up
    def animate(frames, ms):
        return dict(method="animate", args=[frames, dict(
            mode="immediate", fromcurrent=True, frame=dict(duration=ms, redraw=True), transition=dict(duration=0))])
    play = dict(label="▶ play", **animate(None, step_ms))
    pause = dict(label="❚❚ pause", **animate([None], 0))
    steps = [dict(label=f"{t:.2f}", **animate([str(f)], 0)) for f, t in enumerate(times)]
    fig.update_layout(
        title=dict(text=title, x=0.01), template="plotly_white", margin=dict(l=0, r=0, t=50, b=0),
        scene=_scene(track, runs), legend=dict(x=right, xanchor="right", y=0.98, bgcolor="rgba(255,255,255,0.8)"),
        updatemenus=[dict(type="buttons", direction="left", showactive=False, buttons=[play, pause],
                          x=0.01, y=0.02, xanchor="left", yanchor="bottom")],
        sliders=[dict(active=0, steps=steps, x=0.16, y=0.02, len=right - 0.17, xanchor="left", yanchor="bottom",
                      currentvalue=dict(prefix="t = ", suffix=" s", xanchor="left"), ticklen=0,
                      tickcolor="rgba(0,0,0,0)",
                      font=dict(color="rgba(0,0,0,0)"), pad=dict(t=0, b=0))])
    return fig


def write_replay(dirs: list[Path], out: str | Path, title: str | None = None, tracked: bool = False,
                 track_arg: str | None = None, num_frames: int = 200) -> Path:
    """Write the replay page of ``dirs`` to ``out`` (plotly.js inlined: opens without a network)."""
    if num_frames < 2:
        raise ValueError(f"--frames must be at least 2, got {num_frames}")
    try:
        import plotly  # noqa: F401
    except ImportError:
        raise ValueError("the replay page needs plotly: pip install 'droneracing[replay]'") from None
    runs, track, meta = load_runs([Path(d) for d in dirs], tracked, track_arg)
    title = title or f"{meta.get('title', meta.get('name', 'track'))}: {', '.join(_lap_text(r) for r in runs)}"
    fig = build_figure(runs, track, title, num_frames)
    html = fig.to_html(include_plotlyjs=True, full_html=True, auto_play=False, div_id="replay",
                       config={"displaylogo": False, "responsive": True})
    atomic_write_text(out, html)
    return Path(out)


def add_replay_parser(subparsers: Any) -> argparse.ArgumentParser:
    """``droneracing replay DIR... --out race.html``."""
    p = subparsers.add_parser("replay", help="interactive 3D replay of runs and plans as one HTML page")
    p.add_argument("runs", nargs="+", type=Path, help="run or plan directories (summary.json, trajectory.csv)")
    p.add_argument("--out", type=Path, default=Path("race.html"), help="HTML file to write (default race.html)")
    p.add_argument("--title", default=None, help="page title (default: track and lap times)")
    p.add_argument("--tracked", action="store_true",
                   help="for plan directories, replay the closed-loop flight (tracked_trajectory.csv)")
    p.add_argument("--track", default=None, help="track name or .yaml path (default: each summary's 'track')")
    p.add_argument("--frames", type=int, default=200, help="animation frames over the longest run (default 200)")
    p.set_defaults(func=run_replay)
    return p


def run_replay(args: argparse.Namespace) -> int:
    """``droneracing replay``: write the page, print where; exit code 0."""
    out = write_replay(args.runs, args.out, args.title, args.tracked, args.track, args.frames)
    print(f"wrote {out} ({len(args.runs)} run(s), {out.stat().st_size / 1e6:.1f} MB)")
    return 0
