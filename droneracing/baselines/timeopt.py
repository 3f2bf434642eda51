"""Time-optimal planner (the paper's CPC baseline, Foehn et al. 2021) with CasADi + IPOPT.

Faster transcription than CPC with the same optimum as nodes grow (docs/baselines.md): each
segment between consecutive gates has a fixed number of RK4 shooting nodes (proportional to its
length) and one free time step; a gate is met at the segment's last node, either within ``tol``
of its centre (CPC's setting) or on its plane inside the opening with a margin. The model is
:mod:`droneracing.baselines.casadi_model`, the twin of the JAX simulator, with the quaternion
renormalized after every RK4 step (otherwise IPOPT inflates |q| to get thrust for free).
The shooting step is one SX function mapped over all nodes in an MX graph and not expanded:
its derivatives are generated once on the SX step, so the problem builds far faster than the
expanded graph, at a similar solve time.
Closed tracks: the periodic flying lap from gate 1 back to gate 1. Open tracks: from rest.
"""

from __future__ import annotations

import dataclasses
import math
import time

import casadi as ca
import jax.numpy as jnp
import numpy as np

from droneracing.baselines.casadi_model import rk4_step_sx
from droneracing.baselines.trajectory import Plan, crossing_error
from droneracing.core.dynamics import QuadParams
from droneracing.core.track import Track
from droneracing.core.vecmath import quat_from_yaw


@dataclasses.dataclass(frozen=True)
class TimeOptConfig:
    """Settings of the time-optimal planner."""

    gate_mode: str = "body"
    """'body': the judge's rule: the node is on the gate plane and the quadrotor's body (a sphere of
    ``QuadParams.radius`` plus ``clearance``) keeps clear of the frame's inner edges (at +-depth/2
    along the normal) on the line of its velocity there and on the chords between the nodes around it,
    which the judge measures (:func:`body_clearance_constraints`, :func:`judged_lines`), and of the
    ground; 'disc': on the gate plane within ``tol`` of the centre; 'tolerance': CPC's
    |p - g| <= tol at the node only (the plane crossing between nodes may lie farther out);
    'opening': on the plane, inside the square with ``margin``."""
    tol: float = 0.3
    """Gate tolerance (m) in 'disc' and 'tolerance' modes (CPC's 0.3 m)."""
    max_incidence_deg: float = 60.0
    """'disc' and 'opening': largest angle (deg) between the velocity and the gate normal at the
    crossing. Without it a plan may skim along a gate's plane, barely moving through it, and the
    environment never counts the gate."""
    margin: float = 0.3
    """Distance (m) kept from the border of the opening in 'opening' mode."""
    clearance: float = 0.0
    """'body' mode: distance (m) the body's surface keeps from frames and the ground (0: touching is
    the limit, as for the judge)."""
    nodes_per_m: float = 1 / 0.3
    """Shooting nodes per metre of straight-line segment length."""
    min_nodes: int = 5
    """Fewest nodes in one segment."""
    dt_min: float = 1e-3
    """Lower bound (s) of the per-segment time step."""
    dt_max: float = 0.5
    """Upper bound (s) of the per-segment time step."""
    z_min: float = 0.5
    """Ground clearance (m) of the centre: z >= z_min at every node ('body' mode: the body's
    radius plus ``clearance`` instead)."""
    max_body_rate: float | None = None
    """Bound (rad/s) on each body rate; None: unbounded."""
    init_speed: float = 5.0
    """Speed (m/s) of the straight-line initial guess."""
    max_iter: int = 3000
    """IPOPT iteration limit."""
    ipopt_tol: float = 1e-6
    """IPOPT convergence tolerance."""
    verbose: bool = False
    """Print IPOPT's iteration log."""


def _segments(track: Track, cfg: TimeOptConfig) -> tuple[np.ndarray, np.ndarray]:
    """Waypoints (S+1, 3) that segments join and node counts (S,)."""
    gates = np.asarray(track.pos, float)
    pts = np.concatenate([gates, gates[:1]]) if track.closed else np.concatenate(
        [np.asarray(track.start_pos, float)[None], gates])
    dist = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    nodes = np.maximum(cfg.min_nodes, np.ceil(dist * cfg.nodes_per_m)).astype(int)
    return pts, nodes


