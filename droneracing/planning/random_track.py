"""Seeded random closed tracks for the planner-scaling benchmark."""

from __future__ import annotations

import math

import numpy as np

from droneracing.track import Track, make_track


def random_track(num_gates: int, seed: int = 0, spacing: float = 9.0, min_gap: float = 4.0,
                 z_range: tuple[float, float] = (1.5, 8.0)) -> Track:
    """A closed loop of gates: jittered angles and radii around a circle, bounded climbs.

    The mean gap between consecutive gates is about ``spacing`` m; no two gates are closer than
    ``min_gap`` m; each gate faces along the chord from its predecessor to its successor.
    """
    rng = np.random.default_rng(seed)
    radius = spacing * num_gates / (2 * math.pi)
    for _ in range(1000):
        theta = 2 * math.pi * (np.arange(num_gates) + rng.uniform(-0.3, 0.3, num_gates)) / num_gates
        r = radius * rng.uniform(0.75, 1.25, num_gates)
        z = np.clip(np.cumsum(rng.uniform(-2.0, 2.0, num_gates)) + np.mean(z_range), *z_range)
        pos = np.stack([r * np.cos(theta), r * np.sin(theta), z], axis=1)
        gaps = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(num_gates) * 1e9
        if gaps.min() >= min_gap:
            break
    else:
        raise ValueError(f"no random track with {num_gates} gates at least {min_gap} m apart")
    chord = np.roll(pos, -1, axis=0) - np.roll(pos, 1, axis=0)
    yaw = np.arctan2(chord[:, 1], chord[:, 0])
    return make_track(pos, yaw=yaw, size=1.6, closed=True, source=f"random(seed={seed}, gates={num_gates})")
