"""The racing environment of the paper as pure functions over state pytrees.

Everything is written for one drone; ``jax.vmap`` over ``reset``/``step`` (and over params, for
randomized quadrotors or tracks) batches it. ``step`` auto-resets finished episodes and keeps
``terminated`` (crash, course finished) apart from ``truncated`` (time limit).
"""

from __future__ import annotations

import dataclasses
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
from flax import struct
from jax import Array

from droneracing.core.dynamics import (
    QuadParams,
    QuadState,
    SimConfig,
    hover_state,
    linear_acceleration,
    make_step,
    rotor_command,
)
from droneracing.core.gates import GATE_CRASHES, gate_events
from droneracing.core.observation import GATE_FRAME_OBS_SIZE, GATE_OBS_SIZE, QUAD_OBS_SIZE, observe
from droneracing.core.randomization import Randomization, episode_world
from droneracing.core.rewards import (
    RewardParams,
    RewardTerms,
    approach_reward,
    body_rate_penalty,
    check_extra_names,
    crash_reward,
    extra_values,
    gate_distances,
    progress_reward,
    reward_params,
    safety_reward,
    total_reward,
)
from droneracing.core.track import Track
from droneracing.core.vecmath import quat_from_yaw, quat_mul


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Static settings of the racing environment."""

    sim: SimConfig = SimConfig()
    """Simulator settings (control period, RK4 sub-step, motor lag, drag, the command interface)."""
    latency: int = 0
    """Command latency in whole control periods: the action of step t acts in step t + latency (the
    delay line starts full of the hover command)."""
    randomize: Randomization | None = None
    """Dynamics randomization: every episode flies a quadrotor drawn at its reset (and a latency of
    up to ``randomize.latency`` more periods) around ``params.quad``, which the rate controller keeps
    as its model; None: every episode flies ``params.quad`` itself."""
    observed_actions: int = 0
    """The last K actions the policy took, also observed (K x 4 values after the paper's observation,
    the latest first; the hover command before the first): what a flight controller knows of the
    commands still in its delay line."""
    obs_noise: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    """Standard deviations of the noise on the state the policy observes (the estimator's error):
    position (m), velocity (m/s), attitude (rad, a rotation about a random axis), body rates (rad/s)."""
    num_gates_observed: int = 2
    """N, the number of future gates in the observation (the paper's default is two)."""
    gate_frame_obs: bool = True
    """Also observe position and velocity in the next gate's frame (6 values; not in the paper)."""
    max_steps: int = 500
    """Episode length in control steps before truncation (500 steps = 10 s at 50 Hz)."""
    init: str = "distributed"
    """'distributed': hover around random path-segment centres (or, one draw in num_gates + 1, at
    the race start), or from the state pool or trajectory starts in params; 'start': at rest at
    the track's start."""
    race_start_prob: float = 0.0
    """Share of 'distributed' resets at the race start at rest, drawn before the trajectory, pool
    and hover starts (which share the rest as without it)."""
    init_pos_noise: float = 1.0
    """Half-width (m) of the box around a segment centre where distributed starts are drawn."""
    init_yaw_noise: float = 0.5
    """Half-width (rad) of the heading noise around the direction to the next gate."""
    init_behind: float = 1.0
    """Distributed starts closer than this (m) to the next gate's plane, or past it, are moved
    back along its normal, so that no start sits on a gate plane (e.g. between stacked gates)."""
    bounds_margin: float = 5.0
    """Margin (m) around the track's bounding box; leaving it is a crash, and so is the body touching
    the ground."""
    miss_is_crash: bool = True
    """Crossing the next gate's plane outside its opening (flying past it) is a crash."""
    track_bank: bool = False
    """Each environment flies its own track, drawn at every reset from ``params.bank`` (tracks of
    :mod:`droneracing.core.generate`, all padded to one capacity) and carried in its state; pooled
    starts keep the track they were recorded on. False: every environment flies ``params.track``."""
    extra_terms: tuple[tuple[str, Callable], ...] = ()
    """A user's reward terms, (name, fn) with fn(params, state, new_state, action) -> () pure and for
    one drone; each enters the reward times params.reward.extra[name] (droneracing.core.rewards)."""

    @property
    def delay_line(self) -> int:
        """Past actions the environment keeps: the largest latency an episode may have, or the
        observed actions if more."""
        return max(self.latency + (self.randomize.latency if self.randomize is not None else 0),
                   self.observed_actions)

    @property
    def obs_size(self) -> int:
        return (QUAD_OBS_SIZE + GATE_OBS_SIZE * self.num_gates_observed + GATE_FRAME_OBS_SIZE * self.gate_frame_obs
                + 4 * self.observed_actions)


@struct.dataclass
class StatePool:
    """Initial states sampled from earlier trajectories (distributed initialization, stage two)."""

    quad: QuadState  # batched (P, ...)
    next_gate: Array  # (P,) int
    count: Array  # () int, how many entries are valid
    prob: Array  # () probability that a reset draws from the pool
    track: Track | None = None  # batched (P, ...): the track of each state (EnvConfig.track_bank); else None


@struct.dataclass
class EnvParams:
    """Everything a step reads that is not static: arrays, so each env may have its own."""

    quad: QuadParams
    track: Track
    reward: RewardParams
    pool: StatePool
    demo: StatePool  # fixed states of a given trajectory (droneracing.learning.starts); prob: share of resets
    bank: Track | None = None  # batched (K, ...): tracks drawn from at resets (EnvConfig.track_bank); else None


START_KINDS = ("hover", "pool", "trajectory")
"""Where an episode starts (EnvState.start indexes it): hovering at a segment centre or at the race
start, a state of the pool of earlier rollouts, or a state of a given trajectory (EnvParams.demo)."""
HOVER, POOL, TRAJECTORY = range(len(START_KINDS))


@struct.dataclass
class EnvState:
    """State of one racing episode."""

    quad: QuadState
    acc: Array  # (3,) world-frame linear acceleration, m/s^2 (observed)
    next_gate: Array  # () int, index of the gate to pass next
    gates_passed: Array  # () int, gates passed this episode
    laps: Array  # () int, completed flying laps (closed tracks)
    lap_start: Array  # () s, time of the last crossing of gate 1 (-1 before the first)
    last_lap_time: Array  # () s, duration of the last completed lap (0 before the first)
    time: Array  # () s since the episode started
    steps: Array  # () int, control steps taken
    start: Array  # () int, where the episode started: HOVER, POOL or TRAJECTORY (START_KINDS)
    track: Track | None = None  # the track this episode flies (EnvConfig.track_bank); None: params.track
    world: QuadParams | None = None  # the quadrotor this episode flies (EnvConfig.randomize); None: params.quad
    delay: Array | None = None  # () int, this episode's latency in periods (EnvConfig.delay_line > 0)
    queue: Array | None = None  # (delay_line, A): queue[k] is the action of k + 1 steps ago


@struct.dataclass
class StepInfo:
    """Per-step diagnostics; ``final_obs`` is the observation before an auto-reset."""

    terms: RewardTerms
    gate_passed: Array  # () bool
    gate_index: Array  # () int, the gate that was the target during this step
    gate_offset: Array  # (2,) m, (y, z) in that gate's frame where its plane was crossed
    clearance: Array  # () m, closest approach of the body's surface to any gate frame this step
    command: Array  # (4,) N, the rotor thrusts commanded at the start of this step (after the latency)
    cross_time: Array  # () s, interpolated time at which that plane was crossed
    lap_completed: Array
    lap_time: Array
    crashed: Array
    crash_kind: Array  # () int, why it crashed: an index of CRASHES (0: it did not)
    finished: Array
    final_obs: Array
    final_state: EnvState


class Env(NamedTuple):
    """The environment's pure functions, built for one static EnvConfig."""

    cfg: EnvConfig
    reset: Callable[[Array, EnvParams], tuple[EnvState, Array]]
    step: Callable[[Array, EnvParams, EnvState, Array], tuple]
    observe: Callable[[EnvParams, EnvState], Array]
    reset_to: Callable[[EnvParams, QuadState, Array], tuple[EnvState, Array]]


def empty_pool(quad: QuadParams, size: int = 1) -> StatePool:
    """A pool with room for ``size`` states and none valid (resets never use it)."""
    h = hover_state(quad, jnp.zeros(3), jnp.array([1.0, 0, 0, 0]))
    return StatePool(quad=jax.tree.map(lambda x: jnp.broadcast_to(x, (size,) + x.shape), h),
                     next_gate=jnp.zeros(size, jnp.int32), count=jnp.int32(0), prob=jnp.float32(0.0))


def make_params(quad: QuadParams, track: Track, reward: RewardParams | None = None, pool_size: int = 1,
                demo: StatePool | None = None, bank: Track | None = None) -> EnvParams:
    """EnvParams with default rewards (progress and crash terms), an empty state pool and the
    given trajectory starts (none by default); with a ``bank`` of tracks (batched, the capacity of
    ``track``), the pool has room for the track of each state (EnvConfig.track_bank)."""
    pool = empty_pool(quad, pool_size)
    if bank is not None:
        pool = pool.replace(track=jax.tree.map(lambda x: jnp.broadcast_to(x, (pool_size,) + x.shape), track))
    return EnvParams(quad=quad, track=track, reward=reward or reward_params(), pool=pool,
                     demo=empty_pool(quad) if demo is None else demo, bank=bank)


def course(params: EnvParams, state: EnvState) -> Track:
    """The track an episode flies: its own (EnvConfig.track_bank) or the one of params."""
    return params.track if state.track is None else state.track


def draw_track(key: Array, bank: Track) -> Track:
    """One track of a bank, uniformly."""
    i = jax.random.randint(key, (), 0, bank.pos.shape[0])
    return jax.tree.map(lambda x: x[i], bank)


def demo_pool(quad: QuadState, next_gate: Array, prob: float) -> StatePool:
    """A fixed pool of trajectory states (batched QuadState, next gate of each) drawn with ``prob``."""
    return StatePool(quad=quad, next_gate=jnp.asarray(next_gate, jnp.int32), count=jnp.int32(next_gate.shape[0]),
                     prob=jnp.float32(prob))


def start_shares(pool: StatePool, demo: StatePool) -> tuple[Array, Array]:
    """(share of resets from ``demo``, share from ``pool``): demo.prob of them from the trajectory
    states, pool.prob of the rest from the pool; a source without valid states has share 0."""
    p_demo = jnp.where(demo.count > 0, demo.prob, 0.0)
    p_pool = jnp.where(pool.count > 0, (1.0 - p_demo) * pool.prob, 0.0)
    return p_demo, p_pool


def action_to_thrust(quad: QuadParams, action: Array) -> Array:
    """Map actions in [-1, 1] to rotor thrusts in [thrust_min, thrust_max] (N)."""
    a = jnp.clip(action, -1.0, 1.0)
    return quad.thrust_min + 0.5 * (a + 1.0) * (quad.thrust_max - quad.thrust_min)


def thrust_to_action(quad: QuadParams, thrust: Array) -> Array:
    """Inverse of :func:`action_to_thrust`."""
    return 2.0 * (thrust - quad.thrust_min) / (quad.thrust_max - quad.thrust_min) - 1.0


def previous_centre(track: Track, next_gate: Array) -> Array:
    """Start of the path segment that ends at ``next_gate``: the previous gate, or the start."""
    prev = track.pos[(next_gate - 1) % track.num_gates]
    return prev if track.closed else jnp.where(next_gate == 0, track.start_pos, prev)


def _initial_state(params: EnvParams, quad: QuadState, next_gate: Array, start: Array,
                   track: Track | None = None) -> EnvState:
    z, zi = jnp.float32(0.0), jnp.int32(0)
    return EnvState(quad=quad, acc=jnp.zeros(3), next_gate=jnp.asarray(next_gate, jnp.int32), gates_passed=zi,
                    laps=zi, lap_start=jnp.float32(-1.0), last_lap_time=z, time=z, steps=zi,
                    start=jnp.asarray(start, jnp.int32), track=track)


def world(params: EnvParams, state: EnvState) -> QuadParams:
    """The quadrotor an episode flies: its drawn one (EnvConfig.randomize) or params.quad."""
    return params.quad if state.world is None else state.world


def hover_action(sim: SimConfig, quad: QuadParams) -> Array:
    """(4,) the action that holds ``quad`` in hover: every rotor at hover thrust, or the collective
    thrust of hover at zero body rates."""
    hover = thrust_to_action(quad, quad.mass * quad.gravity / 4.0)
    return jnp.full(4, hover) if sim.action == "rotor" else jnp.stack([hover, 0.0, 0.0, 0.0])


def action_to_command(sim: SimConfig, model: QuadParams, flown: QuadParams, action: Array) -> Array:
    """The simulator's command of an action in [-1, 1]: rotor thrusts in ``flown``'s range (a
    rotor command is a share of the rotor's thrust), or, in 'rate' mode, the collective thrust of
    four rotors at ``model``'s thrust for action[0] (the controller's model) and body rates
    ``action[1:] * sim.max_rate``."""
    a = jnp.clip(action, -1.0, 1.0)
    if sim.action == "rotor":
        return action_to_thrust(flown, a)
    collective = 4.0 * action_to_thrust(model, a[0]) / model.mass
    return jnp.concatenate([collective[None], a[1:] * jnp.asarray(sim.max_rate, jnp.float32)])


def state_noise(key: Array, quad: QuadState, std: tuple[float, float, float, float]) -> QuadState:
    """``quad`` with Gaussian noise of standard deviations ``std`` (position, velocity, attitude as a
    rotation vector, body rates) added: what a state estimator reports."""
    k_pos, k_vel, k_att, k_rate = jax.random.split(key, 4)
    rotvec = std[2] * jax.random.normal(k_att, (3,))
    angle = jnp.linalg.norm(rotvec)
    axis = rotvec / jnp.maximum(angle, 1e-12)
    dq = jnp.concatenate([jnp.cos(0.5 * angle)[None], jnp.sin(0.5 * angle) * axis])
    return quad.replace(pos=quad.pos + std[0] * jax.random.normal(k_pos, (3,)),
                        vel=quad.vel + std[1] * jax.random.normal(k_vel, (3,)),
                        quat=quat_mul(quad.quat, dq), ang_vel=quad.ang_vel + std[3] * jax.random.normal(k_rate, (3,)))


def nominal_config(cfg: EnvConfig) -> EnvConfig:
    """``cfg`` without dynamics randomization and observation noise: the world every evaluation flies
    (fixed latency, motor lag, drag and the command interface stay)."""
    return dataclasses.replace(cfg, randomize=None, obs_noise=(0.0, 0.0, 0.0, 0.0))


def _start_quad(key: Array, params: EnvParams, t: Track) -> tuple:
    hover = hover_state(params.quad, t.start_pos, quat_from_yaw(t.start_yaw))
    return hover, jnp.int32(0), jnp.int32(HOVER), t


def _select(pred: Array, a, b):
    return jax.tree.map(lambda x, y: jnp.where(pred, x, y), a, b)


def _distributed_quad(cfg: EnvConfig, key: Array, params: EnvParams, t: Track) -> tuple:
    """At rest at the race start of track ``t`` with probability cfg.race_start_prob; else a
    trajectory state with probability demo.prob; else with probability pool.prob a pooled
    state, else hovering around a random segment centre of ``t``. Returns (quad, next gate,
    start kind, the track of the state: the pooled state's, params.track for a trajectory state,
    else ``t``)."""
    pool, demo, fresh = params.pool, params.demo, t
    k_gate, k_pos, k_yaw, k_use, k_pick = jax.random.split(key, 5)
    # One draw in num_gates + 1 is the race start itself (at rest, heading at gate 1): evaluations
    # start there, and on a circuit no segment centre is near it.
    pick_gate = jax.random.randint(k_gate, (), 0, t.num_gates + 1)
    at_start = pick_gate == t.num_gates
    gate = jnp.where(at_start, 0, pick_gate)
    centre = 0.5 * (previous_centre(t, gate) + t.pos[gate])
    pos = centre + jax.random.uniform(k_pos, (3,), minval=-cfg.init_pos_noise, maxval=cfg.init_pos_noise)
    ahead = jnp.dot(pos - t.pos[gate], t.normal[gate]) + cfg.init_behind
    pos = pos - jnp.maximum(ahead, 0.0) * t.normal[gate]
    pos = pos.at[2].set(jnp.maximum(pos[2], 0.5))
    d = t.pos[gate] - pos
    yaw = jnp.arctan2(d[1], d[0]) + jax.random.uniform(k_yaw, (), minval=-cfg.init_yaw_noise, maxval=cfg.init_yaw_noise)
    pos = jnp.where(at_start, t.start_pos, pos)
    yaw = jnp.where(at_start, t.start_yaw, yaw)
    hover = hover_state(params.quad, pos, quat_from_yaw(yaw))
    pick = jax.random.randint(k_pick, (), 0, jnp.maximum(pool.count, 1))
    pick_demo = jax.random.randint(jax.random.fold_in(k_pick, 1), (), 0, jnp.maximum(demo.count, 1))
    p_demo, p_pool = start_shares(pool, demo)
    u = jax.random.uniform(k_use)
    use_demo = u < p_demo
    use_pool = ~use_demo & (u < p_demo + p_pool)
    pooled = jax.tree.map(lambda x: x[pick], pool.quad)
    shown = jax.tree.map(lambda x: x[pick_demo], demo.quad)
    quad = jax.tree.map(lambda a, b, c: jnp.where(use_demo, a, jnp.where(use_pool, b, c)), shown, pooled, hover)
    if pool.track is not None:
        t = _select(use_demo, params.track, _select(use_pool, jax.tree.map(lambda x: x[pick], pool.track), t))
    next_gate = jnp.where(use_demo, demo.next_gate[pick_demo], jnp.where(use_pool, pool.next_gate[pick], gate))
    start = jnp.where(use_demo, TRAJECTORY, jnp.where(use_pool, POOL, HOVER)).astype(jnp.int32)
    if cfg.race_start_prob:  # a draw of its own key, so that the others are those of a run without it
        race = jax.random.uniform(jax.random.fold_in(key, RACE_START_KEY)) < cfg.race_start_prob
        rest = hover_state(params.quad, fresh.start_pos, quat_from_yaw(fresh.start_yaw))
        quad = jax.tree.map(lambda a, b: jnp.where(race, a, b), rest, quad)
        next_gate = jnp.where(race, 0, next_gate)
        start = jnp.where(race, HOVER, start).astype(jnp.int32)
        t = _select(race, fresh, t) if pool.track is not None else t
    return quad, next_gate, start, t


RACE_START_KEY = 0x5747
"""Folded into a reset's key for the draw of EnvConfig.race_start_prob."""
NOISE_KEY = 0x0B5
"""Folded into a reset's or step's key for the observation noise (EnvConfig.obs_noise)."""


CRASHES = (*GATE_CRASHES, "ground", "out of bounds")
"""Why a step crashed (StepInfo.crash_kind indexes it): a gate's (droneracing.core.gates.GATE_CRASHES),
the body touching the ground, or the centre beyond ``bounds_margin`` of the box of the gates and the start."""
GROUND, OUT_OF_BOUNDS = CRASHES.index("ground"), CRASHES.index("out of bounds")


def _out_of_bounds(track: Track, pos: Array, margin: float) -> Array:
    pts = jnp.concatenate([track.pos, track.start_pos[None]])
    lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    return jnp.any(pos < lo) | jnp.any(pos > hi)


def make_env(cfg: EnvConfig = EnvConfig()) -> Env:
    """Build the environment's functions for a static config."""
    sim_step = make_step(cfg.sim)
    dt = cfg.sim.ctrl_dt
    check_extra_names(tuple(name for name, _ in cfg.extra_terms))
    if cfg.init not in ("distributed", "start"):
        raise ValueError(f"EnvConfig.init must be 'distributed' or 'start', got {cfg.init!r}")

    def init_quad(key, params):
        if cfg.track_bank:
            # A key of its own, so that the other draws are those of a single-track run.
            track = draw_track(jax.random.fold_in(key, 0x7AC), params.bank)
        else:
            track = params.track
        if cfg.init == "start":
            out = _start_quad(key, params, track)
        else:
            out = _distributed_quad(cfg, key, params, track)
        return out if cfg.track_bank else (*out[:3], None)

    noisy = any(cfg.obs_noise)
    if len(cfg.obs_noise) != 4 or min(cfg.obs_noise) < 0.0:
        raise ValueError(f"EnvConfig.obs_noise must be four standard deviations >= 0, got {cfg.obs_noise}")
    if cfg.latency < 0:
        raise ValueError(f"EnvConfig.latency must be >= 0 control periods, got {cfg.latency}")

    def observe_state(params: EnvParams, state: EnvState) -> Array:
        obs = observe(course(params, state), state.quad, state.acc, state.next_gate, cfg.num_gates_observed,
                      cfg.gate_frame_obs)
        if not cfg.observed_actions:
            return obs
        return jnp.concatenate([obs, state.queue[:cfg.observed_actions].reshape(-1)])

    def observed(key: Array, params: EnvParams, state: EnvState) -> Array:
        """What the policy observes: the state, through the estimator's noise if there is any."""
        if not noisy:
            return observe_state(params, state)
        quad = state_noise(jax.random.fold_in(key, NOISE_KEY), state.quad, cfg.obs_noise)
        return observe_state(params, state.replace(quad=quad))

    def draw_world(key: Array | None, params: EnvParams) -> tuple[QuadParams | None, Array | None]:
        """(the episode's quadrotor, its latency): drawn from ``key``, or the nominal ones without a key."""
        if cfg.randomize is None:
            w, extra = None, jnp.int32(0)
        elif key is None:
            w, extra = params.quad, jnp.int32(0)
        else:
            w, extra = episode_world(cfg.randomize, key, params.quad)
        return w, (cfg.latency + extra if cfg.delay_line else None)

    def start_state(params: EnvParams, quad: QuadState, next_gate: Array, start: Array, track: Track | None,
                    w: QuadParams | None, delay: Array | None) -> EnvState:
        flown = params.quad if w is None else w
        queue = None if delay is None else jnp.broadcast_to(hover_action(cfg.sim, params.quad),
                                                            (cfg.delay_line, 4))
        # Pooled starts are in flight: their observed acceleration is not zero.
        return _initial_state(params, quad, next_gate, start, track).replace(
            acc=linear_acceleration(flown, quad, cfg.sim.drag), world=w, delay=delay, queue=queue)

    def reset_to(params: EnvParams, quad: QuadState, next_gate: Array,
                 start: Array = HOVER, track: Track | None = None) -> tuple[EnvState, Array]:
        state = start_state(params, quad, next_gate, start, track, *draw_world(None, params))
        return state, observe_state(params, state)

    def reset(key: Array, params: EnvParams) -> tuple[EnvState, Array]:
        w, delay = draw_world(key, params)
        quad, next_gate, start, track = init_quad(key, params if w is None else params.replace(quad=w))
        state = start_state(params, quad, next_gate, start, track, w, delay)
        return state, observed(key, params, state)

    def delayed(state: EnvState, action: Array) -> tuple[Array, Array | None]:
        """(the action that acts this step, the delay line after it)."""
        if state.queue is None:
            return action, None
        line = jnp.concatenate([action[None], state.queue])  # line[k]: the action of k steps ago
        return line[state.delay], line[:-1]

    def advance(params: EnvParams, state: EnvState, action: Array) -> tuple[EnvState, RewardTerms, tuple]:
        track, gate = course(params, state), state.next_gate
        flown = world(params, state)
        acting, queue = delayed(state, jnp.clip(action, -1.0, 1.0))
        cmd = action_to_command(cfg.sim, params.quad, flown, acting)
        quad = sim_step(flown, state.quad, cmd, params.quad)
        p0, p1 = state.quad.pos, quad.pos
        event = gate_events(track, gate, p0, p1, params.quad.radius, cfg.miss_is_crash)
        kind = jnp.where(event.crashed, event.kind, jnp.where(p1[2] < params.quad.radius, GROUND, jnp.where(
            _out_of_bounds(track, p1, cfg.bounds_margin), OUT_OF_BOUNDS, 0)))
        crashed = kind > 0
        passed = event.passed & ~crashed
        centre, normal, size = track.pos[gate], track.normal[gate], track.size[gate]
        d_plane, d_axis = gate_distances(p1, centre, normal)
        terms = RewardTerms(
            progress=progress_reward(p0, p1, previous_centre(track, gate), centre),
            approach=approach_reward(p0, p1, centre, normal, params.reward.funnel),
            safety=safety_reward(d_plane, d_axis, params.reward.d_max, size),
            body_rate=body_rate_penalty(quad.ang_vel),
            crash=jnp.where(crashed, crash_reward(p1, centre, size), 0.0),
            collision=-crashed.astype(jnp.float32), impact=jnp.where(crashed, -jnp.linalg.norm(quad.vel), 0.0),
            gate=passed.astype(jnp.float32))
        # Laps are timed at the crossing of gate 1, interpolated within the control period.
        # Time from the step count, not by summing dt: float32 sums drift by ms over a race.
        t_cross = (state.steps + event.frac) * dt
        lap_done = passed & (gate == 0) & (state.lap_start >= 0.0)
        lap_time = jnp.where(lap_done, t_cross - state.lap_start, state.last_lap_time)
        finished = passed & (gate == track.num_gates - 1) & (not track.closed)
        new = EnvState(
            quad=quad, acc=linear_acceleration(flown, quad, cfg.sim.drag),
            next_gate=jnp.where(passed, (gate + 1) % track.num_gates, gate),
            gates_passed=state.gates_passed + passed, laps=state.laps + lap_done,
            lap_start=jnp.where(passed & (gate == 0), t_cross, state.lap_start), last_lap_time=lap_time,
            time=(state.steps + 1) * dt, steps=state.steps + 1, start=state.start,
            track=state.track, world=state.world, delay=state.delay, queue=queue)
        terms = terms.replace(extra=extra_values(cfg.extra_terms, params, state, new, action))
        command = rotor_command(cfg.sim, flown, state.quad.ang_vel, cmd, params.quad)
        return new, terms, (passed, lap_done, crashed, finished, event.replace(kind=kind), command)

    def step(key: Array, params: EnvParams, state: EnvState, action: Array):
        """Returns (state, obs, reward, terminated, truncated, info); finished episodes restart."""
        new, terms, (passed, lap_done, crashed, finished, event, command) = advance(params, state, action)
        terminated = crashed | finished
        truncated = (new.steps >= cfg.max_steps) & ~terminated
        final_obs = observed(jax.random.fold_in(key, 1), params, new)
        reset_state, reset_obs = reset(key, params)
        done = terminated | truncated
        next_state = jax.tree.map(lambda a, b: jnp.where(done, a, b), reset_state, new)
        obs = jnp.where(done, reset_obs, final_obs)
        info = StepInfo(terms=terms, gate_passed=passed, gate_index=state.next_gate, gate_offset=event.offset,
                        clearance=event.clearance, command=command,
                        cross_time=(state.steps + event.frac) * dt,
                        lap_completed=lap_done, lap_time=new.last_lap_time,
                        crashed=crashed, crash_kind=event.kind, finished=finished, final_obs=final_obs,
                        final_state=new)
        return next_state, obs, total_reward(params.reward, terms), terminated, truncated, info

    return Env(cfg=cfg, reset=reset, step=step, observe=observe_state, reset_to=reset_to)
