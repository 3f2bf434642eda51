"""Atomic checkpoints: the whole TrainState (resume) and the best policy (evaluation)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jax
import numpy as np
from flax import serialization

from droneracing.core.env import HOVER, TRAJECTORY
from droneracing.core.files import atomic_write_bytes, provenance, read_document, write_json
from droneracing.core.validation import InputError
from droneracing.learning.config import PPOConfig
from droneracing.learning.config_file import config_from_dict, config_to_dict
from droneracing.learning.networks import RunningStats

CHECKPOINT = "checkpoint.msgpack"
BEST = "best.msgpack"
LAST = "last.msgpack"
CONFIG = "config.json"
INIT_POLICY = "init_policy.msgpack"
"""A run's copy of the policy it started from (config field init_policy)."""


def save_state(run_dir: str | Path, state, meta: dict | None = None, best: tuple | None = None) -> None:
    """Write the TrainState, the loop's bookkeeping ``meta`` (wall time, best lap, ...) and the best
    policy so far, ``best`` = (net_params, stats), to run_dir/checkpoint.msgpack in one atomic write,
    so that a kill at any moment leaves the previous checkpoint or this one, never a state from one
    update with the bookkeeping or best policy of another."""
    tree = {"state": serialization.to_state_dict(state), "meta": json.dumps(meta or {})}
    if best is not None:
        tree["best"] = serialization.to_state_dict({"net_params": best[0], "stats": best[1]})
    atomic_write_bytes(Path(run_dir) / CHECKPOINT, serialization.msgpack_serialize(tree))


def load_best(run_dir: str | Path, net_params, stats) -> tuple | None:
    """The best policy saved with the checkpoint, (net_params, stats) in the templates' structure, or None."""
    path = Path(run_dir) / CHECKPOINT
    saved = _read(path)
    if not (isinstance(saved, dict) and isinstance(saved.get("best"), dict)):
        return None
    out = _restore(path, {"net_params": net_params, "stats": stats}, saved["best"])
    return out["net_params"], out["stats"]


def load_meta(run_dir: str | Path) -> dict:
    """The ``meta`` saved with the checkpoint (checkpoint.json for checkpoints written without it)."""
    saved = _read(Path(run_dir) / CHECKPOINT)
    if isinstance(saved, dict) and isinstance(saved.get("meta"), str):
        return json.loads(saved["meta"])
    path = Path(run_dir) / "checkpoint.json"
    return read_document(path, "missing; the checkpoint beside it has no bookkeeping of its own",
                         mapping="the checkpoint's bookkeeping")


def load_state(run_dir: str | Path, template):
    """Restore a TrainState saved by :func:`save_state` into the structure of ``template``.

    Fields the checkpoint lacks (written before they existed, such as a newer reward weight) keep
    the template's values, i.e. those of the run's config; a checkpoint that does not fit the
    template's structure is a ValueError naming the file.
    """
    path = Path(run_dir) / CHECKPOINT
    saved = _read(path)
    if isinstance(saved, dict) and "state" in saved and "meta" in saved:
        saved = saved["state"]
    if not isinstance(saved, dict):
        raise ValueError(f"{path}: not a training checkpoint")
    return _restore(path, template, _fill_missing(_renamed(saved), serialization.to_state_dict(template)))


def _renamed(saved: dict) -> dict:
    """``saved`` with fields renamed since it was written: EnvState.from_trajectory (a bool) became
    EnvState.start (a start kind), trajectory starts TRAJECTORY and the others HOVER."""
    env = saved.get("env_state")
    if not isinstance(env, dict) or "from_trajectory" not in env or "start" in env:
        return saved
    env = dict(env)
    env["start"] = np.where(np.asarray(env.pop("from_trajectory")), TRAJECTORY, HOVER).astype(np.int32)
    return {**saved, "env_state": env}


