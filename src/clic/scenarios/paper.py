"""The paper's Case 1 and Case 2 (section 4), with its defaults (docs/design.md section 4).

q(0) = dq(0) = 0, q_r(0) = q(0), 18 s, the force (38) at P, theta_hat(0) = [0.6, 0.8, 1.0, 0.4,
0.4] for every model-based controller (in the paper's 5-parameter model), CLIC gains k1 = 1,
k2 = 2, gamma = 2, k_p = 4, eps = 0.01, tau_d = 4 s, alpha = 1; adaptive gain 2 and rate 4;
sliding-mode gain 5, bound 1.08, boundary 0.01.
"""

from __future__ import annotations

import numpy as np

from ..control.impedance import ImpedanceModel
from ..control.trajectory import PaperTrajectory
from ..errors import UnknownNameError
from ..sim.scenario import Scenario
from ..world.profiles import PaperForce

PAPER_THETA_HAT0 = np.array([0.6, 0.8, 1.0, 0.4, 0.4])


#: the paper's learning rates: CLIC's gamma, the adaptive baseline's Gamma
PAPER_GAMMA, ADAPTIVE_GAMMA = 2.0, 4.0


def paper_case(case: int) -> Scenario:
    """The paper's Case 1 (Md = I, Bd = 10 I, Kd = 21 I) or Case 2 (Kd = 30 I)."""
    if case not in (1, 2):
        raise UnknownNameError(f"case={case!r}: the paper has Case 1 and Case 2")
    kd = 21.0 if case == 1 else 30.0
    return Scenario(
        name=f"case{case}", robot="five_bar", impedance=ImpedanceModel(1.0, 10.0, kd, n=2),
        trajectory=PaperTrajectory(), force=PaperForce(), frame="P",
        q0=np.zeros(2), dq0=np.zeros(2), duration=18.0, theta_hat0=PAPER_THETA_HAT0.copy(),
        parametrisation="paper",
    )
