"""The compiled backend against the Python reference implementation.

The kernel evaluates the regressors by other formulas than the Python model (two regressor
calls instead of three for Slotine-Li; one kinematic pass, sum_k dJ_k^T h_k and S'^T P, for the
momentum and remaining regressors instead of 2n polarised calls), so agreement to 1e-10 is an
independent check of both. The CLIC tick and the closed loop must reproduce the Python ones.
"""

from __future__ import annotations

import numpy as np
import pytest

from builders import chain, write
from clic.control.native_clic import NativeCLIC
from clic.errors import AssemblyError, NonFiniteError, SimulationError, UnknownNameError
from clic.model.description import RobotModel, load_robot
from clic.model.native_robot import NativeRobot
from clic.model.state import Robot
from clic.native import use_native
from clic.scenarios.generic import generic_scenario
from clic.scenarios.paper import paper_case
from clic.sim.controllers import make_controller
from clic.sim.run import run
from clic.sim.simulator import Simulator

# relative agreement of two exact evaluations of the same identity (rounding only)
EXACT_TOL = 1e-10
# the same closed loop run by two implementations for seconds: rounding stays rounding
LOOP_TOL = 1e-8

ROBOTS = ["five_bar", "five_bar_nonparallel", "panda", "ur5", "double_pendulum"]


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b))))


@pytest.mark.parametrize("name", ROBOTS)
def test_regressors_and_dynamics_match_python(name: str) -> None:
    robot = load_robot(name)
    nat = NativeRobot(robot)
    rng = np.random.default_rng(3)
    q = robot.q_ref.copy()
    worst = np.zeros(4)
    for _ in range(30):  # a random walk, so both continuations follow the same branch
        q = q + 0.04 * rng.standard_normal(robot.n)
        dq, phi1, phi2, tau = rng.standard_normal((4, robot.n))
        Y, Yp, Yo = nat.regressors(q, dq, phi1, phi2)
        worst = np.maximum(worst, [
            _rel(Y, robot.regressor(q, dq, phi1, phi2)),
            _rel(Yp, robot.momentum_regressor(q, dq)),
            _rel(Yo, robot.remaining_regressor(q, dq)),
            _rel(nat.forward_dynamics(q, dq, tau), robot.forward_dynamics(q, dq, tau)),
        ])
        x, S = nat.full_configuration(q), nat.tangent_map(q)
        assert np.max(np.abs(x - robot.full_configuration(q))) < EXACT_TOL
        assert np.max(np.abs(S - robot.tangent_map(q))) < EXACT_TOL
    print(f"{name}: Y {worst[0]:.1e}, Y_p {worst[1]:.1e}, Y_o {worst[2]:.1e}, FD {worst[3]:.1e}")
    assert np.all(worst < EXACT_TOL), worst


@pytest.mark.parametrize("name", ["five_bar_nonparallel", "five_bar_heavy", "four_bar"])
def test_bias_from_kept_placements_is_the_whole_pass(name: str) -> None:
    """A closed chain of axis joints computes the acceleration bias from the placements kept
    with the assembly (its last Newton pass, or the first bias's pass) by pin::velocity_pass:
    bitwise the whole kinematic pass, the Python model's to EXACT_TOL, quadratic in dq. (The
    paper's five-bar is a parallelogram: S is constant and its bias zero.)"""
    robot = load_robot(name)
    nat = NativeRobot(robot)
    rng = np.random.default_rng(11)
    q = robot.q_ref.copy()
    for _ in range(8):
        q = q + 0.04 * rng.standard_normal(robot.n)
        for dq in rng.standard_normal((3, robot.n)):
            before = nat.state.kept_passes
            b = nat.acceleration_bias(q, dq)
            assert nat.state.kept_passes == before + 1  # the recursion on kept placements ran
            assert np.abs(b).max() > 0
            whole = nat.state.acceleration_bias(q=q, dq=dq, kept_placements=False)
            assert np.array_equal(b, whole)
            assert np.array_equal(nat.acceleration_bias(q, dq), b)  # kept from the whole pass
            assert _rel(b, robot.acceleration_bias(q, dq)) < EXACT_TOL
            assert _rel(nat.acceleration_bias(q, 2.0 * dq), 4.0 * b) < EXACT_TOL


# central differences of the closure residual: truncation O(h^2) of O(1) second derivatives,
# rounding ~eps / h
JC_FD_STEP = 1e-6
JC_FD_TOL = 1e-9