def _yaw_quat(d: np.ndarray) -> np.ndarray:
    """Level attitude heading along the horizontal part of ``d``."""
    return np.asarray(quat_from_yaw(math.atan2(d[1], d[0])), float)


def initial_guess(params: QuadParams, pts: np.ndarray, nodes: np.ndarray, speed: float):
    """Straight line through the waypoints at constant speed, level, hover thrust."""
    xs, dts = [], []
    for a, b, n in zip(pts[:-1], pts[1:], nodes):
        d = b - a
        length = max(float(np.linalg.norm(d)), 1e-6)
        s = np.linspace(0.0, 1.0, n, endpoint=False)[:, None]
        x = np.zeros((n, 13))
        x[:, 0:3], x[:, 3:7], x[:, 7:10] = a + s * d, _yaw_quat(d), speed * d / length
        xs.append(x)
        dts.append(length / speed / n)
    last = xs[-1][-1].copy()
    last[0:3] = pts[-1]
    x = np.concatenate(xs + [last[None]])
    u = np.full((int(nodes.sum()), 4), float(params.mass * params.gravity) / 4.0)
    return x, u, np.asarray(dts)


def body_clearance_constraints(point: ca.MX, direction: ca.MX, half: float, depth: float, radius: float) -> ca.MX:
    """(8,) expressions >= 0 iff a body of ``radius`` moving along the straight line through ``point``
    in ``direction`` (both in the gate's frame, the line crossing the gate's plane forwards near the
    opening) clears the four inner edges of a frame of half-opening ``half`` and ``depth``.

    The line meets the plane x = 0 at y0 = y - x d_y / d_x. For the edge at y = s * half (s = +-1)
    its closest approach in the (x, y) plane, to the bar's corner at x = +-depth/2 that it meets
    first, is ((half - s y0) d_x - (depth/2) |d_y|) / |(d_x, d_y)|; the same for z. Multiplied out by
    d_x > 0 the constraints are polynomial but for the norm: ``half d_x - s (y d_x - x d_y) -
    (depth/2) (+-d_y) >= radius |(d_x, d_y)|``.
    """
    out = []
    for k in (1, 2):
        norm = ca.sqrt(direction[0] ** 2 + direction[k] ** 2 + 1e-9)
        crossing = point[k] * direction[0] - point[0] * direction[k]  # y0 * d_x
        for s in (1.0, -1.0):
            for side in (1.0, -1.0):  # |d_k| as two smooth constraints
                out.append(half * direction[0] - s * crossing - 0.5 * depth * side * direction[k] - radius * norm)
    return ca.vertcat(*out)


def judged_lines(X: ca.MX, c: int, n: int, closed: bool) -> list[tuple[ca.MX, ca.MX]]:
    """(point, direction) in world coordinates of the straight lines the judge's rule is kept on at
    the gate node ``c``: the velocity there, and the chords between nodes c-2 .. c+2 (the judge
    measures chords; nodes ~0.3 m apart put the body within reach of a frame over about two of them)."""
    lines = [(X[0:3, c], X[7:10, c])]
    for j in range(c - 2, c + 2):
        if closed:
            j0, j1 = j % n, (j % n) + 1  # node n is node 0: the chord (n-1, n) closes the lap
        elif 0 <= j < n:
            j0, j1 = j, j + 1
        else:
            continue
        lines.append((X[0:3, j0], X[0:3, j1] - X[0:3, j0]))
    return lines


