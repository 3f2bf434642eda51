"""A user's reward term is one function and one weight: in the reward, logged, and batched."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from droneracing.core.dynamics import paper_quad
from droneracing.core.env import EnvConfig, make_env, make_params
from droneracing.core.rewards import reward_params, split_extra_terms
from droneracing.core.track import get_track
from droneracing.learning.config import PPOConfig
from droneracing.learning.train import make_train, rollout_metrics

QUAD = paper_quad(3.3)
TRACK = get_track("split_s")[0]
WEIGHTS = dict(progress=2.0, approach=0.7, safety=0.5, body_rate=0.01, crash=1.0, crash_penalty=4.0,
               gate_bonus=1.5, crash_speed=2.0, d_max=5.0)


def low_altitude(params, state, new_state, action):
    """-(1 m - z) below 1 m, else 0."""
    return -jnp.maximum(1.0 - new_state.quad.pos[2], 0.0)


def climb(params, state, new_state, action):
    """z_new - z_old, m."""
    return new_state.quad.pos[2] - state.quad.pos[2]


def old_formula(w, t):
    """The reward before user terms existed, summed in the same order."""
    return (0 + w.progress * t.progress + w.approach * t.approach + w.safety * t.safety - w.body_rate * t.body_rate
            + w.crash * t.crash + w.crash_penalty * t.collision + w.crash_speed * t.impact + w.gate_bonus * t.gate)


PLAIN = make_env(EnvConfig())
EXTRA = make_env(EnvConfig(extra_terms=(("low_altitude", low_altitude), ("climb", climb))))


def params_with(extra=None):
    return make_params(QUAD, TRACK, reward_params(**WEIGHTS, extra=extra))


def _batched(env):
    def run(params, states, actions):
        """vmapped step and, in the same jit, the old formula on its terms."""
        keys = jax.random.split(jax.random.PRNGKey(1), actions.shape[0])
        _, _, reward, term, trunc, info = jax.vmap(env.step, in_axes=(0, None, 0, 0))(keys, params, states, actions)
        return reward, info, term | trunc, jax.vmap(old_formula, in_axes=(None, 0))(params.reward, info.terms)
    return jax.jit(run)


STEP_PLAIN, STEP_EXTRA = _batched(PLAIN), _batched(EXTRA)


def random_states(n=128, seed=0):
    """n distributed starts with random velocities and body rates, and random actions."""
    k_reset, k_vel, k_rate, k_act = jax.random.split(jax.random.PRNGKey(seed), 4)
    states, _ = jax.jit(jax.vmap(PLAIN.reset, in_axes=(0, None)))(jax.random.split(k_reset, n), params_with())
    # A quarter of them 5 cm above the ground, where falling at up to 10 m/s crashes within the step.
    low = jnp.arange(n) < n // 4
    pos = states.quad.pos.at[:, 2].set(jnp.where(low, 0.05, states.quad.pos[:, 2]))
    quad = states.quad.replace(pos=pos, vel=jax.random.uniform(k_vel, (n, 3), minval=-10, maxval=10),
                               ang_vel=jax.random.uniform(k_rate, (n, 3), minval=-5, maxval=5))
    return states.replace(quad=quad), jax.random.uniform(k_act, (n, 4), minval=-1, maxval=1)


def test_without_extra_terms_rewards_are_bit_identical_to_the_old_formula():
    states, actions = random_states()
    reward, info, _, old = STEP_PLAIN(params_with(), states, actions)
    assert info.terms.extra == {}
    assert bool(jnp.any(info.crashed)) and bool(jnp.any(~info.crashed))  # both kinds of step were exercised
    np.testing.assert_array_equal(np.asarray(reward), np.asarray(old))


def test_a_custom_term_enters_the_reward_times_its_weight():
    # The low quarter starts at z = 0.05 m: the altitude term is about -(1 - 0.05) = -0.95 there, and
    # with weight 3 the reward is the built-in reward plus 3 x the term (0 above 1 m).
    states, actions = random_states(seed=1)
    reward, info, _, _ = STEP_EXTRA(params_with({"low_altitude": 3.0, "climb": 0.0}), states, actions)
    base, _, _, _ = STEP_PLAIN(params_with(), states, actions)
    value = info.terms.extra["low_altitude"]
    z = info.final_state.quad.pos[:, 2]
    np.testing.assert_allclose(np.asarray(value), np.asarray(-jnp.maximum(1.0 - z, 0.0)), atol=1e-6)
    assert float(value[:32].max()) < -0.7  # moved at most 20 cm in one 20 ms step
    np.testing.assert_allclose(np.asarray(reward), np.asarray(base + 3.0 * value), rtol=1e-6, atol=1e-5)


def test_zero_weight_changes_nothing():
    states, actions = random_states(seed=3)
    reward, info, _, _ = STEP_EXTRA(params_with({"low_altitude": 0.0, "climb": 0.0}), states, actions)
    base, _, _, _ = STEP_PLAIN(params_with(), states, actions)
    assert float(jnp.abs(info.terms.extra["climb"]).max()) > 0.0  # the terms themselves are not zero
    assert float(jnp.abs(info.terms.extra["low_altitude"]).max()) > 0.0
    np.testing.assert_array_equal(np.asarray(reward), np.asarray(base))


def test_jitted_vmapped_step_computes_the_term_per_drone():
    states, actions = random_states(seed=5)
    _, info, _, _ = STEP_EXTRA(params_with({"low_altitude": 1.0, "climb": 2.0}), states, actions)
    want = info.final_state.quad.pos[:, 2] - states.quad.pos[:, 2]
    assert info.terms.extra["climb"].shape == (128,)
    np.testing.assert_allclose(np.asarray(info.terms.extra["climb"]), np.asarray(want), atol=1e-6)


def test_the_term_is_logged_as_reward_name():
    # rollout_metrics logs every weighted term; the user's is weight x mean of its values.
    states, actions = random_states(seed=7)
    params = params_with({"low_altitude": 3.0, "climb": 2.0})
    reward, info, done, _ = STEP_EXTRA(params, states, actions)
    logged = (info.terms, info.crashed, done, info.lap_completed, info.lap_time, info.gate_passed,
              states.start)
    m = rollout_metrics(params, logged, PPOConfig())
    assert float(m["reward/climb"]) == pytest.approx(2.0 * float(info.terms.extra["climb"].mean()), rel=1e-5)
    assert float(m["reward/low_altitude"]) == pytest.approx(3.0 * float(info.terms.extra["low_altitude"].mean()),
                                                            rel=1e-5)
    assert float(m["reward/total"]) == pytest.approx(float(reward.mean()), rel=1e-4, abs=1e-4)


def test_make_train_takes_the_terms_and_their_weights():
    trainer = make_train(PPOConfig(num_envs=8), extra_terms={"low_altitude": (low_altitude, -5.0)})
    assert trainer.env.cfg.extra_terms == (("low_altitude", low_altitude),)
    assert float(trainer.env_params.reward.extra["low_altitude"]) == -5.0


def test_a_run_records_its_terms_functions_and_weights():
    from droneracing.learning.loop import extra_terms_record
    record = extra_terms_record({"low_altitude": (low_altitude, -5)})
    assert record == {"low_altitude": {"function": f"{__name__}.low_altitude", "weight": -5.0}}


def test_a_term_without_its_weight_or_with_a_taken_name_is_an_error():
    states, actions = random_states(n=2)
    one = jax.tree.map(lambda x: x[0], states)
    with pytest.raises(ValueError, match="climb"):
        jax.eval_shape(EXTRA.step, jax.random.PRNGKey(1), params_with(), one, actions[0])
    with pytest.raises(ValueError, match="safety"):
        make_env(EnvConfig(extra_terms=(("safety", climb),)))
    with pytest.raises(ValueError, match="fn, weight"):
        split_extra_terms({"climb": climb})
    bad = make_env(EnvConfig(extra_terms=(("vector", lambda p, s, n, a: n.quad.pos),)))
    with pytest.raises(ValueError, match="scalar"):
        jax.eval_shape(bad.step, jax.random.PRNGKey(1), params_with({"vector": 1.0}), one, actions[0])


@pytest.mark.slow
def test_a_training_update_logs_the_term():
    # A constant term of 1 with weight 0.25 has the logged mean 0.25 exactly.
    cfg = PPOConfig(num_envs=8, num_steps=4, num_minibatches=2, num_epochs=1, hidden=(8,), total_steps=64,
                    num_devices=1)
    trainer = make_train(cfg, extra_terms={"one": (lambda params, state, new_state, action: 1.0, 0.25)})
    ts, metrics = jax.jit(trainer.update)(trainer.init(jax.random.PRNGKey(0)))
    assert float(metrics["reward/one"]) == 0.25
    assert float(ts.env_params.reward.extra["one"]) == 0.25  # survives the schedules' replace
