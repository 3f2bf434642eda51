"""Environment steps per second with random actions (observation, reward and auto-reset included).

Usage: python benchmarks/bench_env.py [--track split_s] [--envs 1 64 1024 4096] [--steps 200]
Prints a table and writes benchmarks/results/env_throughput.json.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax

from droneracing.core.dynamics import paper_quad
from droneracing.core.env import EnvConfig, make_env, make_params
from droneracing.core.files import provenance, write_json
from droneracing.core.track import get_track


def make_run(env, params, num_envs: int, num_steps: int):
    """A jitted scan of num_steps vmapped env steps with uniform random actions."""
    step = jax.vmap(env.step, in_axes=(0, None, 0, 0))

    def run(state, key):
        def body(state, k):
            k_act, k_env = jax.random.split(k)
            action = jax.random.uniform(k_act, (num_envs, 4), minval=-1.0, maxval=1.0)
            state, _, reward, term, _, _ = step(jax.random.split(k_env, num_envs), params, state, action)
            return state, (reward.mean(), term.mean())
        return jax.lax.scan(body, state, jax.random.split(key, num_steps))

    return jax.jit(run)


def measure(track: str, num_envs: int, num_steps: int, repeats: int = 3) -> dict:
    """Best-of-repeats throughput for one batch size."""
    t, meta = get_track(track)
    params = make_params(paper_quad(meta["thrust_to_weight"]), t)
    env = make_env(EnvConfig())
    state, _ = jax.vmap(env.reset, (0, None))(jax.random.split(jax.random.PRNGKey(0), num_envs), params)
    run = make_run(env, params, num_envs, num_steps)
    state, out = run(state, jax.random.PRNGKey(1))
    jax.block_until_ready(out)
    best = float("inf")
    for r in range(repeats):
        t0 = time.perf_counter()
        state, out = run(state, jax.random.PRNGKey(2 + r))
        jax.block_until_ready(out)
        best = min(best, time.perf_counter() - t0)
    return {"num_envs": num_envs, "steps_per_s": num_envs * num_steps / best,
            "seconds": best, "crash_rate": float(out[1].mean())}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--track", default="split_s")
    p.add_argument("--envs", type=int, nargs="+", default=[1, 64, 1024, 4096])
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--out", default=str(Path(__file__).parent / "results" / "env_throughput.json"))
    args = p.parse_args()
    rows = []
    print(f"{'envs':>6} {'steps/s':>12}")
    for n in args.envs:
        row = measure(args.track, n, args.steps if n > 1 else 2000)
        rows.append(row)
        print(f"{n:>6} {row['steps_per_s']:>12,.0f}")
    write_json(args.out, {"benchmark": "env_throughput", "track": args.track, "rows": rows,
                          **provenance(config=vars(args)), "cpu_count": __import__("os").cpu_count()})
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
