"""The controllers and what they are built from.

:mod:`.impedance` (the target impedance, the reference generator), :mod:`.trajectory` (desired
motions), :mod:`.filters` (exact first-order filters), :mod:`.excitation` (the sliding-window
Q(t), N(t) and T_e), :mod:`.excitation_design` (motions designed to excite), :mod:`.base` (the
controller protocol), :mod:`.clic` (CLIC), :mod:`.native_clic` (its tick compiled),
:mod:`.adaptive`, :mod:`.sliding_mode`, :mod:`.computed_torque` (the baselines).
"""
