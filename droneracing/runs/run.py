"""A trained run as one object: its config, track, quadrotor and policy, loaded from its directory.

``Run.load(dir)`` reads what the run owns (config.json, RUN/track.yaml, RUN/quad.json and a policy
file) and builds the environment it was trained in (:mod:`droneracing.core.build`) and its
policy's network, without a trainer; ``run.evaluate()`` races it on its own track or on any other (a
name, a track file or a :class:`~droneracing.core.track.Track`) under the judge's rules
(:mod:`droneracing.evaluation.rollout`), writing nothing; ``run.export()`` writes its policy as ONNX,
npz or C (:mod:`droneracing.runs.export`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp

from droneracing.core.build import env_config
from droneracing.core.dynamics import QuadParams
from droneracing.core.env import EnvConfig, make_params
from droneracing.core.track import Track, get_track
from droneracing.core.validation import InputError
from droneracing.evaluation.rollout import Policy, Rollout, summarize
from droneracing.learning import checkpoint as ckpt
from droneracing.learning.config import PPOConfig
from droneracing.learning.networks import ActorCritic, RunningStats, init_stats, make_policy
from droneracing.learning.report import track_evaluator
from droneracing.learning.run_files import run_track_and_quad
from droneracing.learning.train import policy_model
from droneracing.runs.export import export_policy

POLICIES = ("best", "last")
"""Which of a run's policies to load: the best of its evaluations in training (the fastest crash-free
nominal race, or the lowest validation crash ratio on many tracks), or the latest."""


def policy_source(run_dir: Path, policy: str) -> str:
    """The policy file of a run's ``policy`` ("best": best.msgpack, the last where no evaluation has been
    best yet; "last": last.msgpack), once it exists; else an error naming the run."""
    if policy not in POLICIES:
        raise InputError(f"option --policy: {policy!r} is not one of {', '.join(POLICIES)}")
    if not run_dir.is_dir():
        raise ValueError(f"{run_dir}: no such run directory")
    if not (run_dir / ckpt.CONFIG).is_file():
        raise ValueError(f"{run_dir}: not a training run directory (no {ckpt.CONFIG})")
    source = ckpt.BEST if policy == "best" and (run_dir / ckpt.BEST).exists() else ckpt.LAST
    if not (run_dir / source).exists():
        raise ValueError(f"{run_dir}: no trained policy yet (neither {ckpt.BEST} nor {ckpt.LAST})" if policy == "best"
                         else f"{run_dir}: no {ckpt.LAST} yet (option --policy last)")
    return source


@dataclasses.dataclass
class Run:
    """A trained run: what it was trained with and the policy it kept (or its last)."""

    directory: Path
    config: PPOConfig
    data: dict[str, Any]  # the whole config.json (seed, commands, provenance)
    track: Track  # the run's own nominal track (on random tracks: the course that fixed its shapes)
    quad: QuadParams  # the run's own quadrotor
    env_config: EnvConfig  # the environment it trained in, flying one track
    model: ActorCritic
    net_params: Any
    stats: RunningStats
    policy_file: str  # best.msgpack or last.msgpack

    @classmethod
    def load(cls, directory: str | Path, policy: str = "best") -> Run:
        """The run in ``directory`` with its ``policy``: "best" (the one it kept) or "last"."""
        directory = Path(directory)
        source = policy_source(directory, policy)
        cfg, data = ckpt.load_config(directory)
        track, quad = run_track_and_quad(cfg, directory)
        env_cfg = dataclasses.replace(env_config(cfg), track_bank=False)
        model = policy_model(cfg, quad)
        params = jax.eval_shape(model.init, jax.random.PRNGKey(0), jnp.zeros(env_cfg.obs_size))
        net_params, stats = ckpt.load_policy(directory / source, params, init_stats(env_cfg.obs_size))
        return cls(directory=directory, config=cfg, data=data, track=track, quad=quad, env_config=env_cfg,
                   model=model, net_params=net_params, stats=stats, policy_file=source)

    @property
    def policy(self) -> Policy:
        """The deterministic policy: policy(state, obs, key) -> action."""
        return make_policy(self.model, self.net_params, self.stats, deterministic=True)

    @property
    def seed(self) -> int:
        return int(self.data.get("seed", 0))

    def race(self, track: Track | str | Path | None = None, laps: int = 4) -> Rollout:
        """The deterministic race of ``laps`` laps from the start at rest on ``track`` (default: its own)."""
        if isinstance(track, (str, Path)):
            track = get_track(str(track))[0]
        track = self.track if track is None else track
        # The track evaluator's program: one per process for every run of this network and environment.
        race = track_evaluator(self.config, self.env_config, make_params(self.quad, track), self.model, laps)
        return race(self.net_params, self.stats)[0]

    def evaluate(self, track: Track | str | Path | None = None, laps: int = 4) -> dict:
        """The race's figures (:func:`droneracing.evaluation.rollout.summarize`): laps from rest and
        flying, crash, safety margins from the body's surface."""
        return summarize(self.race(track, laps), laps)

    def export(self, fmt: str = "onnx", out: str | Path | None = None) -> Path:
        """Write the policy as ``fmt`` (onnx, npz or c) to ``out`` (default RUN/policy.<fmt>, RUN/policy_c)."""
        return export_policy(self, fmt, out)


def export_run(run_dir: str | Path, fmt: str = "onnx", out: str | Path | None = None) -> Path:
    """``Run.load(run_dir).export(fmt, out)``: the run's kept policy as ``fmt``; returns the path."""
    return Run.load(run_dir).export(fmt, out)
