"""CLI subcommands ``plan`` and ``compare`` (wired into droneracing.cli by its owner)."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from droneracing.dynamics import paper_quad
from droneracing.planning.io import (atomic_write_bytes, plot_trajectory, read_trajectory_csv, save_figure,
                                     summarize, write_summary, write_trajectory_csv)
from droneracing.track import TrackError, get_track

# Table I of the paper, lap time (s).
PAPER_TABLE = {"min-snap": {"alphapilot": 12.23, "split_s": 15.13, "airsim": 23.82},
               "time-optimal": {"alphapilot": 8.06, "split_s": 6.18, "airsim": 11.40},
               "ppo": {"alphapilot": 8.14, "split_s": 6.50, "airsim": 11.82}}
METHOD_ORDER = ["min-snap", "time-optimal", "ppo"]


def add_plan_parser(subparsers: Any) -> argparse.ArgumentParser:
    """``droneracing plan --method time-optimal|min-snap --track NAME --out DIR``."""
    p = subparsers.add_parser("plan", help="plan a baseline trajectory (time-optimal or min-snap)")
    p.add_argument("--method", choices=["time-optimal", "min-snap"], required=True)
    p.add_argument("--track", required=True, help="built-in track name or path of a .yaml track")
    p.add_argument("--out", required=True, type=Path, help="output directory")
    p.add_argument("--twr", type=float, default=None, help="thrust-to-weight ratio (default: the track's)")
    p.add_argument("--tol", type=float, default=0.3, help="time-optimal: gate tolerance (m)")
    p.add_argument("--gate-mode", choices=["tolerance", "opening"], default="tolerance")
    p.add_argument("--margin", type=float, default=0.3, help="time-optimal 'opening' mode: margin (m)")
    p.add_argument("--nodes-per-m", type=float, default=1 / 0.3, help="time-optimal: nodes per metre")
    p.add_argument("--max-body-rate", type=float, default=None, help="rad/s bound on each body rate")
    p.add_argument("--seed", type=int, default=0, help="recorded only: both planners are deterministic")
    p.set_defaults(func=run_plan)
    return p


def run_plan(args: argparse.Namespace) -> dict[str, Any]:
    """Plan, re-simulate open loop, write trajectory.csv, summary.json, trajectory.png."""
    from droneracing.planning.minsnap import MinSnapConfig, plan_min_snap
    from droneracing.planning.timeopt import TimeOptConfig, plan_time_optimal
    from droneracing.planning.trajectory import attach_resim

    try:
        track, meta = get_track(args.track)
    except TrackError as err:
        raise SystemExit(f"droneracing plan: {err}") from None
    twr = args.twr if args.twr is not None else float(meta.get("thrust_to_weight", 3.3))
    if not twr > 1.0:
        raise SystemExit(f"droneracing plan: --twr must exceed 1 (hover), got {twr}")
    if args.tol <= 0 or args.nodes_per_m <= 0:
        raise SystemExit("droneracing plan: --tol and --nodes-per-m must be positive")
    params = paper_quad(twr)
    if args.method == "time-optimal":
        cfg: Any = TimeOptConfig(gate_mode=args.gate_mode, tol=args.tol, margin=args.margin,
                                 nodes_per_m=args.nodes_per_m, max_body_rate=args.max_body_rate)
        try:
            plan = plan_time_optimal(track, params, cfg)
        except ValueError as err:
            raise SystemExit(f"droneracing plan: {err}") from None
    else:
        cfg = MinSnapConfig(max_body_rate=args.max_body_rate)
        try:
            plan = plan_min_snap(track, params, cfg)
        except ValueError as err:
            raise SystemExit(f"droneracing plan: {err}") from None
    attach_resim(params, track, plan)
    name = str(meta.get("name", Path(args.track).stem))
    config = {"planner": dataclasses.asdict(cfg), "thrust_to_weight": twr, "mass_kg": float(params.mass),
              "track_arg": args.track}
    summary = summarize(plan, track, name, config, args.seed)
    out = Path(args.out)
    write_trajectory_csv(out / "trajectory.csv", plan)
    write_summary(out / "summary.json", summary)
    plot_trajectory(out / "trajectory.png", plan, track, f"{name} {plan.method}: lap {plan.lap_time:.2f} s")
    print(f"{name} {plan.method}: lap {plan.lap_time:.3f} s, {plan.solver_status}, {plan.iterations} it, "
          f"{plan.compute_time_s:.1f} s, max gate error {plan.max_gate_error:.3f} m -> {out}")
    return summary


def add_compare_parser(subparsers: Any) -> argparse.ArgumentParser:
    """``droneracing compare DIR... [--out DIR]``: the paper's Table I from run summaries."""
    p = subparsers.add_parser("compare", help="table of lap times (paper Table I) from run directories")
    p.add_argument("runs", nargs="+", type=Path, help="directories holding summary.json")
    p.add_argument("--out", type=Path, default=None, help="where to write comparison.md/.json/.png")
    p.set_defaults(func=run_compare)
    return p


