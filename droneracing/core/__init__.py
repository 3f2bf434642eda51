"""The core: vector maths, quadrotor dynamics, tracks and their data, gates, observation, rewards, the
environment, track generation and the one place that builds the environment of a track and a quadrotor
(:mod:`droneracing.core.build`). Imports nothing else of the package."""
