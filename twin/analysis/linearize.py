"""Linearisation about an operating point (by default the static equilibrium): (A, B, C, D).

State ``x = (dQ1, dQ2, dQ3, dQ4, Q1', Q2', Q3', Q4')`` (deviation from the operating point),
``x' = A x + B u``, outputs ``y = C x + D u``.

Inputs. ``drive="force"``: ``u = F``, the actuator's command force [N] (+F on the table,
-F on the reaction mass, the oil column -k4 Q4 - d4 Q4' in parallel). ``drive="stroke"``: the
piston follows the stroke r and the oil column sits in series, ``F = k4 (r - Q4) + d4 (r' - Q4')``
(see `twin.drive`); the input is the pair ``u = (r [m], r' [m/s])``. The pair, not r alone:
an acceleration responds to r' without lag (``D`` has an ``r'`` column), so no proper
state-space model with input r exists; a transfer function from r is ``G_r(s) + s G_r'(s)``
(`twin.analysis.modes.frequency_response` combines them). ``A`` is the same for both drives.

The Jacobian is analytic: Pinocchio's ABA derivatives (``computeABADerivatives``, which hold
``tau`` constant) plus the derivatives of the forces the twin adds: the soil's resultant
(closed form of `twin.force_elements.soil_wrench`, differentiated here) and the oil column.
Pinocchio's planar joint uses ``q = (x, y, cos th, sin th)`` with tangent steps and velocity
``v`` in the body frame; the paper's Q, Q' are world-frame, so the chain rule goes
``(Q, Q') -> (tangent, v, tau) -> ABA -> a -> Q'' = R (a + w J v)`` with ``J`` the quarter turn.
The soil enters as the planar joint's generalised force ``(R^T f, m_z)``, which equals the
local-frame external wrench `twin.dynamics.Dynamics` passes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..drive import slide_force
from ..dynamics import SLIDE_INDEX, TABLE_JOINT, pinocchio_configuration, to_body
from ..facility import FacilityError, state_vector
from ..force_elements import soil_wrench_jacobian
from .equilibrium import static_equilibrium

STATE_NAMES = ("Q1", "Q2", "Q3", "Q4", "Q1_dot", "Q2_dot", "Q3_dot", "Q4_dot")
INPUT_NAMES = {"force": ("F",), "stroke": ("r", "r_dot")}
_QUARTER_TURN = np.array([[0.0, -1.0], [1.0, 0.0]])


@dataclass(frozen=True)
class LinearModel:
    """``x' = A x + B u``, ``y = C x + D u`` about ``operating_point``.

    A (8 x 8), B (8 x n_inputs), C (n_outputs x 8), D (n_outputs x n_inputs). States, inputs
    and outputs are named (`STATE_NAMES`, ``input_names``, ``output_names`` with
    ``output_units``); output names follow `twin.Result.channels` (``B_acc_x``, ``table_acc_x``,
    ``Q1`` ...). ``mass_matrix`` (4 x 4) is the generalised mass on Q1..Q4 at the operating
    point [kg, kg m, kg m^2], for energy shares.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    drive: str
    input_names: tuple
    output_names: tuple
    output_units: tuple
    operating_point: np.ndarray
    mass_matrix: np.ndarray

    def output_index(self, name: str) -> int:
        """Row of output ``name`` in C and D; a clear error for an unknown one."""
        try:
            return self.output_names.index(name)
        except ValueError:
            raise ValueError(f"output {name!r}: not an output of this model; expected one of "
                             f"{list(self.output_names)}") from None


