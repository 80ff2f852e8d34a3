"""Identification from logs (clic.identify): synthetic logs from clic's own simulator, on
plants that differ from the URDF (noise, Coulomb friction, armature), whose truth is known;
the readers and the checks of a real log's faults; the program."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from clic import load_robot
from clic.cli.identify import main as identify_main
from clic.errors import InvalidArgumentError, ShapeError, UrdfError
from clic.identify import JointLog, fit, prepare, read_log
from clic.identify.logs import velocity_from_positions
from clic.scenarios import get
from clic.scenarios.generic import generic_scenario
from clic.sim.backend import resolve
from clic.sim.run import run
from clic.sim.scenario import with_realism
from clic.world.plant import PlantChanges
from tolerances import EXACT

#: relative parameter error of an exact log (no noise), the filtered form: its rows are exact,
#: W theta = y (measured 4e-5 on the Panda, 2e-6 on the five-bar)
EXACT_LOG = 1e-3
#: with the typical sensors, velocity from q (measured 1.4e-3 filtered, 2.1e-2 classic)
NOISY_LOG = {"filtered": 5e-3, "classic": 5e-2}


def _log(result, robot, measured: bool = True) -> JointLog:
    s = result.series
    q, dq = (s["q_meas"], s["dq_meas"]) if measured else (s["q"], s["dq"])
    return JointLog(s["t"], q, dq, s["u"], tuple(robot.joint_names), s["tau_e"], "simulated")


def _npz(result, robot, path):
    """An exact run's log written as an NPZ file (the applied torque, tau_e); its path."""
    s = result.series
    np.savez(path, t=s["t"], q=s["q"], dq=s["dq"], tau=s["u"], tau_e=s["tau_e"],
             joint_names=np.array(robot.joint_names))
    return path


def _split(log: JointLog, holdout: float = 0.3) -> tuple[JointLog, JointLog]:
    cut = int(round(log.t.size * (1 - holdout)))
    return log.part(0, cut), log.part(cut, log.t.size)


@pytest.fixture(scope="module")
def panda_run():
    """The generic Panda task on a plant with Coulomb friction 0.3 N m and armature 0.1 (the
    model's columns), with and without the typical sensors."""
    sc = generic_scenario("panda", duration=12.0, friction="viscous+coulomb", armature=True)
    sc = dataclasses.replace(sc, changes=PlantChanges(coulomb=0.3, armature=0.1))
    return sc, run(sc, "clic"), run(with_realism(sc, noise=1.0), "clic")


def _relative(theta, truth) -> float:
    return float(np.linalg.norm(theta - truth) / np.linalg.norm(truth))


def test_an_exact_log_gives_the_plant_parameters(panda_run) -> None:
    sc, exact, _ = panda_run
    robot = sc.load_robot()
    truth = exact.series["theta_plant"][-1]
    train, check = _split(_log(exact, robot))
    res = fit(robot, resolve("auto").dynamics(robot), train, check, "filtered", held=True)
    assert res.rank == len(res.names)
    assert _relative(res.theta, truth) < EXACT_LOG
    names = dict(zip(res.names, res.theta, strict=True))
    assert names["Ia_panda_joint4"] == pytest.approx(0.1, rel=0.05)
    assert names["fc_panda_joint4"] == pytest.approx(0.3, rel=0.05)


@pytest.mark.parametrize("form", ["filtered", "classic"])
def test_a_noisy_log_gives_the_plant_parameters_within_a_few_sigma(panda_run, form: str) -> None:
    sc, _, noisy = panda_run
    robot = sc.load_robot()
    truth = noisy.series["theta_plant"][-1]
    train, check = _split(_log(noisy, robot))
    res = fit(robot, resolve("auto").dynamics(robot), train, check, form, held=True,
              velocity="position")
    assert _relative(res.theta, truth) < NOISY_LOG[form]
    z = np.abs(res.theta - truth) / res.sigma
    assert np.median(z) < 1.0 and np.mean(z < 5.0) >= 0.95
    assert res.rms_holdout.mean() < 0.05


def test_the_two_forms_agree(panda_run) -> None:
    sc, _, noisy = panda_run
    robot = sc.load_robot()
    dyn = resolve("auto").dynamics(robot)
    train, check = _split(_log(noisy, robot))
    a = fit(robot, dyn, train, check, "filtered", held=True, velocity="position")
    b = fit(robot, dyn, train, check, "classic", held=True, velocity="position")
    both = np.hypot(a.sigma, b.sigma)
    assert np.mean(np.abs(a.theta - b.theta) < 5.0 * both) >= 0.9
    assert np.abs(a.rms_holdout - b.rms_holdout).max() < 0.01


