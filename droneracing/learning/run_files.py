"""What a run directory owns besides its config and policies: its nominal track and its quadrotor,
written exactly so that evaluating, exporting or resuming a run never reads the files it was given."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from droneracing.core.build import FILE_TWR, track_and_quad
from droneracing.core.dynamics import QuadParams, paper_quad
from droneracing.core.files import read_document
from droneracing.core.track import Track, load_track
from droneracing.learning.config import PPOConfig

RUN_TRACK = "track.yaml"
"""A run directory's copy of its nominal track as flown (gate sizes and thrust-to-weight included), exact."""
RUN_QUAD = "quad.json"
"""A run directory's copy of its quadrotor's parameters, exact."""


def quad_to_dict(quad: QuadParams) -> dict:
    """The quadrotor's parameters as JSON numbers (float32 values, exact)."""
    return {f.name: np.asarray(getattr(quad, f.name)).tolist() for f in dataclasses.fields(QuadParams)}


def quad_from_dict(data: dict, default: QuadParams) -> QuadParams:
    """:func:`quad_to_dict`'s inverse; fields a file lacks (written before they existed) are ``default``'s."""
    return default.replace(**{k: jnp.asarray(v, jnp.float32) for k, v in data.items()
                              if k in {f.name for f in dataclasses.fields(QuadParams)}})


def run_track_and_quad(cfg: PPOConfig, run_dir: str | Path | None) -> tuple[Track, QuadParams]:
    """The run's own track and quadrotor: from ``run_dir``'s track.yaml and quad.json where it has them
    (so that an edited or moved track file changes nothing of a trained run), else :func:`track_and_quad`."""
    run_dir = None if run_dir is None else Path(run_dir)
    if run_dir is None or not ((run_dir / RUN_TRACK).exists() or (run_dir / RUN_QUAD).exists()):
        return track_and_quad(cfg)
    if cfg.track_sampler != "random" and (run_dir / RUN_TRACK).exists():
        track, meta = load_track(run_dir / RUN_TRACK)
        quad = paper_quad(float(meta.get("thrust_to_weight", cfg.twr or FILE_TWR)))
    else:
        track, quad = track_and_quad(cfg)
    if (run_dir / RUN_QUAD).exists():
        quad = quad_from_dict(read_document(run_dir / RUN_QUAD, mapping="the run's quadrotor"), quad)
    return track, quad
