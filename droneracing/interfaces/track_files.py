"""``droneracing tracks --random-tracks N | --randomize-gates LEVEL --out DIR``: the courses that
``droneracing evaluate`` races with the same options and seed, written as track files."""

from __future__ import annotations

from pathlib import Path

import jax
import numpy as np

from droneracing.core.build import RANDOM_TWR
from droneracing.core.files import atomic_write_text
from droneracing.core.track import DEFAULT_GATE_SIZE, MAX_GATE_SIZE, get_track, track_to_yaml, unpad_track
from droneracing.core.validation import InputError, Rule, at_least, check, unit
from droneracing.evaluation.races import perturbed_tracks
from droneracing.evaluation.races import random_tracks as random_tracks_of
from droneracing.learning.config import PPOConfig


def sample_track_files(out, *, track: str | None = None, random_tracks: int | None = None,
                       randomize_gates: float | None = None, samples: int = 1000, level: float = 1.0, seed: int = 1,
                       gates: int | None = None, gate_size: float | None = None, twr: float | None = None,
                       bounds=None) -> list:
    """Write random courses (``random_tracks`` of complexity ``level``) or perturbations of ``track``
    (``samples`` at level ``randomize_gates``) as track files ``random_0000.yaml`` ... or
    ``perturbed_0000.yaml`` ... into ``out``, a new or empty directory: the courses that ``droneracing
    evaluate`` races with the same options and seed, to plan, draw or race from files. Random courses
    record ``twr`` as their thrust-to-weight ratio, perturbed ones their track's. Unset, ``gates``,
    ``gate_size``, ``twr`` and ``bounds`` are training's (PPOConfig.random_gates, the default gate size,
    the random tracks' thrust-to-weight ratio, PPOConfig.perturb_bounds). Returns the paths."""
    out = Path(out)
    gates = PPOConfig.random_gates if gates is None else gates
    gate_size = DEFAULT_GATE_SIZE if gate_size is None else gate_size
    twr = RANDOM_TWR if twr is None else twr
    bounds = PPOConfig.perturb_bounds if bounds is None else bounds
    if random_tracks is not None:
        check(random_tracks, at_least(1), "option --random-tracks")
        check(level, unit(), "option --level")
        check(gates, at_least(2), "option --gates")
        check(gate_size, Rule(float, lo=0, hi=MAX_GATE_SIZE, lo_open=True), "option --gate-size")
        check(twr, Rule(float, lo=1, lo_open=True), "option --twr")
        if track is not None:
            raise InputError("option --track: random courses are not drawn from a track (give --randomize-gates LEVEL "
                             "to perturb it)")
    else:
        check(randomize_gates, unit(), "option --randomize-gates")
        check(samples, at_least(1), "option --samples")
        if track is None:
            raise InputError("option --randomize-gates: give the track to perturb with --track")
        if len(bounds) != 4 or not all(Rule(float, lo=0).accepts(b) for b in bounds):
            raise InputError(f"option --perturb-bounds must be four numbers >= 0 (dx, dy, dz in m, dyaw in rad), "
                             f"got {','.join(f'{b:g}' for b in bounds)}")
    if out.exists() and not out.is_dir():
        raise InputError(f"option --out: {out} is not a directory")
    if out.is_dir() and any(p.suffix in (".yaml", ".yml") for p in out.iterdir()):
        raise InputError(f"option --out: {out} already holds track files; give a new or empty directory")
    key = jax.random.PRNGKey(seed)
    if random_tracks is not None:
        batch = random_tracks_of(key, random_tracks, gates, level, gate_size)
        prefix = "random"
        meta, n = {"thrust_to_weight": float(twr)}, random_tracks
        what = f"random course, level {level:g}, seed {seed}"
    else:
        base, base_meta = get_track(track)
        batch, prefix = perturbed_tracks(key, samples, base, randomize_gates, bounds), "perturbed"
        meta = {k: base_meta[k] for k in ("thrust_to_weight",) if k in base_meta}
        n, what = samples, f"{track} with gates displaced at level {randomize_gates:g}, seed {seed}"
    batch = jax.tree.map(np.asarray, batch)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(n):
        one = unpad_track(jax.tree.map(lambda x, i=i: x[i], batch))
        name = f"{prefix}_{i:04d}"
        path = out / f"{name}.yaml"
        atomic_write_text(path, track_to_yaml(one, name, title=f"{what}, number {i}", **meta))
        paths.append(path)
    return paths