def build_nlp(params: QuadParams, track: Track, cfg: TimeOptConfig, nodes: np.ndarray):
    """The NLP dict, bounds and the slices that unpack the decision vector."""
    n, s, g_num = int(nodes.sum()), len(nodes), track.num_gates
    X, U, DT = ca.MX.sym("X", 13, n + 1), ca.MX.sym("U", 4, n), ca.MX.sym("DT", s)
    node_dt = ca.vertcat(*[ca.repmat(DT[i], int(nodes[i]), 1) for i in range(s)])
    step = rk4_step_sx(params).map(n)
    cons, lbg, ubg = [ca.vec(step(X[:, :n], U, node_dt.T) - X[:, 1:])], [np.zeros(13 * n)], [np.zeros(13 * n)]
    ends = np.cumsum(nodes)
    cross = np.concatenate([[0], ends[:-1]]) if track.closed else ends
    centres, rots, sizes = np.asarray(track.pos, float), np.asarray(track.rot, float), np.asarray(track.size, float)
    for i in range(g_num):
        p = X[0:3, int(cross[i])]
        if cfg.gate_mode in ("disc", "tolerance"):
            cons.append(ca.sumsqr(p - centres[i]))
            lbg.append([0.0])
            ubg.append([cfg.tol ** 2])
        if cfg.gate_mode in ("disc", "opening", "body"):  # through the plane, forwards (not skimming along it)
            v = X[7:10, int(cross[i])]
            cos_max = math.cos(math.radians(cfg.max_incidence_deg))
            cons.append(ca.dot(ca.DM(rots[i][:, 0]), v) - cos_max * ca.sqrt(ca.sumsqr(v) + 1e-6))
            lbg.append([0.0])
            ubg.append([np.inf])
        if cfg.gate_mode == "disc":  # on the plane, so the crossing itself is within tol
            cons.append(ca.dot(ca.DM(rots[i][:, 0]), p - centres[i]))
            lbg.append([0.0])
            ubg.append([0.0])
        elif cfg.gate_mode == "body":
            cons.append(ca.dot(ca.DM(rots[i][:, 0]), p - centres[i]))
            lbg.append([0.0])
            ubg.append([0.0])
            for point, direction in judged_lines(X, int(cross[i]), n, track.closed):
                cons.append(body_clearance_constraints(ca.mtimes(rots[i].T, point - centres[i]),
                                                       ca.mtimes(rots[i].T, direction), sizes[i] / 2,
                                                       track.frame_depth, float(params.radius) + cfg.clearance))
                lbg.append(np.zeros(8))
                ubg.append(np.full(8, np.inf))
        elif cfg.gate_mode == "opening":
            half = sizes[i] / 2 - cfg.margin
            if half <= 0:
                raise ValueError(f"margin {cfg.margin} m leaves no opening in gate {i + 1} of size {sizes[i]} m")
            local = ca.mtimes(rots[i].T, p - centres[i])
            cons.append(local)
            lbg.append([0.0, -half, -half])
            ubg.append([0.0, half, half])
        elif cfg.gate_mode != "tolerance":
            raise ValueError(f"unknown gate_mode {cfg.gate_mode!r}: use 'body', 'disc', 'tolerance' or 'opening'")
    if track.closed:
        cons.append(X[:, n] - X[:, 0])
        lbg.append(np.zeros(13))
        ubg.append(np.zeros(13))
    w = ca.vertcat(ca.vec(X), ca.vec(U), DT)
    nlp = {"x": w, "f": ca.dot(DT, ca.DM(nodes.astype(float))), "g": ca.vertcat(*cons)}
    return nlp, np.concatenate(lbg), np.concatenate(ubg), cross


def ground_clearance(params: QuadParams, cfg: TimeOptConfig) -> float:
    """Lowest height (m) of the centre at a node: the body's radius plus ``clearance`` in 'body'
    mode (the judge's ground contact), else ``z_min``."""
    return float(params.radius) + cfg.clearance if cfg.gate_mode == "body" else cfg.z_min


def _state_bounds(cfg: TimeOptConfig, n: int, z_min: float) -> tuple[np.ndarray, np.ndarray]:
    """(n+1, 13) lower and upper state bounds: ground clearance, body rates."""
    rate = cfg.max_body_rate if cfg.max_body_rate is not None else np.inf
    xl = np.tile(np.r_[-np.inf, -np.inf, z_min, -1.1 * np.ones(4), -np.inf * np.ones(3), -rate * np.ones(3)],
                 (n + 1, 1))
    xu = np.tile(np.r_[np.inf * np.ones(3), 1.1 * np.ones(4), np.inf * np.ones(3), rate * np.ones(3)], (n + 1, 1))
    return xl, xu


