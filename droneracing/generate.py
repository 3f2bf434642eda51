"""Random race tracks: chains of gate primitives (paper, III-C) and randomized circuits.

Both generators are pure JAX functions of a PRNG key, so a batch of environments can each race
its own track (``jax.vmap`` over keys), and a curriculum can widen ``level`` as training goes.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from jax import Array

from droneracing.math import yaw_to_rot
from droneracing.track import DEFAULT_GATE_SIZE, Track


@dataclasses.dataclass(frozen=True)
class PrimitiveBounds:
    """Ranges of the relative pose between consecutive gates, G_{j+1} = f(G_j, dp, dR)."""

    distance: tuple[float, float] = (6.0, 14.0)
    """Distance (m) from one gate to the next."""
    turn: float = 1.2
    """Largest change of travel heading (rad) between gates, at level 1."""
    climb: float = 0.35
    """Largest climb angle (rad) of the segment to the next gate, at level 1."""
    gate_yaw: float = 0.5
    """Largest deviation (rad) of a gate's heading from the incoming travel direction, at level 1."""
    z_range: tuple[float, float] = (1.5, 18.0)
    """Gate centre heights (m) are kept inside this range."""


def random_track(key: Array, num_gates: int, level: Array | float = 1.0,
                 bounds: PrimitiveBounds = PrimitiveBounds(), size: float = DEFAULT_GATE_SIZE) -> Track:
    """An open course of ``num_gates`` gates; ``level`` in [0, 1] scales the deviation from a line.

    At level 0 the gates stand on a straight line; at level 1 headings, climbs and gate yaws span
    the full bounds. The drone starts 4 m before the first gate, at rest.
    """
    k_d, k_turn, k_climb, k_yaw, k_h0 = jax.random.split(key, 5)
    level = jnp.asarray(level, jnp.float32)
    def u(k, n):
        return jax.random.uniform(k, (n,), minval=-1.0, maxval=1.0)
    dist = jax.random.uniform(k_d, (num_gates - 1,), minval=bounds.distance[0], maxval=bounds.distance[1])
    heading = jnp.concatenate([jnp.zeros(1), jnp.cumsum(level * bounds.turn * u(k_turn, num_gates - 1))])
    climb = level * bounds.climb * u(k_climb, num_gates - 1)
    step = jnp.stack([jnp.cos(heading[1:]) * jnp.cos(climb), jnp.sin(heading[1:]) * jnp.cos(climb),
                      jnp.sin(climb)], axis=-1) * dist[:, None]
    z0 = jax.random.uniform(k_h0, (), minval=bounds.z_range[0] + 1.0, maxval=0.5 * sum(bounds.z_range))
    pos = jnp.concatenate([jnp.array([[0.0, 0.0, 0.0]]), jnp.cumsum(step, axis=0)]) + jnp.array([0.0, 0.0, z0])
    pos = pos.at[:, 2].set(jnp.clip(pos[:, 2], *bounds.z_range))
    # A gate faces between the incoming and outgoing directions, plus a random twist.
    outgoing = jnp.concatenate([heading[1:], heading[-1:]])
    yaw = _mean_angle(heading, outgoing) + level * bounds.gate_yaw * u(k_yaw, num_gates)
    rot = jax.vmap(yaw_to_rot)(yaw)
    start = pos[0] - 4.0 * rot[0][:, 0]
    return Track(pos=pos, rot=rot, size=jnp.full(num_gates, size, jnp.float32), start_pos=start,
                 start_yaw=yaw[0], closed=False)


def random_circuit(key: Array, num_gates: int, radius_per_gate: float = 2.2, height: tuple[float, float] = (2.0, 8.0),
                   jitter: float = 0.3, size: float = DEFAULT_GATE_SIZE) -> Track:
    """A closed circuit: gates around a randomly deformed loop, facing along it.

    The loop's radius grows with the gate count (about ``radius_per_gate`` m per gate), so the
    gate spacing stays in a raceable 8-20 m whatever the number of gates.
    """
    k_r, k_phase, k_z, k_a = jax.random.split(key, 4)
    angle = jnp.linspace(0.0, 2 * jnp.pi, num_gates, endpoint=False)
    angle = angle + jitter * (2 * jnp.pi / num_gates) * jax.random.uniform(k_a, (num_gates,), minval=-1, maxval=1)
    base = radius_per_gate * num_gates
    harmonics = jax.random.uniform(k_r, (3,), minval=-0.25, maxval=0.25)
    phase = jax.random.uniform(k_phase, (3,), maxval=2 * jnp.pi)
    k = jnp.arange(2, 5)[:, None]
    radius = base * (1.0 + jnp.sum(harmonics[:, None] * jnp.cos(k * angle[None] + phase[:, None]), axis=0))
    z = jax.random.uniform(k_z, (num_gates,), minval=height[0], maxval=height[1])
    pos = jnp.stack([radius * jnp.cos(angle), radius * jnp.sin(angle), z], axis=-1)
    nxt, prv = jnp.roll(pos, -1, axis=0), jnp.roll(pos, 1, axis=0)
    tangent = nxt - prv
    yaw = jnp.arctan2(tangent[:, 1], tangent[:, 0])
    rot = jax.vmap(yaw_to_rot)(yaw)
    return Track(pos=pos, rot=rot, size=jnp.full(num_gates, size, jnp.float32), start_pos=pos[-1],
                 start_yaw=yaw[-1], closed=True)


def perturb_track(key: Array, track: Track, level: Array | float,
                  bounds: tuple[float, float, float, float] = (1.0, 1.0, 0.5, 0.3)) -> Track:
    """Displace every gate by uniform [dx, dy, dz, dyaw] within ``level`` times ``bounds`` (m, m, m, rad).

    The gate-randomization study of the paper's Table II; ``level`` is the fraction of the bound.
    """
    d = jax.random.uniform(key, (track.num_gates, 4), minval=-1.0, maxval=1.0) * jnp.asarray(bounds) * level
    rot = jnp.einsum("gij,gjk->gik", jax.vmap(yaw_to_rot)(d[:, 3]), track.rot)
    return track.replace(pos=track.pos + d[:, :3], rot=rot)


def _mean_angle(a: Array, b: Array) -> Array:
    return jnp.arctan2(jnp.sin(a) + jnp.sin(b), jnp.cos(a) + jnp.cos(b))
