"""System-level co-simulation: SSP archives, the project's fmpy-driven master (Jacobi and
Gauss-Seidel), and the closed-loop waypoint mission.

Imports wcr.fmi and below.
"""
