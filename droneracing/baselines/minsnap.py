"""Minimum-snap polynomial baseline (Mellinger & Kumar 2011; Richter, Bry & Roy 2013).

Per axis, degree-7 piecewise polynomials through the gate centres minimizing the integral of
squared snap. With only positions fixed at the knots, the optimality conditions of that problem
make the spline C^6 at every knot (and snap, crackle, pop zero at a free end), so the closed-form
optimum is one square linear system per track: the same optimum as Richter's
d_P* = -R_PP^-1 R_FP^T d_F, without forming the mapping. Closed circuits are periodic.

Time allocation: gradient descent on the log segment-time ratios at fixed total time
(finite-difference gradient, Armijo backtracking), then one global time scale found by
bisection so that every rotor thrust from differential flatness lies in [f_min, f_max] (and body
rates within a bound, if given) on a 1 kHz grid.

Heading: constant, the yaw of gate 1's traversal direction. The model's translational dynamics
do not depend on yaw, a constant heading has no velocity singularity at rest, and it keeps the
yaw torque demand (small, kappa = 0.01 m) to what the turns themselves induce.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from droneracing.baselines.flatness import flat_to_state
from droneracing.baselines.trajectory import Plan, crossing_error
from droneracing.core.dynamics import QuadParams
from droneracing.core.track import Track

DEGREE = 7
NC = DEGREE + 1  # coefficients per segment and axis


@dataclasses.dataclass(frozen=True)
class MinSnapConfig:
    """Settings of the minimum-snap planner."""

    max_body_rate: float | None = None
    """Bound on |omega_i| (rad/s) in the time-scale check; None: no bound."""
    opt_iters: int = 60
    """Gradient-descent iterations of the segment-time ratios."""
    check_dt: float = 1e-3
    """Grid (s) on which thrust and rate bounds are checked."""
    sample_dt: float = 2e-3
    """Row spacing (s) of the returned trajectory."""
    refine_iters: int = 15
    """Descent steps on the time-scaled lap time itself after the snap-optimal ratios (0: none)."""
    refine_budget_s: float | None = None
    """Optional wall-clock cap (s) of that refinement; None keeps the plan independent of machine load."""
    z_min: float = 0.5
    """Ground clearance (m), as the time-optimal planner's: knots are added where the path dips lower."""
    max_incidence_deg: float = 60.0
    """Gates crossed further off their normal get knots 1 m before and after them (as time-optimal)."""
    lift_rounds: int = 4
    """Rounds of knot insertion for the ground clearance (0: none)."""


def _deriv_row(r: int, tau: float) -> np.ndarray:
    """Coefficients of d^r/dtau^r of sum c_k tau^k at tau."""
    row = np.zeros(NC)
    for k in range(r, NC):
        row[k] = math.factorial(k) / math.factorial(k - r) * tau ** (k - r)
    return row


_DERIV = np.array([[_deriv_row(r, tau) for tau in (0.0, 1.0)] for r in range(NC)])


def _waypoints(track: Track) -> np.ndarray:
    pos = np.asarray(track.pos, float)
    return pos if track.closed else np.concatenate([np.asarray(track.start_pos, float)[None], pos])


def solve_coefficients(points: np.ndarray, durations: np.ndarray, closed: bool) -> np.ndarray:
    """(M, 8, 3) coefficients in normalized time tau = t / T_i of the minimum-snap spline.

    Args: points (M, 3) knots if closed (segment i goes to point i+1 mod M), else (M+1, 3)
    with the first one the start at rest; durations (M,) segment times in s.
    """
    m = len(durations)
    rows, cols, vals = [], [], []
    b = np.zeros((NC * m, 3))
    row = 0

    def put(seg: int, r: int, tau: float, scale: float) -> None:
        rows.extend([row] * NC)
        cols.extend(range(NC * seg, NC * seg + NC))
        vals.extend(scale * _DERIV[r, int(tau)])

    for i in range(m):
        put(i, 0, 0.0, 1.0)
        b[row] = points[i]
        row += 1
        put(i, 0, 1.0, 1.0)
        b[row] = points[(i + 1) % len(points)]
        row += 1
    knots = range(m) if closed else range(m - 1)
    for i in knots:
        j = (i + 1) % m
        for r in range(1, 7):  # C^6, rows scaled by T_i^r for conditioning
            put(i, r, 1.0, 1.0)
            put(j, r, 0.0, -(durations[i] / durations[j]) ** r)
            row += 1
    if not closed:
        for r in (1, 2, 3):
            put(0, r, 0.0, 1.0)
            row += 1
        for r in (4, 5, 6):
            put(m - 1, r, 1.0, 1.0)
            row += 1
    # Sparse LU: the system is banded, and dense LAPACK threads crawl on a loaded machine.
    a = sp.csc_matrix((vals, (rows, cols)), shape=(NC * m, NC * m))
    return spla.splu(a).solve(b).reshape(m, NC, 3)


