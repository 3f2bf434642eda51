"""Policy export: ONNX Runtime and the numpy forward pass reproduce the JAX policy; metadata; CLI; example."""

import dataclasses
import runpy
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import onnx  # the test extra installs onnx and onnxruntime: their absence is a failure, not a skip
import onnxruntime as ort
import pytest

from droneracing.learning import checkpoint as ckpt
from droneracing.learning.config import PPOConfig
from droneracing.learning.networks import RunningStats, init_stats, make_policy
from droneracing.learning.train import make_train
from droneracing.runs import export
from droneracing.runs.run import export_run

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "fly_exported_policy.py"
CFG = PPOConfig(num_envs=16, num_steps=16, eval_every=1, total_steps=512, eval_max_lap_s=2.0)


def _run(tmp_path_factory, cfg):
    """A run directory with a best policy whose weights and observation statistics are far from init."""
    run_dir = tmp_path_factory.mktemp("export") / "run"
    trainer = make_train(cfg)
    size = trainer.env.cfg.obs_size
    net_params = trainer.model.init(jax.random.PRNGKey(0), jnp.zeros(size))
    rng = np.random.default_rng(0)
    # The actor's last layer starts near zero (the mean action is hover): perturb every weight so
    # the actions span [-1, 1], and the statistics so that the normalisation matters.
    net_params = jax.tree.map(lambda x: x + 0.15 * jnp.asarray(rng.normal(size=x.shape), x.dtype), net_params)
    var = 10.0 ** rng.uniform(-7, 2, size)  # variances below the 1e-8 epsilon's reach and far above it
    stats = RunningStats(mean=jnp.asarray(rng.normal(0, 3, size), jnp.float32), var=jnp.asarray(var, jnp.float32),
                         count=jnp.float32(1e4))
    ckpt.save_config(run_dir, cfg, {"seed": 0})
    ckpt.save_policy(run_dir / ckpt.BEST, net_params, stats)
    return {"dir": run_dir, "trainer": trainer, "net_params": net_params, "stats": stats,
            "onnx": export_run(run_dir, "onnx"), "npz": export_run(run_dir, "npz")}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return _run(tmp_path_factory, CFG)


@pytest.fixture(scope="module")
def linear_run(tmp_path_factory):
    """The same with a linear mean (tanh_mean false), whose perturbed actions reach past the bounds."""
    return _run(tmp_path_factory, dataclasses.replace(CFG, tanh_mean=False))


def _observations(stats, n=4096, seed=1):
    """Raw observations around the statistics, a few of them beyond the +-10 z-score clip."""
    rng = np.random.default_rng(seed)
    mean, std = np.asarray(stats.mean), np.sqrt(np.asarray(stats.var))
    return (mean + std * rng.normal(0, 4, (n, mean.shape[0]))).astype(np.float32)


def _jax_actions(run, obs, stats=None):
    policy = make_policy(run["trainer"].model, run["net_params"], stats or run["stats"], deterministic=True)
    return np.asarray(jax.jit(lambda o: policy(None, o, None))(obs))


def _dims(value_info):
    return [d.dim_param or d.dim_value for d in value_info.type.tensor_type.shape.dim]


def test_onnx_and_numpy_reproduce_the_jax_policy(run):
    obs = _observations(run["stats"])
    ref = _jax_actions(run, obs)
    session = ort.InferenceSession(str(run["onnx"]), providers=["CPUExecutionProvider"])
    from_onnx = session.run(["action"], {"obs": obs})[0]
    from_numpy = export.load_npz_policy(run["npz"])(obs)
    assert from_onnx.shape == from_numpy.shape == (4096, 4)
    assert from_onnx.dtype == from_numpy.dtype == np.float32
    np.testing.assert_allclose(from_onnx, ref, atol=1e-5, rtol=0)
    np.testing.assert_allclose(from_numpy, ref, atol=1e-5, rtol=0)
    np.testing.assert_allclose(export.load_npz_policy(run["npz"])(obs[0]), ref[0], atol=1e-5, rtol=0)  # unbatched
    # The test has teeth: actions vary, the z-score clip is reached, and the statistics matter.
    assert ref.std(axis=0).min() > 0.2 and np.mean(np.abs(ref) < 0.99) > 0.3
    z = (obs - np.asarray(run["stats"].mean)) / np.sqrt(np.asarray(run["stats"].var) + 1e-8)
    assert 0.0 < np.mean(np.abs(z) > 10.0) < 0.05
    assert np.abs(_jax_actions(run, obs, init_stats(obs.shape[1])) - ref).max() > 0.5


def test_a_linear_mean_exports_without_the_last_tanh_and_reaches_the_bounds(linear_run, run):
    obs = _observations(linear_run["stats"])
    ref = _jax_actions(linear_run, obs)
    session = ort.InferenceSession(str(linear_run["onnx"]), providers=["CPUExecutionProvider"])
    np.testing.assert_allclose(session.run(["action"], {"obs": obs})[0], ref, atol=1e-5, rtol=0)
    np.testing.assert_allclose(export.load_npz_policy(linear_run["npz"])(obs), ref, atol=1e-5, rtol=0)
    # The deterministic action is the clipped linear mean: exactly at the bounds for many observations,
    # which a tanh mean never is.
    assert linear_run["trainer"].model.tanh_mean is False
    assert np.mean(np.abs(ref) == 1.0) > 0.1 and np.all(np.abs(ref) <= 1.0)
    assert np.mean(np.abs(_jax_actions(run, obs)) == 1.0) == 0.0
    ops = [n.op_type for n in onnx.load(str(linear_run["onnx"])).graph.node]
    assert ops.count("Tanh") == len(CFG.hidden) and ops.count("Identity") == 1
    with np.load(linear_run["npz"]) as f:
        assert not bool(f["tanh_output"])


