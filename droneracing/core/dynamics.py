"""Quadrotor rigid-body dynamics with per-rotor thrust inputs (paper, section III-A).

State ``x = [pos, quat, vel, ang_vel]`` (see :mod:`droneracing.core.vecmath` for frames), input the
four rotor thrusts ``u = [f1, f2, f3, f4]`` in newtons (the paper's), or, with ``SimConfig.action =
"rate"``, a collective thrust and body rates that a rate controller turns into rotor thrusts at every
RK4 sub-step (the interface of a flight controller). Integrated with RK4; the quaternion is
renormalized after every RK4 step. Optional first-order motor lag and linear drag are chosen
when the step function is built, never branched on inside it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import jax
import jax.numpy as jnp
from flax import struct
from jax import Array

from droneracing.core.vecmath import quat_derivative, quat_to_rot

GRAVITY = 9.81  # m/s^2, the paper's g_z
SQRT2 = math.sqrt(2.0)


@struct.dataclass
class QuadParams:
    """Physical parameters of one quadrotor; a pytree, so a batch can be randomized."""

    mass: Array  # () kg
    inertia: Array  # (3,) diagonal of J, kg m^2
    arm_length: Array  # () m, centre to rotor; torques use l / sqrt(2)
    kappa: Array  # () m, rotor torque constant (yaw torque per newton of thrust)
    thrust_min: Array  # () N, per rotor
    thrust_max: Array  # () N, per rotor
    motor_tau: Array  # () s, time constant of the first-order motor lag (if enabled)
    drag: Array  # (3,) 1/s, linear drag coefficients along the body axes (if enabled)
    gravity: Array  # () m/s^2
    radius: Array  # () m, the sphere around the centre that holds the body: what touches gates and ground


PROPELLER_RADIUS = 0.0635  # m, a 5-inch propeller (the paper's real quadrotor, section V-F)
BODY_RADIUS = 0.17 + PROPELLER_RADIUS  # m, arm length (paper, section IV) plus propeller radius


def paper_quad(thrust_to_weight: float = 3.3, mass: float = 0.73, radius: float = BODY_RADIUS) -> QuadParams:
    """The paper's quadrotor: J, kappa and l from the paper, mass from Flightmare's default; its
    body is the sphere through the propeller tips (``radius``)."""
    f_max = thrust_to_weight * mass * GRAVITY / 4.0
    def f32(v):
        return jnp.asarray(v, jnp.float32)
    return QuadParams(
        mass=f32(mass), inertia=f32([0.003, 0.003, 0.005]), arm_length=f32(0.17),
        kappa=f32(0.01), thrust_min=f32(0.0), thrust_max=f32(f_max), motor_tau=f32(0.033),
        drag=f32([0.3, 0.3, 0.0]), gravity=f32(GRAVITY), radius=f32(radius))


@struct.dataclass
class QuadState:
    """State of one quadrotor."""

    pos: Array  # (3,) world frame, m
    quat: Array  # (4,) (w, x, y, z), body to world
    vel: Array  # (3,) world frame, m/s
    ang_vel: Array  # (3,) body frame, rad/s
    thrust: Array  # (4,) N, rotor thrusts actually produced (differ from commands with motor lag)


ACTIONS = ("rotor", "rate")
"""The command interfaces of the simulator (SimConfig.action)."""


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Static simulator settings; they decide which functions the step is built from."""

    ctrl_dt: float = 0.02
    """Control period in seconds (50 Hz): one action is held this long."""
    max_substep: float = 0.005
    """Largest RK4 step in seconds; the control period is split into equal sub-steps."""
    motor_lag: bool = False
    """First-order lag from commanded to produced rotor thrust, time constant ``motor_tau``."""
    drag: bool = False
    """Linear aerodynamic drag ``-R diag(drag) R^T v``."""
    action: str = "rotor"
    """What a command is: 'rotor', the four rotor thrusts (N); 'rate', collective thrust (m/s^2) and body
    rates (rad/s), tracked by :func:`rate_controller` at every sub-step."""
    rate_gain: tuple[float, float, float] = (40.0, 40.0, 10.0)
    """Rate controller's gains K (1/s) about the body x, y, z axes: unsaturated, a body rate follows
    its command as d(omega)/dt = K (omega_cmd - omega), time constant 1 / K (25 ms in roll and pitch,
    100 ms in yaw, whose torque is weak); the 10-90% rise time is ln(9) / K."""
    max_rate: tuple[float, float, float] = (12.0, 12.0, 6.0)
    """Body rates (rad/s) that actions of +-1 command in 'rate' mode."""

    def __post_init__(self):
        if self.action not in ACTIONS:
            raise ValueError(f"SimConfig.action must be one of {ACTIONS}, got {self.action!r}")

    @property
    def num_substeps(self) -> int:
        """RK4 sub-steps per control period."""
        return max(1, math.ceil(self.ctrl_dt / self.max_substep - 1e-9))


