"""GAE, the PPO loss and the running statistics, on hand-computed cases."""

import jax
import jax.numpy as jnp
import numpy as np

from droneracing.core.dynamics import mix, paper_quad
from droneracing.learning.config import PPOConfig
from droneracing.learning.networks import (
    ROTOR_MODES,
    ActorCritic,
    gaussian_log_prob,
    init_stats,
    make_policy,
    noise_basis,
    normalize,
    sample_action,
    update_stats,
)
from droneracing.learning.ppo import Batch, Transition, gae, ppo_loss


def _tr(reward, value, terminated, truncated, final_value):
    def a(v, dt=jnp.float32):
        return jnp.asarray(v, dt)[:, None]  # (T, 1 env)
    z = jnp.zeros((len(reward), 1))
    return Transition(obs=z, action=z, log_prob=z[:, 0:1], value=a(value), reward=a(reward),
                      terminated=a(terminated, bool), truncated=a(truncated, bool), final_value=a(final_value))


def test_gae_terminal_and_truncated_steps():
    # gamma = 0.5, lambda = 0.5 (gamma * lambda = 0.25); values V = [1, 2, 3, 4], last V(s_4) = 10.
    # step 0: normal, next V = 2          delta0 = 1 + 0.5*2 - 1 = 1
    # step 1: terminated, no bootstrap    delta1 = 1 + 0 - 2 = -1
    # step 2: truncated, V(final_obs) = 6 delta2 = 1 + 0.5*6 - 3 = 1
    # step 3: normal, next V = last = 10  delta3 = 1 + 0.5*10 - 4 = 2
    # A3 = 2; A2 = 1 (episode ends, no carry); A1 = -1 (ends); A0 = 1 + 0.25 * A1 = 0.75
    tr = _tr([1, 1, 1, 1], [1, 2, 3, 4], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 6, 0])
    adv, target = gae(tr, jnp.array([10.0]), gamma=0.5, lam=0.5)
    np.testing.assert_allclose(adv[:, 0], [0.75, -1.0, 1.0, 2.0], rtol=1e-6)
    np.testing.assert_allclose(target[:, 0], [1.75, 1.0, 4.0, 6.0], rtol=1e-6)


def test_gae_lambda_one_is_discounted_return_minus_value():
    # lambda = 1, no episode end: A_t = sum_k gamma^k r_{t+k} + gamma^(T-t) V_last - V_t.
    tr = _tr([1, 2, 3], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0])
    adv, _ = gae(tr, jnp.array([4.0]), gamma=0.9, lam=1.0)
    # A_2 = 3 + 0.9*4 = 6.6; A_1 = 2 + 0.9*6.6 = 7.94; A_0 = 1 + 0.9*7.94 = 8.146
    np.testing.assert_allclose(adv[:, 0], [8.146, 7.94, 6.6], rtol=1e-5)


def _apply(value):
    """A fake network: mean 0, log std 0, a fixed value."""
    return lambda params, obs: (jnp.zeros((obs.shape[0], 1)), jnp.zeros((obs.shape[0], 1)),
                                jnp.full(obs.shape[0], value))


def test_ppo_loss_clips_ratio_and_values():
    cfg = PPOConfig(clip_eps=0.2, vf_coef=0.5, ent_coef=0.0, rotor_modes_noise=False)  # 1-D actions
    action = jnp.array([[0.0], [0.0]])
    new_lp = gaussian_log_prob(jnp.zeros((2, 1)), jnp.zeros((2, 1)), action)  # log N(0; 0, 1)
    # Old log-probs chosen so that ratio = exp(new - old) = [2, 0.5].
    old_lp = new_lp - jnp.log(jnp.array([2.0, 0.5]))
    # Advantages [1, -1] normalize to [1, -1] (mean 0, std 1).
    batch = Batch(obs=jnp.zeros((2, 3)), action=action, log_prob=old_lp, value=jnp.zeros(2),
                  advantage=jnp.array([1.0, -1.0]), target=jnp.array([1.0, 3.0]))
    total, stats = ppo_loss({}, _apply(2.0), batch, cfg)
    # sample 0: min(2 * 1, clip(2) = 1.2 * 1) = 1.2; sample 1: min(0.5 * -1, 0.8 * -1) = -0.8
    # policy loss = -(1.2 - 0.8) / 2 = -0.2
    np.testing.assert_allclose(stats["loss/policy"], -0.2, rtol=1e-5)
    # value 2 vs targets [1, 3]: 0.5 * mean([1, 1]) = 0.5
    np.testing.assert_allclose(stats["loss/value"], 0.5, rtol=1e-5)
    np.testing.assert_allclose(total, -0.2 + 0.5 * 0.5, rtol=1e-5)
    np.testing.assert_allclose(stats["loss/clip_frac"], 1.0)


