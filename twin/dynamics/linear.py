"""Mechanical linearisation about an operating point (by default the static equilibrium):
(A, B, C, D) of the force and stroke drives.

State ``x = (dQ (nv), Q' (nv), z (n_internal))``, laid out as `twin.kernels.StateLayout`: the
deviation of Q1..Q4 and of any further joint's coordinate (a specimen's) from the operating
point, their rates, then the joint elements' internal states (a `twin.HystereticSpring`'s
Bouc-Wen variable z, linearised on the elastic branch where a run starts, z = A u).
``x' = A x + B u``, outputs ``y = C x + D u``; the states are named per model
(`LinearModel.state_names`). On a rigid foundation the held Q1..Q3 and their rates are left
out (`moving_states`): the model is on the free coordinates only (Q4, a specimen's), so no
zero modes of a locked joint appear; its outputs are still every channel.

Inputs. ``drive="force"``: ``u = F``, the actuator's command force [N] (+F on the table,
-F on the reaction mass, the oil column -k4 Q4 - d4 Q4' in parallel). ``drive="stroke"``: the
piston follows the stroke r and the oil column sits in series, ``F = k4 (r - Q4) + d4 (r' - Q4')``
(see `twin.drive`); the input is the pair ``u = (r [m], r' [m/s])``. The pair, not r alone:
an acceleration responds to r' without lag (``D`` has an ``r'`` column), so no proper
state-space model with input r exists; a transfer function from r is ``G_r(s) + s G_r'(s)``
(`twin.analysis.frequency_response.frequency_response` combines them). ``A`` is the same for both drives.

The Jacobian is analytic: Pinocchio's ABA derivatives (``computeABADerivatives``, which hold
``tau`` constant) plus the derivatives of the forces the twin adds: the soil's resultant
(closed form of `twin.force_elements.soil_wrench`, differentiated here), the oil column and
the joint elements (`twin.force_elements`: a spring-dashpot's ``-k``, ``-c``; a damping
matrix's ``-C``; a Bouc-Wen spring's ``-alpha k`` on u and ``-(1 - alpha) k`` on z, its
variable's rate ``z' = A u'`` there). Pinocchio's planar joint uses
``q = (x, y, cos th, sin th)`` with tangent steps and velocity ``v`` in the body frame; the
paper's Q, Q' are world-frame, so the chain rule goes
``(Q, Q') -> (tangent, v, tau) -> ABA -> a -> Q'' = R (a + w J v)`` with ``J`` the quarter turn;
every further joint has one coordinate, the same in both conventions. The soil enters as the
planar joint's generalised force ``(R^T f, m_z)``, which equals the local-frame external wrench
`twin.dynamics.Dynamics` passes.

`mechanical_linearization` builds the model (`twin.linearize` dispatches the force and stroke
drives to it); the servo drive's plant and digital loop build on its rows.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..force_elements import JointElements, joint_coordinate, slide_force, soil_wrench_jacobian
from ..specimens import ShearFrame, plate_point
from ..channels import channels as channel_registry
from ..coordinates import ROTATION_INDEX, SLIDE_INDEX, coordinates, free_coordinates, held_coordinates, state_vector
from .engine import pinocchio_configuration, pinocchio_velocity
from .equilibrium import static_equilibrium

__all__ = ["AccelerationJacobian", "INPUT_NAMES", "LinearModel", "LinearSystem", "acceleration_jacobian", "mechanical_linearization",
           "moving_states", "output_index", "state_names"]

INPUT_NAMES = {"force": ("F",), "stroke": ("r", "r_dot")}
_QUARTER_TURN = np.array([[0.0, -1.0], [1.0, 0.0]])


class LinearSystem:
    """What `twin.linearize` returns: a `LinearModel` (continuous, ``dt = 0.0``) or a
    `twin.servo.loop.DiscreteLinearModel` (the servo's digital loop, ``dt`` its controller period
    [s]). Both hold ``A, B, C, D``, ``drive``, ``input_names``, ``output_names``, ``output_units``,
    ``state_names``, ``state_units``, ``dt``, ``nv``, ``mass_matrix``, ``coordinate_names`` and
    `output_index`."""

    def output_index(self, name: str) -> int:
        """Row of output ``name`` in C and D; a clear error for an unknown one."""
        return output_index(self.output_names, name)

    @property
    def discrete(self) -> bool:
        """True for a sampled system (``dt > 0``)."""
        return self.dt > 0.0


@dataclass(frozen=True)
class LinearModel(LinearSystem):
    """``x' = A x + B u``, ``y = C x + D u`` about ``operating_point``.

    A (n x n), B (n x n_inputs), C (n_outputs x n), D (n_outputs x n_inputs), with
    ``n = 2 nv + n_internal``. States, inputs and outputs are named (``state_names`` with
    ``state_units``, ``input_names``, ``output_names`` with ``output_units``); output names
    follow `twin.Result.channels` (``Q1``, ``storey_1``, ``B_acc_x``, ``table_acc_x``,
    ``floor_1_acc`` ...), each the deviation from its value at the operating point.
    On a rigid foundation Q means the free coordinates (Q4, ...; `moving_states`).
    ``operating_point`` (2 nv,) is (Q, Q'); the internal states are the settled ones there
    (`twin.force_elements.JointElements.settled`). ``mass_matrix``
    (nv x nv) is the generalised mass on Q at the operating point [kg, kg m, kg m^2], for
    energy shares. ``servo_start``: the servo plant's servo states there (x [-], x' [1/s], p_A,
    p_B [Pa]), None for the force and stroke drives. ``dt``: 0.0 (continuous, `LinearSystem`).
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
    state_names: tuple
    state_units: tuple
    servo_start: tuple | None = None
    dt: float = 0.0

    @property
    def nv(self) -> int:
        """Number of coordinates Q (Q1..Q4 and the further joints'; on a rigid foundation the free ones)."""
        return self.mass_matrix.shape[0]

    @property
    def coordinate_names(self) -> tuple:
        """Names of Q: ``state_names[:nv]``."""
        return self.state_names[:self.nv]


