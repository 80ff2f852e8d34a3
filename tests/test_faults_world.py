"""The fault suite of the world, the results and the diagnoses (review of main at 7a00309).

Each test holds one finding of that review: it failed before the fix and passes after. Cases
that could hang, crash or exhaust memory if they regressed run in a subprocess with a timeout
and a memory limit.
"""

from __future__ import annotations

import dataclasses
import os
import pickle
import struct
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from clic.control.clic import CLICGains
from clic.errors import (
    ClicError,
    FloatingBaseWarning,
    InvalidGainError,
    NonFiniteError,
    ResultFileError,
    ShapeError,
    SimulationError,
    UrdfError,
    UrdfNotFoundError,
)
from clic.model.description import load_robot
from clic.model.urdf import example_robot_data_dir, known_robots
from clic.scenarios import get
from clic.scenarios.generic import generic_scenario
from clic.sim.result import Result
from clic.sim.run import run
from clic.sim.scenario import with_realism
from clic.world.drives import Actuators
from clic.world.environments import Spring, Wall
from clic.world.plant import Payload, Plant, PlantChanges
from clic.world.realism import typical_sensors
from clic.world.sensors import Sensors
from tolerances import EXACT

ROOT = Path(__file__).resolve().parents[1]
BOTH = ("python", "native")
ERD = example_robot_data_dir() / "example-robot-data" / "robots"


