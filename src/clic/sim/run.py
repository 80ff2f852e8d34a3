"""Run a scenario with a named controller: the one call behind every program and study."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..util.arguments import positive
from .backend import Backend, resolve
from .controllers import make_controller
from .scenario import Scenario
from .simulator import Result, Simulator


def run(scenario: Scenario, controller: str, rate_hz: float = 1000.0,
        duration: float | None = None, substeps: int | None = None,
        progress: Callable[[float], None] | None = None, backend: str | Backend = "auto",
        log_every: int = 1, **overrides: Any) -> Result:
    """Simulate ``scenario`` with ``controller`` at ``rate_hz``; returns the :class:`Result`.

    ``duration``: [s] simulated time (None: the scenario's). ``backend``: ``"auto"`` (compiled
    controller tick and closed loop when the kernel builds here), ``"native"`` or ``"python"``
    (the reference implementation), see :mod:`clic.native`. ``log_every``: keep every k-th
    tick in the log (the metrics use every tick), see :class:`~clic.sim.simulator.Simulator`.
    ``substeps``: RK4 steps per period (None: as many as the plant needs). ``overrides``:
    controller gains (``gamma=...``). A generic scenario's learning rate is set for the control
    rate it was built for (:func:`generic_scenario`'s ``rate_hz``): build it for the rate you
    run at.
    """
    rate_hz = positive("rate_hz", rate_hz)
    duration = scenario.duration if duration is None else positive("duration", duration)
    dt = 1.0 / rate_hz
    backend = resolve(backend)  # once, for the controller, the plant and the loop
    plant, model = scenario.make_plant(), scenario.load_robot()
    ctrl = make_controller(controller, scenario, model, dt, backend, **overrides)
    sim = Simulator(plant, ctrl, scenario.target(), scenario.force, scenario.frame, dt, substeps,
                    backend=backend, log_every=log_every, sensors=scenario.sensors,
                    actuators=scenario.actuators, guard=scenario.guard)
    result = sim.run(scenario.q0, scenario.dq0, duration, progress)
    result.params["scenario"] = scenario.name
    result.params["overrides"] = {k: v for k, v in overrides.items() if np.isscalar(v)}
    return result
