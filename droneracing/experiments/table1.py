"""``droneracing reproduce table1``: min-snap, time-optimal and PPO on the paper's three tracks.

PPO is trained ``--seeds`` times per track (3) to its step budget (135 M / 227 M steps and the
recipe's 370.6 M on AirSim; ``--minutes`` trains wall-clock minutes instead), each run
flown 4 laps from the start at rest; the table gives the median, best and worst flying lap over the
seeds against the time-optimal lap (a seed that crashes or does not fly every lap counts as the
slowest), each seed's run with its command and the commit it was trained on.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from droneracing.baselines.flown import PlanRequest, plan_and_fly
from droneracing.core.files import atomic_write_text, read_summary
from droneracing.core.validation import InputError
from droneracing.experiments.table_runs import (
    RACE_LAPS,
    TableSpec,
    has_policy,
    over_seeds,
    raced_run,
    run_command,
    seed_run,
    train_run,
    trained_figures,
    trained_on,
    write_table,
)

PAPER_TABLE1 = {"min-snap": {"alphapilot": 12.23, "split_s": 15.13, "airsim": 23.82},
                "time-optimal": {"alphapilot": 8.06, "split_s": 6.18, "airsim": 11.40},
                "ppo": {"alphapilot": 8.14, "split_s": 6.50, "airsim": 11.82}}
"""Method -> track -> lap time (s) of the paper's Table I."""
TABLE1_TRACKS = {"split_s": (135_004_160, 1.05), "alphapilot": (227_409_920, 1.03), "airsim": (None, 1.05)}
"""Track -> (training steps per seed, None: the recipe's total_steps; the ratio to the time-optimal lap
the median seed must reach). The README's budgets; ``--minutes`` overrides them with wall-clock time."""
TABLE1_LAPS = RACE_LAPS
"""Laps of each PPO race, from the start at rest."""


def _plans(out: Path, track: str) -> dict:
    """The summaries of the min-snap and time-optimal plans of a track (``droneracing plan`` with its
    defaults), planned once into out/plans/<track>_<method>."""
    found = {}
    for method in ("min-snap", "time-optimal"):
        where = out / "plans" / f"{track}_{method}"
        if not (where / "summary.json").exists():
            plan_and_fly(PlanRequest(method=method, track=track, out=where))
        s = read_summary(where / "summary.json")
        lap = s.get("lap_time_s")
        if s.get("solver_status") not in PLANNED or not isinstance(lap, (int, float)) or not lap > 0:
            raise InputError(f"{where / 'summary.json'}: the {method} plan of {track} did not converge (solver status "
                             f"{s.get('solver_status')!r}, lap {lap!r}); see `droneracing plan --help`")
        found[method] = s
    return found


PLANNED = ("ok", "Solve_Succeeded", "Solved_To_Acceptable_Level")
"""Solver statuses of a converged plan (min-snap's own, IPOPT's)."""


def seed_stats(ratios: list[float | None]) -> dict:
    """Median, best and worst ratio to time-optimal over seeds; None stands for a seed without a
    crash-free race of every lap and counts as worse than any ratio (a median of None: most failed)."""
    spread = over_seeds(ratios)
    return {"seeds": len(ratios), "crash_free": sum(r is not None for r in ratios), "median_ratio": spread["median"],
            "best_ratio": spread["best"], "worst_ratio": spread["worst"]}


def raced_figures(s: dict, optimal: float, from_rest: float | None) -> dict:
    """A PPO race's figures against the time-optimal plan's: the flying lap (laps 2..K) against the
    periodic lap, the lap from rest against the plan from rest; ratios only for a crash-free race of
    every lap."""
    laps = s.get("lap_times_s") or []
    ok = not s["crashed"] and len(laps) >= TABLE1_LAPS and s["lap_time_s"] is not None
    rest = s.get("from_rest_s")
    return {"lap_time_s": s["lap_time_s"], "lap_times_s": laps, "crashed": bool(s["crashed"]), "from_rest_s": rest,
            "crash_free_race": ok, "ratio_to_time_optimal": s["lap_time_s"] / optimal if ok else None,
            "from_rest_ratio": rest / from_rest if ok and rest and from_rest else None,
            "min_clearance_m": s.get("min_clearance_m"), "policy_file": s.get("policy_file")}