@pytest.mark.parametrize("name", ["five_bar", "five_bar_nonparallel", "five_bar_heavy", "four_bar"])
def test_closure_jacobian_from_the_joint_jacobians(name: str) -> None:
    """The Newton pass's closure Jacobian, the linear rows translated straight from Pinocchio's
    joint Jacobians (pin::frame_point_jacobian), is bitwise the one from getFrameJacobian, the
    Python model's to EXACT_TOL, central differences of the closure residual to JC_FD_TOL, and
    annihilates the Python model's tangent map (the closure holds along every admissible
    velocity)."""
    import pinocchio as pin

    robot = load_robot(name)
    model = robot.model
    assert len(model.mimicking_joints) == 0  # the direct rows, not Pinocchio's call, are tested
    nat = NativeRobot(robot)
    data = model.createData()

    def residual(x: np.ndarray) -> np.ndarray:
        pin.forwardKinematics(model, data, x)
        pin.updateFramePlacements(model, data)
        return robot.closures.residual(data)

    rng = np.random.default_rng(5)
    q = robot.q_ref.copy()
    for _ in range(10):
        q = q + 0.04 * rng.standard_normal(robot.n)
        direct = nat.state.closure_jacobian(q=q)
        assert np.array_equal(direct, nat.state.closure_jacobian(q=q, pinocchio_call=True))
        x = nat.full_configuration(q)
        pin.computeJointJacobians(model, data, x)
        pin.updateFramePlacements(model, data)
        assert _rel(direct, robot.closures.jacobian(model, data)) < EXACT_TOL
        fd = np.column_stack([
            (residual(pin.integrate(model, x, JC_FD_STEP * e)) -
             residual(pin.integrate(model, x, -JC_FD_STEP * e))) / (2 * JC_FD_STEP)
            for e in np.eye(model.nv)])
        assert _rel(direct, fd) < JC_FD_TOL
        assert np.max(np.abs(direct @ robot.tangent_map(q))) < EXACT_TOL * max(1.0, np.abs(direct).max())
    with pytest.raises(ValueError, match="closure_jacobian: q needs"):
        nat.state.closure_jacobian(q=np.zeros(robot.n + 1))


# dS/dt by central differences over +-h dq and +-h/2 dq, Richardson-extrapolated: truncation
# O(h^4), rounding ~eps |S| / h
FD_STEP = 1e-4
FD_TOL = 1e-9


def _central_dS(robot: Robot, q: np.ndarray, dq: np.ndarray, h: float) -> np.ndarray:
    return (robot.tangent_map(q + h * dq) - robot.tangent_map(q - h * dq)) / (2 * h)


@pytest.mark.parametrize("name", ["five_bar", "five_bar_nonparallel", "five_bar_heavy", "four_bar"])
def test_tangent_rate_is_the_polarised_bias_and_dS_dt(name: str) -> None:
    """The kernel's S' (from the kinematic pass's dJ_c: J_p S'_p = -dJ_c(S dq) S) against two
    other algorithms of the Python model: the polarised bias 1/4 [b(dq + e_i) - b(dq - e_i)]
    to EXACT_TOL, and the derivative of the tangent map along dq by central differences.
    Physical properties: linear in dq, zero on the independent joints, and zero on the
    paper's parallelogram, where S is constant."""
    robot = load_robot(name)
    nat = NativeRobot(robot)
    rng = np.random.default_rng(17)
    q = robot.q_ref.copy()
    eye = np.eye(robot.n)
    for _ in range(8):
        q = q + 0.04 * rng.standard_normal(robot.n)
        dq = rng.standard_normal(robot.n)
        Sd = nat.tangent_rate(q, dq)
        polarised = np.column_stack([0.25 * (robot.acceleration_bias(q, dq + e)
                                             - robot.acceleration_bias(q, dq - e)) for e in eye])
        assert np.max(np.abs(Sd - polarised)) <= EXACT_TOL * max(1.0, np.max(np.abs(polarised)))
        fd = (4.0 * _central_dS(robot, q, dq, FD_STEP / 2) - _central_dS(robot, q, dq, FD_STEP)) / 3.0
        robot.tangent_map(q)  # back on the branch at q
        assert np.max(np.abs(Sd - fd)) <= FD_TOL * max(1.0, np.max(np.abs(fd)))
        assert _rel(nat.tangent_rate(q, -3.0 * dq), -3.0 * Sd) < EXACT_TOL
        assert not Sd[robot.description.independent].any()
        if name == "five_bar":
            assert np.max(np.abs(Sd)) < EXACT_TOL
        else:
            assert np.max(np.abs(Sd)) > 1e-3


