"""The example controllers' laws (motion, waypoint guidance, adhesion), free of FMI.

Imports wcr.physics only; the controller FMUs in wcr.fmi wrap them.
"""
