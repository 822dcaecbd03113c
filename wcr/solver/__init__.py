"""The numerics: the stiff solvers (compiled Radau IIA, SciPy's Radau and LSODA, behind one small
interface), the integrator that steps the model with lift-off and divergence detection, and runs
of the core over a case without any FMI.

Imports wcr.physics (and wcr.stack_defects for SciPy's defects) only.
"""
