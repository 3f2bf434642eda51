"""Episode starts from a trajectory: gate labels along a path, the env's draw, the run's copy."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from droneracing.core.dynamics import paper_quad
from droneracing.core.env import EnvConfig, demo_pool, make_env, make_params
from droneracing.core.files import write_trajectory_csv
from droneracing.core.track import make_track
from droneracing.core.vecmath import quat_from_yaw
from droneracing.learning import starts

QUAD = paper_quad(3.3)
# A square circuit of four gates, 10 m a side, flown anticlockwise at 2 m height.
SQUARE = make_track([[5.0, 0.0, 2.0], [10.0, 5.0, 2.0], [5.0, 10.0, 2.0], [0.0, 5.0, 2.0]],
                    np.radians([0.0, 90.0, 180.0, -90.0]), start_pos=[1.0, 0.0, 2.0])


def _square_lap(n: int = 400, shift: float = 0.0) -> np.ndarray:
    """Points of one lap around SQUARE's gates (a circle of radius 5 m about (5, 5)), starting
    ``shift`` rad past gate 1 (at the bottom of the circle)."""
    a = -np.pi / 2 + shift + np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.stack([5 + 5 * np.cos(a), 5 + 5 * np.sin(a), np.full(n, 2.0)], axis=1)


@pytest.mark.parametrize("shift", [-0.05, 0.05])
def test_next_gates_follow_a_lap_that_starts_on_gate_1(shift):
    labels = starts.next_gates(SQUARE, _square_lap(400, shift))
    a = (shift + np.linspace(0.0, 2 * np.pi, 400, endpoint=False)) % (2 * np.pi)  # angle past gate 1
    expected = (np.ceil(a / (np.pi / 2) - 1e-9).astype(int)) % 4  # gate k sits at angle k pi / 2
    np.testing.assert_array_equal(labels, expected)


def test_next_gates_end_an_open_course_and_need_a_gate():
    course = make_track([[5.0, 0.0, 2.0], [10.0, 0.0, 2.0]], [0.0, 0.0], closed=False, start_pos=[0.0, 0.0, 2.0])
    line = np.stack([np.linspace(0, 12, 13), np.zeros(13), np.full(13, 2.0)], axis=1)
    # a point on a plane is past it, as in the environment (x >= 0 counts as crossed)
    np.testing.assert_array_equal(starts.next_gates(course, line), [0] * 5 + [1] * 5 + [-1] * 3)
    with pytest.raises(ValueError, match="passes no gate"):
        starts.next_gates(course, line + [0.0, 5.0, 0.0])  # 5 m beside both gates


def _write_lap(path, shift=0.1, n=200):
    pos = _square_lap(n, shift)
    a = -np.pi / 2 + shift + np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    vel = np.stack([-10 * np.sin(a), 10 * np.cos(a), np.zeros(n)], axis=1)  # 10 m/s anticlockwise
    quat = np.stack([np.asarray(quat_from_yaw(y)) for y in a + np.pi / 2])
    states = np.concatenate([pos, quat, vel, np.zeros((n, 3))], axis=1)
    write_trajectory_csv(path, 0.005 * np.arange(n), states, np.full((n, 4), 100.0))  # above thrust_max


def test_trajectory_starts_are_drawn_with_their_share(tmp_path):
    _write_lap(tmp_path / "lap.csv")
    quad, gates = starts.trajectory_starts(tmp_path / "lap.csv", SQUARE, QUAD)
    assert quad.pos.shape == (200, 3) and gates.shape == (200,)
    np.testing.assert_allclose(quad.thrust, float(QUAD.thrust_max))  # clipped to the rotors' range
    env = make_env(EnvConfig(init="distributed"))
    params = make_params(QUAD, SQUARE, demo=demo_pool(quad, gates, 0.3))
    keys = jax.random.split(jax.random.PRNGKey(0), 2000)
    states, _ = jax.vmap(env.reset, (0, None))(keys, params)
    flying = np.asarray(jnp.linalg.norm(states.quad.vel, axis=1)) > 9.0
    assert 0.26 < flying.mean() < 0.34
    # each flying start heads for the gate its trajectory row was heading for
    row = np.argmin(np.linalg.norm(np.asarray(quad.pos)[None] - np.asarray(states.quad.pos)[flying][:, None], axis=-1),
                    axis=1)
    np.testing.assert_array_equal(np.asarray(states.next_gate)[flying], gates[row])
    # without trajectory starts, the draws are the same as before they existed
    plain, _ = jax.vmap(env.reset, (0, None))(keys, make_params(QUAD, SQUARE))
    none, _ = jax.vmap(env.reset, (0, None))(keys, make_params(QUAD, SQUARE, demo=demo_pool(quad, gates, 0.0)))
    np.testing.assert_array_equal(plain.quad.pos, none.quad.pos)


def test_prepare_copies_once_and_names_a_missing_file(tmp_path):
    _write_lap(tmp_path / "lap.csv")
    run = tmp_path / "run"
    run.mkdir()
    path, _ = starts.prepare(str(tmp_path / "lap.csv"), run, SQUARE, QUAD)
    assert path == run / starts.FILE and path.read_text() == (tmp_path / "lap.csv").read_text()
    (tmp_path / "lap.csv").unlink()  # a resumed run reads its own copy
    assert starts.prepare(str(tmp_path / "lap.csv"), run, SQUARE, QUAD) == (path, 0.0)
    with pytest.raises(ValueError, match="no such file"):  # a new run in the same directory makes its own
        starts.prepare(str(tmp_path / "lap.csv"), run, SQUARE, QUAD, reuse=False)
    with pytest.raises(ValueError, match="no such file: .*nope.csv"):
        starts.prepare(str(tmp_path / "nope.csv"), tmp_path, SQUARE, QUAD)


def test_trajectory_starts_come_with_the_pool_and_are_counted_apart(tmp_path):
    from droneracing.learning.config import PPOConfig
    from droneracing.learning.train import make_train

    _write_lap(tmp_path / "lap.csv")
    base = PPOConfig(num_envs=16, num_steps=32, num_epochs=1, num_minibatches=2, hidden=(16, 16),
                     total_steps=16 * 32 * 3, pool_crash_threshold=1.01)  # the pool is on after update 1
    cfg = dataclasses.replace(base, init_trajectory=str(tmp_path / "lap.csv"), init_trajectory_prob=1.0)
    trainer = make_train(cfg, SQUARE, QUAD, starts.trajectory_starts(tmp_path / "lap.csv", SQUARE, QUAD))
    _, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(0))
    _, plain = jax.jit(make_train(base, SQUARE, QUAD).train)(jax.random.PRNGKey(0))
    # before the pool is on, the run is the one without trajectory starts
    for k in plain:
        np.testing.assert_allclose(metrics[k][0], plain[k][0], rtol=1e-4, atol=1e-6,
                                   err_msg=k)  # two programs: ulps apart
    # then every reset starts on the lap at 10 m/s, and the untrained policy crashes from there
    assert float(metrics["episode/count_trajectory"][0]) == 0
    assert float(metrics["episode/count_trajectory"][-1]) > 0
    assert float(metrics["episode/crash_ratio_trajectory"][1:].max()) > 0.5
