"""Learning: PPO compiled end to end in JAX (rollout, GAE, minibatch SGD in one jitted update), its
config and recipe, networks, the trainer and its loop, checkpoints and distributed starts. Imports the
baselines (a start trajectory may be planned), the evaluation and the core."""
