"""make_train(cfg) -> Trainer whose ``train(key)`` is pure (jit it, or vmap it over seeds).

One update = rollout of all envs for num_steps (vmap at the edge) + GAE + num_epochs of minibatch
SGD, all in one jitted function. With cfg.num_devices > 1, ``parallel.make_chunk`` runs the same update
data-parallel under ``shard_map``: each device steps its share of the envs, the rollouts' logs,
pool states and observations are gathered so that everything but the envs stays replicated, and
the minibatch gradients are averaged over devices.

The paper's training ingredients live inside the update too, as arrays in the carried EnvParams:
the body-rate penalty weight drops to zero after the initial stage, and once episodes crash
rarely enough the state pool is refilled from each rollout and drawn from with probability
``pool_prob`` (distributed initialization, stage two).
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct
from jax import Array

from droneracing.core.build import env_config, environment, track_and_quad
from droneracing.core.dynamics import QuadParams, paper_quad
from droneracing.core.env import (
    HOVER,
    TRAJECTORY,
    Env,
    EnvParams,
    EnvState,
    start_shares,
    thrust_to_action,
)
from droneracing.core.rewards import ExtraTerm, split_extra_terms, weighted_terms
from droneracing.core.track import Track, course_length
from droneracing.learning.config import PPOConfig
from droneracing.learning.env_params import build_env_params
from droneracing.learning.networks import (
    ActorCritic,
    RunningStats,
    floored,
    gaussian_log_prob,
    init_stats,
    noise_basis,
    normalize,
    sample_action,
    update_stats,
)
from droneracing.learning.pool import refresh_pool
from droneracing.learning.ppo import Batch, Transition, gae, update_epochs
from droneracing.learning.tracks import (
    at_full_level,
    draw_bank,
    initial_level,
    make_sampler,
    next_level,
    no_crashes,
    pick_replayed,
    remember_crashes,
    replay_slots,
    with_replayed,
)


@struct.dataclass
class TrainState:
    """Everything carried from one update to the next."""

    net_params: dict
    opt_state: optax.OptState
    stats: RunningStats
    env_params: EnvParams  # shared by all envs; its reward weights and pool change during training
    env_state: EnvState  # batched (num_envs, ...)
    obs: Array  # (num_envs, obs) raw observations
    key: Array
    update: Array  # () int, updates done
    steps: Array  # () int, environment steps done
    crash_ema: Array  # () running fraction of finished episodes started hovering that ended in a crash
    level: Array  # () level of the perturbed or random tracks drawn (cfg.track_sampler; the curriculum moves it)
    full_steps: Array  # () int, steps done when the level first reached cfg.track_level; -1 before
    avg_params: dict  # moving average of net_params (cfg.policy_average; net_params' initial values when off)
    avg_count: Array  # () int, updates in avg_params (0: none, as after any update without the average)


class Trainer(NamedTuple):
    """The trainer's pure functions and the objects they were built from."""

    cfg: PPOConfig
    env: Env
    model: ActorCritic
    env_params: EnvParams
    init: Callable[[Array], TrainState]
    update: Callable[[TrainState], tuple[TrainState, dict]]
    train: Callable[[Array], tuple[TrainState, dict]]


