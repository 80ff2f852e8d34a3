"""Realism settings: typical sensors, delays, drive limits, friction, as one record.

:class:`Realism` holds the settings a user turns up one at a time (the ``--noise`` ... options of
the programs, the realism axes of a study, :func:`clic.sim.scenario.with_realism`), each None
for "keep the scenario's"; :meth:`Realism.apply` turns them into the sensors, drives and plant
changes of a run. Its fields are the one list of those settings: the programs' options and the
studies' setting names are read from them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields

from ..util.arguments import positive
from .drives import Actuators
from .plant import PlantChanges
from .sensors import Sensors

__all__ = ["REALISM", "Realism", "typical_sensors"]


def typical_sensors(level: float, seed: int = 0) -> Sensors:
    """Sensors of a typical torque-controlled arm, their noise scaled by ``level`` (0: exact).

    At level 1: 2^18 counts/rev encoders with 1e-5 rad noise, velocity from the differentiated
    encoders through a 100 Hz first-order filter, a force sensor with 0.1 N noise and a
    200 Hz cutoff (orders of magnitude of an arm's joint encoders and a 6-axis F/T sensor).
    """
    level = positive("the noise level", level, allow_zero=True)
    if level == 0:
        return Sensors(seed=seed)
    return Sensors(encoder_counts=2**18, q_noise=1e-5 * level, velocity_cutoff=100.0,
                   force_noise=0.1 * level, force_cutoff=200.0, seed=seed)


def _about(text: str, metavar: str, kind: str) -> dict[str, str]:
    """A field's description for the programs: its help, metavar and kind of value.

    ``kind``: ``"float>=0"``, ``"float>0"``, ``"int>=0"`` or ``"limit"`` (urdf, none or N m).
    """
    return {"help": text, "metavar": metavar, "kind": kind}


@dataclass(frozen=True)
class Realism:
    """Settings that replace a scenario's own (None: keep the scenario's), one factor each.

    Attributes:
        noise: a :func:`typical_sensors` level (0: exact sensing, 1: a typical arm's).
        delay: [ticks] measurement delay.
        command_delay: [ticks] command delay of the drives.
        torque_limit: the drives' limit: ``"urdf"`` (the URDF effort), ``"none"`` or [N m].
        rate_limit: [N m/s] the drives' torque rate limit (libfranka: 1000).
        sensor_seed: the sensor noise's seed.
        coulomb: [N m] Coulomb friction on every joint of the plant.

    """

    noise: float | None = field(default=None, metadata=_about(
        "sensor noise level (0: exact sensing, 1: a typical arm's encoders and force sensor)",
        "LEVEL", "float>=0"))
    delay: int | None = field(default=None, metadata=_about(
        "measurement delay [control ticks]", "TICKS", "int>=0"))
    command_delay: int | None = field(default=None, metadata=_about(
        "command delay [control ticks]", "TICKS", "int>=0"))
    torque_limit: float | str | None = field(default=None, metadata=_about(
        "drive torque limit: the URDF effort, none, or N m on every joint", "{urdf,none,NUMBER}",
        "limit"))
    rate_limit: float | None = field(default=None, metadata=_about(
        "drive torque rate limit [N m/s] (libfranka: 1000)", "NMS", "float>0"))
    sensor_seed: int | None = field(default=None, metadata=_about(
        "seed of the sensor noise", "N", "int>=0"))
    coulomb: float | None = field(default=None, metadata=_about(
        "Coulomb friction [N m] on every joint of the plant", "NM", "float>=0"))

    def apply(self, sensors: Sensors | None, actuators: Actuators | None,
              changes: PlantChanges | None
              ) -> tuple[Sensors | None, Actuators, PlantChanges | None]:
        """The (sensors, drives, plant changes) with these settings in place of theirs.

        Raises:
            InvalidGainError: for a setting out of its range (checked by the records built).

        """
        sens = sensors
        if self.noise is not None:
            sens = typical_sensors(self.noise, sens.seed if sens is not None else 0)
        if self.delay is not None:
            sens = dataclasses.replace(sens or Sensors(), delay=self.delay)
        if self.sensor_seed is not None:
            sens = dataclasses.replace(sens or Sensors(), seed=self.sensor_seed)
        act = actuators or Actuators()
        if self.torque_limit is not None:
            act = dataclasses.replace(act, torque_limit=None if self.torque_limit == "none"
                                      else self.torque_limit)
        if self.rate_limit is not None:
            act = dataclasses.replace(act, rate_limit=self.rate_limit)
        if self.command_delay is not None:
            act = dataclasses.replace(act, delay=self.command_delay)
        if self.coulomb is not None:
            changes = dataclasses.replace(changes or PlantChanges(), coulomb=self.coulomb)
        return sens, act, changes


#: the realism settings, by name (the fields of :class:`Realism`)
REALISM = tuple(f.name for f in fields(Realism))
