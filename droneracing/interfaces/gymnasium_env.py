"""Gymnasium adapters over the pure racing env: ``DroneRacing-v0`` steps one drone through the jitted
pure step, ``DroneRacingVector-v0`` steps N drones in one jitted ``vmap`` step.

Importing this module registers both ids (gymnasium is the optional extra ``gym``). A crash or the
end of the course terminates an episode; the time limit truncates it. The pure env resets an
ended episode inside the step: the single env hands back the observation before that reset and
keeps the reset state for the next ``reset()``; the vector env resets in the same step (gymnasium's
SAME_STEP mode, the last observation in ``info["final_obs"]``).
"""

from __future__ import annotations

import functools
import inspect
from collections import deque
from typing import Any, Callable, NamedTuple

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from jax import Array

from droneracing.core.build import env_config, track_and_quad
from droneracing.core.env import Env, EnvConfig, EnvParams, EnvState, make_env
from droneracing.core.rewards import reward_params
from droneracing.core.track import Track
from droneracing.learning.env_params import build_env_params
from droneracing.learning.recipe import track_config

NO_LIMIT = 2**31 - 1
"""The pure env's step limit when it truncates nothing itself (gymnasium's TimeLimit does, if any)."""
EPISODE_STEPS = 500
"""Registered episode length in control steps (10 s at 50 Hz, the trainer's default)."""
INITS = ("start", "distributed")
WEIGHTS = tuple(name for name in inspect.signature(reward_params).parameters if name != "extra")
"""Reward weights the ``reward`` option may set (the arguments of rewards.reward_params)."""


def build(track: str = "split_s", init: str = "start", max_episode_steps: int | None = None,
          reward: dict[str, float] | None = None) -> tuple[EnvConfig, EnvParams]:
    """The env config and params the trainer builds for ``track`` (its track settings and
    thrust-to-weight ratio), starting as ``init``, truncating after ``max_episode_steps`` (None:
    never), the reward weights in ``reward`` replacing the trainer's by name."""
    if init not in INITS:
        raise ValueError(f"DroneRacing option 'init' must be one of {INITS}, got {init!r}")
    limit = NO_LIMIT if max_episode_steps is None else max_episode_steps
    if isinstance(limit, bool) or not isinstance(limit, (int, np.integer)) or not 1 <= limit <= NO_LIMIT:
        raise ValueError(f"DroneRacing option 'max_episode_steps' must be an integer >= 1, got {max_episode_steps!r}")
    unknown = sorted(set(reward or {}) - set(WEIGHTS))
    if unknown:
        raise ValueError(f"DroneRacing option 'reward': unknown weight(s) {', '.join(map(str, unknown))} "
                         f"(the weights are {', '.join(WEIGHTS)})")
    for name, value in (reward or {}).items():
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
                or not np.isfinite(value):
            raise ValueError(f"DroneRacing option 'reward': weight {name} must be a finite number, got {value!r}")
    cfg = track_config(str(track), init=init, num_envs=1, max_episode_steps=int(limit))
    track_, quad = track_and_quad(cfg)
    params = build_env_params(cfg, track_, quad)
    weights = {name: float(getattr(params.reward, name)) for name in WEIGHTS} | dict(reward or {})
    return env_config(cfg), params.replace(reward=reward_params(**weights, extra=dict(params.reward.extra)))


class Summary(NamedTuple):
    """What the adapters report of one drone's episode (info and rendering)."""

    pos: Array  # (3,) world frame, m
    speed: Array  # () m/s
    next_gate: Array  # () int
    gates_passed: Array  # () int
    laps: Array  # () int
    lap_time: Array  # () s, last completed lap (0 before the first)
    time: Array  # () s since the episode started


class Start(NamedTuple):
    """A new episode's observation and summary."""

    obs: Array
    now: Summary


class Outcome(NamedTuple):
    """One step's results; ``final`` is the episode before an auto-reset, ``now`` after it."""

    obs: Array  # after the auto-reset where the episode ended
    final_obs: Array  # before it
    reward: Array
    terminated: Array
    truncated: Array
    crashed: Array
    finished: Array
    final: Summary
    now: Summary


def summarize(state: EnvState) -> Summary:
    """The reported quantities of an episode state."""
    return Summary(pos=state.quad.pos, speed=jnp.linalg.norm(state.quad.vel), next_gate=state.next_gate,
                   gates_passed=state.gates_passed, laps=state.laps, lap_time=state.last_lap_time,
                   time=state.time)


