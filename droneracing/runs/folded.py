"""A run's deterministic policy as plain arrays: the observation normalisation and the actor's layers,
the actor's action offset folded into the last bias (what every export format writes)."""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np

from droneracing.learning.networks import normalize

NORM_EPS = 1e-8
"""The epsilon under the square root in networks.normalize."""


@dataclasses.dataclass(frozen=True)
class ExportedPolicy:
    """The numbers of a deterministic policy: normalisation and tanh layers (the last one linear
    unless tanh_output), all float32."""

    obs_mean: np.ndarray  # (obs,)
    obs_std: np.ndarray  # (obs,) sqrt(var + NORM_EPS)
    obs_clip: float  # z-scores are clipped to +-obs_clip
    kernels: tuple[np.ndarray, ...]  # (in, out) per layer
    biases: tuple[np.ndarray, ...]  # (out,) per layer; the last includes the actor's action offset
    tanh_output: bool = True  # the last layer ends in tanh (a policy trained with tanh_mean)


def fold_policy(model, net_params, stats) -> ExportedPolicy:
    """ExportedPolicy of an ActorCritic's actor and the running observation statistics."""
    actor = net_params["params"]["actor"]
    names = sorted(actor, key=lambda n: int(n.split("_")[-1]))  # Dense_0, Dense_1, ...
    kernels = [np.asarray(actor[n]["kernel"], np.float32) for n in names]
    biases = [np.asarray(actor[n]["bias"], np.float32) for n in names]
    if model.tanh_mean:
        offset = np.arctanh(np.clip(np.float32(model.action_bias), -0.99, 0.99)).astype(np.float32)
    else:
        offset = np.float32(model.action_bias)
    biases[-1] = biases[-1] + offset
    var = np.asarray(stats.var, np.float32)
    clip = float(inspect.signature(normalize).parameters["clip"].default)  # the clip make_policy uses
    return ExportedPolicy(obs_mean=np.asarray(stats.mean, np.float32), obs_std=np.sqrt(var + np.float32(NORM_EPS)),
                          obs_clip=clip, kernels=tuple(kernels), biases=tuple(biases),
                          tanh_output=bool(model.tanh_mean))
