"""The robot model: URDF, loop closures, dynamics and regressors in independent coordinates.

:mod:`.urdf` (safe parsing, constraints, transmissions, robot names), :mod:`.consistency`
(load-time checks), :mod:`.closure` (closure residual, Jacobian, bias, tangent map),
:mod:`.description` (:class:`RobotModel`, the immutable description, and ``load_robot``),
:mod:`.state` (:class:`Robot`, one state: M, C, g, F, dynamics, Jacobians, regressors),
:mod:`.dynamics` (the :class:`Dynamics` protocol both backends implement),
:mod:`.native_robot` (the compiled one), :mod:`.joint_terms` (friction and armature as
parameters), :mod:`.regressor` (base parameters,
parametrisations), :mod:`.paper` (the paper's closed form), :mod:`.validation` (the table of
``clic-validate``).
"""
