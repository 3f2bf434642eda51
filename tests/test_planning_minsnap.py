"""Min-snap spline and differential flatness."""

import numpy as np

from droneracing.baselines import minsnap as ms
from droneracing.baselines.flatness import flat_to_state, rot_to_quat
from droneracing.core.dynamics import allocation_matrix, paper_quad
from droneracing.core.track import make_track

POINTS = np.array([[0.0, 0, 2], [6, 2, 3], [8, 9, 2], [1, 10, 4], [-4, 5, 2.5]])
DUR = np.array([1.2, 1.5, 1.0, 1.4, 1.3])


def test_closed_spline_interpolates_and_is_c4_periodic():
    coef = ms.solve_coefficients(POINTS, DUR, closed=True)
    ends = np.cumsum(DUR)
    starts = ends - DUR
    left = ms.evaluate(coef, DUR, ends - 1e-12)  # end of segment i
    right = ms.evaluate(coef, DUR, np.r_[starts[1:], 0.0])  # start of segment i + 1 (periodic)
    np.testing.assert_allclose(ms.evaluate(coef, DUR, starts, order=0)[0], POINTS, atol=1e-9)
    for r in range(5):  # position .. snap continuous, including across the lap seam
        np.testing.assert_allclose(left[r], right[r], atol=1e-6 * 10 ** r, err_msg=f"derivative {r}")


def test_open_spline_starts_at_rest():
    coef = ms.solve_coefficients(POINTS, DUR[:-1], closed=False)
    d = ms.evaluate(coef, DUR[:-1], np.array([0.0]))
    np.testing.assert_allclose(d[1:4, 0], 0.0, atol=1e-9)


def test_ratio_optimization_lowers_snap_cost():
    before = ms.snap_cost(ms.solve_coefficients(POINTS, DUR, True), DUR)
    d = ms.optimize_ratios(POINTS, DUR, True, 30)
    assert abs(d.sum() - DUR.sum()) < 1e-9
    assert ms.snap_cost(ms.solve_coefficients(POINTS, d, True), d) < before


def test_time_scaled_plan_respects_rotor_bounds():
    params = paper_quad(3.3)
    track = make_track(POINTS, yaw=0.0, size=1.6)
    plan = ms.plan_min_snap(track, params, ms.MinSnapConfig(opt_iters=10, refine_iters=0))
    assert np.max(plan.gate_error) < 2e-2  # exact at the knots; linear interpolation of 2 ms rows
    assert plan.thrusts.max() <= float(params.thrust_max) + 1e-6 and plan.thrusts.min() >= -1e-6
    # The bisection makes the bounds tight: 2% faster must violate them.
    d = plan.extras["durations"] * 0.98
    knots = plan.extras["points"]  # the gates, plus knots that align crossings with the gate normals
    assert not ms.is_feasible(params, ms.solve_coefficients(knots, d, True), d, plan.extras["yaw"], ms.MinSnapConfig())


