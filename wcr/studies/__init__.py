"""Studies over the FMU: the paper's cases reproduced with figures, and parameter sweeps on Dask.

Imports wcr.fmi and below.
"""
