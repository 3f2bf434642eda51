"""A trained run as one object: its config, track, quadrotor and policy, loaded from its directory.

``Run.load(dir)`` reads what the run owns (config.json, RUN/track.yaml, RUN/quad.json and a policy
file) and builds the environment it was trained in; ``run.evaluate()`` races it on its own track or
on any other (a name, a track file or a :class:`~droneracing.track.Track`) under the judge's rules
(:mod:`droneracing.evaluate`), writing nothing.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import jax

from droneracing.dynamics import QuadParams
from droneracing.env import EnvConfig
from droneracing.evaluate import Policy, Rollout, evaluate, summarize
from droneracing.ppo.networks import make_policy
from droneracing.track import Track, get_track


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
        from droneracing.ppo.evaluation import load_run_policy
        trainer, net_params, stats, _, source = load_run_policy(directory, policy)
        return cls(directory=Path(directory), config=trainer.cfg, track=trainer.env_params.track,
                   quad=trainer.env_params.quad,
                   env_config=dataclasses.replace(trainer.env.cfg, track_bank=False),
                   policy=make_policy(trainer.model, net_params, stats, deterministic=True), policy_file=source)

    def race(self, track: Track | str | Path | None = None, laps: int = 4) -> Rollout:
        """The deterministic race of ``laps`` laps from the start at rest on ``track`` (default: its own)."""
        from droneracing.env import make_params
        if isinstance(track, (str, Path)):
            track = get_track(str(track))[0]
        track = self.track if track is None else track
        max_time = self.config.eval_max_lap_s * (laps + 1)
        return evaluate(self.env_config, make_params(self.quad, track), self.policy, laps=laps, max_time=max_time,
                        key=jax.random.PRNGKey(0))

    def evaluate(self, track: Track | str | Path | None = None, laps: int = 4) -> dict:
        """The race's figures (:func:`droneracing.evaluate.summarize`): laps from rest and flying, crash,
        safety margins from the body's surface."""
        return summarize(self.race(track, laps), laps)
