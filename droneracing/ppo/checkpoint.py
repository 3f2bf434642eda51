"""Atomic checkpoints: the whole TrainState (resume) and the best policy (evaluation)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from flax import serialization

from droneracing.io import atomic_write_bytes, write_json
from droneracing.ppo.config import PPOConfig, config_from_dict
from droneracing.ppo.networks import RunningStats

CHECKPOINT = "checkpoint.msgpack"
BEST = "best.msgpack"
CONFIG = "config.json"


def save_state(run_dir: str | Path, state) -> None:
    """Write the TrainState to run_dir/checkpoint.msgpack (atomically)."""
    atomic_write_bytes(Path(run_dir) / CHECKPOINT, serialization.to_bytes(state))


def load_state(run_dir: str | Path, template):
    """Restore a TrainState saved by :func:`save_state` into the structure of ``template``.

    Fields the checkpoint lacks (written before they existed, such as a newer reward weight) keep
    the template's values, i.e. those of the run's config; a checkpoint that does not fit the
    template's structure is a ValueError naming the file.
    """
    path = Path(run_dir) / CHECKPOINT
    saved = serialization.msgpack_restore(path.read_bytes())
    merged = _fill_missing(saved, serialization.to_state_dict(template))
    try:
        return serialization.from_state_dict(template, merged)
    except (ValueError, KeyError) as err:
        raise ValueError(f"{path}: does not fit this run's config: {err}") from None


def _fill_missing(saved, template):
    """``saved`` with the entries only ``template`` has added, recursively (dicts of arrays)."""
    if not isinstance(saved, dict) or not isinstance(template, dict):
        return saved
    return {k: _fill_missing(saved[k], v) if k in saved else v for k, v in template.items()}


def save_policy(path: str | Path, net_params, stats: RunningStats) -> None:
    """Write the policy's network parameters and observation statistics (atomically)."""
    atomic_write_bytes(path, serialization.to_bytes({"net_params": net_params, "stats": stats}))


def load_policy(path: str | Path, net_params, stats: RunningStats):
    """(net_params, stats) restored into the structure of the given templates."""
    out = serialization.from_bytes({"net_params": net_params, "stats": stats}, Path(path).read_bytes())
    return out["net_params"], out["stats"]


def save_config(run_dir: str | Path, cfg: PPOConfig, extra: dict | None = None) -> None:
    """run_dir/config.json: the PPO config (plus run facts such as the seed)."""
    write_json(Path(run_dir) / CONFIG, {"ppo": dataclasses.asdict(cfg), **(extra or {})})


def load_config(run_dir: str | Path) -> tuple[PPOConfig, dict]:
    """(PPOConfig, the whole config.json) of a run directory, or a ValueError naming the problem."""
    path = Path(run_dir) / CONFIG
    if not path.is_file():
        raise ValueError(f"{run_dir}: not a training run directory (no {CONFIG})")
    try:
        data = json.loads(path.read_text())
        return config_from_dict(data["ppo"]), data
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        raise ValueError(f"{path}: not a valid PPO config: {err}") from None
