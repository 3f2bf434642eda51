"""The Gymnasium adapters: API checks, terminated vs truncated, seeding, vector env = single envs."""

import importlib.util
from pathlib import Path

import gymnasium  # the test extra installs it: its absence fails, not skips
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from droneracing.core.dynamics import paper_quad
from droneracing.core.env import thrust_to_action
from droneracing.interfaces.gymnasium_env import DroneRacingEnv, DroneRacingVectorEnv

FALL = -np.ones(4, np.float32)  # zero thrust
DISTRIBUTED = dict(init="distributed", max_episode_steps=30)  # few settings: each one compiles its step


def hover_action(env) -> np.ndarray:
    quad = env.unwrapped.params.quad
    return np.full(4, float(thrust_to_action(quad, quad.mass * quad.gravity / 4.0)), np.float32)


@pytest.mark.filterwarnings("ignore:.*Box observation space m")  # unbounded on purpose: speeds, rates
def test_check_env_passes():
    env = gymnasium.make("DroneRacing-v0", track="split_s")
    check_env(env.unwrapped)  # also renders an rgb_array frame through env.spec.make(render_mode=...)
    env.close()


def test_spaces_dtypes_and_info():
    env = gymnasium.make("DroneRacing-v0")
    obs, info = env.reset(seed=0)
    size = env.unwrapped.cfg.obs_size
    assert env.observation_space.shape == (size,) and env.observation_space.dtype == np.float32
    assert env.action_space == gymnasium.spaces.Box(-1.0, 1.0, (4,), np.float32)
    assert obs.shape == (size,) and obs.dtype == np.float32
    obs, reward, terminated, truncated, info = env.step(hover_action(env))
    assert obs.dtype == np.float32 and isinstance(reward, float)
    assert set(info) == {"gates_passed", "laps", "lap_time", "time", "crashed", "finished"}
    assert info["time"] == pytest.approx(0.02) and info["gates_passed"] == 0 and not info["crashed"]


def test_zero_thrust_falls_and_terminates_with_the_last_observation():
    env = DroneRacingEnv()
    start, _ = env.reset(seed=0)
    for step in range(200):
        obs, _, terminated, truncated, info = env.step(FALL)
        if terminated or truncated:
            break
    assert terminated and not truncated and info["crashed"] and not info["finished"]
    assert obs[2] < -3.0  # falling velocity (m/s): the observation before the pure env's reset
    again, info = env.reset()  # the episode the step reset to: at rest at the start (init 'start')
    np.testing.assert_allclose(again, start, atol=1e-6)
    assert info["time"] == 0.0 and not info["crashed"]


@pytest.mark.parametrize("through_make", [False, True])
def test_hovering_is_truncated(through_make):
    # Through gymnasium.make, max_episode_steps is gymnasium's TimeLimit; built directly, the env's own.
    env = (gymnasium.make("DroneRacing-v0", max_episode_steps=30) if through_make
           else DroneRacingEnv(**DISTRIBUTED))
    env.reset(seed=0)
    flags = [env.step(hover_action(env))[2:4] for _ in range(30)]
    assert all(not term and not trunc for term, trunc in flags[:-1])
    assert flags[-1] == (False, True)


def test_same_seed_same_trajectory_other_seed_another():
    runs = []
    for seed in (3, 3, 4):
        env = DroneRacingEnv(**DISTRIBUTED)
        obs = [env.reset(seed=seed)[0]]
        env.action_space.seed(0)
        obs += [env.step(env.action_space.sample())[0] for _ in range(10)]
        runs.append(np.stack(obs))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.allclose(runs[0][0], runs[2][0])


