"""URDF texts built for tests: serial chains with any joint order, defects on demand."""

from __future__ import annotations

from pathlib import Path

_LINK = """<link name="{name}"><inertial><origin xyz="{cx} 0.01 0" rpy="0 0 0"/><mass value="{mass}"/>
<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>{visual}</link>"""
_JOINT = """<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>
<origin xyz="{ox} 0 0" rpy="0 0 0"/><axis xyz="{axis}"/>
<limit lower="-3.14" upper="3.14" effort="50" velocity="10"/><dynamics damping="0.1"/></joint>"""
_TRANSMISSION = """<transmission name="t_{j}"><type>transmission_interface/SimpleTransmission</type>
<joint name="{j}"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
<actuator name="m_{j}"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>"""
#: joint axes cycled along a chain, so that gravity and every inertia take part
AXES = ("0 0 1", "0 1 0", "1 0 0")


def chain(n: int, order: list[str] | None = None, *, mass: str = "1.0", ixx: str = "0.001",
          iyy: str = "0.02", izz: str = "0.02", axis: str | None = None,
          mesh: str | None = None) -> str:
    """A serial chain of ``n`` revolute joints j1..jn, transmissions listed in ``order``.

    ``mass``/``ixx``/``iyy``/``izz``/``axis`` set link l1 and joint j1 (defects on demand; the
    other links are sound); ``mesh`` gives link l1 a visual mesh with that filename.
    """
    links = ['<link name="base"/>']
    joints = []
    for i in range(n):
        first = i == 0
        visual = (f'<visual><geometry><mesh filename="{mesh}"/></geometry></visual>'
                  if first and mesh else "")
        links.append(_LINK.format(name=f"l{i + 1}", cx=0.15, mass=mass if first else "1.0",
                                  ixx=ixx if first else "0.001", iyy=iyy if first else "0.02",
                                  izz=izz if first else "0.02", visual=visual))
        joints.append(_JOINT.format(name=f"j{i + 1}", parent="base" if first else f"l{i}",
                                    child=f"l{i + 1}", ox=0.0 if first else 0.3,
                                    axis=axis if first and axis else AXES[i % 3]))
    order = order or [f"j{i + 1}" for i in range(n)]
    body = "\n".join(links + joints + [_TRANSMISSION.format(j=j) for j in order])
    return f'<?xml version="1.0"?>\n<robot name="chain">\n{body}\n</robot>\n'


def write(folder: Path, text: str, name: str = "robot.urdf") -> Path:
    """Write ``text`` to ``folder/name``; returns the path."""
    path = folder / name
    path.write_text(text)
    return path