def linearize(facility, *, drive: str = "force", q=None, qd=None,
              actuator_force: float = 0.0) -> LinearModel:
    """The linear model of ``facility`` about ``(q, qd)`` (default: static equilibrium, at rest).

    Parameters
    ----------
    facility : Facility
    drive : "force" or "stroke"
        Input ``u = F`` [N], or ``u = (r [m], r' [m/s])``; see the module docstring.
    q : (4,), optional
        Operating point Q1, Q2 [m], Q3 [rad], Q4 [m]; default `twin.static_equilibrium`.
    qd : (4,), optional
        Operating rates [m/s, m/s, rad/s, m/s]; default 0.
    actuator_force : float
        Command force at the operating point [N].
    """
    if drive not in INPUT_NAMES:
        raise ValueError(f"drive = {drive!r}: expected one of {tuple(INPUT_NAMES)}")
    if facility.model.nv != SLIDE_INDEX + 1 or facility.joint_elements:
        extra = [facility.model.names[j] for j in range(TABLE_JOINT + 1, facility.model.njoints)]
        raise FacilityError(f"linearize: {facility.name} has joints below the table {extra} or joint "
                            "elements; the linear model covers Q1..Q4 of the facility without a specimen")
    q = static_equilibrium(facility) if q is None else state_vector(q, "q")
    qd = np.zeros(4) if qd is None else state_vector(qd, "qd")
    jac = acceleration_jacobian(facility, q, qd, actuator_force)
    A = np.zeros((8, 8))
    A[:4, 4:] = np.eye(4)
    A[4:, :4] = jac.d_dq
    A[4:, 4:] = jac.d_dqd
    force_gain = (np.ones(1) if drive == "force"
                  else np.array([facility.oil_column_stiffness, facility.oil_column_damping]))
    dqdd_du = np.outer(jac.d_dforce, force_gain)
    B = np.vstack([np.zeros((4, force_gain.size)), dqdd_du])

    names, units, rows = _output_rows(facility, q, qd, jac.qdd)
    G = np.array(rows)  # d y / d (Q, Q', Q'') at the operating point
    C = G[:, :8] + G[:, 8:] @ A[4:, :]
    D = G[:, 8:] @ dqdd_du
    return LinearModel(A=A, B=B, C=C, D=D, drive=drive, input_names=INPUT_NAMES[drive],
                       output_names=tuple(names), output_units=tuple(units),
                       operating_point=np.concatenate([q, qd]), mass_matrix=jac.mass_matrix)


@dataclass(frozen=True)
class AccelerationJacobian:
    """Derivatives of Q'' = f(Q, Q', F) at one state (the right-hand side of `Dynamics`).

    qdd (4,): Q'' itself; d_dq, d_dqd (4 x 4): w.r.t. Q and Q'; d_dforce (4,): w.r.t. the
    command force [1/kg-like units per column]; mass_matrix (4 x 4) on Q1..Q4.
    """

    qdd: np.ndarray
    d_dq: np.ndarray
    d_dqd: np.ndarray
    d_dforce: np.ndarray
    mass_matrix: np.ndarray


def acceleration_jacobian(facility, q, qd, actuator_force: float = 0.0) -> AccelerationJacobian:
    """Analytic Jacobian of Q1''..Q4'' w.r.t. (Q, Q', F) at (q [m, rad], qd [m/s, rad/s], F [N])."""
    x, y, th, z = (float(v) for v in state_vector(q, "q"))
    xd, yd, w, zd = (float(v) for v in state_vector(qd, "qd"))
    c, s = math.cos(th), math.sin(th)
    Rt = np.array([[c, s], [-s, c]])  # R^T: world -> body
    model, data = facility.model, facility.model.createData()
    k4, d4 = facility.oil_column_stiffness, facility.oil_column_damping

    q_pin = pinocchio_configuration((x, y, th, z))
    v_lin = np.array(to_body(c, s, xd, yd))
    v = np.array([v_lin[0], v_lin[1], w, zd])
    wrench, d_wrench = soil_wrench_jacobian(facility.spring_sums, facility.dashpot_sums, x, y, th, xd, yd, w)
    f_body = np.array(to_body(c, s, wrench[0], wrench[1]))
    tau = np.array([f_body[0], f_body[1], wrench[2], slide_force(actuator_force, z, zd, k4, d4)])

    a = pin.aba(model, data, q_pin, v, tau).copy()
    ddq_dq, ddq_dv, minv = (np.array(m) for m in pin.computeABADerivatives(model, data, q_pin, v, tau))
    minv = np.triu(minv) + np.triu(minv, 1).T  # Pinocchio fills the upper triangle only

    T = np.eye(4)  # tangent step (body frame) and body velocity per world-frame dQ, dQ'
    T[:2, :2] = Rt
    dv_dq = np.zeros((4, 4))
    dv_dq[:2, 2] = (v_lin[1], -v_lin[0])  # d(R^T Q'_lin)/dQ3
    dtau_dq = np.zeros((4, 4))
    dtau_dqd = np.zeros((4, 4))
    dtau_dq[:2, :3] = Rt @ d_wrench[:2, :3]
    dtau_dq[:2, 2] += (f_body[1], -f_body[0])
    dtau_dq[2, :3] = d_wrench[2, :3]
    dtau_dq[3, 3] = -k4
    dtau_dqd[:2, :3] = Rt @ d_wrench[:2, 3:]
    dtau_dqd[2, :3] = d_wrench[2, 3:]
    dtau_dqd[3, 3] = -d4

    da_dq = ddq_dq @ T + ddq_dv @ dv_dq + minv @ dtau_dq
    da_dqd = ddq_dv @ T + minv @ dtau_dqd
    da_dforce = minv[:, 3]

    # Q''_lin = R (a_lin + w J v_lin), Q3'' = a_th, Q4'' = a_z
    R = Rt.T
    qdd_lin = R @ (a[:2] + w * _QUARTER_TURN @ v_lin)
    d_dq, d_dqd = da_dq.copy(), da_dqd.copy()
    d_dq[:2] = R @ (da_dq[:2] + w * _QUARTER_TURN @ dv_dq[:2])
    d_dq[:2, 2] += _QUARTER_TURN @ qdd_lin
    d_dqd[:2] = R @ (da_dqd[:2] + w * _QUARTER_TURN @ Rt @ np.eye(2, 4))
    d_dqd[:2, 2] += R @ _QUARTER_TURN @ v_lin
    d_dforce = da_dforce.copy()
    d_dforce[:2] = R @ da_dforce[:2]

    mass_pin = pin.crba(model, data, q_pin)
    mass_pin = np.triu(mass_pin) + np.triu(mass_pin, 1).T
    return AccelerationJacobian(qdd=np.concatenate([qdd_lin, a[2:]]), d_dq=d_dq, d_dqd=d_dqd,
                                d_dforce=d_dforce, mass_matrix=T.T @ mass_pin @ T)


