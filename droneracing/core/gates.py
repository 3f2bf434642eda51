"""Gate passage and collisions of the quadrotor's body moving along a straight segment.

The body is a sphere of radius ``radius`` around the drone's centre (arm plus propeller,
:class:`droneracing.core.dynamics.QuadParams`). A gate's frame is a solid square ring in the gate's
frame (x along the traversal direction): ``|x| <= depth / 2`` and
``size / 2 <= max(|y|, |z|) <= size / 2 + width``, with ``width`` and ``depth`` from the track
(:class:`droneracing.core.track.Track`). One control step moves the centre along the chord p0 -> p1;
the judge finds the exact closest approach of that chord to each frame's four bars (each a box,
so the squared distance along the chord is convex and piecewise quadratic: its minimum is where the
piecewise-linear slope changes sign, found exactly).
"""

from __future__ import annotations

import jax.numpy as jnp
from flax import struct
from jax import Array

from droneracing.core.track import Track

GATE_CRASHES = ("none", "gate frame", "missed gate", "gate backwards")
"""The gate crashes of :class:`GateEvent`'s ``kind``, in order of precedence after "none"."""

@struct.dataclass
class GateEvent:
    """What happened at the gates while the drone moved from p0 to p1."""

    passed: Array  # () bool: the body went through the target gate's opening in the traversal direction
    crashed: Array  # () bool: the body touched a gate frame, missed the target, or crossed it backwards
    kind: Array  # () int: why it crashed, an index of GATE_CRASHES (0: it did not)
    frac: Array  # () fraction in [0, 1] of the segment where the target gate's plane was crossed
    offset: Array  # (2,) m, (y, z) of the centre's crossing in the target gate's frame
    clearance: Array  # () m, closest approach of the body's surface to any gate frame during the step


def plane_crossings(track: Track, p0: Array, p1: Array):
    """Signed distances to every gate plane and the (y, z) of each plane crossing, gate frame."""
    x0 = jnp.einsum("gi,gi->g", track.normal, p0 - track.pos)
    x1 = jnp.einsum("gi,gi->g", track.normal, p1 - track.pos)
    denom = jnp.where(x0 == x1, 1.0, x0 - x1)
    frac = jnp.clip(x0 / denom, 0.0, 1.0)
    hit = p0 + frac[:, None] * (p1 - p0)[None]
    local = jnp.einsum("gij,gi->gj", track.rot, hit - track.pos)
    return x0, x1, frac, local[:, 1:]


def frame_bars(track: Track) -> tuple[Array, Array]:
    """(G, 4, 3) lower and upper corners of each frame's four bars (top, bottom, left, right) in
    the gate's frame."""
    h = 0.5 * track.size
    outer, d = h + track.frame_width, jnp.full_like(h, 0.5 * track.frame_depth)
    def box(y0, y1, z0, z1):
        return jnp.stack([-d, y0, z0], -1), jnp.stack([d, y1, z1], -1)
    bars = [box(-outer, outer, h, outer), box(-outer, outer, -outer, -h),
            box(h, outer, -h, h), box(-outer, -h, -h, h)]
    return jnp.stack([b[0] for b in bars], 1), jnp.stack([b[1] for b in bars], 1)


