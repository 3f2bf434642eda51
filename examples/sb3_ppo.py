"""Train Stable-Baselines3's PPO on DroneRacing-v0 and fly the result once from the start.

    pip install -e '.[sb3]'
    python examples/sb3_ppo.py --timesteps 200000 --out runs/sb3_split_s

A small budget only shows that the pieces fit; the trainer in droneracing.learning (thousands of
drones per jitted step) is the way to learn laps. Observations are normalised on the way in
(VecNormalize), as droneracing.learning normalises them.
"""

from __future__ import annotations

import argparse
import sys

import gymnasium
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

import droneracing.interfaces.gymnasium_env  # noqa: F401  (registers DroneRacing-v0)


def parse(argv: list[str] | None) -> argparse.Namespace:
    """The command line; a bad value exits with status 2 and one line naming the option."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--timesteps", type=int, default=100_000, help="environment steps to train for")
    p.add_argument("--track", default="split_s", help="built-in track name or a track .yaml file")
    p.add_argument("--init", default="distributed", choices=("distributed", "start"), help="initial states")
    p.add_argument("--max-episode-steps", type=int, default=500, help="episode length in control steps")
    p.add_argument("--num-envs", type=int, default=4, help="DroneRacing-v0 copies stepped in turn")
    p.add_argument("--n-steps", type=int, default=512, help="PPO rollout length per env")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="where to save the model (.zip) and normaliser (_vecnormalize.pkl)")
    args = p.parse_args(argv)
    for name in ("timesteps", "max_episode_steps", "num_envs", "n_steps"):
        if getattr(args, name) < 1:
            p.exit(2, f"sb3_ppo.py: option --{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}\n")
    return args


def fly(model: PPO, venv: VecNormalize, track: str, max_steps: int) -> dict:
    """One deterministic episode from the race start; its last info."""
    env = gymnasium.make("DroneRacing-v0", track=track, init="start", max_episode_steps=max_steps)
    obs, info = env.reset(seed=0)
    for _ in range(max_steps):
        action, _ = model.predict(venv.normalize_obs(obs[None])[0], deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    return info


def main(argv: list[str] | None = None) -> PPO:
    """Train, report one flight, save if asked; returns the model."""
    args = parse(argv)

    def make() -> gymnasium.Env:
        return gymnasium.make("DroneRacing-v0", track=args.track, init=args.init,
                              max_episode_steps=args.max_episode_steps)

    try:
        venv = make_vec_env(make, n_envs=args.num_envs, seed=args.seed)
    except ValueError as err:  # a bad track file or name, named in the message
        print(f"sb3_ppo.py: {err}", file=sys.stderr)
        sys.exit(2)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=True)
    model = PPO("MlpPolicy", venv, n_steps=args.n_steps, batch_size=min(256, args.n_steps * args.num_envs),
                gamma=0.98, seed=args.seed, verbose=0)
    model.learn(total_timesteps=args.timesteps)
    venv.training = False
    info = fly(model, venv, args.track, args.max_episode_steps)
    print(f"{model.num_timesteps} steps trained; one flight from the start: {info['gates_passed']} gates in "
          f"{info['time']:.2f} s, {'crashed' if info['crashed'] else 'no crash'}")
    if args.out:
        model.save(args.out)
        venv.save(f"{args.out}_vecnormalize.pkl")
    return model


if __name__ == "__main__":
    main()
