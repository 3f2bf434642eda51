"""Races on many tracks at once: one jitted, vmapped deterministic rollout per batch of tracks,
with the figures of each race (crash, lap time, gates passed, safety margin) computed inside.

This is the validation of training on perturbed or random tracks (paper, IV-C and IV-D: a fixed
set of unseen tracks, the policy with the lowest crash ratio kept) and the engine of
``droneracing evaluate --tracks / --random-tracks / --randomize-gates``. Every track is flown
from its start at rest: open courses once, circuits for ``laps`` flying laps.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from jax import Array

from droneracing.core.env import CRASHES, EnvConfig, EnvParams, make_env, nominal_config
from droneracing.core.generate import perturb_track, random_track
from droneracing.core.randomization import mismatch as mismatch_ranges
from droneracing.core.track import Track
from droneracing.evaluation.rollout import Policy

VALIDATION_SEED = 0x5EED_0001
"""Seed of the validation tracks of training (not used for training banks or test sets)."""


@struct.dataclass
class RaceResult:
    """Figures of one race (arrays batched over tracks when vmapped)."""

    success: Array  # () bool: no crash, and the course finished (open) or every lap flown (circuit)
    crashed: Array  # () bool
    crash_kind: Array  # () int, why it crashed: an index of droneracing.core.env.CRASHES (0: it did not)
    lap_time: Array  # () s: course time from the start at rest (open) or mean flying lap (circuit); nan if none
    gates_passed: Array  # () int
    min_margin: Array  # () m, least safety margin of a crossing (rollout.crossing_margins); nan if none
    margin_sum: Array  # () m, sum of that distance over the gates passed (their mean: / gates_passed)
    margin_sq_sum: Array  # () m^2, sum of its squares over the gates passed
    duration: Array  # () s, until the race ended (or the time limit)


def make_race(env_cfg: EnvConfig, policy: Policy, num_steps: int, laps: int, record: bool = False,
              mismatch: float | None = None) -> Callable:
    """``race(params, key) -> RaceResult`` (with ``record``: also (positions (T, 3), speeds (T,), live (T,))
    of the race up to its end); vmap it over ``params.track`` for many tracks. Without ``record`` the
    rollout stops once the race has ended (vmapped: once every race has), with the same result. With
    ``mismatch`` (a level), the race flies a quadrotor ``key`` draws around ``params.quad``
    (:func:`droneracing.core.randomization.mismatch`): vmap it over keys for many."""
    env = make_env(race_config(env_cfg, num_steps, mismatch))
    dt = env_cfg.sim.ctrl_dt

    def race(params: EnvParams, key: Array):
        state, obs = env.reset(key, params)
        nan = jnp.float32(jnp.nan)
        acc0 = dict(done=jnp.bool_(False), crashed=jnp.bool_(False), kind=jnp.int32(0), finished=jnp.bool_(False),
                    laps=jnp.int32(0),
                    lap_sum=jnp.float32(0.0), course_time=nan, gates=jnp.int32(0), margin=jnp.float32(jnp.inf),
                    margin_sum=jnp.float32(0.0), margin_sq=jnp.float32(0.0), end=jnp.float32(num_steps * dt),
                    prev_clear=jnp.float32(jnp.inf), pending=nan)

        def body(carry, k):
            state, obs, acc = carry
            k_pol, k_env = jax.random.split(k)
            action = policy(state, obs, k_pol)
            nxt, obs2, _, _, _, info = env.step(k_env, params, state, action)
            live = ~acc["done"]
            passed = live & info.gate_passed
            lap = live & info.lap_completed & (acc["laps"] < laps)
            # A crossing's margin is the least clearance from the step before it to the step after
            # (droneracing.evaluation.rollout.crossing_margins): it is counted one step late, or at the end.
            clear = jnp.where(live, info.clearance, jnp.inf)
            settle = ~jnp.isnan(acc["pending"])
            margin = jnp.minimum(acc["pending"], clear)
            laps_done = acc["laps"] + lap
            finished = live & info.finished
            ends = live & (info.crashed | finished | (bool(params.track.closed) & (laps_done >= laps)))
            new = dict(done=acc["done"] | ends, crashed=acc["crashed"] | (live & info.crashed),
                       kind=jnp.where(live & info.crashed, info.crash_kind, acc["kind"]),
                       finished=acc["finished"] | finished, laps=laps_done,
                       lap_sum=acc["lap_sum"] + jnp.where(lap & (acc["laps"] >= 1), info.lap_time, 0.0),
                       course_time=jnp.where(finished & ~info.crashed, info.cross_time, acc["course_time"]),
                       gates=acc["gates"] + passed, margin=jnp.where(settle, jnp.minimum(acc["margin"], margin),
                                                                     acc["margin"]),
                       margin_sum=acc["margin_sum"] + jnp.where(settle, margin, 0.0),
                       margin_sq=acc["margin_sq"] + jnp.where(settle, margin ** 2, 0.0),
                       end=jnp.where(ends, (state.steps + 1) * dt, acc["end"]),
                       prev_clear=clear,
                       pending=jnp.where(passed, jnp.minimum(acc["prev_clear"], clear), nan))
            out = (state.quad.pos, jnp.linalg.norm(state.quad.vel), live) if record else None
            return (nxt, obs2, new), out

        keys = jax.random.split(key, num_steps)
        if record:
            (_, _, acc), trace = jax.lax.scan(body, (state, obs, acc0), keys)
        else:  # stop when the race has ended: under vmap, when every race of the batch has
            def cond(c):
                return (c[0] < num_steps) & ~c[1][2]["done"]

            def step(c):
                return c[0] + 1, body(c[1], keys[c[0]])[0]

            _, (_, _, acc) = jax.lax.while_loop(cond, step, (jnp.int32(0), (state, obs, acc0)))
        last = ~jnp.isnan(acc["pending"])  # a crossing in the race's last step
        acc = {**acc, "margin": jnp.where(last, jnp.minimum(acc["margin"], acc["pending"]), acc["margin"]),
               "margin_sum": acc["margin_sum"] + jnp.where(last, acc["pending"], 0.0),
               "margin_sq": acc["margin_sq"] + jnp.where(last, acc["pending"] ** 2, 0.0)}
        closed = bool(params.track.closed)
        success = ~acc["crashed"] & ((acc["laps"] >= laps) if closed else acc["finished"])
        # The flying lap, laps 2..K, as droneracing.evaluation.rollout.race_times; the first lap starts from rest.
        lap_time = jnp.where(acc["laps"] > 1, acc["lap_sum"] / jnp.maximum(acc["laps"] - 1, 1), nan) if closed \
            else acc["course_time"]
        result = RaceResult(success=success, crashed=acc["crashed"], crash_kind=acc["kind"], lap_time=lap_time,
                            gates_passed=acc["gates"],
                            min_margin=jnp.where(acc["gates"] > 0, acc["margin"], nan), margin_sum=acc["margin_sum"],
                            margin_sq_sum=acc["margin_sq"], duration=acc["end"])
        return (result, trace) if record else result

    return race


def race_steps(tracks: Track, laps: int, max_lap_s: float, dt: float) -> int:
    """Control steps of a race: ``max_lap_s`` per lap, plus one lap's time for the start on circuits."""
    return int(math.ceil(max_lap_s * ((laps + 1) if tracks.closed else 1) / dt))