def pack(tree) -> Array:
    """A pytree of one drone's values as one float32 vector, so that it reaches the host in one copy."""
    return jnp.concatenate([jnp.ravel(x).astype(jnp.float32) for x in jax.tree.leaves(tree)])


class Layout(NamedTuple):
    """Where each leaf of a packed pytree lies in the vector (shapes and dtypes of one drone's)."""

    treedef: Any
    spans: tuple[tuple[int, int], ...]
    shapes: tuple[tuple[int, ...], ...]
    dtypes: tuple[np.dtype, ...]


def layout(like) -> Layout:
    """The Layout of a pytree of ShapeDtypeStructs (one drone's values)."""
    leaves, treedef = jax.tree.flatten(like)
    ends = np.cumsum([int(np.prod(x.shape)) for x in leaves])
    spans = tuple((int(e - int(np.prod(x.shape))), int(e)) for e, x in zip(ends, leaves))
    return Layout(treedef, spans, tuple(x.shape for x in leaves), tuple(np.dtype(x.dtype) for x in leaves))


def unpack(flat: np.ndarray, where: Layout):
    """Inverse of :func:`pack` on the host, for ``flat`` (D,) or batched (N, D); every leaf a new array."""
    batch = flat.shape[:-1]
    return where.treedef.unflatten([flat[..., a:b].reshape(batch + shape).astype(dtype)
                                    for (a, b), shape, dtype in zip(where.spans, where.shapes, where.dtypes)])


def reset_one(env: Env, params: EnvParams, key: Array) -> tuple[Array, EnvState, Start]:
    """(next key, state, Start) of a new episode drawn with a split of ``key``."""
    key, k = jax.random.split(key)
    state, obs = env.reset(k, params)
    return key, state, Start(obs, summarize(state))


def step_one(env: Env, params: EnvParams, key: Array, state: EnvState, action: Array
             ) -> tuple[Array, EnvState, Outcome]:
    """(next key, state after the auto-reset, Outcome) of one control step."""
    key, k = jax.random.split(key)
    nxt, obs, reward, terminated, truncated, info = env.step(k, params, state, action)
    return key, nxt, Outcome(obs=obs, final_obs=info.final_obs, reward=reward, terminated=terminated,
                             truncated=truncated, crashed=info.crashed, finished=info.finished,
                             final=summarize(info.final_state), now=summarize(nxt))


class Compiled(NamedTuple):
    """An env's jitted functions; reset(key) and step(key, state, action) return (key, state, packed)."""

    cfg: EnvConfig
    params: EnvParams
    reset: Callable
    step: Callable
    start: Layout  # of reset's packed Start
    outcome: Layout  # of step's packed Outcome


def _packing(f: Callable) -> Callable:
    """``f`` with its last result packed (:func:`pack`)."""
    def packed(*args):
        *rest, tree = f(*args)
        return (*rest, pack(tree))
    return packed


@functools.lru_cache(maxsize=16)
def compiled(track: str, init: str, max_episode_steps: int | None, reward: tuple, batched: bool) -> Compiled:
    """Jitted reset and step for one drone or, ``batched``, vmapped over keys, states and actions;
    the params are constants in them (far fewer arguments to pass per call), and adapters built
    with the same arguments share them (``reward``: sorted (name, weight) pairs)."""
    cfg, params = build(track, init, max_episode_steps, dict(reward))
    env = make_env(cfg)
    reset, step = functools.partial(reset_one, env, params), functools.partial(step_one, env, params)
    key = jax.random.PRNGKey(0)
    state, start = jax.eval_shape(reset, key)[1:]
    outcome = jax.eval_shape(step, key, state, jnp.zeros(4))[2]
    reset, step = _packing(reset), _packing(step)
    if batched:
        reset, step = jax.vmap(reset), jax.vmap(step)
    return Compiled(cfg, params, jax.jit(reset), jax.jit(step), layout(start), layout(outcome))


def info_of(s: Summary, crashed: Any = False, finished: Any = False) -> dict[str, Any]:
    """The info dict of one drone (Python numbers) or of N drones (arrays), from host values."""
    values = {"gates_passed": (s.gates_passed, int), "laps": (s.laps, int), "lap_time": (s.lap_time, float),
              "time": (s.time, float), "crashed": (crashed, bool), "finished": (finished, bool)}
    shape = np.shape(s.gates_passed)
    if shape == ():
        return {k: kind(v) for k, (v, kind) in values.items()}
    return {k: np.broadcast_to(np.asarray(v, dtype=kind), shape).copy() for k, (v, kind) in values.items()}


