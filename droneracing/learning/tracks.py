"""What a training run on perturbed or random tracks adds to PPO: the track sampler and its bank,
the curriculum's level, and the choice of pooled states that keep their track."""

from __future__ import annotations

import functools
from typing import Callable

import jax
import jax.numpy as jnp
from jax import Array

from droneracing.core.generate import perturb_track, random_track
from droneracing.core.track import Track
from droneracing.learning.config import PPOConfig

Sampler = Callable[[Array, Array], Track]
"""sample(key, level) -> Track: one perturbed or random track of the given level."""


def make_sampler(cfg: PPOConfig, track: Track) -> Sampler | None:
    """The track sampler of cfg.track_sampler around ``track`` (the nominal track; for random tracks
    it only fixes the gate count and size); None for a fixed track. Perturbed tracks are displaced
    within cfg.train_bounds_scale x cfg.perturb_bounds at level 1."""
    if cfg.track_sampler == "perturbed":
        bounds = tuple(cfg.train_bounds_scale * float(b) for b in cfg.perturb_bounds)
        return lambda key, level: perturb_track(key, track, level, bounds)
    if cfg.track_sampler == "random":
        size = float(track.size[0])
        return lambda key, level: random_track(key, cfg.random_gates, level, size=size)
    return None


@functools.partial(jax.jit, static_argnums=(0, 3))
def draw_bank(sampler: Sampler, key: Array, level: Array, n: int) -> Track:
    """``n`` tracks of one level, batched (one compiled program per sampler and ``n``, where drawing
    them op by op would compile each of the generator's operations on its own)."""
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


def at_full_level(cfg: PPOConfig, level) -> Array:
    """Whether ``level`` is the curriculum's ceiling, cfg.track_level: within 1e-5 of it, since the
    float32 sum of curriculum_step steps may stop just below it (100 x 0.01 gives 0.99999934)."""
    return jnp.asarray(level) >= cfg.track_level - 1e-5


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


def replay_slots(cfg: PPOConfig) -> int:
    """How many courses of the bank replay crashes: cfg.track_replay of cfg.track_bank, rounded, at
    least 1 and at most all but one (so fresh courses always enter); 0 when off or on a fixed track."""
    if not cfg.track_replay or cfg.track_sampler == "fixed":
        return 0
    return min(max(int(round(cfg.track_replay * cfg.track_bank)), 1), cfg.track_bank - 1)


def no_crashes(tracks: Track) -> tuple[Track, Array]:
    """An empty crash memory for a rollout: (a course per env, whether the env crashed on it)."""
    return tracks, jnp.zeros(tracks.pos.shape[0], bool)


def remember_crashes(memory: tuple[Track, Array], crashed: Array, tracks: Track) -> tuple[Track, Array]:
    """The crash memory after a step: an env that crashed (``crashed``: (E,)) keeps the course it
    crashed on (``tracks``: the episodes' courses before the reset, batched over E)."""
    kept, any_crash = memory
    kept = jax.tree.map(lambda new, old: jnp.where(crashed.reshape((-1,) + (1,) * (new.ndim - 1)), new, old),
                        tracks, kept)
    return kept, any_crash | crashed


def pick_replayed(key: Array, memory: tuple[Track, Array], fresh: Track) -> tuple[Track, Array]:
    """(courses for the replay slots, how many envs crashed): slot i holds the course of the i-th
    env that crashed, in random order, while there are such envs, else the course of ``fresh``
    (as many slots as it holds). Each env that crashed gives its course once, so a course that
    crashed several envs fills as many slots, and a lone crash fills one."""
    kept, crashed = memory
    n, envs = fresh.pos.shape[0], crashed.shape[0]
    order = jnp.argsort(jnp.where(crashed, jax.random.uniform(key, (envs,)), 2.0))  # crashed envs first
    idx = order[jnp.minimum(jnp.arange(n), envs - 1)]
    count = crashed.sum()
    use = jnp.arange(n) < count
    out = jax.tree.map(lambda k, f: jnp.where(use.reshape((-1,) + (1,) * (f.ndim - 1)), k[idx], f), kept, fresh)
    return out, count


def with_replayed(bank: Track, previous: Track, n: int) -> Track:
    """``bank`` with its first ``n`` courses (the replay slots) taken from ``previous``, at the gate
    sizes of ``bank`` (every course of a sampler has the same sizes; only the gate scale changes them)."""
    out = jax.tree.map(lambda b, p: b.at[:n].set(p[:n]), bank, previous)
    return out.replace(size=bank.size)
