"""The one place that builds the racing environment of a track and a quadrotor from a run's settings.

Every environment the package flies (the trainer's, the evaluation's, the exported policy's check,
the Gymnasium adapter's) comes from :func:`environment`, :func:`env_config` and :func:`track_and_quad`
applied to one settings object: a learning config (``PPOConfig``) or anything with the same fields
(:class:`EnvSettings`). The environment's defaults live in :class:`~droneracing.core.env.EnvConfig`
alone; the learning config takes its environment fields' defaults from there.
"""

from __future__ import annotations

from typing import Protocol

import jax
import jax.numpy as jnp

from droneracing.core.dynamics import QuadParams, SimConfig, paper_quad
from droneracing.core.env import Env, EnvConfig, make_env
from droneracing.core.generate import random_track
from droneracing.core.randomization import Randomization
from droneracing.core.track import DEFAULT_GATE_SIZE, Track, get_track

RANDOM_TWR = 6.4
"""Thrust-to-weight ratio of the quadrotor on random tracks, unless the settings' twr says otherwise
(the paper's)."""
FILE_TWR = 3.3
"""Thrust-to-weight ratio of the quadrotor on a track file that gives none."""


class EnvSettings(Protocol):
    """The fields of a run's settings that fix its environment (``PPOConfig`` has them all)."""

    track: str
    track_sampler: str  # "fixed", "perturbed" or "random"
    random_gates: int
    gate_size: float | None
    twr: float | None
    max_episode_steps: int
    init: str
    race_start_prob: float
    bounds_margin: float
    gate_frame_obs: bool
    num_gates_observed: int
    action: str  # "rotor" or "rate"
    motor_lag: bool
    drag: bool
    latency: int
    observed_actions: int
    obs_noise: tuple[float, ...]
    randomization: Randomization | None  # the dynamics randomization, None: off


_random_course = jax.jit(random_track, static_argnums=(1,))
"""random_track compiled (one compile per gate count, kept in JAX's persistent cache), not op by op."""


def track_and_quad(s: EnvSettings) -> tuple[Track, QuadParams]:
    """The settings' nominal track and the paper's quadrotor at ``s.twr``, else the track's
    thrust-to-weight ratio (FILE_TWR if it has none). On random tracks the nominal track is one random
    course of full complexity (it fixes the gate count and size) and the ratio is RANDOM_TWR unless
    ``s.twr`` is set. ``s.gate_size``, if set, replaces every gate's size."""
    if s.track_sampler == "random":
        track = _random_course(jax.random.PRNGKey(0), s.random_gates, 1.0, size=s.gate_size or DEFAULT_GATE_SIZE)
        return track, paper_quad(s.twr or RANDOM_TWR)
    track, meta = get_track(s.track)
    if s.gate_size:
        track = track.replace(size=jnp.full_like(track.size, s.gate_size))
    return track, paper_quad(s.twr or meta.get("thrust_to_weight", FILE_TWR))


def env_config(s: EnvSettings, **extra) -> EnvConfig:
    """The environment's static config under the settings (``extra``: other EnvConfig fields, e.g. a
    user's reward terms); each environment draws its own track from a bank with a track sampler."""
    sim = SimConfig(motor_lag=s.motor_lag, drag=s.drag, action=s.action)
    return EnvConfig(sim=sim, max_steps=s.max_episode_steps, init=s.init, race_start_prob=s.race_start_prob,
                     bounds_margin=s.bounds_margin, gate_frame_obs=s.gate_frame_obs,
                     num_gates_observed=s.num_gates_observed, track_bank=s.track_sampler != "fixed",
                     latency=s.latency, observed_actions=s.observed_actions, randomize=s.randomization,
                     obs_noise=tuple(map(float, s.obs_noise)), **extra)


def environment(s: EnvSettings, **extra) -> Env:
    """The environment under the settings: ``make_env(env_config(s, **extra))``."""
    return make_env(env_config(s, **extra))
