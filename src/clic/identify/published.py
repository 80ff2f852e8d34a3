"""A published model of a robot, measured on a log as clic's own fits are.

A published identification gives each link's mass, centre of mass and inertia, and a friction
law that need not be linear in its coefficients. :class:`PublishedModel` carries one, read from
a JSON file (the format is the shipped ``models/panda_gaz2019.json``'s):

* ``links``: per body (the name of the URDF link that carries it), ``mass`` [kg], ``com`` [m]
  and ``inertia`` [kg m^2] about the centre of mass as ``[xx, xy, xz, yy, yz, zz]``, in the link's
  frame;
* ``friction`` (optional), per joint (``joints``), one of the laws

  - ``"sigmoid"`` (Gaz et al., RA-L 2019):
    tau_f = phi1 / (1 + exp(-phi2 (dq + phi3))) - phi1 / (1 + exp(-phi2 phi3)),
  - ``"linear"``: tau_f = viscous dq + coulomb sign(dq) + offset;

* ``robot`` and ``without``: the robot as the model was identified (for the error message
  when it is measured on another).

Its prediction on classic-form rows (:func:`clic.identify.fit.rows`) is Y pi + tau_f(dq), the
rigid-body part through the same regressor as every other model, so that the comparison is
alike (docs/identification.md). The published models clic carries are the facts of their papers
(:data:`MODELS`); their code is not.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..errors import InvalidArgumentError, ShapeError
from ..model.state import Robot
from .fit import Rows

__all__ = ["MODELS", "PublishedModel", "load_published"]

_HERE = Path(__file__).resolve().parent / "models"
#: the published models clic carries, by name (``clic-identify --compare NAME``)
MODELS = {"gaz2019": _HERE / "panda_gaz2019.json"}
#: the friction laws and their coefficients
LAWS = {"sigmoid": ("phi1", "phi2", "phi3"), "linear": ("viscous", "coulomb", "offset")}


@dataclass(frozen=True)
class PublishedModel:
    """A robot's published link parameters and friction law (module docstring).

    Attributes:
        name: how the model is named in a report.
        source: the publication.
        robot, without: the robot as it was identified (``load_robot(robot, without=...)``).
        links: per body name, (mass [kg], centre of mass (3,) [m], inertia about it (3, 3)).
        law: the friction law (a key of :data:`LAWS`), or None for none.
        joints: the joints the friction acts on.
        coefficients: the law's coefficients, each (len(joints),).

    """

    name: str
    source: str
    robot: str
    without: tuple[str, ...]
    links: dict[str, tuple[float, NDArray[np.float64], NDArray[np.float64]]]
    law: str | None = None
    joints: tuple[str, ...] = ()
    coefficients: dict[str, NDArray[np.float64]] | None = None

    def __repr__(self) -> str:
        return (f"PublishedModel({self.name!r}, robot={self.robot!r}, {len(self.links)} links, "
                f"friction={self.law!r})")

    def full_parameters(self, robot: Robot) -> NDArray[np.float64]:
        """The model's full parameters in ``robot.full_parameter_names``' order.

        The joint terms (friction, armature columns) are 0: the friction is :meth:`friction`'s.

        Raises:
            InvalidArgumentError: if the robot's bodies are not the model's (another robot, or
                one loaded with other ``without=``).

        """
        bodies = [name[2:] for name in robot.full_parameter_names if name.startswith("m_")]
        # a link the model was identified without (a hand) would be merged into a body here
        carried = [w for w in self.without if w in robot.frame_names]
        if sorted(bodies) != sorted(self.links) or carried:
            missing = sorted(set(bodies) - set(self.links))
            extra = sorted(set(self.links) - set(bodies))
            what = (f"carries {', '.join(carried)}" if carried else
                    f"has other bodies (not in the model: {', '.join(missing) or 'none'}; not "
                    f"in the robot: {', '.join(extra) or 'none'})")
            without = f" without {', '.join(self.without)}" if self.without else ""
            flag = f" --without {' '.join(self.without)}" if self.without else ""
            raise InvalidArgumentError(
                f"{self.name} is a model of {self.robot}{without}; {robot.name} here {what}: "
                f"load the robot as the model was identified (--robot {self.robot}{flag})")
        pi = np.zeros(len(robot.full_parameter_names))
        for j, body in enumerate(bodies):
            mass, com, inertia = self.links[body]
            pi[10 * j:10 * j + 10] = pin.Inertia(mass, com, inertia).toDynamicParameters()
        return pi

    def check(self, robot: Robot) -> None:
        """Refuse a robot the model cannot be measured on, before any log is read.

        Raises:
            InvalidArgumentError: for other bodies, or a friction joint the robot does not have.

        """
        self.full_parameters(robot)
        self.friction(np.zeros(robot.n), list(robot.joint_names))

    def theta(self, robot: Robot) -> NDArray[np.float64]:
        """The model's base parameters on ``robot`` (joint terms 0)."""
        return robot.base.B @ self.full_parameters(robot)

    def friction(self, dq: NDArray[np.float64], joint_names: list[str]) -> NDArray[np.float64]:
        """The friction torque (..., n) at velocities ``dq`` (..., n) of joints ``joint_names``.

        Raises:
            InvalidArgumentError: if a joint of the law is not among ``joint_names``.

        """
        dq = np.asarray(dq, dtype=float)
        out = np.zeros_like(dq)
        if self.law is None or self.coefficients is None:
            return out
        missing = [j for j in self.joints if j not in joint_names]
        if missing:
            raise InvalidArgumentError(f"{self.name}: friction on {', '.join(missing)}, which "
                                       f"the robot does not have ({', '.join(joint_names)})")
        idx = [joint_names.index(j) for j in self.joints]
        v, c = dq[..., idx], self.coefficients
        if self.law == "sigmoid":
            phi1, phi2, phi3 = c["phi1"], c["phi2"], c["phi3"]
            # phi1 sigma(phi2 (v + phi3)) - phi1 sigma(phi2 phi3), sigma(x) = (1 + tanh(x / 2)) / 2:
            # the tanh form cannot overflow for any v
            out[..., idx] = 0.5 * phi1 * (np.tanh(0.5 * phi2 * (v + phi3))
                                          - np.tanh(0.5 * phi2 * phi3))
        else:
            out[..., idx] = c["viscous"] * v + c["coulomb"] * np.sign(v) + c["offset"]
        return out

    def predict(self, robot: Robot, rows: Rows) -> NDArray[np.float64]:
        """The model's torque (N, n) on classic-form rows built on ``robot``.

        Raises:
            InvalidArgumentError: for rows without their velocity (the filtered form's).

        """
        if rows.dq is None:
            raise InvalidArgumentError(f"{self.name} is measured on classic-form rows (its "
                                       "friction needs the velocity they were built at)")
        return rows.Y @ self.theta(robot) + self.friction(rows.dq, list(robot.joint_names))


