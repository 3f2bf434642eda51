"""CasADi twin of :mod:`droneracing.core.dynamics` (no drag, no motor lag) for the time-optimal NLP.

A test checks that one step here equals :func:`droneracing.core.dynamics.rk4` plus quaternion
normalization on random states and inputs.
"""

from __future__ import annotations

import math

import casadi as ca

from droneracing.core.dynamics import QuadParams


def quat_to_rot_sx(q: ca.SX) -> ca.SX:
    """(3, 3) rotation matrix of a (w, x, y, z) quaternion, as in droneracing.core.vecmath."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def derivative_sx(params: QuadParams) -> ca.Function:
    """f(x (13,), u (4,)) -> dx/dt, the rigid-body model with per-rotor thrusts in newtons."""
    x, u = ca.SX.sym("x", 13), ca.SX.sym("u", 4)
    mass, g = float(params.mass), float(params.gravity)
    jx, jy, jz = (float(v) for v in params.inertia)
    arm = float(params.arm_length) / math.sqrt(2.0)
    k = float(params.kappa)
    q, v, w = x[3:7], x[7:10], x[10:13]
    c = (u[0] + u[1] + u[2] + u[3]) / mass
    eta = ca.vertcat(arm * (u[0] - u[1] - u[2] + u[3]), arm * (-u[0] - u[1] + u[2] + u[3]),
                     k * (u[0] - u[1] + u[2] - u[3]))
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    wx, wy, wz = w[0], w[1], w[2]
    q_dot = 0.5 * ca.vertcat(-qx * wx - qy * wy - qz * wz, qw * wx + qy * wz - qz * wy,
                             qw * wy - qx * wz + qz * wx, qw * wz + qx * wy - qy * wx)
    acc = quat_to_rot_sx(q)[:, 2] * c - ca.vertcat(0, 0, g)
    jw = ca.vertcat(jx * wx, jy * wy, jz * wz)
    ang_acc = (eta - ca.cross(w, jw)) / ca.vertcat(jx, jy, jz)
    return ca.Function("f", [x, u], [ca.vertcat(v, q_dot, acc, ang_acc)])


def rk4_step_sx(params: QuadParams, num_substeps: int = 1) -> ca.Function:
    """F(x, u, dt) -> x after ``num_substeps`` RK4 steps, quaternion normalized after each."""
    f = derivative_sx(params)
    x, u, dt = ca.SX.sym("x", 13), ca.SX.sym("u", 4), ca.SX.sym("dt")
    h = dt / num_substeps
    y = x
    for _ in range(num_substeps):
        k1 = f(y, u)
        k2 = f(y + 0.5 * h * k1, u)
        k3 = f(y + 0.5 * h * k2, u)
        k4 = f(y + h * k3, u)
        y = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        y = ca.vertcat(y[0:3], y[3:7] / ca.norm_2(y[3:7]), y[7:13])
    return ca.Function("F", [x, u, dt], [y])
