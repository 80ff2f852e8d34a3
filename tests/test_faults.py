"""The fault suite: every finding of the review that broke clic, kept out (in-process part).

Crash-type cases (anything that crosses into the compiled kernel with a bad value) run in a
subprocess and must end by an exit status, never by a signal. The process-level faults
(damaged kernel caches, Ctrl-C of a batch, orphaned servers) are in test_faults_processes.py.
"""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import clic
from builders import chain, write
from clic.errors import (
    FrameNotFoundError,
    InvalidGainError,
    NonFiniteError,
    ResultFileError,
    ShapeError,
    SimulationError,
    SingularInertiaError,
    UnknownNameError,
    UrdfError,
)
from clic.model.native_robot import NativeRobot
from clic.model.urdf import MAX_URDF_BYTES, bundled_urdf_dir, example_robot_data_dir
from clic.model.validation import run_checks
from clic.scenarios.generic import generic_scenario
from clic.scenarios.paper import paper_case
from clic.sim.controllers import make_controller
from clic.sim.run import run
from clic.sim.simulator import Result, Simulator
from tolerances import EXACT

ROOT = Path(__file__).resolve().parents[1]
#: the backends compared with each other (the `backend` fixture runs a test on each)
BOTH = ("python", "native")
# the same closed loop on both backends, seconds long: rounding stays rounding
LOOP_TOL = 1e-8


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b))))


