"""System-level co-simulation: SSP archives, the project's fmpy-driven master (Jacobi and
Gauss-Seidel), fmpy's own simulate_ssp with the workarounds it needs (fmpy_ssp), and the
closed-loop waypoint mission.

Imports wcr.fmi and below.
"""