def batched_race(env_cfg: EnvConfig, params: EnvParams, num_steps: int, laps: int,
                 policy_from: Callable[..., Policy], record: bool = False) -> Callable:
    """``fn(policy_args, tracks)``: the race of :func:`make_race` on every track of a batch, with the
    policy ``policy_from(*policy_args)`` (so that new network weights do not recompile it). The
    program is compiled once per process for equal settings (the environment's race settings,
    ``num_steps``, ``laps``, ``record`` and an equal ``policy_from``, e.g. report.policy_from's of
    one network shape) and argument shapes: ``params`` is one of its arguments, not a constant."""
    program = _race_program(race_config(env_cfg, num_steps), num_steps, laps, policy_from, record)
    params = params.replace(bank=None)
    return lambda policy_args, tracks: program(policy_args, params, tracks)


def race_config(env_cfg: EnvConfig, num_steps: int, mismatch: float | None = None) -> EnvConfig:
    """The environment settings of a race of ``num_steps`` control steps: every episode from the
    track's start at rest, on the track in the parameters (the start settings of training, which a
    race does not read, at their defaults), in the nominal world (no dynamics randomization nor
    observation noise) or, with a ``mismatch`` level, on quadrotors drawn off the nominal one by up to
    that much, with motor lag and drag simulated."""
    cfg = dataclasses.replace(nominal_config(env_cfg), init="start", max_steps=num_steps + 1, track_bank=False,
                              race_start_prob=0.0, init_pos_noise=EnvConfig.init_pos_noise,
                              init_yaw_noise=EnvConfig.init_yaw_noise, init_behind=EnvConfig.init_behind)
    if mismatch is None:
        return cfg
    sim = cfg.sim
    world = mismatch_ranges(mismatch, sim.ctrl_dt, motor_lag=sim.motor_lag, drag=sim.drag)
    return dataclasses.replace(cfg, randomize=world, sim=dataclasses.replace(sim, motor_lag=True, drag=True))


