"""Rotation maths shared by the simulator, the environment and the planners.

Conventions, used everywhere in the package:

* World frame W is ENU: x east, y north, z up, metres. Gravity is -z.
* Body frame B: x forward, y left, z up along the collective thrust.
* Quaternions are (w, x, y, z), Hamilton product, and rotate body vectors into the
  world frame: ``v_W = rotate(q, v_B)``.
* Gate frames: x is the traversal direction (gate normal), y points left, z up.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array


def quat_mul(a: Array, b: Array) -> Array:
    """Hamilton product a * b of two (4,) quaternions (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return jnp.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def quat_to_rot(q: Array) -> Array:
    """(3, 3) rotation matrix R_WB of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    return jnp.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def rotate(q: Array, v: Array) -> Array:
    """Rotate the body-frame vector v (3,) into the world frame."""
    return quat_to_rot(q) @ v


def quat_from_yaw(yaw: Array) -> Array:
    """Level attitude with heading ``yaw`` (rad, 0 = +x, counter-clockwise)."""
    half = 0.5 * yaw
    return jnp.array([jnp.cos(half), 0.0 * half, 0.0 * half, jnp.sin(half)])


def quat_derivative(q: Array, ang_vel: Array) -> Array:
    """dq/dt = 0.5 * q * (0, omega_B) for body rates omega_B (rad/s)."""
    return 0.5 * quat_mul(q, jnp.concatenate([jnp.zeros(1, q.dtype), ang_vel]))


def normalize(v: Array, eps: float = 1e-12) -> Array:
    """v / |v|, safe at zero."""
    return v / jnp.sqrt(jnp.sum(v * v) + eps)


def yaw_to_rot(yaw: Array) -> Array:
    """(3, 3) frame of an upright gate whose traversal direction has heading ``yaw``."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    zero, one = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.array([[c, -s, zero], [s, c, zero], [zero, zero, one]])