RESOLVENT_CHUNK = 1024
"""Frequencies per batched solve of `transfer_matrix` (a chunk of n x n complex systems: 16 MB
for n = 32, where one solve per frequency cost 14 us of numpy's call overhead each)."""


def transfer_matrix(A, B, C, D, points) -> np.ndarray:
    """``C (p I - A)^-1 B + D`` at each complex ``points`` (n_p,) (``s = i w`` of a continuous
    system, ``z = e^(i w dt)`` of a sampled one): (n_p x n_outputs x n_inputs), batched solves
    of `RESOLVENT_CHUNK` points."""
    points = np.asarray(points, dtype=complex)
    identity = np.eye(A.shape[0])
    out = np.empty((points.size, C.shape[0], B.shape[1]), dtype=complex)
    for start in range(0, points.size, RESOLVENT_CHUNK):
        p = points[start:start + RESOLVENT_CHUNK]
        out[start:start + p.size] = C @ np.linalg.solve(p[:, None, None] * identity - A, B) + D
    return out


def output_index(names, name: str) -> int:
    """Index of output ``name`` in ``names``; a ValueError listing them for an unknown one."""
    try:
        return names.index(name)
    except ValueError:
        raise ValueError(f"output {name!r}: not an output of this model; expected one of {list(names)}") from None


def state_names(facility) -> tuple:
    """``(names, units)`` of the state x of ``facility``: each coordinate of
    `twin.results.coordinates`, its rate (``_dot``), each Bouc-Wen variable (``<joint>_z``)."""
    coords = coordinates(facility)
    hysteretic = facility.resolved_elements.hysteretic
    names = [n for n, _ in coords] + [f"{n}_dot" for n, _ in coords]
    units = [u for _, u in coords] + [f"{u}/s" for _, u in coords]
    names += [f"{e.joint}_z" for _, e in hysteretic]
    units += [coords[index][1] for index, _ in hysteretic]
    return tuple(names), tuple(units)