def _snap_gram() -> np.ndarray:
    q = np.zeros((NC, NC))
    for k in range(4, NC):
        for j in range(4, NC):
            ck = math.factorial(k) / math.factorial(k - 4)
            cj = math.factorial(j) / math.factorial(j - 4)
            q[k, j] = ck * cj / (k + j - 7)
    return q


_GRAM = _snap_gram()


def snap_cost(coef: np.ndarray, durations: np.ndarray) -> float:
    """Integral of |snap|^2 over the whole spline."""
    per_seg = np.einsum("mka,kl,mla->m", coef, _GRAM, coef)
    return float(np.sum(per_seg / durations ** 7))


def evaluate(coef: np.ndarray, durations: np.ndarray, t: np.ndarray, order: int = 4) -> np.ndarray:
    """(order+1, T, D) value and derivatives up to ``order`` at times t (clamped to the spline); coef (M, 8, D)."""
    ends = np.cumsum(durations)
    seg = np.clip(np.searchsorted(ends, t, side="right"), 0, len(durations) - 1)
    start = ends[seg] - durations[seg]
    tau = np.clip((t - start) / durations[seg], 0.0, 1.0)
    out = np.zeros((order + 1, len(t), coef.shape[-1]))
    powers = tau[:, None] ** np.arange(NC)[None]
    for r in range(order + 1):
        fac = np.array([math.factorial(k) / math.factorial(k - r) if k >= r else 0.0 for k in range(NC)])
        shifted = np.concatenate([np.zeros((len(t), r)), powers[:, :NC - r]], axis=1)
        out[r] = np.einsum("tk,tka->ta", shifted * fac, coef[seg]) / durations[seg][:, None] ** r
    return out


def optimize_ratios(points: np.ndarray, durations: np.ndarray, closed: bool, iters: int) -> np.ndarray:
    """Segment times of the same total minimizing the snap cost (log-ratio gradient descent)."""
    total = durations.sum()
    w = np.log(durations / total)

    def cost(w: np.ndarray) -> float:
        d = total * np.exp(w) / np.exp(w).sum()
        return math.log(snap_cost(solve_coefficients(points, d, closed), d))

    f, h, step = cost(w), 1e-5, 1.0
    for _ in range(iters):
        grad = np.array([(cost(w + h * e) - f) / h for e in np.eye(len(w))])
        grad -= grad.mean()
        if np.linalg.norm(grad) < 1e-6:
            break
        step *= 2.0
        while step > 1e-8:
            trial = w - step * grad
            ft = cost(trial)
            if ft <= f - 1e-4 * step * grad @ grad:
                w, f = trial, ft
                break
            step *= 0.5
        else:
            break
    return total * np.exp(w) / np.exp(w).sum()


def refine_lap_time(params: QuadParams, points: np.ndarray, durations: np.ndarray, closed: bool,
                    yaw: float, cfg: MinSnapConfig) -> np.ndarray:
    """Segment times (feasibly scaled) after descent on the lap time over log-ratios.

    The snap-optimal ratios ignore where the thrust limit binds; this normalized
    finite-difference descent (non-smooth objective, so a fixed-length step with backtracking)
    shortens the lap the bisection then allows.
    """
    coarse = dataclasses.replace(cfg, check_dt=1e-2)
    alpha = time_scale(params, points, durations, closed, yaw, coarse, 1e-3)
    budget = math.inf if cfg.refine_budget_s is None else cfg.refine_budget_s
    w, t_end = np.log(durations * alpha), time.perf_counter() + budget

    def lap(w: np.ndarray) -> float:
        d = np.exp(w)
        return time_scale(params, points, d, closed, yaw, coarse, 1e-3) * d.sum()

    f, step, h = lap(w), 0.3, 0.02
    for _ in range(cfg.refine_iters):
        if time.perf_counter() >= t_end:
            break
        grad = np.array([(lap(w + h * e) - f) / h for e in np.eye(len(w))])
        grad -= grad.mean()
        while step > 1e-3 and time.perf_counter() < t_end:
            trial = w - step * grad / (np.linalg.norm(grad) + 1e-12)
            ft = lap(trial)
            if ft < f:
                w, f, step = trial, ft, 1.5 * step
                break
            step *= 0.5
        if step <= 1e-3 or time.perf_counter() >= t_end:
            break
    return np.exp(w)


