"""The state pool of distributed initialization (paper III-C, stage two): :func:`refresh_pool`
refills it from a rollout and switches it on or off, :func:`per_gate_pool` draws a pool balanced
over the gates."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from droneracing.core.env import EnvParams
from droneracing.learning.config import PPOConfig
from droneracing.learning.tracks import pick_final_episodes


def refresh_pool(key: Array, env_params: EnvParams, pooled, crash_ema: Array, gate_success: Array,
                 cfg: PPOConfig, final=None, done: Array | None = None) -> EnvParams:
    """Fill the state pool with states drawn from this rollout; enable it once crashes are rare
    (running crash ratio below pool_crash_threshold) or gates are passed reliably (this rollout's
    passes / (passes + crashes) above pool_success_threshold), and keep it on while the crash ratio
    stays below pool_crash_threshold + pool_hysteresis. Both count episodes started hovering only
    (``crash_ema``, ``gate_success``: see :func:`droneracing.learning.train.rollout_metrics`). Trajectory starts
    (cfg.init_trajectory) switch on and off with the pool.

    With a track per environment, the states are drawn from each env's last episode (``done``: (T, E)
    episode ends; ``final``: the env states after the rollout), whose track is the env's final one,
    and each pooled state keeps that track."""
    quads, gates = pooled
    pool = env_params.pool
    if final is None:
        flat_q, flat_g = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), (quads, gates))
        if cfg.pool_per_gate:
            quad, next_gate = per_gate_pool(key, pool, flat_q, flat_g, env_params.track.capacity)
        else:
            idx = jax.random.randint(key, (cfg.num_envs,), 0, flat_g.shape[0])
            quad, next_gate = jax.tree.map(lambda x: x[idx], (flat_q, flat_g))
    else:
        step, env = pick_final_episodes(key, done, cfg.num_envs)
        quads = jax.tree.map(lambda x, f: jnp.concatenate([x, f[None]]), quads, final.quad)
        gates = jnp.concatenate([gates, final.next_gate[None]])
        quad, next_gate = jax.tree.map(lambda x: x[step, env], quads), gates[step, env]
        pool = pool.replace(track=jax.tree.map(lambda x: x[env], final.track))
    was_on = env_params.pool.prob > 0
    enabled = ((crash_ema < cfg.pool_crash_threshold) | (gate_success > cfg.pool_success_threshold)
               | (was_on & (crash_ema < cfg.pool_crash_threshold + cfg.pool_hysteresis)))
    pool = pool.replace(quad=quad, next_gate=next_gate, count=jnp.int32(cfg.num_envs),
                        prob=jnp.where(enabled, cfg.pool_prob, 0.0).astype(jnp.float32))
    demo = env_params.demo.replace(prob=jnp.where(enabled, cfg.init_trajectory_prob, 0.0).astype(jnp.float32))
    return env_params.replace(pool=pool, demo=demo)


def per_gate_pool(key: Array, pool, flat_q, flat_g: Array, num_gates: int):
    """(quad states, next gates) of a pool balanced over the gates: slot i holds a state whose next
    gate is i mod num_gates, drawn uniformly from this rollout's states with that next gate (``flat_q``,
    ``flat_g``: (N, ...), the rollout's states and their next gates), else the slot's previous state
    if it was one, else any state of the rollout. So every gate starts about as many pooled episodes,
    and a gate the rollout did not reach keeps the states it had."""
    n, slots = flat_g.shape[0], pool.next_gate.shape[0]
    k_order, k_pick, k_any = jax.random.split(key, 3)
    order = jnp.lexsort((jax.random.uniform(k_order, (n,)), flat_g))  # by gate, at random within a gate
    count = jnp.bincount(flat_g, length=num_gates)
    start = jnp.cumsum(count) - count
    want = jnp.arange(slots) % num_gates
    have = count[want] > 0
    pick = order[start[want] + jnp.minimum((jax.random.uniform(k_pick, (slots,)) * count[want]).astype(jnp.int32),
                                           jnp.maximum(count[want] - 1, 0))]
    keep = ~have & (pool.next_gate == want) & (jnp.arange(slots) < pool.count)
    anyone = jax.random.randint(k_any, (slots,), 0, n)
    idx = jnp.where(have, pick, anyone)
    quad = jax.tree.map(lambda new, old: jnp.where(keep.reshape((-1,) + (1,) * (new.ndim - 1)), old, new),
                        jax.tree.map(lambda x: x[idx], flat_q), pool.quad)
    return quad, jnp.where(keep, pool.next_gate, flat_g[idx])
