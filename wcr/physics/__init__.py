"""The paper's model: parameters, the equations of motion, the paper's cases, the modal
coordinates of the robot's mirror symmetry, and the marks that let compiled code call the equations.

Imports nothing of wcr (NumPy and, lazily, Numba only): everything else stands on it.
"""
