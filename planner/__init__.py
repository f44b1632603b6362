r"""The CasADi spatial-domain MPC trajectory planner: the black box ``theta -> Trajectory``."""

from planner.limits import DEFAULT_THETA_BOUNDS, FEATURE_NAMES, Limits
from planner.simulate import LapPlanner
from planner.track import Track, TrackError, VehicleFootprint
from planner.trajectory import PlannerError, Trajectory

__all__ = [
    "DEFAULT_THETA_BOUNDS",
    "FEATURE_NAMES",
    "LapPlanner",
    "Limits",
    "PlannerError",
    "Track",
    "TrackError",
    "Trajectory",
    "VehicleFootprint",
]
