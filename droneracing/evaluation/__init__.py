"""Evaluation: rollouts of a policy on a track (gate passages, laps, margins, the summary), races over
many tracks at once, and the figures of both. Imports only the core."""
