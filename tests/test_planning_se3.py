"""SE(3) tracking of a min-snap reference in the JAX simulator."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from droneracing.control.se3 import make_tracking_policy, reference_from_plan, sample
from droneracing.dynamics import QuadState, SimConfig, make_step, paper_quad
from droneracing.planning.minsnap import MinSnapConfig, plan_min_snap
from droneracing.track import make_track


class FakeEnvState(NamedTuple):
    quad: QuadState
    time: jax.Array


def test_se3_tracks_min_snap_lap():
    params = paper_quad(3.3)
    track = make_track([[0.0, 0, 2], [6, 2, 3], [8, 9, 2], [1, 10, 4], [-4, 5, 2.5]],
                       yaw=[0.3, 1.2, 2.5, -2.6, -1.2], size=1.6)
    plan = plan_min_snap(track, params, MinSnapConfig(opt_iters=10, refine_iters=0))
    ref = reference_from_plan(plan, params)
    policy = jax.jit(make_tracking_policy(ref, params))
    step = make_step(SimConfig())
    x0 = jnp.asarray(plan.states[0], jnp.float32)
    state = FakeEnvState(QuadState(x0[:3] + jnp.array([0.1, -0.1, 0.0]), x0[3:7], x0[7:10], x0[10:13],
                                   jnp.asarray(plan.thrusts[0], jnp.float32)), jnp.float32(0.0))

    def body(s, _):
        a = policy(s, None, jax.random.key(0))
        cmd = params.thrust_min + 0.5 * (a + 1.0) * (params.thrust_max - params.thrust_min)
        s = FakeEnvState(step(params, s.quad, cmd), s.time + 0.02)
        return s, (s.quad.pos, s.time)

    n = int(1.5 * plan.lap_time / 0.02)  # one and a half laps: the reference wraps around
    _, (pos, t) = jax.lax.scan(body, state, None, length=n)
    ref_pos = jax.vmap(lambda tt: sample(ref, tt).pos)(t)
    err = np.linalg.norm(np.asarray(pos - ref_pos), axis=1)
    assert err[-n // 2:].max() < 0.1, err.max()  # initial 14 cm offset decays, then stays small
