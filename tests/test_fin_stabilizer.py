"""Fin-stabilizer case (chapters 4–5): data, readings, gains, sets, closed loops, figures."""

from __future__ import annotations

import numpy as np
import pytest

from cases.fin_stabilizer import (
    A_PRINTED,
    B_PRINTED,
    K_PRINTED,
    FinStabilizer,
    lqr_gain,
    wave_moment,
)
from robustsets.errors import InvalidInputError, UnstableSystemError

# --------------------------------------------------------------------------- data object


def test_printed_data_as_written_is_unstable():
    # SEED-NOTES item 1: A + B K with the printed numbers has eigenvalues ~0.86, 1.60
    ev = np.sort(np.abs(np.linalg.eigvals(A_PRINTED + B_PRINTED @ K_PRINTED)))
    np.testing.assert_allclose(ev, [0.8587, 1.5952], atol=1e-3)


@pytest.mark.parametrize("reading", ["a", "b"])
def test_each_reading_is_stable_and_shares_A_K(reading):
    c = FinStabilizer.from_dissertation(reading)
    assert max(abs(np.linalg.eigvals(c.A_K))) < 1
    # both readings give A_d - B_printed K_printed
    np.testing.assert_allclose(c.A_K, A_PRINTED - B_PRINTED @ K_PRINTED, atol=1e-15)
    assert c.reading == reading and c.gain == "printed"


def test_readings_differ_in_input_sign_and_gain_convention():
    a = FinStabilizer.from_dissertation("a")
    b = FinStabilizer.from_dissertation("b")
    np.testing.assert_array_equal(a.B, B_PRINTED)
    np.testing.assert_array_equal(b.B, -B_PRINTED)
    np.testing.assert_array_equal(a.K, -K_PRINTED)   # MATLAB u = -K x
    np.testing.assert_array_equal(b.K, K_PRINTED)    # u = K x as written
    # the angle of attack of the LQR input differs: c_x + K differs between readings
    x = np.array([0.0, 0.45])
    assert not np.isclose(a.alpha_e(x, a.K @ x)[0], b.alpha_e(x, b.K @ x)[0])


def test_default_is_reading_b_chapter_4():
    c = FinStabilizer.from_dissertation()
    assert (c.reading, c.gain, c.disturbance, c.rate_bound, c.N) == ("b", "printed", "ch4",
                                                                    None, 10)
    assert c.w_max == 0.2
    np.testing.assert_allclose(c.rf_over_U, 4.22 / (15 * 1852 / 3600), rtol=1e-12)
    np.testing.assert_allclose(c.rf_over_U, 0.5469, atol=1e-4)
    np.testing.assert_array_equal(c.x0, [0.0, 0.45])


def _riccati_by_iteration(A, B, Q, R, iters=20000):
    # independent check: value iteration of the Riccati difference equation
    P = Q.copy()
    for _ in range(iters):
        G = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        P = Q + A.T @ P @ (A - B @ G)
    return -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


@pytest.mark.parametrize("R, expected", [(10.0, [-0.492, -0.479]), (0.1, [-6.096, -3.639])])
def test_lqr_weights_do_not_reproduce_printed_gain(R, expected):
    c = FinStabilizer.from_dissertation("b", "lqr", lqr_R=R)
    np.testing.assert_allclose(c.K[0], expected, atol=2e-3)
    Kit = _riccati_by_iteration(c.A, c.B, np.diag([10.0, 2.0]), np.array([[R]]))
    np.testing.assert_allclose(c.K, Kit, atol=1e-8)
    # reading a: same numbers with the opposite sign (u = K x convention)
    a = FinStabilizer.from_dissertation("a", "lqr", lqr_R=R)
    np.testing.assert_allclose(a.K, -c.K, atol=1e-10)


def test_lqr_default_weights_are_the_stated_ones():
    c = FinStabilizer.from_dissertation("b", "lqr")
    np.testing.assert_array_equal(c.lqr_Q, np.diag([10.0, 2.0]))
    assert c.lqr_R == 10.0
    np.testing.assert_allclose(c.K, lqr_gain(c.A, c.B, np.diag([10.0, 2.0]), 10.0))


