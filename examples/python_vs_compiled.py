"""The Python reference against the compiled backend: the same closed loop, two implementations.

    python examples/python_vs_compiled.py

The compiled kernel (the regressors, the CLIC tick and the loop in C++) is checked against the
Python implementation, which is the reference: here on 2 s of the paper's Case 1 with sensors,
the trajectories agree to rounding and the kernel runs much faster. ``Result.params["backend"]``
records where each part ran (plant, controller, loop).
"""

import time

import numpy as np

import clic

case = clic.with_realism(clic.scenario("paper1"), noise=1.0, sensor_seed=0)
results = {}
for backend in ("python", "native"):
    start = time.perf_counter()
    results[backend] = r = clic.run(case, "clic", duration=2.0, backend=backend)
    print(f"{backend:6s} {time.perf_counter() - start:6.2f} s wall for 2 s simulated, "
          f"ran on {r.params['backend']}")
py, nat = results["python"], results["native"]
for name in ("q", "u", "theta_hat"):
    scale = max(1.0, float(np.abs(py.series[name]).max()))
    print(f"max difference in {name}: {np.abs(py.series[name] - nat.series[name]).max() / scale:.1e}"
          " (relative)")
