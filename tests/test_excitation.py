"""Sliding-window integrals Q, N and the choice of T_e."""

from __future__ import annotations

import numpy as np
import pytest

from clic.control.excitation import Excitation, SlidingWindow
from tolerances import EXACT


def _brute(Ws, ys, dt, m, k):
    """Trapezoid of W^T W and W^T y over samples max(0, k - m) .. k."""
    lo = max(0, k - m)
    Q = sum(Ws[j].T @ Ws[j] for j in range(lo, k + 1)) - 0.5 * (Ws[lo].T @ Ws[lo] + Ws[k].T @ Ws[k])
    N = sum(Ws[j].T @ ys[j] for j in range(lo, k + 1)) - 0.5 * (Ws[lo].T @ ys[lo] + Ws[k].T @ ys[k])
    return dt * Q, dt * N


def test_window_integrals_equal_brute_force(rng):
    n, p, dt, tau_d = 2, 5, 0.01, 0.25
    win = SlidingWindow(n, p, dt, tau_d)
    Ws = rng.standard_normal((400, n, p))
    ys = rng.standard_normal((400, n))
    for k in range(400):
        win.push(Ws[k], ys[k])
        Q, N = _brute(Ws, ys, dt, win.m, k)
        np.testing.assert_allclose(win.Q, Q, atol=EXACT)
        np.testing.assert_allclose(win.N, N, atol=EXACT)
        assert win.full == (k >= win.m)


def test_window_is_the_integral_of_a_smooth_signal():
    """Q -> int_{t-tau}^{t} w^2 for W = w(t) = sin t (trapezoid error ~ dt^2)."""
    dt, tau_d = 1e-3, 2.0
    win = SlidingWindow(1, 1, dt, tau_d)
    ts = np.arange(5001) * dt
    for t in ts:
        win.push(np.array([[np.sin(t)]]), np.array([np.sin(t)]))
    t = ts[-1]
    exact = 0.5 * tau_d - 0.25 * (np.sin(2 * t) - np.sin(2 * (t - tau_d)))
    assert abs(win.Q[0, 0] - exact) < 1e-6


def _signal(t):
    # rank one before t = 1 s, full rank afterwards
    return np.array([[1.0, 0.0 if t < 1.0 else np.sin(5 * t)]])


def test_first_rule_freezes_at_the_first_exciting_full_window():
    dt = 0.01
    ex = Excitation(1, 2, dt, tau_d=0.5, rho=0.05, rule="first")
    Q_at = None
    for k in range(400):
        t = k * dt
        ex.push(t, _signal(t), np.zeros(1))
        if ex.T_e is not None and Q_at is None:
            Q_at = ex.window.Q.copy()
    assert ex.T_e is not None and ex.T_e > 1.0
    assert np.linalg.eigvalsh(Q_at)[0] >= 0.05
    np.testing.assert_allclose(ex.Q_e, Q_at, atol=0)  # frozen
    theta = np.array([0.3, -0.2])
    np.testing.assert_allclose(ex.prediction_error(theta), ex.N_e - ex.Q_e @ theta, atol=EXACT)


def test_max_rule_keeps_the_most_exciting_window():
    dt = 0.01
    ex = Excitation(1, 2, dt, tau_d=0.5, rho=0.01, rule="max", stride=1)
    best = 0.0
    for k in range(400):
        t = k * dt
        W = _signal(t) * (1.0 + t)  # excitation grows over time
        ex.push(t, W, np.zeros(1))
        if ex.window.full:
            best = max(best, np.linalg.eigvalsh(ex.window.Q)[0])
    assert ex.lambda_e == pytest.approx(best)
    assert ex.T_e > 3.0


def test_no_excitation_means_no_prediction_error():
    ex = Excitation(1, 2, 0.01, tau_d=0.5, rho=0.05)
    for k in range(200):
        ex.push(k * 0.01, np.array([[1.0, 0.0]]), np.zeros(1))  # rank-deficient forever
    assert ex.T_e is None
    np.testing.assert_allclose(ex.prediction_error(np.ones(2)), 0.0)