def _with_armature(robot: Robot) -> Robot:
    """``robot`` with rotor inertia on every tree joint (a closed chain's passive ones too)."""
    model = robot.description.model.copy()
    model.armature = np.linspace(0.01, 0.04, model.nv)
    return Robot(RobotModel.with_model(robot.description, model))


def _kept_case(name: str, tmp_path) -> Robot:
    if name == "prismatic chain":  # RZ, PY, RX: the linear branch of the recursions
        text = chain(3).replace('name="j2" type="revolute"', 'name="j2" type="prismatic"')
        return load_robot(write(tmp_path, text))
    if name.endswith("+armature"):
        return _with_armature(load_robot(name.removesuffix("+armature")))
    return load_robot(name)


@pytest.mark.parametrize("name", ["five_bar", "five_bar_nonparallel", "five_bar_nonparallel+armature",
                                  "four_bar", "panda", "ur5", "panda+armature", "prismatic chain",
                                  "finger_edu"])
def test_forward_dynamics_on_kept_placements_is_pinocchios(name: str, tmp_path) -> None:
    """The plant's forward dynamics takes one pass of placements (a closed chain's assembly
    keeps its own) and runs the bias, RNEA and CRBA recursions on it (pin::rnea_pass,
    pin::crba_pass): bitwise Pinocchio's rnea and crba, also after other passes at the same q
    overwrote the state's placements, and the Python model's to EXACT_TOL. finger_edu has a
    joint about an unaligned axis: Pinocchio's passes throughout."""
    robot = _kept_case(name, tmp_path)
    nat = NativeRobot(robot)
    rng = np.random.default_rng(12)
    q = robot.q_ref.copy()
    for _ in range(8):
        q = q + 0.04 * rng.standard_normal(robot.n)
        dq, tau = rng.standard_normal((2, robot.n))
        before = nat.state.kept_passes
        ddq = nat.forward_dynamics(q, dq, tau)
        kept = nat.state.kept_passes - before
        assert kept == (0 if name == "finger_edu" else 2 + bool(robot.description.closures))
        pinocchio = nat.state.forward_dynamics(q=q, dq=dq, tau=tau, kept_placements=False)
        assert np.array_equal(ddq, pinocchio)
        nat.regressors(q, dq, tau, dq)  # other passes at the same q, then the kept placements
        nat.frame_jacobian3(q, robot.description.model.nframes - 1)
        assert np.array_equal(nat.forward_dynamics(q, dq, tau), pinocchio)
        if robot.description.closures:
            b = nat.acceleration_bias(q, dq)
            assert np.array_equal(b, nat.state.acceleration_bias(q=q, dq=dq, kept_placements=False))
        assert _rel(ddq, robot.forward_dynamics(q, dq, tau)) < EXACT_TOL


@pytest.mark.parametrize("name", ["five_bar", "five_bar_nonparallel+armature", "four_bar", "panda",
                                  "panda+armature", "ur5", "prismatic chain", "finger_edu"])
def test_regressor_on_kept_placements_is_pinocchios(name: str, tmp_path) -> None:
    """The Slotine-Li regressor's two joint-torque regressors run on the placements kept at the
    assembly (a tree makes one pass for both), and W's kinematic pass after them: bitwise
    Pinocchio's computeJointTorqueRegressor and computeJointJacobiansTimeVariation, also after
    the plant's passes at other states, and Y the Python model's to EXACT_TOL. finger_edu takes
    Pinocchio's passes."""
    robot = _kept_case(name, tmp_path)
    nat = NativeRobot(robot)
    rng = np.random.default_rng(14)
    q = robot.q_ref.copy()
    closed = bool(robot.description.closures)
    for _ in range(8):
        q = q + 0.04 * rng.standard_normal(robot.n)
        dq, phi1, phi2 = rng.standard_normal((3, robot.n))
        before = nat.state.kept_passes
        Y = nat.regressor(q, dq, phi1, phi2)
        # two regressors (and a closed chain's two biases) on kept placements
        assert nat.state.kept_passes - before == (0 if name == "finger_edu" else 2 + 2 * closed)
        whole = nat.state.regressors(q=q, dq=dq, phi1=phi1, phi2=phi2, with_W=False,
                                     kept_placements=False)[0]
        assert np.array_equal(Y, whole)
        # W's kinematic pass (pin::joint_jacobians_time_variation_pass) on the same placements
        before = nat.state.kept_passes
        kept = nat.state.regressors(q=q, dq=dq, phi1=phi1, phi2=phi2, with_W=True)
        assert nat.state.kept_passes - before == (0 if name == "finger_edu" else 3 + 2 * closed)
        whole_W = nat.state.regressors(q=q, dq=dq, phi1=phi1, phi2=phi2, with_W=True,
                                       kept_placements=False)
        for mine, theirs in zip(kept, whole_W, strict=True):
            assert np.array_equal(mine, theirs)
        nat.forward_dynamics(q + 0.01, dq, phi1)  # the placements of another state
        nat.full_configuration(q)  # (a closed chain's assembly may differ in its last bits now)
        assert np.array_equal(nat.regressor(q, dq, phi1, phi2),
                              nat.state.regressors(q=q, dq=dq, phi1=phi1, phi2=phi2, with_W=False,
                                                   kept_placements=False)[0])
        assert _rel(Y, robot.regressor(q, dq, phi1, phi2)) < EXACT_TOL


