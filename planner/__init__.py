r"""The CasADi spatial-domain MPC trajectory planner: the black box ``theta -> Trajectory``."""

from planner.ocp.lap_planner import LapPlanner
from planner.ocp.limits import DEFAULT_THETA_BOUNDS, FEATURE_NAMES, Limits
from planner.ocp.trajectory import PlannerError, Trajectory
from planner.settings import PlannerSettings, PlannerSettingsError
from planner.track import Track, TrackError, VehicleFootprint

__all__ = [
    "DEFAULT_THETA_BOUNDS",
    "FEATURE_NAMES",
    "LapPlanner",
    "Limits",
    "PlannerError",
    "PlannerSettings",
    "PlannerSettingsError",
    "Track",
    "TrackError",
    "Trajectory",
    "VehicleFootprint",
]
