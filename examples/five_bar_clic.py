"""CLIC on the paper's five-bar: Case 1 at 1 kHz against the adaptive baseline.

    python examples/five_bar_clic.py

The scenario is the paper's (clic.scenarios.paper): its trajectory, interaction force, target
impedance and gains, 18 s at 1 kHz. T_e is the instant the excitation test passes, after
which CLIC's parameter error converges; the adaptive baseline's drifts (docs/paper.md).
"""

import clic

case = clic.scenario("paper1")
for name in ("clic", "adaptive"):
    result = clic.run(case, name)  # the compiled backend when it is built here
    m = result.metrics()
    print(f"{name:9s} max |e| over the last 2 s {m['e_max_last2s']:.4f} N m, "
          f"parameter error {m['theta_rel_error']:.2%}, peak torque {m['u_peak']:.1f} N m"
          + (f", T_e {result.T_e} s" if result.T_e is not None else ""))