def segment_box_distance(q0: Array, q1: Array, lo: Array, hi: Array) -> Array:
    """Smallest distance (m) from the segment q0 -> q1 (3,) to the box [lo, hi] (..., 3), exactly.

    The squared distance along the segment is convex and piecewise quadratic in t, with breaks where
    a coordinate enters or leaves the box's slab; its slope is piecewise linear and rising. So the
    minimum lies between the last of the ends and breaks with a falling slope and the first with a
    rising one, where linear interpolation of the slope finds its zero.
    """
    v = q1 - q0
    moving = v != 0.0
    safe = jnp.where(moving, v, 1.0)
    ends = jnp.zeros(lo.shape[:-1] + (1,))
    t = jnp.concatenate([jnp.where(moving, jnp.clip((lo - q0) / safe, 0.0, 1.0), 0.0),
                         jnp.where(moving, jnp.clip((hi - q0) / safe, 0.0, 1.0), 0.0), ends, ends + 1.0], -1)

    def excess(t):  # (..., K, 3) signed distance outside the box per axis at each t
        q = q0[..., None, :] + t[..., None] * v[..., None, :]
        return jnp.maximum(q - hi[..., None, :], 0.0) - jnp.maximum(lo[..., None, :] - q, 0.0)

    slope = jnp.sum(excess(t) * v[..., None, :], axis=-1)  # (..., 8): half the squared distance's slope
    falling = slope < 0.0
    t_a = jnp.max(jnp.where(falling, t, 0.0), axis=-1)  # the last point before the minimum (or the start)
    t_b = jnp.min(jnp.where(falling, 1.0, t), axis=-1)  # the first point after it (or the end)
    s_a = jnp.max(jnp.where(falling, slope, -jnp.inf), axis=-1)
    s_b = jnp.min(jnp.where(falling, jnp.inf, slope), axis=-1)
    width = jnp.where(jnp.isfinite(s_a) & jnp.isfinite(s_b) & (s_b > s_a), s_b - s_a, 1.0)
    star = jnp.where(~jnp.isfinite(s_a), 0.0, jnp.where(~jnp.isfinite(s_b), 1.0,
                                                          t_a - s_a * (t_b - t_a) / width))
    return jnp.linalg.norm(excess(star[..., None])[..., 0, :], axis=-1)


def frame_clearance(track: Track, p0: Array, p1: Array, radius: Array) -> Array:
    """(G,) m, closest approach of the body's surface to each gate's frame along p0 -> p1 (< 0: contact)."""
    lo, hi = frame_bars(track)
    q0 = jnp.einsum("gij,gi->gj", track.rot, p0 - track.pos)[:, None]  # (G, 1, 3) gate frame
    q1 = jnp.einsum("gij,gi->gj", track.rot, p1 - track.pos)[:, None]
    return jnp.min(segment_box_distance(q0, q1, lo, hi), axis=-1) - radius


def gate_events(track: Track, target: Array, p0: Array, p1: Array, radius: Array,
                miss_is_crash: bool = True) -> GateEvent:
    """Check the segment p0 -> p1 against all gates; ``target`` is the index of the next gate.

    Passing requires the centre to cross the target's plane forwards (from x < 0 to x >= 0 in its
    frame) inside the square opening and the body to touch no frame. Any contact of the body with
    a frame is a collision, and so is the centre crossing a plane inside the frame's band (which
    keeps a point drone, ``radius`` 0 and depth 0, to the same rule); so is crossing the target's
    opening backwards. Openings of other gates may be flown through freely. With
    ``miss_is_crash``, crossing the target's plane forwards anywhere outside its opening (flying
    past the gate) ends the run too, so progress cannot be earned beyond a missed gate.
    """
    x0, x1, frac, yz = plane_crossings(track, p0, p1)
    forward = (x0 < 0.0) & (x1 >= 0.0)
    backward = (x0 >= 0.0) & (x1 < 0.0)
    extent = jnp.max(jnp.abs(yz), axis=-1)
    half = 0.5 * track.size
    in_opening = extent <= half
    in_frame = (~in_opening) & (extent <= half + track.frame_width)
    clear = frame_clearance(track, p0, p1, radius)
    is_target = jnp.arange(track.capacity) == target
    frame = jnp.any((forward | backward) & in_frame) | jnp.any(clear < 0.0)
    passed = jnp.any(is_target & forward & in_opening) & ~frame
    backwards = jnp.any(is_target & backward & in_opening)
    missed = jnp.any(is_target & forward & ~in_opening) if miss_is_crash else jnp.bool_(False)
    kind = jnp.select([frame, missed, backwards], [1, 2, 3], 0)
    return GateEvent(passed=passed, crashed=kind > 0, kind=kind, frac=frac[target], offset=yz[target],
                     clearance=jnp.min(clear))