def rollout(key: Array, env: Env, apply_fn: Callable, ts: TrainState, cfg: PPOConfig):
    """Step all envs num_steps times with the policy ``apply_fn`` (the model's apply, with this update's
    noise floor); returns (env_state, obs, Transition, per-step info, pooled states,
    crash memory): the memory (:func:`droneracing.learning.tracks.remember_crashes`) holds each env's last
    course it crashed on in this rollout when replay_slots(cfg) > 0, else it is None."""
    step = jax.vmap(env.step, in_axes=(0, None, 0, 0))
    basis = noise_basis(cfg.noise_in_rotor_modes)
    replay = replay_slots(cfg) > 0

    def body(carry, k):
        env_state, obs, memory = carry
        k_act, k_env = jax.random.split(k)
        norm_obs = normalize(ts.stats, obs)
        mean, log_std, value = apply_fn(ts.net_params, norm_obs)
        action = sample_action(k_act, mean, log_std, basis)
        keys = jax.random.split(k_env, obs.shape[0])
        nxt, obs2, reward, term, trunc, info = step(keys, ts.env_params, env_state, jnp.clip(action, -1.0, 1.0))
        final_value = apply_fn(ts.net_params, normalize(ts.stats, info.final_obs))[2]
        tr = Transition(obs=norm_obs, action=action, log_prob=gaussian_log_prob(mean, log_std, action, basis),
                        value=value, reward=reward * cfg.reward_scale, terminated=term, truncated=trunc,
                        final_value=final_value)
        logged = (info.terms, info.crashed, term | trunc, info.lap_completed, info.lap_time, info.gate_passed,
                  env_state.start)
        if replay:
            memory = remember_crashes(memory, info.crashed, info.final_state.track)
        return (nxt, obs2, memory), (tr, obs, logged, (env_state.quad, env_state.next_gate))

    memory = no_crashes(ts.env_state.track) if replay else None
    (env_state, obs, memory), (tr, raw_obs, logged, pooled) = jax.lax.scan(
        body, (ts.env_state, ts.obs, memory), jax.random.split(key, cfg.num_steps))
    return env_state, obs, tr, raw_obs, logged, pooled, memory


def rollout_metrics(env_params: EnvParams, logged, cfg: PPOConfig) -> dict:
    """Per-update means: weighted reward terms, crash ratio, lap time of laps completed, gate rate.

    Episodes started from trajectory states (cfg.init_trajectory) are counted apart: they crash far
    more often, and counted in, they would keep the crash ratio high. The crash ratio and gate
    success of episodes started hovering (``*_hover``) are what switch the state pool
    (:func:`droneracing.learning.pool.refresh_pool`): measured over all episodes, the pool's own starts would move them.
    """
    terms, crashed, done, lap_done, lap_time, gate_passed, start = logged
    shown, hover = start == TRAJECTORY, start == HOVER
    m = {f"reward/{name}": v.mean() for name, v in weighted_terms(env_params.reward, terms).items()}
    m["reward/total"] = sum(m.values())
    own, shown_done = done & ~shown, done & shown
    m["episode/count"] = own.sum().astype(jnp.float32)
    m["episode/crash_ratio"] = (crashed & ~shown).sum() / jnp.maximum(own.sum(), 1)
    m["episode/count_trajectory"] = shown_done.sum().astype(jnp.float32)
    m["episode/crash_ratio_trajectory"] = (crashed & shown).sum() / jnp.maximum(shown_done.sum(), 1)
    m["episode/lap_time"] = jnp.where(lap_done.any(), (lap_time * lap_done).sum() / jnp.maximum(lap_done.sum(), 1),
                                      jnp.nan)
    m["episode/gates_per_s"] = gate_passed.mean() / env_config(cfg).sim.ctrl_dt
    passes = (gate_passed & ~shown).sum()
    encounters = passes + (crashed & ~shown).sum()
    m["episode/gate_success"] = passes / jnp.maximum(encounters, 1)
    m["episode/gate_crash_ratio"] = jnp.where(encounters > 0, 1.0 - m["episode/gate_success"], 1.0)
    hover_done, hover_crashes, hover_passes = done & hover, (crashed & hover).sum(), (gate_passed & hover).sum()
    m["episode/count_hover"] = hover_done.sum().astype(jnp.float32)
    m["episode/crash_ratio_hover"] = hover_crashes / jnp.maximum(hover_done.sum(), 1)
    m["episode/gate_success_hover"] = hover_passes / jnp.maximum(hover_passes + hover_crashes, 1)
    m["weights/body_rate"] = env_params.reward.body_rate
    m["weights/crash_penalty"] = env_params.reward.crash_penalty
    m["weights/crash_speed"] = env_params.reward.crash_speed
    m["weights/gate_size_m"] = (env_params.track if env_params.bank is None else env_params.bank).size.mean()
    m["pool/trajectory_prob"], m["pool/prob"] = start_shares(env_params.pool, env_params.demo)  # as drawn
    return m


def full_steps_for(cfg: PPOConfig, ts: TrainState) -> Array:
    """``ts.full_steps`` for a resumed run whose ceiling cfg.track_level differs from the one the count
    was for: kept where the level is already at the new ceiling and the count was started, else -1, so
    that the schedules on the 'full_level' clock start again when the level first reaches the new
    ceiling (as in a new run at that level)."""
    return jnp.where(at_full_level(cfg, ts.level) & (ts.full_steps >= 0), ts.full_steps, -1).astype(jnp.int32)