def test_the_five_bar_closed_chain_is_identified_through_S() -> None:
    """The paper's Case 1 (its force (38) logged as tau_e): the six inertial base parameters and
    the two viscous frictions of the closed chain."""
    sc = get("paper1")
    r = run(sc, "clic")
    robot = load_robot("five_bar")
    truth = robot.parametrisation().theta_true
    train, check = _split(_log(r, robot, measured=False))
    res = fit(robot, resolve("auto").dynamics(robot), train, check, "filtered", held=True)
    assert res.rank == len(res.names)
    assert _relative(res.theta, truth) < EXACT_LOG
    assert res.rms_holdout.max() < 0.01


def test_clic_started_from_an_identification_learns_faster(panda_run) -> None:
    """CLIC's theta_hat(0) from the identified parameters against the scenario's start."""
    sc, _, noisy = panda_run
    robot = sc.load_robot()
    train, check = _split(_log(noisy, robot))
    res = fit(robot, resolve("auto").dynamics(robot), train, check, "filtered", held=True,
              velocity="position")
    short = dataclasses.replace(sc, duration=4.0)
    start = run(short, "clic")
    identified = run(dataclasses.replace(short, theta_hat0=res.theta), "clic")
    m0, m1 = start.params["metrics"], identified.params["metrics"]
    assert m1["theta_rel_error"] < 0.1 * m0["theta_rel_error"]
    assert m1["e_rms"] < m0["e_rms"]


def test_prepare_drops_repeats_resamples_and_refuses_bad_logs() -> None:
    t = np.concatenate([np.arange(0, 1, 1e-3), [0.999], np.arange(1, 2, 1e-3)])
    n = 2
    q = np.sin(np.outer(t, [1.0, 2.0]))
    log = JointLog(t, q, np.cos(np.outer(t, [1.0, 2.0])), q * 3, ("a", "b"))
    out, prep = prepare(log)
    assert prep.repeats_dropped == 1 and prep.rate_hz == 1000.0
    assert np.allclose(np.diff(out.t), 1e-3) and out.n == n
    bad = JointLog(t[::-1].copy(), q, q, q, ("a", "b"))
    with pytest.raises(InvalidArgumentError, match="time goes back"):
        prepare(bad)
    nan = q.copy()
    nan[5, 1] = np.nan
    with pytest.raises(InvalidArgumentError, match="NaN"):
        prepare(JointLog(np.arange(t.size) * 1e-3, nan, q, q, ("a", "b")))
    with pytest.raises(InvalidArgumentError, match="radians"):
        prepare(JointLog(np.arange(t.size) * 1e-3, q * 180.0 / np.pi * 10, q, q, ("a", "b")))
    with pytest.raises(InvalidArgumentError, match="no column for joints"):
        log.ordered(["a", "c"])


def test_csv_npz_and_folder_logs_read_the_same(tmp_path) -> None:
    t = np.arange(0, 0.05, 1e-3)
    q = np.outer(t, [1.0, -2.0])
    log = JointLog(t, q, q + 1, q + 2, ("j1", "j2"))
    header = ["t"] + [f"{k}.{j}" for k in ("q", "dq", "tau") for j in log.joint_names]
    body = np.column_stack([t, log.q, log.dq, log.tau])
    csv_path = tmp_path / "log.csv"
    csv_path.write_text(",".join(header) + "\n" + "\n".join(
        ",".join(repr(float(x)) for x in row) for row in body) + "\n")
    npz_path = tmp_path / "log.npz"
    np.savez(npz_path, t=t, q=log.q, dq=log.dq, tau=log.tau, joint_names=np.array(["j1", "j2"]))
    folder = tmp_path / "rbt_log"
    folder.mkdir()
    for name, arr in (("time", t[:, None]), ("positions", log.q), ("velocity", log.dq),
                      ("torques", log.tau)):
        (folder / f"traj_{name}.txt").write_text("\n".join(repr(float(x)) for x in arr.reshape(-1)))
    for path in (csv_path, npz_path, folder):
        got = read_log(path, ["j1", "j2"])
        for key in ("t", "q", "dq", "tau"):
            assert np.array_equal(getattr(got, key), getattr(log, key)), (path, key)
    (tmp_path / "short.csv").write_text("t,q.j1\n0,1\n")
    with pytest.raises(InvalidArgumentError, match=r"missing columns \['dq.j1', 'tau.j1'\]"):
        read_log(tmp_path / "short.csv")
    with pytest.raises(InvalidArgumentError, match="does not exist"):
        read_log(tmp_path / "none.csv")