def test_native_regressors_satisfy_the_dynamics_identities() -> None:
    """Physical check on Panda: Y theta = M phi1 + C phi2 + g + F, Y_p theta = M dq, and
    d/dt(Y_p theta) + Y_o theta = M ddq + C dq + g + F (central differences along a motion)."""
    robot = load_robot("panda")
    nat = NativeRobot(robot)
    rng = np.random.default_rng(5)
    q, dq, ddq, phi1, phi2 = rng.uniform(-0.5, 0.5, (5, robot.n))
    th = robot.theta
    Y, Yp, Yo = nat.regressors(q, dq, phi1, phi2)
    M, C = robot.mass_matrix(q), robot.coriolis_matrix(q, dq)
    g, F = robot.gravity(q), robot.friction(q, dq)
    assert _rel(Y @ th, M @ phi1 + C @ phi2 + g + F) < EXACT_TOL
    assert _rel(Yp @ th, M @ dq) < EXACT_TOL
    h = 1e-5
    p_plus = nat.regressors(q + h * dq + 0.5 * h * h * ddq, dq + h * ddq, phi1, phi2)[1] @ th
    p_minus = nat.regressors(q - h * dq + 0.5 * h * h * ddq, dq - h * ddq, phi1, phi2)[1] @ th
    lhs = (p_plus - p_minus) / (2 * h) + Yo @ th
    assert _rel(lhs, robot.inverse_dynamics(q, dq, ddq)) < 1e-7  # O(h^2) differences


def test_native_loop_reproduces_the_python_loop() -> None:
    """Case 1 through T_e (tau_d = 4 s): every logged series agrees with the Python run.

    4.5 s, not 18: from about 6.5 s the encouragement term switches at the sample rate (e2^T
    tau_e hovers in [0, eps]) and amplifies rounding differences into a different switching
    pattern; over 18 s the two runs' max |e| over the last 2 s are 0.0170 and 0.0168.
    """
    ref = run(paper_case(1), "clic", 1000, duration=4.5, backend="python")
    nat = run(paper_case(1), "clic", 1000, duration=4.5, backend="native")
    assert nat.params["backend"] == {"plant": "native", "controller": "native", "loop": "native"}
    assert ref.params["backend"] == {"plant": "python", "controller": "python", "loop": "python"}
    assert ref.T_e == nat.T_e == pytest.approx(4.0)
    assert sorted(ref.series) == sorted(nat.series)
    for key in ref.series:
        assert _rel(nat.series[key], ref.series[key]) < LOOP_TOL, key


def test_native_tick_in_the_python_loop() -> None:
    """NativeCLIC.step / telemetry / T_e through the Python loop equal the compiled loop."""
    sc = paper_case(2)
    ctrl = make_controller("clic", sc, sc.load_robot(), 1e-3, backend="native", tau_d=0.5, rho=1e-5)
    assert isinstance(ctrl, NativeCLIC)
    sim = Simulator(sc.load_robot(), ctrl, sc.impedance, sc.force, sc.frame, 1e-3, backend="python")
    py = sim.run(sc.q0, sc.dq0, 1.0)
    nat = run(sc, "clic", 1000, duration=1.0, backend="native", tau_d=0.5, rho=1e-5)
    assert py.params["backend"] == {"plant": "python", "controller": "native", "loop": "python"}
    assert py.T_e == nat.T_e == pytest.approx(0.5)
    for key in nat.series:
        assert _rel(py.series[key], nat.series[key]) < EXACT_TOL, key
    assert np.all(np.isfinite(ctrl.theta_hat)) and ctrl.telemetry["theta_hat"].shape == (5,)