def _py(code: str, timeout: float = 120, memory_gb: float | None = 4.0
        ) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter with a memory limit; it must end by an exit status."""
    prefix = ("import resource\nresource.setrlimit(resource.RLIMIT_AS, "
              f"({int(memory_gb * 2**30)}, {int(memory_gb * 2**30)}))\n" if memory_gb else "")
    proc = subprocess.run([sys.executable, "-c", prefix + textwrap.dedent(code)],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                          stdin=subprocess.DEVNULL, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert proc.returncode >= 0, f"killed by signal {-proc.returncode}: {proc.stderr[-2000:]}"
    return proc


def _error(backend: str, scenario, controller: str = "clic", **kw) -> ClicError:  # type: ignore[no-untyped-def]
    with pytest.raises(ClicError) as exc:
        run(scenario, controller, backend=backend, **kw)
    return exc.value


# -- the wall's normal: huge or tiny components give the same direction ----------------------

def test_a_wall_normal_of_any_finite_size_is_normalised_without_overflow(backend):
    for scale in (1e200, 1e-300, 1.0):
        wall = Wall((1, 0, 0), (-scale, 0, 0))
        np.testing.assert_allclose(wall.normal, [-1.0, 0.0, 0.0], atol=0)
    np.testing.assert_allclose(Wall((0, 0, 0), (3e300, 4e300, 0)).normal, [0.6, 0.8, 0.0],
                               rtol=EXACT)
    with pytest.raises(ShapeError, match="normal is zero"):
        Wall((0, 0, 0), (0.0, -0.0, 0.0))
    sc = get("five_bar_wall")
    huge = dataclasses.replace(sc, force=dataclasses.replace(sc.force, normal=sc.force.normal * 1e200))
    a = run(sc, "clic", duration=1.5, backend=backend)
    b = run(huge, "clic", duration=1.5, backend=backend)
    assert np.abs(a.f_e).max() > 1.0  # it pushes
    np.testing.assert_array_equal(a.f_e, b.f_e)


# -- the same error class on both backends, before anything is allocated ---------------------

def test_whole_numbers_given_as_floats_run_alike_on_both_backends():
    assert Sensors(delay=2.0).delay == 2 and type(Sensors(delay=2.0).delay) is int
    assert type(Actuators(delay=np.float64(1)).delay) is int
    assert Sensors(seed=3.0).seed == 3 and type(Sensors(seed=3.0).seed) is int
    sc = with_realism(get("paper1"), noise=1.0, delay=2.0, command_delay=np.float64(1), sensor_seed=3.0)
    runs = [run(sc, "clic", duration=0.3, backend=b) for b in BOTH]
    ref = run(with_realism(get("paper1"), noise=1.0, delay=2, command_delay=1, sensor_seed=3), "clic",
              duration=0.3, backend="python")
    for r in runs:
        np.testing.assert_allclose(r.u, ref.u, rtol=1e-9, atol=1e-9)


def test_huge_integers_are_accepted_or_refused_cleanly():
    assert Sensors(seed=2**64).seed == 2**64
    assert Sensors(encoder_counts=2**70).encoder_counts == 2**70
    run(with_realism(get("paper1"), noise=1.0, sensor_seed=2**64), "clic", duration=0.05)
    for bad in (True, -1, 1.5, float("nan"), "3", None, [1]):
        with pytest.raises(InvalidGainError, match="seed"):
            Sensors(seed=bad)


#: (a setting's constructor, whether None is one of its valid values)
SETTINGS = [
    (lambda v: Wall((0, 0, 0), v), False), (lambda v: Wall(v, (0, 0, 1)), False),
    (lambda v: Wall((0, 0, 0), (0, 0, 1), stiffness=v), False),
    (lambda v: Wall((0, 0, 0), (0, 0, 1), mu=v), False),
    (lambda v: Wall((0, 0, 0), (0, 0, 1), exponent=v), False),
    (lambda v: Wall((0, 0, 0), (0, 0, 1), law=v), False),
    (lambda v: Spring(v), False), (lambda v: Spring((0, 0, 0), v), False),
    (lambda v: Spring((0, 0, 0), 1.0, v), False),
    (lambda v: Sensors(q_noise=v), False), (lambda v: Sensors(force_bias=v), False),
    (lambda v: Sensors(delay=v), False), (lambda v: Sensors(encoder_counts=v), True),
    (lambda v: Sensors(velocity_cutoff=v), True), (lambda v: Actuators(delay=v), False),
    (lambda v: Actuators(torque_limit=v).limits(np.ones(2)), True),
    (lambda v: Payload(v, "P"), False), (lambda v: Payload(1.0, "P", com=v), False),
    (lambda v: Plant(load_robot("five_bar"), PlantChanges(payload=Payload(1.0, v))), False),
    (lambda v: PlantChanges(coulomb=v), True),
    (lambda v: Plant(load_robot("five_bar"), PlantChanges(inertia_scale=v)), False),
    (lambda v: CLICGains(relearn=v).checked(2), True), (lambda v: CLICGains(k2=v).checked(2), False),
    (lambda v: typical_sensors(v), False), (lambda v: get(v), False),
]


@pytest.mark.parametrize("make, none_ok", SETTINGS)
@pytest.mark.parametrize("value", ["x", "1", None, [1.0, "a"], {"a": 1}, b"1", object()])
def test_non_numeric_settings_are_one_clic_error(make, none_ok, value):
    if value is None and none_ok:
        make(value)  # None: the effect is off
        return
    with pytest.raises(ClicError):
        make(value)


def test_spring_anchors_are_evaluated_alike_on_both_backends():
    import math

    with pytest.raises(ShapeError, match="anchor failed on times"):
        Spring(lambda t: ((math.sin(t), 0.0, 0.0), (0.0, 0.0, 0.0)))  # a scalar-only anchor
    for anchor, what in ((lambda t: (np.zeros((*np.shape(t), 2)), np.zeros(3)), "shape"),
                         (lambda t: np.zeros((*np.shape(t), 3)), "returned ndarray"),
                         (lambda t: None, "returned NoneType"),
                         (lambda t: (np.full(3, np.nan), np.zeros(3)), "not finite")):
        with pytest.raises((ShapeError, NonFiniteError), match=what):
            Spring(anchor)
    moving = Spring(lambda t: (np.stack([0.5 + 0.1 * np.asarray(t), np.zeros_like(t),
                                         np.zeros_like(t)], axis=-1), np.array([0.1, 0, 0])), 50.0)
    sc = dataclasses.replace(get("paper1"), force=moving)
    a, b = (run(sc, "clic", duration=0.3, backend=be) for be in BOTH)
    np.testing.assert_allclose(a.f_e, b.f_e, rtol=1e-8, atol=1e-9)


def _inside(depth: float, **wall) -> object:  # type: ignore[no-untyped-def]
    """paper1 with a wall P starts ``depth`` metres inside (< 0: outside, in P's way).

    P starts at (1.35, 0) (q = 0) and moves towards +y; the wall's free side is -y.
    """
    return dataclasses.replace(get("paper1"), force=Wall((1.35, -depth, 0), (0, -1, 0), **wall))


def test_a_wall_force_that_overflows_is_the_same_error_on_both_backends():
    sc = _inside(1.5, law="hunt_crossley", exponent=2000.0, stiffness=1.0)
    for b in BOTH:  # the substeps chosen from the plant: refused before simulating
        assert "the wall's stiffness 1 N/m^2000 gives the plant a rate of inf" in str(
            _error(b, sc, duration=0.5))
    errors = [_error(b, sc, duration=0.5, substeps=1) for b in BOTH]  # the loop meets it
    for e in errors:
        assert isinstance(e, SimulationError), e
        assert "the wall's force is not finite" in e.reason, e
        assert e.hint.startswith("the force frame starts 1.5 m inside a wall"), e.hint


def test_a_wall_too_stiff_to_integrate_is_named():
    with pytest.raises(InvalidGainError, match="the wall's stiffness 1e\\+300 N/m gives the plant"):
        run(_inside(-0.01, stiffness=1e300), "clic", duration=0.5)
    e = _error("native", _inside(-0.01, stiffness=1e9), duration=1.0, substeps=1)
    assert "the wall's stiffness 1e+09 N/m gives the plant a rate of" in e.hint, e
    assert "use substeps=" in e.hint and "leave substeps=None" in e.hint


def test_the_control_rate_and_the_duration_are_refused_before_allocating():
    proc = _py("""
        import warnings; warnings.simplefilter("ignore")
        from clic.scenarios import get; from clic.sim.run import run
        from clic.errors import InvalidGainError
        for kw in (dict(rate_hz=1e9, duration=1.0), dict(duration=1e9), dict(rate_hz=1e7, duration=50.0)):
            for backend in ("python", "native"):
                try:
                    run(get("paper1"), "clic", backend=backend, **kw)
                except InvalidGainError as exc:
                    print(backend, "|", exc)
    """, memory_gb=3.0)
    lines = proc.stdout.splitlines()
    assert proc.returncode == 0 and len(lines) == 6, proc.stderr[-2000:]
    assert all("4e+09 samples, more than 2147483646" in x for x in lines[:2]), lines
    assert all("1e+12 ticks, more than the 2147483647 a run can hold" in x for x in lines[2:4])
    assert all("GiB" in x and "available" in x for x in lines[4:]), lines


def test_absurd_plant_changes_are_blamed_for_what_they_are():
    panda = load_robot("panda")
    for changes, what in ((PlantChanges(payload=Payload(1e30, "panda_hand_tcp")),
                           "a payload of 1e+30 kg"),
                          (PlantChanges(inertia_scale={"panda_joint7": 1e300}),
                           "inertias scaled by 1e+300 on panda_joint7")):
        with pytest.raises(InvalidGainError) as exc:
            Plant(panda, changes)
        assert what in str(exc.value) and "move no mass" not in str(exc.value), exc.value


def test_spring_stiffness_nan_says_finite():
    with pytest.raises(InvalidGainError, match="must be finite"):
        Spring((0, 0, 0), stiffness=np.nan)


# -- the diagnosis: fields, and a cause found from the state and the inputs ------------------

def test_a_simulation_error_has_fields_that_survive_pickling():
    e = SimulationError("joint q1 is at 7", time=2.0, hint="a cause", controller="clic",
                        verb="diverged")
    assert str(e) == "clic: the closed loop diverged at t=2.0000 s: joint q1 is at 7. Likely cause: a cause"
    assert e.describe(hint=False) == "clic: the closed loop diverged at t=2.0000 s: joint q1 is at 7"
    back = pickle.loads(pickle.dumps(e))
    assert (back.reason, back.time, back.hint, back.controller, str(back)) == \
        (e.reason, e.time, e.hint, e.controller, str(e))


@pytest.mark.parametrize("backend", BOTH)
def test_the_likely_cause_is_found_from_the_state_and_the_inputs(backend):
    outside = dataclasses.replace(get("paper1"), q0=np.array([13.0, 0.0]))  # limits +-2 pi
    e = _error(backend, outside, duration=2.0)
    assert e.hint.startswith("the run starts outside the limits of joint q1: q0 = 13"), e.hint
    inside = _inside(0.05, stiffness=1e5)
    e = _error(backend, inside, duration=2.0)
    assert e.hint.startswith("the force frame starts 0.05 m inside a wall"), e.hint
    noisy = with_realism(get("paper1"), noise=1e7)
    e = _error(backend, noisy, duration=2.0)
    assert e.hint.startswith("the sensors' noise alone drives the joints"), e.hint
    e = _error(backend, get("paper1"), rate_hz=1.0)
    assert e.hint.startswith("the control rate 1 Hz is too low for the gains: dt k / m = 2.43"), e


def test_a_learning_rate_too_high_for_the_rate_is_named():
    sc = generic_scenario("ur3")
    assert sc.gains["clic"]["gamma"] < 0.2  # the rule lowers the paper's 2 on this arm
    e = _error("native", sc, gamma=2.0, duration=1.0)
    assert e.hint.startswith("the learning rate 2 is too high for 1000 Hz on this robot"), e.hint
    assert "lower gamma to at most" in e.hint


def _placeholder_urdf(tmp_path: Path) -> Path:
    """example-robot-data's UR5 with effort="1" on every joint (a placeholder)."""
    import re

    text = (ERD / "ur_description" / "urdf" / "ur5_robot.urdf").read_text()
    text = re.sub(r'effort="[^"]*"', 'effort="1"', text)
    path = tmp_path / "ur5_placeholder.urdf"
    path.write_text(text)
    return path


def test_placeholder_effort_limits_are_said_before_simulating(tmp_path):
    path = _placeholder_urdf(tmp_path)
    with pytest.raises(UrdfError, match="effort limits look like placeholders: gravity alone "
                                        "needs .* more than its effort limit 1 N m"):
        generic_scenario(str(path))
    sc = generic_scenario(str(path), duration=1.0, effort_limits="ignore")
    assert sc.guard.torque_factor is None
    run(sc, "clic")  # runs: the guard bounds positions and speeds only
    sim_sc = dataclasses.replace(sc, guard=get("paper1").guard)  # the URDF-effort guard
    e = _error("native", sim_sc)
    assert e.hint.startswith("the URDF's effort limits look like placeholders"), e.hint


def test_the_study_and_the_robustness_table_read_the_fields():
    from clic.studies.robustness import render
    from clic.studies.study import run_one

    row = run_one({"scenario": "paper1", "controller": "clic", "rate_hz": 1, "duration": 4.0},
                  ("e_max_last2s",))
    assert row["status"] == "failed" and "Likely cause" not in row["error"]
    assert row["error"].startswith("SimulationError: clic: the closed loop diverged at t=2.0000"), row
    table = render([{"table": "tracking", "factor": "ideal", "controller": "clic",
                     "failed": "it diverged", "likely_cause": "a cause"}])
    assert "it diverged. Likely cause: a cause" in table


def test_a_gain_a_controller_does_not_take_lists_its_gains():
    for controller, gains in (("adaptive", "K, Gamma, lambda2"), ("smc", "K_r, bound, delta0"),
                              ("ct", "none")):
        with pytest.raises(InvalidGainError, match=f"{controller} has no gain 'relearn'; its "
                                                   f"gains are {gains}"):
            run(get("paper1"), controller, relearn=0.05, duration=0.1)


# -- the parameter error: against the plant, phase by phase ----------------------------------

@pytest.mark.parametrize("backend", BOTH)
def test_theta_error_is_measured_against_the_plant(backend):
    sc = get("paper1")
    pay = dataclasses.replace(sc, changes=PlantChanges(payload=Payload(0.2, "P", t_on=1.0)))
    r = run(pay, "clic", duration=2.0, backend=backend)
    truth = Plant(sc.load_robot(), pay.changes).truth(sc.load_robot(),
                                                      sc.make_parametrisation(sc.load_robot()))
    before, after = r.t < 1.0, r.t >= 1.0
    np.testing.assert_array_equal(r.theta_plant[before], np.broadcast_to(truth.theta[0], (before.sum(), 5)))
    np.testing.assert_array_equal(r.theta_plant[after], np.broadcast_to(truth.theta[1], (after.sum(), 5)))
    assert np.abs(truth.theta[1] - truth.theta[0]).max() > 0.01  # the payload moved the truth
    expect = np.linalg.norm(r.theta_hat[-1] - truth.theta[1]) / np.linalg.norm(truth.theta[1])
    assert abs(r.metrics()["theta_rel_error"] - expect) < EXACT
    np.testing.assert_allclose(r.theta_error[-1], expect, rtol=EXACT)
    assert "they change at t = 1 s" in r.params["theta_truth"]
    path = r.save(Path(os.environ.get("TMPDIR", "/tmp")) / f"theta_{backend}.npz")
    back = Result.load(path)
    np.testing.assert_array_equal(back.theta_plant, r.theta_plant)
    assert back.metrics() == r.metrics()


def test_what_the_controllers_base_cannot_express_is_said():
    sc = with_realism(get("paper1"), coulomb=0.5)
    sc = dataclasses.replace(sc, changes=dataclasses.replace(sc.changes, armature=0.1))
    r = run(sc, "clic", duration=0.2)
    said = " ".join(r.params["unmodelled"])
    assert "armature" in said and "Coulomb friction" in said, said
    assert "not in that base" in r.params["theta_truth"]


@pytest.mark.slow
def test_panda_payload_relearning_is_scored_against_the_plant():
    r = run(get("panda_payload"), "clic", relearn=0.05)
    assert r.metrics()["theta_rel_error"] < 1e-3, r.metrics()  # 0.219 against the model before


# -- result files: every damage is a ResultFileError naming the file --------------------------

@pytest.fixture(scope="module")
def small_result(tmp_path_factory) -> Path:  # type: ignore[no-untyped-def]
    r = run(get("paper1"), "clic", duration=0.05)
    return r.save(tmp_path_factory.mktemp("r") / "r.npz")


def _central_directory(data: bytes) -> int:
    return data.rfind(b"PK\x01\x02", 0, data.rfind(b"PK\x05\x06"))


def test_damaged_zip_headers_and_data_are_result_file_errors(small_result, tmp_path):
    data = bytearray(small_result.read_bytes())
    first_cd = data.find(b"PK\x01\x02")
    cases = {}
    b = bytearray(data)
    b[first_cd + 6] = 0xFF  # version needed to extract: 25.5
    cases["version"] = b
    b = bytearray(data)
    b[first_cd + 8] |= 1  # the "encrypted" flag
    cases["encrypted"] = b
    b = bytearray(data)
    b[60] ^= 0xFF  # inside the first member's compressed data
    cases["data"] = b
    for name, content in cases.items():
        path = tmp_path / f"{name}.npz"
        path.write_bytes(bytes(content))
        with pytest.raises(ResultFileError, match=str(path)):
            Result.load(path)


def test_flipped_bytes_never_load_changed_data(small_result, tmp_path):
    rng = np.random.default_rng(19)
    good = small_result.read_bytes()
    ref = Result.load(small_result)
    path = tmp_path / "f.npz"
    loaded = 0
    for _ in range(400):
        b = bytearray(good)
        for pos in rng.integers(0, len(b), size=int(rng.integers(1, 4))):
            b[pos] ^= 1 << int(rng.integers(8))
        path.write_bytes(bytes(b))
        try:
            r = Result.load(path)
        except ResultFileError:
            continue
        loaded += 1
        for k, v in ref.series.items():
            np.testing.assert_array_equal(r.series[k], v)
        assert r.params == ref.params
    assert loaded < 400


def test_bzip2_and_lzma_members_are_read(small_result, tmp_path):
    ref = Result.load(small_result)
    for method in (zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA):
        path = tmp_path / f"{method}.npz"
        with zipfile.ZipFile(small_result) as zin, zipfile.ZipFile(path, "w", method) as zout:
            for info in zin.infolist():
                zout.writestr(info.filename, zin.read(info.filename))
        np.testing.assert_array_equal(Result.load(path).q, ref.q)


def test_the_digest_catches_a_member_changed_consistently(small_result, tmp_path):
    path = tmp_path / "changed.npz"
    with zipfile.ZipFile(small_result) as zin, zipfile.ZipFile(path, "w") as zout:
        for info in zin.infolist():
            raw = zin.read(info.filename)
            if info.filename == "q.npy":  # a new, valid member: its CRC is right
                raw = raw[:-8] + struct.pack("<d", 1.0)
            zout.writestr(info.filename, raw)
    with pytest.raises(ResultFileError, match="do not match the digest"):
        Result.load(path)


def test_reads_are_of_regular_files_only(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    proc = _py(f"""
        from clic.sim.result import Result
        from clic.errors import ResultFileError
        for p in ("/dev/zero", {str(fifo)!r}, {str(tmp_path)!r}):
            try:
                Result.load(p)
            except ResultFileError as exc:
                print(exc)
    """, timeout=60)
    assert proc.stdout.splitlines() == [
        "result file /dev/zero is a device, not a regular file",
        f"result file {fifo} is a FIFO, not a regular file",
        f"result file {tmp_path} is a folder, not a regular file"], proc.stderr
    for robot, what in ((tmp_path, "is a folder"), ("/dev/zero", "is not a regular file"),
                        (fifo, "is not a regular file")):
        with pytest.raises(UrdfNotFoundError, match=what):
            load_robot(robot)


# -- clic-animate: what the scene can hold ---------------------------------------------------

def test_animations_beyond_what_a_page_holds_are_refused(tmp_path):
    from clic_viz.animation import MAX_FRAMES, animate, check_frames

    for fps, speed in ((30.0, 1e-6), (1e8, 1.0), (30.0, 1e-300)):
        with pytest.raises(InvalidGainError, match=f"more than the {MAX_FRAMES} a page"):
            check_frames(18.0, fps, speed)
    r = run(get("paper1"), "clic", duration=0.05)
    with pytest.raises(InvalidGainError, match="arrow would be .* m long"):
        animate(r, load_robot("five_bar"), vis=_NoVis(), force_scale=1e300)
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "animate.py"), "--speed", "1e-300",
                           "--no-wait"], capture_output=True, text=True, timeout=120,
                          stdin=subprocess.DEVNULL)
    assert proc.returncode == 2 and "frames" in proc.stderr and "Traceback" not in proc.stderr