def load_summaries(dirs: list[Path]) -> list[dict[str, Any]]:
    """summary.json of each directory, with its 'dir'."""
    out = []
    for d in dirs:
        path = Path(d) / "summary.json"
        try:
            s = json.loads(path.read_text())
        except FileNotFoundError:
            raise SystemExit(f"droneracing compare: {path} does not exist") from None
        except json.JSONDecodeError as err:
            raise SystemExit(f"droneracing compare: {path} is not valid JSON: {err}") from None
        missing = [k for k in ("track", "method", "lap_time_s") if k not in s]
        if missing:
            raise SystemExit(f"droneracing compare: {path} lacks field(s) {', '.join(missing)}")
        out.append({**s, "dir": str(d)})
    return out


def comparison_table(summaries: list[dict[str, Any]]) -> dict[str, Any]:
    """{track: {method: {lap_time_s, ratio, paper_s, paper_ratio, crashed}}}; best lap per cell."""
    table: dict[str, dict[str, Any]] = {}
    for s in summaries:
        if s.get("crashed"):
            lap = None
        else:
            lap = float(s["lap_time_s"])
        cell = table.setdefault(s["track"], {}).get(s["method"])
        if cell is None or (lap is not None and (cell["lap_time_s"] is None or lap < cell["lap_time_s"])):
            table[s["track"]][s["method"]] = {"lap_time_s": lap, "dir": s["dir"], "crashed": bool(s.get("crashed"))}
    for track, cells in table.items():
        ref = cells.get("time-optimal", {}).get("lap_time_s")
        paper_ref = PAPER_TABLE["time-optimal"].get(track)
        for method, cell in cells.items():
            paper = PAPER_TABLE.get(method, {}).get(track)
            cell["ratio"] = cell["lap_time_s"] / ref if ref and cell["lap_time_s"] else None
            cell["paper_s"] = paper
            cell["paper_ratio"] = paper / paper_ref if paper and paper_ref else None
    return table


def to_markdown(table: dict[str, Any]) -> str:
    """Table I layout: one row per method, per track 'ours (ratio) | paper (ratio)'."""
    tracks = sorted(table)
    methods = [m for m in METHOD_ORDER if any(m in table[t] for t in tracks)]
    methods += sorted({m for t in tracks for m in table[t]} - set(methods))
    fmt = lambda v, r: "-" if v is None else (f"{v:.2f}" + (f" ({r:.3f})" if r else ""))
    head = "| method | " + " | ".join(f"{t} ours | {t} paper" for t in tracks) + " |"
    lines = [head, "|" + "---|" * (1 + 2 * len(tracks))]
    for m in methods:
        cells = []
        for t in tracks:
            c = table[t].get(m)
            cells.append("crashed" if c and c["crashed"] else fmt(c and c["lap_time_s"], c and c["ratio"]))
            paper = PAPER_TABLE.get(m, {}).get(t)
            pr = paper / PAPER_TABLE["time-optimal"][t] if paper and t in PAPER_TABLE["time-optimal"] else None
            cells.append(fmt(paper, pr))
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n\nLap time in s; in brackets the ratio to time-optimal on the same track.\n"


def plot_overlay(path: Path, summaries: list[dict[str, Any]]) -> None:
    """Top views, one panel per track, every run's trajectory.csv overlaid."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tracks = sorted({s["track"] for s in summaries})
    fig, axes = plt.subplots(1, len(tracks), figsize=(6 * len(tracks), 5.5), squeeze=False)
    for ax, track in zip(axes[0], tracks):
        for s in summaries:
            csv = Path(s["dir"]) / "trajectory.csv"
            if s["track"] != track or not csv.exists():
                continue
            d = read_trajectory_csv(csv)
            ax.plot(d["px"], d["py"], lw=1.2, label=f"{s['method']} {float(s['lap_time_s']):.2f} s")
        try:
            gates = np.asarray(get_track(track)[0].pos)
            ax.plot(gates[:, 0], gates[:, 1], "rs", ms=6, label="gates")
        except TrackError:
            pass
        ax.set_title(track); ax.set_aspect("equal"); ax.legend(fontsize=8)
    save_figure(fig, path)
    plt.close(fig)


def run_compare(args: argparse.Namespace) -> dict[str, Any]:
    """Print and (with --out) save comparison.md, comparison.json and comparison.png."""
    summaries = load_summaries(args.runs)
    table = comparison_table(summaries)
    md = to_markdown(table)
    print(md)
    if args.out is not None:
        out = Path(args.out)
        atomic_write_bytes(out / "comparison.md", md.encode())
        atomic_write_bytes(out / "comparison.json", (json.dumps(table, indent=2) + "\n").encode())
        plot_overlay(out / "comparison.png", summaries)
    return table