def _array(doc: dict[str, Any], key: str, shape: tuple[int, ...], where: str
           ) -> NDArray[np.float64]:
    try:
        value = np.asarray(doc[key], dtype=float)
    except KeyError:
        raise InvalidArgumentError(f"{where}: no {key!r}") from None
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"{where}: {key!r} is not a list of numbers") from None
    if value.shape != shape:
        raise ShapeError(f"{where}: {key!r} has the shape {value.shape}, {shape} expected")
    if not np.all(np.isfinite(value)):
        raise InvalidArgumentError(f"{where}: {key!r} holds non-finite values")
    return value


def load_published(model: str | os.PathLike[str]) -> PublishedModel:
    """A published model by name (:data:`MODELS`) or from a JSON file (module docstring).

    Raises:
        InvalidArgumentError: for an unknown name, an unreadable file, or a missing, malformed
            or impossible entry (each names the entry); ShapeError for a wrong length.

    """
    path = MODELS.get(str(model), Path(model))
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise InvalidArgumentError(f"published model {str(model)!r}: neither one of "
                                   f"{', '.join(MODELS)} nor a readable JSON file ({exc})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("links"), dict) or not doc["links"]:
        raise InvalidArgumentError(f"{path}: no 'links' (per body: mass, com, inertia)")
    links = {}
    for body, entry in doc["links"].items():
        where = f"{path}: link {body!r}"
        if not isinstance(entry, dict):
            raise InvalidArgumentError(f"{where}: give mass, com and inertia")
        mass = float(_array(entry, "mass", (), where))
        com = _array(entry, "com", (3,), where)
        xx, xy, xz, yy, yz, zz = _array(entry, "inertia", (6,), where)
        inertia = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        if mass <= 0 or np.linalg.eigvalsh(inertia)[0] < 0:
            raise InvalidArgumentError(f"{where}: no real body has the mass {mass:g} kg and the "
                                       f"inertia eigenvalues {np.linalg.eigvalsh(inertia)}")
        links[str(body)] = (mass, com, inertia)
    law = joints = coefficients = None
    if doc.get("friction") is not None:
        fr, where = doc["friction"], f"{path}: friction"
        law = fr.get("law") if isinstance(fr, dict) else None
        if law not in LAWS:
            raise InvalidArgumentError(f"{where}: 'law' is {law!r}; use one of {', '.join(LAWS)}")
        listed = fr.get("joints")
        if not isinstance(listed, list) or not listed or \
                not all(isinstance(j, str) for j in listed):
            raise InvalidArgumentError(f"{where}: 'joints' must be a list of joint names (the "
                                       "joints the law acts on)")
        twice = sorted({j for j in listed if listed.count(j) > 1})
        if twice:
            raise InvalidArgumentError(f"{where}: 'joints' names {', '.join(twice)} twice")
        joints = tuple(listed)
        coefficients = {k: _array(fr, k, (len(joints),), where) for k in LAWS[law]}
    return PublishedModel(name=str(doc.get("name", Path(path).stem)),
                          source=str(doc.get("source", "")), robot=str(doc.get("robot", "?")),
                          without=tuple(doc.get("without", [])), links=links, law=law,
                          joints=joints or (), coefficients=coefficients)