def _items(reward: dict[str, float] | None) -> tuple:
    return tuple(sorted((reward or {}).items()))


def _check_options(options: dict | None) -> None:
    if options:
        raise ValueError(f"DroneRacing reset takes no options, got {sorted(options)}")


class TopView:
    """Top view of the gates, the next one highlighted, and the drone's recent path (matplotlib Agg)."""

    def __init__(self, track: Track, margin: float, pixels: int = 480):
        from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: I001 -- import time: only when rendered
        from matplotlib.figure import Figure
        self.fig = Figure(figsize=(pixels / 100, pixels / 100), dpi=100)
        FigureCanvasAgg(self.fig)
        ax = self.fig.add_subplot(1, 1, 1)
        pos, rot, size = np.asarray(track.pos), np.asarray(track.rot), np.asarray(track.size)
        # A gate seen from above: its opening's horizontal edge, along the gate frame's y axis.
        self.gates = np.stack([pos - 0.5 * size[:, None] * rot[:, :, 1], pos + 0.5 * size[:, None] * rot[:, :, 1]], 1)
        for i, g in enumerate(self.gates):
            ax.plot(g[:, 0], g[:, 1], color="k", lw=3)
            ax.annotate(f"G{i + 1}", pos[i, :2], textcoords="offset points", xytext=(4, 4), fontsize=8)
        start = np.asarray(track.start_pos)
        ax.plot(start[0], start[1], "g^", ms=8)
        pts = np.concatenate([pos, start[None]])[:, :2]
        lo, hi = pts.min(0) - margin, pts.max(0) + margin
        ax.set_xlim(lo[0], hi[0]), ax.set_ylim(lo[1], hi[1]), ax.set_aspect("equal")
        ax.set_xlabel("x (m)"), ax.set_ylabel("y (m)")
        (self.target,) = ax.plot([], [], color="tab:orange", lw=5)
        (self.path,) = ax.plot([], [], color="tab:blue", lw=1.5)
        (self.drone,) = ax.plot([], [], "o", color="tab:red", ms=6)
        self.ax = ax
        self.fig.tight_layout()

    def draw(self, path: np.ndarray, next_gate: int, title: str) -> np.ndarray:
        """The frame for a path (K, 3) ending at the drone, as an (H, W, 3) uint8 array."""
        g = self.gates[next_gate]
        self.target.set_data(g[:, 0], g[:, 1])
        self.path.set_data(path[:, 0], path[:, 1])
        self.drone.set_data(path[-1:, 0], path[-1:, 1])
        self.ax.set_title(title, fontsize=9)
        self.fig.canvas.draw()
        return np.array(self.fig.canvas.buffer_rgba())[..., :3]

    def close(self) -> None:
        """Drop the figure's artists."""
        self.fig.clear()


