"""PPO's pieces as top-level pure functions: GAE with truncation bootstrap, the clipped loss, updates."""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.flatten_util
import jax.numpy as jnp
import optax
from jax import Array

from droneracing.learning.config import PPOConfig
from droneracing.learning.networks import gaussian_entropy, gaussian_log_prob, noise_basis


class Transition(NamedTuple):
    """One step of every env; leading axes (num_steps, num_envs) in a rollout."""

    obs: Array  # (obs,) z-scored observation the action was taken on
    action: Array  # (4,) sampled, unclipped
    log_prob: Array  # () under the acting policy
    value: Array  # () critic at obs
    reward: Array  # () scaled reward
    terminated: Array  # () bool, crash or course finished: no bootstrap
    truncated: Array  # () bool, time limit: bootstrap on final_value
    final_value: Array  # () critic at the observation before the auto-reset


class Batch(NamedTuple):
    """What the loss needs per sample."""

    obs: Array
    action: Array
    log_prob: Array
    value: Array
    advantage: Array
    target: Array


def gae(tr: Transition, last_value: Array, gamma: float, lam: float) -> tuple[Array, Array]:
    """Generalized advantage estimates and value targets over the time axis (axis 0).

    The value after step t is V(s_{t+1}) normally, 0 after a termination and V(final_obs) after a
    truncation (the env has already reset, so s_{t+1} is a fresh episode's start).
    """
    next_value = jnp.concatenate([tr.value[1:], last_value[None]], axis=0)
    bootstrap = jnp.where(tr.truncated, tr.final_value, jnp.where(tr.terminated, 0.0, next_value))
    delta = tr.reward + gamma * bootstrap - tr.value
    cont = 1.0 - (tr.terminated | tr.truncated).astype(jnp.float32)

    def body(adv, x):
        d, c = x
        adv = d + gamma * lam * c * adv
        return adv, adv

    _, advantage = jax.lax.scan(body, jnp.zeros_like(last_value), (delta, cont), reverse=True)
    return advantage, advantage + tr.value


def pmean_flat(tree, axis_name: str):
    """``jax.lax.pmean`` of a pytree as one flat vector: one collective instead of one per leaf
    (on a CPU each costs a synchronization of the devices' threads)."""
    flat, unravel = jax.flatten_util.ravel_pytree(tree)
    return unravel(jax.lax.pmean(flat, axis_name))


def _normalized(x: Array, axis_name: str | None) -> Array:
    """z-score x; with ``axis_name``, over the parts of x on all devices (equal sizes)."""
    if axis_name is None:
        return (x - x.mean()) / (x.std() + 1e-8)
    mean, mean_sq = jax.lax.pmean((x.mean(), jnp.mean(x ** 2)), axis_name)
    var = mean_sq - mean ** 2
    return (x - mean) / (jnp.sqrt(jnp.maximum(var, 0.0)) + 1e-8)


def ppo_loss(net_params, apply_fn: Callable, batch: Batch, cfg: PPOConfig,
             axis_name: str | None = None) -> tuple[Array, dict]:
    """Clipped surrogate + clipped value loss - entropy bonus; advantages normalized per minibatch
    (a minibatch split over devices under ``axis_name`` is normalized as a whole)."""
    mean, log_std, value = apply_fn(net_params, batch.obs)
    log_prob = gaussian_log_prob(mean, log_std, batch.action, noise_basis(cfg.noise_in_rotor_modes))
    ratio = jnp.exp(log_prob - batch.log_prob)
    adv = _normalized(batch.advantage, axis_name)
    policy_loss = -jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - cfg.clip_eps, 1 + cfg.clip_eps) * adv).mean()
    # Unclipped value loss: with crash rewards of up to -20, a 0.2 value clip stalls the critic.
    value_loss = 0.5 * ((value - batch.target) ** 2).mean()
    entropy = gaussian_entropy(log_std).mean()
    total = policy_loss + cfg.vf_coef * value_loss - cfg.ent_coef * entropy
    stats = {"loss/policy": policy_loss, "loss/value": value_loss, "loss/entropy": entropy,
             "loss/approx_kl": ((ratio - 1) - jnp.log(ratio)).mean(),
             "loss/clip_frac": (jnp.abs(ratio - 1) > cfg.clip_eps).mean()}
    return total, stats


def update_minibatch(carry, batch: Batch, apply_fn: Callable, tx: optax.GradientTransformation, cfg: PPOConfig,
                     axis_name: str | None = None):
    """One gradient step on one minibatch (its parts on all devices under ``axis_name``)."""
    net_params, opt_state = carry
    grads, stats = jax.grad(ppo_loss, has_aux=True)(net_params, apply_fn, batch, cfg, axis_name)
    if axis_name is not None:
        grads, stats = pmean_flat((grads, stats), axis_name)
    updates, opt_state = tx.update(grads, opt_state, net_params)
    stats["loss/grad_norm"] = optax.tree.norm(grads)
    return (optax.apply_updates(net_params, updates), opt_state), stats


def update_epochs(key: Array, net_params, opt_state, batch: Batch, apply_fn: Callable,
                  tx: optax.GradientTransformation, cfg: PPOConfig, axis_name: str | None = None):
    """num_epochs passes over the flattened batch in shuffled minibatches; returns mean loss stats.

    Under ``axis_name`` each device shuffles its own part of the batch and each minibatch is the
    union of one part-minibatch per device."""
    flat = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), batch)
    n = flat.obs.shape[0]
    mb = n // cfg.num_minibatches

    def epoch(carry, k):
        perm = jax.random.permutation(k, n)[: mb * cfg.num_minibatches]
        shuffled = jax.tree.map(lambda x: x[perm].reshape((cfg.num_minibatches, mb) + x.shape[1:]), flat)
        return jax.lax.scan(lambda c, b: update_minibatch(c, b, apply_fn, tx, cfg, axis_name), carry, shuffled)

    (net_params, opt_state), stats = jax.lax.scan(epoch, (net_params, opt_state),
                                                  jax.random.split(key, cfg.num_epochs))
    return net_params, opt_state, jax.tree.map(jnp.mean, stats)
