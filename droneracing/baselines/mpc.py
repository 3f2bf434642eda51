"""Nonlinear model predictive control (MPC) that tracks a reference trajectory, flown through the judge.

Every control period the controller solves, from the measured state x0 and with the reference
read at the flight's clock time t (:func:`droneracing.baselines.se3.sample`: clamped at the ends
of a finite reference, the lap repeated for a periodic one)::

    min  sum_{k=1..N} w_k (x_k - r_x(t + k dt))^T Q (x_k - r_x(t + k dt))
         + sum_{k=0..N-1} R |u_k - r_u(t + k dt)|^2
    s.t. x_{k+1} = F(x_k, u_k, dt),   thrust_min <= u_k <= thrust_max (per rotor),

with F the step of the CasADi twin of the simulator (:func:`droneracing.baselines.casadi_model.model_step_sx`)
for the controller's own ``model`` quadrotor, Q = diag(pos, quat, vel, body rates) weights,
w_k = 1 but w_N = ``MPCConfig.terminal``, and the reference's quaternions flipped to the sign nearest
the state's (q and -q are one attitude), which makes the attitude term |q - q_ref|^2 ~ angle^2 / 4.
The states x_1..x_N and inputs u_0..u_{N-1} are the decision variables (multiple shooting; x_0 is the
measurement), warm started from the previous solution shifted by one control period. The first input
u_0 is sent as a normalized command with the MODEL's rotor bounds (``thrust_to_action(model, u_0)``,
as a flight controller would); the flown quadrotor (``world``) maps it with its own bounds, so the two
may differ (model mismatch).

The model may have the simulator's linear drag (``MPCConfig.drag``: the acceleration includes
-R diag(drag) R^T v) and first-order motor lag (``MPCConfig.motor_lag``): then the state is
x = [pos, quat, vel, body rates, f] (17,) with f the produced rotor thrusts, df/dt = (u - f) / motor_tau,
x_0 holds the measured produced thrusts (``EnvState.quad.thrust``), u is the commanded thrust, and the
reference's rotor thrusts r_u remain the reference of u only (Q weighs no f: the cost is the lag-free
one; weighing f - r_u too changed the RMS error of the five-gate test lap by 0.03 mm). With a
command latency of L control periods (``EnvConfig.latency``) and ``MPCConfig.delay_compensation``, x_0
is the measurement predicted L periods ahead with the model and the L commands already sent, and the
reference is read from t + L ctrl_dt on: u_0 acts then.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
import types
from collections import deque
from pathlib import Path

import casadi as ca
import jax
import jax.numpy as jnp
import numpy as np

from droneracing.baselines.casadi_model import model_step_sx
from droneracing.baselines.se3 import Reference, reference_from_plan, sample
from droneracing.baselines.tracking import lead_in
from droneracing.baselines.trajectory import Plan
from droneracing.core.dynamics import QuadParams, SimConfig, to_vector
from droneracing.core.env import CRASHES, EnvConfig, make_env, make_params, thrust_to_action
from droneracing.core.files import read_trajectory_csv
from droneracing.core.track import Track
from droneracing.evaluation.rollout import Rollout, _cut


@dataclasses.dataclass(frozen=True)
class MPCConfig:
    """Settings of the tracking MPC."""

    horizon: int = 20
    """N, the number of shooting intervals in the horizon."""
    dt: float = 0.02
    """Length (s) of one shooting interval: by default the control period (EnvConfig.sim.ctrl_dt), so
    that u_0 is held as long as it is in the model; the horizon is N dt = 0.4 s. The MPC is solved
    every control period whatever ``dt``; the warm start is the previous solution read one control
    period later."""
    num_substeps: int = 1
    """RK4 steps per shooting interval in the controller's model."""
    w_pos: float = 1000.0
    """Weight on the squared position error (per m^2)."""
    w_quat: float = 20.0
    """Weight on the squared quaternion error |q - q_ref|^2 (about angle^2 / 4 for small angles)."""
    w_vel: float = 10.0
    """Weight on the squared velocity error (per (m/s)^2)."""
    w_rate: float = 0.1
    """Weight on the squared body-rate error (per (rad/s)^2)."""
    w_thrust: float = 0.1
    """Weight on the squared deviation of each rotor thrust from the reference's (per N^2)."""
    terminal: float = 5.0
    """Factor on the state weights at the horizon's last node."""
    solver: str = "ipopt"
    """'ipopt': CasADi's interface to IPOPT (MUMPS); 'sqp': CasADi's ``sqpmethod`` with the ``qrqp``
    active-set QP solver."""
    max_iter: int = 30
    """Iteration limit of one solve; the last iterate is used if it is reached."""
    tol: float = 1e-4
    """Convergence tolerance of one solve (IPOPT's ``tol``; the SQP's primal and dual tolerances)."""
    motor_lag: bool | None = None
    """Model first-order motor lag with the model quadrotor's ``motor_tau``: the produced rotor thrusts
    join the state (measured at every solve) and u is their command. None: as the flown simulator
    (``env_cfg.sim.motor_lag`` in :func:`fly_mpc`, :meth:`resolved`); a controller built with None
    leaves it out."""
    drag: bool | None = None
    """Model the linear drag ``-R diag(drag) R^T v`` with the model quadrotor's ``drag``. None: as the
    flown simulator (``env_cfg.sim.drag``), like ``motor_lag``."""
    delay_compensation: bool = True
    """With a command latency of L > 0 control periods, solve from the state predicted L periods ahead
    with the model and the L commands already sent (the first L taken as the model's hover thrust, as
    the environment's delay line starts); False: solve from the measured state."""

    def resolved(self, sim: SimConfig) -> MPCConfig:
        """This configuration with ``motor_lag`` and ``drag`` of None replaced by the simulator's ``sim``."""
        return dataclasses.replace(self, motor_lag=sim.motor_lag if self.motor_lag is None else self.motor_lag,
                                   drag=sim.drag if self.drag is None else self.drag)