class DroneRacingEnv(gymnasium.Env):
    """One racing drone; actions are the four rotor thrusts scaled to [-1, 1]."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, track: str = "split_s", init: str = "start", max_episode_steps: int | None = None,
                 reward: dict[str, float] | None = None, render_mode: str | None = None):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"DroneRacing option 'render_mode' must be None or 'rgb_array', got {render_mode!r}")
        self.fns = compiled(str(track), init, max_episode_steps, _items(reward), False)
        self.cfg, self.params, self.render_mode = self.fns.cfg, self.fns.params, render_mode
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.cfg.obs_size,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.cfg.sim.ctrl_dt)}
        self._key, self._state, self._ended, self._summary, self._view = None, None, False, None, None
        self._path: deque = deque(maxlen=round(3.0 / self.cfg.sim.ctrl_dt))  # the last 3 s of flight

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """A new episode: the one the last terminal step reset to, unless ``seed`` is given."""
        super().reset(seed=seed)
        _check_options(options)
        if seed is not None or self._key is None:
            seed = seed if seed is not None else int(self.np_random.integers(2**31))
            # One drone steps faster on the host than on an accelerator; a committed key keeps it there.
            self._key, self._ended = jax.device_put(jax.random.PRNGKey(seed), jax.devices("cpu")[0]), False
        if not self._ended:
            self._key, self._state, packed = self.fns.reset(self._key)
            self._start = unpack(jax.device_get(packed), self.fns.start)
        self._ended, self._summary = False, self._start.now
        self._path.clear()
        self._path.append(self._summary.pos)
        return self._start.obs.copy(), info_of(self._summary)

    def step(self, action):
        """One control step (1 / render_fps s); on the terminal step the observation before the reset."""
        if self._state is None:
            raise RuntimeError("DroneRacing: call reset() before step()")
        self._key, self._state, packed = self.fns.step(self._key, self._state, np.asarray(action, np.float32))
        out = unpack(jax.device_get(packed), self.fns.outcome)
        # The pure env has already reset an ended episode: reset() hands over that new episode.
        self._ended = bool(out.terminated or out.truncated)
        self._start, self._summary = Start(out.obs, out.now), out.final
        self._path.append(out.final.pos)
        return (out.final_obs, float(out.reward), bool(out.terminated), bool(out.truncated),
                info_of(out.final, out.crashed, out.finished))

    def render(self):
        """An HxWx3 uint8 top view of the gates and the last 3 s of flight (render_mode 'rgb_array')."""
        if self.render_mode is None or self._summary is None:
            return None
        if self._view is None:
            self._view = TopView(self.params.track, self.cfg.bounds_margin)
        s = self._summary
        title = f"t {float(s.time):.2f} s   gates {int(s.gates_passed)}   {float(s.speed):.1f} m/s"
        return self._view.draw(np.array(self._path), int(s.next_gate), title)

    def close(self):
        """Free the figure, if one was drawn."""
        if self._view is not None:
            self._view.close()
            self._view = None


class DroneRacingVectorEnv(VectorEnv):
    """N racing drones stepped by one jitted vmapped step; sub-env i is seeded with seed + i."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 8, track: str = "split_s", init: str = "start",
                 max_episode_steps: int | None = EPISODE_STEPS, reward: dict[str, float] | None = None,
                 render_mode: str | None = None):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"DroneRacingVector option 'num_envs' must be an integer >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError(f"DroneRacingVector renders nothing: 'render_mode' must be None, got {render_mode!r}")
        self.fns = compiled(str(track), init, max_episode_steps, _items(reward), True)
        self.cfg, self.params, self.num_envs, self.render_mode = self.fns.cfg, self.fns.params, int(num_envs), None
        self.single_observation_space = spaces.Box(-np.inf, np.inf, (self.cfg.obs_size,), np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._keys, self._state = None, None

    def _seed_keys(self, seed: int | list[int] | None) -> Array:
        if seed is None:
            seeds = [int(s) for s in self.np_random.integers(2**31, size=self.num_envs)]
        elif isinstance(seed, (int, np.integer)):
            self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random(int(seed))
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"DroneRacingVector reset: {len(seeds)} seeds for {self.num_envs} envs")
        return jnp.stack([jax.random.PRNGKey(s) for s in seeds])

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        """New episodes in every sub-env, seeded (``seed + i``, or a list) or drawn on from the last keys."""
        _check_options(options)
        if seed is not None or self._keys is None:
            self._keys = self._seed_keys(seed)
        self._keys, self._state, packed = self.fns.reset(self._keys)
        start = unpack(jax.device_get(packed), self.fns.start)
        return start.obs, self._masked(info_of(start.now))

    def step(self, actions):
        """Step every drone; ended episodes restart in the same step (their last observation and
        info in info['final_obs'] and info['final_info'], masked by info['_final_obs'])."""
        if self._state is None:
            raise RuntimeError("DroneRacingVector: call reset() before step()")
        actions = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, 4)
        self._keys, self._state, packed = self.fns.step(self._keys, self._state, actions)
        out = unpack(jax.device_get(packed), self.fns.outcome)
        done = out.terminated | out.truncated
        info = self._masked(info_of(out.now))
        if done.any():
            info["final_obs"], info["_final_obs"] = out.final_obs, done.copy()
            info["final_info"] = self._masked(info_of(out.final, out.crashed, out.finished), done)
            info["_final_info"] = done.copy()
        return out.obs, out.reward, out.terminated, out.truncated, info

    def _masked(self, info: dict, mask: np.ndarray | None = None) -> dict:
        """Gymnasium's vector-info layout: each key next to '_key', the sub-envs it holds for."""
        mask = np.ones(self.num_envs, bool) if mask is None else mask
        return info | {f"_{k}": mask.copy() for k in info}


_HERE = "droneracing.interfaces.gymnasium_env"
gymnasium.register("DroneRacing-v0", entry_point=f"{_HERE}:DroneRacingEnv",
                   vector_entry_point=f"{_HERE}:DroneRacingVectorEnv", max_episode_steps=EPISODE_STEPS)
gymnasium.register("DroneRacingVector-v0", vector_entry_point=f"{_HERE}:DroneRacingVectorEnv",
                   max_episode_steps=EPISODE_STEPS)
