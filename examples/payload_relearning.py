"""Re-learning after a payload: the Panda takes an unknown 1.5 kg at t = 5 s.

    python examples/payload_relearning.py

With the paper's rule the excitation window is frozen at T_e, and its composite term keeps
pulling theta_hat back to the parameters without the payload. With ``relearn=r*`` CLIC watches
the frozen window's prediction residual; past r* it re-arms the window and learns again. The
parameter error is against the plant with the payload (the logged theta_plant).
"""

import clic
from clic.sim.contact import relearning_metrics

case = clic.scenario("panda_payload")
t_on = case.changes.payload.t_on
for label, gains in (("paper (frozen)", {}), ("relearn r* = 0.05", {"relearn": 0.05})):
    r = clic.run(case, "clic", **gains)
    m = relearning_metrics(r, t_on, r.theta_plant[-1])
    rearmed = ", ".join(f"{t:.3f}" for t in m["rearm_times"]) or "-"
    print(f"{label:18s} re-armed at [{rearmed}] s, theta error {m['theta_error_before']:.3f} "
          f"before / {m['theta_error_after']:.2e} at the end, max |e| over the last 2 s "
          f"{m['e_after']:.3f} N m (before the change {m['e_before']:.3f})")