def test_flatness_matches_finite_differences():
    params = paper_quad(4.0)
    coef = ms.solve_coefficients(POINTS, DUR, True)
    h = 1e-4
    t = np.linspace(0.2, 5.5, 40)
    ts = np.concatenate([t - h, t, t + h])
    der = ms.evaluate(coef, DUR, ts)
    yaw, yaw_rate, yaw_acc = 0.3 * np.sin(ts), 0.3 * np.cos(ts), -0.3 * np.sin(ts)
    fs = flat_to_state(params, der[2], der[3], der[4], yaw, yaw_rate, yaw_acc)
    q = fs.quat.reshape(3, len(t), 4)
    q = q * np.sign(np.sum(q * q[1], axis=-1, keepdims=True))
    q_dot = (q[2] - q[0]) / (2 * h)
    w = q[1]  # omega_B = 2 * conj(q) * q_dot, vector part
    omega = 2 * np.stack([w[:, 0] * q_dot[:, 1] - w[:, 1] * q_dot[:, 0] - w[:, 2] * q_dot[:, 3] + w[:, 3] * q_dot[:, 2],
                          w[:, 0] * q_dot[:, 2] + w[:, 1] * q_dot[:, 3] - w[:, 2] * q_dot[:, 0] - w[:, 3] * q_dot[:, 1],
                          w[:, 0] * q_dot[:, 3] - w[:, 1] * q_dot[:, 2] + w[:, 2] * q_dot[:, 1]
                          - w[:, 3] * q_dot[:, 0]], -1)
    ang_vel = fs.ang_vel.reshape(3, len(t), 3)
    np.testing.assert_allclose(ang_vel[1], omega, atol=1e-5)
    np.testing.assert_allclose(fs.ang_acc.reshape(3, len(t), 3)[1], (ang_vel[2] - ang_vel[0]) / (2 * h), atol=1e-4)
    # Thrust direction and magnitude reproduce the acceleration: R e_z c - g = p''.
    rot_z = 2 * np.stack([w[:, 1] * w[:, 3] + w[:, 0] * w[:, 2], w[:, 2] * w[:, 3] - w[:, 0] * w[:, 1],
                          0.5 - w[:, 1] ** 2 - w[:, 2] ** 2], -1)
    c = fs.thrust.reshape(3, len(t), 4)[1].sum(1) / float(params.mass)
    np.testing.assert_allclose(rot_z * c[:, None] - [0, 0, 9.81], der[2][len(t):2 * len(t)], atol=1e-6)


def test_rot_to_quat_roundtrip():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= np.sign(q[:, :1])
    w, x, y, z = q.T
    rot = np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                    np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                    np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)
    np.testing.assert_allclose(rot_to_quat(rot), q, atol=1e-12)
    assert np.asarray(allocation_matrix(paper_quad())).shape == (4, 4)


def test_lift_dips_keeps_the_spline_above_ground():
    # Low gates (0.8 m) between high ones: the closed spline undershoots to z = -1.07 m.
    pts = np.array([[0.0, 0, 0.8], [6, 0, 5], [12, 0, 0.8], [12, 8, 5], [0, 8, 0.8]])
    d, grid = np.ones(5), np.linspace(0, 5, 2000)
    assert ms.evaluate(ms.solve_coefficients(pts, d, True), d, grid, 0)[0][:, 2].min() < 0.0
    p2, is_gate, d2 = ms.lift_dips(pts, np.ones(5, bool), d, True, z_min=0.5)
    assert len(p2) == 6 and is_gate.sum() == 5 and not is_gate[-1] and abs(d2.sum() - 5.0) < 1e-12
    np.testing.assert_allclose(p2[is_gate], pts)  # the gates stay knots, in order
    assert ms.evaluate(ms.solve_coefficients(p2, d2, True), d2, grid, 0)[0][:, 2].min() >= 0.5


def test_gates_are_crossed_along_their_normal():
    # Gate 3 turned round: through the centres alone the spline would fly it backwards.
    track = make_track(POINTS, yaw=[0.3, 1.2, 2.5 - np.pi, -2.6, -1.2], size=1.6)
    d = ms.optimize_ratios(POINTS, DUR, True, 10)
    v = ms.evaluate(ms.solve_coefficients(POINTS, d, True), d, np.r_[0.0, np.cumsum(d)[:-1]], order=1)[1]
    assert v[2] @ np.asarray(track.normal[2]) < 0
    plan = ms.plan_min_snap(track, paper_quad(3.3), ms.MinSnapConfig(opt_iters=10, refine_iters=0))
    assert len(plan.extras["points"]) == 7  # a knot 1 m before and one after gate 3
    v = plan.states[plan.gate_index, 7:10]
    cos = np.einsum("gi,gi->g", np.asarray(track.normal), v) / np.linalg.norm(v, axis=1)
    assert np.all(cos >= 0.5)  # every gate within 60 deg of its normal
