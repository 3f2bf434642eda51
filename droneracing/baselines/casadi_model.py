"""CasADi twin of :mod:`droneracing.core.dynamics` for the time-optimal NLP and the tracking MPC.

:func:`rk4_step_sx` is the rigid-body step (no motor lag; no drag unless asked for), the time-optimal
planner's model. :func:`model_step_sx` adds the options of :class:`droneracing.core.dynamics.SimConfig`:
linear drag and first-order motor lag, whose step is the simulator's (the exact lag solution per
sub-step, its mean thrust held in the RK4 step of the rigid body). Tests check that a step here equals
the JAX simulator's on random states and inputs.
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


def derivative_sx(params: QuadParams, drag: bool = False) -> ca.Function:
    """f(x (13,), u (4,)) -> dx/dt, the rigid-body model with per-rotor thrusts in newtons; ``drag``: the
    acceleration includes the linear drag ``-R diag(params.drag) R^T v`` (as ``SimConfig(drag=True)``)."""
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
    rot = quat_to_rot_sx(q)
    acc = rot[:, 2] * c - ca.vertcat(0, 0, g)
    if drag:
        acc = acc - ca.mtimes(rot, ca.DM([float(d) for d in params.drag]) * ca.mtimes(rot.T, v))
    jw = ca.vertcat(jx * wx, jy * wy, jz * wz)
    ang_acc = (eta - ca.cross(w, jw)) / ca.vertcat(jx, jy, jz)
    return ca.Function("f", [x, u], [ca.vertcat(v, q_dot, acc, ang_acc)])


def _rk4(f: ca.Function, y: ca.SX, u: ca.SX, h: ca.SX) -> ca.SX:
    """One classic RK4 step of dy/dt = f(y, u), u held, followed by the quaternion's normalization."""
    k1 = f(y, u)
    k2 = f(y + 0.5 * h * k1, u)
    k3 = f(y + 0.5 * h * k2, u)
    k4 = f(y + h * k3, u)
    y = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.vertcat(y[0:3], y[3:7] / ca.norm_2(y[3:7]), y[7:13])


def rk4_step_sx(params: QuadParams, num_substeps: int = 1, drag: bool = False) -> ca.Function:
    """F(x, u, dt) -> x after ``num_substeps`` RK4 steps, quaternion normalized after each; ``drag`` as
    :func:`derivative_sx` (off: the time-optimal planner's model)."""
    f = derivative_sx(params, drag)
    x, u, dt = ca.SX.sym("x", 13), ca.SX.sym("u", 4), ca.SX.sym("dt")
    h = dt / num_substeps
    y = x
    for _ in range(num_substeps):
        y = _rk4(f, y, u, h)
    return ca.Function("F", [x, u, dt], [y])


def model_step_sx(params: QuadParams, num_substeps: int = 1, motor_lag: bool = False,
                  drag: bool = False) -> ca.Function:
    """F(z, u, dt) -> z after ``dt`` s with the commanded rotor thrusts ``u`` (4,) N held, in
    ``num_substeps`` equal sub-steps: the step of :func:`droneracing.core.dynamics.make_step` for
    ``SimConfig(motor_lag, drag)`` in 'rotor' mode, without the clipping of ``u`` to the rotor bounds.

    Without lag, z = x (13,) and F is :func:`rk4_step_sx`. With lag, z = [x, f] (17,) with f the produced
    rotor thrusts, df/dt = (u - f) / ``params.motor_tau``: per sub-step of length h, the rigid body takes
    an RK4 step under the mean thrust of the exact lag solution over it,
    u + (f - u) tau / h (1 - exp(-h / tau)), and f becomes u + (f - u) exp(-h / tau).
    """
    if not motor_lag:
        return rk4_step_sx(params, num_substeps, drag)
    f = derivative_sx(params, drag)
    z, u, dt = ca.SX.sym("z", 17), ca.SX.sym("u", 4), ca.SX.sym("dt")
    tau = float(params.motor_tau)
    h = dt / num_substeps
    decay = ca.exp(-h / tau)
    x, thrust = z[:13], z[13:]
    for _ in range(num_substeps):
        mean = u + (thrust - u) * tau / h * (1.0 - decay)
        x = _rk4(f, x, mean, h)
        thrust = u + (thrust - u) * decay
    return ca.Function("F", [z, u, dt], [ca.vertcat(x, thrust)])
