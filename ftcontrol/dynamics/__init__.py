"""Dynamics of the arms: hand-derived (planar 2R/3R), Pinocchio (any serial arm), MuJoCo."""

from ftcontrol.dynamics.analytic import AnalyticDynamics
from ftcontrol.dynamics.mjdyn import MujocoDynamics
from ftcontrol.dynamics.pinocchio import PinocchioDynamics, build_pinocchio_model

__all__ = ["AnalyticDynamics", "MujocoDynamics", "PinocchioDynamics", "build_pinocchio_model"]