def mix(params: QuadParams, thrust: Array) -> tuple[Array, Array]:
    """Mass-normalized collective thrust c (m/s^2) and body torque eta (N m), as the paper."""
    f1, f2, f3, f4 = thrust
    arm = params.arm_length / SQRT2
    c = (f1 + f2 + f3 + f4) / params.mass
    eta = jnp.array([
        arm * (f1 - f2 - f3 + f4),
        arm * (-f1 - f2 + f3 + f4),
        params.kappa * (f1 - f2 + f3 - f4),
    ])
    return c, eta


def allocation_matrix(params: QuadParams) -> Array:
    """(4, 4) matrix A with [m c, eta] = A f; its inverse gives rotor thrusts from a wrench."""
    arm = params.arm_length / SQRT2
    k = params.kappa
    one = jnp.ones_like(arm)
    return jnp.array([[one, one, one, one], [arm, -arm, -arm, arm], [-arm, -arm, arm, arm], [k, -k, k, -k]])


ROTOR_SIGNS = jnp.array([[1.0, -1.0, -1.0, 1.0], [-1.0, -1.0, 1.0, 1.0], [1.0, -1.0, 1.0, -1.0]])
"""Rows: the sign of each rotor's thrust in the x, y and z torque (the rows of :func:`allocation_matrix`)."""


def rate_controller(params: QuadParams, gain: Array, ang_vel: Array, cmd: Array) -> Array:
    """Rotor thrusts (4,) in newtons, unclipped, that give the collective thrust ``cmd[0]`` (m/s^2) and
    the torque ``J K (omega_cmd - omega) + omega x J omega`` for body rates ``cmd[1:]`` (rad/s) on the
    quadrotor ``params``: the inverse of :func:`mix` (its sign vectors are orthogonal)."""
    j = params.inertia
    torque = j * gain * (cmd[1:] - ang_vel) + jnp.cross(ang_vel, j * ang_vel)
    arm = params.arm_length / SQRT2
    scaled = torque / jnp.stack([arm, arm, params.kappa])
    return 0.25 * (params.mass * cmd[0] + scaled @ ROTOR_SIGNS)


def _linear_acc(params: QuadParams, quat: Array, vel: Array, thrust: Array, drag: bool) -> Array:
    rot = quat_to_rot(quat)
    c, _ = mix(params, thrust)
    acc = rot[:, 2] * c + jnp.array([0.0, 0.0, -1.0]) * params.gravity
    if drag:
        acc = acc - rot @ (params.drag * (rot.T @ vel))
    return acc


def make_derivative(drag: bool = False) -> Callable[[QuadParams, Array, Array], Array]:
    """Build f(params, x, u) -> dx/dt on the flat state x = [pos, quat, vel, ang_vel] (13,)."""

    def derivative(params: QuadParams, x: Array, thrust: Array) -> Array:
        quat, vel, ang_vel = x[3:7], x[7:10], x[10:13]
        _, eta = mix(params, thrust)
        j = params.inertia
        ang_acc = (eta - jnp.cross(ang_vel, j * ang_vel)) / j
        return jnp.concatenate([
            vel, quat_derivative(quat, ang_vel),
            _linear_acc(params, quat, vel, thrust, drag), ang_acc])

    return derivative


def rk4(f: Callable, params: QuadParams, x: Array, u: Array, dt: float) -> Array:
    """One classic RK4 step of dx/dt = f(params, x, u) with u held constant."""
    k1 = f(params, x, u)
    k2 = f(params, x + 0.5 * dt * k1, u)
    k3 = f(params, x + 0.5 * dt * k2, u)
    k4 = f(params, x + dt * k3, u)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def to_vector(state: QuadState) -> Array:
    """Flat (13,) state [pos, quat, vel, ang_vel]."""
    return jnp.concatenate([state.pos, state.quat, state.vel, state.ang_vel])


