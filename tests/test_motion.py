"""The desired motion compiled for the kernel (clic.control.native_motion) against Python's.

The kernel evaluates each family of clic.control.trajectory by the formulas of its __call__,
summing over the sines in its own order instead of numpy's matrix product: agreement to
rounding with __call__ and with the vectorised sample (an independent evaluation), the
derivatives against central differences of q_d (a physical check: dq_d and ddq_d are the
motion's own rates), and the compiled tick against the tick fed Python's desired motion.
"""

from __future__ import annotations

import numpy as np
import pytest

from clic.control.native_clic import NativeCLIC
from clic.control.native_motion import compile_motion
from clic.control.trajectory import Desired, PaperTrajectory, Phased, Sum, SumOfSines, sample
from clic.errors import NonFiniteError
from clic.native import available, kernel
from clic.scenarios import generic_scenario, get, paper_case
from clic.sim.controllers import make_controller
from clic.sim.run import run
from tolerances import FINITE_DIFF

pytestmark = pytest.mark.skipif(not available(), reason="CLIC_DISABLE_NATIVE=1: no compiled kernel")

#: the compiled motion against Python's, relative to max(1, |q|), max(1, |dq|), max(1, |ddq|): a
#: few ulps of the sums (measured at most 6.5e-16 against __call__, 2.7e-15 against sample, on
#: every scenario)
ROUNDING = 1e-14

#: the compiled tick against the tick fed Python's motion over a 3 s run, relative to max(1, |x|):
#: q_d's rounding carried through the filters, the window and 3000 updates (measured 5.8e-12 on
#: the Panda's designed excitation)
TICK_ROUNDING = 1e-10

SCENARIOS = {
    "paper1": lambda: paper_case(1),
    "five_bar_wall": lambda: get("five_bar_wall"),
    "panda_surface": lambda: get("panda_surface"),
    "panda_payload": lambda: get("panda_payload"),
    "panda_designed": lambda: generic_scenario("panda"),
    "panda_task": lambda: generic_scenario("panda", excitation="none", rate=None),
    "panda_dither": lambda: generic_scenario("panda", excitation="dither"),
    "ur5_designed": lambda: generic_scenario("ur5"),
}


