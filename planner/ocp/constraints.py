r"""Constraints and variable bounds shared by the lap and the receding-horizon problems.

Both problems (:class:`planner.ocp.lap_ocp.LapOCP`, :class:`planner.ocp.horizon_ocp.HorizonOCP`) use the
same friction ellipse and the same bounds on the node variables; they are built here
once, by variable name, so a change of a limit reaches both.
"""

from __future__ import annotations

from typing import Any

from planner.ocp.limits import Limits

#: Variables of a lap node, in the order of the lap NLP's decision matrix rows.
NODE_VARIABLES = ("q", "d", "chi", "a_pos", "a_neg", "kappa")


def friction_ellipse(a_x: Any, a_y: Any, limits: Limits) -> Any:
    r"""``(a_x / a_x,max)^2 + (a_y / a_y,max)^2`` (constrained to ``<= 1``).

    Args:
        a_x: Longitudinal acceleration (CasADi expression or array).
        a_y: Node lateral acceleration ``v^2 kappa``.
        limits: The limits.

    Returns:
        The ellipse value, same shape as ``a_x``.
    """
    return (a_x / limits.a_x_max) ** 2 + (a_y / limits.a_y_max) ** 2


def node_bounds(limits: Limits) -> dict[str, tuple[float, float]]:
    r"""Bounds of the node variables other than ``d`` (whose bounds depend on ``s``).

    ``q = v^2`` in ``[v_min^2, v_max^2]``, ``|chi| <= chi_max``,
    ``0 <= a_pos, a_neg <= a_x,max``, ``|kappa| <= kappa_max``.

    Args:
        limits: The limits.

    Returns:
        ``name -> (lower, upper)`` for ``q, chi, a_pos, a_neg, kappa``.
    """
    return {
        "q": (limits.v_min**2, limits.v_max**2),
        "chi": (-limits.chi_max, limits.chi_max),
        "a_pos": (0.0, limits.a_x_max),
        "a_neg": (0.0, limits.a_x_max),
        "kappa": (-limits.kappa_max, limits.kappa_max),
    }