def from_vector(x: Array, thrust: Array) -> QuadState:
    """Inverse of :func:`to_vector`."""
    return QuadState(pos=x[0:3], quat=x[3:7], vel=x[7:10], ang_vel=x[10:13], thrust=thrust)


MAX_UNROLLED_SUBSTEPS = 8
"""Sub-steps per control period up to which the compiled step is unrolled (the default has 4)."""


def rotor_command(cfg: SimConfig, params: QuadParams, ang_vel: Array, cmd: Array,
                  ctrl: QuadParams | None = None) -> Array:
    """The rotor thrusts (4,) in newtons that a command asks of the rotors at body rates ``ang_vel``
    (see :func:`make_step`): in 'rotor' mode the command clipped to the bounds."""
    if cfg.action == "rotor":
        return jnp.clip(cmd, params.thrust_min, params.thrust_max)
    ctrl = params if ctrl is None else ctrl
    gain = jnp.asarray(cfg.rate_gain, jnp.float32)
    share = (rate_controller(ctrl, gain, ang_vel, cmd) - ctrl.thrust_min) / (ctrl.thrust_max - ctrl.thrust_min)
    return jnp.clip(params.thrust_min + share * (params.thrust_max - params.thrust_min), params.thrust_min,
                    params.thrust_max)


def make_step(cfg: SimConfig) -> Callable[..., QuadState]:
    """Build step(params, state, cmd, ctrl=None) advancing one control period ``cfg.ctrl_dt``.

    'rotor': ``cmd`` (4,) is the rotor thrusts in newtons, clipped to [thrust_min, thrust_max]. 'rate':
    ``cmd`` is (collective thrust m/s^2, body rates rad/s); at every sub-step :func:`rate_controller`,
    which knows the quadrotor ``ctrl`` (default ``params``: a controller tuned for a nominal drone that
    flies another), computes rotor thrusts, which go to the rotors as the same share of ``ctrl``'s
    thrust range and so give ``params``' thrust at that share, clipped to its bounds.
    """
    f = make_derivative(cfg.drag)
    n = cfg.num_substeps
    dt = cfg.ctrl_dt / n

    def motor(params: QuadParams, thrust: Array, cmd: Array) -> tuple[Array, Array]:
        """(mean thrust over the sub-step, thrust at its end) of the first-order lag."""
        if not cfg.motor_lag:
            return cmd, cmd
        # Exact solution with the command held: f(t) = cmd + (f0 - cmd) exp(-t / tau).
        decay = jnp.exp(-dt / params.motor_tau)
        mean = cmd + (thrust - cmd) * params.motor_tau / dt * (1.0 - decay)
        return mean, cmd + (thrust - cmd) * decay

    def step(params: QuadParams, state: QuadState, cmd: Array, ctrl: QuadParams | None = None) -> QuadState:
        def substep(carry, _):
            x, thrust = carry
            mean, thrust = motor(params, thrust, rotor_command(cfg, params, x[10:13], cmd, ctrl))
            x = rk4(f, params, x, mean, dt)
            return (x.at[3:7].set(x[3:7] / jnp.linalg.norm(x[3:7])), thrust), None

        # Traced once and, for the few sub-steps of a control period, unrolled when compiled: the program of
        # a Python loop at a fraction of the tracing. Many sub-steps (a convergence study) stay a loop.
        (x, thrust), _ = jax.lax.scan(substep, (to_vector(state), state.thrust), None, length=n,
                                      unroll=n <= MAX_UNROLLED_SUBSTEPS)
        return from_vector(x, thrust)

    return step


def linear_acceleration(params: QuadParams, state: QuadState, drag: bool = False) -> Array:
    """World-frame acceleration (3,) of the state under its produced rotor thrusts."""
    return _linear_acc(params, state.quat, state.vel, state.thrust, drag)


def hover_state(params: QuadParams, pos: Array, quat: Array) -> QuadState:
    """At rest at ``pos`` with attitude ``quat``, rotors at hover thrust."""
    hover = params.mass * params.gravity / 4.0
    return QuadState(pos=jnp.asarray(pos, jnp.float32), quat=jnp.asarray(quat, jnp.float32),
                     vel=jnp.zeros(3), ang_vel=jnp.zeros(3), thrust=jnp.full(4, hover))
