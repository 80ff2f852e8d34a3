"""Bad input gets a specific, helpful error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import clic
from clic import errors
from clic.model.urdf import bundled_urdf_dir

FIVE_BAR = (bundled_urdf_dir() / "five_bar.urdf").read_text()


def _write(tmp_path: Path, text: str, name: str = "robot.urdf") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_missing_file_and_unknown_name():
    with pytest.raises(clic.UrdfNotFoundError, match="does not exist") as exc:
        clic.load_robot("/no/such/robot.urdf")
    assert isinstance(exc.value, FileNotFoundError)
    with pytest.raises(clic.UrdfNotFoundError, match="five_bar"):
        clic.load_robot("not_a_robot")


def test_malformed_xml(tmp_path):
    with pytest.raises(clic.UrdfError, match="malformed XML") as exc:
        clic.load_robot(_write(tmp_path, "<robot name='x'><link name='a'></robot>"))
    assert isinstance(exc.value, ValueError)
    with pytest.raises(clic.UrdfError, match="<robot>"):
        clic.load_robot(_write(tmp_path, "<sdf/>"))


def test_external_entity_is_refused_and_reads_nothing(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("TOP-SECRET-CONTENT")
    evil = FIVE_BAR.replace(
        '<?xml version="1.0"?>',
        f'<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY leak SYSTEM "file://{secret}">]>',
    ).replace('<robot name="five_bar">', '<robot name="&leak;">')
    with pytest.raises(clic.UrdfError, match="DTD") as exc:
        clic.load_robot(_write(tmp_path, evil))
    assert "TOP-SECRET" not in str(exc.value)


def test_constraint_with_unknown_link(tmp_path):
    bad = FIVE_BAR.replace('<parent link="link3"/>\n    <parent_origin',
                           '<parent link="link9"/>\n    <parent_origin')
    with pytest.raises(clic.ClosureError, match="unknown parent link 'link9'.*link3"):
        clic.load_robot(_write(tmp_path, bad))


def test_constraint_of_unknown_type(tmp_path):
    bad = FIVE_BAR.replace('type="revolute">\n    <parent link="link3"/>',
                           'type="gear">\n    <parent link="link3"/>')
    with pytest.raises(clic.ClosureError, match="supported types"):
        clic.load_robot(_write(tmp_path, bad))


def test_closure_that_cannot_assemble(tmp_path):
    # the point on link4 moved to x = 3 m: link3's point (0.3 m from B) can never reach it
    bad = FIVE_BAR.replace('<child_origin xyz="0.6 0 0"', '<child_origin xyz="3.0 0 0"')
    with pytest.raises(clic.AssemblyError, match="cannot be assembled"):
        clic.load_robot(_write(tmp_path, bad))


def test_no_movable_joint(tmp_path):
    text = "<robot name='r'><link name='a'/><link name='b'/>" \
           "<joint name='j' type='fixed'><parent link='a'/><child link='b'/></joint></robot>"
    with pytest.raises(clic.UrdfError, match="no movable joint"):
        clic.load_robot(_write(tmp_path, text))


def test_passive_joint_without_closure(tmp_path):
    start = FIVE_BAR.index("<constraint")
    end = FIVE_BAR.index("</constraint>") + len("</constraint>")
    with pytest.raises(clic.UrdfError, match="no <constraint> determines them"):
        clic.load_robot(_write(tmp_path, FIVE_BAR[:start] + FIVE_BAR[end:]))


def test_unknown_frame_lists_known_frames(five_bar):
    with pytest.raises(clic.FrameNotFoundError, match="known frames: .*P") as exc:
        five_bar.frame_position([0.1, 0.2], "tool0")
    assert isinstance(exc.value, KeyError)


@pytest.mark.parametrize("bad", [[0.1], [0.1, 0.2, 0.3], [[0.1, 0.2], [0.3, 0.4]]])
def test_wrong_size(five_bar, bad):
    with pytest.raises(clic.ShapeError, match="n=2"):
        five_bar.mass_matrix(bad)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_inputs(five_bar, value):
    with pytest.raises(clic.NonFiniteError, match="q"):
        five_bar.mass_matrix([0.1, value])
    with pytest.raises(clic.NonFiniteError, match="dq"):
        five_bar.coriolis_matrix([0.1, 0.2], [value, 0.0])
    with pytest.raises(clic.NonFiniteError, match="tau"):
        five_bar.forward_dynamics([0.1, 0.2], [0.0, 0.0], [value, 0.0])


def test_errors_share_a_base():
    for name in errors.__all__:
        cls = getattr(errors, name)
        base = errors.ClicWarning if issubclass(cls, Warning) else errors.ClicError
        assert issubclass(cls, base), name


def test_lock_unknown_joint():
    with pytest.raises(clic.UrdfError, match="cannot lock unknown joints"):
        clic.load_robot("ur5", locked_joints=["elbow_of_doom"])