def test_a_robot_without_its_hand() -> None:
    whole, bare = load_robot("panda"), load_robot("panda", without=["panda_hand"])
    assert bare.n == whole.n == 7 and "panda_hand_tcp" not in bare.frame_names
    m = {r: r.parametrisation() for r in (whole, bare)}
    mass = lambda r: r.description.model.inertias[7].mass  # noqa: E731  (link 7 with what it carries)
    assert mass(whole) - mass(bare) == pytest.approx(0.73 + 0.015 * 2, abs=0.02)
    assert len(m[whole].names) == len(m[bare].names)
    with pytest.raises(UrdfError, match="no link"):
        load_robot("panda", without=["gripper"])
    with pytest.raises(UrdfError, match="root link"):
        load_robot("panda", without=["panda_link0"])


def test_clic_identify_writes_the_parameters_and_the_report(panda_run, tmp_path) -> None:
    sc, exact, _ = panda_run
    robot = sc.load_robot()
    path = _npz(exact, robot, tmp_path / "log.npz")
    out = tmp_path / "out"
    assert identify_main([str(path), "--robot", "panda", "--friction", "viscous+coulomb",
                          "--armature", "--held-torque", "--out", str(out),
                          "--no-figure"]) == 0
    doc = json.loads((out / "identification.json").read_text())
    assert set(doc["forms"]) == {"filtered", "classic"}
    filtered = doc["forms"]["filtered"]
    assert [p["name"] for p in filtered["parameters"]] == list(robot.parametrisation().names)
    assert filtered["rms_holdout_mean"] < 0.05
    assert "held out" in (out / "identification.md").read_text()
    assert identify_main([str(tmp_path / "nothing.csv"), "--out", str(out)]) == 2
    # the consistent fit written as a URDF loads as the robot its JSON gives
    assert identify_main([str(path), "--robot", "panda", "--friction", "viscous+coulomb",
                          "--held-torque", "--form", "classic", "--consistent", "--urdf",
                          "--out", str(out), "--no-figure"]) == 0
    from_json = load_robot("panda", friction="viscous+coulomb",
                           parameters=out / "identification.json")
    from_urdf = load_robot(out / "identified_classic.urdf", friction="viscous+coulomb")
    q = from_json.q_ref + 0.2
    np.testing.assert_allclose(from_urdf.mass_matrix(q), from_json.mass_matrix(q), atol=EXACT)
    np.testing.assert_allclose(from_urdf.gravity(q), from_json.gravity(q), atol=EXACT)


def test_a_robot_loaded_with_its_identified_parameters(panda_run, tmp_path) -> None:
    """clic-identify --consistent's file loads as the robot's parameters: its base parameters
    are the consistent fit's, and parameters no real body could have are refused."""
    pytest.importorskip("cvxpy")
    sc, exact, _ = panda_run
    robot = sc.load_robot()
    s = exact.series
    path = _npz(exact, robot, tmp_path / "log.npz")
    out = tmp_path / "out"
    kw = {"friction": "viscous+coulomb", "armature": True}
    assert identify_main([str(path), "--friction", kw["friction"], "--armature", "--held-torque",
                          "--consistent", "--form", "filtered", "--out", str(out),
                          "--no-figure"]) == 0
    file = out / "identification.json"
    fit_ = json.loads(file.read_text())["forms"]["filtered"]["consistent"]
    mine = load_robot("panda", **kw, parameters=file)
    assert np.allclose(mine.theta, list(fit_["base"].values()), rtol=1e-9, atol=1e-12)
    assert _relative(mine.theta, s["theta_plant"][-1]) < EXACT_LOG * 10
    with pytest.raises(InvalidArgumentError, match="another robot"):
        load_robot("panda", parameters=file)  # no Coulomb, no armature columns
    bad = np.array(fit_["full"])
    bad[4] = -1.0  # Ixx of the first body
    with pytest.raises(UrdfError, match="positive|triangle"):
        load_robot("panda", **kw, parameters=bad)
    with pytest.raises(ShapeError, match="parameters given"):
        load_robot("panda", **kw, parameters=bad[:-1])


def test_the_consistent_fit_is_physical_and_explains_the_data(panda_run) -> None:
    """Every body's pseudo-inertia positive semidefinite; on a noisy log of a plant whose
    parameters are physical, as good as the unconstrained fit held out (within 5 %), and the
    plant's armature and Coulomb friction recovered."""
    pytest.importorskip("cvxpy")
    from clic.identify.consistent import INCONSISTENT_RTOL, pseudo_inertia_eigenvalues

    sc, _, noisy = panda_run
    robot = sc.load_robot()
    truth = noisy.series["theta_plant"][-1]
    train, check = _split(_log(noisy, robot))
    res = fit(robot, resolve("auto").dynamics(robot), train, check, "filtered", held=True,
              velocity="position", physical=True)
    c = res.consistent
    ev = pseudo_inertia_eigenvalues(c["pi"], len(res.bodies))
    assert (ev.min(axis=1) >= -INCONSISTENT_RTOL * np.abs(ev).max(axis=1) - 1e-9).all()
    assert np.mean(c["rms_holdout"]) <= 1.05 * np.mean(res.rms_holdout)
    assert _relative(c["theta"], truth) < NOISY_LOG["filtered"] * 4
    names = dict(zip(res.names, c["theta"], strict=True))
    assert names["Ia_panda_joint4"] == pytest.approx(0.1, rel=0.05)
    assert res.to_json()["consistent"]["status"] == "optimal"


