"""A trained run as one object: its config, track, quadrotor and policy, loaded from its directory.

``Run.load(dir)`` reads what the run owns (config.json, RUN/track.yaml, RUN/quad.json and a policy
file) and builds the environment it was trained in; ``run.evaluate()`` races it on its own track or
on any other (a name, a track file or a :class:`~droneracing.core.track.Track`) under the judge's rules
(:mod:`droneracing.evaluation.rollout`), writing nothing.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import jax

from droneracing.core.dynamics import QuadParams
from droneracing.core.env import EnvConfig
from droneracing.evaluation.rollout import Policy, Rollout, evaluate, summarize
from droneracing.learning.networks import make_policy
from droneracing.core.track import Track, get_track
from droneracing.runs.evaluation import load_run_policy
from droneracing.core.env import make_params


@dataclasses.dataclass
class Run:
    """A trained run: what it was trained with and the policy it kept (or its last)."""

    directory: Path
    config: Any  # PPOConfig
    track: Track  # the run's own nominal track
    quad: QuadParams  # the run's own quadrotor
    env_config: EnvConfig  # the environment it trained in
    policy: Policy  # deterministic: policy(state, obs, key) -> action
    policy_file: str  # best.msgpack or last.msgpack

    @classmethod
    def load(cls, directory: str | Path, policy: str = "best") -> Run:
        """The run in ``directory`` with its ``policy``: "best" (the one it kept) or "last"."""
        trainer, net_params, stats, _, source = load_run_policy(directory, policy)
        return cls(directory=Path(directory), config=trainer.cfg, track=trainer.env_params.track,
                   quad=trainer.env_params.quad,
                   env_config=dataclasses.replace(trainer.env.cfg, track_bank=False),
                   policy=make_policy(trainer.model, net_params, stats, deterministic=True), policy_file=source)

    def race(self, track: Track | str | Path | None = None, laps: int = 4) -> Rollout:
        """The deterministic race of ``laps`` laps from the start at rest on ``track`` (default: its own)."""
        if isinstance(track, (str, Path)):
            track = get_track(str(track))[0]
        track = self.track if track is None else track
        max_time = self.config.eval_max_lap_s * (laps + 1)
        return evaluate(self.env_config, make_params(self.quad, track), self.policy, laps=laps, max_time=max_time,
                        key=jax.random.PRNGKey(0))

    def evaluate(self, track: Track | str | Path | None = None, laps: int = 4) -> dict:
        """The race's figures (:func:`droneracing.evaluation.rollout.summarize`): laps from rest and flying, crash,
        safety margins from the body's surface."""
        return summarize(self.race(track, laps), laps)
