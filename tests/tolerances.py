"""Named tolerances shared by the tests (one place, tight, each with its reason)."""

#: exact identities in double precision (same quantity, two algorithms)
EXACT = 1e-10
#: the closure residual [m] kept by the passive-joint solver
CLOSURE = 1e-12
#: relative error of the regressor identity against Pinocchio's RNEA on serial arms
REGRESSOR_REL = 1e-9
#: Pinocchio's proximal constraint dynamics (mu = 1e-8) against the reduced forward dynamics
CONSTRAINT_DYNAMICS = 1e-6
#: central finite differences with h = 1e-6 (truncation ~h^2, rounding ~eps/h)
FINITE_DIFF = 1e-6
