"""The environment parameters a training run starts from: its reward weights, the state pool, the
trajectory starts and, with a track sampler, the first bank of tracks."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from droneracing.core.dynamics import QuadParams
from droneracing.core.env import EnvParams, demo_pool, make_params
from droneracing.core.rewards import reward_params
from droneracing.core.track import Track
from droneracing.learning.config import PPOConfig
from droneracing.learning.tracks import draw_bank, initial_level, make_sampler


def build_env_params(cfg: PPOConfig, track: Track, quad: QuadParams, starts: tuple | None = None) -> EnvParams:
    """EnvParams with the config's reward weights, a pool with room for one state per env and the
    trajectory starts (batched QuadState, next gates) drawn with cfg.init_trajectory_prob; with a
    track sampler, a first bank of cfg.track_bank tracks at the initial level."""
    reward = reward_params(progress=cfg.progress, approach=cfg.approach, safety=cfg.safety,
                           body_rate=cfg.body_rate.start, crash=cfg.crash, crash_penalty=cfg.crash_penalty.start,
                           crash_speed=cfg.crash_speed.start, gate_bonus=cfg.gate_bonus, d_max=cfg.d_max,
                           funnel=cfg.approach_funnel)
    demo = None if starts is None else demo_pool(*starts, 0.0)  # drawn once the pool is on (refresh_pool)
    sampler = make_sampler(cfg, track)
    bank = None if sampler is None else draw_bank(sampler, jax.random.PRNGKey(0), jnp.float32(initial_level(cfg)),
                                                  cfg.track_bank)
    return make_params(quad, track, reward, pool_size=cfg.num_envs, demo=demo, bank=bank)
