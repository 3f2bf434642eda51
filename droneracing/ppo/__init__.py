"""PPO for drone racing, compiled end to end in JAX (rollout, GAE, minibatch SGD in one jitted update)."""

from droneracing.ppo.config import PPOConfig
from droneracing.ppo.recipe import track_config
from droneracing.ppo.train import Trainer, TrainState, make_train

__all__ = ["PPOConfig", "TrainState", "Trainer", "make_train", "track_config"]
