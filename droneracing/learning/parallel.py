"""The trainer over several local devices: how many there are to use, where the TrainState lives
(the envs split over the devices, the rest replicated) and the chunk of updates that runs
data-parallel under ``shard_map``."""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
from jax.sharding import PartitionSpec as P

from droneracing.learning.config import PPOConfig
from droneracing.learning.train import Trainer, TrainState

AXIS = "envs"
"""Name of the device axis the environments are split over."""


def resolve_devices(cfg: PPOConfig) -> PPOConfig:
    """cfg with num_devices fixed to a number of local devices (0: as many as there are, at most as
    many as divide num_envs), or a ValueError saying why the number does not work here."""
    available = jax.local_device_count()
    n = cfg.num_devices or max(d for d in range(1, available + 1) if cfg.num_envs % d == 0)
    if n < 1:
        raise ValueError(f"num_devices must be 0 (all) or positive, got {cfg.num_devices}")
    if n > available:
        raise ValueError(f"num_devices={n}, but JAX sees {available} {jax.default_backend()} device(s); on a CPU "
                         f"call jax.config.update('jax_num_cpu_devices', {n}) before JAX's first operation "
                         "(the droneracing command makes one CPU device per core)")
    if cfg.num_envs % n or (cfg.batch_size // n) < cfg.num_minibatches:
        raise ValueError(f"num_envs={cfg.num_envs} x num_steps={cfg.num_steps} does not split into {n} equal "
                         f"shares of at least num_minibatches={cfg.num_minibatches} samples")
    return dataclasses.replace(cfg, num_devices=n)


def _state_specs() -> TrainState:
    """PartitionSpecs (a prefix of the TrainState tree): the envs are split, the rest replicated."""
    rep = P()
    return TrainState(net_params=rep, opt_state=rep, stats=rep, env_params=rep, env_state=P(AXIS), obs=P(AXIS),
                      key=rep, update=rep, steps=rep, crash_ema=rep, level=rep, full_steps=rep,
                      avg_params=rep, avg_count=rep)


def _mesh(cfg: PPOConfig):
    return jax.sharding.Mesh(jax.local_devices()[:max(cfg.num_devices, 1)], (AXIS,))


def place(trainer: Trainer, ts: TrainState) -> TrainState:
    """Put a TrainState where :func:`make_chunk` expects it (the envs split over the devices)."""
    if trainer.cfg.num_devices <= 1:
        return ts
    mesh = _mesh(trainer.cfg)
    shardings = jax.tree.map(lambda spec: jax.sharding.NamedSharding(mesh, spec), _state_specs(),
                             is_leaf=lambda x: isinstance(x, jax.sharding.PartitionSpec))
    return jax.device_put(ts, shardings)


def make_chunk(trainer: Trainer, num_updates: int) -> Callable[[TrainState], tuple[TrainState, dict]]:
    """``chunk(ts)``: num_updates updates in one scan; the caller jits it (metrics stacked per update).

    With trainer.cfg.num_devices > 1 the chunk is data-parallel over that many local devices
    (give it a state from :func:`place`); the metrics are the same global figures either way.
    """
    axis = AXIS if trainer.cfg.num_devices > 1 else None
    def chunk(ts):
        return jax.lax.scan(lambda s, _: trainer.update(s, axis), ts, None, length=num_updates)
    if axis is None:
        return chunk
    # check_vma off: all_gather's results count as device-varying, but what the update computes from
    # them (stats, pool, crash_ema, metrics) is the same on every device, as are the pmean'd params.
    return jax.shard_map(chunk, mesh=_mesh(trainer.cfg), in_specs=(_state_specs(),), out_specs=(_state_specs(), P()),
                         check_vma=False)
