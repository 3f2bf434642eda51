"""Actor and critic MLPs, the Gaussian policy with tanh mean, and running observation statistics."""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from jax import Array


class MLP(nn.Module):
    """Tanh MLP with orthogonal initialization."""

    hidden: Sequence[int]
    out: int
    out_scale: float = 1.0

    @nn.compact
    def __call__(self, x: Array) -> Array:
        for width in self.hidden:
            x = nn.tanh(nn.Dense(width, kernel_init=nn.initializers.orthogonal(np.sqrt(2)))(x))
        return nn.Dense(self.out, kernel_init=nn.initializers.orthogonal(self.out_scale))(x)


class ActorCritic(nn.Module):
    """Separate actor and critic MLPs; returns (action mean, log std, value), the mean in [-1, 1] with tanh."""

    hidden: Sequence[int]
    action_dim: int = 4
    init_log_std: float = -1.0
    min_log_std: float = -20.0
    """Floor of the log standard deviation, so exploration cannot collapse."""
    action_bias: float | tuple[float, ...] = 0.0
    """The initial mean action (e.g. hover thrust), one for all or one per action: an offset before the
    tanh, or added to a linear mean."""
    tanh_mean: bool = True
    """Mean = tanh(actor); false: the actor's output itself (unbounded; actions are clipped where they act)."""

    @nn.compact
    def __call__(self, obs: Array) -> tuple[Array, Array, Array]:
        pre = MLP(self.hidden, self.action_dim, out_scale=0.01, name="actor")(obs)
        if self.tanh_mean:
            mean = jnp.tanh(pre + jnp.arctanh(jnp.clip(jnp.asarray(self.action_bias), -0.99, 0.99)))
        else:
            mean = pre + jnp.asarray(self.action_bias)
        log_std = self.param("log_std", nn.initializers.constant(self.init_log_std), (self.action_dim,))
        log_std = jnp.maximum(log_std, self.min_log_std)
        value = MLP(self.hidden, 1, out_scale=1.0, name="critic")(obs)[..., 0]
        return mean, jnp.broadcast_to(log_std, mean.shape), value


def floored(apply_fn, floor: Array):
    """``apply_fn`` (an ActorCritic's apply) with its log standard deviation raised to at least
    ``floor``: a floor that moves during training above the model's own."""

    def apply(params, obs: Array) -> tuple[Array, Array, Array]:
        mean, log_std, value = apply_fn(params, obs)
        return mean, jnp.maximum(log_std, floor), value

    return apply


# Rows: the collective, roll, pitch and yaw modes of the four rotor thrusts (orthonormal; the
# signs follow droneracing.core.dynamics.mix). Exploration noise drawn in this basis can be large in
# collective thrust, which is benign, and small in the torques, which tumble the drone.
ROTOR_MODES = 0.5 * np.array([[1.0, 1.0, 1.0, 1.0], [1.0, -1.0, -1.0, 1.0], [-1.0, -1.0, 1.0, 1.0],
                              [1.0, -1.0, 1.0, -1.0]], np.float32)


def noise_basis(rotor_modes: bool) -> Array | None:
    """The orthonormal basis of the policy's Gaussian (rows), or None for independent rotors."""
    return jnp.asarray(ROTOR_MODES) if rotor_modes else None


def sample_action(key: Array, mean: Array, log_std: Array, basis: Array | None = None) -> Array:
    """mean + noise, the noise N(0, diag(std^2)) in the coordinates of ``basis`` (rows) if given."""
    noise = jnp.exp(log_std) * jax.random.normal(key, mean.shape)
    return mean + (noise if basis is None else noise @ basis)


def gaussian_log_prob(mean: Array, log_std: Array, action: Array, basis: Array | None = None) -> Array:
    """Log density of a Gaussian diagonal in ``basis`` (orthonormal rows; None: the standard basis)."""
    d = action - mean
    z = (d if basis is None else d @ basis.T) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z * z - log_std - 0.5 * jnp.log(2 * jnp.pi), axis=-1)


def gaussian_entropy(log_std: Array) -> Array:
    """Entropy of a diagonal Gaussian, summed over the last axis."""
    return jnp.sum(log_std + 0.5 * jnp.log(2 * jnp.pi * jnp.e), axis=-1)


@struct.dataclass
class RunningStats:
    """Running mean and variance of observations (parallel-merge of batch moments)."""

    mean: Array  # (obs,)
    var: Array  # (obs,)
    count: Array  # () float, observations seen


def init_stats(obs_size: int) -> RunningStats:
    """Stats of no observations: zero mean, unit variance."""
    return RunningStats(mean=jnp.zeros(obs_size), var=jnp.ones(obs_size), count=jnp.float32(1e-4))


def update_stats(stats: RunningStats, batch: Array) -> RunningStats:
    """Merge the moments of ``batch`` (..., obs) into the running statistics (Chan et al.)."""
    x = batch.reshape(-1, batch.shape[-1])
    n = jnp.float32(x.shape[0])
    b_mean, b_var = x.mean(axis=0), x.var(axis=0)
    total = stats.count + n
    delta = b_mean - stats.mean
    mean = stats.mean + delta * n / total
    m2 = stats.var * stats.count + b_var * n + delta ** 2 * stats.count * n / total
    return RunningStats(mean=mean, var=m2 / total, count=total)


def normalize(stats: RunningStats, obs: Array, clip: float = 10.0) -> Array:
    """z-score ``obs`` with the running statistics, clipped to +-clip."""
    return jnp.clip((obs - stats.mean) / jnp.sqrt(stats.var + 1e-8), -clip, clip)


def make_policy(model: ActorCritic, net_params, stats: RunningStats, deterministic: bool = True,
                basis: Array | None = None):
    """An evaluate.py policy ``policy(state, obs, key) -> action`` from trained parameters.

    The stochastic policy (``deterministic=False``) samples like training only when given the
    training's noise basis, ``noise_basis(cfg.noise_in_rotor_modes)``.
    """

    def policy(state, obs: Array, key: Array) -> Array:
        mean, log_std, _ = model.apply(net_params, normalize(stats, obs))
        if deterministic:
            return jnp.clip(mean, -1.0, 1.0)
        return jnp.clip(sample_action(key, mean, log_std, basis), -1.0, 1.0)

    return policy