def _flat_sample(params: QuadParams, coef: np.ndarray, durations: np.ndarray, dt: float, yaw: float):
    total = durations.sum()
    t = np.linspace(0.0, total, int(math.ceil(total / dt - 1e-9)) + 1)  # ends at the lap's end exactly
    der = evaluate(coef, durations, t)
    z = np.zeros_like(t)
    return t, der, flat_to_state(params, der[2], der[3], der[4], z + yaw, z, z)


def is_feasible(params: QuadParams, coef: np.ndarray, durations: np.ndarray, yaw: float,
                cfg: MinSnapConfig) -> bool:
    """Every rotor thrust within bounds (and rates, if bounded) on the check grid."""
    _, _, fs = _flat_sample(params, coef, durations, cfg.check_dt, yaw)
    lo, hi = float(params.thrust_min), float(params.thrust_max)
    ok = np.all(np.isfinite(fs.thrust)) and fs.thrust.min() >= lo - 1e-6 and fs.thrust.max() <= hi + 1e-6
    if cfg.max_body_rate is not None:
        ok = ok and np.abs(fs.ang_vel).max() <= cfg.max_body_rate
    return bool(ok)


def time_scale(params: QuadParams, points: np.ndarray, durations: np.ndarray, closed: bool, yaw: float,
               cfg: MinSnapConfig, rel_tol: float = 1e-4, guess: float = 1.0) -> float:
    """Smallest factor alpha such that durations * alpha satisfies the bounds (bisection)."""
    def feasible(alpha: float) -> bool:
        d = durations * alpha
        return is_feasible(params, solve_coefficients(points, d, closed), d, yaw, cfg)

    lo, hi = 0.9 * guess, 1.1 * guess
    while not feasible(hi):
        hi *= 2.0
        if hi > 1e3:
            raise ValueError("min-snap: no time scale satisfies the bounds (hover infeasible or singular heading)")
    while feasible(lo) and lo > 1e-3:
        lo, hi = 0.5 * lo, lo
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if feasible(mid) else (mid, hi)
    return hi