def mechanical_linearization(facility, *, drive: str, q=None, qd=None,
                             actuator_force: float = 0.0) -> LinearModel:
    """The `LinearModel` of ``facility`` under the force or stroke drive about ``(q, qd)``
    (default: static equilibrium, at rest), internal states settled (z = A u).

    Parameters
    ----------
    facility : Facility
    drive : "force" or "stroke"
        Input ``u = F`` [N], or ``u = (r [m], r' [m/s])``; see the module docstring.
    q : (nv,), optional
        Operating point Q1, Q2 [m], Q3 [rad], Q4 [m], then the further joints' [m or rad];
        default `twin.static_equilibrium`.
    qd : (nv,), optional
        Operating rates [m/s, m/s, rad/s, m/s, ...]; default 0.
    actuator_force : float
        Command force at the operating point [N].
    """
    if drive not in INPUT_NAMES:
        raise ValueError(f"drive = {drive!r}: expected one of {tuple(INPUT_NAMES)}")
    nv = facility.model.nv
    q = static_equilibrium(facility) if q is None else _coordinate_vector(facility, q, "q")
    qd = np.zeros(nv) if qd is None else _coordinate_vector(facility, qd, "qd")
    if not math.isfinite(actuator_force):
        raise ValueError(f"actuator_force = {actuator_force!r}: must be finite [N]")
    jac = acceleration_jacobian(facility, q, qd, actuator_force)
    A = _mechanical_rows(facility, jac, q, qd, 0)
    force_gain = (np.ones(1) if drive == "force"
                  else np.array([facility.oil_column_stiffness, facility.oil_column_damping]))
    dqdd_du = np.outer(jac.d_dforce, force_gain)
    B = np.zeros((A.shape[0], force_gain.size))
    B[nv:2 * nv] = dqdd_du
    names, units, C, D = _outputs(facility, q, qd, jac.qdd, A, dqdd_du)
    x_names, x_units = state_names(facility)
    keep, free = moving_states(facility, A.shape[0]), free_coordinates(facility)
    return LinearModel(A=A[np.ix_(keep, keep)], B=B[keep], C=C[:, keep], D=D, drive=drive,
                       input_names=INPUT_NAMES[drive], output_names=tuple(names), output_units=tuple(units),
                       operating_point=np.concatenate([q[free], qd[free]]),
                       mass_matrix=jac.mass_matrix[np.ix_(free, free)],
                       state_names=tuple(x_names[i] for i in keep), state_units=tuple(x_units[i] for i in keep))


def _mechanical_rows(facility, jac, q, qd, n_extra):
    """A (n x n) with the mechanical rows filled (dQ' = Q', Q'' by ``jac``, the joint
    elements' internal rates), ``n_extra`` further states (zero columns) after them."""
    nv = facility.model.nv
    ni = jac.d_dinternal.shape[1]
    m = 2 * nv + ni
    A = np.zeros((m + n_extra, m + n_extra))
    A[:nv, nv:2 * nv] = np.eye(nv)
    A[nv:2 * nv, :nv] = jac.d_dq
    A[nv:2 * nv, nv:2 * nv] = jac.d_dqd
    A[nv:2 * nv, 2 * nv:m] = jac.d_dinternal
    A[2 * nv:m, :m] = _internal_rows(facility, q, qd)
    return A


def _outputs(facility, q, qd, qdd, A, dqdd_du):
    """Names, units, C and D of the outputs of `_output_rows` for the state matrix ``A`` (its
    Q'' rows) and the input's d Q'' / d u ``dqdd_du`` (nv x n_inputs)."""
    nv = facility.model.nv
    names, units, rows = _output_rows(facility, q, qd, qdd)
    G = np.array(rows)  # d y / d (Q, Q', Q'') at the operating point
    C = G[:, 2 * nv:] @ A[nv:2 * nv, :]
    C[:, :2 * nv] += G[:, :2 * nv]
    return names, units, C, G[:, 2 * nv:] @ dqdd_du