def mismatch_races(env_cfg: EnvConfig, params: EnvParams, num_steps: int, laps: int, policy: Policy, level: float,
                   keys: Array) -> RaceResult:
    """The races of ``policy`` on ``params.track`` from its start, one per key, each on the quadrotor
    its key draws at mismatch ``level`` (:func:`make_race`); batched over the keys."""
    race = make_race(env_cfg, policy, num_steps, laps, mismatch=level)
    return jax.jit(jax.vmap(lambda k: race(params.replace(bank=None), k)))(keys)


def _race_program(env_cfg: EnvConfig, num_steps: int, laps: int, policy_from: Callable, record: bool) -> Callable:
    """The jitted ``program(policy_args, params, tracks)`` of :func:`batched_race`, shared by equal settings."""
    try:
        return _cached_race_program(env_cfg, num_steps, laps, policy_from, record)
    except TypeError:  # a setting that cannot be hashed (a user's policy_from): compiled for this call only
        return _build_race_program(env_cfg, num_steps, laps, policy_from, record)


def _build_race_program(env_cfg, num_steps, laps, policy_from, record):
    @jax.jit
    def program(policy_args, params, tracks):
        race = make_race(env_cfg, policy_from(*policy_args), num_steps, laps, record=record)
        return jax.vmap(lambda t: race(params.replace(track=t), jax.random.PRNGKey(0)))(tracks)

    return program


_cached_race_program = functools.lru_cache(maxsize=32)(_build_race_program)


def race_many(fn: Callable, policy_args: tuple, tracks: Track, batch: int = 250) -> RaceResult:
    """The RaceResult (numpy) of every track of a batch (a Track with a leading axis, all open or all
    closed), raced by ``fn`` of :func:`batched_race` ``batch`` tracks at a time."""
    n = tracks.pos.shape[0]
    results = []
    for i in range(0, n, batch):
        part = jax.tree.map(lambda x: x[i:i + batch], tracks)
        m = part.pos.shape[0]
        if m < batch and n > batch:  # pad the last batch, so that every batch has one shape (one compile)
            part = jax.tree.map(lambda x: jnp.concatenate([x, jnp.repeat(x[-1:], batch - m, axis=0)]), part)
        results.append(jax.tree.map(lambda x: np.asarray(x)[:m], fn(policy_args, part)))
    return jax.tree.map(lambda *x: np.concatenate(x), *results)


def aggregate(result: RaceResult) -> dict:
    """Success rate, crashes per 1000 and how many of each kind, mean lap time of successful races,
    margins, gates."""
    ok = np.asarray(result.success, bool)
    n = len(ok)
    laps = np.asarray(result.lap_time, float)[ok]
    laps = laps[np.isfinite(laps)]  # a one-lap race of a circuit has no flying lap
    margin = np.asarray(result.min_margin, float)
    margin = margin[np.isfinite(margin)]
    kinds = np.asarray(result.crash_kind)
    return {"tracks": int(n), "success_rate": float(ok.mean()) if n else None,
            "crashes": int(np.asarray(result.crashed).sum()),
            "crashes_per_1000": float(1000.0 * np.asarray(result.crashed).mean()) if n else None,
            "incomplete": int((~ok & ~np.asarray(result.crashed, bool)).sum()),
            "crash_kinds": {name: int((kinds == i).sum()) for i, name in enumerate(CRASHES)
                            if i and (kinds == i).any()},
            "crash_ratio": float(1.0 - ok.mean()) if n else None,
            "mean_lap_time_s": float(laps.mean()) if len(laps) else None,
            "mean_gates_passed": float(np.mean(result.gates_passed)) if n else None,
            "min_margin_m": {"mean": float(margin.mean()), "min": float(margin.min())} if len(margin) else None,
            "crossing_margin_m": crossing_margins(result)}


