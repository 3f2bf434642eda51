"""Gate passing and gate collisions of one drone moving along a straight segment."""

from __future__ import annotations

import jax.numpy as jnp
from flax import struct
from jax import Array

from droneracing.track import Track

GATE_CRASHES = ("none", "gate frame", "missed gate", "gate backwards")
"""The gate crashes of :class:`GateEvent`'s ``kind``, in order of precedence after "none"."""


@struct.dataclass
class GateEvent:
    """What happened at the gates while the drone moved from p0 to p1."""

    passed: Array  # () bool: crossed the target gate's opening in the traversal direction
    crashed: Array  # () bool: hit a gate frame, or crossed the target opening backwards
    kind: Array  # () int: why it crashed, an index of GATE_CRASHES (0: it did not)
    frac: Array  # () fraction in [0, 1] of the segment where the target gate's plane was crossed
    offset: Array  # (2,) m, (y, z) of that crossing in the target gate's frame


def plane_crossings(track: Track, p0: Array, p1: Array):
    """Signed distances to every gate plane and the (y, z) of each plane crossing, gate frame."""
    x0 = jnp.einsum("gi,gi->g", track.normal, p0 - track.pos)
    x1 = jnp.einsum("gi,gi->g", track.normal, p1 - track.pos)
    denom = jnp.where(x0 == x1, 1.0, x0 - x1)
    frac = jnp.clip(x0 / denom, 0.0, 1.0)
    hit = p0 + frac[:, None] * (p1 - p0)[None]
    local = jnp.einsum("gij,gi->gj", track.rot, hit - track.pos)
    return x0, x1, frac, local[:, 1:]


def gate_events(track: Track, target: Array, p0: Array, p1: Array, frame_width: float,
                miss_is_crash: bool = True) -> GateEvent:
    """Check the segment p0 -> p1 against all gates; ``target`` is the index of the next gate.

    Passing requires crossing the target's plane forwards (from x < 0 to x >= 0 in its frame)
    inside the square opening. Crossing any gate's plane, either way, inside the band of width
    ``frame_width`` around its opening is a collision with the frame; so is crossing the target's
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
    in_frame = (~in_opening) & (extent <= half + frame_width)
    is_target = jnp.arange(track.capacity) == target
    passed = jnp.any(is_target & forward & in_opening)
    frame = jnp.any((forward | backward) & in_frame)
    backwards = jnp.any(is_target & backward & in_opening)
    missed = jnp.any(is_target & forward & ~in_opening) if miss_is_crash else jnp.bool_(False)
    kind = jnp.select([frame, missed, backwards], [1, 2, 3], 0)
    return GateEvent(passed=passed, crashed=kind > 0, kind=kind, frac=frac[target], offset=yz[target])
