"""Designed excitation (clic.control.excitation_design), the phased and dithered motions, and the
rate rule of CLIC's composite term, on both backends."""

from __future__ import annotations

import numpy as np
import pytest

from clic.control.clic import CLICGains
from clic.control.excitation_design import (
    ExcitationLimits,
    design_excitation,
    filtered_regressor,
    information_matrix,
)
from clic.control.filters import FirstOrder
from clic.control.trajectory import Phased, Sum, SumOfSines, sample
from clic.errors import InvalidGainError, UnknownNameError
from clic.model.description import load_robot
from clic.native import available
from clic.scenarios.generic import designed_excitation, generic_scenario, home_posture
from clic.sim.backend import resolve
from clic.sim.run import run

# a designed motion is scaled to its limits on a grid 16x finer than the design's samples
LIMIT_TOL = 1e-9
# the same closed loop run by two implementations: rounding stays rounding
LOOP_TOL = 1e-8


def _dense(traj, period: float, points: int = 4000):
    return sample(traj, np.linspace(0.0, period, points, endpoint=False))


@pytest.mark.parametrize("name", ["double_pendulum", "five_bar_heavy"])
def test_design_stays_within_its_limits_and_beats_its_start(name: str) -> None:
    robot = load_robot(name)
    home = home_posture(robot)
    design = design_excitation(robot, home, evaluations=60, dynamics=resolve("auto").dynamics(robot))
    limits = ExcitationLimits.for_robot(robot, home)
    des = _dense(design.trajectory, design.period)
    # the limits hold on the 16x grid by construction, and nearly between its points
    assert np.all(np.abs(des.q - home) <= limits.amplitude * 1.01)
    assert np.all(np.abs(des.dq) <= limits.velocity * 1.01)
    assert np.all(np.abs(des.ddq) <= limits.acceleration * 1.01)
    assert design.lambda_min > design.initial_lambda_min > 0
    if robot.closures is not None:  # a margin from the folds of the workspace
        state = robot.create_state()
        worst = max(np.abs(state.tangent_map(q)).max() for q in des.q[::20])
        assert worst <= limits.max_transmission * 1.01


def test_design_is_reproducible_and_excites_more_than_the_generic_task() -> None:
    robot = load_robot("five_bar_nonparallel")
    home = home_posture(robot)
    dyn = resolve("auto").dynamics(robot)
    a = design_excitation(robot, home, evaluations=40, dynamics=dyn)
    b = design_excitation(robot, home, evaluations=40, dynamics=dyn)
    np.testing.assert_array_equal(a.trajectory.amplitude, b.trajectory.amplitude)
    assert a.evaluations == 40 and a.lambda_min == b.lambda_min
    task = generic_scenario("five_bar_nonparallel", excitation="none").trajectory
    # the task's Q over a window of the same length, for comparison
    assert a.lambda_min > 100 * np.linalg.eigvalsh(information_matrix(robot, task, a.period))[0]


def _filter_mismatch(robot, design, samples: int) -> float:
    """max |W theta - LP[tau]| over a period, tau = M ddq + C dq + g + F along the motion."""
    W = filtered_regressor(robot, design.trajectory, design.period, samples)
    t = np.arange(samples) * (design.period / samples)
    des = sample(design.trajectory, t)
    tau = np.array([robot.inverse_dynamics(q, dq, ddq) for q, dq, ddq in zip(*des, strict=True)])
    lp = FirstOrder(1.0, design.period / samples, (robot.n,))
    worst = 0.0
    for rep in range(3):
        for k in range(samples):
            if rep or k:
                lp.foh(tau[k - 1], tau[k])
            if rep == 2:
                worst = max(worst, float(np.max(np.abs(W[k] @ robot.theta - lp.x))))
    return worst / float(np.max(np.abs(tau)))


def test_filtered_regressor_predicts_the_filtered_torque() -> None:
    """W theta = LP[M ddq + C dq + g + F] along the periodic motion (Eq. (17), physics): the
    two sides are first-order-hold discretisations of different signals, so they agree up to
    a second-order discretisation error that falls 4x when the samples double."""
    robot = load_robot("double_pendulum")
    design = designed_excitation(robot)
    coarse, fine = _filter_mismatch(robot, design, 200), _filter_mismatch(robot, design, 400)
    assert fine < 2e-4 and 3.0 < coarse / fine < 5.0, (coarse, fine)