def test_running_stats_match_numpy():
    x = np.random.default_rng(0).normal(3.0, 2.0, size=(3, 500, 4)).astype(np.float32)
    s = init_stats(4)
    for chunk in x:
        s = update_stats(s, jnp.asarray(chunk))
    flat = x.reshape(-1, 4)
    np.testing.assert_allclose(s.mean, flat.mean(0), rtol=1e-4)
    np.testing.assert_allclose(s.var, flat.var(0), rtol=1e-3)
    z = normalize(s, jnp.asarray(flat))
    assert float(jnp.abs(z.mean())) < 1e-3 and abs(float(z.std()) - 1.0) < 1e-2


def test_rotor_mode_noise_is_collective_or_one_torque_per_mode():
    basis = noise_basis(True)
    np.testing.assert_allclose(basis @ basis.T, np.eye(4), atol=1e-6)
    quad = paper_quad()
    # Each mode moves exactly one of (collective thrust, roll, pitch, yaw torque).
    effects = np.array([np.concatenate([[c], eta]) for c, eta in
                        (mix(quad, jnp.full(4, 2.0) + 0.1 * jnp.asarray(row)) for row in ROTOR_MODES)])
    base = np.concatenate([[mix(quad, jnp.full(4, 2.0))[0]], mix(quad, jnp.full(4, 2.0))[1]])
    moved = np.abs(effects - base) > 1e-6
    np.testing.assert_array_equal(moved, np.eye(4, dtype=bool))


def test_log_prob_in_a_rotated_basis():
    basis = noise_basis(True)
    mean, action = jnp.array([0.1, -0.2, 0.0, 0.3]), jnp.array([0.3, 0.1, -0.2, 0.2])
    # equal stds: rotation invariant
    same = jnp.full(4, -1.0)
    np.testing.assert_allclose(gaussian_log_prob(mean, same, action, basis), gaussian_log_prob(mean, same, action),
                               rtol=1e-5)
    # unequal stds: the density of the mode coordinates z = B (a - mean)
    log_std = jnp.array([-0.5, -2.0, -2.0, -3.0])
    z = basis @ (action - mean)
    expected = np.sum(-0.5 * (z / np.exp(log_std)) ** 2 - log_std - 0.5 * np.log(2 * np.pi))
    np.testing.assert_allclose(gaussian_log_prob(mean, log_std, action, basis), expected, rtol=1e-5)
    # samples have the per-mode stds in mode coordinates
    x = jax.vmap(lambda k: sample_action(k, mean, log_std, basis))(jax.random.split(jax.random.PRNGKey(0), 20000))
    np.testing.assert_allclose(np.std((x - mean) @ basis.T, axis=0), np.exp(log_std), rtol=0.03)


def test_the_mean_starts_at_the_bias_and_only_a_linear_one_reaches_the_bounds():
    obs = jnp.asarray(np.random.default_rng(0).normal(size=(256, 8)), jnp.float32)
    for tanh_mean in (True, False):
        model = ActorCritic(hidden=(16, 16), action_bias=-0.6, tanh_mean=tanh_mean)
        params = model.init(jax.random.PRNGKey(0), obs[0])
        np.testing.assert_allclose(model.apply(params, obs)[0], -0.6, atol=0.02)  # the actor's output starts small
        big = jax.tree.map(lambda x: x, params)  # the actor's last layer scaled: outputs far beyond +-1
        big["params"]["actor"]["Dense_2"]["kernel"] = 300.0 * params["params"]["actor"]["Dense_2"]["kernel"]
        mean = np.asarray(model.apply(big, obs)[0])
        act = np.asarray(make_policy(model, big, init_stats(8))(None, obs, None))
        assert np.all(np.abs(act) <= 1.0)
        if tanh_mean:
            assert np.all(np.abs(mean) < 1.0) and np.all(act == mean)
        else:
            assert np.mean(np.abs(mean) > 1.0) > 0.3 and np.array_equal(act, np.clip(mean, -1.0, 1.0))
    assert PPOConfig().tanh_mean  # the paper's tanh by default
