"""CLI subcommands ``plan`` and ``compare`` (wired into droneracing.cli by its owner)."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from droneracing.dynamics import paper_quad
from droneracing.io import atomic_write_text, read_summary, read_trajectory_csv, write_json, write_trajectory_csv
from droneracing.plotting import plot_trajectory, save_figure
from droneracing.track import TrackError, get_track
from droneracing.validation import SEED, InputError, Rule, at_least, check, option, positive

# Table I of the paper, lap time (s).
PAPER_TABLE = {"min-snap": {"alphapilot": 12.23, "split_s": 15.13, "airsim": 23.82},
               "time-optimal": {"alphapilot": 8.06, "split_s": 6.18, "airsim": 11.40},
               "ppo": {"alphapilot": 8.14, "split_s": 6.50, "airsim": 11.82}}
METHOD_ORDER = ["min-snap", "min-snap (tracked)", "time-optimal", "time-optimal (tracked)", "ppo"]


def add_plan_parser(subparsers: Any) -> argparse.ArgumentParser:
    """``droneracing plan --method time-optimal|min-snap --track NAME --out DIR``."""
    p = subparsers.add_parser("plan", help="plan a baseline trajectory (time-optimal or min-snap) and fly it")
    p.add_argument("--method", choices=["time-optimal", "min-snap"], required=True)
    p.add_argument("--track", required=True, help="built-in track name or path of a .yaml track")
    p.add_argument("--out", required=True, type=Path, help="output directory")
    p.add_argument("--twr", type=float, default=None, help="thrust-to-weight ratio (default: the track's)")
    p.add_argument("--tol", type=float, default=0.3, help="time-optimal: gate tolerance (m)")
    p.add_argument("--gate-mode", choices=["body", "disc", "tolerance", "opening"], default="body",
                   help="time-optimal: 'body' the judge's rule, the body clear of every frame (default); 'disc' "
                        "on the gate plane within --tol; 'tolerance' CPC's sphere at the node; 'opening' inside "
                        "the square with --margin")
    p.add_argument("--margin", type=float, default=0.3, help="time-optimal 'opening' mode: margin (m)")
    p.add_argument("--nodes-per-m", type=float, default=1 / 0.3, help="time-optimal: nodes per metre")
    p.add_argument("--max-body-rate", type=float, default=None, help="rad/s bound on each body rate")
    p.add_argument("--track-margin", type=float, default=0.15,
                   help="fraction of rotor thrust kept for feedback: the tracked reference is planned with "
                        "thrust_max x (1 - margin) and flown on the full quadrotor (0: fly the plan itself)")
    p.add_argument("--track-clearance", type=float, default=0.1,
                   help="time-optimal 'body' mode: distance (m) the tracked reference keeps between the body and "
                        "frames or ground, room for tracking error (the plan itself keeps none)")
    p.add_argument("--laps", type=int, default=4, help="laps flown closed loop from the start at rest")
    p.add_argument("--bounds-margin", type=float, default=10.0,
                   help="environment: crash beyond this margin (m) around the gates' box; planned paths swing "
                        "wider than the gates' box")
    p.add_argument("--seed", type=int, default=0, help="recorded only: planners and evaluation are deterministic")
    p.set_defaults(func=run_plan)
    return p


def _plan(method: str, track: Any, params: Any, cfg: Any, like: Any = None) -> Any:
    """Plan with ``cfg``; ``like``: a plan of the same method to re-time (min-snap) for new bounds."""
    from droneracing.planning.minsnap import plan_min_snap
    from droneracing.planning.timeopt import plan_time_optimal
    if method == "time-optimal":
        return plan_time_optimal(track, params, cfg)
    return plan_min_snap(track, params, cfg, warm=like)


def run_plan(args: argparse.Namespace) -> int:
    """``droneracing plan``: see :func:`plan_and_fly`; exit code 0."""
    plan_and_fly(args)
    return 0


def plan_and_fly(args: argparse.Namespace) -> dict[str, Any]:
    """Plan, re-simulate open loop, fly closed loop in the environment, write the result files.

    trajectory.csv / .png: the plan; tracked_trajectory.csv / .png: the closed-loop flight;
    summary.json: planned figures (``lap_time_s`` is the planned lap) and ``tracked_*`` ones.
    """
    from droneracing.env import EnvConfig
    from droneracing.evaluate import summarize
    from droneracing.planning.io import plan_summary, tracked_fields
    from droneracing.planning.minsnap import MinSnapConfig
    from droneracing.planning.timeopt import TimeOptConfig, from_rest_track
    from droneracing.planning.tracking import fly, reduce_thrust
    from droneracing.planning.trajectory import attach_resim

    track, meta = get_track(args.track)
    twr = args.twr if args.twr is not None else float(meta.get("thrust_to_weight", 3.3))
    check(twr, Rule(float, lo=1, lo_open=True), "option --twr (the quadrotor must hover)")
    for name in ("tol", "nodes_per_m", "bounds_margin"):
        check(getattr(args, name), positive(), option(name))
    check(args.margin, at_least(0, float), option("margin"))
    check(args.track_clearance, at_least(0, float), option("track_clearance"))
    check(args.laps, at_least(1), option("laps"))
    check(args.seed, SEED, option("seed"))
    if args.max_body_rate is not None:
        check(args.max_body_rate, positive(), option("max_body_rate"))
    check(args.track_margin, Rule(float, lo=0, hi=1 - 1 / twr, hi_open=True), f"{option('track_margin')} (hover)")
    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise InputError(f"{args.out}: exists and is not a directory (the output directory)")
    params = paper_quad(twr)
    if args.method == "time-optimal":
        cfg: Any = TimeOptConfig(gate_mode=args.gate_mode, tol=args.tol, margin=args.margin,
                                 nodes_per_m=args.nodes_per_m, max_body_rate=args.max_body_rate)
    else:
        cfg = MinSnapConfig(max_body_rate=args.max_body_rate)
    plan = _plan(args.method, track, params, cfg)
    attach_resim(params, track, plan)
    rest = _plan(args.method, from_rest_track(track), params, cfg) if track.closed else plan
    ref_params = reduce_thrust(params, args.track_margin)
    ref_cfg = dataclasses.replace(cfg, clearance=args.track_clearance) if args.method == "time-optimal" else cfg
    ref_plan = plan if args.track_margin == 0 and ref_cfg == cfg else _plan(args.method, track, ref_params, ref_cfg,
                                                                           like=plan)
    env_cfg = EnvConfig(bounds_margin=args.bounds_margin)
    rollout = fly(ref_plan, track, params, args.laps, env_cfg, reference_params=ref_params)
    name = str(meta.get("name", Path(args.track).stem))
    config = {"planner": dataclasses.asdict(cfg), "thrust_to_weight": twr, "mass_kg": float(params.mass),
              "track_arg": args.track, "track_margin": args.track_margin, "laps": args.laps,
              "track_clearance": args.track_clearance, "body_radius_m": float(params.radius),
              "frame": {"width_m": track.frame_width, "depth_m": track.frame_depth},
              "env": dataclasses.asdict(env_cfg), "controller": "SE(3) (droneracing.control.se3), default gains"}
    summary = {**plan_summary(plan, track, name, config, args.seed, float(params.radius)),
               **tracked_fields(summarize(rollout, args.laps)),
               "from_rest_s": rest.lap_time, "flying_lap_s": plan.lap_time,
               "from_rest_solver_status": rest.solver_status,
               "tracked_reference_lap_time_s": ref_plan.lap_time,
               "tracked_reference_compute_time_s": 0.0 if ref_plan is plan else ref_plan.compute_time_s}
    out = Path(args.out)
    write_trajectory_csv(out / "trajectory.csv", plan.times, plan.states, plan.thrusts)
    write_trajectory_csv(out / "tracked_trajectory.csv", rollout.t, rollout.states, rollout.thrusts)
    write_json(out / "summary.json", summary)
    plot_trajectory(track, plan.states[:, :3], plan.states[:, 7:10], out / "trajectory.png",
                    f"{name} {plan.method}: planned lap {plan.lap_time:.2f} s")
    plot_trajectory(track, rollout.states[:, :3], rollout.states[:, 7:10], out / "tracked_trajectory.png",
                    f"{name} {plan.method}, SE(3) tracking: {_lap_text(summary, 'tracked_')}")
    print(f"{name} {plan.method}: planned lap {plan.lap_time:.3f} s, {plan.solver_status}, {plan.iterations} it, "
          f"{plan.compute_time_s:.1f} s, max gate error {plan.max_gate_error:.3f} m; tracked (margin "
          f"{args.track_margin:g}, reference lap {ref_plan.lap_time:.3f} s): {_lap_text(summary, 'tracked_')} -> {out}")
    return summary


def _lap_text(summary: dict[str, Any], prefix: str = "") -> str:
    if summary[prefix + "crashed"]:
        return f"crashed after {summary[prefix + 'gates_passed']} gates"
    lap = summary[prefix + "lap_time_s"]
    return "no complete lap" if lap is None else f"lap {lap:.3f} s"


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
    """A track given as a file path (RL runs record the argument) is named by its file's stem."""
    return Path(track).stem if track.endswith((".yaml", ".yml")) else track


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
                table[s["track"]][row] = {"lap_time_s": lap, "dir": s["dir"], "crashed": crashed}
    for track, cells in table.items():
        ref = cells.get("time-optimal", {}).get("lap_time_s")
        paper_ref = PAPER_TABLE["time-optimal"].get(track)
        for row, cell in cells.items():
            paper = PAPER_TABLE.get(row, {}).get(track)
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
            cells.append("-" if c is None else "crashed" if c["crashed"] else "no lap" if c["lap_time_s"] is None
                         else fmt(c["lap_time_s"], c["ratio"]))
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
            ax.plot(d["px"], d["py"], lw=1.2, label=f"{s['method']}: {_lap_text(s)}")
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
