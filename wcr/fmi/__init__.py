"""The FMI 2.0 adapters: the variable tables, the pythonfmu slaves, building the FMUs, the code
cache an FMU imports its copy of wcr from, the settings of non-Python hosts, running FMUs with fmpy.

Imports wcr.physics, wcr.solver, wcr.control and wcr.stack_defects; nothing above.
"""