def crash_places(result: RaceResult, gates: np.ndarray) -> dict:
    """Where the races crashed (``gates``: each race's gate count): ``crash_gates``, how many crashed
    while heading for gate i (1-based, over every lap); ``first_lap_crashes``, how many crashed before
    passing the first gate a second time (on a circuit, the crashes of a one-lap race from rest; on
    an open course, every crash)."""
    crashed = np.asarray(result.crashed, bool)
    passed = np.asarray(result.gates_passed)[crashed]
    heading = passed % np.asarray(gates)[crashed] + 1
    return {"crash_gates": {str(int(g)): int((heading == g).sum()) for g in np.unique(heading)},
            "first_lap_crashes": int((passed <= np.asarray(gates)[crashed]).sum())}


def crossing_margins(result: RaceResult) -> dict | None:
    """Mean and standard deviation of the safety margin (distance to the frame) over every gate
    crossing of every race (the paper's Table V), and how many crossings; None if no gate was passed."""
    n = float(np.sum(result.gates_passed))
    if not n:
        return None
    mean = float(np.sum(result.margin_sum)) / n
    var = max(float(np.sum(result.margin_sq_sum)) / n - mean ** 2, 0.0)
    return {"mean": mean, "std": var ** 0.5, "crossings": int(n)}


def random_tracks(key: Array, n: int, num_gates: int, level: float, size: float) -> Track:
    """``n`` random courses of one level, batched (compiled once per n and gate count)."""
    return _random_batch(key, jnp.float32(level), jnp.float32(size), n=n, num_gates=num_gates)


def perturbed_tracks(key: Array, n: int, track: Track, level: float, bounds) -> Track:
    """``n`` perturbations of one track at one level, batched (compiled once per n and track shape)."""
    return _perturbed_batch(key, track, jnp.float32(level), jnp.asarray(bounds, jnp.float32), n=n)


@functools.partial(jax.jit, static_argnames=("n", "num_gates"))
def _random_batch(key: Array, level: Array, size: Array, *, n: int, num_gates: int) -> Track:
    return jax.vmap(lambda k: random_track(k, num_gates, level, size=size))(jax.random.split(key, n))


@functools.partial(jax.jit, static_argnames=("n",))
def _perturbed_batch(key: Array, track: Track, level: Array, bounds: Array, *, n: int) -> Track:
    return jax.vmap(lambda k: perturb_track(k, track, level, bounds))(jax.random.split(key, n))


def rows(result: RaceResult, names: list[str] | None = None, extra: dict[str, list] | None = None) -> list[dict]:
    """One dict per race (the CSV rows): index, name, success, crashed, why, lap time, gates, least and
    mean margin, duration."""
    n = len(np.asarray(result.success))
    def num(v):
        v = float(v)
        return None if not math.isfinite(v) else round(v, 4)
    out = []
    for i in range(n):
        row = {"index": i, "name": names[i] if names else f"track_{i:04d}",
               "success": bool(result.success[i]), "crashed": bool(result.crashed[i]),
               "crash": CRASHES[int(result.crash_kind[i])] if result.crashed[i] else "",
               "lap_time_s": num(result.lap_time[i]), "gates_passed": int(result.gates_passed[i]),
               "min_margin_m": num(result.min_margin[i]),
               "mean_margin_m": num(result.margin_sum[i] / result.gates_passed[i]) if result.gates_passed[i] else None,
               "duration_s": num(result.duration[i])}
        for k, v in (extra or {}).items():
            row[k] = v[i]
        out.append(row)
    return out
