"""Other URDF robots: CLIC on example-robot-data arms and on a non-parallelogram five-bar."""

from __future__ import annotations

import numpy as np
import pytest

import clic
from clic.model.validation import run_checks
from clic.scenarios.generic import generic_scenario
from clic.sim.run import run

ROBOTS = ["panda", "ur5", "double_pendulum", "z1", "five_bar_nonparallel", "five_bar_heavy"]


@pytest.mark.slow
@pytest.mark.parametrize("name", ROBOTS)
def test_clic_closed_loop_on_robot(name):
    sc = generic_scenario(name, duration=5.0)
    res = run(sc, "clic", 1000)
    m = res.metrics()
    print(f"\n{name}: n={res.q.shape[1]} T_e={res.T_e} theta~ {m['theta_rel_error_start']:.3f} -> "
          f"{m['theta_rel_error']:.3f}, max|e| last 1 s "
          f"{np.max(np.abs(res.e[res.t >= res.t[-1] - 1.0])):.4f}")
    for key in ("q", "dq", "u", "e", "theta_hat"):
        assert np.all(np.isfinite(res.series[key])), key
    assert np.max(np.abs(res.u)) < 1e3
    assert res.T_e is not None
    err = np.linalg.norm(res.theta_hat - res.theta_true, axis=1)
    k_e = int(np.searchsorted(res.t, res.T_e))
    assert err[-1] < err[k_e], "theta~ must decrease after T_e"
    # the designed excitation and the rate-set k_p (1/s): 3 s after T_e at most e^-3 is left
    # of the slowest mode, the other modes are faster; the tracking term adds its own drift
    assert err[-1] < 0.2 * err[0], (err[0], err[-1])


@pytest.mark.parametrize("name", ROBOTS)
def test_model_checks_pass(name):
    rows = run_checks(clic.load_robot(name), count=20)
    failed = [(r.quantity, r.reference, r.max_error) for r in rows if not r.passed]
    assert not failed


def test_nonparallel_five_bar_is_a_nonlinear_closure():
    robot = clic.load_robot("five_bar_nonparallel")
    S0 = robot.tangent_map([0.0, 0.0])
    S1 = robot.tangent_map([0.1, -0.1])
    assert np.max(np.abs(S1 - S0)) > 1e-2  # the tangent map varies with the posture
    b = robot.acceleration_bias([0.0, 0.0], [1.0, -0.5])
    assert np.max(np.abs(b)) > 1e-2  # and the acceleration bias is not zero


def test_unassemblable_posture_gets_a_clear_error():
    robot = clic.load_robot("five_bar_nonparallel")
    with pytest.raises(clic.AssemblyError, match="cannot be assembled"):
        robot.mass_matrix([2.5, -2.5])  # the distal links cannot reach each other
