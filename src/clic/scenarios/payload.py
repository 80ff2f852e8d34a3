"""A plant that changes under the controller: the Panda taking an unknown payload."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..control.trajectory import Phased, SumOfSines
from ..model.description import load_robot
from ..sim.scenario import Scenario
from ..world.plant import Payload, PlantChanges
from .generic import EXCITATION_FADE, designed_excitation, generic_scenario, home_posture
from .paper import PAPER_GAMMA

#: [kg], [m], [kg m^2] the unknown payload of panda_payload: a 10 cm aluminium-like cube, 5 cm
#: below the flange's tool point
PAYLOAD_MASS, PAYLOAD_COM, PAYLOAD_T_ON = 1.5, (0.0, 0.0, 0.05), 5.0


def panda_payload() -> Scenario:
    """Panda takes an unknown 1.5 kg payload at t = 5 s while it moves.

    The generic scenario (impedance, gains with the paper's gamma = 2, as the re-learning table
    is measured, force, theta_hat(0)), with the designed excitation
    kept all along (it fades in from rest over EXCITATION_FADE, then repeats with period
    tau_d): learning before the change and re-learning after it see the same motion. The
    payload: PAYLOAD_MASS at PAYLOAD_COM in the tool frame, inertia of a 10 cm cube; 15 s.
    """
    sc = generic_scenario("panda", duration=15.0, excitation="designed", gamma=PAPER_GAMMA)
    robot = load_robot("panda")
    n = robot.n
    home = home_posture(robot)
    rest = SumOfSines(home, np.zeros((n, 1)), np.ones((n, 1)), np.zeros((n, 1)))
    traj = Phased(rest, designed_excitation(robot).trajectory, 0.0, EXCITATION_FADE)
    side = 0.1
    inertia = np.full(3, PAYLOAD_MASS * side**2 / 6)
    payload = Payload(PAYLOAD_MASS, sc.frame or "panda_hand_tcp", PAYLOAD_COM, inertia,
                      t_on=PAYLOAD_T_ON)
    return dataclasses.replace(sc, name="panda_payload", trajectory=traj, q0=traj(0.0).q,
                               task=None, changes=PlantChanges(payload=payload))