def reference_from_arrays(t: np.ndarray, states: np.ndarray, thrusts: np.ndarray, params: QuadParams,
                          period: float = 0.0, loop_start: float = 0.0) -> Reference:
    """A :class:`droneracing.baselines.se3.Reference` from times (T,), states (T, 13) [pos, quat (w, x, y, z),
    vel, body rates] and rotor thrusts (T, 4) in newtons, held from each row to the next.

    Time is shifted so that the first row is t = 0, the flight's start. ``period`` > 0: the part from
    ``loop_start`` (s after the first row) to the end is a lap that repeats; 0: a finite reference,
    clamped at its end. ``params`` (the quadrotor it was made for) gives the reference's acceleration.
    """
    t = np.asarray(t, float)
    if t.ndim != 1 or len(t) < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("reference times must be a strictly increasing (T,) array with T >= 2")
    states, thrusts = np.asarray(states, float), np.asarray(thrusts, float)
    if states.shape != (len(t), 13) or thrusts.shape != (len(t), 4):
        raise ValueError(f"reference states must be (T, 13) and thrusts (T, 4) for T = {len(t)}, got "
                         f"{states.shape} and {thrusts.shape}")
    like_plan = types.SimpleNamespace(times=t - t[0], states=states, thrusts=thrusts, closed=period > 0,
                                      loop_start=loop_start if period > 0 else 0.0)
    ref = reference_from_plan(like_plan, params)
    if period > 0 and not math.isclose(float(ref.period), period, rel_tol=1e-3, abs_tol=1e-3):
        raise ValueError(f"period {period} s is not the time from loop_start to the end, {float(ref.period):.4f} s")
    return ref