def _read(path: Path):
    """The msgpack tree in ``path``, or a ValueError naming the file (missing, truncated, not msgpack)."""
    try:
        return serialization.msgpack_restore(path.read_bytes())
    except FileNotFoundError:
        raise ValueError(f"{path}: no such file") from None
    except Exception as err:  # msgpack raises several types for truncated or foreign data
        raise ValueError(f"{path}: unreadable (truncated or not a droneracing checkpoint): "
                         f"{type(err).__name__}") from None


def _restore(path: Path, template, saved):
    """``saved`` (a state dict) in the structure of ``template``; every array must have the
    template's shape, else a ValueError naming the file (a policy of other network sizes, say)."""
    try:
        restored = serialization.from_state_dict(template, saved)
    except (ValueError, KeyError, TypeError) as err:
        raise ValueError(f"{path}: does not fit this run's config: {err}") from None
    want, got = jax.tree.leaves(template), jax.tree.leaves(restored)
    for w, g in zip(want, got):
        if _shape(w) != np.shape(g):
            raise ValueError(f"{path}: does not fit this run's config: an array of shape {np.shape(g)} where "
                             f"the config makes {_shape(w)} (other network sizes or num_envs?)")
    return restored


def _shape(x) -> tuple:
    """The shape of an array or of a jax.ShapeDtypeStruct (a template from jax.eval_shape)."""
    return tuple(x.shape) if hasattr(x, "shape") else np.shape(x)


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
    template = {"net_params": net_params, "stats": stats}
    saved = _read(Path(path))
    if not isinstance(saved, dict):
        raise ValueError(f"{path}: not a policy file")
    out = _restore(Path(path), template, saved)
    return out["net_params"], out["stats"]


def init_policy_file(value: str, where: str = "init_policy") -> Path:
    """The policy file an init_policy value names (the file, or a run directory's best.msgpack), once it
    exists; an InputError naming ``where`` and the value otherwise."""
    path = Path(value)
    if path.is_dir():
        path = path / BEST
        if not path.is_file():
            raise InputError(f"{where} ({value}): a run directory without {BEST} (no evaluation yet); name a "
                             f"policy file, such as its {LAST}")
    elif not path.is_file():
        raise InputError(f"{where} ({value}): no such policy file or run directory")
    return path


def start_from_policy(state, value: str, run_dir: str | Path, where: str = "init_policy",
                      tanh_mean: bool = True):
    """``state`` (a new run's TrainState) with the weights and observation statistics of the policy
    that ``value`` names (:func:`init_policy_file`), the moving average of the weights starting there
    too; the file is copied to run_dir/INIT_POLICY. A policy whose observation the config's extends (values
    appended, e.g. ``observed_actions``) starts with zero weights from the new values
    (:func:`widened_policy`). An InputError if its arrays do not have the config's shapes (other network
    sizes, or another observation) or its run had another ``tanh_mean``."""
    path = init_policy_file(value, where)
    net_params, stats = _fitting_policy(path, state, where)
    _check_tanh_mean(path, value, where, tanh_mean)
    atomic_write_bytes(Path(run_dir) / INIT_POLICY, path.read_bytes())
    return state.replace(net_params=net_params, avg_params=net_params, stats=stats)


def check_init_policy(value: str, state, where: str = "init_policy", tanh_mean: bool = True) -> None:
    """An InputError naming ``where`` unless ``value`` names a policy (:func:`init_policy_file`) whose
    arrays fit ``state``, a TrainState or its shapes (``jax.eval_shape`` of the trainer's init), and
    whose run (the config.json beside the file, where there is one) had the same ``tanh_mean``."""
    path = init_policy_file(value, where)
    _fitting_policy(path, state, where)
    _check_tanh_mean(path, value, where, tanh_mean)


