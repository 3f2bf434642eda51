"""``droneracing reproduce table1|table2|table3|table4|table5``: the paper's tables, our figures beside its own.

Each table is a set of training runs (one directory each under ``--runs``), evaluated on many
unseen tracks. ``--train`` trains the runs that are missing or unfinished (resuming them): within
``--minutes`` each where given (Tables I and III have default budgets), else each to its config's
``total_steps`` (Tables II, IV and V: the step budget of ``--randomize-gates``' recipe, so that the
runs are those of the documented figures whatever the machine's speed); without ``--train`` the
existing runs are evaluated as they are. The table is written
as markdown and JSON, each row with the command that made its run.

* Table I: min-snap, time-optimal and PPO on the three built-in tracks; PPO trained ``--seeds``
  times per track (3) within its budget (20 / 30 / 45 minutes), each run flown 4 laps from the
  start at rest; the median, best and worst flying lap over the seeds against the time-optimal lap.
* Table II: AlphaPilot trained with gate randomization at level 1 (and, for the nominal-lap cost,
  without), raced on ``--samples`` perturbed tracks at levels 0, 0.5, 0.75 and 1.
* Table III: the universal policy on random tracks with the safety reward and the curriculum, and
  the two ablations (no safety reward with and without the curriculum), raced on ``--samples``
  unseen random courses of full complexity.
* Tables IV and V: the ablations of observed gates and of the safety threshold, AlphaPilot with
  gate randomization (:mod:`droneracing.ablations`); their runs share Table II's directory.
"""

from __future__ import annotations

import argparse
import json
import shlex
from pathlib import Path

from droneracing.io import atomic_write_text, provenance, write_json
from droneracing.validation import SEED, InputError, at_least, check, positive

PAPER_TABLE2 = {0.0: (8.32, 0), 0.5: (8.43, 0), 0.75: (8.55, 2), 1.0: (8.73, 25)}
"""Gate randomization level -> (mean lap time s, crashes per 1000) of the paper's Table II."""
PAPER_TABLE2_NOMINAL_COST = 2.21
"""% by which the randomization-trained policy's nominal lap is slower (the paper's)."""
PAPER_TABLE3 = {"safety_curriculum": 26, "curriculum": 47, "plain": 71}
"""Configuration -> crashes per 1000 random tracks of the paper's Table III."""

SAFETY = {"safety": 0.1}
"""The safety reward of Table III's first row (weight a; d_max is PPOConfig's)."""

TABLE3_RUNS = {
    "safety_curriculum": ("yes", "yes", ["--random-tracks", "--curriculum", "--safety", str(SAFETY["safety"])]),
    "curriculum": ("no", "yes", ["--random-tracks", "--curriculum", "--safety", "0"]),
    "plain": ("no", "no", ["--random-tracks", "--curriculum", "false", "--safety", "0"]),
}
"""Run name -> (safety reward, curriculum, train options) of Table III."""
TABLE2_RUNS = {"randomized": ["--track", "alphapilot", "--randomize-gates", "1.0", "--curriculum"],
               "nominal": ["--track", "alphapilot"]}
"""Run name -> train options of Table II (the randomized run with ``recipe.RANDOMIZED_GATES_SETTINGS``)."""


def run_command(run: Path, options: list[str], minutes: float | None, seed: int, config: str | None = None) -> str:
    """The commands that trained the run (config.json's ``commands``, joined by '; '), else the one
    ``--train`` would run."""
    try:
        made = json.loads((run / "config.json").read_text()).get("commands")
    except (OSError, ValueError, AttributeError):
        made = None
    if made:
        return "; ".join(made)
    budget = [] if minutes is None else ["--minutes", f"{minutes:g}"]
    return shlex.join(["droneracing", "train", "--out", str(run), *budget, "--seed", str(seed),
                       "--no-evaluate", *(["--config", config] if config else []), *options])


