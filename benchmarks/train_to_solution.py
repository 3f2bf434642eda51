"""Train-to-solution: train on a track for a wall-clock budget, evaluate, compare with time-optimal.

Reference lap times are the paper's (CPC time-optimal; the paper's RL) until droneracing.planning
provides our own time-optimal numbers on the same model.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from droneracing.io import write_json
from droneracing.ppo.config import PPOConfig
from droneracing.ppo.evaluation import evaluate_run
from droneracing.ppo.loop import run_training

# track: (minutes budget, allowed ratio to time-optimal, paper time-optimal s, paper RL s)
TARGETS = {"split_s": (20.0, 1.05, 6.18, 6.50), "alphapilot": (30.0, 1.03, 8.06, 8.14),
           "airsim": (45.0, 1.05, 11.40, 11.82)}


def run(track: str, minutes: float | None, out: Path, seed: int, laps: int) -> dict:
    """Train, evaluate the best policy and report the ratio to the reference."""
    budget, ratio, optimal, paper_rl = TARGETS[track]
    minutes = minutes or budget
    cfg = dataclasses.replace(PPOConfig(), track=track)
    meta = run_training(cfg, out, seed=seed, minutes=minutes)
    summary = evaluate_run(out, laps)
    lap = summary["lap_time_s"]
    result = {"track": track, "minutes": minutes, "train_steps": summary.get("train_steps"), "lap_time_s": lap,
              "lap_times_s": summary["lap_times_s"], "crashed": summary["crashed"],
              "reference_time_optimal_s": optimal, "reference": "paper CPC (Table I)", "paper_rl_s": paper_rl,
              "ratio_to_time_optimal": lap / optimal if lap else None, "target_ratio": ratio,
              "solved": bool(lap and not summary["crashed"] and lap / optimal <= ratio
                             and len(summary["lap_times_s"]) >= laps),
              "best_found_at_wall_s": meta.get("best_wall_s"), "best_found_at_steps": meta.get("best_steps"),
              "run_dir": str(out)}
    print(result)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--track", choices=sorted(TARGETS), action="append", help="default: split_s")
    parser.add_argument("--minutes", type=float, default=None, help="override the per-track budget")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--laps", type=int, default=4)
    parser.add_argument("--runs", default="runs/solution")
    args = parser.parse_args()
    for track in args.track or ["split_s"]:
        result = run(track, args.minutes, Path(args.runs) / track, args.seed, args.laps)
        write_json(Path(__file__).parent / "results" / f"train_to_solution_{track}.json", result)


if __name__ == "__main__":
    main()