def schedule_steps(cfg: PPOConfig, steps: Array, full_steps: Array) -> Array:
    """The step count the lr, crash_penalty, crash_speed and gate_scale schedules follow
    (cfg.schedule_clock): ``steps``, or the steps since the curriculum's level first reached
    cfg.track_level (``full_steps``; -1: not yet, so 0 and the schedules hold their start values)."""
    if cfg.schedule_clock == "steps":
        return steps
    return jnp.where(full_steps >= 0, steps - full_steps, 0)


REFERENCE_TWR = 3.3


def noise_shift(quad: QuadParams) -> float:
    """Offset added to the configured log stds, ln(3.3 m g / 4 / (f_max - f_min)).

    The config's stds are for a thrust-to-weight ratio of 3.3; on other quadrotors they are scaled
    so that the exploration noise is the same in newtons (actions span f_min..f_max).
    """
    reference = REFERENCE_TWR * float(quad.mass) * float(quad.gravity) / 4.0
    shift = math.log(reference / (float(quad.thrust_max) - float(quad.thrust_min)))
    return 0.0 if abs(shift) < 1e-6 else shift  # float32 parameters: exactly 0 at TWR 3.3


REPLAY_KEY = 0x5E91A7
"""Folded into an update's pool key for the draws of track replay (apart from the pool's and the bank's)."""


def learning_rate(cfg: PPOConfig, steps: Array | None = None):
    """The learning rate: with a schedule, cfg.lr at ``steps`` environment steps (the train state's
    count, so that a resumed run with other batch sizes stays on it); else a function of the
    optimizer's count (one per minibatch) annealing the constant linearly to 10% over total_steps
    (anneal_lr), or the constant."""
    if not cfg.lr.constant:
        return cfg.lr.at(steps)
    if cfg.anneal_lr:
        return optax.linear_schedule(cfg.lr.start, 0.1 * cfg.lr.start,
                                     cfg.num_updates * cfg.num_epochs * cfg.num_minibatches)
    return cfg.lr.start


def _optimizer(cfg: PPOConfig, lr) -> optax.GradientTransformation:
    """Gradient clipping and Adam at ``lr`` (of :func:`learning_rate`); its state has the same shape
    at any step (a schedule's rate enters as a function, like the annealed constant's)."""
    rate = (lambda _: lr) if not cfg.lr.constant else lr
    return optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(rate, eps=1e-5))


def policy_model(cfg: PPOConfig, quad: QuadParams) -> ActorCritic:
    """The actor-critic of a config for a quadrotor: its action offset is the hover command (every rotor's
    hover thrust, or the collective thrust of hover at zero body rates) and its noise is scaled to the
    quadrotor (:func:`noise_shift`)."""
    hover = float(thrust_to_action(quad, quad.mass * quad.gravity / 4.0))
    shift = noise_shift(quad)
    bias = hover if cfg.action == "rotor" else (hover, 0.0, 0.0, 0.0)
    return ActorCritic(hidden=tuple(cfg.hidden), init_log_std=cfg.init_log_std + shift,
                       min_log_std=cfg.min_log_std.lowest + shift, action_bias=bias, tanh_mean=cfg.tanh_mean)


