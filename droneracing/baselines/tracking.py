"""Flying a plan closed loop: a lead-in from rest, then SE(3) tracking through ``droneracing.evaluation.rollout``.

``droneracing.evaluation.rollout.evaluate`` starts every method at the track's start, at rest, and times
closed laps at the crossings of gate 1. A closed plan is a periodic lap that begins at gate 1 in
full flight, so the reference gets a lead-in: the minimum-time flight (same model, rotor bounds
and CasADi transcription as the time-optimal planner) from the start at rest to the lap's full
state at gate 1, attitude and body rates included. A polynomial lead-in cannot do this: the
lap's heading at gate 1 is free in the time-optimal plan and may differ from the start heading by
radians, and the weak yaw torque (kappa = 0.01 m) cannot turn it in a smooth polynomial without
rotor thrusts far out of bounds. Time is shifted so that t = 0 is the
start; the lap repeats from the end of the lead-in, which is not timed (laps run from the first
crossing of gate 1).

A plan at the rotor limits leaves no thrust for feedback, so the tracked reference may be planned
for a weaker quadrotor (``thrust_max`` times ``1 - margin``) and flown on the real one.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from droneracing.baselines.se3 import SE3Gains, make_tracking_policy, reference_from_plan
from droneracing.baselines.timeopt import TimeOptConfig, plan_transfer
from droneracing.baselines.trajectory import Plan
from droneracing.core.dynamics import QuadParams
from droneracing.core.env import EnvConfig, make_params
from droneracing.core.track import Track
from droneracing.core.vecmath import quat_from_yaw
from droneracing.evaluation.rollout import Rollout, evaluate


def reduce_thrust(params: QuadParams, margin: float) -> QuadParams:
    """The same quadrotor with ``thrust_max`` scaled by ``1 - margin`` (thrust kept for feedback)."""
    if not 0.0 <= margin < 1.0:
        raise ValueError(f"track margin must be in [0, 1), got {margin}")
    return params.replace(thrust_max=params.thrust_max * (1.0 - margin))


def lead_in(plan: Plan, track: Track, params: QuadParams, cfg: TimeOptConfig = TimeOptConfig()) -> Plan:
    """``plan`` preceded by a minimum-time flight from the start at rest to its first state.

    Open plans already start there and are returned as they are. The lead-in respects
    ``params``' rotor bounds; time is shifted so that t = 0 is the start.
    """
    if not plan.closed:
        return plan
    x_start = np.r_[np.asarray(track.start_pos, float), np.asarray(quat_from_yaw(track.start_yaw), float), np.zeros(6)]
    normal, centre = np.asarray(track.normal[0], float), np.asarray(track.pos[0], float)
    # The environment ends a run that crosses the next gate's plane outside its opening, so the
    # lead-in stays behind gate 1 (when the start is) and swings round there, not through the plane.
    behind = (normal, centre) if normal @ (x_start[:3] - centre) < 0 else None
    t, x, u = plan_transfer(params, x_start, plan.states[0], cfg, behind=behind)
    k, duration = len(t) - 1, float(t[-1])  # the lead-in's last row is the plan's first
    return dataclasses.replace(
        plan, times=np.concatenate([t[:-1], plan.times + duration]), states=np.concatenate([x[:-1], plan.states]),
        thrusts=np.concatenate([u[:-1], plan.thrusts]), gate_times=plan.gate_times + duration,
        gate_index=plan.gate_index + k, loop_start=duration, extras={**plan.extras, "lead_in_s": duration})


def fly(plan: Plan, track: Track, params: QuadParams, laps: int = 4, env_cfg: EnvConfig = EnvConfig(),
        gains: SE3Gains = SE3Gains(), reference_params: QuadParams | None = None) -> Rollout:
    """Track ``plan`` (with a lead-in if closed) from the start at rest for ``laps`` laps.

    ``params`` is the quadrotor flown; ``reference_params`` (default ``params``) the one the plan
    was made for, whose bounds the lead-in respects.
    """
    flight = lead_in(plan, track, reference_params or params)
    ref = reference_from_plan(flight, params)
    policy = make_tracking_policy(ref, params, gains)
    max_time = flight.loop_start + (laps + 0.5) * plan.lap_time + 2.0
    return evaluate(env_cfg, make_params(params, track), policy, laps=laps, max_time=max_time,
                    key=jax.random.PRNGKey(0))

