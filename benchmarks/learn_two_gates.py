"""Does PPO learn at all? On an open course of two gates 5 m apart, a million steps of training.

Usage: python benchmarks/learn_two_gates.py [--seeds 0 1 2]
Prints, per seed, the gates passed per second early and late in training and the gates the
deterministic policy passes from the start at rest, and writes benchmarks/results/learn_two_gates.json.
It exits 1 where a seed does not learn: late in training at least 0.3 gates/s and more than five
times the first updates' rate (random flight passes about 0.03 gates/s), and at least one gate from rest.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import jax
import numpy as np

from droneracing.core.dynamics import paper_quad
from droneracing.core.files import provenance, write_json
from droneracing.core.track import make_track
from droneracing.evaluation.rollout import evaluate, summarize
from droneracing.learning.config import PPOConfig
from droneracing.learning.networks import make_policy
from droneracing.learning.train import make_train

CFG = PPOConfig(num_envs=256, num_steps=32, num_minibatches=8, init="distributed", max_episode_steps=200, crash=0.1,
                total_steps=256 * 32 * 120, body_rate=0.0, gamma=0.99, min_log_std=-20.0, bounds_margin=2.0,
                num_devices=1)


def learn(seed: int) -> dict:
    track = make_track([[0.0, 0.0, 2.0], [5.0, 0.0, 2.0]], [0.0, 0.0], closed=False, start_pos=[-3.0, 0.0, 2.0])
    trainer = make_train(CFG, track=track, quad=paper_quad(3.3))
    t0 = time.time()
    ts, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(seed))
    rate = np.asarray(metrics["episode/gates_per_s"])
    wall = time.time() - t0
    policy = make_policy(trainer.model, ts.net_params, ts.stats)
    summary = summarize(evaluate(trainer.env.cfg, trainer.env_params, policy, laps=1, max_time=10.0), 1)
    early, late = float(rate[:2].mean()), float(rate[-20:].mean())
    return {"seed": seed, "steps": int(ts.steps), "wall_s": round(wall, 1), "gates_per_s_first_2_updates": early,
            "gates_per_s_last_20_updates": late, "gates_passed_from_rest": int(summary["gates_passed"]),
            "learned": late > 0.3 > 5 * early and summary["gates_passed"] >= 1}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "learn_two_gates.json")
    args = p.parse_args()
    rows = []
    for seed in args.seeds:
        rows.append(learn(seed))
        r = rows[-1]
        print(f"seed {seed}: {r['steps']} steps in {r['wall_s']} s, gates/s {r['gates_per_s_first_2_updates']:.3f} "
              f"-> {r['gates_per_s_last_20_updates']:.3f}, from rest {r['gates_passed_from_rest']} gates: "
              f"{'learned' if r['learned'] else 'DID NOT LEARN'}")
    write_json(args.out, {"rows": rows, **provenance(args.seeds[0], dataclasses.asdict(CFG))})
    print(f"wrote {args.out}")
    return 0 if all(r["learned"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