# lambda_min without the other eigenvalues against LAPACK's: both are exact to the reduction's
# rounding (eps |Q| times a few n); measured within 2e-15 |Q| on every family below with this
# seed, 7e-15 over five other seeds
EIG_TOL = 1e-13


def _eigen_cases(rng: np.random.Generator):
    """Symmetric matrices of every kind the T_e search can meet and a few it cannot."""
    for n in (1, 2, 3, 5, 8, 13, 21, 34, 50, 60):
        A = rng.normal(size=(n + 3, n))
        Q = A.T @ A
        V = np.linalg.qr(rng.normal(size=(n, n)))[0]
        graded = 10.0 ** -np.linspace(0, 12, n) * (1 + 0.1 * rng.normal(size=n))
        cluster = np.ones(n)
        cluster[:3] = 1e-3 * (1 + np.array([0, 1e-13, 2e-13]))[: min(3, n)]
        half = A[: max(1, n // 2)]
        yield from (("gram", Q), ("cond 1e12", V @ np.diag(graded) @ V.T),
                    ("cluster at lambda_min", V @ np.diag(cluster) @ V.T), ("identity", 3 * np.eye(n)),
                    ("diagonal", np.diag(graded)), ("rank-deficient gram", half.T @ half),
                    ("negative definite", -Q), ("indefinite", Q - np.trace(Q) / n * np.eye(n)),
                    ("scaled 1e-200", 1e-200 * Q), ("scaled 1e200", 1e200 * Q))


def test_smallest_eigenvalue_is_eigvalsh() -> None:
    """The window's lambda_min (tridiagonal reduction, then Laguerre's method and Sturm counts
    on it, smallest_eigenvalue.cpp) against numpy's eigvalsh, and against Cholesky: Q - (l - d) I
    has a factor and Q - (l + d) I has none. Only the lower triangle is read."""
    from clic.native import kernel

    K = kernel()
    rng = np.random.default_rng(3)
    worst = 0.0
    for kind, Q in _eigen_cases(rng):
        ref = np.linalg.eigvalsh(Q)
        scale = max(np.max(np.abs(ref)), np.finfo(float).tiny)
        garbage = Q + np.triu(rng.normal(size=Q.shape), 1) * scale  # upper triangle ignored
        got = K.smallest_eigenvalue(garbage)
        err = abs(got - ref[0]) / scale
        assert err < EIG_TOL, (kind, Q.shape, got, ref[0])
        worst = max(worst, err)
        if kind in ("gram", "cond 1e12", "identity") and Q.shape[0] > 1:  # the bracket, by Cholesky
            d = 1e-12 * scale
            np.linalg.cholesky(Q - (got - d) * np.eye(len(Q)))
            with pytest.raises(np.linalg.LinAlgError):
                np.linalg.cholesky(Q - (got + d) * np.eye(len(Q)))
    assert worst > 0.0  # the two algorithms differ in rounding: the comparison is not vacuous
    assert K.smallest_eigenvalue(np.zeros((4, 4))) == 0.0
    bad = np.eye(3)
    bad[2, 1] = np.nan
    assert np.isnan(K.smallest_eigenvalue(bad))
    bad[2, 1] = np.inf
    assert np.isnan(K.smallest_eigenvalue(bad))
    for shape in ((0, 0), (2, 3)):
        with pytest.raises(ValueError, match="non-empty square"):
            K.smallest_eigenvalue(np.zeros(shape))


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Bitwise equality (+0 and -0 differ, as array_equal does not tell)."""
    return a.shape == b.shape and np.array_equal(np.ascontiguousarray(a).view(np.uint64),
                                                 np.ascontiguousarray(b).view(np.uint64))


def _ordered_gram(W: np.ndarray) -> np.ndarray:
    """W^T W with each entry summed over W's rows in order from +0 (gram_lower's order)."""
    F = np.zeros((W.shape[1], W.shape[1]))
    for k in range(W.shape[0]):
        F = F + np.outer(W[k], W[k])
    return F


def test_window_gram_sums_in_order() -> None:
    """The sliding window's W^T W (controller.cpp's gram_lower, packets of rows, two columns at a
    time) is, entry by entry, the sum over W's rows in order from +0: bitwise the same loop in
    numpy, on shapes that leave every remainder of the blocks; with add=True the sum is added
    to F's entry once; the upper triangle is never written; wrong shapes are refused."""
    from clic.native import kernel

    K = kernel()
    rng = np.random.default_rng(11)
    for n in (1, 2, 3, 6, 7, 8, 9, 13):
        for p in (1, 2, 3, 7, 8, 9, 16, 17, 25, 50, 61):
            W = rng.normal(size=(n, p)) * 10.0 ** rng.integers(-4, 5, size=(n, p))
            W[:, rng.integers(p)] = 0.0  # an exact zero column
            ordered = _ordered_gram(W)
            F = rng.normal(size=(p, p))
            low = np.tril_indices(p)
            up = np.triu_indices(p, 1)
            got = K.window_gram(W, F)
            assert _same_bits(got[low], ordered[low]), (n, p)
            assert _same_bits(got[up], F[up]), (n, p)
            added = K.window_gram(W, F, add=True)
            assert _same_bits(added[low], F[low] + ordered[low]), (n, p)
            assert _same_bits(added[up], F[up]), (n, p)
            exact = W.T @ W  # BLAS's order: to rounding only
            assert np.allclose(got[low], exact[low], rtol=1e-12, atol=1e-12 * np.abs(exact).max()), (n, p)
    for W, F in ((np.zeros((0, 3)), np.zeros((3, 3))), (np.ones((2, 3)), np.zeros((2, 2))),
                 (np.ones((2, 3)), np.zeros((3, 4)))):
        with pytest.raises(ValueError, match="window_gram"):
            K.window_gram(W, F)


