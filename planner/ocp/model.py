r"""Curvilinear kinematic vehicle model in the spatial domain [Theiner2025prior]_.

State ``x = [v, d, chi]`` (speed, lateral offset, heading deviation), input
``u = [a_x, kappa]`` (longitudinal acceleration, path curvature). In time,
``v' = a_x``, ``d' = v sin(chi)``, ``chi' = v kappa - s' kappa_ref`` with the progress
rate ``s' = v cos(chi) / (1 - kappa_ref d)``. Dividing by ``s'`` gives the spatial
model ``dx/ds``, discretized with explicit Euler over steps ``h``.

**Speed in energy form.** Explicit Euler on ``dv/ds = a_x / s'`` has a ``1/v`` that
an optimizer can exploit: slowing to 1-4 m/s at one node makes turning cheap, and one
5 m step later ``v`` jumps back to 27 m/s. We therefore apply explicit Euler to the
kinetic energy ``E = v^2 / 2``, whose spatial derivative
``dE/ds = a_x (1 - kappa_ref d) / cos(chi)`` has no ``1/v``:
``v_{k+1}^2 = v_k^2 + 2 h a_x (1 - kappa_ref d) / cos(chi)``. Changing speed now costs
the distance it physically takes, and the Euler lap time agrees with a trapezoidal
recount of the same solution (tested within 1% over the box corners). ``d`` and
``chi`` use plain explicit Euler as in the paper. The optimal control problems carry
``q = v^2`` as their speed variable, so that every step is explicit,
``x_{k+1} = F(x_k, u_k)``.

"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

STATE_NAMES = ("v", "d", "chi")
INPUT_NAMES = ("a_x", "kappa")


def _lib(*values: Any) -> Any:
    r"""CasADi for symbolic arguments, NumPy for numbers and arrays."""
    symbolic = any(isinstance(v, (ca.SX, ca.MX, ca.DM)) for v in values)
    return ca if symbolic else np


class SpatialKinematicModel:
    r"""The discrete spatial model; methods accept CasADi or NumPy values."""

    n_x = len(STATE_NAMES)
    n_u = len(INPUT_NAMES)

    @staticmethod
    def path_factor(d: Any, kappa_ref: Any) -> Any:
        r"""``1 - kappa_ref * d``, positive away from the singularity."""
        return 1 - kappa_ref * d

    def time_per_length(self, q: Any, d: Any, chi: Any, kappa_ref: Any) -> Any:
        r"""``1 / s' = (1 - kappa_ref d) / (v cos chi)`` (s/m) with ``v = sqrt(q)``."""
        lib = _lib(q, d, chi, kappa_ref)
        return self.path_factor(d, kappa_ref) / (lib.sqrt(q) * lib.cos(chi))

    def step(self, q: Any, d: Any, chi: Any, a_x: Any, kappa: Any, kappa_ref: Any, h: Any) -> tuple[Any, Any, Any]:
        r"""One explicit Euler step of length ``h`` (speed in energy form).

        Args:
            q: Squared speed ``v^2`` at the start of the step.
            d, chi: Lateral offset and heading deviation at the start of the step.
            a_x, kappa: Inputs held over the step.
            kappa_ref: Reference curvature at the start of the step.
            h: Step length (m).

        Returns:
            ``(q_next, d_next, chi_next)``.
        """
        lib = _lib(q, d, chi, a_x, kappa, kappa_ref)
        factor = self.path_factor(d, kappa_ref)
        q_next = q + 2 * h * a_x * factor / lib.cos(chi)
        d_next = d + h * factor * lib.tan(chi)
        chi_next = chi + h * (kappa * factor / lib.cos(chi) - kappa_ref)
        return q_next, d_next, chi_next

    @staticmethod
    def lateral_acceleration(q: Any, kappa: Any) -> Any:
        r"""``a_y = v^2 kappa`` (m/s^2) from ``q = v^2``, at a node."""
        return q * kappa

    @staticmethod
    def step_lateral_acceleration(q: Any, q_next: Any, kappa: Any) -> Any:
        r"""Mean lateral acceleration over a step, ``kappa (q_k + q_{k+1}) / 2``.

        ``q`` is linear in ``s`` over an energy-form Euler step, so this is the exact
        mean of ``v^2 kappa`` over the step. The comfort cost uses it instead of the
        node value ``v_k^2 kappa_k``: with the node value, a solution could brake to
        ``v_min`` at one node, turn by up to ``h kappa_max`` (1 rad at 5 m) almost for
        free, and be back at speed one step later (measured: Euler lap time 22% above
        the mean-speed recount at the box corner ``theta = [-3, -3, 1, -3, 1]``).
        """
        return 0.5 * kappa * (q + q_next)
