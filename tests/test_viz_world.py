"""The animation of a run with an environment: walls, the measured force, the CLI's scenarios.

Fast (no browser, no server): animate() draws into a recorder that stands in for a
``meshcat.Visualizer`` and keeps every command; the CLI's arguments are checked by parsing
them (bad values are argparse errors, status 2, without a traceback).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("meshcat")

from clic import run, scenarios  # noqa: E402
from clic.sim.scenario import with_realism  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


class Recorder:
    """A ``meshcat.Visualizer`` look-alike: every node's objects, transforms and properties."""

    def __init__(self, path=None, log=None) -> None:  # type: ignore[no-untyped-def]
        from meshcat.path import Path as MeshcatPath

        self.path = path if path is not None else MeshcatPath()
        self.log = log if log is not None else {"objects": {}, "transforms": {}, "properties": {},
                                                "animations": []}

    def __getitem__(self, name: str) -> Recorder:
        return Recorder(self.path.append(name), self.log)

    def delete(self) -> None:
        for table in ("objects", "transforms", "properties"):
            self.log[table] = {k: v for k, v in self.log[table].items()
                               if not k.startswith(self.path.lower())}

    def set_object(self, geometry, material=None) -> None:  # type: ignore[no-untyped-def]
        self.log["objects"][self.path.lower()] = (geometry, material)

    def set_transform(self, matrix) -> None:  # type: ignore[no-untyped-def]
        self.log["transforms"][self.path.lower()] = np.asarray(matrix)

    def set_property(self, key: str, value) -> None:  # type: ignore[no-untyped-def]
        self.log["properties"][(self.path.lower(), key)] = value

    def set_animation(self, animation, play: bool = True, repetitions: int = 1) -> None:  # type: ignore[no-untyped-def]
        self.log["animations"].append(animation)


def _animate(scenario, duration: float = 0.05) -> tuple[Recorder, object]:  # type: ignore[no-untyped-def]
    from clic_viz.animation import animate

    result = run(scenario, "clic", 1000.0, duration=duration)
    rec = Recorder()
    animate(result, scenario.load_robot(), rec, fps=20.0, ghosts=False, play=False,
            environment=scenario.force)
    return rec, result


@pytest.fixture(scope="module")
def wall_run() -> tuple[Recorder, object, object]:
    sc = scenarios.get("five_bar_wall")
    rec, result = _animate(sc)
    return rec, result, sc


def test_wall_is_a_box_whose_free_face_lies_on_the_wall_plane(wall_run):
    from meshcat.geometry import Box

    rec, _, sc = wall_run
    (wall,) = sc.force.walls
    geometry, material = rec.log["objects"]["/clic/walls/wall0"]
    assert isinstance(geometry, Box)
    thickness = geometry.lengths[2]
    assert 0 < thickness <= 0.05 and material.transparent and material.opacity < 1
    T = rec.log["transforms"]["/clic/walls/wall0"]
    assert np.allclose(T[:3, 2], wall.normal)  # thickness along the normal
    assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3)) and np.linalg.det(T[:3, :3]) > 0
    free_face = T @ np.array([0.0, 0.0, thickness / 2, 1.0])
    assert np.allclose(free_face[:3], wall.point)  # centred at the point, on the plane
    behind = T @ np.array([0.0, 0.0, -thickness / 2, 1.0])
    assert (behind[:3] - wall.point) @ wall.normal < 0  # the box is inside the wall


def test_exact_sensing_draws_no_measured_arrow(wall_run):
    rec, result, _ = wall_run
    assert np.array_equal(result.series["f_e_meas"], result.f_e)
    assert not any(k.startswith("/clic/force/measured") for k in rec.log["objects"])
    assert any(k.startswith("/clic/force/suppress") for k in rec.log["objects"])


def test_noisy_force_sensor_draws_the_measured_arrow():
    sc = with_realism(scenarios.get("five_bar_wall"), noise=1.0)
    rec, result = _animate(sc)
    assert not np.array_equal(result.series["f_e_meas"], result.f_e)
    measured = [k for k in rec.log["objects"] if k.startswith("/clic/force/measured/")]
    assert measured and "/clic/force/measured/head" in measured
    _, material = rec.log["objects"]["/clic/force/measured/head"]
    _, true_material = rec.log["objects"]["/clic/force/suppress/head"]
    assert material.color != true_material.color


def test_force_profile_environment_draws_no_wall():
    rec, _ = _animate(scenarios.get("paper1"), duration=0.02)
    assert not any(k.startswith("/clic/walls") for k in rec.log["objects"])


def _cli(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "animate.py"), *argv],
                          capture_output=True, text=True, timeout=300)


def test_cli_parses_scenario_and_realism_flags(monkeypatch):
    import clic_viz.cli as cli

    seen = {}

    def fake_run(args):  # type: ignore[no-untyped-def]
        seen["scenario"] = cli._scenario(args)
        return 0

    monkeypatch.setattr(cli, "_run", fake_run)
    assert cli.main(["--scenario", "five_bar_wall", "--noise", "1", "--delay", "2",
                     "--command-delay", "1", "--torque-limit", "urdf", "--rate-limit", "1000",
                     "--sensor-seed", "7", "--coulomb", "0.1", "--no-wait"]) == 0
    sc = seen["scenario"]
    assert sc.name == "five_bar_wall" and len(sc.force.walls) == 1
    assert sc.sensors.delay == 2 and sc.sensors.seed == 7 and sc.sensors.force_noise > 0
    assert sc.actuators.delay == 1 and sc.actuators.torque_limit == "urdf"
    assert sc.actuators.rate_limit == 1000.0 and sc.changes.coulomb == 0.1
    assert cli.main(["--torque-limit", "none"]) == 0
    assert seen["scenario"].name == "case1" and seen["scenario"].actuators.torque_limit is None
    assert cli.main(["--torque-limit", "12.5"]) == 0
    assert seen["scenario"].actuators.torque_limit == 12.5
    assert cli.main([]) == 0 and seen["scenario"].name == "case1"  # no flag: Case 1 as before
    assert seen["scenario"].sensors is None and seen["scenario"].actuators is None


@pytest.mark.parametrize("argv, message", [
    (["--scenario", "nowhere"], "invalid choice"),
    (["--noise", "-1"], "--noise must be"),
    (["--delay", "1.5"], "--delay must be a whole number"),
    (["--torque-limit", "lots"], "--torque-limit must be urdf, none or a number"),
    (["--torque-limit", "-3"], "--torque-limit must be"),
    (["--rate-limit", "0"], "--rate-limit must be"),
    (["--sensor-seed", "-2"], "--sensor-seed must be"),
    (["--coulomb", "nan"], "--coulomb must be"),
])
def test_cli_bad_realism_values_are_argparse_errors(argv, message):
    proc = _cli(*argv)
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr


def test_cli_runs_a_short_wall_scenario_with_noise(tmp_path):
    out = tmp_path / "wall.html"
    proc = _cli("--scenario", "five_bar_wall", "--noise", "1", "--duration", "0.2", "--no-wait",
                "--save", str(out))
    assert proc.returncode == 0, proc.stderr
    assert out.stat().st_size > 100_000 and "five_bar_wall" in proc.stdout