@pytest.mark.parametrize("case", ["five_bar", "panda"])
def test_window_push_is_its_ordered_sums_and_the_python_window(case: str) -> None:
    """The kernel's sliding window (Clic::window_push: the new sample's and the new oldest's
    W^T W, SQ and Q in one pass over the triangle, the exact resummation once per window)
    against the same scheme in numpy with every W^T W summed in order (_ordered_gram): Q's
    lower triangle bitwise at every push through three and a half windows, the ticks that
    slide and those that sum again included; and against Python's SlidingWindow (BLAS
    products) to rounding, Q and N. A wrong-sized sample is refused."""
    from clic.control.excitation import SlidingWindow

    dt = 0.05  # a short window (tau_d / dt samples), so that it slides and sums again
    sc = (paper_case(1) if case == "five_bar" else
          generic_scenario("panda", duration=1.0, excitation="none", rate=None))
    ctrl = make_controller("clic", sc, sc.load_robot(), dt, backend="native")
    assert isinstance(ctrl, NativeCLIC)
    k, n, p = ctrl.kernel, ctrl.robot.n, ctrl.p
    py = SlidingWindow(n, p, dt, ctrl.gains.tau_d)
    m = py.m
    slots = m + 1
    rng = np.random.default_rng(5)
    buf = np.zeros((slots, n, p))
    SQ, F_first = np.zeros((p, p)), np.zeros((p, p))
    low = np.tril_indices(p)
    for count in range(int(3.5 * slots)):
        W, y = rng.normal(size=(n, p)), rng.normal(size=n)
        k._window_push(W, y)
        py.push(W, y)
        # the scheme of window_push, entry by entry
        F_new = _ordered_gram(W)
        buf[count % slots] = W
        SQ = (SQ - F_first) + F_new if count > m else SQ + F_new
        if (count + 1) % slots == 0:
            SQ = np.zeros((p, p))
            for j in range(slots):
                SQ = SQ + _ordered_gram(buf[j])
        if count == 0:
            F_first, Q = F_new, np.zeros((p, p))
        else:
            if count + 1 > m:
                F_first = _ordered_gram(buf[(count + 1) % slots])
            Q = dt * (SQ - 0.5 * (F_first + F_new))
        got_Q, got_N, pushed = k._window_sums()
        assert pushed == count + 1
        assert _same_bits(got_Q[low], Q[low]), (case, count)
        scale = max(np.abs(py.Q).max(), 1e-300)
        assert np.abs(got_Q - py.Q).max() <= 1e-12 * scale, (case, count)
        assert np.abs(got_N - py.N).max() <= 1e-12 * max(np.abs(py.N).max(), 1e-300), (case, count)
    assert count + 1 > 3 * slots  # three resummations and the slides between them ran
    with pytest.raises(ValueError, match="_window_push"):
        k._window_push(np.zeros((n, p + 1)), np.zeros(n))


