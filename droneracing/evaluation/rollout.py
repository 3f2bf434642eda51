"""One evaluation path for every method: a deterministic rollout from the start for K laps.

A policy is a function ``policy(state, obs, key) -> action`` (actions in [-1, 1], four rotors):
the PPO actor ignores ``state``, a tracking controller ignores ``obs``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from droneracing.core.dynamics import to_vector
from droneracing.core.env import EnvConfig, EnvParams, EnvState, make_env, nominal_config
from droneracing.core.gates import gate_events
from droneracing.core.track import Track

Policy = Callable[[EnvState, Array, Array], Array]


@dataclasses.dataclass
class Rollout:
    """A recorded evaluation rollout, cut at the first crash or after the last timed lap."""

    t: np.ndarray  # (N,) s, time of each row
    states: np.ndarray  # (N, 13) [pos, quat, vel, ang_vel] at t
    thrusts: np.ndarray  # (N, 4) N, commanded from t to the next row
    lap_times: list[float]  # s, each flying lap (gate 1 to gate 1)
    crashed: bool
    gates_passed: int
    gate_index: list[int]  # which gate each crossing passed
    gate_offsets: np.ndarray  # (P, 2) m, crossing point in the gate frame
    gate_sizes: np.ndarray  # (P,) m, side of each crossed gate
    gate_times: np.ndarray  # (P,) s, interpolated time of each crossing
    first_crossing_time: float  # s, start of the first flying lap (nan if gate 1 never passed)
    gate_margins: np.ndarray  # (P,) m, safety margin of each crossing (:func:`crossing_margins`)
    clearance: np.ndarray  # (N - 1,) m, closest approach of the body's surface to a frame in each step
    closed: bool = True  # a circuit (laps) or an open course (one run from the start)


def make_rollout(env_cfg: EnvConfig, policy: Policy, num_steps: int) -> Callable:
    """Build rollout(params, key) -> stacked (state_before, thrust_cmd, info) over num_steps."""
    cfg = dataclasses.replace(nominal_config(env_cfg), init="start", max_steps=num_steps + 1)
    env = make_env(cfg)

    def rollout(params: EnvParams, key: Array):
        state, obs = env.reset(key, params)

        def body(carry, k):
            state, obs = carry
            k_pol, k_env = jax.random.split(k)
            action = policy(state, obs, k_pol)
            nxt, obs2, _, _, _, info = env.step(k_env, params, state, action)
            return (nxt, obs2), (state, info.command, info)

        _, out = jax.lax.scan(body, (state, obs), jax.random.split(key, num_steps))
        return out

    return rollout


def evaluate(env_cfg: EnvConfig, params: EnvParams, policy: Policy, laps: int = 4,
             max_time: float | None = None, key: Array | None = None, rollout_fn: Callable | None = None) -> Rollout:
    """Fly ``laps`` flying laps (closed tracks) or the course once (open) from the start, at rest.

    ``max_time`` (s) bounds the rollout; by default 60 s per lap. Pass a prebuilt, jitted
    ``rollout_fn`` from :func:`make_rollout` to avoid recompiling on repeated calls.
    """
    if laps < 1:
        raise ValueError(f"laps must be at least 1, got {laps}")
    dt = env_cfg.sim.ctrl_dt
    max_time = max_time or 60.0 * (laps + 1)
    num_steps = int(math.ceil(max_time / dt))
    rollout_fn = rollout_fn or jax.jit(make_rollout(env_cfg, policy, num_steps))
    state, thrust, info = jax.device_get(rollout_fn(params, key if key is not None else jax.random.PRNGKey(0)))
    return _cut(params, state, thrust, info, laps, dt)


def crossing_margins(clearance: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Safety margin (m) of the crossings at control steps ``steps``: the closest approach of the
    body's surface to any gate frame from the step before the crossing to the step after it (the
    body can reach a frame on either side of its plane)."""
    clearance = np.asarray(clearance, float)
    if not len(steps):
        return np.zeros(0)
    window = np.stack([np.asarray(steps) + d for d in (-1, 0, 1)])
    return np.min(clearance[np.clip(window, 0, len(clearance) - 1)], axis=0)


def _cut(params: EnvParams, state, thrust, info, laps: int, dt: float) -> Rollout:
    """Keep the rollout up to the first crash, course end, or the end of the last timed lap."""
    closed = params.track.closed
    done = np.asarray(info.crashed) | np.asarray(info.finished)
    lap_idx = np.flatnonzero(np.asarray(info.lap_completed))
    end = len(done)
    if done.any():
        end = int(np.argmax(done)) + 1
    if closed and len(lap_idx) >= laps:
        end = min(end, int(lap_idx[laps - 1]) + 1)
    crashed = bool(np.asarray(info.crashed)[:end].any())
    passed = np.flatnonzero(np.asarray(info.gate_passed)[:end])
    lap_times = [float(info.lap_time[i]) for i in lap_idx if i < end] if closed else []
    if not closed and bool(np.asarray(info.finished)[:end].any()):
        lap_times = [float(info.cross_time[end - 1])]  # course time from the start at rest
    # One row past the cut: the state after the last step, with that step's thrust repeated.
    final = jax.tree.map(lambda x: np.asarray(x)[end - 1], info.final_state.quad)
    states = np.concatenate([np.asarray(jax.vmap(to_vector)(state.quad))[:end], np.asarray(to_vector(final))[None]])
    thrusts = np.concatenate([np.asarray(thrust)[:end], np.asarray(thrust)[end - 1:end]])
    gate_idx = np.asarray(info.gate_index)[passed]
    gate_times = np.asarray(info.cross_time, float)[passed]
    first_t = float(gate_times[gate_idx == 0][0]) if (gate_idx == 0).any() else float("nan")
    clearance = np.asarray(info.clearance, float)[:end]
    return Rollout(t=np.arange(end + 1) * dt, states=states, thrusts=thrusts, lap_times=lap_times,
                   crashed=crashed, gates_passed=int(len(passed)), gate_index=gate_idx.tolist(),
                   gate_offsets=np.asarray(info.gate_offset)[passed],
                   gate_sizes=np.asarray(params.track.size)[gate_idx],
                   gate_times=gate_times, first_crossing_time=first_t,
                   gate_margins=crossing_margins(clearance, passed), clearance=clearance, closed=closed)


