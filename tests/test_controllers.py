"""Controllers: the interaction term, the baselines' reconstructions, closed-loop behaviour."""

from __future__ import annotations

import numpy as np
import pytest

import clic
from clic.control.clic import beta
from clic.model.paper import PAPER_THETA
from clic.scenarios.paper import paper_case
from clic.sim.controllers import make_controller
from clic.sim.run import run


def test_beta_is_continuous_across_zero():
    tau_e = np.array([0.7, -1.3])
    d = np.array([1.0, 0.4])
    d /= d @ tau_e  # e2 = s * d gives e2^T tau_e = s
    for s in (-1e-9, -1e-12, 0.0, 1e-12, 1e-9):
        np.testing.assert_allclose(beta(s * d, tau_e, 0.01), tau_e, atol=1e-6)
    vals = [beta(s * d, tau_e, 0.01) for s in np.linspace(-0.05, 0.05, 2001)]
    jumps = np.max(np.abs(np.diff(vals, axis=0)))
    assert jumps < 0.01  # no jump: the largest step is the tanh slope times the grid step


def test_beta_encourages_and_suppresses():
    tau_e = np.array([2.0, 1.0])
    np.testing.assert_allclose(beta(np.array([1.0, 1.0]), tau_e, 0.01), 0.0, atol=1e-12)
    np.testing.assert_allclose(beta(np.array([-1.0, -1.0]), tau_e, 0.01), tau_e)


def test_adaptive_refuses_case_2():
    sc = paper_case(2)
    robot = sc.load_robot()
    with pytest.raises(clic.FactorisationError, match="no real factorisation"):
        make_controller("adaptive", sc, robot, 1e-3)


def test_unknown_controller_lists_the_known_ones():
    sc = paper_case(1)
    with pytest.raises(clic.UnknownNameError, match="clic, clic_no_beta"):
        make_controller("pid", sc, sc.load_robot(), 1e-3)


def _exact(sc):
    sc.theta_hat0 = PAPER_THETA.copy()
    return sc


def test_sliding_mode_on_the_ideal_manifold_gives_the_target_impedance():
    """With the exact model, no switching and r(0) = 0, r stays 0 and e -> 0 with the rate."""
    errs = []
    for rate in (1000, 4000):
        res = run(_exact(paper_case(2)), "smc", rate, duration=1.0, bound=0.0, delta0=0.0)
        r = res.series["r"]
        assert np.max(np.abs(r)) < 5e-2 * 1000 / rate
        errs.append(np.max(np.abs(res.e)))
    assert errs[1] < errs[0] / 3  # the sample-and-hold error shrinks ~ linearly with dt


def test_computed_torque_reaches_the_target_impedance():
    res = run(paper_case(1), "ct", 4000, duration=1.0)
    emax = np.max(np.abs(res.e), axis=1)
    assert np.max(emax[res.t > 0.2]) < 0.02


@pytest.mark.slow
def test_clic_finds_te_and_learns():
    res = run(paper_case(1), "clic", 1000, duration=6.0)
    assert np.all(np.isfinite(res.u)) and np.max(np.abs(res.u)) < 100.0
    assert res.T_e is not None and 4.0 <= res.T_e < 6.0
    err = np.linalg.norm(res.theta_hat - res.theta_true, axis=1)
    k_e = int(np.searchsorted(res.t, res.T_e))
    assert err[-1] < 0.8 * err[k_e]
    lam = res.series["lambda_min"]
    assert lam[k_e] >= 0.01  # rho: the window that fixed T_e was exciting enough


def test_theta_hat_can_be_set_on_both_backends_alike():
    """Setting the estimate works on the Python and on the compiled CLIC, with the same effect."""
    from clic.scenarios.paper import paper_case
    from clic.sim.controllers import make_controller

    sc = paper_case(1)
    torques = []
    for backend in ("python", "native"):
        ctrl = make_controller("clic", sc, sc.load_robot(), 1e-3, backend)
        q, dq, tau = np.array([0.1, 0.2]), np.array([0.3, -0.1]), np.array([0.5, 0.2])
        ctrl.reset(0.0, q, dq, tau)
        ctrl.theta_hat = np.array([1.0, 0.6, 1.7, 0.6, 0.6])
        np.testing.assert_array_equal(ctrl.theta_hat, [1.0, 0.6, 1.7, 0.6, 0.6])
        torques.append(ctrl.step(0.001, q, dq, tau))
    np.testing.assert_allclose(torques[0], torques[1], rtol=1e-12, atol=1e-12)
