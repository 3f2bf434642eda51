"""Random race tracks: chains of gate primitives (paper, III-C) and randomized circuits.

Both generators are pure JAX functions of a PRNG key, so a batch of environments can each race
its own track (``jax.vmap`` over keys), and a curriculum can widen ``level`` as training goes.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from jax import Array

from droneracing.core.track import DEFAULT_GATE_SIZE, Track
from droneracing.core.vecmath import yaw_to_rot


@dataclasses.dataclass(frozen=True)
class PrimitiveBounds:
    """Ranges of the gate primitive G_{j+1} = f(G_j, dp, dR) and what makes a course valid."""

    length: tuple[float, float] = (110.0, 150.0)
    """Length (m) of the course, from the start through every gate (the paper's random tracks)."""
    lead: float = 4.0
    """Distance (m) of the start, at rest, before the first gate, along its normal."""
    spread: float = 0.4
    """Segment lengths are the course length split in proportion to 1 +- this (uniform)."""
    turn: float = 1.2
    """Largest change of travel heading (rad) between gates, at level 1."""
    climb: float = 0.35
    """Largest climb angle (rad) of the segment to the next gate, at level 1."""
    gate_yaw: float = 0.5
    """Largest deviation (rad) of a gate's heading from the mean of its travel directions, at level 1."""
    z_range: tuple[float, float] = (2.0, 19.0)
    """Gate centres and the start stay at these heights (m): elevation changes up to 17 m."""
    min_gap: float = 5.0
    """Least distance (m) between the centres of any two gates."""
    clearance: float = 3.0
    """Least distance (m) from a gate's centre to the straight flight corridor between two other
    consecutive gates (or the start and the first gate)."""
    candidates: int = 16
    """Courses drawn per track; the first valid one is kept (else the straight course, always valid)."""


def _primitive_chain(key: Array, num_gates: int, level: Array, bounds: PrimitiveBounds, size: float,
                     even: bool = False) -> Track:
    """One candidate course: gate poses chained from the first by random relative poses (``even``:
    all segments of one length)."""
    k_len, k_w, k_turn, k_climb, k_yaw, k_h0 = jax.random.split(key, 6)
    def u(k, n):
        return jax.random.uniform(k, (n,), minval=-1.0, maxval=1.0)
    total = jax.random.uniform(k_len, (), minval=bounds.length[0], maxval=bounds.length[1]) - bounds.lead
    w = 1.0 + (0.0 if even else bounds.spread) * u(k_w, num_gates - 1)
    dist = total * w / w.sum()
    heading = jnp.concatenate([jnp.zeros(1), jnp.cumsum(level * bounds.turn * u(k_turn, num_gates - 1))])
    climb = level * bounds.climb * u(k_climb, num_gates - 1)
    step = jnp.stack([jnp.cos(heading[1:]) * jnp.cos(climb), jnp.sin(heading[1:]) * jnp.cos(climb),
                      jnp.sin(climb)], axis=-1) * dist[:, None]
    lo, hi = bounds.z_range
    z0 = jax.random.uniform(k_h0, (), minval=lo + 1.0, maxval=0.5 * (lo + hi))
    pos = jnp.concatenate([jnp.zeros((1, 3)), jnp.cumsum(step, axis=0)]) + jnp.array([0.0, 0.0, 1.0]) * z0
    # A gate faces between the incoming and outgoing directions, plus a random twist.
    outgoing = jnp.concatenate([heading[1:], heading[-1:]])
    yaw = _mean_angle(heading, outgoing) + level * bounds.gate_yaw * u(k_yaw, num_gates)
    rot = jax.vmap(yaw_to_rot)(yaw)
    start = pos[0] - bounds.lead * rot[0][:, 0]
    return Track(pos=pos, rot=rot, size=jnp.full(num_gates, size, jnp.float32), start_pos=start,
                 start_yaw=yaw[0], closed=False)


def _segment_distance(p: Array, a: Array, b: Array) -> Array:
    """Distance from point p to the segment a-b."""
    d = b - a
    s = jnp.clip(jnp.dot(p - a, d) / jnp.maximum(jnp.dot(d, d), 1e-9), 0.0, 1.0)
    return jnp.linalg.norm(p - (a + s * d))


def course_is_valid(track: Track, bounds: PrimitiveBounds = PrimitiveBounds()) -> Array:
    """() bool: an open course whose gates and start lie within the height range, whose gates are at
    least min_gap apart, and where no gate stands within ``clearance`` of the corridor between two
    other consecutive points of the course (start, gate 1, ..., gate n)."""
    n = track.pos.shape[0]
    pts = jnp.concatenate([track.start_pos[None], track.pos])  # (n + 1, 3): segment j runs pts[j] -> pts[j + 1]
    z = pts[:, 2]
    heights = jnp.all((z >= bounds.z_range[0] - 1e-3) & (z <= bounds.z_range[1] + 1e-3))
    gap = jnp.linalg.norm(track.pos[:, None] - track.pos[None], axis=-1) + jnp.eye(n) * 1e9
    apart = jnp.all(gap >= bounds.min_gap)
    dist = jax.vmap(lambda g: jax.vmap(lambda a, b: _segment_distance(g, a, b))(pts[:-1], pts[1:]))(track.pos)
    gate, seg = jnp.arange(n)[:, None], jnp.arange(n)[None]  # gate k is point k + 1: the end of segment k
    own = (seg == gate) | (seg == gate + 1)
    clear = jnp.all(own | (dist >= bounds.clearance))
    return heights & apart & clear


def random_track(key: Array, num_gates: int = 12, level: Array | float = 1.0,
                 bounds: PrimitiveBounds = PrimitiveBounds(), size: float = DEFAULT_GATE_SIZE) -> Track:
    """An open course of ``num_gates`` gates chained from gate primitives (paper, III-C-3); ``level``
    in [0, 1] scales the deviation from a straight line.

    At level 0 the gates stand on a straight line; at level 1 headings, climbs and gate yaws span
    the full bounds. The course is valid by construction (:func:`course_is_valid`): of
    ``bounds.candidates`` courses drawn, the first valid one is returned, or if none is, the
    straight, evenly spaced course of the same key (valid whenever min_gap and clearance are at most
    its spacing, (length - lead) / (num_gates - 1)). The drone starts ``bounds.lead`` m before the
    first gate, at rest.
    """
    level = jnp.asarray(level, jnp.float32)
    keys = jax.random.split(key, bounds.candidates)
    cands = jax.vmap(lambda k: _primitive_chain(k, num_gates, level, bounds, size))(keys)
    ok = jax.vmap(lambda t: course_is_valid(t, bounds))(cands)
    straight = _primitive_chain(keys[0], num_gates, jnp.float32(0.0), bounds, size, even=True)
    first = jnp.argmax(ok)
    chosen = jax.tree.map(lambda x: x[first], cands)
    return jax.tree.map(lambda a, b: jnp.where(ok.any(), a, b), chosen, straight)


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
    d = jax.random.uniform(key, (track.capacity, 4), minval=-1.0, maxval=1.0) * jnp.asarray(bounds) * level
    if track.count is not None:  # padding repeats the last gate: move it with it
        d = d[jnp.minimum(jnp.arange(track.capacity), track.count - 1)]
    rot = jnp.einsum("gij,gjk->gik", jax.vmap(yaw_to_rot)(d[:, 3]), track.rot)
    return track.replace(pos=track.pos + d[:, :3], rot=rot)


def _mean_angle(a: Array, b: Array) -> Array:
    return jnp.arctan2(jnp.sin(a) + jnp.sin(b), jnp.cos(a) + jnp.cos(b))
