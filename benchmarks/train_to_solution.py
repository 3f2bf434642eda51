"""Train-to-solution: train on a track for a wall-clock budget, evaluate, compare with time-optimal.

The reference lap is our own time-optimal planner's on the same quadrotor model, read from
benchmarks/results/planners_builtin.json (written by bench_planners_builtin.py); the paper's CPC
and RL lap times are reported beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from pathlib import Path

from droneracing.core.devices import split_cpu
from droneracing.core.files import provenance, write_json
from droneracing.experiments.table1 import PAPER_TABLE1, TABLE1_TRACKS
from droneracing.learning.checkpoint import load_meta, run_config_fields
from droneracing.learning.config_file import config_to_dict
from droneracing.learning.loop import run_training
from droneracing.learning.parallel import resolve_devices
from droneracing.learning.recipe import track_config
from droneracing.runs.evaluation import evaluate_run

# track: (minutes budget, allowed ratio to time-optimal, paper time-optimal s, paper RL s)
TARGETS = {t: (*TABLE1_TRACKS[t], PAPER_TABLE1["time-optimal"][t], PAPER_TABLE1["ppo"][t]) for t in TABLE1_TRACKS}

PLANNERS = Path(__file__).parent / "results" / "planners_builtin.json"


def time_optimal_lap(track: str) -> tuple[float, str]:
    """Our planner's time-optimal lap for the track, or the paper's CPC lap if it was not run."""
    if PLANNERS.exists():
        for row in json.loads(PLANNERS.read_text())["rows"]:
            if row["track"] == track and row.get("timeopt_lap_s"):
                return float(row["timeopt_lap_s"]), f"droneracing time-optimal planner ({PLANNERS.name})"
    return TARGETS[track][2], "paper CPC (Table I)"


def training_tail(run_dir: Path, rows: int = 5) -> dict:
    """Training gate rate, crash ratio and throughput over the last few logged chunks of a run."""
    from droneracing.learning.report import read_csv
    m = read_csv(run_dir / "metrics.csv")
    def tail(k):
        return float(m[k][-rows:].mean()) if k in m and len(m[k]) else None
    return {"train_gates_per_s": tail("episode/gates_per_s"), "train_crash_ratio": tail("episode/crash_ratio"),
            "train_steps_per_s": tail("steps_per_s"), "train_wall_s": float(m["wall_s"][-1]) if m else None}


def run(track: str, minutes: float | None, out: Path, seed: int, laps: int, overrides: dict,
        resume: bool = False) -> dict:
    """Train (or, with ``resume``, finish an interrupted run), evaluate the best policy, and report
    the ratio to the reference."""
    budget, ratio, paper_cpc, paper_rl = TARGETS[track]
    optimal, reference = time_optimal_lap(track)
    minutes = minutes or budget
    cfg = track_config(track, **overrides)  # the settings from the track's data (ppo.recipe.track_settings), then --set
    cfg = resolve_devices(cfg)  # the number of devices is part of the config a resumed run must match
    meta, done_min = {}, 0.0
    if resume and (out / "checkpoint.msgpack").exists():
        saved = json.loads((out / "config.json").read_text())
        if run_config_fields(saved) != json.loads(json.dumps(config_to_dict(cfg))) or saved["seed"] != seed:
            raise SystemExit(f"{out / 'config.json'}: the run to resume has another config or seed")
        meta = load_meta(out)
        done_min = meta["wall_s"] / 60.0
    if minutes > done_min:
        meta = run_training(cfg, out, seed=seed, minutes=minutes - done_min, resume=resume,
                            command=shlex.join(["python", "benchmarks/train_to_solution.py", *sys.argv[1:]]))
    summary = evaluate_run(out, laps)
    lap = summary["lap_time_s"]
    result = {"track": track, "minutes": minutes, "train_steps": summary.get("train_steps"), "lap_time_s": lap,
              "lap_times_s": summary["lap_times_s"], "crashed": summary["crashed"],
              "reference_time_optimal_s": optimal, "reference": reference, "paper_cpc_s": paper_cpc,
              "paper_rl_s": paper_rl,
              "ratio_to_time_optimal": lap / optimal if lap else None, "target_ratio": ratio,
              "solved": bool(lap and not summary["crashed"] and lap / optimal <= ratio
                             and len(summary["lap_times_s"]) >= laps),
              "best_found_at_wall_s": meta.get("best_wall_s"), "best_found_at_steps": meta.get("best_steps"),
              "run_dir": str(out), "resumed_at_min": done_min if resume else None, **training_tail(out),
              "config": config_to_dict(cfg), "seed": seed,
              "cpu_cores_used": len(os.sched_getaffinity(0)), "cpu_count": os.cpu_count(),
              **provenance(seed)}
    print(result)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--track", choices=sorted(TARGETS), action="append", help="default: split_s")
    parser.add_argument("--minutes", type=float, default=None, help="override the per-track budget")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--laps", type=int, default=4)
    parser.add_argument("--runs", default="runs/solution")
    parser.add_argument("--tag", default="", help="suffix of the result file name")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --runs/<track> up to the budget (same config and seed)")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="override a PPOConfig field (JSON value), e.g. --set num_envs=1024")
    args = parser.parse_args()
    split_cpu()  # one JAX device per core: the run splits its envs over them
    overrides = {}
    for item in args.set:
        name, _, value = item.partition("=")
        try:
            value = json.loads(value)
        except json.JSONDecodeError:
            pass  # a plain string, e.g. --set init_trajectory=time-optimal
        overrides[name] = tuple(value) if isinstance(value, list) else value  # e.g. hidden=[64,64]
    for track in args.track or ["split_s"]:
        result = run(track, args.minutes, Path(args.runs) / track, args.seed, args.laps, overrides, args.resume)
        write_json(Path(__file__).parent / "results" / f"train_to_solution_{track}{args.tag}.json", result)


if __name__ == "__main__":
    main()
