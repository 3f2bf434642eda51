"""End-to-end PPO training throughput: environment steps per second including the updates.

By default the CPU is split into one JAX device per core and the envs over the devices (the
data-parallel trainer the ``droneracing`` command uses); ``--sweep`` also times one device.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import jax

from droneracing.core.devices import split_cpu
from droneracing.core.files import provenance, write_json
from droneracing.learning.config import PPOConfig
from droneracing.learning.parallel import make_chunk, place, resolve_devices
from droneracing.learning.train import make_train


def measure(cfg: PPOConfig, updates: int, repeats: int) -> dict:
    """Best-of-``repeats`` steps/s over chunks of ``updates`` jitted updates (compile excluded)."""
    cfg = resolve_devices(cfg)
    trainer = make_train(cfg)
    ts = place(trainer, jax.jit(trainer.init)(jax.random.PRNGKey(0)))
    chunk = jax.jit(make_chunk(trainer, updates))
    t = time.perf_counter()
    ts = jax.block_until_ready(chunk(ts)[0])
    compile_s = time.perf_counter() - t
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        ts = jax.block_until_ready(chunk(ts)[0])
        rates.append(updates * cfg.batch_size / (time.perf_counter() - t))
    return {"track": cfg.track, "track_sampler": cfg.track_sampler, "num_devices": cfg.num_devices,
            "action": cfg.action, "motor_lag": cfg.motor_lag, "drag": cfg.drag,
            "randomized": cfg.randomization is not None, "obs_noise": list(cfg.obs_noise),
            "num_envs": cfg.num_envs, "num_steps": cfg.num_steps,
            "num_epochs": cfg.num_epochs, "num_minibatches": cfg.num_minibatches, "hidden": list(cfg.hidden),
            "steps_per_s": max(rates),
            "steps_per_s_median": sorted(rates)[len(rates) // 2], "compile_and_first_chunk_s": compile_s}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--updates", type=int, default=10, help="updates per timed chunk")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--sweep", action="store_true",
                        help="also time one device, other num_envs, network sizes and epochs")
    parser.add_argument("--samplers", action="store_true",
                        help="time the track samplers instead: fixed Split-S and AlphaPilot, perturbed AlphaPilot, "
                             "random courses (12 gates)")
    parser.add_argument("--dynamics", action="store_true",
                        help="time the simulated dynamics instead: nominal, motor lag and drag, with dynamics "
                             "randomization, with observation noise, the rate-command action (Split-S)")
    parser.add_argument("--out", default=str(Path(__file__).parent / "results" / "train_throughput.json"))
    args = parser.parse_args()
    split_cpu()
    base = PPOConfig()
    configs = [base]
    if args.samplers:
        configs = [base, PPOConfig(track="alphapilot"), PPOConfig(track="alphapilot", track_sampler="perturbed"),
                   PPOConfig(track_sampler="random")]
        if args.out == parser.get_default("out"):
            args.out = str(Path(args.out).with_name("train_throughput_samplers.json"))
    if args.dynamics:  # the simulated dynamics of a real drone, and their randomization (docs/sim_to_real.md)
        real = dataclasses.replace(base, motor_lag=True, drag=True)
        configs = [base, real, dataclasses.replace(real, randomize_mass=0.3, randomize_inertia=0.3,
                                                   randomize_thrust=0.3, randomize_drag=0.3, randomize_motor_tau=0.3,
                                                   randomize_latency=2),
                   dataclasses.replace(real, obs_noise=(0.02, 0.05, 0.02, 0.1)),
                   dataclasses.replace(base, action="rate")]
        if args.out == parser.get_default("out"):
            args.out = str(Path(args.out).with_name("train_throughput_dynamics.json"))
    if args.sweep:
        configs += [dataclasses.replace(base, num_devices=1)]
        configs += [dataclasses.replace(base, num_envs=n) for n in (256, 1024, 2048)]
        configs += [dataclasses.replace(base, hidden=h) for h in ((32, 32), (128, 128))]
        configs += [dataclasses.replace(base, num_epochs=e) for e in (1, 3, 4)]  # the share of the minibatch epochs
    rows = []
    for cfg in configs:
        row = measure(cfg, args.updates, args.repeats)
        rows.append(row)
        print(f"{row['track']}/{row['track_sampler']} {row['action']} lag={row['motor_lag']} drag={row['drag']} "
              f"randomized={row['randomized']} noise={any(row['obs_noise'])} devices={row['num_devices']} "
              f"num_envs={row['num_envs']:5d} hidden={row['hidden']} "
              f"epochs={row['num_epochs']}: {row['steps_per_s']:,.0f} env steps/s (incl. PPO updates)")
    write_json(args.out, {"default": rows[0], "runs": rows, "target_steps_per_s": 100_000,
                          "cpu_count": __import__("os").cpu_count(), **provenance(config=vars(args))})
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
