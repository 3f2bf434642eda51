"""Random tracks: shapes, levels, validity, and batching by vmap."""

import jax
import numpy as np
import pytest

from droneracing.core.generate import perturb_track, random_circuit, random_track
from droneracing.core.track import get_track, make_track


def test_level_zero_is_a_straight_line():
    t = random_track(jax.random.PRNGKey(0), 6, level=0.0)
    p = np.asarray(t.pos)
    np.testing.assert_allclose(p[:, 1:] - p[0, 1:], 0.0, atol=1e-5)
    assert np.all(np.diff(p[:, 0]) >= 6.0) and not t.closed
    np.testing.assert_allclose(np.asarray(t.normal)[:, 0], 1.0, atol=1e-6)


@pytest.mark.parametrize("n", [5, 15, 35])
def test_random_circuits_are_valid_tracks(n):
    t = random_circuit(jax.random.PRNGKey(n), n)
    make_track(t.pos, rot=t.rot, closed=True)  # raises TrackError if gates overlap or are not finite
    p = np.asarray(t.pos)
    gaps = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    assert gaps.min() > 4.0 and gaps.max() < 30.0
    # each gate faces roughly along the loop: towards the next gate
    ahead = np.einsum("gi,gi->g", np.asarray(t.normal), np.roll(p, -1, axis=0) - p)
    assert np.all(ahead > 0.0)


def test_random_tracks_vmap_over_keys():
    tracks = jax.vmap(lambda k: random_track(k, 8, 1.0))(jax.random.split(jax.random.PRNGKey(1), 16))
    assert tracks.pos.shape == (16, 8, 3)
    assert float(np.std(np.asarray(tracks.pos)[:, -1, 1])) > 1.0  # they differ


def test_perturbation_stays_within_bounds():
    track, _ = get_track("alphapilot")
    moved = perturb_track(jax.random.PRNGKey(0), track, 0.5, bounds=(1.0, 1.0, 0.5, 0.3))
    d = np.abs(np.asarray(moved.pos) - np.asarray(track.pos))
    assert np.all(d <= np.array([0.5, 0.5, 0.25]) + 1e-6) and d.max() > 0.1
    np.testing.assert_allclose(perturb_track(jax.random.PRNGKey(0), track, 0.0).pos, track.pos)