@pytest.mark.parametrize("version", [1, 2])
def test_ros_bags_map_joint_states_by_name(tmp_path, version: int) -> None:
    """A sensor_msgs/JointState topic of a ROS 1 and a ROS 2 bag, its joints in another order
    than the robot's, written with rosbags."""
    pytest.importorskip("rosbags")
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if version == 1 else Stores.ROS2_HUMBLE)
    types = store.types
    state, header, stamp = (types[k] for k in ("sensor_msgs/msg/JointState",
                                               "std_msgs/msg/Header", "builtin_interfaces/msg/Time"))
    t = np.arange(20) * 1e-3
    q = np.outer(t, [1.0, -2.0])

    def message(k: int):  # the bag's order is (b, a)
        head = dict(stamp=stamp(sec=0, nanosec=int(round(t[k] * 1e9))), frame_id="")
        if version == 1:
            head["seq"] = k
        return state(header=header(**head), name=["b", "a"], position=q[k, ::-1].copy(),
                     velocity=np.array([2.0, 1.0]), effort=np.array([4.0, 3.0]))

    if version == 1:
        from rosbags.rosbag1 import Writer

        path = tmp_path / "log.bag"
        writer, serialize = Writer(path), store.serialize_ros1
    else:
        from rosbags.rosbag2 import Writer

        path = tmp_path / "bag"
        writer, serialize = Writer(path, version=9), store.serialize_cdr
    with writer as w:
        conn = w.add_connection("/joint_states", state.__msgtype__, typestore=store)
        for k in range(t.size):
            w.write(conn, int(round(t[k] * 1e9)) + 1, serialize(message(k), state.__msgtype__))
    log = read_log(path, ["a", "b"])
    assert np.allclose(log.t, t, atol=1e-12) and np.allclose(log.q, q, atol=1e-15)
    assert np.array_equal(log.dq[0], [1.0, 2.0]) and np.array_equal(log.tau[0], [3.0, 4.0])
    with pytest.raises(InvalidArgumentError, match=r"no joints \['c'\]"):
        read_log(path, ["a", "c"])
    with pytest.raises(InvalidArgumentError, match="no JointState topic '/other'"):
        read_log(path, ["a", "b"], topic="/other")


def test_a_log_on_the_clock_of_the_epoch_is_read_as_any() -> None:
    t = 1.7e9 + np.arange(2000) * 1e-3
    q = np.sin(np.outer(t - t[0], [1.0, 2.0]))
    out, prep = prepare(JointLog(t, q, q, q, ("a", "b")))
    assert prep.repeats_dropped == 0 and out.t.size == 2000 and prep.rate_hz == 1000.0


def test_a_gap_cuts_the_log_instead_of_being_interpolated() -> None:
    """An exact log of the double pendulum (no URDF joint limits) with a 0.4 s gap: cut into two
    segments, each identified on its own, the parameters as without the gap."""
    sc = generic_scenario("double_pendulum", duration=8.0)
    r = run(sc, "clic")
    robot = sc.load_robot()
    full = _log(r, robot, measured=False)
    gap = (full.t > 3.0) & (full.t < 3.4)
    holed = JointLog(full.t[~gap], full.q[~gap], full.dq[~gap], full.tau[~gap],
                     full.joint_names, full.tau_e[~gap])
    log, prep = prepare(holed, lower=robot.lower, upper=robot.upper)
    assert len(log.breaks) == 1 and "2 segments" in prep.describe()
    assert velocity_from_positions(log).breaks == log.breaks  # never differentiated across it
    truth = r.series["theta_plant"][-1]
    res = fit(robot, resolve("auto").dynamics(robot), log, None, "filtered", held=True)
    assert _relative(res.theta, truth) < EXACT_LOG


def test_fit_refuses_nan_by_name() -> None:
    robot = load_robot("double_pendulum")
    t = np.arange(500) * 1e-3
    q = np.zeros((500, 2))
    q[7, 1] = np.nan
    with pytest.raises(InvalidArgumentError, match="q holds NaN"):
        fit(robot, robot, JointLog(t, q, q, q, tuple(robot.joint_names)))
