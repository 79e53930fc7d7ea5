"""Static equilibrium under gravity: where a run starts.

The springs of Eq. (22) are unstressed at Q = 0 (ERRATA, Section 2), so gravity settles the
facility; the equilibrium solves ``soil(Q) + oil column(Q4) + joint springs(Q) - gravity(Q) = 0``
by Newton's method on Pinocchio's generalised gravity. A Bouc-Wen spring settles on its elastic
branch, its variable z = A u (`twin.force_elements.JointElements.settled`: where a run starts
it), so it holds with its initial stiffness.
"""
from __future__ import annotations

import numpy as np

from ..errors import FacilityError
from .engine import Dynamics

__all__ = ["static_equilibrium"]

# Newton's forward-difference steps: mm-scale settlement on the reaction mass's and the joints'
# coordinates, a tenth of that on its rotation [m, rad].
_STEP = 1e-7
_ROTATION_STEP = 1e-8


def static_equilibrium(facility, *, start=None, max_iterations: int = 50) -> np.ndarray:
    """Q (nv,) [m, m, rad, m, ...] at which the facility rests under gravity, actuator idle.

    Directions with no stiffness (no spring restrains them and no force drives them) stay at
    ``start`` (default 0). Raises FacilityError when no equilibrium exists (e.g. a table with
    no oil column on a tilted reaction mass).
    """
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, int) or max_iterations < 1:
        raise ValueError(f"static_equilibrium: max_iterations = {max_iterations!r} must be an integer >= 1")
    dyn = Dynamics(facility)
    elements = facility.resolved_elements
    nv = facility.model.nv

    def residual_at(q):
        q = q.tolist()
        external = elements.generalized_forces(q, [0.0] * nv, elements.settled(q)) if elements else None
        return dyn.static_forces(q, external=external)

    q = np.zeros(nv) if start is None else np.array(start, dtype=float)
    weight = facility.total_mass * max(facility.gravity, 1e-300)
    # residual scale: forces against the weight, the moment against weight x 1 m
    tolerance = 1e-12 * weight
    for _ in range(max_iterations):
        residual = residual_at(q)
        if np.max(np.abs(residual)) <= tolerance:
            _check_elastic(facility, elements, q)
            return q
        steps = np.full(nv, _STEP)
        steps[2] = _ROTATION_STEP
        jacobian = np.empty((nv, nv))
        for j, h in enumerate(steps):
            dq = np.zeros(nv)
            dq[j] = h
            jacobian[:, j] = (residual_at(q + dq) - residual) / h
        q = q + np.linalg.lstsq(jacobian, -residual, rcond=1e-13)[0]
    raise FacilityError(f"{facility.name}: no static equilibrium found (residual "
                        f"{np.abs(residual).max():.3g} N after {max_iterations} Newton steps)")


def _check_elastic(facility, elements, q):
    """A Bouc-Wen spring's settlement must stay well below its yield displacement
    ``(A / (beta + gamma))^(1/n) / A`` (z's ceiling over the elastic slope A), where z = A u holds."""
    for index, e in elements.hysteretic:
        law = e.law
        if law.beta + law.gamma > 0 and law.A > 0:
            yield_displacement = (law.A / (law.beta + law.gamma)) ** (1.0 / law.n) / law.A
            if abs(q[index]) > 0.1 * yield_displacement:
                raise FacilityError(f"{facility.name}: the spring on '{e.joint}' settles {q[index]:.4g} under "
                                    f"gravity, beyond a tenth of its yield displacement {yield_displacement:.4g}: "
                                    "it would not start on its elastic branch")
