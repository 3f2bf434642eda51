"""The paper's observation: quadrotor state (18 values) and N future gates (4 values each)."""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from droneracing.core.dynamics import QuadState
from droneracing.core.track import Track
from droneracing.core.vecmath import quat_to_rot

QUAD_OBS_SIZE = 18
GATE_OBS_SIZE = 4
GATE_FRAME_OBS_SIZE = 6


def spherical(d: Array) -> Array:
    """(r, theta, phi) of a vector: radius, polar angle from +z, azimuth from +x (ISO 80000-2)."""
    r = jnp.sqrt(jnp.sum(d * d) + 1e-12)
    theta = jnp.arccos(jnp.clip(d[2] / r, -1.0, 1.0))
    phi = jnp.arctan2(d[1], d[0])
    return jnp.array([r, theta, phi])


def future_gates(track: Track, next_gate: Array, num: int) -> Array:
    """Indices (num,) of the next ``num`` gates: wrapping on circuits, clamped on open courses."""
    idx = next_gate + jnp.arange(num)
    return idx % track.num_gates if track.closed else jnp.minimum(idx, track.num_gates - 1)


def observe_gates(track: Track, quad: QuadState, next_gate: Array, num: int) -> Array:
    """(4 num,) [o_1, alpha_1, ..., o_N, alpha_N]: o_1 in the body frame, o_i in gate i-1's frame."""
    idx = future_gates(track, next_gate, num)
    centres = track.pos[idx]
    rot_body = quat_to_rot(quad.quat)
    prev_centres = jnp.concatenate([quad.pos[None], centres[:-1]])
    prev_rots = jnp.concatenate([rot_body[None], track.rot[idx[:-1]]])
    rel = jnp.einsum("nji,nj->ni", prev_rots, centres - prev_centres)  # R^T (g_i - g_{i-1})
    sph = jnp.stack([spherical(d) for d in rel]) if num > 0 else jnp.zeros((0, 3))
    to_gate = centres - quad.pos[None]
    cos_alpha = jnp.einsum("ni,ni->n", track.normal[idx], to_gate) / jnp.sqrt(
        jnp.sum(to_gate * to_gate, axis=-1) + 1e-12)
    alpha = jnp.arccos(jnp.clip(cos_alpha, -1.0, 1.0))
    return jnp.concatenate([sph, alpha[:, None]], axis=-1).reshape(-1)


def observe_quad(quad: QuadState, acc: Array) -> Array:
    """(18,) [velocity (W), linear acceleration (W), R_WB row-major, body rates]."""
    return jnp.concatenate([quad.vel, acc, quat_to_rot(quad.quat).reshape(-1), quad.ang_vel])


def observe_gate_frame(track: Track, quad: QuadState, next_gate: Array) -> Array:
    """(6,) the drone's position and velocity in the next gate's frame (x along its normal).

    Not in the paper. Its observation gives the next gate's direction and distance but its
    orientation only as the angle alpha, so on a track the policy must learn every gate's normal
    by heart; here the offset from the gate's axis and the approach velocity are read off directly.
    """
    rot = track.rot[next_gate]
    return jnp.concatenate([rot.T @ (quad.pos - track.pos[next_gate]), rot.T @ quad.vel])


def observe(track: Track, quad: QuadState, acc: Array, next_gate: Array, num_gates: int,
            gate_frame: bool = False) -> Array:
    """Full observation: 18 + 4 * num_gates values (the paper's), + 6 with ``gate_frame``."""
    parts = [observe_quad(quad, acc), observe_gates(track, quad, next_gate, num_gates)]
    if gate_frame:
        parts.append(observe_gate_frame(track, quad, next_gate))
    return jnp.concatenate(parts)
