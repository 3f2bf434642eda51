"""Fly an exported policy (.npz or .onnx) in the simulator from the start, without the trainer.

    python examples/fly_exported_policy.py runs/demo/policy.npz [--laps 2]

Everything comes from the file: the track, the quadrotor, the environment settings and the
network. The policy runs on the host (numpy or ONNX Runtime) and the simulator in JAX; a host
callback joins them, so the rollout is the same one ``droneracing evaluate`` flies.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import yaml

from droneracing.core.dynamics import QuadParams, SimConfig
from droneracing.core.env import EnvConfig, make_params
from droneracing.core.randomization import Randomization
from droneracing.core.track import parse_track
from droneracing.evaluation.rollout import evaluate, summarize
from droneracing.runs.export import load_npz_policy, read_metadata


def load_policy(path: Path):
    """``policy(obs (batch, obs)) -> action (batch, 4)`` from an .npz (numpy) or .onnx (ONNX Runtime)."""
    if path.suffix != ".onnx":
        return load_npz_policy(path)
    import onnxruntime as ort
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return lambda obs: session.run(["action"], {"obs": np.asarray(obs, np.float32)})[0]


def simulator(meta: dict):
    """(EnvConfig, EnvParams) of the exported run: its track, quadrotor and environment settings."""
    known = {f.name for f in dataclasses.fields(EnvConfig)}
    def tuples(d: dict) -> dict:
        return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}

    env = {k: v for k, v in tuples(meta["env"]).items() if k in known}
    randomize = env.get("randomize")  # the training's dynamics randomization (evaluations fly without it)
    env_cfg = EnvConfig(**{**env, "sim": SimConfig(**tuples(env["sim"])),
                           "randomize": Randomization(**tuples(randomize)) if randomize else None})
    track, _ = parse_track(yaml.safe_load(meta["track"]["yaml"]), meta["track"]["name"])
    quad = QuadParams(**{k: jnp.asarray(v, jnp.float32) for k, v in meta["quad"].items()})
    return env_cfg, make_params(quad, track)


def as_jax_policy(host_policy, action_size: int):
    """An evaluate.py policy ``policy(state, obs, key)`` that calls ``host_policy`` on the host."""
    shape = jax.ShapeDtypeStruct((action_size,), jnp.float32)

    def call(obs):
        return np.asarray(host_policy(np.asarray(obs)[None])[0], np.float32)

    return lambda state, obs, key: jax.pure_callback(call, shape, obs)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policy", type=Path, help="a file written by `droneracing export`")
    parser.add_argument("--laps", type=int, default=1, help="laps to fly from the start at rest (default 1)")
    args = parser.parse_args(argv)
    if not args.policy.is_file():
        print(f"{args.policy}: no such file", file=sys.stderr)
        return 2
    meta = read_metadata(args.policy)
    env_cfg, params = simulator(meta)
    policy = as_jax_policy(load_policy(args.policy), meta["action_size"])
    max_time = meta["config"]["evaluation"]["eval_max_lap_s"] * (args.laps + 1)
    summary = summarize(evaluate(env_cfg, params, policy, laps=args.laps, max_time=max_time), args.laps)
    lap = f"{summary['lap_time_s']:.2f} s" if summary["lap_time_s"] is not None else "none"
    print(f"track {meta['track']['name']}: lap time {lap}, gates passed {summary['gates_passed']}, "
          f"laps {summary['laps_completed']}/{args.laps}, crashed {summary['crashed']}, "
          f"flown {summary['duration_s']:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
