"""Baselines of the paper: time-optimal (CPC-like) and minimum-snap planners."""
