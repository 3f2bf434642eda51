"""Add your own reward term: one function and one weight, without editing the library.

The term below penalizes flying lower than 1 m. It is written for one drone and must be pure
(the trainer jits and vmaps it); it enters the reward as weight * term and is logged next to the
built-in terms as reward/low_altitude in the run's metrics.csv, which this script reads back.

    python examples/add_reward_term.py --minutes 5 --weight 0.5
"""

import argparse
import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from droneracing.core.validation import one_line
from droneracing.learning.loop import run_training
from droneracing.learning.recipe import track_config
from droneracing.learning.report import read_csv


def low_altitude(params, state, new_state, action):
    """-(1 m - z) below 1 m, else 0: params and states are EnvParams / EnvState of one drone."""
    return -jnp.maximum(1.0 - new_state.quad.pos[2], 0.0)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--track", default="split_s", help="built-in track name or track YAML")
    p.add_argument("--out", type=Path, default=Path("runs/low_altitude"), help="run directory")
    p.add_argument("--weight", type=float, default=0.5, help="weight of the low-altitude term")
    p.add_argument("--minutes", type=float, default=None, help="wall-clock budget")
    p.add_argument("--steps", type=int, default=None, help="environment-step budget (default: 5 minutes)")
    p.add_argument("--num-envs", type=int, default=512, help="parallel environments")
    p.add_argument("--num-steps", type=int, default=64, help="steps per environment and update")
    args = p.parse_args(argv)
    cfg = track_config(args.track, num_envs=args.num_envs, num_steps=args.num_steps, eval_laps=1)
    minutes = args.minutes if args.minutes is not None or args.steps is not None else 5.0
    run_training(cfg, args.out, minutes=minutes, steps=args.steps,
                 extra_terms={"low_altitude": (low_altitude, args.weight)})
    metrics = read_csv(args.out / "metrics.csv")
    term, total = metrics["reward/low_altitude"], metrics["reward/total"]
    print(f"reward/low_altitude: mean {np.mean(term):.5f} per step over {len(term)} logged chunks "
          f"(reward/total {np.mean(total):.5f}); last {term[-1]:.5f}")


if __name__ == "__main__":
    try:
        main()
    except (ValueError, OSError) as err:  # a bad option or file: one line naming it, exit status 2
        print(f"add_reward_term: error: {one_line(err)}", file=sys.stderr)
        sys.exit(2)
