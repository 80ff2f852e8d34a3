"""Exact discretisations, the impedance model and the reference generator."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import clic
from clic.control.filters import FirstOrder
from clic.control.impedance import ImpedanceModel, ReferenceGenerator
from tolerances import EXACT

ODE_RTOL = 1e-12  # solve_ivp reference accuracy


def _piecewise_linear(knots_t, knots_u):
    return lambda t: np.interp(t, knots_t, knots_u)


def test_foh_filter_is_exact_on_piecewise_linear_input(rng):
    a, dt = 1.7, 0.01
    tk = np.arange(101) * dt
    uk = rng.standard_normal(101)
    f = FirstOrder(a, dt, (1,))
    out = [0.0]
    for k in range(100):
        out.append(f.foh(uk[k:k + 1], uk[k + 1:k + 2])[0])
    u = _piecewise_linear(tk, uk)
    sol = solve_ivp(lambda t, x: -a * x + a * u(t), (0, 1.0), [0.0], t_eval=tk, rtol=ODE_RTOL,
                    atol=1e-14, max_step=dt / 4)
    np.testing.assert_allclose(out, sol.y[0], atol=1e-10)


def test_zoh_filter_is_exact_on_held_input(rng):
    a, dt = 3.0, 0.02
    uk = rng.standard_normal(50)
    f = FirstOrder(a, dt, (1,))
    x = 0.0
    for k in range(50):
        got = f.zoh(uk[k:k + 1])[0]
        x = np.exp(-a * dt) * x + (1 - np.exp(-a * dt)) * uk[k]  # closed form per interval
        assert abs(got - x) < EXACT


def test_reference_generator_is_exact_for_linear_xi(rng):
    imp = ImpedanceModel(1.0, 10.0, 30.0, n=2)
    dt = 0.005
    gen = ReferenceGenerator(imp, dt)
    tk = np.arange(201) * dt
    xik = rng.standard_normal((201, 2))
    gen.reset([0.1, -0.2], [0.0, 0.3], xik[0])
    traj = [gen.state.copy()]
    for k in range(200):
        gen.advance(xik[k + 1])
        traj.append(gen.state.copy())
    xi = lambda t: np.array([np.interp(t, tk, xik[:, i]) for i in range(2)])  # noqa: E731
    A = imp.A
    sol = solve_ivp(lambda t, s: A @ s + np.concatenate([np.zeros(2), xi(t)]), (0, 1.0),
                    traj[0], t_eval=tk, rtol=ODE_RTOL, atol=1e-14, max_step=dt / 4)
    np.testing.assert_allclose(np.array(traj), sol.y.T, atol=1e-10)


def test_impedance_validation_and_factorisation():
    case1 = ImpedanceModel(1.0, 10.0, 21.0, n=2)
    l1, l2 = case1.factorisation()
    np.testing.assert_allclose(l1, [3, 3], atol=EXACT)
    np.testing.assert_allclose(l2, [7, 7], atol=EXACT)
    with pytest.raises(clic.FactorisationError, match="no real factorisation"):
        ImpedanceModel(1.0, 10.0, 30.0, n=2).factorisation()
    with pytest.raises(clic.InvalidGainError, match="positive definite"):
        ImpedanceModel(1.0, -1.0, 30.0, n=2)
    with pytest.raises(clic.InvalidGainError, match="diagonal"):
        ImpedanceModel(np.array([[1.0, 0.1], [0.1, 1.0]]), 10.0, 30.0, n=2)
    with pytest.raises(clic.ShapeError):
        ImpedanceModel([1.0, 1.0, 1.0], 10.0, 30.0, n=2)
    with pytest.raises(clic.InvalidGainError):
        ImpedanceModel(1.0, np.nan, 30.0, n=2)


def test_impedance_error_is_zero_on_the_target_dynamics(rng):
    imp = ImpedanceModel([1.0, 2.0], [10.0, 5.0], [21.0, 8.0])
    q, dq, qd, dqd, ddqd, tau = rng.standard_normal((6, 2))
    ddq = ddqd + (imp.bd * (dqd - dq) + imp.kd * (qd - q) + tau) / imp.md  # Eq. (4)
    np.testing.assert_allclose(imp.error(q, dq, ddq, qd, dqd, ddqd, tau), 0.0, atol=EXACT)
