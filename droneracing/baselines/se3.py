"""Geometric SE(3) tracking control (Lee, Leok & McClamroch 2010) of a planned reference.

Feedback on position, velocity, attitude and body rates, with the reference's acceleration,
body rates and angular acceleration fed forward; the wrench is mapped to rotor thrusts by the
inverse allocation matrix and then to the environment's actions in [-1, 1].
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from droneracing.core.dynamics import QuadParams, allocation_matrix
from droneracing.core.env import thrust_to_action
from droneracing.core.vecmath import normalize, quat_to_rot


class Reference(NamedTuple):
    """A reference sampled on a uniform time grid (leading axis T).

    If ``period`` > 0 the part from ``loop_start`` to the end repeats (a closed lap after a lead-in
    from rest); otherwise the reference is clamped at its ends.
    """

    dt: Array  # () s, grid spacing
    period: Array  # () s, lap time if periodic, else 0
    loop_start: Array  # () s, where the periodic part begins (0 without a lead-in)
    pos: Array  # (T, 3) world, m
    vel: Array  # (T, 3) world, m/s
    acc: Array  # (T, 3) world, m/s^2
    quat: Array  # (T, 4) (w, x, y, z)
    ang_vel: Array  # (T, 3) body, rad/s
    ang_acc: Array  # (T, 3) body, rad/s^2
    thrust: Array  # (T, 4) N


@dataclasses.dataclass(frozen=True)
class SE3Gains:
    """Gains as natural frequencies (rad/s) and damping ratios, so they do not depend on mass or J."""

    pos_freq: float = 4.0
    """Position loop natural frequency."""
    pos_damping: float = 0.9
    """Position loop damping ratio."""
    att_freq: float = 18.0
    """Attitude loop natural frequency (keep well under pi / ctrl_dt)."""
    att_damping: float = 0.8
    """Attitude loop damping ratio."""
    lookahead: float = 0.01
    """Feed-forward read this far (s) ahead: about half the control period, as the action is held."""


def reference_from_plan(plan: Any, params: QuadParams, dt: float = 0.002) -> Reference:
    """Resample a :class:`droneracing.baselines.trajectory.Plan` onto a uniform grid.

    A closed plan repeats from ``plan.loop_start`` (its lead-in, if any, ends there).
    """
    t = np.asarray(plan.times, float)
    grid = np.linspace(0.0, t[-1], max(2, int(round(t[-1] / dt)) + 1))
    quat = np.asarray(plan.states[:, 3:7], float).copy()
    for k in range(1, len(quat)):  # one sign along the trajectory so interpolation is smooth
        if quat[k] @ quat[k - 1] < 0:
            quat[k] = -quat[k]
    def col(v):
        return np.stack([np.interp(grid, t, v[:, i]) for i in range(v.shape[1])], axis=1)
    thrust = np.asarray(plan.thrusts)[np.clip(np.searchsorted(t, grid, "right") - 1, 0, len(t) - 1)]
    q = col(quat)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    ang_vel = col(np.asarray(plan.states[:, 10:13]))
    z_b = np.asarray(jax.vmap(quat_to_rot)(jnp.asarray(q)))[:, :, 2]
    acc = z_b * thrust.sum(1, keepdims=True) / float(params.mass) - np.array([0.0, 0.0, float(params.gravity)])
    loop_start = float(plan.loop_start)
    def f32(v):
        return jnp.asarray(v, jnp.float32)
    return Reference(dt=f32(grid[1] - grid[0]), period=f32(t[-1] - loop_start if plan.closed else 0.0),
                     loop_start=f32(loop_start), pos=f32(col(plan.states[:, 0:3])), vel=f32(col(plan.states[:, 7:10])),
                     acc=f32(acc), quat=f32(q), ang_vel=f32(ang_vel),
                     ang_acc=f32(np.gradient(ang_vel, grid, axis=0)), thrust=f32(thrust))


def sample(ref: Reference, t: Array) -> Reference:
    """The reference at time t (linear interpolation; the loop repeats if periodic, else clamped)."""
    last = ref.pos.shape[0] - 1
    wrapped = ref.loop_start + jnp.mod(t - ref.loop_start, jnp.maximum(ref.period, 1e-9))
    t = jnp.where((ref.period > 0) & (t > ref.loop_start), wrapped, t)
    s = jnp.clip(t / ref.dt, 0.0, last)
    i = jnp.minimum(jnp.floor(s).astype(jnp.int32), last - 1)
    w = s - i
    def lerp(v):
        return (1 - w) * v[i] + w * v[i + 1]
    return Reference(ref.dt, ref.period, ref.loop_start, *(lerp(v) for v in ref[3:]))


def _vee(m: Array) -> Array:
    return jnp.array([m[2, 1], m[0, 2], m[1, 0]])


def se3_thrust(ref: Reference, params: QuadParams, gains: SE3Gains, pos: Array, quat: Array, vel: Array,
               ang_vel: Array, time: Array) -> Array:
    """Rotor thrusts (4,) N commanded by the SE(3) law at ``time``."""
    now, ff = sample(ref, time), sample(ref, time + gains.lookahead)
    kp, kv = gains.pos_freq ** 2, 2 * gains.pos_damping * gains.pos_freq
    kr, kw = gains.att_freq ** 2, 2 * gains.att_damping * gains.att_freq
    acc_cmd = ff.acc - kp * (pos - now.pos) - kv * (vel - now.vel) + jnp.array([0.0, 0.0, 1.0]) * params.gravity
    rot, rot_ref = quat_to_rot(quat), quat_to_rot(normalize(ff.quat))
    z_d = normalize(acc_cmd)
    y_d = normalize(jnp.cross(z_d, rot_ref[:, 0]))
    rot_d = jnp.stack([jnp.cross(y_d, z_d), y_d, z_d], axis=1)
    collective = params.mass * acc_cmd @ rot[:, 2]
    e_r = 0.5 * _vee(rot_d.T @ rot - rot.T @ rot_d)
    rel = rot.T @ rot_d
    e_w = ang_vel - rel @ ff.ang_vel
    alpha = -kr * e_r - kw * e_w + rel @ ff.ang_acc
    torque = params.inertia * alpha + jnp.cross(ang_vel, params.inertia * ang_vel)
    return allocate(params, collective, torque)


def allocate(params: QuadParams, collective: Array, torque: Array) -> Array:
    """Rotor thrusts (4,) for collective thrust (N) and body torque (3,), yaw torque last in priority.

    Roll and pitch share the rotors with the collective; the yaw torque (kappa = 0.01 m makes it
    expensive) is scaled down to what still fits in [thrust_min, thrust_max], so a yaw error can
    never take the thrust that holds the path.
    """
    inv = jnp.linalg.inv(allocation_matrix(params))
    base = inv @ jnp.concatenate([collective[None], torque[:2], jnp.zeros(1)])
    yaw = inv[:, 3] * torque[2]
    room = jnp.where(yaw > 0, params.thrust_max - base, params.thrust_min - base)
    scale = jnp.where(jnp.abs(yaw) > 1e-9, room / jnp.where(jnp.abs(yaw) > 1e-9, yaw, 1.0), jnp.inf)
    return base + jnp.clip(jnp.min(scale), 0.0, 1.0) * yaw


def make_tracking_policy(reference: Reference, params: QuadParams,
                         gains: SE3Gains = SE3Gains()) -> Callable[[Any, Any, Array], Array]:
    """policy(state, obs, key) -> action (4,) flying ``reference``; state has .quad and .time."""

    def policy(state: Any, obs: Any, key: Array) -> Array:
        del obs, key
        q = state.quad
        f = se3_thrust(reference, params, gains, q.pos, q.quat, q.vel, q.ang_vel, state.time)
        return jnp.clip(thrust_to_action(params, f), -1.0, 1.0)

    return policy