def group_laps(gate_times, gate_index) -> list[list[float]]:
    """Gate-to-gate times (s) of each lap from the first passage of gate 1 (index 0): gate 1 to
    gate 2, ..., and back to gate 1; the last lap's list may be short where the passages end."""
    idx = np.asarray(gate_index)
    first = np.flatnonzero(idx == 0)
    if not len(first):
        return []
    t, idx = np.asarray(gate_times, float)[first[0]:], idx[first[0]:]
    laps, lap = [], []
    for k in range(1, len(t)):
        lap.append(float(t[k] - t[k - 1]))
        if idx[k] == 0:
            laps.append(lap)
            lap = []
    return laps + ([lap] if lap else [])


def split_times(rollout: Rollout) -> list[list[float]]:
    """Gate-to-gate times (s) of each flying lap (:func:`group_laps` of the rollout's passages)."""
    return group_laps(rollout.gate_times, rollout.gate_index)


def path_passages(track: Track, t: np.ndarray, pos: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, int]:
    """The judge (:func:`droneracing.core.gates.gate_events`, the environment's own rule) over a recorded
    path ``pos`` (N, 3) at times ``t`` (N,), chord by chord from row to row: (times (P,) of the gates
    passed in race order, their indices (P,), the row where the body crashed or -1)."""
    pos, t = jnp.asarray(pos, jnp.float32), np.asarray(t, float)

    def chord(carry, seg):
        target, crashed = carry
        e = gate_events(track, target, seg[0], seg[1], radius)
        passed = e.passed & ~crashed
        nxt = jnp.where(passed, (target + 1) % track.num_gates, target)
        return (nxt, crashed | e.crashed), (passed, target, e.frac, e.crashed & ~crashed)

    segs = jnp.stack([pos[:-1], pos[1:]], axis=1)
    _, (passed, target, frac, crash) = jax.lax.scan(chord, (jnp.int32(0), jnp.bool_(False)), segs)
    passed, target, frac, crash = (np.asarray(x) for x in (passed, target, frac, crash))
    rows = np.flatnonzero(passed)
    times = t[rows] + frac[rows] * (t[rows + 1] - t[rows])
    hit = np.flatnonzero(crash)
    return times, target[rows], int(hit[0]) if len(hit) else -1


def race_times(rollout: Rollout) -> tuple[float | None, float | None]:
    """(from rest, flying lap) in s. Closed tracks: from the start at rest to the end of lap 1
    (the second crossing of gate 1), and the mean of laps 2..K; open tracks: the course time from
    rest, twice. None where the rollout has no such lap."""
    laps = rollout.lap_times
    if not rollout.closed:
        return (laps[0], laps[0]) if laps else (None, None)
    rest = rollout.first_crossing_time + laps[0] if laps else None
    return rest, (float(np.mean(laps[1:])) if len(laps) > 1 else None)


def summarize(rollout: Rollout, laps: int) -> dict:
    """Figures of a rollout: the lap from rest and the mean flying lap (``lap_time_s``: the flying
    lap on a closed track, the course time on an open one), crash, gates passed, safety margins
    from the body's surface."""
    centre = np.linalg.norm(rollout.gate_offsets, axis=1) if len(rollout.gate_offsets) else np.zeros(0)
    margin = np.asarray(rollout.gate_margins, float)
    def stat(v):
        return {"mean": float(v.mean()), "std": float(v.std()), "min": float(v.min())} if len(v) else None
    rest, flying = race_times(rollout)
    return {
        "lap_time_s": flying,
        "from_rest_s": rest,
        "flying_lap_s": flying,
        "lap_times_s": [float(x) for x in rollout.lap_times],
        "laps_requested": laps,
        "laps_completed": len(rollout.lap_times),
        "split_times_s": split_times(rollout),
        "crashed": rollout.crashed,
        "gates_passed": rollout.gates_passed,
        "safety_margin_m": stat(margin),
        "gate_distance_m": stat(centre),
        "max_gate_error_m": float(centre.max()) if len(centre) else None,
        "min_clearance_m": float(rollout.clearance.min()) if len(rollout.clearance) else None,
        "duration_s": float(rollout.t[-1]),
    }
