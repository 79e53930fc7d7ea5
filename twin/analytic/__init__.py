"""Analytic models of the facility: cross-checks of the twin (the paper's Sections 2-3).

- `twin.analytic.paper`: the paper's Eqs. (36)-(39) in the canonical form Eq. (43), as printed
  or as derived with SymPy from its own T, V, D (Eqs. (16), (27), (34));
- `twin.analytic.rigid_body`: Lagrange's equations of the two rigid bodies (true kinetic
  energy, eccentric table, exact dashpot rates), derived with SymPy;
- here, the helpers of the cross-validation that need the twin's engine: the twin's inverse
  dynamics in Q (`twin.dynamics.inverse_dynamics`, Pinocchio's RNEA), the locked model of
  Section 3.1 b) and a fixed-step RK4.

SymPy is imported on the first use of a model (derivation and compilation take about a
second, once per process), never on ``import twin``.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from ..dynamics import inverse_dynamics as twin_inverse_dynamics
from . import paper, rigid_body
from .rigid_body import TwoBodyParameters

__all__ = ["TwoBodyParameters", "integrate", "paper", "rigid_body", "rk4", "rotating_rod_model",
           "twin_inverse_dynamics"]


def rotating_rod_model(facility) -> pin.Model:
    """The facility with Q1 = Q2 = 0 locked (Section 3.1 b)): a revolute joint about z at the
    reaction mass's centre of gravity replaces the planar joint.

    ``pin.buildReducedModel`` cannot lock part of a planar joint, so the URDF is rewritten.
    The model has q = v = (Q3 [rad], Q4 [m]); the soil is not in it (a URDF cannot say it);
    gravity is the facility's. Drive it with ``tau = (0, F - k4 Q4 - d4 Q4')``.
    """
    root = ET.fromstring(facility.urdf)
    joint = next(j for j in root.findall("joint") if j.find("child").get("link") == "reaction_mass")
    joint.set("type", "revolute")
    for old in joint.findall("limit") + joint.findall("axis"):
        joint.remove(old)
    ET.SubElement(joint, "axis", xyz="0 0 1")
    ET.SubElement(joint, "limit", lower="-1e6", upper="1e6", velocity="1e6", effort="1e15")
    model = pin.buildModelFromXML(ET.tostring(root, encoding="unicode"))
    model.gravity = pin.Motion(np.array([0.0, -facility.gravity, 0.0, 0.0, 0.0, 0.0]))
    return model


def rk4(rhs, t, y0) -> np.ndarray:
    """Classical fixed-step fourth-order Runge-Kutta over the grid ``t`` (n_times,) [s].

    ``rhs(t, y) -> dy/dt``; one step per grid interval. Returns the states (n_times x n_state).
    """
    t = np.asarray(t, dtype=float)
    y = np.empty((t.size, np.size(y0)))
    y[0] = y0
    for n in range(t.size - 1):
        h, tn, yn = t[n + 1] - t[n], t[n], y[n]
        k1 = rhs(tn, yn)
        k2 = rhs(tn + h / 2, yn + h / 2 * k1)
        k3 = rhs(tn + h / 2, yn + h / 2 * k2)
        k4 = rhs(tn + h, yn + h * k3)
        y[n + 1] = yn + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


def integrate(accelerations, t, q0, qd0, *, rtol: float, atol) -> tuple:
    """Integrate ``Q'' = accelerations(t, Q, Q')`` over the grid ``t`` (n_times,) [s].

    SciPy's Dormand-Prince 8(5,3) (``ode('dop853')``) stepped from one grid point to the next,
    so that no step straddles a kink of a drive that is piecewise linear on the grid.
    ``q0, qd0`` (4,): the state at ``t[0]``; ``atol``: scalar or (8,) absolute tolerances on
    (Q [m, m, rad, m], Q' [m/s, m/s, rad/s, m/s]). Returns (q, qd, qdd), each (n_times x 4).
    """
    from ..kernels import integrate_on_grid

    t = np.asarray(t, dtype=float)
    atol = np.broadcast_to(np.asarray(atol, dtype=float), (8,))
    if not (0 < rtol < 1) or not np.all(atol > 0):
        raise ValueError(f"rtol = {rtol!r} must be in (0, 1) and atol = {atol.tolist()} > 0")
    units = atol / atol.min()  # ode takes one scalar atol: integrate the state in units of atol

    def rhs(time, z):
        y = z * units
        return np.concatenate([y[4:], accelerations(time, y[:4], y[4:])]) / units

    start = np.concatenate([q0, qd0]) / units
    states = integrate_on_grid(rhs, start, t, rtol=rtol, atol=float(atol.min()), method="dop853") * units
    qdd = np.array([accelerations(time, y[:4], y[4:]) for time, y in zip(t, states)])
    return states[:, :4], states[:, 4:], qdd