def test_phased_and_dithered_motions_are_smooth_with_exact_derivatives() -> None:
    a = SumOfSines(np.zeros(2), np.array([[0.3], [0.2]]), np.array([[1.0], [1.5]]), np.zeros((2, 1)))
    b = SumOfSines(np.ones(2), np.array([[0.1], [0.4]]), np.array([[2.0], [0.7]]), np.ones((2, 1)))
    for traj in (Phased(a, b, 1.0, 0.5), Sum(a, b)):
        t = np.linspace(0.0, 3.0, 30001)
        des = sample(traj, t)
        h = t[1] - t[0]
        # the third derivative jumps where the blend starts and ends (ddq has a kink there),
        # which a central difference does not resolve: those two instants are left out
        smooth = (np.abs(t - 1.0) > 2 * h) & (np.abs(t - 1.5) > 2 * h)
        smooth[[0, -1]] = False
        np.testing.assert_allclose(np.gradient(des.q, h, axis=0)[smooth], des.dq[smooth], atol=1e-5)
        np.testing.assert_allclose(np.gradient(des.dq, h, axis=0)[smooth], des.ddq[smooth], atol=1e-4)
        for edge in (1.0, 1.5):  # continuous through the blend's ends, to second order
            before, after = traj(edge - 1e-9), traj(edge + 1e-9)
            for a_, b_ in zip(before, after, strict=True):
                np.testing.assert_allclose(a_, b_, atol=1e-6)
        for k in (0, 7000, 10000, 12000, 15000, 29999):  # the scalar path agrees with the vector one
            one = traj(t[k])
            np.testing.assert_allclose(one.q, des.q[k], atol=1e-14)
            np.testing.assert_allclose(one.ddq, des.ddq[k], atol=1e-12)
    phased = Phased(a, b, 1.0, 0.5)
    np.testing.assert_allclose(phased(0.9).q, a(0.9).q, atol=0)
    np.testing.assert_allclose(phased(1.6).dq, b(1.6).dq, atol=0)


def test_rate_sets_the_slowest_mode_of_the_parameter_error() -> None:
    """With the tracking term off (e2 = 0), k_p = rate / (gamma lambda_min(Q_e)) makes the
    parameter error's slowest mode (Q_e's weakest eigenvector) decay at exactly ``rate``, and
    the faster ones at rate lambda_i / lambda_min, whatever the conditioning of Q_e."""
    from clic.control.clic import CLIC
    from clic.sim.controllers import make_controller

    sc = generic_scenario("double_pendulum")
    robot = sc.load_robot()
    ctrl = make_controller("clic", sc, robot, 1e-3, "python")
    assert isinstance(ctrl, CLIC) and ctrl.gains.rate == 1.0
    ctrl.reset(0.0, sc.q0, sc.dq0, np.zeros(robot.n))
    p = robot.base.rank
    rng = np.random.default_rng(0)
    V, _ = np.linalg.qr(rng.standard_normal((p, p)))
    lam = np.logspace(-6, 2, p)  # condition 1e8
    Q = V @ np.diag(lam) @ V.T
    theta = robot.theta
    ex = ctrl.excitation
    ex.T_e, ex.Q_e, ex.N_e, ex.lambda_e = 0.0, Q, Q @ theta, float(lam[0])
    start = V[:, 0] * 0.1 + V[:, 1] * 0.1  # error along the weakest two modes
    ctrl.theta_hat = theta + start
    for _ in range(1000):  # 1 s
        ctrl.theta_hat = ctrl._update(np.zeros(p))
    modes = V.T @ (ctrl.theta_hat - theta)
    h = 1e-3 * 1.0 / lam[0]  # dt gamma k_p with gamma k_p = rate / lambda_min
    expected = 0.1 * (1.0 + h * lam[:2]) ** -1000  # backward Euler of exp(-rate lambda_i/lambda_min t)
    np.testing.assert_allclose(modes[:2], expected, rtol=1e-6, atol=1e-9)
    assert CLICGains().checked(2).composite_weight(1e-3) == 4.0  # the paper: k_p as given
    with pytest.raises(InvalidGainError, match="rate"):
        CLICGains(rate=-1.0).checked(2)
    with pytest.raises(UnknownNameError, match="excitation"):
        generic_scenario("double_pendulum", excitation="chirp")


@pytest.mark.skipif(not available(), reason="CLIC_DISABLE_NATIVE=1: no compiled kernel")
def test_rate_set_learning_agrees_on_both_backends() -> None:
    """k_p = rate / (gamma lambda_min) is ~5000 on Panda: the implicit update with a pivoting LU
    (the kernel once aliased the estimate there)."""
    sc = generic_scenario("panda", duration=2.3)
    py, nat = run(sc, "clic", 1000, backend="python"), run(sc, "clic", 1000, backend="native")
    assert py.T_e == nat.T_e == 2.0
    for name in ("u", "theta_hat", "q"):
        a, b = getattr(py, name), getattr(nat, name)
        assert np.max(np.abs(a - b)) <= LOOP_TOL * max(1.0, np.max(np.abs(a))), name


@pytest.mark.slow
def test_designed_excitation_and_rate_learn_on_a_heavy_closed_chain() -> None:
    sc = generic_scenario("five_bar_heavy", duration=8.0)
    res = run(sc, "clic", 1000)
    robot = sc.load_robot()
    rel = np.linalg.norm(res.theta_hat[-1] - robot.theta) / np.linalg.norm(robot.theta)
    assert res.T_e == 2.0 and rel < 0.05