class _NoVis:
    """A stand-in for a Meshcat visualizer: every node accepts everything."""

    def __getitem__(self, name: str) -> _NoVis:
        return self

    def __getattr__(self, name: str):  # type: ignore[no-untyped-def]
        return lambda *a, **k: None


# -- robots: the registered arms run, a floating base is said --------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("name", [r for r in known_robots() if not r.startswith(("five_bar", "four_bar"))])
def test_every_registered_arm_runs_the_generic_scenario_at_1khz(name):
    r = run(generic_scenario(name, duration=3.0), "clic")
    assert np.isfinite(r.metrics()["e_max_last2s"])


def test_a_floating_base_robot_loaded_fixed_base_is_said():
    with pytest.warns(FloatingBaseWarning, match="solo12: loaded as a fixed-base robot .* 4 limbs"):
        load_robot(ERD / "solo_description" / "robots" / "solo12.urdf")
    with pytest.warns(FloatingBaseWarning, match="its SRDF go1.srdf declares a floating"):
        load_robot(ERD / "go1_description" / "urdf" / "go1.urdf", check_inertia=False)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", FloatingBaseWarning)
        load_robot("panda")


# -- the review of the change itself ------------------------------------------------------

def test_ragged_and_missing_values_are_clic_errors_too():
    for make in (lambda: CLICGains(k2=[[1], [1, 2]]).checked(2),
                 lambda: Actuators(torque_limit=[[1], [1, 2]]).limits(np.ones(2)),
                 lambda: run(get("paper1"), "clic", duration=0.01, k2=[[1], [1, 2]])):
        with pytest.raises(ClicError):
            make()
    for every in (None, np.nan, np.inf, "2"):
        with pytest.raises(InvalidGainError, match="log_every"):
            run(get("paper1"), "clic", duration=0.01, log_every=every)
    from fractions import Fraction

    from clic.util.arguments import whole

    with pytest.raises(InvalidGainError):
        whole("n", Fraction(10**400, 3))


