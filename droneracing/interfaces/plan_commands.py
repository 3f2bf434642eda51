"""CLI subcommands ``plan`` and ``compare`` (wired into droneracing.interfaces.cli by its owner)."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from droneracing.baselines.flown import GATE_MODES, METHODS, PlanRequest, lap_text, plan_and_fly
from droneracing.core.files import (
    atomic_write_text,
    read_summary,
    read_trajectory_csv,
    write_json,
)
from droneracing.core.track import TrackError, get_track, track_name
from droneracing.core.validation import check, field_help, flag, positive
from droneracing.evaluation.plots import pyplot, save_figure
from droneracing.experiments.table1 import PAPER_TABLE1

METHOD_ORDER = ["min-snap", "min-snap (tracked)", "time-optimal", "time-optimal (tracked)", "ppo"]


def add_plan_parser(subparsers: Any) -> argparse.ArgumentParser:
    """``droneracing plan --method time-optimal|min-snap --track NAME --out DIR``: one option per
    field of :class:`~droneracing.baselines.flown.PlanRequest`, its default and help from there."""
    p = subparsers.add_parser("plan", help="plan a baseline trajectory (time-optimal or min-snap) and fly it")
    choices = {"method": METHODS, "gate_mode": GATE_MODES}
    for f in dataclasses.fields(PlanRequest):
        required = f.default is dataclasses.MISSING
        kind = {"str": str, "Path": Path, "int": int}.get(str(f.type), float)  # float or float | None
        shown = "" if required or f.default is None else f" [{f.default:g}]" if kind is float else f" [{f.default}]"
        p.add_argument(flag(f.name), type=kind, required=required, default=None if required else f.default,
                       choices=choices.get(f.name), help=field_help(PlanRequest, f.name) + shown)
    p.set_defaults(func=run_plan)
    return p


def run_plan(args: argparse.Namespace) -> int:
    """``droneracing plan``: :func:`~droneracing.baselines.flown.plan_and_fly` of the options; exit code 0."""
    req = PlanRequest(**{f.name: getattr(args, f.name) for f in dataclasses.fields(PlanRequest)})
    s = plan_and_fly(req)
    print(f"{s['track']} {s['method']}: planned lap {s['lap_time_s']:.3f} s, {s['solver_status']}, "
          f"{s['iterations']} it, {s['compute_time_s']:.1f} s, max gate error {s['max_gate_error_m']:.3f} m; tracked "
          f"(margin {req.track_margin:g}, reference lap {s['tracked_reference_lap_time_s']:.3f} s): "
          f"{lap_text(s, 'tracked_')} -> {req.out}")
    return 0


def add_compare_parser(subparsers: Any) -> argparse.ArgumentParser:
    """``droneracing compare DIR... [--out DIR]``: the paper's Table I from run summaries."""
    p = subparsers.add_parser("compare", help="table of lap times (paper Table I) from run directories")
    p.add_argument("runs", nargs="+", type=Path, help="directories holding summary.json")
    p.add_argument("--out", type=Path, default=None, help="where to write comparison.md/.json/.png")
    p.set_defaults(func=run_compare)
    return p


def load_summaries(dirs: list[Path]) -> list[dict[str, Any]]:
    """summary.json of each directory (plans and RL runs alike), with its 'dir'."""
    out = []
    for d in dirs:
        s = read_summary(Path(d) / "summary.json")
        missing = [k for k in ("track", "method", "lap_time_s") if k not in s]
        if missing:
            raise ValueError(f"{Path(d) / 'summary.json'}: lacks field(s) {', '.join(missing)}")
        for key in ("lap_time_s", "tracked_lap_time_s"):
            if s.get(key) is not None:
                check(s[key], positive(), f"{Path(d) / 'summary.json'}: field '{key}'")
        out.append({**s, "track": _track_name(str(s["track"])), "dir": str(d)})
    return out


def _track_name(track: str) -> str:
    """The key of a summary's track: the name it records (:func:`~droneracing.core.track.track_name`,
    plans and runs alike); a file path, as older runs recorded, by the same rule."""
    return track_name(track) if track.endswith((".yaml", ".yml")) else track


def _entries(s: dict[str, Any]) -> list[tuple[str, float | None, bool]]:
    """(row, lap, crashed) of one summary: a plan gives its planned and, if flown, its tracked lap."""
    rows = [(s["method"], s["lap_time_s"], bool(s.get("crashed")))]
    if "tracked_lap_time_s" in s:
        rows.append((f"{s['method']} (tracked)", s["tracked_lap_time_s"], bool(s["tracked_crashed"])))
    return rows


