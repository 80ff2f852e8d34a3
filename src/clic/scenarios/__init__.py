"""Scenarios by name: the paper's cases, the contact scenarios, the payload scenario.

:func:`get` (``clic.scenario(name)``, ``--scenario NAME`` on the programs) builds the scenario
called ``name`` with its own settings; :func:`~clic.scenarios.generic.generic_scenario` builds
one for any robot by rules. Each holds its realism settings (environment, sensors, drives,
plant changes) in one place; :func:`clic.sim.scenario.with_realism` overrides them.

Modules: :mod:`.paper` (Case 1, Case 2), :mod:`.generic` (any robot), :mod:`.contact` (a tool
on a wall or a table), :mod:`.payload` (a payload taken while moving), :mod:`.mujoco` (plants
MuJoCo simulates).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from ..errors import UnknownNameError
from ..sim.scenario import Scenario
from .contact import five_bar_wall, panda_surface
from .generic import generic_scenario
from .mujoco import panda_mujoco, panda_mujoco_surface
from .paper import paper_case
from .payload import panda_payload

__all__ = ["SCENARIOS", "five_bar_wall", "generic_scenario", "get", "panda_mujoco",
           "panda_mujoco_surface", "panda_payload", "panda_surface", "paper_case"]

#: name -> factory of every scenario :func:`get` knows
SCENARIOS: dict[str, Callable[[], Scenario]] = {
    "paper1": lambda: dataclasses.replace(paper_case(1), name="paper1"),
    "paper2": lambda: dataclasses.replace(paper_case(2), name="paper2"),
    "five_bar_wall": five_bar_wall,
    "panda_surface": panda_surface,
    "panda_payload": panda_payload,
    "panda_mujoco": panda_mujoco,
    "panda_mujoco_surface": panda_mujoco_surface,
}


def get(name: str) -> Scenario:
    """The scenario called ``name`` (one of :data:`SCENARIOS`), with its own settings.

    The names: ``paper1``, ``paper2``, ``five_bar_wall``, ``panda_surface``, ``panda_payload``,
    and, with the ``mujoco`` extra, ``panda_mujoco`` and ``panda_mujoco_surface``.

    Raises:
        UnknownNameError: for an unknown name (lists the known ones).

    """
    if not isinstance(name, str) or name not in SCENARIOS:
        raise UnknownNameError(f"unknown scenario {name!r}; choose from {', '.join(SCENARIOS)}")
    return SCENARIOS[name]()