def _worst(a: Desired | tuple, b: Desired | tuple) -> float:
    """The largest difference of q, dq and of ddq, each relative to max(1, its largest |value|)."""
    return max(float(np.max(np.abs(np.asarray(x) - np.asarray(y)))) / max(1.0, float(np.max(np.abs(x))))
               for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_compiled_motion_is_the_trajectorys(name: str) -> None:
    """Every scenario's trajectory compiles, and gives __call__'s and sample's values."""
    traj = SCENARIOS[name]().trajectory
    motion = compile_motion(traj)
    assert motion is not None and motion.n == traj.n
    # every phase and blend of the scenarios lies in their first 12 s; one tick in 20 of it,
    # the switching instants themselves and either side of them
    t = np.concatenate([np.arange(0.0, 12.0, 0.02), [0.0, 0.5, 1.0, 2.0, 3.0, 5.0, 6.0]])
    t = np.sort(np.concatenate([t, np.nextafter(t, -1.0)[1:], np.nextafter(t, 99.0)]))
    for tk in t:
        assert _worst(traj(float(tk)), motion.at(float(tk))) < ROUNDING, tk
    assert _worst(sample(traj, t), motion.sample(t)) < ROUNDING


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_compiled_motion_rates_are_its_derivatives(name: str) -> None:
    """dq_d and ddq_d are the central differences of q_d and dq_d (blends included)."""
    motion = compile_motion(SCENARIOS[name]().trajectory)
    h = 1e-6
    for tk in np.linspace(0.013, 11.9, 151):
        qm, dqm, _ = motion.at(tk - h)
        qp, dqp, _ = motion.at(tk + h)
        _, dq, ddq = motion.at(tk)
        scale = max(1.0, float(np.max(np.abs(ddq))))
        assert np.max(np.abs((qp - qm) / (2 * h) - dq)) < FINITE_DIFF * scale, tk
        assert np.max(np.abs((dqp - dqm) / (2 * h) - ddq)) < FINITE_DIFF * scale, tk


def test_each_family_compiles_alone_and_nested() -> None:
    """The families one by one, Phased's both sides and its blend, Sum; bitwise for the paper's."""
    rng = np.random.default_rng(7)
    n, k = 3, 4
    a = SumOfSines(rng.normal(size=n), rng.normal(size=(n, k)), rng.uniform(0.5, 3, (n, k)),
                   rng.normal(size=(n, k)))
    b = SumOfSines(rng.normal(size=n), rng.normal(size=(n, 1)), np.ones((n, 1)), np.zeros((n, 1)))
    cases = [a, b, Phased(a, b, 0.3, 0.4), Sum(a, b), Phased(Sum(a, b), Phased(b, a, 0.1, 2.0), 1.0, 0.5)]
    for traj in cases:
        motion = compile_motion(traj)
        for tk in np.linspace(0.0, 3.0, 301):
            assert _worst(traj(float(tk)), motion.at(float(tk))) < ROUNDING, (traj, tk)
    paper = compile_motion(PaperTrajectory())
    for tk in np.linspace(0.0, 20.0, 201):  # the same libm calls in the same order
        for x, y in zip(PaperTrajectory()(float(tk)), paper.at(float(tk)), strict=True):
            assert np.array_equal(x, y)


def test_a_blend_for_ever_and_frozen_sines() -> None:
    """Phased with blend = inf stays in its first part (as Python's does); a SumOfSines' arrays
    are read-only, so the kernel's copy cannot part from the motion it was built as."""
    a = SumOfSines(np.zeros(2), np.ones((2, 1)), np.ones((2, 1)), np.zeros((2, 1)))
    b = SumOfSines(np.ones(2), np.zeros((2, 1)), np.ones((2, 1)), np.zeros((2, 1)))
    traj = Phased(a, b, 0.5, np.inf)
    motion = compile_motion(traj)
    assert motion is not None
    for tk in (0.0, 0.5, 0.75, 3.0, 1e6):
        assert _worst(traj(tk), motion.at(tk)) < ROUNDING
        assert _worst(a(tk), motion.at(tk)) < ROUNDING
    for name in ("center", "amplitude", "period", "phase"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(a, name)[0] = 2.0
    given = np.zeros(2)
    c = SumOfSines(given, np.ones((2, 1)), np.ones((2, 1)), np.zeros((2, 1)))
    given[:] = 5.0  # the caller's array: the motion keeps its own copy
    assert np.array_equal(c(0.0).q, [0.0, 0.0])


class _Ramp:
    """A trajectory of the user's own (not one of the families)."""

    n = 2

    def __call__(self, t: float) -> Desired:
        return Desired(np.array([t, -t]), np.array([1.0, -1.0]), np.zeros(2))


class _Shifted(SumOfSines):
    """A subclass: it may compute its motion otherwise, so it is not compiled."""

    def __call__(self, t: float) -> Desired:
        d = super().__call__(t)
        return Desired(d.q + 1.0, d.dq, d.ddq)


def test_other_trajectories_stay_in_python() -> None:
    """A user's class or a subclass, alone or inside a family, gives None; the tick still runs it."""
    b = SumOfSines(np.zeros(2), np.ones((2, 1)), np.ones((2, 1)), np.zeros((2, 1)))
    shifted = _Shifted(np.zeros(2), np.ones((2, 1)), np.ones((2, 1)), np.zeros((2, 1)))
    for traj in (_Ramp(), shifted, Phased(b, _Ramp(), 1.0), Sum(_Ramp(), b), Phased(b, shifted, 0.5)):
        assert compile_motion(traj) is None
    sc = paper_case(1)
    ctrl = make_controller("clic", sc, sc.load_robot(), 1e-3, backend="native")
    assert isinstance(ctrl, NativeCLIC)
    ctrl.trajectory = _Ramp()
    q, dq = np.array([0.3, 0.2]), np.zeros(2)
    ctrl.reset(0.0, q, dq, np.zeros(2))
    ctrl.step(0.25, q, dq, np.zeros(2))
    assert np.array_equal(ctrl.desired.q, [0.25, -0.25])


def test_compiled_motion_refuses_bad_input() -> None:
    """A non-finite time, mismatched phases and a motion of another robot, each named."""
    K = kernel()
    motion = compile_motion(PaperTrajectory())
    for t in (np.nan, np.inf):
        with pytest.raises(NonFiniteError, match="time must be finite"):
            motion.at(t)
    with pytest.raises(ValueError, match="phases move 2 and 3 joints"):
        K.Motion.phased(first=motion, second=compile_motion(
            SumOfSines(np.zeros(3), np.ones((3, 1)), np.ones((3, 1)), np.zeros((3, 1)))),
            t_switch=0.0, blend=1.0)
    with pytest.raises(ValueError, match="task moves 2 joints and the dither 3"):
        K.Motion.sum(first=motion, second=compile_motion(
            SumOfSines(np.zeros(3), np.ones((3, 1)), np.ones((3, 1)), np.zeros((3, 1)))))
    with pytest.raises(ValueError, match=r"\(n, K\)"):
        K.Motion.sines(center=np.zeros(2), a0=np.ones((3, 1)), a1=np.ones((3, 1)),
                       a2=np.ones((3, 1)), w=np.ones((3, 1)), phase=np.ones((3, 1)))
    with pytest.raises(NonFiniteError, match="non-finite"):
        K.Motion.sines(center=np.array([np.nan]), a0=np.ones((1, 1)), a1=np.ones((1, 1)),
                       a2=np.ones((1, 1)), w=np.ones((1, 1)), phase=np.ones((1, 1)))
    sc = generic_scenario("panda", excitation="none", rate=None)
    ctrl = make_controller("clic", sc, sc.load_robot(), 1e-3, backend="native")
    with pytest.raises(ValueError, match="the motion moves 2 joints, the robot has 7"):
        ctrl.kernel.step_motion(motion, 0.0, sc.q0, sc.dq0, np.zeros(7))
    ctrl.reset(0.0, sc.q0, sc.dq0, np.zeros(7))
    with pytest.raises(NonFiniteError, match="time must be finite"):
        ctrl.step(np.nan, sc.q0, sc.dq0, np.zeros(7))


@pytest.mark.parametrize("name", ["paper1", "panda_designed"])
def test_the_compiled_tick_is_the_tick_fed_pythons_motion(name: str) -> None:
    """NativeCLIC.step with the kernel's motion against the same controller fed Python's:
    torque, telemetry and desired alike over a recorded run (the designed excitation's blend
    and T_e's search included)."""
    sc = SCENARIOS[name]()
    res = run(sc, "clic", 1000, duration=3.0, backend="native")
    a, b = (make_controller("clic", sc, sc.load_robot(), 1e-3, backend="native") for _ in range(2))
    b._motion_of = b.trajectory  # b: the trajectory evaluated in Python, as before compiling it
    for ctrl in (a, b):
        ctrl.reset(res.t[0], res.q[0], res.dq[0], res.tau_e[0])
    worst = 0.0
    for k in range(1, res.t.size):
        args = (res.t[k], res.q[k], res.dq[k], res.tau_e[k])
        ua, ub = a.step(*args), b.step(*args)
        worst = max(worst, float(np.max(np.abs(ua - ub)) / max(1.0, float(np.max(np.abs(ub))))),
                    _worst(a.desired, b.desired))
        for key, value in b.telemetry.items():  # q_r, theta_hat, e2, lambda_min, ...
            got, want = np.atleast_1d(a.telemetry[key]), np.atleast_1d(value)
            assert np.array_equal(np.isnan(got), np.isnan(want)), key
            scale = max(1.0, float(np.max(np.abs(want), initial=0.0, where=~np.isnan(want))))
            worst = max(worst, float(np.max(np.abs(got - want), initial=0.0,
                                            where=~np.isnan(want))) / scale)
    assert a._motion is not None and b._motion is None
    # the paper's motion is the same libm calls in the same order: the same bits throughout
    assert worst == 0.0 if name == "paper1" else worst < TICK_ROUNDING
    assert a.T_e == b.T_e


def test_a_new_trajectory_is_compiled_again() -> None:
    """Assigning another trajectory to the controller takes effect at the next tick."""
    sc = paper_case(1)
    ctrl = make_controller("clic", sc, sc.load_robot(), 1e-3, backend="native")
    q, dq = np.array([0.3, 0.2]), np.zeros(2)
    ctrl.reset(0.0, q, dq, np.zeros(2))
    ctrl.step(1.0, q, dq, np.zeros(2))
    assert _worst(ctrl.desired, PaperTrajectory()(1.0)) == 0.0
    other = SumOfSines(np.array([1.0, 2.0]), np.zeros((2, 1)), np.ones((2, 1)), np.zeros((2, 1)))
    ctrl.trajectory = other
    ctrl.step(1.001, q, dq, np.zeros(2))
    assert np.array_equal(ctrl.desired.q, [1.0, 2.0])


_MISUSE = """
import numpy as np
from clic.scenarios import paper_case
from clic.sim.controllers import make_controller
from clic.control.native_motion import compile_motion
sc = paper_case(1)
ctrl = make_controller("clic", sc, sc.load_robot(), 1e-3, backend="native")
K, m, q = ctrl.kernel, compile_motion(sc.trajectory), np.array([0.3, 0.2])
z = np.zeros(2)
calls = {{
    "step_motion before reset": lambda: K.step_motion(m, 0.0, q, z, z),
    "step before reset": lambda: K.step(t=0.0, q=q, dq=z, tau_e=z, q_d=q, dq_d=z, ddq_d=z),
    "NativeCLIC.step before reset": lambda: ctrl.step(0.0, q, z, z),
    "reset with a short q_d": lambda: K.reset(q=q, dq=z, tau_e=z, q_d=q[:1], dq_d=z, ddq_d=z),
    "step_motion with a short tau_e": lambda: (ctrl.reset(0.0, q, z, z), K.step_motion(m, 1e-3, q, z, z[:1])),
    "step with a long dq": lambda: K.step(t=0.0, q=q, dq=np.zeros(3), tau_e=z, q_d=q, dq_d=z, ddq_d=z),
}}
for name, call in calls.items():
    try:
        call()
    except (RuntimeError, ValueError) as exc:
        print(name, "->", type(exc).__name__, exc)
    else:
        print(name, "-> no error")
"""


def test_the_kernels_tick_refuses_misuse_without_crashing(tmp_path) -> None:
    """A step before reset or vectors of the wrong size: a clear error, not a read out of
    bounds (run in a subprocess: a crash must not take the test session with it)."""
    import subprocess
    import sys

    script = tmp_path / "misuse.py"
    script.write_text(_MISUSE.format())
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    lines = dict(line.split(" -> ", 1) for line in out.stdout.strip().splitlines())
    assert len(lines) == 6 and not any(v == "no error" for v in lines.values()), out.stdout
    for name in ("step_motion before reset", "step before reset", "NativeCLIC.step before reset"):
        assert lines[name].startswith("RuntimeError") and "call reset(" in lines[name], lines[name]
    assert "q_d has 1 entries; the robot has n = 2" in lines["reset with a short q_d"]
    assert "tau_e has 1 entries" in lines["step_motion with a short tau_e"]
    assert "dq has 3 entries" in lines["step with a long dq"]
