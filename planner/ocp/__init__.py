r"""Optimal control of one lap: the CasADi side of the planner (no torch).

The spatial kinematic model (:mod:`~planner.ocp.model`), the vehicle limits and
constraints, the periodic lap problem (:mod:`~planner.ocp.lap_ocp`) and the
receding-horizon window (:mod:`~planner.ocp.horizon_ocp`), their solvers (Ipopt,
FATROP, the LDL^T KKT factorization, compiled derivatives) and
:class:`~planner.ocp.lap_planner.LapPlanner`, which puts them together as the black box
``theta -> Trajectory``.
"""