def _coordinate_vector(facility, value, name: str) -> np.ndarray:
    """``value`` as one finite float per coordinate of ``facility``, or a ValueError naming
    ``name`` and the coordinates."""
    names = [n for n, _ in coordinates(facility)]
    v = np.asarray(value, dtype=float)
    if v.shape != (len(names),):
        raise ValueError(f"{name}: expected {len(names)} values (one per {', '.join(names)}), got shape {v.shape}")
    return state_vector(v, name, len(names))


@dataclass(frozen=True)
class AccelerationJacobian:
    """Derivatives of Q'' = f(Q, Q', z, F) at one state (the right-hand side of the kernels,
    joint elements included, internal states settled, z = A u).

    qdd (nv,): Q'' itself; d_dq, d_dqd (nv x nv): w.r.t. Q and Q'; d_dinternal
    (nv x n_internal): w.r.t. the internal states; d_dforce (nv,): w.r.t. the command force
    [1/kg-like units per column]; mass_matrix (nv x nv) on Q.
    """

    qdd: np.ndarray
    d_dq: np.ndarray
    d_dqd: np.ndarray
    d_dforce: np.ndarray
    mass_matrix: np.ndarray
    d_dinternal: np.ndarray


def acceleration_jacobian(facility, q, qd, actuator_force: float = 0.0, *,
                          oil_column: bool = True) -> AccelerationJacobian:
    """Analytic Jacobian of Q'' w.r.t. (Q, Q', z, F) at (q (nv,) [m, rad], qd (nv,) [m/s, rad/s],
    z = A u, F [N]); ``oil_column=False`` without the open-loop drives' k4, d4 (the servo
    drive's, `twin.dynamics.Dynamics`)."""
    nv = facility.model.nv
    q, qd = state_vector(q, "q", nv), state_vector(qd, "qd", nv)
    if facility.free_model is not None:
        return _held_jacobian(facility, q, qd, actuator_force, oil_column)
    x, y, th = (float(v) for v in q[:3])
    xd, yd, w = (float(v) for v in qd[:3])
    c, s = math.cos(th), math.sin(th)
    Rt = np.array([[c, s], [-s, c]])  # R^T: world -> body
    model, data = facility.model, facility.model.createData()
    k4, d4 = (facility.oil_column_stiffness, facility.oil_column_damping) if oil_column else (0.0, 0.0)
    elements = facility.resolved_elements

    q_pin = pinocchio_configuration(q)
    v = pinocchio_velocity(q, qd)
    v_lin = v[:2]
    wrench, d_wrench = soil_wrench_jacobian(facility.spring_sums, facility.dashpot_sums, x, y, th, xd, yd, w)
    f_body = Rt @ wrench[:2]
    joint_forces = np.array(elements.generalized_forces(q.tolist(), qd.tolist(), elements.settled(q.tolist())))
    tau = np.concatenate([f_body, [wrench[2]], joint_forces[SLIDE_INDEX:]])
    tau[SLIDE_INDEX] += slide_force(actuator_force, q[SLIDE_INDEX], qd[SLIDE_INDEX], k4, d4)

    ddq_dq, ddq_dv, minv = (np.array(m) for m in pin.computeABADerivatives(model, data, q_pin, v, tau))
    a = data.ddq.copy()  # the derivatives' pass runs ABA itself (bitwise pin.aba's)
    minv = np.triu(minv) + np.triu(minv, 1).T  # Pinocchio fills the upper triangle only

    T = np.eye(nv)  # tangent step (body frame) and body velocity per world-frame dQ, dQ'
    T[:2, :2] = Rt
    dv_dq = np.zeros((nv, nv))
    dv_dq[:2, 2] = (v_lin[1], -v_lin[0])  # d(R^T Q'_lin)/dQ3
    dtau_dq, dtau_dqd, dtau_dz = _force_derivatives(elements, nv)
    dtau_dq[:2, :3] = Rt @ d_wrench[:2, :3]
    dtau_dq[:2, 2] += (f_body[1], -f_body[0])
    dtau_dq[2, :3] = d_wrench[2, :3]
    dtau_dq[SLIDE_INDEX, SLIDE_INDEX] -= k4
    dtau_dqd[:2, :3] = Rt @ d_wrench[:2, 3:]
    dtau_dqd[2, :3] = d_wrench[2, 3:]
    dtau_dqd[SLIDE_INDEX, SLIDE_INDEX] -= d4

    da_dq = ddq_dq @ T + ddq_dv @ dv_dq + minv @ dtau_dq
    da_dqd = ddq_dv @ T + minv @ dtau_dqd
    da_dz = minv @ dtau_dz
    da_dforce = minv[:, SLIDE_INDEX]

    # Q''_lin = R (a_lin + w J v_lin), Q3'' = a_th, further Q'' = a
    R = Rt.T
    qdd_lin = R @ (a[:2] + w * _QUARTER_TURN @ v_lin)
    d_dq, d_dqd, d_dz, d_dforce = da_dq.copy(), da_dqd.copy(), da_dz.copy(), da_dforce.copy()
    d_dq[:2] = R @ (da_dq[:2] + w * _QUARTER_TURN @ dv_dq[:2])
    d_dq[:2, 2] += _QUARTER_TURN @ qdd_lin
    d_dqd[:2] = R @ (da_dqd[:2] + w * _QUARTER_TURN @ Rt @ np.eye(2, nv))
    d_dqd[:2, 2] += R @ _QUARTER_TURN @ v_lin
    d_dz[:2] = R @ da_dz[:2]
    d_dforce[:2] = R @ da_dforce[:2]

    mass_pin = pin.crba(model, data, q_pin)
    mass_pin = np.triu(mass_pin) + np.triu(mass_pin, 1).T
    return AccelerationJacobian(qdd=np.concatenate([qdd_lin, a[2:]]), d_dq=d_dq, d_dqd=d_dqd,
                                d_dforce=d_dforce, mass_matrix=T.T @ mass_pin @ T, d_dinternal=d_dz)


