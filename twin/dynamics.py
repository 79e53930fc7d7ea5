"""The engine: Pinocchio's ABA with the soil and the actuator, in the paper's coordinates.

Pinocchio's own conventions stay in this module. Its planar joint holds
``q = (x, y, cos th, sin th)`` and a body-frame velocity ``v = (R^T (Q1', Q2'), Q3')``; the
paper's Q1', Q2' are world-frame, so ``Q1'', Q2'' = R (a_body + omega x v_body)``. The soil's
resultant enters as an external force on the reaction mass (``fext`` is a spatial force in the
joint's frame about its origin, which is the centre of gravity); the actuator and oil column
enter as the prismatic joint's force.
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .force_elements import soil_wrench

# Pinocchio's joint ids of the facility's chain (0 is the universe): the planar joint carries
# the reaction mass (Q1..Q3 at velocity indices 0..2), the prismatic slide the table (Q4 at
# velocity index 3). Any further joints (a specimen's) come after them.
REACTION_MASS_JOINT = 1
TABLE_JOINT = 2
SLIDE_INDEX = 3

def pinocchio_configuration(Q) -> np.ndarray:
    """Pinocchio's q (planar x, y, cos, sin; prismatic) of Q1..Q4 (4,) [m, m, rad, m]."""
    return np.array([Q[0], Q[1], math.cos(Q[2]), math.sin(Q[2]), Q[3]])


class Dynamics:
    """Work data for one facility (the ``pin.Data`` and buffers); the facility stays untouched."""

    def __init__(self, facility):
        self.model = facility.model
        self.data = facility.model.createData()
        self._q = np.zeros(self.model.nq)
        self._v = np.zeros(self.model.nv)
        self._tau = np.zeros(self.model.nv)
        self._fext = pin.StdVec_Force()
        for _ in range(self.model.njoints):
            self._fext.append(pin.Force.Zero())
        self._soil = self._fext[1].vector  # a view: writing it sets the reaction mass's force
        self._springs = facility.spring_sums
        self._dashpots = facility.dashpot_sums
        self._k4 = facility.oil_column_stiffness
        self._d4 = facility.oil_column_damping

    def accelerations(self, x, y, th, z, xd, yd, w, zd, actuator_force, external=None):
        """(Q1'', Q2'', Q3'', Q4'') for the state (Q, Q') and the actuator force [N] (floats).

        ``external``: optional generalised forces added on (Q1, Q2, Q3, Q4) [N, N, N m, N]
        (world-frame force and moment on the reaction mass's centre of gravity, force on the
        table along the slide), e.g. the loads of a manufactured solution.
        """
        c, s = math.cos(th), math.sin(th)
        fx, fy, mz = soil_wrench(self._springs, self._dashpots, x, y, c, s, xd, yd, w)
        if external is not None:
            ex, ey, em, ez = external
            fx, fy, mz, actuator_force = fx + ex, fy + ey, mz + em, actuator_force + ez
        q, v, f = self._q, self._v, self._soil
        q[0] = x
        q[1] = y
        q[2] = c
        q[3] = s
        q[4] = z
        vx = c * xd + s * yd
        vy = c * yd - s * xd
        v[0] = vx
        v[1] = vy
        v[2] = w
        v[3] = zd
        f[0] = c * fx + s * fy
        f[1] = c * fy - s * fx
        f[5] = mz
        self._tau[3] = actuator_force - self._k4 * z - self._d4 * zd
        ax, ay, wd, zdd = pin.aba(self.model, self.data, q, v, self._tau, self._fext).tolist()
        ax -= w * vy
        ay += w * vx
        return c * ax - s * ay, s * ax + c * ay, wd, zdd

    def static_forces(self, q, actuator_force=0.0) -> np.ndarray:
        """Net generalised force at rest on (Q1, Q2, Q3, Q4) [N, N, N m, N]: zero at equilibrium.

        Soil springs, oil column, actuator and gravity, world-frame components like Q.
        """
        x, y, th, z = (float(v) for v in q)
        c, s = math.cos(th), math.sin(th)
        fx, fy, mz = soil_wrench(self._springs, self._dashpots, x, y, c, s, 0.0, 0.0, 0.0)
        self._q[:] = (x, y, c, s, z)
        weight = pin.computeGeneralizedGravity(self.model, self.data, self._q)
        gx, gy = weight[0], weight[1]
        return np.array([fx - (c * gx - s * gy), fy - (s * gx + c * gy), mz - weight[2],
                         actuator_force - self._k4 * z - weight[3]])


def inverse_dynamics(facility, q, qd, qdd, actuator_force: float = 0.0) -> np.ndarray:
    """Generalised forces on (Q1, Q2, Q3, Q4) [N, N, N m, N] for which the twin moves with ``qdd``.

    The ``external`` of `Facility.accelerations(q, qd, actuator_force, external=...)` that makes
    it return ``qdd``, from Pinocchio's RNEA with the soil as external force. Pinocchio's planar
    joint takes the body-frame velocity ``v_b = R^T (Q1', Q2')`` and its rate
    ``a_b = R^T (Q1'', Q2'') + Q3' (v_b,y, -v_b,x)``; its joint force (body frame) becomes the
    world-frame generalised force ``R f_b`` (virtual work). ``q, qd, qdd``: (4,) or
    (n_times x 4) in the paper's units; returns the same shape.
    """
    single = np.ndim(q) == 1
    q, qd, qdd = (np.atleast_2d(np.asarray(v, dtype=float)) for v in (q, qd, qdd))
    if not q.shape == qd.shape == qdd.shape or q.shape[1] != 4:
        raise ValueError(f"q, qd, qdd: expected equal shapes (4,) or (n_times x 4), got "
                         f"{q.shape}, {qd.shape}, {qdd.shape}")
    model = facility.model
    data = model.createData()
    fext = pin.StdVec_Force()
    for _ in range(model.njoints):
        fext.append(pin.Force.Zero())
    forces = np.empty_like(q)
    for n, ((x, y, th, z), (xd, yd, w, zd), (xdd, ydd, wd, zdd)) in enumerate(zip(q, qd, qdd)):
        c, s = math.cos(th), math.sin(th)
        vx, vy = c * xd + s * yd, -s * xd + c * yd
        ax, ay = c * xdd + s * ydd + w * vy, -s * xdd + c * ydd - w * vx
        fx, fy, mz = soil_wrench(facility.spring_sums, facility.dashpot_sums, x, y, c, s, xd, yd, w)
        fext[1] = pin.Force(np.array([c * fx + s * fy, -s * fx + c * fy, 0.0, 0.0, 0.0, mz]))
        tau = pin.rnea(model, data, np.array([x, y, c, s, z]), np.array([vx, vy, w, zd]),
                       np.array([ax, ay, wd, zdd]), fext)
        slide = actuator_force - facility.oil_column_stiffness * z - facility.oil_column_damping * zd
        forces[n] = (c * tau[0] - s * tau[1], s * tau[0] + c * tau[1], tau[2], tau[3] - slide)
    return forces[0] if single else forces
