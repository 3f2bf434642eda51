"""The baselines: the time-optimal and minimum-snap planners, differential flatness, the SE(3) tracking
controller and flying a plan through the judge (:mod:`droneracing.baselines.flown`). Imports the
evaluation and the core."""