def _held_jacobian(facility, q, qd, actuator_force, oil_column) -> AccelerationJacobian:
    """`acceleration_jacobian` on a rigid foundation: ABA's derivatives on the free model over
    Q4.. (`twin.dynamics.Dynamics`), zero rows and columns for the held Q1..Q3."""
    nv, n = facility.model.nv, SLIDE_INDEX
    model, data = facility.free_model, facility.free_model.createData()
    k4, d4 = (facility.oil_column_stiffness, facility.oil_column_damping) if oil_column else (0.0, 0.0)
    elements = facility.resolved_elements
    joint_forces = np.array(elements.generalized_forces(q.tolist(), qd.tolist(), elements.settled(q.tolist())))
    tau = joint_forces[n:].copy()
    tau[0] += slide_force(actuator_force, q[n], qd[n], k4, d4)
    ddq_dq, ddq_dv, minv = (np.array(m) for m in pin.computeABADerivatives(model, data, q[n:], qd[n:], tau))
    a = data.ddq.copy()
    minv = np.triu(minv) + np.triu(minv, 1).T  # Pinocchio fills the upper triangle only
    dtau_dq, dtau_dqd, dtau_dz = _force_derivatives(elements, nv)
    dtau_dq[n, n] -= k4
    dtau_dqd[n, n] -= d4
    d_dq, d_dqd, mass = np.zeros((nv, nv)), np.zeros((nv, nv)), np.zeros((nv, nv))
    d_dz, d_dforce = np.zeros((nv, dtau_dz.shape[1])), np.zeros(nv)
    d_dq[n:, n:] = ddq_dq + minv @ dtau_dq[n:, n:]
    d_dqd[n:, n:] = ddq_dv + minv @ dtau_dqd[n:, n:]
    d_dz[n:] = minv @ dtau_dz[n:]
    d_dforce[n:] = minv[:, 0]
    mass_free = pin.crba(model, data, q[n:])
    mass[n:, n:] = np.triu(mass_free) + np.triu(mass_free, 1).T
    return AccelerationJacobian(qdd=np.concatenate([np.zeros(n), a]), d_dq=d_dq, d_dqd=d_dqd, d_dforce=d_dforce,
                                mass_matrix=mass, d_dinternal=d_dz)


