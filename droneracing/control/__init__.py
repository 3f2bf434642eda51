"""Tracking controllers that fly planned references in the simulator."""
