"""Differential flatness of the quadrotor (z up, gravity -g e_z), vectorized over time.

From position derivatives and heading to attitude, body rates, angular acceleration and the
four rotor thrusts (inverse of :func:`droneracing.core.dynamics.allocation_matrix`). All inputs are
numpy arrays with a leading time axis T; quaternions are (w, x, y, z), body to world.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from droneracing.core.dynamics import QuadParams, allocation_matrix


class FlatState(NamedTuple):
    """Full state and input along a flat trajectory (leading axis T)."""

    quat: np.ndarray  # (T, 4) (w, x, y, z)
    ang_vel: np.ndarray  # (T, 3) body frame, rad/s
    ang_acc: np.ndarray  # (T, 3) body frame, rad/s^2
    collective: np.ndarray  # (T,) mass-normalized thrust c, m/s^2
    thrust: np.ndarray  # (T, 4) rotor thrusts, N


def rot_to_quat(rot: np.ndarray) -> np.ndarray:
    """(T, 4) unit quaternions (w, x, y, z) of (T, 3, 3) rotation matrices (Shepperd's method)."""
    rot = np.asarray(rot, float)
    tr = np.trace(rot, axis1=-2, axis2=-1)
    diag = np.stack([tr, rot[..., 0, 0], rot[..., 1, 1], rot[..., 2, 2]], axis=-1)
    best = np.argmax(diag, axis=-1)
    q = np.zeros(rot.shape[:-2] + (4,))
    r = rot
    cand = [
        np.stack([1 + tr, r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1),
        np.stack([r[..., 2, 1] - r[..., 1, 2], 1 + 2 * r[..., 0, 0] - tr, r[..., 0, 1] + r[..., 1, 0],
                  r[..., 0, 2] + r[..., 2, 0]], -1),
        np.stack([r[..., 0, 2] - r[..., 2, 0], r[..., 0, 1] + r[..., 1, 0], 1 + 2 * r[..., 1, 1] - tr,
                  r[..., 1, 2] + r[..., 2, 1]], -1),
        np.stack([r[..., 1, 0] - r[..., 0, 1], r[..., 0, 2] + r[..., 2, 0], r[..., 1, 2] + r[..., 2, 1],
                  1 + 2 * r[..., 2, 2] - tr], -1),
    ]
    for k in range(4):
        q = np.where((best == k)[..., None], cand[k], q)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return q * np.where(q[..., :1] < 0, -1.0, 1.0)  # w >= 0 for a unique representative


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1)


def flat_to_state(params: QuadParams, acc: np.ndarray, jerk: np.ndarray, snap: np.ndarray,
                  yaw: np.ndarray, yaw_rate: np.ndarray, yaw_acc: np.ndarray) -> FlatState:
    """Attitude, rates, angular acceleration and rotor thrusts from flat outputs.

    Args: acc, jerk, snap (T, 3) world frame; yaw, yaw_rate, yaw_acc (T,) heading and its
    derivatives. Singular only where the thrust direction is parallel to the heading's y axis.
    """
    g = float(params.gravity)
    t = acc + np.array([0.0, 0.0, g])
    c = np.linalg.norm(t, axis=-1)
    z_b = t / c[:, None]
    cy, sy = np.cos(yaw), np.sin(yaw)
    zero = np.zeros_like(yaw)
    x_c = np.stack([cy, sy, zero], -1)
    y_c = np.stack([-sy, cy, zero], -1)
    cross = np.cross(y_c, z_b)
    n = np.linalg.norm(cross, axis=-1)
    x_b = cross / n[:, None]
    y_b = np.cross(z_b, x_b)
    c_dot = _dot(z_b, jerk)
    wx = -_dot(y_b, jerk) / c
    wy = _dot(x_b, jerk) / c
    wz = (yaw_rate * _dot(x_c, x_b) + wy * _dot(y_c, z_b)) / n
    wx_dot = (-_dot(y_b, snap) - 2 * c_dot * wx + c * wy * wz) / c
    wy_dot = (_dot(x_b, snap) - 2 * c_dot * wy - c * wx * wz) / c
    # Differentiate x_B . y_C = 0 twice (x_B' = wz y_B - wy z_B, etc.) to get wz'.
    xb_d = wz[:, None] * y_b - wy[:, None] * z_b
    yb_d = -wz[:, None] * x_b + wx[:, None] * z_b
    zb_d = wy[:, None] * x_b - wx[:, None] * y_b
    xc_d = yaw_rate[:, None] * y_c
    yc_d = -yaw_rate[:, None] * x_c
    wz_dot = (wy_dot * _dot(z_b, y_c) + wy * (_dot(zb_d, y_c) + _dot(z_b, yc_d))
              + yaw_acc * _dot(x_b, x_c) + yaw_rate * (_dot(xb_d, x_c) + _dot(x_b, xc_d))
              - wz * (_dot(yb_d, y_c) + _dot(y_b, yc_d))) / n
    rot = np.stack([x_b, y_b, z_b], axis=-1)
    ang_vel = np.stack([wx, wy, wz], -1)
    ang_acc = np.stack([wx_dot, wy_dot, wz_dot], -1)
    inertia = np.asarray(params.inertia, float)
    torque = inertia * ang_acc + np.cross(ang_vel, inertia * ang_vel)
    wrench = np.concatenate([(float(params.mass) * c)[:, None], torque], axis=-1)
    thrust = np.linalg.solve(np.asarray(allocation_matrix(params), float), wrench.T).T
    return FlatState(rot_to_quat(rot), ang_vel, ang_acc, c, thrust)
