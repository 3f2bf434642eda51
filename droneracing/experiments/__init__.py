"""Experiments: the paper's tables as functions over runs and plans, called with typed arguments.
Imports runs and below."""