def comparison_table(summaries: list[dict[str, Any]]) -> dict[str, Any]:
    """{track: {row: {lap_time_s, ratio, paper_s, paper_ratio, crashed, dir}}}; best lap per cell.

    A crashed run or one without a lap has ``lap_time_s`` None; ratios are to the planned
    time-optimal lap on the same track.
    """
    table: dict[str, dict[str, Any]] = {}
    for s in summaries:
        for row, lap, crashed in _entries(s):
            lap = None if crashed or lap is None else float(lap)
            cell = table.setdefault(s["track"], {}).get(row)
            if cell is None or (lap is not None and (cell["lap_time_s"] is None or lap < cell["lap_time_s"])):
                table[s["track"]][row] = {"lap_time_s": lap, "dir": s["dir"], "crashed": crashed,
                                          "seed": s.get("seed") if s["method"] == "ppo" else None}
    for track, cells in table.items():
        ref = cells.get("time-optimal", {}).get("lap_time_s")
        paper_ref = PAPER_TABLE1["time-optimal"].get(track)
        for row, cell in cells.items():
            paper = PAPER_TABLE1.get(row, {}).get(track)
            cell["ratio"] = cell["lap_time_s"] / ref if ref and cell["lap_time_s"] else None
            cell["paper_s"] = paper
            cell["paper_ratio"] = paper / paper_ref if paper and paper_ref else None
    return table


def to_markdown(table: dict[str, Any]) -> str:
    """Table I layout: one row per method, per track 'ours (ratio) | paper (ratio)'."""
    tracks = sorted(table)
    methods = [m for m in METHOD_ORDER if any(m in table[t] for t in tracks)]
    methods += sorted({m for t in tracks for m in table[t]} - set(methods))
    def fmt(v, r):
        return "-" if v is None else (f"{v:.2f}" + (f" ({r:.3f})" if r else ""))
    head = "| method | " + " | ".join(f"{t} ours | {t} paper" for t in tracks) + " |"
    lines = [head, "|" + "---|" * (1 + 2 * len(tracks))]
    for m in methods:
        cells = []
        for t in tracks:
            c = table[t].get(m)
            seed = "" if c is None or c.get("seed") is None else f", seed {c['seed']}"
            cells.append("-" if c is None else ("crashed" if c["crashed"] else "no lap" if c["lap_time_s"] is None
                                                else fmt(c["lap_time_s"], c["ratio"])) + seed)
            paper = PAPER_TABLE1.get(m, {}).get(t)
            pr = paper / PAPER_TABLE1["time-optimal"][t] if paper and t in PAPER_TABLE1["time-optimal"] else None
            cells.append(fmt(paper, pr))
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + ("\n\nLap time in s; in brackets the ratio to time-optimal on the same track; a "
                               "trained policy's cell names its seed (the best of the runs given).\n")


def plot_overlay(path: Path, summaries: list[dict[str, Any]]) -> None:
    """Top views, one panel per track, every run's trajectory.csv overlaid."""
    plt = pyplot()
    tracks = sorted({s["track"] for s in summaries})
    fig, axes = plt.subplots(1, len(tracks), figsize=(6 * len(tracks), 5.5), squeeze=False)
    for ax, track in zip(axes[0], tracks):
        for s in summaries:
            csv = Path(s["dir"]) / "trajectory.csv"
            if s["track"] != track or not csv.exists():
                continue
            d = read_trajectory_csv(csv)
            ax.plot(d["px"], d["py"], lw=1.2, label=f"{s['method']}: {lap_text(s)}")
        try:
            gates = np.asarray(get_track(track)[0].pos)
            ax.plot(gates[:, 0], gates[:, 1], "rs", ms=6, label="gates")
        except TrackError:
            pass
        ax.set_title(track)
        ax.set_aspect("equal")
        ax.legend(fontsize=8)
    save_figure(fig, path)


def run_compare(args: argparse.Namespace) -> int:
    """``droneracing compare``: see :func:`compare_runs`; exit code 0."""
    compare_runs(args)
    return 0


def compare_runs(args: argparse.Namespace) -> dict[str, Any]:
    """Print and (with --out) save comparison.md, comparison.json and comparison.png; return the table."""
    summaries = load_summaries(args.runs)
    table = comparison_table(summaries)
    md = to_markdown(table)
    print(md)
    if args.out is not None:
        out = Path(args.out)
        atomic_write_text(out / "comparison.md", md)
        write_json(out / "comparison.json", table)
        plot_overlay(out / "comparison.png", summaries)
    return table