def _output_rows(facility, q, qd, qdd):
    """Names, units and rows d y / d (Q, Q', Q'') (each 12 long) of the outputs: Q1..Q4,
    each sensor's world-frame velocity and acceleration, the table's absolute acceleration."""
    names, units, rows = [], [], []
    for i, name in enumerate(("Q1", "Q2", "Q3", "Q4")):
        row = np.zeros(12)
        row[i] = 1.0
        names.append(name)
        units.append("rad" if name == "Q3" else "m")
        rows.append(row)
    for name, sensor in facility.sensors.items():
        vel, acc = _point_rows(q, qd, qdd, sensor.position, on_table=False)
        for axis in range(2):
            names.append(f"{name}_vel_{'xy'[axis]}")
            units.append("m/s")
            rows.append(vel[axis])
        for axis in range(2):
            names.append(f"{name}_acc_{'xy'[axis]}")
            units.append("m/s^2")
            rows.append(acc[axis])
    a, b = facility.table_offset
    _, acc = _point_rows(q, qd, qdd, (a + q[3], b), on_table=True)
    for axis in range(2):
        names.append(f"table_acc_{'xy'[axis]}")
        units.append("m/s^2")
        rows.append(acc[axis])
    return names, units, rows


def _point_rows(q, qd, qdd, p, *, on_table: bool):
    """Derivatives (2 x 12 each) of the world velocity and acceleration of a point at ``p`` in
    the reaction-mass frame (riding the slide, ``p' = (Q4', 0)``, when ``on_table``) w.r.t.
    (Q, Q', Q''); the kinematics of `twin.sensors.point_kinematics`."""
    th, w, wd = q[2], qd[2], qdd[2]
    c, s = math.cos(th), math.sin(th)
    R = np.array([[c, -s], [s, c]])
    J = _QUARTER_TURN
    Rp = R @ np.asarray(p, dtype=float)
    ex = R[:, 0]  # R (1, 0): the slide axis in the world
    pd = qd[3] * ex if on_table else np.zeros(2)
    pdd = qdd[3] * ex if on_table else np.zeros(2)
    vel = np.zeros((2, 12))
    acc = np.zeros((2, 12))
    # v = Q'_lin + w J R p + R p'
    vel[:, 2] = w * J @ J @ Rp + J @ pd
    vel[:, 4:6] = np.eye(2)
    vel[:, 6] = J @ Rp
    # a = Q''_lin + w' J R p - w^2 R p + 2 w J R p' + R p''
    acc[:, 2] = wd * J @ J @ Rp - w * w * J @ Rp + 2 * w * J @ J @ pd + J @ pdd
    acc[:, 6] = -2 * w * Rp + 2 * J @ pd
    acc[:, 8:10] = np.eye(2)
    acc[:, 10] = J @ Rp
    if on_table:
        vel[:, 3] = w * J @ ex
        vel[:, 7] = ex
        acc[:, 3] = wd * J @ ex - w * w * ex
        acc[:, 7] = 2 * w * J @ ex
        acc[:, 11] = ex
    return vel, acc