def moving_states(facility, size: int) -> list:
    """Indices of a linear model's full state (``size``: 2 nv + further states) without the held
    coordinates and their rates (`twin.coordinates.held_coordinates`), which a rigid foundation
    keeps at 0: the states the linear models keep."""
    nv = facility.model.nv
    held = held_coordinates(facility)
    return [i for i in range(size) if not (i < 2 * nv and i % nv in held)]


def _force_derivatives(elements: JointElements, nv: int):
    """Derivatives of the joint elements' generalised forces w.r.t. (Q, Q', z): (nv x nv,
    nv x nv, nv x n_internal)."""
    dq, dqd, dz = np.zeros((nv, nv)), np.zeros((nv, nv)), np.zeros((nv, elements.n_internal))
    for index, e in elements.springs:  # -k (q - rest) - c q'
        dq[index, index] -= e.stiffness
        dqd[index, index] -= e.damping
    for a, b, coefficient in elements.damping:  # -C q'
        dqd[a, b] -= coefficient
    for j, (index, e) in enumerate(elements.hysteretic):  # -(alpha k u + (1 - alpha) k z)
        dq[index, index] -= e.law.alpha * e.stiffness
        dz[index, j] -= (1.0 - e.law.alpha) * e.stiffness
    return dq, dqd, dz


def _internal_rows(facility, q, qd):
    """Rows of A for the Bouc-Wen variables at the operating point, their z the settled ones
    (`JointElements.settled`): ``z' = u' [A - |z|^n (gamma + beta s)]`` with s = sign(u' z)
    gives dz'/du' = A - |z|^n (gamma + beta s) and dz'/dz = -u' n |z|^(n-1) sign(z) (gamma +
    beta s); at rest (u' = 0, s = 0) the mean of the loading and unloading slopes, which the
    settled |z| far below the yield value makes all but equal (with n = 1, z = 0 and u' != 0
    the rate has a kink: a ValueError)."""
    elements = facility.resolved_elements
    nv = facility.model.nv
    rows = np.zeros((elements.n_internal, 2 * nv + elements.n_internal))
    for j, ((index, e), z) in enumerate(zip(elements.hysteretic, elements.settled(list(q)))):
        law, ud = e.law, float(qd[index])
        if law.n == 1.0 and z == 0.0 and ud != 0.0 and (law.beta != 0.0 or law.gamma != 0.0):
            raise ValueError(f"linearize: HystereticSpring({e.joint!r}) with n = 1 has no derivative "
                             f"at z = 0 while its rate qd[{index}] = {ud!r} is not 0; linearise at rest")
        s = float(np.sign(ud * z))
        shape = law.gamma + law.beta * s
        rows[j, nv + index] = law.A - abs(z) ** law.n * shape
        rows[j, 2 * nv + j] = -ud * law.n * abs(z) ** (law.n - 1.0) * float(np.sign(z)) * shape
    return rows