def _check_tanh_mean(path: Path, value: str, where: str, tanh_mean: bool) -> None:
    """An InputError naming ``where`` if the run of the policy file ``path`` (the config.json beside it)
    had another ``tanh_mean``; nothing for a policy file outside a run directory."""
    try:
        trained = load_config(path.parent)[0].tanh_mean
    except ValueError:  # a policy file outside a run directory: its arrays are all there is to check
        return
    if trained != tanh_mean:
        raise InputError(f"{where} ({value}): trained with tanh_mean {str(trained).lower()}, this run has "
                         f"{str(tanh_mean).lower()} (a tanh mean and a linear one read the same weights differently)")


def _fitting_policy(path: Path, state, where: str) -> tuple:
    """(net_params, stats) of the policy file ``path`` in ``state``'s structure, a policy whose
    observation is a prefix of the config's widened to it (:func:`widened_policy`); an InputError naming
    ``where`` if the file is unreadable, not a policy or of other shapes."""
    try:
        return load_policy(path, state.net_params, state.stats)
    except ValueError as err:
        try:
            saved = _read(path)
        except ValueError:
            saved = None
        wide = widened_policy(saved, _shape(state.stats.mean)[0]) if isinstance(saved, dict) else None
        if wide is None:
            raise InputError(f"{where}: {err}") from None
        try:
            out = _restore(path, {"net_params": state.net_params, "stats": state.stats}, wide)
        except ValueError:
            raise InputError(f"{where}: {err}") from None
        return out["net_params"], out["stats"]


def widened_policy(saved: dict, obs_size: int) -> dict | None:
    """A policy file's state dict ``saved`` for an observation of ``obs_size`` values that its own is the
    start of (values appended after it, e.g. ``observed_actions``): the first layers of the actor and
    the critic get zero weights from the new inputs, whose statistics start at mean 0 and variance 1,
    so that the policy acts and values as before; None where ``saved`` is no such policy."""
    try:
        stats, params = saved["stats"], saved["net_params"]["params"]
        n = int(np.shape(stats["mean"])[0])
        first = {net: params[net]["Dense_0"]["kernel"] for net in ("actor", "critic")}
    except (KeyError, TypeError, IndexError):
        return None
    extra = obs_size - n
    if extra <= 0 or any(np.shape(k)[0] != n for k in first.values()):
        return None
    def grown(k):
        return np.concatenate([k, np.zeros((extra, np.shape(k)[1]), np.asarray(k).dtype)])

    params = {**params, **{net: {**params[net], "Dense_0": {**params[net]["Dense_0"], "kernel": grown(k)}}
                           for net, k in first.items()}}
    stats = {**stats, "mean": np.concatenate([stats["mean"], np.zeros(extra, np.asarray(stats["mean"]).dtype)]),
             "var": np.concatenate([stats["var"], np.ones(extra, np.asarray(stats["var"]).dtype)])}
    return {**saved, "net_params": {**saved["net_params"], "params": params}, "stats": stats}


def save_config(run_dir: str | Path, cfg: PPOConfig, extra: dict | None = None) -> None:
    """run_dir/config.json: the resolved config in its sections (``config``), its provenance (versions,
    git commit, devices) and run facts such as the seed in ``extra``."""
    extra = extra or {}
    write_json(Path(run_dir) / CONFIG, {"config": config_to_dict(cfg), **provenance(extra.get("seed")), **extra})


def run_config_fields(data: Any) -> Any:
    """The config in a run's config.json (``config``; ``ppo`` in runs written before the sections), or
    ``data`` itself if it is not one."""
    if isinstance(data, dict) and "versions" in data:
        return data.get("config", data.get("ppo"))
    return data


def load_config(run_dir: str | Path) -> tuple[PPOConfig, dict]:
    """(PPOConfig, the whole config.json) of a run directory, or a ValueError naming the problem."""
    path = Path(run_dir) / CONFIG
    if not path.is_file():
        raise ValueError(f"{run_dir}: not a training run directory (no {CONFIG})")
    data = read_document(path, mapping="a run's config")
    if not ("config" in data or "ppo" in data):
        raise InputError(f"{path}: missing field 'config' (the training config)")
    return config_from_dict(data.get("config", data.get("ppo")), str(path)), data
