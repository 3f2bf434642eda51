"""The planners' common result, open-loop re-simulation in the JAX simulator, gate errors."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from droneracing.core.dynamics import QuadParams, make_derivative, rk4
from droneracing.core.track import Track


@dataclasses.dataclass
class Plan:
    """A planned trajectory: states at times, rotor thrusts held from each time to the next."""

    method: str  # "time-optimal" or "min-snap"
    times: np.ndarray  # (N,) s, from 0
    states: np.ndarray  # (N, 13) [pos, quat (w,x,y,z), vel, ang_vel], world / body frame
    thrusts: np.ndarray  # (N, 4) N, applied on [times[k], times[k+1]); last row repeats
    lap_time: float  # s, duration of the lap (closed) or to the last gate (open)
    closed: bool  # periodic lap that starts and ends at gate 1
    gate_times: np.ndarray  # (G,) s, planned crossing time of each gate
    gate_index: np.ndarray  # (G,) int, row of each planned crossing
    gate_error: np.ndarray  # (G,) m, planned distance from each gate centre at crossing
    compute_time_s: float = 0.0
    solver_status: str = "n/a"
    iterations: int = 0
    resim_gate_error: np.ndarray | None = None  # (G,) m, same in the open-loop re-simulation
    loop_start: float = 0.0  # s, closed plans repeat from here (after a lead-in from rest, if any)
    extras: dict[str, Any] = dataclasses.field(default_factory=dict)  # method-specific data

    @property
    def max_gate_error(self) -> float:
        """Largest re-simulated (else planned) distance from a gate centre at crossing."""
        err = self.resim_gate_error if self.resim_gate_error is not None else self.gate_error
        return float(np.max(err))


def _resim_fn(num_substeps: int):
    f = make_derivative(False)

    def sim(params: QuadParams, x0: jax.Array, thrusts: jax.Array, dts: jax.Array) -> jax.Array:
        def interval(x, inp):
            u, dt = inp
            h = dt / num_substeps

            def sub(_, x):
                x = rk4(f, params, x, u, h)
                return x.at[3:7].set(x[3:7] / jnp.linalg.norm(x[3:7]))

            x = jax.lax.fori_loop(0, num_substeps, sub, x)
            return x, x

        _, xs = jax.lax.scan(interval, x0, (thrusts, dts))
        return jnp.concatenate([x0[None], xs])

    return jax.jit(sim)


def resimulate(params: QuadParams, plan: Plan, num_substeps: int = 4) -> np.ndarray:
    """(N, 13) states from flying the plan's thrusts open loop from its first state."""
    sim = _resim_fn(num_substeps)
    dts = np.diff(plan.times)
    xs = sim(params, jnp.asarray(plan.states[0], jnp.float32), jnp.asarray(plan.thrusts[:-1], jnp.float32),
             jnp.asarray(dts, jnp.float32))
    return np.asarray(xs, float)


def crossing_error(track: Track, pos: np.ndarray, index: np.ndarray, window: int = 50) -> np.ndarray:
    """(G,) distance from each gate centre where ``pos`` (N, 3) crosses the gate plane nearest ``index``.

    Falls back to the distance at the row ``index`` when no crossing lies within ``window`` rows.
    """
    centres, normals = np.asarray(track.pos, float), np.asarray(track.normal, float)
    out = np.zeros(len(centres))
    for i, (c, n, k) in enumerate(zip(centres, normals, index)):
        lo, hi = max(0, int(k) - window), min(len(pos) - 1, int(k) + window)
        s = (pos[lo:hi + 1] - c) @ n
        flips = np.nonzero((s[:-1] <= 0) & (s[1:] > 0))[0]
        if len(flips) == 0:
            out[i] = np.linalg.norm(pos[k] - c)
            continue
        j = flips[np.argmin(np.abs(flips + lo - k))]
        w = s[j] / (s[j] - s[j + 1])
        p = pos[lo + j] + w * (pos[lo + j + 1] - pos[lo + j])
        out[i] = np.linalg.norm(p - c)
    return out


def gate_margin(track: Track, pos: np.ndarray, index: np.ndarray) -> np.ndarray:
    """(G,) distance from the gate border at each crossing row (negative: outside the opening)."""
    centres, rot = np.asarray(track.pos, float), np.asarray(track.rot, float)
    local = np.einsum("gji,gj->gi", rot, pos[index] - centres)
    return np.asarray(track.size, float) / 2 - np.max(np.abs(local[:, 1:]), axis=1)


def attach_resim(params: QuadParams, track: Track, plan: Plan, num_substeps: int = 4) -> np.ndarray:
    """Re-simulate ``plan`` open loop, store the per-gate crossing error, return the states."""
    xs = resimulate(params, plan, num_substeps)
    plan.resim_gate_error = crossing_error(track, xs[:, :3], plan.gate_index)
    return xs