def _output_rows(facility, q, qd, qdd):
    """Names, units and rows d y / d (Q, Q', Q'') (each 3 nv long) of the outputs, the channels
    of `twin.channels.channels` the kinematics give in their order: the coordinates Q, each
    sensor's world-frame velocity and acceleration, the table's absolute acceleration, and with
    a `twin.ShearFrame` its floors' displacements relative to the plate and absolute
    accelerations along the stroke (as `twin.specimens.specimen_response`)."""
    nv = facility.model.nv
    rows = {("q", i, 0): np.eye(3 * nv)[i] for i in range(nv)}
    for name, sensor in facility.sensors.items():
        vel, acc, _ = _point_rows(q, qd, qdd, sensor.position, ())
        for axis in range(2):
            rows["sensor", name, "velocity", axis] = vel[axis]
            rows["sensor", name, "acceleration", axis] = acc[axis]
    a, b = facility.table_offset
    _, acc, _ = _point_rows(q, qd, qdd, (a + q[SLIDE_INDEX], b), (SLIDE_INDEX,))
    for axis in range(2):
        rows["run", "table_acceleration", axis] = acc[axis]
    frame = facility.structure
    if isinstance(frame, ShearFrame):  # a pier's top is not output here (its coordinate is)
        index = [joint_coordinate(facility.model, joint, "specimen") for joint in frame.joints]
        plate = plate_point(facility)
        along = np.array([math.cos(q[ROTATION_INDEX]), math.sin(q[ROTATION_INDEX])])  # the stroke axis
        for i, height in enumerate(frame.heights):
            riding = (SLIDE_INDEX, *index[:i + 1])
            _, acc, value = _point_rows(q, qd, qdd, plate + (sum(q[k] for k in riding), height), riding)
            acc_along = along @ acc
            acc_along[ROTATION_INDEX] += (_QUARTER_TURN @ along) @ value  # d(along)/dQ3 = J along
            rows["specimen", "displacement", i] = np.eye(3 * nv)[index[:i + 1]].sum(axis=0)
            rows["specimen", "floor_acceleration", i] = acc_along
    outputs = [c for c in channel_registry(facility).values() if c.source in rows]
    return [c.name for c in outputs], [c.unit for c in outputs], [rows[c.source] for c in outputs]


def _point_rows(q, qd, qdd, p, riding):
    """Derivatives (2 x 3 nv each) of the world velocity and acceleration of a point at ``p``
    in the reaction-mass frame w.r.t. (Q, Q', Q''), and the acceleration itself (2,); the point
    moves along the slide axis by the sum of the coordinates ``riding`` (the slide's, a
    storey's), ``p' = (sum of their rates, 0)``: the kinematics of `twin.sensors.point_kinematics`."""
    nv = len(q)
    th, w, wd = q[ROTATION_INDEX], qd[ROTATION_INDEX], qdd[ROTATION_INDEX]
    c, s = math.cos(th), math.sin(th)
    R = np.array([[c, -s], [s, c]])
    J = _QUARTER_TURN
    Rp = R @ np.asarray(p, dtype=float)
    ex = R[:, 0]  # R (1, 0): the slide axis in the world
    pd = sum(qd[k] for k in riding) * ex
    pdd = sum(qdd[k] for k in riding) * ex
    vel = np.zeros((2, 3 * nv))
    acc = np.zeros((2, 3 * nv))
    # v = Q'_lin + w J R p + R p'
    vel[:, 2] = w * J @ J @ Rp + J @ pd
    vel[:, nv:nv + 2] = np.eye(2)
    vel[:, nv + 2] = J @ Rp
    # a = Q''_lin + w' J R p - w^2 R p + 2 w J R p' + R p''
    acc[:, 2] = wd * J @ J @ Rp - w * w * J @ Rp + 2 * w * J @ J @ pd + J @ pdd
    acc[:, nv + 2] = -2 * w * Rp + 2 * J @ pd
    acc[:, 2 * nv:2 * nv + 2] = np.eye(2)
    acc[:, 2 * nv + 2] = J @ Rp
    for k in riding:
        vel[:, k] = w * J @ ex
        vel[:, nv + k] = ex
        acc[:, k] = wd * J @ ex - w * w * ex
        acc[:, nv + k] = 2 * w * J @ ex
        acc[:, 2 * nv + k] = ex
    value = np.asarray(qdd[:2]) + wd * J @ Rp - w * w * Rp + 2 * w * J @ pd + pdd
    return vel, acc, value