def table1(spec: TableSpec, tracks: list[str]) -> dict:
    """Plan both baselines on each track, train (``spec.train``: within the track's budget unless
    ``spec.minutes``) and race the PPO runs of the spec's seeds per track, the kept and the last policy
    of each; write table1.md and table1.json."""
    per_track, runs_rows = {}, []
    for track in tracks:
        steps, target = TABLE1_TRACKS[track]
        budget = spec.minutes
        plans = _plans(spec.out, track)
        optimal = plans["time-optimal"]["lap_time_s"]  # the periodic flying lap, planned under the judge's rule
        from_rest = plans["time-optimal"].get("from_rest_s")
        ratios, last_ratios = [], []
        for k in spec.keys:
            run = seed_run(spec.runs, track, k)
            options = {"track": track}
            if spec.train:
                train_run(run, options, budget, k, spec.quiet, spec.config, steps)
            row = {"track": track, "seed": k, "run": str(run),
                   "command": run_command(run, options, budget, k, spec.config, steps), "trained": has_policy(run)}
            if row["trained"]:
                row.update({**raced_figures(raced_run(run, "best"), optimal, from_rest),
                            **{f"last_{k}": v for k, v in raced_figures(raced_run(run, "last"), optimal,
                                                                          from_rest).items()},
                            "git": trained_on(run), **trained_figures(run)})
            last_ratios.append(row.get("last_ratio_to_time_optimal"))
            ratios.append(row.get("ratio_to_time_optimal"))  # an untrained seed counts as failed
            runs_rows.append(row)
        stats = seed_stats(ratios)
        met = (stats["seeds"] == spec.seeds and stats["crash_free"] == spec.seeds and stats["median_ratio"] is not None
               and stats["median_ratio"] <= target)
        last = seed_stats(last_ratios)
        per_track[track] = {"minutes": budget, "steps": steps, "target_ratio": target, "met": met, **stats,
                            "last": {**last, "median_lap_s": None if last["median_ratio"] is None
                                     else last["median_ratio"] * optimal},
                            "median_lap_s": None if stats["median_ratio"] is None else stats["median_ratio"] * optimal,
                            "time_optimal_s": optimal, "min_snap_s": plans["min-snap"]["lap_time_s"],
                            "time_optimal_from_rest_s": from_rest,
                            "time_optimal_tracked_from_rest_s": plans["time-optimal"].get("tracked_from_rest_s"),
                            "time_optimal_tracked_crashed": plans["time-optimal"].get("tracked_crashed"),
                            "min_snap_tracked_crashed": plans["min-snap"].get("tracked_crashed"),
                            "time_optimal_tracked_s": plans["time-optimal"].get("tracked_lap_time_s"),
                            "min_snap_tracked_s": plans["min-snap"].get("tracked_lap_time_s"),
                            "paper": {m: PAPER_TABLE1[m][track] for m in ("min-snap", "time-optimal", "ppo")}}
    data = {"table": "I", "laps": TABLE1_LAPS, "tracks": per_track, "runs": runs_rows, **spec.provenance(tracks=tracks)}
    write_table(spec.out, "table1", data, table1_lines(data))
    atomic_write_text(spec.out / "table1_readme.md", readme_table(data))
    return data


TRACK_TITLES = {"split_s": "Split-S", "alphapilot": "AlphaPilot", "airsim": "AirSim"}


def readme_table(data: dict) -> str:
    """The README's Table I, from a table1.json: per track the time-optimal plan (flying lap and from
    rest), both baselines flown by the judge, PPO's median kept and last policy, and the ratios."""
    def s(v, fmt="{:.2f}"):
        return "-" if v is None else fmt.format(v)
    lines = ["| track | time-optimal plan: flying / from rest | flown: time-opt / min-snap | PPO kept: flying "
             "(x time-opt; paper) | seeds (kept) | PPO last: flying (x) | PPO from rest (x) |",
             "|---|---|---|---|---|---|---|"]
    for name, t in data["tracks"].items():
        opt = t["time_optimal_s"]
        flown = [("crashed" if t.get(f"{k}_tracked_crashed") else s(t.get(f"{k}_tracked_s")))
                 for k in ("time_optimal", "min_snap")]
        runs = [r for r in data["runs"] if r["track"] == name]
        seeds = " / ".join("crash" if r.get("ratio_to_time_optimal") is None else s(r["lap_time_s"]) for r in runs)
        rest = [r.get("from_rest_ratio") for r in runs if r.get("from_rest_ratio") is not None]
        paper = t["paper"]["ppo"] / t["paper"]["time-optimal"]
        last = t.get("last", {})
        lines.append(
            f"| {TRACK_TITLES.get(name, name)} | **{opt:.3f}** / {s(t.get('time_optimal_from_rest_s'), '{:.3f}')} s | "
            f"{flown[0]} / {flown[1]} s | **{s(t['median_lap_s'])}** ({s(t['median_ratio'], '{:.3f}')}, worst "
            f"{s(t['worst_ratio'], '{:.3f}')}; {paper:.3f}) | {seeds}, {t['crash_free']} of {t['seeds']} crash-free | "
            f"{s(last.get('median_lap_s'))} ({s(last.get('median_ratio'), '{:.3f}')}) | "
            f"{s(float(np.median(rest)) if rest else None, '{:.3f}')} |")
    return "\n".join(lines) + "\n"


