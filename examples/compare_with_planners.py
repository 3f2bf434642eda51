"""Compare a PPO policy with the time-optimal and minimum-snap laps of the same track.

Plans both baselines and flies them closed loop (what ``droneracing plan`` does), evaluates the
PPO run directory given with --run (else trains a short one first), and prints the lap times and
their ratios to the time-optimal lap (what ``droneracing compare`` prints; the table, its JSON and
an overlay plot are also written to --out).

    python examples/compare_with_planners.py --track split_s --run runs/split_s
    python examples/compare_with_planners.py --track my_track.yaml --minutes 10
"""

import argparse
import sys
from pathlib import Path

from droneracing.baselines.flown import PlanRequest, plan_and_fly
from droneracing.core.track import get_track
from droneracing.core.validation import one_line
from droneracing.interfaces.cli import build_parser
from droneracing.interfaces.plan_commands import compare_runs
from droneracing.learning.loop import run_training
from droneracing.learning.recipe import track_config
from droneracing.runs.evaluation import evaluate_run


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--track", default="split_s", help="built-in track name or track YAML")
    p.add_argument("--run", type=Path, default=None, help="a PPO run directory on this track (default: train one)")
    p.add_argument("--out", type=Path, default=Path("runs/compare"), help="where plans, run and table go")
    p.add_argument("--laps", type=int, default=4, help="laps flown by every method from the start at rest")
    p.add_argument("--minutes", type=float, default=None, help="training budget without --run")
    p.add_argument("--steps", type=int, default=None, help="training budget in environment steps (default: 10 min)")
    p.add_argument("--num-envs", type=int, default=512, help="parallel environments when training")
    p.add_argument("--num-steps", type=int, default=64, help="steps per environment and update when training")
    args = p.parse_args(argv)
    get_track(args.track)  # a bad track file fails here, before the planners run
    cli = build_parser()
    dirs = []
    for method in ("time-optimal", "min-snap"):
        dirs.append(args.out / method)
        plan_and_fly(PlanRequest(method=method, track=args.track, out=dirs[-1], laps=args.laps))
    run = args.run
    if run is None:
        run = args.out / "ppo"
        cfg = track_config(args.track, num_envs=args.num_envs, num_steps=args.num_steps, eval_laps=args.laps)
        run_training(cfg, run, minutes=args.minutes if args.minutes is not None or args.steps is not None else 10.0,
                     steps=args.steps)
    evaluate_run(run, laps=args.laps)  # writes the run's summary.json
    compare_runs(cli.parse_args(["compare", *map(str, dirs + [run]), "--out", str(args.out)]))


if __name__ == "__main__":
    try:
        main()
    except (ValueError, OSError) as err:  # a bad option or file: one line naming it, exit status 2
        print(f"compare_with_planners: error: {one_line(err)}", file=sys.stderr)
        sys.exit(2)