def reference_from_csv(path: str | Path, params: QuadParams) -> Reference:
    """The finite reference of a ``trajectory.csv`` (:func:`droneracing.core.files.write_trajectory_csv`)."""
    cols = read_trajectory_csv(path)
    names = ["px", "py", "pz", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz"]
    return reference_from_arrays(cols["t"], np.stack([cols[n] for n in names], axis=1),
                                 np.stack([cols[f"f{i}"] for i in range(1, 5)], axis=1), params)


def reference_for_plan(plan: Plan, track: Track, params: QuadParams) -> Reference:
    """The reference of a plan flown from the track's start at rest: a closed plan gets the lead-in of
    :func:`droneracing.baselines.tracking.lead_in` (within ``params``' rotor bounds, the quadrotor it
    was planned for) and its lap repeats; an open plan already starts there."""
    return reference_from_plan(lead_in(plan, track, params), params)


_sample_many = jax.jit(jax.vmap(sample, in_axes=(None, 0)))
"""The reference at each of several times (:func:`droneracing.baselines.se3.sample`)."""


def _align_quats(q: np.ndarray, q0: np.ndarray) -> np.ndarray:
    """Quaternions (K, 4) with signs flipped so that each is nearest the one before it, the first nearest q0."""
    q = q.copy()
    prev = q0
    for k in range(len(q)):
        if q[k] @ prev < 0:
            q[k] = -q[k]
        prev = q[k]
    return q


class MPCController:
    """The tracking MPC for one reference and one model quadrotor; call it every control period.

    ``controller(t, x, thrust)`` returns the commanded rotor thrusts u_0 (4,) in newtons for the state
    ``x`` (13,) at time ``t`` (s since the start); ``thrust`` (4,) N, the produced rotor thrusts, is
    needed when the model has motor lag. ``latency``: the command latency in control periods, which
    :attr:`MPCConfig.delay_compensation` compensates. ``motor_lag`` and ``drag`` of None in ``mpc`` are
    read as off (:meth:`MPCConfig.resolved` sets them from a simulator). Solve times (s) and the solver's
    success of every call are kept in ``solve_times`` and ``successes``; :meth:`reset` clears them, the
    warm start and the commands sent.
    """

    def __init__(self, reference: Reference, model: QuadParams, mpc: MPCConfig = MPCConfig(),
                 ctrl_dt: float = 0.02, latency: int = 0):
        if mpc.horizon < 1 or mpc.dt <= 0 or mpc.num_substeps < 1:
            raise ValueError(f"MPC horizon, dt and num_substeps must be positive, got {mpc}")
        if mpc.solver not in ("ipopt", "sqp"):
            raise ValueError(f"MPCConfig.solver must be 'ipopt' or 'sqp', got {mpc.solver!r}")
        if latency < 0:
            raise ValueError(f"latency must be >= 0 control periods, got {latency}")
        self.reference, self.model, self.cfg, self.ctrl_dt = reference, model, mpc, float(ctrl_dt)
        self.motor_lag, self.drag = bool(mpc.motor_lag), bool(mpc.drag)
        self.latency = int(latency)
        self.predicts = self.latency > 0 and mpc.delay_compensation
        """Whether each solve starts from the state predicted ``latency`` periods ahead."""
        self.nx = 17 if self.motor_lag else 13
        """Size of the model's state: [pos, quat, vel, body rates] and, with motor lag, the rotor thrusts."""
        n = mpc.horizon
        self._offsets = jnp.asarray(np.arange(n + 1) * mpc.dt, jnp.float32)
        self._step = model_step_sx(model, mpc.num_substeps, self.motor_lag, self.drag)
        self._solver, self._lbx, self._ubx = self._build(n)
        self.reset()

    def _build(self, n: int):
        mpc, model, nx = self.cfg, self.model, self.nx
        step = self._step.map(n)
        x0, xr, ur = ca.MX.sym("x0", nx), ca.MX.sym("xr", 13, n), ca.MX.sym("ur", 4, n)
        X, U = ca.MX.sym("X", nx, n), ca.MX.sym("U", 4, n)
        q = np.r_[[mpc.w_pos] * 3, [mpc.w_quat] * 4, [mpc.w_vel] * 3, [mpc.w_rate] * 3]
        node = np.ones(n)
        node[-1] = mpc.terminal
        weights = ca.DM(q[:, None] * node[None, :])
        e, d = X[:13, :] - xr, U - ur  # the produced thrusts of a lagged model are not weighed
        cost = ca.sum1(ca.sum2(weights * e * e)) + mpc.w_thrust * ca.sumsqr(d)
        starts = ca.horzcat(x0, X[:, :n - 1])
        g = ca.vec(step(starts, U, mpc.dt) - X)
        nlp = {"x": ca.vertcat(ca.vec(X), ca.vec(U)), "p": ca.vertcat(x0, ca.vec(xr), ca.vec(ur)), "f": cost, "g": g}
        if mpc.solver == "ipopt":
            opts = {"ipopt.linear_solver": "mumps", "ipopt.max_iter": mpc.max_iter, "ipopt.tol": mpc.tol,
                    "ipopt.acceptable_tol": 10 * mpc.tol, "ipopt.print_level": 0, "ipopt.sb": "yes",
                    "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-3, "print_time": False,
                    "expand": True}
            solver = ca.nlpsol("mpc", "ipopt", nlp, opts)
        else:
            quiet = {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False,
                     "max_iter": 100}
            opts = {"qpsol": "qrqp", "qpsol_options": quiet, "max_iter": mpc.max_iter, "tol_pr": mpc.tol,
                    "tol_du": mpc.tol, "print_header": False, "print_iteration": False, "print_status": False,
                    "print_time": False, "error_on_fail": False, "expand": True}
            solver = ca.nlpsol("mpc", "sqpmethod", nlp, opts)
        lbx = np.r_[np.full(nx * n, -np.inf), np.full(4 * n, float(model.thrust_min))]
        ubx = np.r_[np.full(nx * n, np.inf), np.full(4 * n, float(model.thrust_max))]
        return solver, lbx, ubx

    def reset(self) -> None:
        """Forget the warm start, the solve statistics and the commands sent (the delay line is taken as
        full of the model's hover thrust again)."""
        self._guess: tuple[np.ndarray, ...] | None = None  # the last solution: X (nx, N), U (4, N), lam_x, lam_g
        self.solve_times: list[float] = []
        self.successes: list[bool] = []
        hover = np.full(4, float(self.model.mass * self.model.gravity) / 4)
        self._sent = deque([hover] * self.latency, maxlen=max(self.latency, 1))  # oldest first

    def horizon_reference(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The reference states (13, N + 1) and thrusts (4, N + 1) at t + k dt, k = 0..N, quaternion
        signs nearest the state ``x``'s."""
        r = jax.device_get(_sample_many(self.reference, jnp.float32(t) + self._offsets))
        xs = np.concatenate([r.pos, r.quat, r.vel, r.ang_vel], axis=1).astype(float)
        xs[:, 3:7] = _align_quats(xs[:, 3:7], np.asarray(x[3:7], float))
        return xs.T, np.asarray(r.thrust, float).T

    def _warm_start(self, xr: np.ndarray, ur: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Initial guess (primal, duals) for the reference states ``xr`` (13, N + 1) and thrusts ``ur``
        (4, N + 1): the previous solution read one control period later (states interpolated, inputs and
        multipliers from the interval that time falls in, the last held), or the reference (its thrusts
        also those a lagged model produces) and no duals at the first call."""
        n, dt, nx = self.cfg.horizon, self.cfg.dt, self.nx
        if self._guess is None:
            states = np.concatenate([xr, ur]) if self.motor_lag else xr
            return np.r_[states[:, 1:].T.ravel(), ur[:, :n].T.ravel()], None
        X, U, lam_x, lam_g = self._guess  # X[:, j] is node j + 1, (j + 1) dt after the previous solve
        grid = np.arange(1, n + 1) * dt
        Xs = np.stack([np.interp(self.ctrl_dt + grid, grid, X[i]) for i in range(nx)])
        Xs[3:7] = _align_quats(Xs[3:7].T, xr[3:7, 1]).T
        idx = np.minimum(np.floor(np.arange(n) + self.ctrl_dt / dt + 1e-9).astype(int), n - 1)
        lx = lam_x[:nx * n].reshape(n, nx)[idx], lam_x[nx * n:].reshape(n, 4)[idx]
        lam = np.r_[lx[0].ravel(), lx[1].ravel(), lam_g.reshape(n, nx)[idx].ravel()]
        return np.r_[Xs.T.ravel(), U[:, idx].T.ravel()], lam

    def initial_state(self, x: np.ndarray, thrust: np.ndarray | None = None) -> np.ndarray:
        """The model state (nx,) a solve starts from: the measured ``x`` (13,) and, with motor lag, the
        produced rotor thrusts ``thrust`` (4,) N; with delay compensation, that state advanced
        ``latency`` control periods by the model under the commands already sent."""
        z = np.asarray(x, float)
        if self.motor_lag:
            if thrust is None:
                raise ValueError("a model with motor lag needs the produced rotor thrusts (thrust=...)")
            z = np.r_[z, np.asarray(thrust, float)]
        if self.predicts:
            for u in self._sent:
                z = np.asarray(self._step(z, u, self.ctrl_dt), float).ravel()
        return z

    def __call__(self, t: float, x: np.ndarray, thrust: np.ndarray | None = None) -> np.ndarray:
        """Commanded rotor thrusts u_0 (4,) N of the MPC solved at state ``x`` (13,) and time ``t`` (s);
        ``thrust`` (4,) N: the produced rotor thrusts, which a model with motor lag needs."""
        n = self.cfg.horizon
        x = self.initial_state(x, thrust)
        if self.predicts:
            t = t + self.latency * self.ctrl_dt  # u_0 acts then
        xr, ur = self.horizon_reference(t, x)
        w0, lam = self._warm_start(xr, ur)
        args = {"x0": w0, "p": np.r_[x, xr[:, 1:].T.ravel(), ur[:, :n].T.ravel()], "lbx": self._lbx,
                "ubx": self._ubx, "lbg": 0.0, "ubg": 0.0}
        if lam is not None:
            args["lam_x0"], args["lam_g0"] = lam[:len(w0)], lam[len(w0):]
        start = time.perf_counter()
        sol = self._solver(**args)
        self.solve_times.append(time.perf_counter() - start)
        self.successes.append(bool(self._solver.stats()["success"]))
        w = np.asarray(sol["x"], float).ravel()
        X, U = w[:self.nx * n].reshape(n, self.nx).T, w[self.nx * n:].reshape(n, 4).T
        self._guess = (X, U, np.asarray(sol["lam_x"], float).ravel(), np.asarray(sol["lam_g"], float).ravel())
        u = np.clip(U[:, 0], float(self.model.thrust_min), float(self.model.thrust_max))
        if self.latency:
            self._sent.append(u)  # drops the oldest: the one that acts now
        return u


@dataclasses.dataclass
class MPCFlight:
    """A flight of the tracking MPC through the judge and its tracking figures."""

    rollout: Rollout
    """The judge's record (:func:`droneracing.evaluation.rollout.summarize` takes it)."""
    error: np.ndarray
    """(N + 1,) m, distance from the reference's position at each row's time."""
    crash_kind: str
    """Why it crashed (an entry of :data:`droneracing.core.env.CRASHES`; "none": it did not)."""
    solve_times: np.ndarray
    """(S,) s, wall time of each MPC solve."""
    solver_failures: int
    """Solves that stopped without convergence (their last iterate was flown)."""

    def figures(self) -> dict:
        """Tracking figures: RMS and max position error (m), peak speed (m/s), lap times (s), crash and
        its kind, mean and max solve time (ms), solves and solver failures."""
        return {**tracking_figures(self.rollout, self.error), "crash_kind": self.crash_kind,
                "solve_ms_mean": 1e3 * float(np.mean(self.solve_times)) if len(self.solve_times) else None,
                "solve_ms_max": 1e3 * float(np.max(self.solve_times)) if len(self.solve_times) else None,
                "solves": int(len(self.solve_times)), "solver_failures": self.solver_failures}


def position_error(rollout: Rollout, reference: Reference) -> np.ndarray:
    """(N + 1,) m, distance of each rollout row's position from the reference's at the same time."""
    ref = _sample_many(reference, jnp.asarray(rollout.t, jnp.float32)).pos
    return np.linalg.norm(rollout.states[:, :3] - np.asarray(ref, float), axis=1)


def tracking_figures(rollout: Rollout, error: np.ndarray) -> dict:
    """RMS and max of the position ``error`` (m) (:func:`position_error`), peak speed (m/s), lap times (s)
    and crash of a rollout."""
    return {"rms_error_m": float(np.sqrt(np.mean(error ** 2))), "max_error_m": float(np.max(error)),
            "peak_speed_mps": float(np.linalg.norm(rollout.states[:, 7:10], axis=1).max()),
            "lap_times_s": [float(x) for x in rollout.lap_times], "crashed": bool(rollout.crashed)}


def default_max_time(reference: Reference, laps: int) -> float:
    """Flight time (s) allowed: ``laps`` laps and a half after the lead-in of a periodic reference, the
    reference's duration for a finite one, plus 2 s."""
    duration = (reference.pos.shape[0] - 1) * float(reference.dt)
    period = float(reference.period)
    return (float(reference.loop_start) + (laps + 0.5) * period if period > 0 else duration) + 2.0


@functools.lru_cache(maxsize=8)
def _env_functions(env_cfg: EnvConfig):
    """Jitted (reset(params) -> state, step(params, model, state, u) -> (state, thrust, info, x)) of the
    environment at rest at the start without truncation; ``step`` normalizes the rotor thrusts ``u`` with
    the model's bounds (a flight controller's command) and returns the rotor thrusts that command asks of
    the flown quadrotor (``StepInfo.command``: after the environment's latency)."""
    env = make_env(dataclasses.replace(env_cfg, init="start", max_steps=np.iinfo(np.int32).max))

    def reset(params):
        return env.reset(jax.random.PRNGKey(0), params)[0]

    def step(params, model, state, u):
        action = jnp.clip(thrust_to_action(model, u), -1.0, 1.0)
        nxt, _, _, _, _, info = env.step(jax.random.PRNGKey(0), params, state, action)
        return nxt, info.command, info, to_vector(nxt.quad)

    return jax.jit(reset), jax.jit(step)


def fly_mpc(reference: Reference, track: Track, world: QuadParams, model: QuadParams, laps: int = 4,
            env_cfg: EnvConfig = EnvConfig(), mpc: MPCConfig = MPCConfig(),
            max_time: float | None = None, known_latency: int | None = None) -> MPCFlight:
    """Fly ``reference`` with the tracking MPC (internal model ``model``) on the quadrotor ``world``.

    Steps the project's environment (``make_env``, from the track's start at rest) one control period at
    a time, solving the MPC at the flight's clock time and sending its first rotor thrusts as actions
    normalized with the model's rotor bounds. The MPC models motor lag and drag where ``mpc`` says so,
    as ``env_cfg.sim`` for None (:meth:`MPCConfig.resolved`); with lag it reads the produced rotor
    thrusts of the environment's state (``EnvState.quad.thrust``); it compensates ``known_latency``
    periods (default ``env_cfg.latency``: give the nominal one where the flown world's latency is an
    unknown error). Stops at a crash, at the course's end (open tracks),
    after ``laps`` timed laps (closed) or after ``max_time`` s (default :func:`default_max_time`); the
    record is cut as :func:`droneracing.evaluation.rollout.evaluate` cuts it. Near and past the end of a
    finite reference the horizon reads its clamped last state, which the MPC steers to.
    """
    if laps < 1:
        raise ValueError(f"laps must be at least 1, got {laps}")
    dt = env_cfg.sim.ctrl_dt
    max_time = default_max_time(reference, laps) if max_time is None else max_time
    reset, step = _env_functions(env_cfg)
    params = make_params(world, track)
    latency = env_cfg.latency if known_latency is None else known_latency
    controller = MPCController(reference, model, mpc.resolved(env_cfg.sim), dt, latency)
    state = reset(params)
    x = np.asarray(to_vector(state.quad), float)
    records = []
    for _ in range(max(1, int(math.ceil(max_time / dt - 1e-9)))):
        produced = np.asarray(state.quad.thrust, float) if controller.motor_lag else None
        u = controller(float(state.time), x, produced)
        nxt, thrust, info, x_next = step(params, model, state, jnp.asarray(u, jnp.float32))
        records.append(jax.device_get((state, thrust, info)))
        x = np.asarray(x_next, float)
        state = nxt
        _, _, info = records[-1]
        if info.crashed or info.finished or (track.closed and int(info.final_state.laps) >= laps):
            break
    states, thrusts, infos = jax.tree.map(lambda *xs: np.stack(xs), *records)
    rollout = _cut(params, states, thrusts, infos, laps, dt)  # the judge's cut, as evaluate's
    crashed = np.asarray(infos.crashed)
    kind = CRASHES[int(np.asarray(infos.crash_kind)[np.argmax(crashed)])] if crashed.any() else CRASHES[0]
    return MPCFlight(rollout=rollout, error=position_error(rollout, reference), crash_kind=kind,
                     solve_times=np.asarray(controller.solve_times),
                     solver_failures=int(len(controller.successes) - sum(controller.successes)))