def make_train(cfg: PPOConfig, track: Track | None = None, quad: QuadParams | None = None,
               starts: tuple | None = None, extra_terms: dict[str, tuple[ExtraTerm, float]] | None = None) -> Trainer:
    """Build the trainer for a config (the track by name from cfg unless given); ``starts``: the
    states of cfg.init_trajectory (:func:`droneracing.learning.starts.trajectory_starts`), if any;
    ``extra_terms``: the user's reward terms, {name: (fn, weight)} (:mod:`droneracing.core.rewards`)."""
    if track is None:
        track, default_quad = track_and_quad(cfg)
        quad = quad or default_quad
    quad = quad or paper_quad()
    term_fns, term_weights = split_extra_terms(extra_terms)
    env = environment(cfg, extra_terms=term_fns)
    model = policy_model(cfg, quad)
    shift = noise_shift(quad)
    sampler = make_sampler(cfg, track)
    n_replay = replay_slots(cfg)
    env_params0 = build_env_params(cfg, track, quad, starts)
    env_params0 = env_params0.replace(reward=env_params0.reward.replace(extra=term_weights))
    tx = _optimizer(cfg, learning_rate(cfg, jnp.int32(0)))

    def init(key: Array) -> TrainState:
        k_net, k_env, key = jax.random.split(key, 3)
        env_state, obs = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k_env, cfg.num_envs), env_params0)
        net_params = model.init(k_net, obs[0])
        return TrainState(net_params=net_params, opt_state=tx.init(net_params), stats=init_stats(obs.shape[-1]),
            env_params=env_params0, env_state=env_state, obs=obs, key=key,
            update=jnp.int32(0), steps=jnp.int32(0), crash_ema=jnp.float32(1.0),
            level=jnp.float32(initial_level(cfg)),
            full_steps=jnp.where(at_full_level(cfg, initial_level(cfg)), 0, -1).astype(jnp.int32),
            avg_params=net_params, avg_count=jnp.int32(0))

    def update(ts: TrainState, axis_name: str | None = None) -> tuple[TrainState, dict]:
        """One PPO update; under shard_map (``axis_name`` given) ts.env_state and ts.obs are this
        device's share of the envs and everything else is replicated."""
        key, k_roll, k_sgd, k_pool = jax.random.split(ts.key, 4)
        def gather(x):
            return x
        if axis_name is not None:
            shard = jax.lax.axis_index(axis_name)
            k_roll, k_sgd = jax.random.fold_in(k_roll, shard), jax.random.fold_in(k_sgd, shard)
            def gather(x):
                return jax.tree.map(lambda a: jax.lax.all_gather(a, axis_name, axis=1, tiled=True), x)
        # What the config decides comes from it at every update, never from the carried state, so that
        # a resumed run trains with the weights its (possibly changed) config says; only the pools carry.
        body_rate = cfg.body_rate.at(ts.steps)
        clock = schedule_steps(cfg, ts.steps, ts.full_steps)
        scale = cfg.gate_scale.at(clock)
        bank = ts.env_params.bank
        if sampler is not None:  # a fresh bank of tracks at the current level, the same on every device
            bank = draw_bank(sampler, jax.random.fold_in(k_pool, 1), ts.level, cfg.track_bank)
            bank = bank.replace(size=bank.size * scale)
            if n_replay:  # the replay slots: courses picked at the end of the last update
                bank = with_replayed(bank, ts.env_params.bank, n_replay)
        ts = ts.replace(env_params=ts.env_params.replace(
            quad=env_params0.quad,
            reward=env_params0.reward.replace(body_rate=body_rate, crash_penalty=cfg.crash_penalty.at(clock),
                                              crash_speed=cfg.crash_speed.at(clock)),
            track=env_params0.track.replace(size=env_params0.track.size * scale), bank=bank))
        floor = cfg.min_log_std.at(ts.steps)  # the noise floor for TWR 3.3; + shift: the quadrotor's
        policy = model.apply if cfg.min_log_std.constant else floored(model.apply, floor + shift)
        env_state, obs, tr, raw_obs, logged, pooled, memory = rollout(k_roll, env, policy, ts, cfg)
        raw_obs, logged, pooled = gather((raw_obs, logged, pooled))  # (num_steps, num_envs, ...)
        final = None
        if sampler is not None:
            final, memory = (env_state, memory) if axis_name is None else jax.tree.map(
                lambda a: jax.lax.all_gather(a, axis_name, axis=0, tiled=True), (env_state, memory))
        last_value = model.apply(ts.net_params, normalize(ts.stats, obs))[2]
        gamma = cfg.gamma.at(ts.steps)
        advantage, target = gae(tr, last_value, gamma, cfg.gae_lambda)
        batch = Batch(obs=tr.obs, action=tr.action, log_prob=tr.log_prob, value=tr.value, advantage=advantage,
                      target=target)
        lr = learning_rate(cfg, clock)
        net_params, opt_state, loss_stats = update_epochs(k_sgd, ts.net_params, ts.opt_state, batch, policy,
                                                          _optimizer(cfg, lr), cfg, axis_name)
        lr_now = lr(ts.update * cfg.num_epochs * cfg.num_minibatches) if callable(lr) else lr
        metrics = {**rollout_metrics(ts.env_params, logged, cfg), **loss_stats, "weights/gamma": gamma,
                   "weights/lr": jnp.float32(lr_now)}
        if not cfg.min_log_std.constant:
            metrics["weights/min_log_std"] = floor
        if env_state.world is not None:  # the quadrotors flown now (dynamics randomization), against the nominal one
            nominal = ts.env_params.quad
            for name, value, ref in (("mass", env_state.world.mass, nominal.mass),
                                     ("thrust", env_state.world.thrust_max, nominal.thrust_max)):
                metrics[f"dynamics/{name}_factor_mean"] = (value / ref).mean()
                metrics[f"dynamics/{name}_factor_std"] = (value / ref).std()
        if env_state.delay is not None:
            metrics["dynamics/latency_periods_mean"] = env_state.delay.mean().astype(jnp.float32)
        crash_ema = jnp.where(metrics["episode/count_hover"] > 0,
                              0.9 * ts.crash_ema + 0.1 * metrics["episode/crash_ratio_hover"], ts.crash_ema)
        env_params = refresh_pool(k_pool, ts.env_params, pooled, crash_ema, metrics["episode/gate_success_hover"], cfg,
                                  final, logged[2])
        level = next_level(cfg, ts.level, metrics["episode/gate_crash_ratio"])
        steps = ts.steps + cfg.batch_size
        full_steps = jnp.where((ts.full_steps < 0) & at_full_level(cfg, level), steps, ts.full_steps)
        if sampler is not None:
            metrics["tracks/level"] = ts.level
            metrics["tracks/full_level_steps"] = ts.full_steps.astype(jnp.float32)
            metrics["tracks/length_m"] = jax.vmap(course_length)(bank).mean()
        if n_replay:  # courses for the next update's replay slots (fresh ones at the new level if none crashed)
            k_fresh, k_pick = jax.random.split(jax.random.fold_in(k_pool, REPLAY_KEY))
            replayed, crashed_envs = pick_replayed(k_pick, memory, draw_bank(sampler, k_fresh, level, n_replay))
            env_params = env_params.replace(bank=with_replayed(env_params.bank, replayed, n_replay))
            metrics["tracks/crashed_envs"] = crashed_envs.astype(jnp.float32)
        # Without the average the count is 0, so that an average switched on at a resume starts afresh.
        avg_params, avg_count = ts.avg_params, jnp.zeros_like(ts.avg_count)
        if cfg.policy_average > 0:
            avg_params, avg_count = average_params(avg_params, ts.avg_count, net_params, cfg.policy_average)
        new = TrainState(net_params=net_params, opt_state=opt_state, stats=update_stats(ts.stats, raw_obs),
                         env_params=env_params, env_state=env_state, obs=obs, key=key, update=ts.update + 1,
                         steps=steps, crash_ema=crash_ema, level=level, full_steps=full_steps,
                         avg_params=avg_params, avg_count=avg_count)
        return new, metrics

    def train(key: Array) -> tuple[TrainState, dict]:
        return jax.lax.scan(lambda ts, _: update(ts), init(key), None, length=cfg.num_updates)

    return Trainer(cfg=cfg, env=env, model=model, env_params=env_params0, init=init, update=update, train=train)


def average_params(avg: dict, count: Array, params: dict, decay: float) -> tuple[dict, Array]:
    """(avg, count) after one more update's ``params``: avg moves towards params by max(1 - decay,
    1 / (count + 1)), so that it is their plain mean until that falls below 1 - decay, then an
    exponential moving average (count 0: avg becomes params)."""
    w = jnp.maximum(1.0 - decay, 1.0 / (count + 1).astype(jnp.float32))
    return optax.incremental_update(params, avg, w), count + 1


def policy_weights(cfg: PPOConfig, ts: TrainState) -> dict:
    """The weights the run evaluates and saves: the moving average with cfg.policy_average (once it
    holds an update), else the latest."""
    return ts.avg_params if cfg.policy_average > 0 and int(ts.avg_count) > 0 else ts.net_params
