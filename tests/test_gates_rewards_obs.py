"""Hand-computed cases for gate crossing, every reward term and the observation."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from droneracing.core.dynamics import QuadState
from droneracing.core.gates import GATE_CRASHES, gate_events
from droneracing.core.observation import observe, observe_gates, spherical
from droneracing.core.rewards import (
    approach_reward,
    crash_reward,
    gate_distances,
    path_progress,
    progress_reward,
    safety_reward,
)
from droneracing.core.track import make_track
from droneracing.core.vecmath import quat_from_yaw

# Gate 0 at (0, 0, 2) traversed along +x; gate 1 at (10, 0, 2) traversed along +y. Opening 1.6 m,
# frame 0.3 m wide and of no depth, and a point drone: the crossing point alone decides
# (tests/test_body_collisions.py has the body and the frame's depth).
TRACK = make_track([[0.0, 0.0, 2.0], [10.0, 0.0, 2.0]], yaw=[0.0, math.pi / 2], closed=False, frame_depth=0.0)
POINT = 0.0


def events(p0, p1, target=0, miss_is_crash=False):
    return gate_events(TRACK, jnp.int32(target), jnp.array(p0), jnp.array(p1), POINT, miss_is_crash)


def test_through_the_opening_passes():
    e = events([-0.5, 0.3, 2.2], [0.5, 0.3, 2.2])
    assert bool(e.passed) and not bool(e.crashed)
    assert float(e.frac) == pytest.approx(0.5)
    np.testing.assert_allclose(e.offset, [0.3, 0.2], atol=1e-6)


def test_interpolated_crossing_point():
    e = events([-0.25, 0.0, 2.0], [0.75, 0.4, 2.0])  # plane at a quarter of the segment: y = 0.1
    assert bool(e.passed)
    assert float(e.frac) == pytest.approx(0.25)
    np.testing.assert_allclose(e.offset, [0.1, 0.0], atol=1e-6)


def test_beside_the_gate_is_neither_pass_nor_crash():
    e = events([-0.5, 3.0, 2.0], [0.5, 3.0, 2.0])  # 3 m left: outside opening + frame (0.8 + 0.3)
    assert not bool(e.passed) and not bool(e.crashed)


def test_flying_past_the_target_is_a_crash_when_asked():
    e = events([-0.5, 3.0, 2.0], [0.5, 3.0, 2.0], miss_is_crash=True)
    assert not bool(e.passed) and bool(e.crashed) and GATE_CRASHES[int(e.kind)] == "missed gate"
    e = events([-0.5, 0.3, 2.0], [0.5, 0.3, 2.0], miss_is_crash=True)  # through the opening: fine
    assert bool(e.passed) and not bool(e.crashed)
    e = events([10.0, -0.5, 5.0], [10.0, 0.5, 5.0], target=0, miss_is_crash=True)  # past a non-target gate
    assert not bool(e.crashed)


def test_grazing_the_frame_crashes():
    e = events([-0.5, 0.9, 2.0], [0.5, 0.9, 2.0], miss_is_crash=True)  # beyond the 0.8 m half-opening, in the frame
    assert not bool(e.passed) and bool(e.crashed) and GATE_CRASHES[int(e.kind)] == "gate frame"
    e = events([-0.5, 0.0, 2.0 + 1.05], [0.5, 0.0, 2.0 + 1.05])  # top bar
    assert bool(e.crashed)


def test_backwards_through_the_target_crashes():
    e = events([0.5, 0.0, 2.0], [-0.5, 0.0, 2.0])
    assert not bool(e.passed) and bool(e.crashed) and GATE_CRASHES[int(e.kind)] == "gate backwards"


def test_not_reaching_the_plane_does_nothing():
    e = events([-1.0, 0.0, 2.0], [-0.1, 0.0, 2.0])
    assert not bool(e.passed) and not bool(e.crashed) and int(e.kind) == 0


def test_frames_of_other_gates_are_obstacles_but_openings_are_not():
    # Moving along +y through gate 1 (target is gate 0): through its opening -> nothing.
    e = events([10.0, -0.5, 2.0], [10.0, 0.5, 2.0], target=0)
    assert not bool(e.passed) and not bool(e.crashed)
    e = events([10.95, -0.5, 2.0], [10.95, 0.5, 2.0], target=0)  # through gate 1's frame
    assert bool(e.crashed)


def test_progress_reward_projects_on_the_segment():
    g1, g2 = jnp.array([0.0, 0.0, 0.0]), jnp.array([3.0, 4.0, 0.0])  # unit direction (0.6, 0.8, 0)
    assert float(path_progress(jnp.array([3.0, 4.0, 7.0]), g1, g2)) == pytest.approx(5.0)
    # moving by (1, 1, 5): progress 0.6 + 0.8 = 1.4
    r = progress_reward(jnp.array([1.0, 0.0, 0.0]), jnp.array([2.0, 1.0, 5.0]), g1, g2)
    assert float(r) == pytest.approx(1.4, rel=1e-6)


def test_approach_reward_is_the_decrease_of_the_distance_to_the_gate():
    g = jnp.array([0.0, 0.0, 2.0])
    # from 5 m to 3 m away: +2; sideways on a circle around the gate: 0; away: negative
    assert float(approach_reward(jnp.array([5.0, 0.0, 2.0]), jnp.array([3.0, 0.0, 2.0]), g)) == pytest.approx(2.0)
    assert float(approach_reward(jnp.array([3.0, 4.0, 2.0]),
                                 jnp.array([0.0, 5.0, 2.0]), g)) == pytest.approx(0.0, abs=1e-6)
    assert float(approach_reward(jnp.array([0.0, 1.0, 2.0]), jnp.array([0.0, 2.0, 2.0]), g)) == pytest.approx(-1.0)
    # unlike the projection progress, flying parallel to the segment but off to the side earns less
    g1 = jnp.array([-10.0, 0.0, 2.0])
    on_axis = approach_reward(jnp.array([-4.0, 0.0, 2.0]), jnp.array([-3.0, 0.0, 2.0]), g)
    off_axis = approach_reward(jnp.array([-4.0, 3.0, 2.0]), jnp.array([-3.0, 3.0, 2.0]), g)
    assert float(off_axis) < float(on_axis) == pytest.approx(1.0)
    assert float(progress_reward(jnp.array([-4.0, 3.0, 2.0]), jnp.array([-3.0, 3.0, 2.0]), g1, g)) == pytest.approx(1.0)


def test_approach_funnel_pays_more_for_lining_up_with_the_gate_axis():
    g, n = jnp.array([0.0, 0.0, 2.0]), jnp.array([1.0, 0.0, 0.0])
    p0 = jnp.array([-4.0, 3.0, 2.0])
    along, sideways = jnp.array([-3.0, 3.0, 2.0]), jnp.array([-4.0, 2.0, 2.0])
    # k = 1 is the Euclidean distance, exactly
    for p1 in (along, sideways):
        assert float(approach_reward(p0, p1, g, n, 1.0)) == float(approach_reward(p0, p1, g))
    # k = 1: 5 - sqrt(18) = 0.757 along the axis beats 5 - sqrt(20) = 0.528 towards it
    assert float(approach_reward(p0, along, g, n, 1.0)) == pytest.approx(5.0 - 18 ** 0.5, rel=1e-6)
    # k = 4: sqrt(16 + 36) - sqrt(9 + 36) = 0.503 along, sqrt(52) - sqrt(16 + 16) = 1.554 towards the axis
    assert float(approach_reward(p0, along, g, n, 4.0)) == pytest.approx(52 ** 0.5 - 45 ** 0.5, rel=1e-6)
    assert float(approach_reward(p0, sideways, g, n, 4.0)) == pytest.approx(52 ** 0.5 - 32 ** 0.5, rel=1e-6)
    # on the axis the funnel changes nothing, behind the gate as in front of it
    assert float(approach_reward(jnp.array([-4.0, 0.0, 2.0]),
                                 jnp.array([-3.0, 0.0, 2.0]), g, n, 4.0)) == pytest.approx(1.0)
    assert float(approach_reward(jnp.array([4.0, 0.0, 2.0]),
                                 jnp.array([3.0, 0.0, 2.0]), g, n, 4.0)) == pytest.approx(1.0)


def test_safety_reward_hand_computed():
    # d_p = 1.0 from the plane, d_max = 2: f = 0.5, v = max(0.5 * 1.6 / 6, 0.05) = 0.13333
    # d_n = 0.4: r = -0.25 (1 - exp(-0.5 0.16 / 0.13333)) = -0.25 (1 - exp(-0.6)) = -0.112797
    r = safety_reward(jnp.float32(1.0), jnp.float32(0.4), jnp.float32(2.0), jnp.float32(1.6))
    assert float(r) == pytest.approx(-0.25 * (1 - math.exp(-0.6)), rel=1e-5)
    # On the gate axis there is no penalty; beyond d_max none; d_max = 0 switches the term off.
    assert float(safety_reward(jnp.float32(0.5), jnp.float32(0.0), jnp.float32(2.0), jnp.float32(1.6))) == 0.0
    assert float(safety_reward(jnp.float32(2.5), jnp.float32(1.0), jnp.float32(2.0), jnp.float32(1.6))) == 0.0
    assert float(safety_reward(jnp.float32(0.5), jnp.float32(1.0), jnp.float32(0.0), jnp.float32(1.6))) == 0.0
    # In the plane f = 1, v = 0.05: r = -(1 - exp(-0.5 * 0.01 / 0.05)) = -(1 - exp(-0.1))
    r = safety_reward(jnp.float32(0.0), jnp.float32(0.1), jnp.float32(2.0), jnp.float32(1.6))
    assert float(r) == pytest.approx(-(1 - math.exp(-0.1)), rel=1e-4)


def test_gate_distances_split_plane_and_axis():
    d_plane, d_axis = gate_distances(jnp.array([-1.5, 0.3, 2.4]), TRACK.pos[0], TRACK.normal[0])
    assert float(d_plane) == pytest.approx(1.5)
    assert float(d_axis) == pytest.approx(0.5, rel=1e-5)  # sqrt(0.3^2 + 0.4^2)


def test_crash_reward_is_capped():
    # 2.4 m from the centre of a 1.6 m gate: -(2.4 / 1.6)^2 = -2.25; far away: -20
    assert float(crash_reward(jnp.array([0.0, 2.4, 2.0]), TRACK.pos[0], TRACK.size[0])) == pytest.approx(-2.25)
    assert float(crash_reward(jnp.array([0.0, 100.0, 2.0]), TRACK.pos[0], TRACK.size[0])) == pytest.approx(-20.0)


def test_spherical_coordinates():
    np.testing.assert_allclose(spherical(jnp.array([0.0, 2.0, 0.0])), [2.0, math.pi / 2, math.pi / 2], atol=1e-6)
    np.testing.assert_allclose(spherical(jnp.array([1.0, 0.0, 1.0])), [math.sqrt(2), math.pi / 4, 0.0], atol=1e-6)


def test_gate_observation_of_a_crafted_state():
    # Drone at (-4, 0, 2) heading +y (yaw 90 deg): gate 0 is 4 m ahead along world +x, which is
    # the body's -y axis: body vector (0, -4, 0) -> r = 4, theta = pi/2, phi = -pi/2; alpha = 0.
    # Gate 1 seen from gate 0's frame (x along +x): (10, 0, 0) -> r = 10, theta = pi/2, phi = 0;
    # alpha_2: normal +y versus drone-to-gate (14, 0, 0) -> pi/2.
    quad = QuadState(pos=jnp.array([-4.0, 0.0, 2.0]), quat=quat_from_yaw(jnp.float32(math.pi / 2)),
                     vel=jnp.array([1.0, 2.0, 3.0]), ang_vel=jnp.array([0.1, 0.2, 0.3]), thrust=jnp.zeros(4))
    obs = observe_gates(TRACK, quad, jnp.int32(0), 2)
    np.testing.assert_allclose(obs, [4.0, math.pi / 2, -math.pi / 2, 0.0, 10.0, math.pi / 2, 0.0, math.pi / 2],
                               atol=1e-5)
    full = observe(TRACK, quad, jnp.array([0.0, 0.0, -1.0]), jnp.int32(0), 2)
    assert full.shape == (26,)
    np.testing.assert_allclose(full[:6], [1.0, 2.0, 3.0, 0.0, 0.0, -1.0])
    np.testing.assert_allclose(full[6:15], [0, -1, 0, 1, 0, 0, 0, 0, 1], atol=1e-6)  # R_WB row-major
    np.testing.assert_allclose(full[15:18], [0.1, 0.2, 0.3])
    # gate-frame extension: gate 1 at (10, 0, 2) faces +y, so its frame is the world turned by 90 deg:
    # drone at (-4, 0, 2) - (10, 0, 2) = (-14, 0, 0) world -> (0, 14, 0); velocity (1, 2, 3) -> (2, -1, 3)
    extended = observe(TRACK, quad, jnp.array([0.0, 0.0, -1.0]), jnp.int32(1), 2, gate_frame=True)
    assert extended.shape == (32,)
    np.testing.assert_allclose(extended[-6:], [0.0, 14.0, 0.0, 2.0, -1.0, 3.0], atol=1e-5)


def test_open_course_observes_the_last_gate_repeatedly():
    quad = QuadState(pos=jnp.array([5.0, 0.0, 2.0]), quat=jnp.array([1.0, 0, 0, 0]), vel=jnp.zeros(3),
                     ang_vel=jnp.zeros(3), thrust=jnp.zeros(4))
    obs = observe_gates(TRACK, quad, jnp.int32(1), 3)
    np.testing.assert_allclose(obs[4], 0.0, atol=1e-5)  # gate 1 seen from gate 1: zero distance