def test_small_svd_is_a_thin_svd() -> None:
    """The closure's SVD (one-sided Jacobi, robot.cpp) against numpy's: A = U diag(s) V^T, U and
    V orthonormal, s descending and numpy's singular values, on the shapes of closed chains
    (3k x p, p <= 3k); a rank-deficient or zero A keeps finite, orthonormal factors; a wide or
    non-finite A is refused."""
    from clic.native import kernel

    K = kernel()
    rng = np.random.default_rng(5)
    for shape in ((3, 2), (6, 2), (6, 4), (9, 6), (3, 3), (1, 1)):
        for A in (rng.normal(size=shape), rng.normal(size=shape) * np.logspace(0, -8, shape[1])):
            U, s, V = K.small_svd(A)
            r = min(shape)
            assert U.shape == (shape[0], r) and V.shape == (shape[1], r) and s.shape == (r,)
            scale = np.max(np.abs(A))
            assert np.max(np.abs(U @ np.diag(s) @ V.T - A)) < 1e-14 * scale * max(shape)
            assert np.max(np.abs(U.T @ U - np.eye(r))) < 1e-14
            assert np.max(np.abs(V.T @ V - np.eye(r))) < 1e-14
            assert np.all(np.diff(s) <= 0)
            assert np.max(np.abs(s - np.linalg.svd(A, compute_uv=False))) < 1e-14 * scale * max(shape)
    for A in (np.zeros((3, 2)), np.array([[1.0, 2.0], [2.0, 4.0], [0.0, 0.0]])):
        U, s, V = K.small_svd(A)
        assert np.all(np.isfinite(U)) and np.all(np.isfinite(V)) and s[-1] == 0.0
        assert np.max(np.abs(U.T @ U - np.eye(2))) < 1e-14 and np.max(np.abs(V.T @ V - np.eye(2))) < 1e-14
        assert np.max(np.abs(U @ np.diag(s) @ V.T - A)) < 1e-14
    for bad in (np.zeros((2, 3)), np.zeros((3, 0)), np.array([[1.0, np.nan], [0.0, 1.0]])):
        with pytest.raises(ValueError, match="at least as many rows"):
            K.small_svd(bad)


def test_the_max_rule_searches_alike_on_both_backends() -> None:
    """te_rule="max" keeps searching after T_e with the level at lambda_e: the kernel's test
    (a Cholesky stopped at its first non-positive pivot, whose certificate decides the next
    ticks without a factorisation) gives the same T_e and the same run as numpy's Cholesky."""
    kw = dict(duration=1.5, tau_d=0.5, rho=1e-5, te_rule="max")
    ref = run(paper_case(2), "clic", 1000, backend="python", **kw)
    nat = run(paper_case(2), "clic", 1000, backend="native", **kw)
    assert ref.T_e is not None and ref.T_e > 0.5 and nat.T_e == ref.T_e
    for key in ("q", "u", "theta_hat", "lambda_min", "e"):
        assert _rel(nat.series[key], ref.series[key]) < LOOP_TOL, key


def test_kernel_objects_release_their_robots() -> None:
    """A compiled controller and task error hold their robot states while they live, not after
    (nanobind's keep_alive on a constructor names the new object, not its class)."""
    import gc
    import sys

    from clic.control.cartesian import cartesian_constants
    from clic.native import kernel
    from clic.scenarios import get

    sc = get("panda_surface")
    ctrl = make_controller("clic", sc, sc.load_robot(), 1e-3, backend="native")
    assert isinstance(ctrl, NativeCLIC)
    mine, reference = ctrl.native_robot.state, ctrl._reference_robot.state
    robot = sc.load_robot()
    K = kernel()
    own = NativeRobot(robot).state
    err = K.TaskError(robot=own, cartesian=cartesian_constants(K, robot, sc.cartesian, 1e-3),
                      md=sc.cartesian.md)
    assert sys.getrefcount(own) == 3  # own, the call's argument, and err's hold
    del ctrl, err
    gc.collect()
    # each held by its name and the call's argument only
    assert sys.getrefcount(mine) == sys.getrefcount(reference) == sys.getrefcount(own) == 2


def test_native_generic_robot_runs_like_python() -> None:
    sc = generic_scenario("double_pendulum", duration=1.0)
    ref = run(sc, "clic", 1000, backend="python")
    nat = run(sc, "clic", 1000, backend="native")
    for key in ("q", "u", "theta_hat", "e"):
        assert _rel(nat.series[key], ref.series[key]) < LOOP_TOL, key