def table1_lines(data: dict) -> list[str]:
    """The markdown of Table I: the paper's layout, then the seeds' figures and the runs."""
    tracks = data["tracks"]
    def cell(lap, opt):
        return "-" if lap is None else f"{lap:.2f} ({lap / opt:.3f})"
    lines = ["# Table I: lap times on the paper's tracks", "",
             f"Lap time (s), in brackets the ratio to the time-optimal lap on the same track. PPO: the median over "
             f"seeds of the mean flying lap of {data['laps']} laps from the start at rest (a seed that crashes or does "
             "not fly every lap counts as the slowest).", "",
             "| method | " + " | ".join(f"{t} ours | {t} paper" for t in tracks) + " |",
             "|---|" + "---|---|" * len(tracks)]
    for method, ours in (("min-snap", "min_snap_s"), ("time-optimal", "time_optimal_s"), ("ppo", "median_lap_s")):
        cells = []
        for t in tracks.values():
            paper = t["paper"][method]
            cells += [cell(t[ours], t["time_optimal_s"]), f"{paper:.2f} ({paper / t['paper']['time-optimal']:.3f})"]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    cells = []
    for t in tracks.values():
        cells += [cell(t.get("last", {}).get("median_lap_s"), t["time_optimal_s"]), "-"]
    lines.append("| ppo, last policy | " + " | ".join(cells) + " |")
    def ratio(r):
        return "-" if r is None else f"{r:.3f}"
    def flown(t, method):
        key = "time_optimal" if method == "time-optimal" else "min_snap"
        return "crashed" if t.get(f"{key}_tracked_crashed") else cell(t.get(f"{key}_tracked_s"), t["time_optimal_s"])
    lines += ["", "Every lap is judged by one evaluator (the body against the frames, the same start at rest): the "
              "time-optimal plan is the limit under that rule, and each plan is also flown through the judge by the "
              "SE(3) tracker (a flight the judge rejects shows as crashed).", "",
              "| track | time-optimal planned: flying lap / from rest (s) | flown: time-optimal | flown: min-snap |",
              "|---|---|---|---|"]
    for name, t in tracks.items():
        rest = t.get("time_optimal_from_rest_s")
        lines.append(f"| {name} | {t['time_optimal_s']:.3f} / {'-' if rest is None else f'{rest:.3f}'} | "
                     f"{flown(t, 'time-optimal')} | {flown(t, 'min-snap')} |")
    def budget(t):
        return f"{t['minutes']:g} min" if t.get("minutes") else (f"{t['steps'] / 1e6:.1f} M steps" if t.get("steps")
                                                                else "the recipe's steps")
    lines += ["", "| track | budget | seeds crash-free | median | best | worst | target | met |",
              "|---|---|---|---|---|---|---|---|"]
    for name, t in tracks.items():
        lines.append(f"| {name} | {budget(t)} | {t['crash_free']} of {t['seeds']} | {ratio(t['median_ratio'])} | "
                     f"{ratio(t['best_ratio'])} | {ratio(t['worst_ratio'])} | {t['target_ratio']} | "
                     f"{'yes' if t['met'] else 'no'} |")
    lines += ["", "| track | seed | trained (min, M steps) | laps (s) | x time-optimal | commit | command |",
              "|---|---|---|---|---|---|---|"]
    for r in data["runs"]:
        if not r["trained"]:
            lines.append(f"| {r['track']} | {r['seed']} | not trained | | | | `{r['command']}` |")
            continue
        laps = ", ".join(f"{x:.2f}" for x in r["lap_times_s"]) + (" (crashed)" if r["crashed"] else "")
        steps = f"{r['train_steps'] / 1e6:.0f}" if r["train_steps"] else "-"
        commit = ((r.get("git") or {}).get("commit") or "")[:7]
        lines.append(f"| {r['track']} | {r['seed']} | {r['train_minutes']:g}, {steps} | {laps or '-'} | "
                     f"{ratio(r['ratio_to_time_optimal'])} | {commit} | `{r['command']}` |")
    return lines
