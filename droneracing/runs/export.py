"""Export a run's deterministic policy as ONNX or npz, with the observation normalisation folded in.

The exported function is the one the evaluation flies: ``action = clip(tanh(MLP(z)), -1, 1)`` with
``z = clip((obs - obs_mean) / obs_std, -10, 10)`` and ``obs_std = sqrt(var + 1e-8)``, i.e.
``droneracing.learning.networks.normalize`` followed by the actor's Gaussian mean (no noise). The
actor's offset (hover thrust) is folded into the last layer's bias, so every layer is
``x = tanh(x @ kernel + bias)``, the last one without the tanh for a policy trained with a linear
mean (``tanh_mean`` false, ``tanh_output`` in the file); the final clip to [-1, 1] is the action
contract.
"""

from __future__ import annotations

import dataclasses
import io
import json
from pathlib import Path
from typing import Callable

import numpy as np

from droneracing.core.files import atomic_write_bytes
from droneracing.core.observation import GATE_FRAME_OBS_SIZE, GATE_OBS_SIZE, QUAD_OBS_SIZE
from droneracing.core.track import get_track, load_track, track_to_yaml
from droneracing.core.validation import InputError
from droneracing.core.version import __version__
from droneracing.learning.config_file import config_to_dict
from droneracing.learning.run_files import RUN_TRACK
from droneracing.runs.export_c import HEADER, SOURCE, c_header, c_source
from droneracing.runs.folded import NORM_EPS, ExportedPolicy, fold_policy

FORMATS = ("onnx", "npz", "c")
FORMAT_VERSION = 2
"""2: the npz holds tanh_output (files of version 1 have a tanh on every layer)."""
ONNX_OPSET = 17
ONNX_IR_VERSION = 8  # the IR of opset 17, so that older ONNX Runtimes load the file too


def obs_layout(env_cfg) -> list[dict]:
    """The observation's segments in order: name, start index, size and what the values are."""
    parts = [("vel", 3, "velocity, world frame, m/s"), ("acc", 3, "linear acceleration, world frame, m/s^2"),
             ("rot", 9, "body-to-world rotation matrix R_WB, row-major"),
             ("ang_vel", 3, "body rates, body frame, rad/s")]
    assert sum(p[1] for p in parts) == QUAD_OBS_SIZE
    for i in range(env_cfg.num_gates_observed):
        frame = "body frame" if i == 0 else f"frame of gate {i}"
        parts.append((f"gate_{i + 1}", GATE_OBS_SIZE, f"(r m, theta rad, phi rad) of the next gate {i + 1} centre "
                      f"from the previous one ({frame}), and alpha rad between its normal and the direction to it"))
    if env_cfg.gate_frame_obs:
        parts.append(("gate_frame", GATE_FRAME_OBS_SIZE, "position (m) and velocity (m/s) in the next gate's frame"))
    for k in range(env_cfg.observed_actions):
        parts.append((f"action_{k + 1}", 4, f"the action (in [-1, 1]) the policy took {k + 1} control period(s) ago "
                      "(the hover command before the first)"))
    starts = np.cumsum([0] + [p[1] for p in parts])
    return [{"name": n, "start": int(s), "size": k, "description": d} for (n, k, d), s in zip(parts, starts)]


def track_metadata(run) -> dict:
    """The course a run's policy was trained on, named as it is: its track (name, title, file) or, on
    random or perturbed tracks, what the sampler draws, with the nominal course as YAML."""
    cfg, quad = run.config, run.quad
    twr = float(4 * quad.thrust_max / (quad.mass * quad.gravity))
    if cfg.track_sampler == "random":
        name = f"random courses ({cfg.random_gates} gates, level {cfg.track_level:g})"
        return {"name": name, "sampler": "random", "nominal": "one random course of full complexity (seed 0)",
                "yaml": track_to_yaml(run.track, "random_0", title=name, thrust_to_weight=round(twr, 6))}
    meta = _run_track_meta(run)
    title = meta.get("title", Path(cfg.track).stem)
    out = {"name": str(meta.get("name", Path(cfg.track).stem)), "title": title, "argument": cfg.track,
           "sampler": cfg.track_sampler}
    if cfg.track_sampler == "perturbed":
        out["perturbation"] = {"level": cfg.track_level, "bounds": list(cfg.perturb_bounds)}
    out["yaml"] = track_to_yaml(run.track, out["name"], title=title, thrust_to_weight=round(twr, 6))
    return out