def test_an_npz_of_format_1_without_tanh_output_is_read_with_a_tanh_on_every_layer(run, tmp_path):
    with np.load(run["npz"]) as f:
        arrays = {k: f[k] for k in f.files if k != "tanh_output"}
    np.savez(tmp_path / "v1.npz", **arrays)
    obs = _observations(run["stats"], n=64)
    np.testing.assert_allclose(export.load_npz_policy(tmp_path / "v1.npz")(obs), _jax_actions(run, obs), atol=1e-5)


def test_metadata_describes_observation_action_track_and_config(run):
    trainer = run["trainer"]
    meta = export.read_metadata(run["onnx"])
    assert export.read_metadata(run["npz"]) == meta
    size = trainer.env.cfg.obs_size
    assert meta["obs_size"] == size == 18 + 4 * 2 + 6 * CFG.gate_frame_obs
    layout = meta["obs_layout"]
    assert [p["name"] for p in layout] == ["vel", "acc", "rot", "ang_vel", "gate_1", "gate_2"] + (
        ["gate_frame"] if CFG.gate_frame_obs else [])
    assert sum(p["size"] for p in layout) == meta["obs_size"]
    assert all(a["start"] + a["size"] == b["start"] for a, b in zip(layout, layout[1:]))
    quad = trainer.env_params.quad
    assert meta["action_to_thrust"]["thrust_min_N"] == pytest.approx(float(quad.thrust_min))
    assert meta["action_to_thrust"]["thrust_max_N"] == pytest.approx(float(quad.thrust_max))
    assert meta["action_size"] == 4 and meta["ctrl_dt_s"] == pytest.approx(0.02)
    assert meta["track"]["name"] == "split_s" and "gates:" in meta["track"]["yaml"]
    assert meta["config"]["ppo"]["num_envs"] == 16 and meta["config"]["ppo"]["hidden"] == list(CFG.hidden)
    from droneracing.core.version import __version__
    assert meta["droneracing_version"] == __version__ and meta["policy_file"] == ckpt.BEST
    model = onnx.load(str(run["onnx"]))
    assert _dims(model.graph.input[0]) == ["batch", size] and _dims(model.graph.output[0]) == ["batch", 4]
    assert {n.op_type for n in model.graph.node} == {"Sub", "Div", "Clip", "Gemm", "Tanh"}


def test_cli_exports_both_formats(run, tmp_path, capsys):
    from droneracing.interfaces.cli import main
    out = tmp_path / "p.npz"
    assert main(["export", str(run["dir"]), "--format", "npz", "--out", str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    obs = _observations(run["stats"], n=64)
    np.testing.assert_array_equal(export.load_npz_policy(out)(obs), export.load_npz_policy(run["npz"])(obs))
    (run["dir"] / "policy.onnx").unlink()
    assert main(["export", str(run["dir"])]) == 0  # the defaults: ONNX beside the run
    assert (run["dir"] / "policy.onnx").is_file()


@pytest.mark.parametrize("case, needle", [("missing", "missing"), ("untrained", "no trained policy"),
                                          ("format", "--format")])
def test_cli_bad_input_is_one_line_and_exit_2(run, tmp_path, capsys, case, needle):
    from droneracing.interfaces.cli import main
    untrained = tmp_path / "untrained"
    ckpt.save_config(untrained, CFG)
    args = {"missing": [str(tmp_path / "missing")], "untrained": [str(untrained)],
            "format": [str(run["dir"]), "--format", "tflite"]}[case]
    assert main(["export", *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    if case == "format":
        assert "tflite" in err


def test_example_flies_the_export_like_the_jax_policy(run, capsys):
    example = runpy.run_path(str(EXAMPLE))
    assert example["main"]([str(run["npz"])]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("track split_s: lap time") and "gates passed" in line
    # The same rollout with the JAX policy, in the simulator the example rebuilds from the metadata.
    from droneracing.evaluation.rollout import evaluate, summarize
    env_cfg, params = example["simulator"](export.read_metadata(run["npz"]))
    assert dataclasses.asdict(env_cfg) == dataclasses.asdict(run["trainer"].env.cfg)
    policy = make_policy(run["trainer"].model, run["net_params"], run["stats"], deterministic=True)
    want = summarize(evaluate(env_cfg, params, policy, laps=1, max_time=CFG.eval_max_lap_s * 2), 1)
    assert f"gates passed {want['gates_passed']}," in line and f"crashed {want['crashed']}" in line
    assert f"flown {want['duration_s']:.2f} s" in line
    obs = _observations(run["stats"], n=256)  # its ONNX Runtime path computes the same actions
    np.testing.assert_allclose(example["load_policy"](run["onnx"])(obs), _jax_actions(run, obs), atol=1e-5, rtol=0)