def test_disturbance_options():
    c4 = FinStabilizer.from_dissertation()
    np.testing.assert_allclose(np.sort(c4.W.vertices[:, 1]), [-0.019, 0.019])
    c5 = FinStabilizer.from_dissertation(disturbance="ch5", rate_bound=0.1)
    assert c5.w_max == 1.0 and c5.rate_bound == 0.1
    np.testing.assert_allclose(np.sort(c5.V.vertices[:, 0]), [-0.1, 0.1])
    cinf = FinStabilizer.from_dissertation(disturbance="ch5")
    # r_w = inf: V = W - W leaves w(k) free in W
    np.testing.assert_allclose(np.sort(cinf.V.vertices[:, 0]), [-2.0, 2.0])


@pytest.mark.parametrize("kwargs, match", [
    (dict(reading="c"), "reading"),
    (dict(gain="pole"), "gain"),
    (dict(disturbance="ch6"), "disturbance"),
    (dict(rate_bound=0.1), "rate_bound"),
    (dict(disturbance="ch5", rate_bound=-1.0), "rate_bound"),
    (dict(N=0), "N"),
])
def test_bad_options_raise(kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        FinStabilizer.from_dissertation(**kwargs)


def test_unstable_lqr_weights_are_impossible_but_bad_R_raises():
    with pytest.raises(InvalidInputError, match="R"):
        FinStabilizer.from_dissertation(gain="lqr", lqr_R=-1.0)
    assert issubclass(UnstableSystemError, Exception)


def test_omega_is_the_constraint_set_of_4_47_4_48():
    c = FinStabilizer.from_dissertation()
    rng = np.random.default_rng(1)
    pts = rng.uniform([-0.6, -1.0, -1.2], [0.6, 1.0, 1.2], size=(400, 3))
    inside = c.Omega.contains(pts)
    ae = pts[:, 0] + c.rf_over_U * pts[:, 2]
    expected = (np.abs(pts[:, 0]) <= 0.436) & (np.abs(ae) <= 0.41)
    np.testing.assert_array_equal(inside, expected)
    assert not c.Omega.is_bounded   # the roll angle is not constrained


def test_X_N_formula_against_sampled_tightening():
    c = FinStabilizer.from_dissertation()
    # independent: tightening by sampling the segment vertices of A_K^j W
    de = c.c_x + c.K[0]
    se = sum(0.2 * abs(de @ np.linalg.matrix_power(c.A_K, j) @ c.Bw[:, 0])
             for j in range(10))
    sm = sum(0.2 * abs(c.K[0] @ np.linalg.matrix_power(c.A_K, j) @ c.Bw[:, 0])
             for j in range(10))
    np.testing.assert_allclose(c.tightening(10), (se, sm), rtol=1e-12)
    XN = c.X_N()
    V = XN.vertices
    assert np.all(np.abs(V @ de) <= 0.41 - se + 1e-9)
    assert np.all(np.abs(V @ c.K[0]) <= 0.436 - sm + 1e-9)
    assert XN.is_bounded and XN.contains(np.zeros(2))


def test_wave_moment_is_the_7s_sinusoid():
    w = wave_moment(141)
    assert w.shape == (141, 1)
    np.testing.assert_allclose(np.max(np.abs(w)), 0.2, atol=1e-3)
    np.testing.assert_allclose(w[35, 0], 0.0, atol=1e-12)   # half a period at 3.5 s
    np.testing.assert_allclose(w[0:35, 0], -w[35:70, 0], atol=1e-12)
    np.testing.assert_allclose(w[0:70, 0], w[70:140, 0], atol=1e-12)  # period 7 s


def test_disturbance_sequences_stay_in_bounds():
    c = FinStabilizer.from_dissertation(disturbance="ch5", rate_bound=0.1)
    for kind in ("sinusoid", "random", "extreme"):
        w = c.disturbance_sequence(200, kind)
        assert w.shape == (200, 1) and np.all(np.abs(w) <= 1.0 + 1e-12)
    w = c.disturbance_sequence(200, "random")
    assert np.all(np.abs(np.diff(w[:, 0])) <= 0.1 + 1e-12)
    with pytest.raises(InvalidInputError, match="kind"):
        c.disturbance_sequence(3, "gust")


def test_F_K_inside_X_t_by_truncated_sum():
    # independent of rs.mrpi: the bounding box of sum_i A_K^i W is sum_i |A_K^i B_w| w_max
    c = FinStabilizer.from_dissertation()
    box = sum(np.abs(np.linalg.matrix_power(c.A_K, i) @ c.Bw[:, 0]) * 0.2 for i in range(300))
    assert box[0] < 0.02 and box[1] < 0.06