def _run_track_meta(run) -> dict:
    """The metadata (name, title) of the track a run names, else of its own copy (RUN/track.yaml), else {}."""
    try:
        return get_track(run.config.track)[1]
    except InputError:
        path = run.directory / RUN_TRACK
        return load_track(path)[1] if path.exists() else {}


def policy_metadata(run) -> dict:
    """What a user of the exported file needs: observation layout, action mapping, the course and the
    quadrotor it was trained on, config."""
    cfg, env_cfg, quad = run.config, run.env_config, run.quad
    return {
        "format_version": FORMAT_VERSION,
        "droneracing_version": __version__,
        "obs_size": env_cfg.obs_size,
        "obs_layout": obs_layout(env_cfg),
        "action_size": run.model.action_dim,
        "action_to_thrust": {
            "thrust_min_N": float(quad.thrust_min), "thrust_max_N": float(quad.thrust_max),
            "formula": "thrust_i = thrust_min + 0.5 * (action_i + 1) * (thrust_max - thrust_min)",
            "rotors": "f1..f4: roll torque l(f1 - f2 - f3 + f4), pitch l(-f1 - f2 + f3 + f4), "
                      "yaw kappa(f1 - f2 + f3 - f4), l = arm_length / sqrt(2)"},
        "action": env_cfg.sim.action,
        **({} if env_cfg.sim.action == "rotor" else {"action_to_rate_command": {
            "collective_formula": "c = 4 * (thrust_min + 0.5 * (action_0 + 1) * (thrust_max - thrust_min)) / mass "
                                  "(m/s^2)",
            "rate_formula": "omega_i = action_i * max_rate_i (rad/s, body x, y, z)",
            "max_rate_rad_s": list(env_cfg.sim.max_rate), "mass_kg": float(quad.mass),
            "rate_gain_1_s": list(env_cfg.sim.rate_gain)}}),
        "ctrl_dt_s": env_cfg.sim.ctrl_dt,
        "track": track_metadata(run),
        "quad": {f.name: np.asarray(getattr(quad, f.name)).tolist() for f in dataclasses.fields(quad)},
        "thrust_to_weight": float(4 * quad.thrust_max / (quad.mass * quad.gravity)),
        "env": _plain_settings(dataclasses.asdict(env_cfg)),
        "config": config_to_dict(cfg),
        "seed": run.seed,
        "policy_file": run.policy_file,
        "normalization": f"z = clip((obs - obs_mean) / obs_std, -c, c), obs_std = sqrt(var + {NORM_EPS:g})",
    }


def _plain(value) -> bool:
    """Whether JSON holds ``value`` as it is (numbers, strings, and lists or dicts of them)."""
    if isinstance(value, (list, tuple)):
        return all(map(_plain, value))
    if isinstance(value, dict):
        return all(map(_plain, value.values()))
    return isinstance(value, (str, int, float, bool, type(None)))


def _plain_settings(settings: dict) -> dict:
    """The settings that JSON can hold (a user's reward terms are functions, and no concern of the policy)."""
    return {k: v for k, v in settings.items() if _plain(v)}


def onnx_model(policy: ExportedPolicy, metadata: dict):
    """ONNX graph obs (batch, obs) float32 -> action (batch, 4) in [-1, 1], metadata as JSON props."""
    import onnx  # the export extra: imported only to build an ONNX model
    from onnx import TensorProto, helper, numpy_helper

    def f32(name, v):
        return numpy_helper.from_array(np.asarray(v, np.float32), name)

    inits = [f32("obs_mean", policy.obs_mean), f32("obs_std", policy.obs_std), f32("z_min", -policy.obs_clip),
             f32("z_max", policy.obs_clip), f32("action_min", -1.0), f32("action_max", 1.0)]
    nodes = [helper.make_node("Sub", ["obs", "obs_mean"], ["centred"]),
             helper.make_node("Div", ["centred", "obs_std"], ["z"]),
             helper.make_node("Clip", ["z", "z_min", "z_max"], ["x_0"])]
    last = len(policy.kernels) - 1
    for i, (kernel, bias) in enumerate(zip(policy.kernels, policy.biases)):
        inits += [f32(f"kernel_{i}", kernel), f32(f"bias_{i}", bias)]
        act = "Tanh" if i < last or policy.tanh_output else "Identity"
        nodes += [helper.make_node("Gemm", [f"x_{i}", f"kernel_{i}", f"bias_{i}"], [f"pre_{i}"]),
                  helper.make_node(act, [f"pre_{i}"], [f"x_{i + 1}"])]
    nodes.append(helper.make_node("Clip", [f"x_{len(policy.kernels)}", "action_min", "action_max"], ["action"]))
    graph = helper.make_graph(
        nodes, "droneracing_policy",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", policy.obs_mean.shape[0]])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", policy.kernels[-1].shape[1]])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", ONNX_OPSET)],
                              producer_name="droneracing", producer_version=str(metadata["droneracing_version"]),
                              doc_string=__doc__.splitlines()[0])
    model.ir_version = ONNX_IR_VERSION
    helper.set_model_props(model, {k: json.dumps(v) for k, v in metadata.items()})
    onnx.checker.check_model(model)
    return model