def train_run(run: Path, options: list[str], minutes: float | None, seed: int, quiet: bool, config: str | None) -> None:
    """Train (or resume) one run until it has spent ``minutes``, or (None) its config's total_steps."""
    from droneracing.cli import build_parser
    from droneracing.ppo import checkpoint as ckpt
    from droneracing.ppo.commands import cmd_train
    meta = ckpt.load_meta(run) if has_policy(run) else {}
    if minutes is None:
        budget = []
        if meta and meta.get("steps", 0) >= ckpt.load_config(run)[0].total_steps:
            return
    else:
        done = meta.get("wall_s", 0.0)
        if done >= 60 * minutes - 1:
            return
        budget = ["--minutes", f"{minutes - done / 60:g}"]
    argv = ["train", "--out", str(run), *budget, "--seed", str(seed), "--no-evaluate",
            *(["--resume"] if has_policy(run) else []), *(["--config", config] if config else []),
            *options, *(["--quiet"] if quiet else [])]
    args = build_parser().parse_args(argv)
    args.argv = argv
    cmd_train(args)  # Ctrl-C raises KeyboardInterrupt through here: the table waits for a rerun


def has_policy(run: Path) -> bool:
    """Whether a run has a checkpoint (a run killed before its first one has only config.json)."""
    from droneracing.ppo import checkpoint as ckpt
    return (run / ckpt.CHECKPOINT).exists()


def need_run(run: Path) -> None:
    if not has_policy(run):
        raise InputError(f"{run}: no trained run there; give --train to train it (or --runs DIR where the runs are)")


def trained_figures(run: Path) -> dict:
    from droneracing.ppo import checkpoint as ckpt
    meta = ckpt.load_meta(run) if has_policy(run) else {}
    return {"train_steps": meta.get("steps"), "train_minutes": round(meta.get("wall_s", 0.0) / 60, 2),
            "best_found_at_steps": meta.get("best_steps")}


OPTIMAL_COURSES = 20
"""Test courses of Table III that the time-optimal planner also flies (the mean-lap comparison)."""


def optimal_course_times(out: Path, seed: int, samples: int, n: int, twr: float, gates: int, size: float) -> list:
    """Time-optimal times (s, from rest through every gate) of the first ``n`` of the ``samples`` random
    test courses of ``seed`` (those of ``evaluate --random-tracks samples --seed seed``), planned once
    and kept in out/time_optimal_courses.json (None where the planner did not converge)."""
    import jax
    import numpy as np

    from droneracing.dynamics import paper_quad
    from droneracing.multitrack import random_tracks
    from droneracing.planning.timeopt import plan_time_optimal
    from droneracing.track import unpad_track
    path = out / "time_optimal_courses.json"
    key = {"seed": seed, "samples": samples, "thrust_to_weight": round(twr, 4), "gates": gates, "gate_size": size}
    try:
        kept = json.loads(path.read_text()) if path.exists() else {}
    except (json.JSONDecodeError, UnicodeDecodeError):
        kept = {}  # written atomically, so only a hand-edited file gets here: planned again
    done = kept.get("courses", []) if all(kept.get(k) == v for k, v in key.items()) else []
    if len(done) < n:
        tracks = random_tracks(jax.random.PRNGKey(seed), samples, gates, 1.0, size)
        quad = paper_quad(twr)
        for i in range(len(done), n):
            track = unpad_track(jax.tree.map(lambda x, i=i: np.asarray(x[i]), tracks))
            plan = plan_time_optimal(track, quad)
            ok = bool(plan.extras["success"])
            done.append({"index": i, "time_s": plan.lap_time if ok else None, "status": plan.solver_status,
                         "compute_s": round(plan.compute_time_s, 2)})
            write_json(path, {**key, "courses": done, **provenance(seed)})  # kept as they come: resumable
    return [c["time_s"] for c in done[:n]]


