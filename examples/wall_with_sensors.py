"""A wall and real sensors: the five-bar presses on a 2e4 N/m wall, measured through noise.

    python examples/wall_with_sensors.py

``five_bar_wall`` presses the interaction point P on a Kelvin-Voigt wall with 5 N and slides
along it. Here it runs once in the ideal world and once with typical sensors (encoder
quantisation and noise, velocity by differentiation, a noisy force sensor) and a one-tick
measurement delay; the result logs the true and the measured signals side by side.
"""

import numpy as np

import clic
from clic.sim.contact import contact_metrics

ideal = clic.scenario("five_bar_wall")
noisy = clic.with_realism(ideal, noise=1.0, delay=1, sensor_seed=0)
for label, case in (("ideal", ideal), ("sensors", noisy)):
    for name in ("clic", "clic_no_beta"):
        r = clic.run(case, name)
        c = contact_metrics(r, case.force, case.load_robot(), case.impedance, case.trajectory,
                            case.frame)
        force_noise = np.std(r.f_e_meas[-2000:, 0] - r.f_e[-2000:, 0])
        print(f"{label:8s} {name:13s} force error {c['force_error_ss']:.3f} N, "
              f"peak penetration {1e3 * c['peak_penetration']:.2f} mm, "
              f"contact losses {c['contact_losses']}, measured-force noise {force_noise:.3f} N")