def test_a_users_controller_without_parameters_runs_a_plant_that_changes():
    from clic.control.trajectory import PaperTrajectory
    from clic.sim.simulator import Simulator

    class Hold:  # a controller of the protocol only: no parametrisation, no model
        name = "hold"
        telemetry: dict = {}
        desired = PaperTrajectory()(0.0)

        def reset(self, t, q, dq, tau_e):  # type: ignore[no-untyped-def]
            pass

        def step(self, t, q, dq, tau_e):  # type: ignore[no-untyped-def]
            self.telemetry = {"q_r": q, "e2": np.zeros(2), "theta_hat": np.zeros(0)}
            return -5.0 * dq

    sc = get("paper1")
    plant = Plant(sc.load_robot(), PlantChanges(payload=Payload(0.2, "P", t_on=0.05)))
    sim = Simulator(plant, Hold(), sc.impedance, backend="python")  # type: ignore[arg-type]
    r = sim.run(np.zeros(2), np.zeros(2), 0.1)
    assert r.theta_plant.shape == (r.t.size, 0) and r.metrics()["theta_rel_error"] is None


def test_the_floating_base_check_walks_long_chains_without_recursion():
    from clic.model.urdf import parse_urdf

    inertial = ('<inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" '
                'iyz="0"/></inertial>')
    links = "".join(f'<link name="l{i}">{inertial}</link>' for i in range(3000))
    joints = "".join(f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child '
                     f'link="l{i + 1}"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" '
                     'effort="1" velocity="1"/></joint>' for i in range(2999))
    assert parse_urdf(f'<robot name="long">{links}{joints}</robot>', is_xml=True).floating is None


