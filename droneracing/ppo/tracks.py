"""What a training run on perturbed or random tracks adds to PPO: the track sampler and its bank,
the curriculum's level, and the choice of pooled states that keep their track."""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
from jax import Array

from droneracing.generate import perturb_track, random_track
from droneracing.ppo.config import PPOConfig
from droneracing.track import Track

Sampler = Callable[[Array, Array], Track]
"""sample(key, level) -> Track: one perturbed or random track of the given level."""


def make_sampler(cfg: PPOConfig, track: Track) -> Sampler | None:
    """The track sampler of cfg.track_sampler around ``track`` (the nominal track; for random tracks
    it only fixes the gate count and size); None for a fixed track."""
    if cfg.track_sampler == "perturbed":
        bounds = tuple(float(b) for b in cfg.perturb_bounds)
        return lambda key, level: perturb_track(key, track, level, bounds)
    if cfg.track_sampler == "random":
        size = float(track.size[0])
        return lambda key, level: random_track(key, cfg.random_gates, level, size=size)
    return None


def draw_bank(sampler: Sampler, key: Array, level: Array, n: int) -> Track:
    """``n`` tracks of one level, batched."""
    return jax.vmap(lambda k: sampler(k, level))(jax.random.split(key, n))


def initial_level(cfg: PPOConfig) -> float:
    """Level of the tracks drawn at the start of training."""
    return min(cfg.curriculum_start, cfg.track_level) if cfg.curriculum else cfg.track_level


def next_level(cfg: PPOConfig, level: Array, crash_ratio: Array) -> Array:
    """The curriculum (paper III-C-3): the level rises by curriculum_step while the crash ratio is below
    curriculum_raise_below, falls while it is above curriculum_lower_above, within [0, track_level].

    ``crash_ratio`` is that of the last rollout over all environments, per gate encounter: crashes /
    (gates passed + crashes). Per gate, because an episode's chance to crash grows with its length
    (a policy that flies whole courses crashes in more episodes than one that hovers); of the last
    rollout, because a running mean lags the level by as many updates as it averages over and makes
    the controller overshoot."""
    if not cfg.curriculum:
        return jnp.float32(cfg.track_level)
    move = jnp.where(crash_ratio < cfg.curriculum_raise_below, 1.0,
                     jnp.where(crash_ratio > cfg.curriculum_lower_above, -1.0, 0.0))
    return jnp.clip(level + cfg.curriculum_step * move, 0.0, cfg.track_level).astype(jnp.float32)


def pick_final_episodes(key: Array, done: Array, num: int) -> tuple[Array, Array]:
    """(step, env) indices of ``num`` states of a rollout's last episodes: for each, an env drawn
    uniformly and a step after its last reset; step T (the rollout's length) is the state after it.
    ``done``: (T, E) bool, the episode ended at that step."""
    t_len, n_envs = done.shape
    k_env, k_step = jax.random.split(key)
    env = jax.random.randint(k_env, (num,), 0, n_envs)
    last = jnp.max(jnp.where(done, jnp.arange(t_len)[:, None], -1), axis=0)  # (E,) -1: no reset
    first = last[env] + 1
    step = first + jnp.floor(jax.random.uniform(k_step, (num,)) * (t_len + 1 - first)).astype(jnp.int32)
    return jnp.minimum(step, t_len), env
