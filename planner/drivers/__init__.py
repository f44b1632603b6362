r"""Human driving: demonstration laps, the driver model and the decision makers.

The laps table and its loader (:mod:`~planner.drivers.laps`), synthetic demonstrations
(:mod:`~planner.drivers.demonstrations`), the heteroscedastic GP of speed over
arc length (:class:`~planner.drivers.driver_model.DriverModel`) and the utilities built on it
(:class:`~planner.drivers.decision_makers.VirtualDecisionMaker`,
:class:`~planner.drivers.decision_makers.SimulatedPassenger`).
"""
