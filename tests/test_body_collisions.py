"""The judge's rule for the quadrotor's body: a sphere of the body radius against frames of width
and depth, on both sides of every boundary, each axis, straight and tilted approaches."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from droneracing.core.dynamics import BODY_RADIUS
from droneracing.core.gates import GATE_CRASHES, frame_clearance, gate_events, segment_box_distance
from droneracing.core.track import TrackError, make_track

R = 0.2  # m, body radius of these cases
H = 0.8  # m, half of the 1.6 m opening
DEPTH = 0.1  # m, frame depth: the bars span x in [-0.05, 0.05]
TRACK = make_track([[0.0, 0.0, 3.0], [20.0, 0.0, 3.0]], yaw=[0.0, 0.0], closed=False, frame_depth=DEPTH)
EPS = 1e-3


def through(y, z, slope=(0.0, 0.0), length=1.0):
    """Event of a straight flight along +x through gate 0's plane at (y, z) in its frame, with
    dy/dx and dz/dx = ``slope``."""
    a = np.array([-length / 2, y - slope[0] * length / 2, 3.0 + z - slope[1] * length / 2])
    b = np.array([length / 2, y + slope[0] * length / 2, 3.0 + z + slope[1] * length / 2])
    return gate_events(TRACK, jnp.int32(0), jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32), R)


def test_the_default_body_is_the_arm_plus_a_five_inch_propeller():
    assert BODY_RADIUS == pytest.approx(0.17 + 2.5 * 0.0254)


@pytest.mark.parametrize("axis", [0, 1])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_straight_crossing_passes_beyond_the_body_radius_from_an_edge_and_crashes_within(axis, sign):
    at = np.zeros(2)
    at[axis] = sign * (H - R - EPS)  # 1 mm inside: the body clears the edge
    e = through(*at)
    assert bool(e.passed) and not bool(e.crashed)
    assert float(e.clearance) == pytest.approx(EPS, abs=2e-5)
    at[axis] = sign * (H - R + EPS)  # 1 mm too far out: the body touches the bar
    e = through(*at)
    assert not bool(e.passed) and GATE_CRASHES[int(e.kind)] == "gate frame"
    assert float(e.clearance) == pytest.approx(-EPS, abs=2e-5)


@pytest.mark.parametrize("slope", [0.5, -0.5])
def test_a_tilted_crossing_meets_the_bars_edge_sooner(slope):
    # Climbing (or sinking) at dz/dx = s towards the top bar: the closest point of the frame is the
    # bar's edge at x = +-depth/2, and the distance from the line to it is
    # (H - z0 - |s| depth / 2) / sqrt(1 + s^2), less than the straight crossing's H - z0.
    s = abs(slope)
    z0 = H - R * math.sqrt(1 + s * s) - s * DEPTH / 2  # the line just touches the body's sphere
    e = through(0.0, z0 - EPS, (0.0, slope))
    expected = (H - (z0 - EPS) - s * DEPTH / 2) / math.sqrt(1 + s * s) - R
    assert bool(e.passed) and not bool(e.crashed)
    assert float(e.clearance) == pytest.approx(expected, abs=2e-5) and float(e.clearance) > 0
    e = through(0.0, z0 + EPS, (0.0, slope))
    assert bool(e.crashed) and GATE_CRASHES[int(e.kind)] == "gate frame"
    # Straight at the same height passes: the tilt alone made it touch.
    assert bool(through(0.0, z0 + EPS).passed)


def test_in_a_corner_each_bar_keeps_its_own_distance():
    # A square opening: near its corner the closest frame points are on the two bars, each H - |y|
    # or H - |z| away, so a body just clear of both passes and one just touching either crashes.
    assert bool(through(H - R - EPS, -(H - R - EPS)).passed)
    assert bool(through(H - R + EPS, -(H - R - EPS)).crashed)
    assert bool(through(-(H - R - EPS), H - R + EPS).crashed)


def test_the_body_touches_a_frame_it_only_flies_past():
    # Along the gate plane's normal beside the frame, never crossing the opening or the frame's band:
    # the centre passes 0.15 m outside the frame's outer edge, closer than the body radius.
    out = H + TRACK.frame_width + 0.15
    a, b = jnp.array([-0.5, out, 3.0]), jnp.array([0.5, out, 3.0])
    e = gate_events(TRACK, jnp.int32(1), a, b, R)  # gate 1 is the target: gate 0 is an obstacle
    assert bool(e.crashed) and GATE_CRASHES[int(e.kind)] == "gate frame"
    assert float(e.clearance) == pytest.approx(0.15 - R, abs=2e-5)
    e = gate_events(TRACK, jnp.int32(1), a.at[1].add(0.1), b.at[1].add(0.1), R)
    assert not bool(e.crashed)


def test_a_point_drone_against_a_flat_frame_is_the_crossing_point_rule():
    flat = make_track([[0.0, 0.0, 3.0], [20.0, 0.0, 3.0]], yaw=[0.0, 0.0], closed=False, frame_depth=0.0)
    for y, passed in ((H - EPS, True), (H + EPS, False)):
        e = gate_events(flat, jnp.int32(0), jnp.array([-0.5, y, 3.0]), jnp.array([0.5, y, 3.0]), 0.0)
        assert bool(e.passed) == passed and bool(e.crashed) == (not passed)


def test_segment_box_distance_equals_dense_sampling():
    key = jax.random.PRNGKey(3)
    k0, k1, k2 = jax.random.split(key, 3)
    q0 = jax.random.uniform(k0, (200, 3), minval=-2, maxval=2)
    q1 = jax.random.uniform(k1, (200, 3), minval=-2, maxval=2)
    lo = jax.random.uniform(k2, (200, 3), minval=-1, maxval=0)
    hi = lo + 0.5
    exact = np.asarray(jax.vmap(segment_box_distance)(q0, q1, lo, hi))
    t = np.linspace(0, 1, 20001)[:, None, None]
    pts = np.asarray(q0)[None] + t * (np.asarray(q1) - np.asarray(q0))[None]
    gap = np.maximum(pts - np.asarray(hi)[None], 0) + np.maximum(np.asarray(lo)[None] - pts, 0)
    sampled = np.linalg.norm(gap, axis=-1).min(axis=0)
    np.testing.assert_allclose(exact, sampled, atol=2e-4)
    assert np.all(exact <= sampled + 1e-6)  # the search finds the minimum, never more


def test_clearance_is_per_gate_and_from_the_surface():
    c = frame_clearance(TRACK, jnp.array([-0.5, 0.0, 3.0]), jnp.array([0.5, 0.0, 3.0]), R)
    assert float(c[0]) == pytest.approx(H - R, abs=1e-5)
    assert float(c[1]) > 10.0


def test_a_gate_opening_under_the_ground_is_refused():
    with pytest.raises(TrackError, match=r"gate 1 field 'position' .* under the ground"):
        make_track([[0.0, 0.0, 0.5], [10.0, 0.0, 3.0]], yaw=[0.0, 0.0], closed=False)
    with pytest.raises(TrackError, match="field 'frame_depth'"):
        make_track([[0.0, 0.0, 3.0], [10.0, 0.0, 3.0]], yaw=[0.0, 0.0], frame_depth=-1.0)