def _bounds(params: QuadParams, track: Track, cfg: TimeOptConfig, n: int, s: int):
    xl, xu = _state_bounds(cfg, n, ground_clearance(params, cfg))
    if not track.closed:
        x0 = np.r_[np.asarray(track.start_pos, float), np.asarray(quat_from_yaw(track.start_yaw), float), np.zeros(6)]
        xl[0], xu[0] = x0, x0
    ul, uu = np.full((n, 4), float(params.thrust_min)), np.full((n, 4), float(params.thrust_max))
    lbw = np.concatenate([xl.ravel(), ul.ravel(), np.full(s, cfg.dt_min)])
    ubw = np.concatenate([xu.ravel(), uu.ravel(), np.full(s, cfg.dt_max)])
    return lbw, ubw


def plan_time_optimal(track: Track, params: QuadParams, cfg: TimeOptConfig = TimeOptConfig()) -> Plan:
    """Minimum-time lap (closed) or run from rest (open) through every gate, per-rotor thrust bounds."""
    t0 = time.perf_counter()
    pts, nodes = _segments(track, cfg)
    n, s = int(nodes.sum()), len(nodes)
    nlp, lbg, ubg, cross = build_nlp(params, track, cfg, nodes)
    lbw, ubw = _bounds(params, track, cfg, n, s)
    x_init, u_init, dt_init = initial_guess(params, pts, nodes, cfg.init_speed)
    if not track.closed:
        x_init[0] = lbw[:13]
    w0 = np.concatenate([x_init.ravel(), u_init.ravel(), np.clip(dt_init, cfg.dt_min, cfg.dt_max)])
    opts = {"ipopt.linear_solver": "mumps", "ipopt.max_iter": cfg.max_iter, "ipopt.tol": cfg.ipopt_tol,
            "ipopt.print_level": 5 if cfg.verbose else 0, "print_time": cfg.verbose, "ipopt.sb": "yes", "expand": False}
    solver = ca.nlpsol("timeopt", "ipopt", nlp, opts)
    t_build = time.perf_counter() - t0
    sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    w = np.asarray(sol["x"], float).ravel()
    x = w[:13 * (n + 1)].reshape(n + 1, 13)
    u = w[13 * (n + 1):13 * (n + 1) + 4 * n].reshape(n, 4)
    dt = w[-s:]
    times = np.concatenate([[0.0], np.cumsum(np.repeat(dt, nodes))])
    gate_index = np.asarray(cross, int)
    plan = Plan(method="time-optimal", times=times, states=x, thrusts=np.concatenate([u, u[-1:]]),
                lap_time=float(times[-1]), closed=track.closed, gate_times=times[gate_index],
                gate_index=gate_index, gate_error=crossing_error(track, x[:, :3], gate_index),
                compute_time_s=time.perf_counter() - t0, solver_status=str(stats["return_status"]),
                iterations=int(stats["iter_count"]),
                extras={"nodes": nodes, "dt": dt, "build_time_s": t_build, "success": bool(stats["success"]),
                        "node_gate_error": np.linalg.norm(x[gate_index, :3] - np.asarray(track.pos), axis=1)})
    return plan



def from_rest_track(track: Track) -> Track:
    """The open course that a race's first lap flies on a closed track: from the start at rest
    through gates 1..G and gate 1 again (its plan's time is the lap from rest); an open track as it is."""
    if not track.closed:
        return track
    first = lambda x: jnp.concatenate([x, x[:1]])  # noqa: E731
    return track.replace(pos=first(track.pos), rot=first(track.rot), size=first(track.size), closed=False)


def plan_from_rest(track: Track, params: QuadParams, cfg: TimeOptConfig = TimeOptConfig()) -> Plan:
    """Minimum-time flight from the start at rest to the end of the first lap (:func:`from_rest_track`)."""
    return plan_time_optimal(from_rest_track(track), params, cfg)