def test_backend_errors() -> None:
    with pytest.raises(UnknownNameError, match="backend='gpu'"):
        use_native("gpu")
    nat = NativeRobot(load_robot("five_bar"))
    with pytest.raises(NonFiniteError, match="non-finite"):
        nat.forward_dynamics([np.nan, 0.0], [0.0, 0.0], [0.0, 0.0])
    with pytest.raises(AssemblyError, match="cannot be assembled"):
        NativeRobot(load_robot("five_bar_nonparallel")).full_configuration([3.0, -3.0])


def test_native_divergence_is_reported_with_its_time() -> None:
    # the five-bar flies apart within a few periods: reported as leaving the workspace
    with pytest.raises(SimulationError, match=r"at t=0\.0\d{3} s"):
        run(paper_case(1), "clic", 200, duration=2.0, backend="native", k2=5000.0)


# -- the boundary: every layout and argument list declared once, in the kernel ---------------


def test_the_python_clic_logs_the_kernels_telemetry() -> None:
    """The Python CLIC's telemetry has the kernel's TELEMETRY parts (T_e is a property there)."""
    from clic.native import kernel
    from clic.native.layout import columns

    sc = paper_case(1)
    robot = sc.load_robot()
    ctrl = make_controller("clic", sc, robot, 1e-3, backend="python")
    q, dq = robot.q_ref.copy(), np.zeros(2)
    ctrl.reset(0.0, q, dq, np.zeros(2))
    ctrl.step(0.0, q, dq, np.zeros(2))
    layout = [part for part in kernel().TELEMETRY if part[0] != "T_e"]
    assert list(ctrl.telemetry) == [name for name, _ in layout]
    for name, cols in columns(layout, robot.n, ctrl.p).items():
        assert np.atleast_1d(ctrl.telemetry[name]).size == cols.stop - cols.start, name


def test_the_kernels_rows_are_the_schemas() -> None:
    """OUT's, DESIRED's and WORLD_OUT's parts are log series of the same size; NOISE and
    WALL_LAWS are Python's."""
    from clic.native import kernel
    from clic.sim.recording import LOOP_SERIES
    from clic.world.environments import WALL_LAWS
    from clic.world.sensors import NOISE

    K = kernel()
    schema = dict(LOOP_SERIES)
    for name, size in [*K.OUT, *K.DESIRED, *K.WORLD_OUT]:
        assert schema.get(name) == size, name
    assert tuple(map(tuple, K.NOISE)) == NOISE
    assert tuple(K.WALL_LAWS) == WALL_LAWS


def test_kernel_settings_are_built_by_keyword_only() -> None:
    """A forgotten, unknown or mistyped field is a TypeError naming it, never a silent swap."""
    from clic.model import closure, state
    from clic.model.native_robot import tolerances
    from clic.native import kernel

    K = kernel()
    tol = tolerances()
    given = {name: getattr(tol, name) for name in K.Tolerances.FIELDS}
    for name, value in given.items():  # each the Python constant of its name
        assert value == getattr(closure, name.upper(), getattr(state, name.upper(), None)), name
    with pytest.raises(TypeError, match="missing field noise_ulps"):
        K.Tolerances(**{k: v for k, v in given.items() if k != "noise_ulps"})
    with pytest.raises(TypeError, match="no field max_jumps"):
        K.Tolerances(**given, max_jumps=1.0)
    with pytest.raises(TypeError, match="max_newton: wrong type"):
        K.Tolerances(**{**given, "max_newton": 3.5})
    with pytest.raises(TypeError, match="ClicConstants: missing field T"):
        K.ClicConstants()
    with pytest.raises(TypeError, match="WorldSettings: missing field K"):
        K.WorldSettings(D=np.zeros((3, 3)))


def test_both_backends_meet_the_dynamics_protocol() -> None:
    """Robot and NativeRobot have every Dynamics member, with the protocol's parameters."""
    import inspect

    from clic.model.dynamics import Dynamics
    from clic.model.state import Robot

    members = [name for name in vars(Dynamics) if not name.startswith("_")]
    assert "momentum_remaining" in members and "frame_jacobian3" in members
    for cls in (Robot, NativeRobot):
        for name in members:
            if name == "n":
                continue
            want = list(inspect.signature(getattr(Dynamics, name)).parameters)
            got = list(inspect.signature(getattr(cls, name)).parameters)
            assert got == want, (cls.__name__, name, got, want)
    robot = load_robot("five_bar")
    q, dq = np.array([0.3, 1.1]), np.array([0.2, -0.4])
    for a, b in zip(robot.momentum_remaining(q, dq), NativeRobot(robot).momentum_remaining(q, dq),
                    strict=True):
        assert _rel(b, a) < EXACT_TOL