def lift_dips(points: np.ndarray, is_gate: np.ndarray, durations: np.ndarray, closed: bool, z_min: float,
              dt: float = 1e-2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Knots with one extra knot in every segment that dips below ``z_min``: at the lowest point, raised.

    Time scaling does not change the path's shape, so a spline through low gates can stay below
    ground whatever its speed; an extra knot lifts it (Richter et al. add
    knots the same way where a segment collides). The new knot splits its segment's time.
    """
    coef = solve_coefficients(points, durations, closed)
    ends = np.concatenate([[0.0], np.cumsum(durations)])
    new_p, new_g, new_d = [], [], []
    for i, d in enumerate(durations):
        t = np.linspace(ends[i], ends[i + 1], max(3, int(d / dt)))[1:-1]
        z = evaluate(coef, durations, t, order=0)[0]
        new_p.append(points[i]), new_g.append(is_gate[i])
        k = int(np.argmin(z[:, 2]))
        if z[k, 2] < z_min:
            new_p.append(np.r_[z[k, :2], z_min + 0.3]), new_g.append(False)
            w = (t[k] - ends[i]) / d
            new_d.extend([w * d, (1 - w) * d])
        else:
            new_d.append(d)
    new_p.extend(points[len(durations):])  # open tracks: the last knot ends the last segment
    new_g.extend(is_gate[len(durations):])
    return np.asarray(new_p), np.asarray(new_g, bool), np.asarray(new_d)


def align_gates(points: np.ndarray, is_gate: np.ndarray, durations: np.ndarray, closed: bool, normals: np.ndarray,
                max_incidence_deg: float, offset: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Knots ``offset`` m before and after every gate the spline crosses more than ``max_incidence_deg``
    off its normal (beyond 90 deg the crossing is backwards, and the environment never counts it).

    ``normals`` (G, 3) in gate order. Each new knot takes the share of its segment's time that its
    distance takes of the segment's length.
    """
    coef = solve_coefficients(points, durations, closed)
    starts = np.concatenate([[0.0], np.cumsum(durations)])[:len(points)]
    vel = evaluate(coef, durations, starts[is_gate], order=1)[1]
    cos = np.einsum("gi,gi->g", normals, vel) / np.maximum(np.linalg.norm(vel, axis=1), 1e-9)
    bad = np.zeros(len(points), bool)
    bad[np.flatnonzero(is_gate)[cos < math.cos(math.radians(max_incidence_deg))]] = True
    normal_of = np.zeros((len(points), 3))
    normal_of[is_gate] = normals
    new_p, new_g, new_d = [], [], []
    for i, d in enumerate(durations):
        j = (i + 1) % len(points)
        new_p.append(points[i]), new_g.append(is_gate[i])
        length = max(float(np.linalg.norm(points[j] - points[i])), 1e-9)
        cuts = ([(offset / length, points[i] + offset * normal_of[i])] if bad[i] else []) + \
               ([(1 - offset / length, points[j] - offset * normal_of[j])] if bad[j] else [])
        frac = 0.0
        for f, p in cuts:
            new_p.append(p), new_g.append(False), new_d.append((f - frac) * d)
            frac = f
        new_d.append((1 - frac) * d)
    new_p.extend(points[len(durations):])
    new_g.extend(is_gate[len(durations):])
    return np.asarray(new_p), np.asarray(new_g, bool), np.asarray(new_d)


def plan_min_snap(track: Track, params: QuadParams, cfg: MinSnapConfig = MinSnapConfig(),
                  warm: Plan | None = None) -> Plan:
    """Minimum-snap lap (closed track, periodic) or run from rest at the start (open track).

    With ``warm`` (a min-snap plan of the same track) its knots and time ratios are kept and only
    the time scale is searched, e.g. to re-time it for other thrust bounds.
    """
    t0 = time.perf_counter()
    m = track.num_gates
    rot0 = np.asarray(track.rot[0], float)
    yaw = math.atan2(rot0[1, 0], rot0[0, 0])
    if warm is not None:
        points, is_gate, durations = (warm.extras[k] for k in ("points", "is_gate", "durations"))
    else:
        points = _waypoints(track)
        is_gate = np.arange(len(points)) >= len(points) - m  # open tracks start at a knot that is no gate
        dist = np.linalg.norm(np.diff(np.concatenate([points, points[:1]]) if track.closed else points, axis=0), axis=1)
        durations = np.maximum(dist, 0.5) / 5.0  # 5 m/s guess; only the ratios matter here
        durations = optimize_ratios(points, durations, track.closed, cfg.opt_iters)
        aligned = align_gates(points, is_gate, durations, track.closed, np.asarray(track.normal, float),
                              cfg.max_incidence_deg)
        if len(aligned[0]) > len(points):
            points, is_gate, durations = aligned
            durations = optimize_ratios(points, durations, track.closed, cfg.opt_iters)
        if cfg.refine_iters:
            durations = refine_lap_time(params, points, durations, track.closed, yaw, cfg)
        for _ in range(cfg.lift_rounds):
            lifted = lift_dips(points, is_gate, durations, track.closed, cfg.z_min)
            if len(lifted[0]) == len(points):
                break
            points, is_gate, durations = lifted
    durations = durations * time_scale(params, points, durations, track.closed, yaw, cfg)
    coef = solve_coefficients(points, durations, track.closed)
    t, der, fs = _flat_sample(params, coef, durations, cfg.sample_dt, yaw)
    states = np.concatenate([der[0], fs.quat, der[1], fs.ang_vel], axis=1)
    # Hold the mean of the flat thrust over each row interval, not its left value.
    mid = t[:-1] + 0.5 * np.diff(t)
    d_mid = evaluate(coef, durations, mid)
    z = np.zeros_like(mid)
    f_mid = flat_to_state(params, d_mid[2], d_mid[3], d_mid[4], z + yaw, z, z).thrust
    thrusts = np.concatenate([f_mid, f_mid[-1:]])
    crossing_t = np.concatenate([[0.0], np.cumsum(durations)])[:len(points)][is_gate]
    index = np.clip(np.searchsorted(t, crossing_t - 0.5 * (t[1] - t[0])), 0, len(t) - 1)
    plan = Plan(method="min-snap", times=t, states=states, thrusts=thrusts, lap_time=float(durations.sum()),
                closed=track.closed, gate_times=crossing_t, gate_index=index, gate_error=np.zeros(m),
                solver_status="ok", iterations=cfg.opt_iters,
                extras={"coef": coef, "durations": durations, "yaw": yaw, "points": points, "is_gate": is_gate,
                        "min_z": float(der[0][:, 2].min())})
    plan.gate_error = crossing_error(track, states[:, :3], index)
    plan.compute_time_s = time.perf_counter() - t0
    return plan
