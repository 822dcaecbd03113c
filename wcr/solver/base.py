"""What every solver of this package shares: its failure, and the finite-difference Jacobian's step
(both Radau solvers use it; it lives here so that radau.py and solvers.py need not import each other).
"""


class SolverFailure(RuntimeError):
    """The solver cannot go on (step size below the resolution of time, a non-finite state)."""


#: Relative step and smallest scale of the finite-difference Jacobian (both Radau solvers).
#: SciPy's adaptive num_jac grows its step without bound on columns with no effect (X, Y) and then
#: returns poor columns (measured: 4,700 steps instead of 250 on Case 2); a fixed relative step is
#: accurate here.
JACOBIAN_STEP = 1.5e-8
JACOBIAN_SCALE = 1e-2