def _py(code: str, timeout: float = 600, **env: str) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter (crash-type cases); it must not die by a signal."""
    import os

    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT, env={**os.environ, **env})
    assert proc.returncode >= 0, f"killed by signal {-proc.returncode}: {proc.stderr[-2000:]}"
    return proc


def _crba(robot: clic.Robot, q: np.ndarray) -> np.ndarray:
    x, S = robot.full_configuration(q), robot.tangent_map(q)
    M = pin.crba(robot.model, robot.model.createData(), x)
    return S.T @ (np.triu(M) + np.triu(M, 1).T) @ S


def _model_against_references(robot: clic.Robot, seed: int = 0, states: int = 5) -> None:
    """Regressor identity against RNEA, M against CRBA, compiled against Python (1e-10)."""
    nat = NativeRobot(robot)
    rng = np.random.default_rng(seed)
    for _ in range(states):
        q = robot.q_ref + rng.uniform(-0.3, 0.3, robot.n)
        dq, ddq, phi1, phi2 = rng.standard_normal((4, robot.n))
        tau = robot.inverse_dynamics(q, dq, ddq)
        assert _rel(robot.regressor(q, dq, ddq, dq) @ robot.theta, tau) < EXACT
        assert _rel(robot.mass_matrix(q), _crba(robot, q)) < EXACT
        Y, Yp, Yo = nat.regressors(q, dq, phi1, phi2)
        assert _rel(Y, robot.regressor(q, dq, phi1, phi2)) < EXACT
        assert _rel(Yp, robot.momentum_regressor(q, dq)) < EXACT
        assert _rel(Yo, robot.remaining_regressor(q, dq)) < EXACT
        assert _rel(nat.forward_dynamics(q, dq, tau), ddq) < 1e-8


# -- severe 1: the tangent map of reordered transmissions; 1-DoF robots; Talos by path -------

@pytest.mark.parametrize("order", list(itertools.permutations(["j1", "j2", "j3"])))
def test_any_transmission_order_gives_the_same_dynamics(tmp_path, order):
    robot = clic.load_robot(write(tmp_path, chain(3, list(order))))
    assert robot.joint_names == list(order)
    _model_against_references(robot)
    assert all(r.passed for r in run_checks(robot, count=10)), run_checks(robot, count=10)


def test_one_dof_robot(tmp_path):
    robot = clic.load_robot(write(tmp_path, chain(1)))
    assert robot.n == 1 and robot.frame_jacobian([0.2], "l1").shape == (6, 1)
    _model_against_references(robot)
    assert all(r.passed for r in run_checks(robot, count=10))


def test_talos_loaded_by_path_has_the_tree_dynamics():
    path = example_robot_data_dir() / "example-robot-data/robots/talos_data/robots/talos_reduced.urdf"
    robot = clic.load_robot(path)
    assert robot.joint_names != [robot.model.names[j] for j in range(1, robot.model.njoints)]
    _model_against_references(robot, states=2)


def test_reordered_transmissions_closed_loop(tmp_path, backend):
    """The generic scenario on a robot listed out of tree order: both backends agree."""
    path = write(tmp_path, chain(2, ["j2", "j1"]))
    sc = generic_scenario(str(path), duration=1.0)
    res = run(sc, "clic", 1000, backend=backend)
    ref = run(sc, "clic", 1000, backend="python")
    for key in ("q", "u", "theta_hat", "e"):
        assert np.all(np.isfinite(res.series[key]))
        assert _rel(res.series[key], ref.series[key]) < LOOP_TOL, key


# -- severe 3: what crosses into the kernel is checked; both backends raise alike ------------

@pytest.mark.parametrize("frame", [-1, -2, 10**8, 1000, "nope", 2.5])
def test_unknown_frame_on_both_backends_is_an_error_not_a_crash(frame):
    proc = _py(f"""
        import clic
        from clic.model.native_robot import NativeRobot
        robot = clic.load_robot("five_bar")
        for model in (robot, NativeRobot(robot)):
            fn = getattr(model, "frame_jacobian", None) or model.frame_jacobian3
            try:
                fn([0.1, 0.2], {frame!r})
            except clic.FrameNotFoundError as exc:
                print("FrameNotFoundError", str(exc)[:60])
        """)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("FrameNotFoundError") == 2, proc.stdout


def test_kernel_checks_frame_ids_itself():
    """Past the Python check, the kernel refuses a bad id with the same error (no crash)."""
    proc = _py("""
        import numpy as np, clic
        from clic.model.native_robot import NativeRobot
        nat = NativeRobot(clic.load_robot("five_bar"))
        for fid in (-1, -2, 10**8, 1000):
            try:
                nat.state.frame_jacobian3(np.array([0.1, 0.2]), fid)
            except clic.FrameNotFoundError as exc:
                print("FrameNotFoundError")
        """)
    assert proc.stdout.split() == ["FrameNotFoundError"] * 4, proc.stdout + proc.stderr


def test_singular_inertia_is_the_same_error_on_both_backends(tmp_path):
    robot = clic.load_robot(write(tmp_path, chain(1, mass="0", ixx="0", iyy="0", izz="0")),
                            check_inertia=False)
    for model in (robot, NativeRobot(robot)):
        with pytest.raises(SingularInertiaError, match="singular"):
            model.forward_dynamics([0.1], [0.0], [1.0])


@pytest.mark.parametrize("dq0", [1e300, -1e300])
def test_overflowing_velocity_is_an_error_on_both_backends(five_bar, dq0):
    nat = NativeRobot(five_bar)
    q, dq = np.array([0.3, -0.5]), np.array([dq0, 0.1])
    for fn in (five_bar.regressor, nat.regressor):
        with pytest.raises(NonFiniteError, match="overflow"):
            fn(q, dq, dq, dq)
    with pytest.raises(NonFiniteError, match="overflow"):
        five_bar.inverse_dynamics(q, dq, dq)
    for fn in (five_bar.forward_dynamics, nat.forward_dynamics):
        with pytest.raises(NonFiniteError, match="overflow"):
            fn(q, dq, np.zeros(2))


@pytest.mark.parametrize("name", ["five_bar", "five_bar_nonparallel", "panda"])
@pytest.mark.parametrize("speed", [1e3, 1e10, 1e100])
def test_large_velocities_agree_and_scale(name, speed):
    """C(q, dq) is linear in dq: at |dq| = 1e10 both backends still give speed x C(q, u)."""
    robot = clic.load_robot(name)
    nat = NativeRobot(robot)
    rng = np.random.default_rng(1)
    q = robot.q_ref + rng.uniform(-0.2, 0.2, robot.n)
    u, w = rng.standard_normal((2, robot.n))
    zero = np.zeros(robot.n)
    C_unit = robot.coriolis_matrix(q, u)
    assert _rel(robot.coriolis_matrix(q, speed * u) / speed, C_unit) < EXACT
    g = robot.gravity(q)
    for model in (robot, nat):
        Y = model.regressor(q, speed * u, zero, w) @ robot.theta
        coriolis = (Y - g - robot.friction(q, speed * u)) / speed
        assert _rel(coriolis, C_unit @ w) < EXACT
    big = speed * u
    assert _rel(nat.regressor(q, big, w, w), robot.regressor(q, big, w, w)) < EXACT
    Yp, Yo = nat.regressors(q, big, w, w)[1:]
    assert _rel(Yp, robot.momentum_regressor(q, big)) < EXACT
    if speed <= 1e10:  # (C^T dq) grows as speed^2
        assert _rel(Yo, robot.remaining_regressor(q, big)) < EXACT


# -- bad input at every public entry point ------------------------------------------------

ROBOT_CALLS = {
    "mass_matrix": lambda r, q, v: r.mass_matrix(q),
    "coriolis_matrix": lambda r, q, v: r.coriolis_matrix(q, v),
    "gravity": lambda r, q, v: r.gravity(q),
    "friction": lambda r, q, v: r.friction(q, v),
    "nonlinear_effects": lambda r, q, v: r.nonlinear_effects(q, v),
    "inverse_dynamics": lambda r, q, v: r.inverse_dynamics(q, v, v),
    "forward_dynamics": lambda r, q, v: r.forward_dynamics(q, v, v),
    "regressor": lambda r, q, v: r.regressor(q, v, v, v),
    "regressor_full": lambda r, q, v: r.regressor_full(q, v, v, v),
    "momentum_regressor": lambda r, q, v: r.momentum_regressor(q, v),
    "remaining_regressor": lambda r, q, v: r.remaining_regressor(q, v),
    "frame_jacobian": lambda r, q, v: r.frame_jacobian(q, "P"),
    "frame_position": lambda r, q, v: r.frame_position(q, "P"),
    "frame_placement": lambda r, q, v: r.frame_placement(q, "P"),
    "full_configuration": lambda r, q, v: r.full_configuration(q),
    "tangent_map": lambda r, q, v: r.tangent_map(q),
    "closure_residual": lambda r, q, v: r.closure_residual(q),
    "acceleration_bias": lambda r, q, v: r.acceleration_bias(q, v),
}
NATIVE_CALLS = {
    "regressor": lambda r, q, v: r.regressor(q, v, v, v),
    "regressors": lambda r, q, v: r.regressors(q, v, v, v),
    "forward_dynamics": lambda r, q, v: r.forward_dynamics(q, v, v),
    "full_configuration": lambda r, q, v: r.full_configuration(q),
    "frame_jacobian3": lambda r, q, v: r.frame_jacobian3(q, "P"),
}
GOOD = np.array([0.1, 0.2])
BAD = {"nan": (np.array([np.nan, 0.2]), NonFiniteError), "inf": (np.array([0.1, np.inf]), NonFiniteError),
       "short": (np.array([0.1]), ShapeError), "matrix": (np.ones((2, 2)), ShapeError),
       "text": ("abc", ValueError)}


@pytest.mark.parametrize("kind", sorted(BAD))
@pytest.mark.parametrize("call", sorted(ROBOT_CALLS))
def test_robot_entry_points_refuse_bad_arrays(five_bar, call, kind):
    bad, error = BAD[kind]
    fn = ROBOT_CALLS[call]
    with pytest.raises(error):
        fn(five_bar, bad, GOOD)
    if call not in ("mass_matrix", "gravity", "full_configuration", "tangent_map",
                    "closure_residual", "frame_jacobian", "frame_position", "frame_placement"):
        with pytest.raises(error):
            fn(five_bar, GOOD, bad)


@pytest.mark.parametrize("kind", sorted(BAD))
@pytest.mark.parametrize("call", sorted(NATIVE_CALLS))
def test_native_entry_points_refuse_bad_arrays(five_bar, call, kind):
    bad, error = BAD[kind]
    nat = NativeRobot(five_bar)
    with pytest.raises(error):
        NATIVE_CALLS[call](nat, bad, GOOD)
    if call not in ("full_configuration", "frame_jacobian3"):
        with pytest.raises(error):
            NATIVE_CALLS[call](nat, GOOD, bad)


@pytest.mark.parametrize("kind", ["nan", "short"])
def test_controller_steps_refuse_bad_measurements(backend, kind):
    bad, error = BAD[kind]
    sc = paper_case(1)
    for name in ("clic", "adaptive", "ct"):
        ctrl = make_controller(name, sc, sc.load_robot(), 1e-3, backend)
        with pytest.raises(error):
            ctrl.reset(0.0, bad, GOOD, GOOD)
        ctrl.reset(0.0, GOOD, GOOD, GOOD)
        for args in ((bad, GOOD, GOOD), (GOOD, bad, GOOD), (GOOD, GOOD, bad)):
            with pytest.raises(error):
                ctrl.step(0.001, *args)


def test_simulator_options_are_checked(backend):
    sc = paper_case(1)
    plant = sc.load_robot()
    ctrl = make_controller("clic", sc, sc.load_robot(), 1e-3, backend)

    def sim(**kw):  # type: ignore[no-untyped-def]
        return Simulator(plant, ctrl, sc.impedance, sc.force, sc.frame, backend=backend, **kw)

    for limit in (-1.0, 0.0, np.nan, np.inf, [1.0, -1.0]):
        with pytest.raises(InvalidGainError, match="torque_limit"):
            sim(torque_limit=limit)
    with pytest.raises(ShapeError, match="torque_limit"):
        sim(torque_limit=[1.0, 2.0, 3.0])
    for every in (0, -1, 1.5, True):
        with pytest.raises(InvalidGainError, match="log_every"):
            sim(log_every=every)
    for dt in (0.0, -1e-3, np.nan):
        with pytest.raises(InvalidGainError):
            sim(dt=dt)
    for sub in (0, 1.5, "2", 10**6):
        with pytest.raises(InvalidGainError, match="substeps"):
            sim(substeps=sub)
    with pytest.raises(FrameNotFoundError):
        Simulator(plant, ctrl, sc.impedance, sc.force, "nope", backend=backend)
    s = sim()
    for q0, error in ((BAD["nan"][0], NonFiniteError), (BAD["short"][0], ShapeError)):
        with pytest.raises(error):
            s.run(q0, GOOD, 0.1)
    for duration in (0.0, -1.0, np.nan, np.inf):
        with pytest.raises(InvalidGainError, match="duration"):
            s.run(GOOD, GOOD, duration)


def test_run_options_are_checked(backend):
    sc = paper_case(1)
    for duration in (0.0, -2.0, np.nan):
        with pytest.raises(InvalidGainError, match="duration"):
            run(sc, "clic", duration=duration, backend=backend)
    for rate in (0.0, -10.0, np.nan):
        with pytest.raises(InvalidGainError, match="rate_hz"):
            run(sc, "clic", rate_hz=rate, duration=0.1, backend=backend)
    for gain in ({"gamma": np.nan}, {"gamma": -1.0}, {"k2": [1.0, -1.0]}, {"rho": 0.0}):
        with pytest.raises(InvalidGainError):
            run(sc, "clic", duration=0.1, backend=backend, **gain)
    with pytest.raises(UnknownNameError, match="unknown controller"):
        run(sc, "pid", duration=0.1, backend=backend)
    with pytest.raises(FrameNotFoundError):
        generic_scenario("double_pendulum", frame="nope")


# -- divergence: one SimulationError, naming the time, on both backends ----------------------

def _failure(backend: str, **kw) -> SimulationError:  # type: ignore[no-untyped-def]
    with pytest.raises(SimulationError) as exc:
        run(paper_case(1), "clic", backend=backend, **kw)
    return exc.value


def test_rate_too_low_is_stopped_by_the_guard_on_both_backends():
    errors = [_failure(b, rate_hz=1.0) for b in BOTH]
    msgs = [str(e) for e in errors]
    for e, msg in zip(errors, msgs, strict=True):
        assert "diverged at t=2.0000 s" in msg and "outside its limits" in msg, msg
        # the sampled-data bound of the stiffest joint: dt k2 / m = 1 s x 2 / 0.824 kg m^2
        assert e.time == 2.0 and "outside its limits" in e.reason and ". Likely" not in e.reason
        assert e.hint.startswith("the control rate 1 Hz is too low for the gains: dt k / m = 2.43 "
                                 "on joint q1"), e.hint
    assert msgs[0] == msgs[1]


def test_absurd_learning_rate_is_one_error_on_both_backends():
    msgs = [str(_failure(b, duration=2.0, gamma=1e12)) for b in BOTH]
    assert msgs[0] == msgs[1] and "diverged at t=0.0020 s" in msgs[0], msgs


def test_guard_can_be_disabled_and_then_the_failure_is_still_one_error():
    sc = paper_case(1)
    for backend in BOTH:
        ctrl = make_controller("clic", sc, sc.load_robot(), 1.0, backend)
        sim = Simulator(sc.load_robot(), ctrl, sc.impedance, sc.force, sc.frame, dt=1.0,
                        backend=backend, guard=None)
        with pytest.raises(SimulationError, match=r"clic: the closed loop failed at t=\d"):
            sim.run(sc.q0, sc.dq0, 18.0)


def test_animate_with_a_rate_too_low_is_one_line_and_exit_2():
    proc = subprocess.run([sys.executable, "scripts/animate.py", "--rate", "1", "--no-wait"],
                          capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert lines[-1].startswith("error: clic: the closed loop diverged at t="), lines
    assert "Traceback" not in proc.stderr


# -- log decimation: metrics on the full-rate signal ------------------------------------------

def test_log_every_keeps_every_kth_tick_and_full_rate_metrics(backend):
    full = run(paper_case(2), "clic", 1000, duration=2.5, backend=backend)
    thin = run(paper_case(2), "clic", 1000, duration=2.5, backend=backend, log_every=7)
    assert full.t.size == 2501 and thin.params["ticks"] == 2501
    assert thin.t.size == len(range(0, 2501, 7)) + 1 and thin.t[-1] == full.t[-1]
    np.testing.assert_array_equal(thin.q, full.q[np.r_[0:2501:7, 2500]])
    assert thin.metrics() == full.metrics()
    s = full.series
    from clic.sim.metrics import compute_metrics

    batch = compute_metrics(s["t"], s["e"], s["u"], s["theta_hat"], full.theta_true, full.T_e)
    for key, value in full.metrics().items():
        assert value == (batch[key] if value is None else pytest.approx(batch[key], rel=1e-12)), key


# -- impossible models are refused at load ----------------------------------------------------

IMPOSSIBLE = {
    "negative mass": (2, dict(mass="-1.0"), "link 'l1' has a negative mass"),
    "negative inertia": (2, dict(izz="-0.02"), "not positive semidefinite"),
    "triangle inequality": (2, dict(ixx="0.001", iyy="0.001", izz="0.5"), "triangle inequality"),
    "inertia without mass": (2, dict(mass="0"), "but no mass"),
    "massless chain": (1, dict(mass="0", ixx="0", iyy="0", izz="0"), "move no mass"),
}


@pytest.mark.parametrize("case", sorted(IMPOSSIBLE))
def test_physically_impossible_models_are_refused(tmp_path, case):
    n, kw, message = IMPOSSIBLE[case]
    path = write(tmp_path, chain(n, **kw))
    with pytest.raises(UrdfError, match=message) as exc:
        clic.load_robot(path)
    assert "check_inertia=False" in str(exc.value)
    if case == "negative mass":  # Pinocchio cannot represent it: refused all the same
        with pytest.raises(UrdfError, match="cannot represent"):
            clic.load_robot(path, check_inertia=False)
    else:
        clic.load_robot(path, check_inertia=False)  # the opt-out
    proc = subprocess.run([sys.executable, "scripts/validate_model.py", "--robot", str(path)],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 2 and message.split()[-1] in proc.stderr
    assert "Traceback" not in proc.stderr


def test_zero_joint_axis_is_refused_always(tmp_path):
    path = write(tmp_path, chain(2, axis="0 0 0"))
    for check in (True, False):
        with pytest.raises(UrdfError, match="joint 'j1' has the zero <axis"):
            clic.load_robot(path, check_inertia=check)


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e400"])
def test_non_finite_inertial_is_refused(tmp_path, value):
    text = chain(2).replace('<mass value="1.0"/>', f'<mass value="{value}"/>', 1)
    with pytest.raises(UrdfError, match="link 'l1' has non-finite numbers in <inertial>"):
        clic.load_robot(write(tmp_path, text), check_inertia=False)


def test_a_link_urdfdom_drops_is_caught_by_the_second_reader(tmp_path):
    # four numbers in rpy: urdfdom drops the whole inertial (mass 0), yourdfpy reads mass 1
    text = chain(2).replace('<origin xyz="0.15 0.01 0" rpy="0 0 0"/><mass',
                            '<origin xyz="0.15 0.01 0" rpy="0 0 0 1"/><mass', 1)
    with pytest.raises(UrdfError, match=r"differs from the file.*body of joint 'j1'.*mass 0 "):
        clic.load_robot(write(tmp_path, text))


def test_every_known_robot_reads_alike_in_both_readers():
    from clic.model.consistency import READER_TOL, compare_readers, read_reference
    from clic.model.urdf import parse_urdf, resolve_robot

    for name in clic.known_robots():
        doc = parse_urdf(resolve_robot(name).path)
        cmp = compare_readers(read_reference(doc), pin.buildModelFromXML(doc.xml))
        assert cmp.error < READER_TOL, (name, cmp)


def test_too_many_joints_is_refused_before_any_work(tmp_path):
    with pytest.raises(UrdfError, match="257 movable joints; clic supports up to 256"):
        clic.load_robot(write(tmp_path, chain(257)))


# -- hostile URDF files --------------------------------------------------------------------

FIVE_BAR = (bundled_urdf_dir() / "five_bar.urdf").read_text()
LAUGHS = ('<!DOCTYPE robot [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">'
          '<!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;">]>')


@pytest.mark.parametrize("encoding", ["utf-8", "utf-16", "utf-16-be"])
def test_billion_laughs_and_entities_are_refused_in_any_encoding(tmp_path, encoding):
    body = FIVE_BAR.split("?>", 1)[1].replace('name="five_bar"', 'name="&c;"', 1)
    text = f'<?xml version="1.0" encoding="{encoding.upper()}"?>\n{LAUGHS}{body}'
    path = tmp_path / "laughs.urdf"
    path.write_bytes(text.encode(encoding))
    with pytest.raises(UrdfError, match="DTDs and entity declarations are not allowed"):
        clic.load_robot(path)


def test_utf16_urdf_without_dtd_loads(tmp_path):
    path = tmp_path / "u16.urdf"
    path.write_bytes(FIVE_BAR.replace('<?xml version="1.0"?>',
                                      '<?xml version="1.0" encoding="UTF-16"?>').encode("utf-16"))
    assert clic.load_robot(path).n == 2


def test_huge_file_is_refused_before_it_is_read(tmp_path):
    path = tmp_path / "huge.urdf"
    with open(path, "wb") as fh:  # sparse: no disk used
        fh.truncate(MAX_URDF_BYTES + 1)
    with pytest.raises(UrdfError, match="is not a URDF"):
        clic.load_robot(path)


# -- result files -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def saved_result(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("res") / "run.npz"
    run(paper_case(1), "clic", 1000, duration=0.3).save(path)
    return path


def _damaged(src: Path, dst: Path, kind: str) -> Path:
    data = src.read_bytes()
    if kind == "truncated":
        dst.write_bytes(data[: len(data) // 2])
    elif kind == "empty":
        dst.write_bytes(b"")
    elif kind == "bit-flipped":
        flip = bytearray(data)
        flip[len(flip) // 2] ^= 0x10
        dst.write_bytes(bytes(flip))
    elif kind == "other schema":
        np.savez(dst, a=np.zeros(3))
    elif kind == "missing series":
        with np.load(src) as d:
            arrays = {k: d[k] for k in d.files if k != "e"}
        np.savez(dst, **arrays)
    elif kind == "ragged series":
        with np.load(src) as d:
            arrays = {k: d[k] for k in d.files}
        arrays["u"] = arrays["u"][:-3]
        np.savez(dst, **arrays)
    elif kind == "bad params":
        with np.load(src) as d:
            arrays = {k: d[k] for k in d.files}
        arrays["params"] = np.array("{not json")
        np.savez(dst, **arrays)
    elif kind == "not a file":
        dst.mkdir()
    return dst


@pytest.mark.parametrize("kind", ["truncated", "empty", "bit-flipped", "other schema",
                                  "missing series", "ragged series", "bad params", "not a file",
                                  "missing"])
def test_result_load_refuses_damaged_files(saved_result, tmp_path, kind):
    path = tmp_path / "bad.npz"
    if kind != "missing":
        _damaged(saved_result, path, kind)
    with pytest.raises(ResultFileError, match=str(path)):
        Result.load(path)


def test_result_load_does_not_allocate_what_a_forged_header_asks(saved_result, tmp_path):
    """A member whose header claims 3.7 GiB while its data is small is refused before reading."""
    import tracemalloc

    with np.load(saved_result) as d:
        arrays = {k: d[k] for k in d.files}
    path = tmp_path / "forged.npz"
    np.savez(path, **arrays)  # stored (uncompressed) members: the header is plain bytes
    data = bytearray(path.read_bytes())
    start = data.find(b"{'descr': '<f8', 'fortran_order': False, 'shape': (%d, 2)" % arrays["q"].shape[0])
    end = data.find(b"}", start) + 1
    assert start > 0
    forged = b"{'descr': '<f8', 'fortran_order': False, 'shape': (231000000, 2), }"
    data[start:end] = forged.ljust(end - start)  # the header's padding leaves room
    path.write_bytes(bytes(data))
    tracemalloc.start()
    with pytest.raises(ResultFileError):
        Result.load(path)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 50e6


def test_result_load_refuses_more_than_the_memory_allowed(saved_result):
    with pytest.raises(ResultFileError, match="max_bytes"):
        Result.load(saved_result, max_bytes=1000)
    assert Result.load(saved_result).t.size == 301


def test_saved_result_round_trips(saved_result):
    res = Result.load(saved_result)
    with zipfile.ZipFile(saved_result) as z:
        assert "schema.npy" in z.namelist()
    assert res.params["metrics"]["T_e"] is None and json.dumps(res.params)
    assert res.metrics() == res.params["metrics"]


def test_saving_is_atomic(tmp_path, monkeypatch):
    """A failure while writing leaves the old file and no temporary file."""
    result = run(paper_case(1), "clic", 1000, duration=0.05)
    path = result.save(tmp_path / "r.npz")
    before = path.read_bytes()

    def boom(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez_compressed", boom)
    with pytest.raises(KeyboardInterrupt):
        result.save(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.npz"]


class _BadForce:
    """The paper's force, but NaN (or of the wrong shape) from t_bad on."""

    def __init__(self, t_bad: float, shape: bool = False) -> None:
        self.t_bad, self.shape = t_bad, shape

    def __call__(self, t: float) -> np.ndarray:
        from clic.world.profiles import PaperForce

        f = PaperForce()(t)
        if t >= self.t_bad:
            return np.zeros(2) if self.shape else np.full(3, np.nan)
        return f


@pytest.mark.parametrize("shape", [False, True])
def test_a_bad_force_profile_fails_at_the_same_tick_on_both_backends(shape):
    sc = paper_case(1)
    sc.force = _BadForce(1.2345, shape)
    errors = []
    for backend in BOTH:
        with pytest.raises(SimulationError) as exc:
            run(sc, "clic", 1000, duration=3.0, backend=backend)
        errors.append(str(exc.value))
    # the RK4 stage at t + h of the tick at 1.234 s meets the NaN first; a wrong shape is
    # met when the force is sampled (the compiled loop samples a chunk ahead)
    if shape:
        assert all("shape (2,)" in e for e in errors), errors
    else:
        assert all("failed at t=1.2340 s" in e for e in errors), errors


def test_sum_of_sines_is_checked():
    from clic.control.trajectory import SumOfSines

    ones = np.ones((2, 2))
    with pytest.raises(NonFiniteError):
        SumOfSines(np.array([np.nan, 0.0]), ones, ones, ones)
    with pytest.raises(InvalidGainError):
        SumOfSines(np.zeros(2), ones, -ones, ones)
    with pytest.raises(ShapeError):
        SumOfSines(np.zeros(3), ones, ones, ones)
