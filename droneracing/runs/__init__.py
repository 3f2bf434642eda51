"""Runs: a trained run directory as an object (:class:`~droneracing.runs.run.Run`: its config, track,
quadrotor and policy; load, evaluate, export) and the evaluation of runs. Imports learning and below."""

from droneracing.runs.run import Run

__all__ = ["Run"]