def test_regular_files_of_unknown_size_are_read_whole():
    from clic.errors import UrdfError
    from clic.util.files import read_regular

    text = read_regular("/proc/self/status", "status", 1 << 20, UrdfError)
    assert b"VmSize" in text  # /proc reports a size of 0


def test_the_frame_check_refuses_zero_and_negative_rates():
    from clic_viz.animation import check_frames

    for fps, speed in ((30.0, 0.0), (0.0, 1.0), (-1.0, 1.0), (30.0, float("nan"))):
        with pytest.raises(InvalidGainError):
            check_frames(1.0, fps, speed)


def test_a_hunt_crossley_walls_stiffness_is_taken_at_its_exponent():
    from clic.sim.controllers import make_controller
    from clic.sim.simulator import Simulator

    sc = get("paper1")
    rates = {}
    for e in (1.0, 1.5):
        wall = Wall((1.35, 0.01, 0), (0, -1, 0), stiffness=1e5, law="hunt_crossley", exponent=e)
        ctrl = make_controller("clic", sc, sc.load_robot(), 1e-3, backend="python")
        sim = Simulator(sc.load_robot(), ctrl, sc.impedance, wall, "P", backend="python")
        rates[e] = {w: r for w, r, _ in sim.plant_rates(np.zeros(2))}
    k1 = rates[1.0]["the wall's stiffness 1e+05 N/m"]
    k15 = rates[1.5]["the wall's stiffness 1e+05 N/m^1.5"]
    # d f_n / d delta = k e delta^(e - 1) at the least depth (1 mm): 1.5 x 0.001^0.5 of k
    np.testing.assert_allclose(k15 / k1, np.sqrt(1.5 * 1e-3**0.5), rtol=EXACT)


def test_result_files_keep_their_format_name(tmp_path: Path) -> None:
    """The files' schema is a format name, not a module path: files written before the house
    (``clic.result/2``) load, and new ones are written under the same name."""
    r = run(get("paper1"), "ct", duration=0.05)
    path = r.save(tmp_path / "r.npz")
    with zipfile.ZipFile(path) as archive:
        schema = np.load(archive.open("schema.npy"))
    assert str(schema) == "clic.result/2"
    assert Result.load(path).series["q"].shape == r.series["q"].shape