def npz_bytes(policy: ExportedPolicy, metadata: dict) -> bytes:
    """The npz file: obs_mean, obs_std, obs_clip, num_layers, kernel_i, bias_i, tanh_output and metadata (JSON)."""
    arrays = {"obs_mean": policy.obs_mean, "obs_std": policy.obs_std, "obs_clip": np.float32(policy.obs_clip),
              "num_layers": np.int64(len(policy.kernels)), "tanh_output": np.bool_(policy.tanh_output),
              "metadata": np.array(json.dumps(metadata))}
    for i, (kernel, bias) in enumerate(zip(policy.kernels, policy.biases)):
        arrays[f"kernel_{i}"], arrays[f"bias_{i}"] = kernel, bias
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def export_policy(run, fmt: str = "onnx", out: str | Path | None = None) -> Path:
    """Write a :class:`~droneracing.runs.run.Run`'s policy as ``fmt`` to ``out`` (default RUN/policy.<fmt>;
    for "c" a directory, default RUN/policy_c, with droneracing_policy.h and .c); returns the path."""
    if fmt not in FORMATS:
        raise ValueError(f"--format: unknown format {fmt!r} (choose {' or '.join(FORMATS)})")
    if fmt == "onnx":
        try:
            import onnx  # noqa: F401 -- an optional extra, imported only to export ONNX
        except ImportError:
            raise ValueError("--format onnx needs the onnx package: pip install 'droneracing[export]'") from None
    policy = fold_policy(run.model, run.net_params, run.stats)
    metadata = policy_metadata(run)
    if fmt == "c":  # a directory: droneracing_policy.h and .c (droneracing.runs.export_c)
        out = Path(out) if out is not None else run.directory / "policy_c"
        out.mkdir(parents=True, exist_ok=True)
        sim = run.env_config.sim
        atomic_write_bytes(out / HEADER, c_header(policy, float(run.quad.thrust_min), float(run.quad.thrust_max),
                                                  metadata, float(run.quad.mass),
                                                  sim.max_rate if sim.action == "rate" else None).encode())
        atomic_write_bytes(out / SOURCE, c_source(policy).encode())
        return out
    out = Path(out) if out is not None else run.directory / f"policy.{fmt}"
    blob = onnx_model(policy, metadata).SerializeToString() if fmt == "onnx" else npz_bytes(policy, metadata)
    atomic_write_bytes(out, blob)
    return out


def load_npz_policy(path: str | Path) -> Callable[[np.ndarray], np.ndarray]:
    """``policy(obs (batch, obs) or (obs,)) -> action in [-1, 1]`` from an exported npz; numpy only."""
    with np.load(path, allow_pickle=False) as f:
        mean, std, clip = f["obs_mean"], f["obs_std"], f["obs_clip"]
        layers = [(f[f"kernel_{i}"], f[f"bias_{i}"]) for i in range(int(f["num_layers"]))]
        tanh_output = bool(f["tanh_output"]) if "tanh_output" in f else True  # format version 1: always

    def policy(obs: np.ndarray) -> np.ndarray:
        x = np.clip((np.asarray(obs, np.float32) - mean) / std, -clip, clip)
        for i, (kernel, bias) in enumerate(layers):
            x = x @ kernel + bias
            x = np.tanh(x) if i < len(layers) - 1 or tanh_output else x
        return np.clip(x, np.float32(-1.0), np.float32(1.0))

    return policy


def read_metadata(path: str | Path) -> dict:
    """The metadata dict of an exported .npz or .onnx file."""
    path = Path(path)
    if path.suffix == ".onnx":
        import onnx  # the export extra: imported only to read an ONNX file
        return {p.key: json.loads(p.value) for p in onnx.load(str(path)).metadata_props}
    with np.load(path, allow_pickle=False) as f:
        return json.loads(str(f["metadata"]))