def _ratio_to_optimal(races: list[dict], optimal: list) -> dict:
    """Mean of the policy's course time over the time-optimal one, on the courses both finished."""
    pairs = [(races[i]["lap_time_s"], t) for i, t in enumerate(optimal)
             if t and races[i]["success"] and races[i]["lap_time_s"]]
    if not pairs:
        return {"optimal_courses_flown": 0, "mean_ratio_to_time_optimal": None}
    return {"optimal_courses_flown": len(pairs), "mean_ratio_to_time_optimal": sum(a / b for a, b in pairs) / len(pairs),
            "mean_course_time_s_on_those": sum(a for a, _ in pairs) / len(pairs),
            "mean_time_optimal_s_on_those": sum(b for _, b in pairs) / len(pairs)}


def table3(runs: Path, out: Path, minutes: float, seed: int, samples: int, train: bool, quiet: bool,
           config: str | None = None, optimal: int = OPTIMAL_COURSES) -> dict:
    """Train (``train``) and evaluate the three runs of Table III; write table3.md and table3.json.
    The first ``optimal`` test courses are also planned time-optimally, for the ratio of course times."""
    from droneracing.ppo import checkpoint as ckpt
    rows = []
    for name, (safety, curriculum, options) in TABLE3_RUNS.items():
        run = runs / name
        if train:
            train_run(run, options, minutes, seed, quiet, config)
        elif not has_policy(run):  # a table of the runs there are; --train makes the others
            rows.append({"run": name, "safety_reward": safety, "curriculum": curriculum, "trained": False,
                         "paper_crashes_per_1000": PAPER_TABLE3[name],
                         "command": run_command(run, options, minutes, seed, config)})
            continue
        s = raced_many(run, out / f"eval_{name}", random_tracks=samples, seed=seed + 1)
        cfg = ckpt.load_config(run)[0]
        times = optimal_course_times(out, seed + 1, samples, min(optimal, samples), s["thrust_to_weight"],
                                     cfg.random_gates, float(cfg.gate_size or 1.6)) if optimal else []
        rows.append({"run": name, "safety_reward": safety, "curriculum": curriculum,
                     "crashes_per_1000": s["crashes_per_1000"], "success_rate": s["success_rate"],
                     "incomplete": s["incomplete"], "crash_kinds": s["crash_kinds"],
                     "mean_lap_time_s": s["mean_lap_time_s"], "trained": True, "paper_crashes_per_1000": PAPER_TABLE3[name],
                     **_ratio_to_optimal(s["races"], times),
                     **trained_figures(run), "command": run_command(run, options, minutes, seed, config)})
    data = {"table": "III", "test_tracks": samples, "test_seed": seed + 1, "rows": rows,
            **provenance(seed, {"minutes": minutes, "samples": samples, "safety": SAFETY})}
    lines = ["# Table III: universal policy on random tracks", "",
             f"{samples} unseen random courses of full complexity (seed {seed + 1}), each flown once from its start "
             "at rest. `incomplete`: neither crashed nor finished within the time limit.", "",
             f"`x time-optimal`: the policy's course time over the time-optimal planner's, mean over those of the first "
             f"{min(optimal, samples)} courses the policy finished (how many in brackets).", "",
             "| safety reward | curriculum | crashes / 1000 (ours) | paper | success | incomplete | mean course time (s) "
             "| x time-optimal | trained (min, M steps) |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if not r["trained"]:
            lines.append(f"| {r['safety_reward']} | {r['curriculum']} | not trained | {r['paper_crashes_per_1000']} "
                         "| | | | | |")
            continue
        lap = f"{r['mean_lap_time_s']:.2f}" if r["mean_lap_time_s"] else "-"
        steps = f"{r['train_steps'] / 1e6:.0f}" if r["train_steps"] else "-"
        ratio = (f"{r['mean_ratio_to_time_optimal']:.2f} ({r['optimal_courses_flown']})"
                 if r.get("mean_ratio_to_time_optimal") else "-")
        lines.append(f"| {r['safety_reward']} | {r['curriculum']} | {r['crashes_per_1000']:.0f} | "
                     f"{r['paper_crashes_per_1000']} | {100 * r['success_rate']:.1f}% | {r['incomplete']} | {lap} | "
                     f"{ratio} | {r['train_minutes']:g}, {steps} |")
    kinds = [f"- {r['safety_reward']} / {r['curriculum']}: " + (", ".join(f"{n} {k}" for k, n in r["crash_kinds"].items())
                                                                 or "none") for r in rows if r["trained"]]
    lines += ["", "Crashes by kind (safety reward / curriculum):", "", *kinds]
    lines += ["", "Commands:", ""] + [f"- `{r['command']}`" for r in rows]
    write_table(out, "table3", data, lines)
    return data


def table2(runs: Path, out: Path, minutes: float | None, seed: int, samples: int, train: bool, quiet: bool,
           config: str | None = None) -> dict:
    """Train (``train``) and evaluate the two runs of Table II; write table2.md and table2.json."""
    for name, options in TABLE2_RUNS.items():
        if train:
            train_run(runs / name, options, minutes, seed, quiet, config)
        need_run(runs / name)
    run = runs / "randomized"
    rows = []
    for level, (paper_lap, paper_crashes) in PAPER_TABLE2.items():
        s = raced_many(run, out / f"eval_randomized_level_{level:g}", randomize_gates=level, samples=samples,
                       seed=seed + 1)
        rows.append({"level": level, "mean_lap_time_s": s["mean_lap_time_s"], "crashes_per_1000": s["crashes_per_1000"],
                     "first_lap_crashes_per_1000": first_lap_per_1000(s),
                     "success_rate": s["success_rate"], "paper_mean_lap_time_s": paper_lap,
                     "paper_crashes_per_1000": paper_crashes})
    raced = {name: raced_run(runs / name) for name in TABLE2_RUNS}
    nominal = {name: None if s["crashed"] else s["lap_time_s"] for name, s in raced.items()}  # a crash has no lap
    cost = (100 * (nominal["randomized"] / nominal["nominal"] - 1)
            if nominal["randomized"] and nominal["nominal"] else None)
    data = {"table": "II", "samples": samples, "test_seed": seed + 1, "rows": rows, "nominal_lap_s": nominal,
            "nominal_cost_pct": cost, "paper_nominal_cost_pct": PAPER_TABLE2_NOMINAL_COST,
            "runs": {name: {**trained_figures(runs / name), "command": run_command(runs / name, o, minutes, seed, config)}
                     for name, o in TABLE2_RUNS.items()},
            **provenance(seed, {"minutes": minutes, "samples": samples})}
    lines = ["# Table II: gate randomization on AlphaPilot", "",
             f"{samples} perturbed tracks per level (seed {seed + 1}), 4 laps each from the start at rest.", "",
             "| level | mean lap (s), ours | paper | crashes / 1000, ours | of them in the first lap | paper |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lap = f"{r['mean_lap_time_s']:.2f}" if r["mean_lap_time_s"] else "-"
        lines.append(f"| {r['level']:g} | {lap} | {r['paper_mean_lap_time_s']} | {r['crashes_per_1000']:.0f} | "
                     f"{r['first_lap_crashes_per_1000']:.0f} | {r['paper_crashes_per_1000']} |")
    fmt = "-" if cost is None else f"{cost:+.2f}%"
    lines += ["", "The first-lap crashes are those before the first gate's second pass: the crashes a one-lap race "
              "from rest would have (the paper does not say how many laps its test races fly).",
              "", f"Nominal lap of the randomized policy against the nominal one: {fmt} (paper +2.21%); nominal laps "
              f"{nominal}.", "", "Commands:", ""] + [f"- `{v['command']}`" for v in data["runs"].values()]
    write_table(out, "table2", data, lines)
    return data


TABLE1_TRACKS = {"split_s": (20.0, 1.05), "alphapilot": (30.0, 1.03), "airsim": (45.0, 1.05)}
"""Track -> (training minutes per seed, the ratio to the time-optimal lap the median seed must reach)."""
TABLE1_LAPS = 4


def _plans(out: Path, track: str) -> dict:
    """The summaries of the min-snap and time-optimal plans of a track (``droneracing plan`` with its
    defaults), planned once into out/plans/<track>_<method>."""
    from droneracing.cli import build_parser
    from droneracing.io import read_summary
    from droneracing.planning.commands import plan_and_fly
    found = {}
    for method in ("min-snap", "time-optimal"):
        where = out / "plans" / f"{track}_{method}"
        if not (where / "summary.json").exists():
            plan_and_fly(build_parser().parse_args(["plan", "--method", method, "--track", track, "--out", str(where)]))
        s = read_summary(where / "summary.json")
        lap = s.get("lap_time_s")
        if s.get("solver_status") not in PLANNED or not isinstance(lap, (int, float)) or not lap > 0:
            raise InputError(f"{where / 'summary.json'}: the {method} plan of {track} did not converge (solver status "
                             f"{s.get('solver_status')!r}, lap {lap!r}); see `droneracing plan --help`")
        found[method] = s
    return found


PLANNED = ("ok", "Solve_Succeeded", "Solved_To_Acceptable_Level")
"""Solver statuses of a converged plan (min-snap's own, IPOPT's)."""


def raced_run(run: Path) -> dict:
    """The 4-lap evaluation of a run's best policy on its own track: its summary.json when it is of the
    run's last checkpoint, else evaluated again."""
    from droneracing.io import read_summary
    from droneracing.ppo import checkpoint as ckpt
    from droneracing.ppo.evaluation import evaluate_run
    steps = ckpt.load_meta(run).get("steps") if has_policy(run) else None
    if (run / "summary.json").exists():
        s = read_summary(run / "summary.json")
        if s.get("train_steps") == steps and s.get("laps_requested") == TABLE1_LAPS and \
                s.get("policy_file") in (None, ckpt.BEST if (run / ckpt.BEST).exists() else ckpt.LAST):
            return s
    return evaluate_run(run, TABLE1_LAPS)


def raced_many(run: Path, out: Path, **options) -> dict:
    """``evaluate_many(run, out=out, **options)`` (tracks, level, samples, seed) of the run's best policy:
    the summary.json already in ``out`` when it is of the run's last checkpoint and the same tracks
    (so tables sharing a run and an output directory race it once), else evaluated again."""
    from droneracing.io import read_summary
    from droneracing.ppo import checkpoint as ckpt
    from droneracing.ppo.config import config_to_dict
    from droneracing.ppo.evaluation import evaluate_many, many_tracks_options
    if (out / "summary.json").exists() and has_policy(run):
        s = read_summary(out / "summary.json")
        tracks = {k: v for k, v in options.items() if k != "seed"}
        cfg = s.get("config", {})
        same_run = cfg.get("train_config") == json.loads(json.dumps(config_to_dict(ckpt.load_config(run)[0])))
        if (s.get("train_steps") == ckpt.load_meta(run).get("steps") and s.get("policy_file") == ckpt.BEST
                and s.get("seed") == options.get("seed", 1) and same_run
                and all(cfg.get(k) == v for k, v in many_tracks_options(**tracks).items())):
            return s
    return evaluate_many(run, out=out, **options)


def first_lap_per_1000(summary: dict) -> float:
    """Crashes per 1000 races before the first gate's second pass (a one-lap race from rest) of a
    many-track summary: its ``first_lap_crashes``, or from its races where an older summary lacks it."""
    n = summary.get("first_lap_crashes")
    if n is None:
        from types import SimpleNamespace

        import numpy as np

        from droneracing.multitrack import crash_places
        races = summary["races"]
        result = SimpleNamespace(crashed=np.array([r["crashed"] for r in races], bool),
                                 gates_passed=np.array([r["gates_passed"] for r in races]))
        n = crash_places(result, np.array([r["gates"] for r in races]))["first_lap_crashes"]
    return 1000.0 * n / summary["tracks"]


def _trained_on(run: Path) -> dict | None:
    """The git state a run was started on (the first of config.json's ``trained_on``; its ``git``, the
    last training's, in runs written before that list)."""
    from droneracing.ppo import checkpoint as ckpt
    data = ckpt.load_config(run)[1]
    first = (data.get("trained_on") or [None])[0]
    return {k: v for k, v in first.items() if k != "from_steps"} if isinstance(first, dict) else data.get("git")


def seed_stats(ratios: list[float | None]) -> dict:
    """Median, best and worst ratio to time-optimal over seeds; None stands for a seed without a
    crash-free race of every lap and counts as worse than any ratio (a median of None: most failed)."""
    import math
    ranked = sorted(ratios, key=lambda r: math.inf if r is None else r)
    n = len(ranked)
    if not n:
        return {"seeds": 0, "crash_free": 0, "median_ratio": None, "best_ratio": None, "worst_ratio": None}
    mid = ranked[(n - 1) // 2: n // 2 + 1]
    median = None if any(r is None for r in mid) else sum(mid) / len(mid)
    return {"seeds": n, "crash_free": sum(r is not None for r in ranked), "median_ratio": median,
            "best_ratio": ranked[0], "worst_ratio": ranked[-1]}


def table1(runs: Path, out: Path, minutes: float | None, seed: int, seeds: int, tracks: list[str], train: bool,
           quiet: bool, config: str | None = None) -> dict:
    """Plan both baselines on each track, train (``train``) and race ``seeds`` PPO runs per track
    (seeds ``seed`` ... ``seed + seeds - 1``); write table1.md and table1.json."""
    from droneracing.planning.commands import PAPER_TABLE
    per_track, runs_rows = {}, []
    for track in tracks:
        budget, target = TABLE1_TRACKS[track]
        budget = minutes or budget
        plans = _plans(out, track)
        optimal = plans["time-optimal"]["lap_time_s"]
        ratios = []
        for k in range(seed, seed + seeds):
            run = runs / track / f"seed{k}"
            options = ["--track", track]
            if train:
                train_run(run, options, budget, k, quiet, config)
            row = {"track": track, "seed": k, "run": str(run), "command": run_command(run, options, budget, k, config),
                   "trained": has_policy(run)}
            if row["trained"]:
                s = raced_run(run)
                laps = s.get("lap_times_s") or []
                ok = not s["crashed"] and len(laps) >= TABLE1_LAPS and s["lap_time_s"] is not None
                row.update({"lap_time_s": s["lap_time_s"], "lap_times_s": laps, "crashed": bool(s["crashed"]),
                            "crash_free_race": ok, "ratio_to_time_optimal": s["lap_time_s"] / optimal if ok else None,
                            "git": _trained_on(run), **trained_figures(run)})
            ratios.append(row.get("ratio_to_time_optimal"))  # an untrained seed counts as failed
            runs_rows.append(row)
        stats = seed_stats(ratios)
        met = (stats["seeds"] == seeds and stats["crash_free"] == seeds and stats["median_ratio"] is not None
               and stats["median_ratio"] <= target)
        per_track[track] = {"minutes": budget, "target_ratio": target, "met": met, **stats,
                            "median_lap_s": None if stats["median_ratio"] is None else stats["median_ratio"] * optimal,
                            "time_optimal_s": optimal, "min_snap_s": plans["min-snap"]["lap_time_s"],
                            "time_optimal_tracked_s": plans["time-optimal"].get("tracked_lap_time_s"),
                            "min_snap_tracked_s": plans["min-snap"].get("tracked_lap_time_s"),
                            "paper": {m: PAPER_TABLE[m][track] for m in ("min-snap", "time-optimal", "ppo")}}
    data = {"table": "I", "laps": TABLE1_LAPS, "tracks": per_track, "runs": runs_rows,
            **provenance(seed, {"minutes": minutes, "seeds": seeds, "tracks": tracks})}
    write_table(out, "table1", data, table1_lines(data))
    return data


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
    def ratio(r):
        return "-" if r is None else f"{r:.3f}"
    lines += ["", "| track | budget (min) | seeds crash-free | median | best | worst | target | met |",
              "|---|---|---|---|---|---|---|---|"]
    for name, t in tracks.items():
        lines.append(f"| {name} | {t['minutes']:g} | {t['crash_free']} of {t['seeds']} | {ratio(t['median_ratio'])} | "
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


def write_table(out: Path, name: str, data: dict, lines: list[str]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / f"{name}.json", data)
    atomic_write_text(out / f"{name}.md", "\n".join(lines) + "\n")


SHARED_RUNS = {"table4": "table2", "table5": "table2"}
"""Table -> the table whose runs directory it shares by default (the ablations reuse Table II's randomized run)."""


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Regenerate one of the paper's tables."""
    if args.minutes is not None:
        check(args.minutes, positive(), "option --minutes")
    check(args.seed, SEED, "option --seed")
    check(args.samples, at_least(1), "option --samples")
    runs = Path(args.runs or f"runs/{SHARED_RUNS.get(args.table, args.table)}")
    out = Path(args.out or runs)
    if args.table == "table1":
        tracks = [t.strip() for t in args.tracks.split(",") if t.strip()]
        unknown = [t for t in tracks if t not in TABLE1_TRACKS]
        if unknown or not tracks:
            raise InputError(f"option --tracks: {args.tracks!r}: give some of {', '.join(TABLE1_TRACKS)}, comma-separated")
        data = table1(runs, out, args.minutes, args.seed, check(args.seeds, at_least(1), "option --seeds"), tracks,
                      args.train, args.quiet, args.config)
    else:
        from droneracing.ablations import table4, table5
        fn = {"table2": table2, "table3": table3, "table4": table4, "table5": table5}[args.table]
        extra = {"optimal": check(args.optimal, at_least(0), "option --optimal")} if args.table == "table3" else {}
        data = fn(runs, out, args.minutes, args.seed, args.samples, args.train, args.quiet, args.config, **extra)
    print((out / f"{args.table}.md").read_text())
    print(f"wrote {out / (args.table + '.md')}, {out / (args.table + '.json')}")
    return 0 if data else 1


def add_reproduce_parser(subparsers) -> argparse.ArgumentParser:
    """``reproduce table1|table2|table3|table4|table5 [--train] [--minutes M] [--runs DIR] [--out DIR] [--samples N] [--seed S]
    [--seeds N] [--tracks A,B]``."""
    p = subparsers.add_parser("reproduce", help="regenerate one of the paper's Tables I-V (our figures beside its own)")
    p.add_argument("table", choices=["table1", "table2", "table3", "table4", "table5"])
    p.add_argument("--train", action="store_true", help="train the table's runs that are missing or unfinished first")
    p.add_argument("--minutes", type=float, default=None,
                   help="training budget per run [table1: 20 / 30 / 45 for Split-S / AlphaPilot / AirSim; "
                        "table3: 60; table2, table4, table5: none, each run trains to its config's total_steps]")
    p.add_argument("--runs", default=None,
                   help="directory of the table's runs [runs/<table>; table4, table5: runs/table2, whose randomized "
                        "run is a row of theirs]")
    p.add_argument("--out", default=None, help="directory for the table and its evaluations [the --runs directory]")
    p.add_argument("--samples", type=int, default=1000, help="test tracks per row [1000]")
    p.add_argument("--seed", type=int, default=0, help="seed of the training runs; test tracks use seed + 1 [0]")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="config file every run trains with (train --config); the table's options override it")
    p.add_argument("--optimal", type=int, default=OPTIMAL_COURSES,
                   help=f"table3: test courses also planned time-optimally (about 10 s each; 0: none) [{OPTIMAL_COURSES}]")
    p.add_argument("--seeds", type=int, default=3, help="table1: training runs per track [3]")
    p.add_argument("--tracks", default=",".join(TABLE1_TRACKS), help=f"table1: tracks [{','.join(TABLE1_TRACKS)}]")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_with_default_minutes)
    return p


def _with_default_minutes(args: argparse.Namespace) -> int:
    if args.minutes is None:
        args.minutes = {"table3": 60.0}.get(args.table)
    return cmd_reproduce(args)

