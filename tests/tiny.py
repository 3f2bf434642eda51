"""The suite's one tiny training config: a few updates of 16 drones on two devices.

Tests that train take it and change only the fields they are about, so that a test process traces
and compiles the trainer's programs once (``droneracing.learning.loop`` builds a run's programs once
per process for equal settings, and JAX's persistent cache keeps the compiled ones for every process).
"""

from droneracing.learning.config import PPOConfig

TINY = PPOConfig(num_envs=16, num_steps=8, num_epochs=1, num_minibatches=2, hidden=(16, 16), total_steps=16 * 8 * 4,
                 num_devices=2, eval_every=1, eval_laps=1, eval_max_lap_s=2.0)
