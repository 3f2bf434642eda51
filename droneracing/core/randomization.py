"""Quadrotors drawn around a nominal one: dynamics randomization in training, model mismatch in evaluation.

A :class:`Randomization` is static (it is part of the environment's config): relative half-widths of the
physical parameters and the largest extra command latency. :func:`draw_quad` draws one quadrotor from a
key; the environment draws one per episode at its reset, so every environment flies its own and a key
fixes the draw. Zero ranges draw the nominal quadrotor exactly (``p * 1.0``).

:func:`mismatch` is the evaluation's rule for "the real drone is off by up to LEVEL": every modelled
parameter times U(1 - LEVEL, 1 + LEVEL), an effect the nominal simulator leaves out (motor lag, drag)
switched on at U(0, LEVEL) times the quadrotor's value of it, and a latency of up to
round(LEVEL x 100 ms / control period) periods.
"""

from __future__ import annotations

import dataclasses
import math

import jax
from jax import Array

from droneracing.core.dynamics import QuadParams

RELATIVE = ("mass", "inertia", "thrust", "arm_length", "drag", "motor_tau")
"""The Randomization fields that are relative half-widths, in the order of their keys."""

WORLD_KEY = 0x3D0
"""Folded into a reset's key for the draw of the episode's quadrotor and latency (EnvConfig.randomize)."""
MISMATCH_LATENCY_S = 0.1
"""Latency (s) of a mismatch of level 1: level L adds up to round(L x this / control period) periods."""


@dataclasses.dataclass(frozen=True)
class Randomization:
    """Ranges of the drawn quadrotors: each relative field r draws the nominal value times U(1 - r, 1 + r)."""

    mass: float = 0.0
    """Mass (the inertia is drawn on its own)."""
    inertia: float = 0.0
    """Each diagonal entry of the inertia, independently."""
    thrust: float = 0.0
    """Thrust coefficient: the rotors' thrust_min and thrust_max together (a command gives this much more)."""
    arm_length: float = 0.0
    """Arm length (the torque of a thrust difference; the collision body keeps its radius)."""
    drag: float = 0.0
    """Each linear drag coefficient, independently (acts where the simulator models drag)."""
    motor_tau: float = 0.0
    """Motor time constant (acts where the simulator models motor lag)."""
    latency: int = 0
    """Extra command latency: uniform in 0..latency whole control periods, on top of the fixed latency."""
    unmodelled: tuple[str, ...] = ()
    """Effects ("drag", "motor_tau") whose nominal value is taken as 0: drawn U(0, r) times the
    quadrotor's value (the model left them out; the drawn drone has them)."""

    def __post_init__(self):
        for name in RELATIVE:
            value = getattr(self, name)
            if not 0.0 <= value < 1.0:
                raise ValueError(f"Randomization.{name} must be in [0, 1), got {value}")
        if self.latency < 0:
            raise ValueError(f"Randomization.latency must be >= 0, got {self.latency}")
        for name in self.unmodelled:
            if name not in ("drag", "motor_tau"):
                raise ValueError(f"Randomization.unmodelled holds 'drag' or 'motor_tau', got {name!r}")


def _factor(key: Array, r: float, shape: tuple[int, ...] = ()) -> Array:
    return jax.random.uniform(key, shape, minval=1.0 - r, maxval=1.0 + r)


def draw_quad(key: Array, nominal: QuadParams, r: Randomization) -> QuadParams:
    """One quadrotor around ``nominal`` within the ranges ``r`` (see :class:`Randomization`)."""
    k = dict(zip(RELATIVE, jax.random.split(key, len(RELATIVE))))
    thrust = _factor(k["thrust"], r.thrust)

    def effect(name: str, value: Array) -> Array:
        rel = getattr(r, name)
        if name in r.unmodelled:
            return value * jax.random.uniform(k[name], value.shape, minval=0.0, maxval=rel)
        return value * _factor(k[name], rel, value.shape)

    return nominal.replace(
        mass=nominal.mass * _factor(k["mass"], r.mass),
        inertia=nominal.inertia * _factor(k["inertia"], r.inertia, (3,)),
        thrust_min=nominal.thrust_min * thrust, thrust_max=nominal.thrust_max * thrust,
        arm_length=nominal.arm_length * _factor(k["arm_length"], r.arm_length),
        drag=effect("drag", nominal.drag), motor_tau=effect("motor_tau", nominal.motor_tau))


def draw_latency(key: Array, r: Randomization) -> Array:
    """() int: the extra latency of one drawn quadrotor, uniform in 0..r.latency periods."""
    return jax.random.randint(key, (), 0, r.latency + 1)


def episode_world(r: Randomization, key: Array, quad: QuadParams) -> tuple[QuadParams, Array]:
    """(quadrotor, extra latency in periods) that an environment's reset with ``key`` draws around ``quad``."""
    k = jax.random.fold_in(key, WORLD_KEY)
    return draw_quad(k, quad, r), draw_latency(jax.random.fold_in(k, 1), r)


def mismatch(level: float, ctrl_dt: float, motor_lag: bool, drag: bool) -> Randomization:
    """The evaluation's model mismatch of ``level`` for a simulator that models ``motor_lag`` and
    ``drag`` or not (see the module's docstring); the world flown always models both."""
    if not 0.0 <= level < 1.0:
        raise ValueError(f"mismatch level must be in [0, 1), got {level}")
    periods = math.floor(level * MISMATCH_LATENCY_S / ctrl_dt + 0.5 + 1e-9)
    unmodelled = tuple(name for name, on in (("drag", drag), ("motor_tau", motor_lag)) if not on)
    return Randomization(mass=level, inertia=level, thrust=level, drag=level, motor_tau=level, latency=periods,
                         unmodelled=unmodelled)