def plan_transfer(params: QuadParams, x_start: np.ndarray, x_end: np.ndarray, cfg: TimeOptConfig = TimeOptConfig(),
                  init_speed: float = 3.0, behind: tuple[np.ndarray, np.ndarray] | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-time flight from state ``x_start`` (13,) to state ``x_end`` (13,), same model and bounds.

    ``behind`` = (normal, point): every node stays on the back side of that plane (a gate's), up
    to where ``x_end`` lies. Returns times (N+1,), states (N+1, 13) and thrusts (N+1, 4) (the last
    row repeats). Raises ValueError if IPOPT does not converge.
    """
    x_start, x_end = np.asarray(x_start, float), np.asarray(x_end, float).copy()
    if x_end[3:7] @ x_start[3:7] < 0:  # q and -q are one attitude: take the short way round
        x_end[3:7] = -x_end[3:7]
    dist = float(np.linalg.norm(x_end[:3] - x_start[:3]))
    n = max(2 * cfg.min_nodes, int(math.ceil(dist * cfg.nodes_per_m)))
    X, U, DT = ca.MX.sym("X", 13, n + 1), ca.MX.sym("U", 4, n), ca.MX.sym("DT")
    step = rk4_step_sx(params).map(n)
    # The steps keep |q| = 1, so four end equations on q would be redundant (a singular Jacobian):
    # fix the three smaller components and only the sign of the largest.
    big = 3 + int(np.argmax(np.abs(x_end[3:7])))
    rows = [i for i in range(13) if i != big]
    g = ca.vertcat(ca.vec(step(X[:, :n], U, ca.repmat(DT, 1, n)) - X[:, 1:]), X[:, 0] - x_start,
                   X[rows, n] - x_end[rows], X[big, n] * np.sign(x_end[big]))
    lbg, ubg = np.zeros(g.shape[0]), np.zeros(g.shape[0])
    ubg[-1] = np.inf
    if behind is not None:
        normal, point = (np.asarray(v, float) for v in behind)
        g = ca.vertcat(g, ca.mtimes(ca.DM(normal[None]), X[0:3, :]).T - normal @ point)
        lbg = np.r_[lbg, np.full(n + 1, -np.inf)]
        ubg = np.r_[ubg, np.full(n + 1, max(0.0, normal @ (x_end[:3] - point)) + 1e-6)]
    nlp = {"x": ca.vertcat(ca.vec(X), ca.vec(U), DT), "f": n * DT, "g": g}
    xl, xu = _state_bounds(cfg, n, ground_clearance(params, cfg))
    lbw = np.concatenate([xl.ravel(), np.full(4 * n, float(params.thrust_min)), [cfg.dt_min]])
    ubw = np.concatenate([xu.ravel(), np.full(4 * n, float(params.thrust_max)), [cfg.dt_max]])
    s = np.linspace(0.0, 1.0, n + 1)[:, None]
    x0 = (1 - s) * x_start + s * x_end  # straight line, attitude and rates blended
    x0[:, 3:7] /= np.linalg.norm(x0[:, 3:7], axis=1, keepdims=True)
    duration = max(dist, 1.0) / init_speed
    w0 = np.concatenate([x0.ravel(), np.full(4 * n, float(params.mass * params.gravity) / 4.0), [duration / n]])
    opts = {"ipopt.linear_solver": "mumps", "ipopt.max_iter": cfg.max_iter, "ipopt.tol": cfg.ipopt_tol,
            "ipopt.print_level": 5 if cfg.verbose else 0, "print_time": cfg.verbose, "ipopt.sb": "yes"}
    solver = ca.nlpsol("transfer", "ipopt", nlp, opts)
    sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
    if not solver.stats()["success"]:
        raise ValueError(f"time-optimal transfer: IPOPT {solver.stats()['return_status']}")
    w = np.asarray(sol["x"], float).ravel()
    x, u = w[:13 * (n + 1)].reshape(n + 1, 13), w[13 * (n + 1):-1].reshape(n, 4)
    return np.arange(n + 1) * w[-1], x, np.concatenate([u, u[-1:]])
