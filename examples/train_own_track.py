"""Train and evaluate a racing policy on your own track with the Python API.

Writes a five-gate track file (or reads yours with --track), trains PPO on it for the given budget
and flies the best policy for the evaluation laps; the run directory gets metrics.csv, evals.csv,
summary.json, trajectory.csv and the plots.

    python examples/train_own_track.py --minutes 15 --out runs/own_track
    python examples/train_own_track.py --track my_track.yaml --steps 2000000
"""

import argparse
import sys
from pathlib import Path

from droneracing.core.validation import one_line
from droneracing.learning.loop import run_training
from droneracing.learning.recipe import track_config
from droneracing.runs.evaluation import evaluate_run

# Gate centres in metres (world frame, z up); yaw_deg is the heading of the traversal direction
# (0 = +x, 90 = +y); thrust_to_weight sets the quadrotor trained for this track.
TRACK_YAML = """\
name: own_track
title: Five gates, about 34 m a lap
closed: true
gate_size: 1.6
thrust_to_weight: 3.3
start: {position: [-3.0, -2.0, 2.0]}
gates:
  - {name: G1, position: [0.0, 0.0, 2.0], yaw_deg: 17.2}
  - {name: G2, position: [6.0, 2.0, 3.0], yaw_deg: 68.8}
  - {name: G3, position: [8.0, 9.0, 2.0], yaw_deg: 143.2}
  - {name: G4, position: [1.0, 10.0, 4.0], yaw_deg: -149.0}
  - {name: G5, position: [-4.0, 5.0, 2.5], yaw_deg: -68.8}
"""


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--track", type=Path, help="your track YAML (default: write the five-gate one into --out)")
    p.add_argument("--out", type=Path, default=Path("runs/own_track"), help="run directory")
    p.add_argument("--minutes", type=float, default=None, help="wall-clock budget")
    p.add_argument("--steps", type=int, default=None, help="environment-step budget (default: 10 minutes)")
    p.add_argument("--num-envs", type=int, default=512, help="parallel environments")
    p.add_argument("--num-steps", type=int, default=64, help="steps per environment and update")
    p.add_argument("--eval-laps", type=int, default=4, help="laps of each evaluation")
    args = p.parse_args(argv)
    track = args.track
    if track is None:
        args.out.mkdir(parents=True, exist_ok=True)
        track = args.out / "own_track.yaml"
        track.write_text(TRACK_YAML)
    cfg = track_config(str(track), num_envs=args.num_envs, num_steps=args.num_steps, eval_laps=args.eval_laps)
    minutes = args.minutes if args.minutes is not None or args.steps is not None else 10.0
    best = run_training(cfg, args.out, minutes=minutes, steps=args.steps)
    lap = best["best_lap_time_s"]
    print(f"trained on {track}: " + ("no crash-free evaluation yet" if lap is None
                                     else f"best evaluation lap {lap:.2f} s"))
    summary = evaluate_run(args.out, laps=args.eval_laps)
    lap = "no lap" if summary["lap_time_s"] is None else f"lap {summary['lap_time_s']:.2f} s"
    print(f"evaluation: {lap}, {summary['gates_passed']} gates, crashed: {summary['crashed']} "
          f"-> {args.out / 'summary.json'}")


if __name__ == "__main__":
    try:
        main()
    except (ValueError, OSError) as err:  # a bad option or file: one line naming it, exit status 2
        print(f"train_own_track: error: {one_line(err)}", file=sys.stderr)
        sys.exit(2)