def test_render_rgb_array_shows_the_path():
    env = gymnasium.make("DroneRacing-v0", render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    for _ in range(30):
        env.step(FALL * 0.2)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.shape == first.shape and frame.std() > 0 and np.any(frame != first)
    env.close()
    env.close()
    plain = gymnasium.make("DroneRacing-v0")
    plain.reset(seed=0)
    assert plain.render() is None


def test_options_reward_weights_thrust_to_weight_and_bad_values():
    base = DroneRacingEnv()
    assert float(base.params.reward.crash_penalty) == 5.0  # the trainer's weight
    heavy = DroneRacingEnv(reward={"crash_penalty": 100.0})
    rewards = []
    for env in (base, heavy):
        env.reset(seed=0)
        while not (out := env.step(FALL))[2]:
            pass
        rewards.append(out[1])
    assert rewards[1] - rewards[0] == pytest.approx(-95.0, abs=1e-3)
    fast = DroneRacingEnv(track="alphapilot")  # its file gives thrust-to-weight 6.4
    assert float(fast.params.quad.thrust_max) == pytest.approx(float(paper_quad(6.4).thrust_max))
    with pytest.raises(ValueError, match="'init'"):
        DroneRacingEnv(init="sideways")
    with pytest.raises(ValueError, match="bogus"):
        DroneRacingEnv(reward={"bogus": 1.0})
    with pytest.raises(ValueError, match="weight safety must be a finite number, got 'high'"):
        DroneRacingEnv(reward={"safety": "high"})
    with pytest.raises(ValueError, match="max_episode_steps"):
        DroneRacingEnv(max_episode_steps=0)
    with pytest.raises(ValueError, match="unknown track"):
        DroneRacingEnv(track="nowhere")
    with pytest.raises(ValueError, match="options"):
        base.reset(options={"pos": [0, 0, 1]})


def test_vector_spaces_dtypes_and_autoreset_mode():
    for env in (gymnasium.make_vec("DroneRacing-v0", num_envs=3), gymnasium.make_vec("DroneRacingVector-v0", 3)):
        assert isinstance(env.unwrapped, DroneRacingVectorEnv)
        assert env.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
        size = env.unwrapped.cfg.obs_size
        assert env.observation_space.shape == (3, size) and env.action_space.shape == (3, 4)
        obs, info = env.reset(seed=0)
        obs, reward, terminated, truncated, info = env.step(np.zeros((3, 4), np.float32))
        assert obs.shape == (3, size) and obs.dtype == np.float32
        assert reward.shape == (3,) and reward.dtype == np.float32
        assert terminated.dtype == bool and truncated.dtype == bool
        assert info["gates_passed"].shape == (3,) and info["_gates_passed"].all()


def test_vector_terminated_vs_truncated():
    env = DroneRacingVectorEnv(num_envs=2)  # 500 steps, as registered
    env.reset(seed=0)
    for _ in range(200):
        obs, _, terminated, truncated, info = env.step(np.stack([FALL, FALL]))
        if terminated.any():
            break
    assert terminated.all() and not truncated.any()
    assert info["_final_obs"].all() and (info["final_obs"][:, 2] < -3.0).all()  # falling, before the reset
    assert info["final_info"]["crashed"].all() and np.abs(obs[:, :3]).max() < 1e-6  # reset: at rest
    hover = np.tile(hover_action(env), (2, 1))
    env.reset(seed=0)
    flags = [env.step(hover)[2:4] for _ in range(500)]
    assert not any(t.any() or u.any() for t, u in flags[:-1])
    assert not flags[-1][0].any() and flags[-1][1].all()
    assert not env.step(hover)[3].any()  # a new episode started in the truncating step


def test_vector_step_equals_single_envs():
    # Sub-env i seeded with seed + i is DroneRacingEnv seeded so, auto-reset as gymnasium's SyncVectorEnv does.
    n = 3
    vec = gymnasium.make_vec("DroneRacing-v0", num_envs=n, **DISTRIBUTED)
    loop = SyncVectorEnv([lambda: DroneRacingEnv(**DISTRIBUTED)] * n, autoreset_mode=AutoresetMode.SAME_STEP)
    rng = np.random.default_rng(0)
    ends = {"terminated": 0, "truncated": 0}
    np.testing.assert_allclose(vec.reset(seed=7)[0], loop.reset(seed=7)[0], atol=1e-5)
    for _ in range(70):
        action = np.clip(rng.normal(0.0, 0.4, (n, 4)) - 0.2, -1, 1).astype(np.float32)
        a, b = vec.step(action), loop.step(action)
        np.testing.assert_allclose(a[0], b[0], atol=1e-4)
        np.testing.assert_allclose(a[1], b[1], atol=1e-4)
        np.testing.assert_array_equal(a[2], b[2])
        np.testing.assert_array_equal(a[3], b[3])
        done = a[2] | a[3]
        if done.any():
            np.testing.assert_array_equal(a[4]["_final_obs"], b[4]["_final_obs"])
            np.testing.assert_allclose(a[4]["final_obs"][done], np.stack(b[4]["final_obs"][done]), atol=1e-4)
            np.testing.assert_array_equal(a[4]["final_info"]["crashed"][done], b[4]["final_info"]["crashed"][done])
        ends["terminated"] += a[2].sum()
        ends["truncated"] += a[3].sum()
    assert ends["terminated"] > 0 and ends["truncated"] > 0  # both kinds of end were compared


@pytest.mark.slow
def test_sb3_example_trains_and_predicts(capsys):
    path = Path(__file__).resolve().parent.parent / "examples" / "sb3_ppo.py"
    spec = importlib.util.spec_from_file_location("sb3_ppo", path)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    for bad, named in ((["--timesteps", "0"], "--timesteps"), (["--track", "nowhere"], "nowhere")):
        with pytest.raises(SystemExit) as stop:
            example.main(bad)
        assert stop.value.code == 2 and named in capsys.readouterr().err
    model = example.main(["--timesteps", "1024", "--n-steps", "256", "--init", "start"])
    assert model.num_timesteps >= 1024
    env = gymnasium.make("DroneRacing-v0")
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=False)
    assert action.shape == (4,) and env.action_space.contains(action.astype(np.float32))
