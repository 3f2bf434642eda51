"""The house: layers by role (the import contract), one source of the environment's defaults."""

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_the_import_contract_holds():
    """Each layer imports only those below it, no circle inside a layer, no learning library below
    learning (.importlinter)."""
    tool = shutil.which("lint-imports", path=str(Path(sys.executable).parent)) or shutil.which("lint-imports")
    assert tool, "import-linter is in the test extra"
    done = subprocess.run([tool, "--config", str(ROOT / ".importlinter")], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout[-3000:]
    assert "0 broken" in done.stdout and "BROKEN" not in done.stdout


def test_the_default_environment_is_the_trained_one():
    from droneracing.core.build import env_config
    from droneracing.core.env import EnvConfig
    from droneracing.learning.config import PPOConfig
    assert env_config(PPOConfig()) == EnvConfig()  # make_env(EnvConfig()) is the environment PPOConfig() trains in
    cfg = PPOConfig(gate_frame_obs=False, max_episode_steps=700, num_gates_observed=3, bounds_margin=2.0)
    assert env_config(cfg) == EnvConfig(gate_frame_obs=False, max_steps=700, num_gates_observed=3, bounds_margin=2.0)
    assert env_config(PPOConfig(track_sampler="random")).track_bank


@pytest.mark.slow
def test_trained_evaluated_exported_and_gymnasium_environments_are_one(tmp_path):
    """The trainer, a loaded run, the export's observation layout and the Gymnasium adapter build their
    environment from the same settings by core.build, differing only where each says why."""
    import gymnasium

    import droneracing.interfaces.gymnasium_env as gym_env
    from droneracing.core.build import env_config
    from droneracing.learning.config import PPOConfig
    from droneracing.learning.loop import run_training
    from droneracing.learning.recipe import track_config
    from droneracing.learning.train import make_train
    from droneracing.runs import Run
    from droneracing.runs.export import obs_layout
    cfg = track_config("split_s", num_envs=16, num_steps=8, num_epochs=1, num_minibatches=2, hidden=(16, 16),
                       total_steps=128, eval_every=1, eval_max_lap_s=2.0, validation_starts=1)
    trainer = make_train(cfg)
    assert trainer.env.cfg == env_config(cfg)
    run_training(cfg, tmp_path, steps=128, quiet=True)
    run = Run.load(tmp_path)
    assert run.env_config == env_config(cfg)  # a fixed track: no bank to switch off
    assert [f["name"] for f in obs_layout(run.env_config)] == [f["name"] for f in obs_layout(trainer.env.cfg)]
    env = gymnasium.make("DroneRacing-v0", track="split_s")
    inner = env.unwrapped
    trained = env_config(track_config("split_s"))
    # The adapter starts at rest and leaves truncation to gymnasium's TimeLimit (the trained episode length).
    assert inner.cfg == dataclasses.replace(trained, init="start", max_steps=gym_env.NO_LIMIT)
    assert env.spec.max_episode_steps == trained.max_steps == PPOConfig.max_episode_steps
    assert env.observation_space.shape == (trained.obs_size,)
