"""Force elements that URDF cannot say: the soil's springs and dashpots, and joint elements.

A soil element ``i`` is attached to the reaction mass at ``p_i = (x_i, y_i)`` (reaction-mass
frame, about its centre of gravity) and acts along the fixed world direction
``n_i = (cos alpha_i, sin alpha_i)``. Its elongation is the paper's Eq. (22),

    u_i = n_i . [(Q1, Q2) + (R(Q3) - I) p_i] = n_i . Q + (cos Q3 - 1) d_i + sin Q3 e_i,

with ``d_i = p_i . n_i`` and ``e_i = p_i x n_i``, zero at Q = 0. A dashpot's rate is the exact
time derivative of that elongation, ``n_i . Q' + Q3' l_i`` with the lever
``l_i = cos Q3 e_i - sin Q3 d_i`` (ERRATA: Eq. (30) uses the unrotated coordinates instead).
Each element pushes ``-k_i u_i n_i`` (or ``-c_i u_i' n_i``) on its attachment point.

The soil is linear, so its resultant on the centre of gravity is a closed form in cos Q3,
sin Q3 and Q over a handful of sums fixed by the geometry (`LinearSoil`): 400 springs cost
what 4 do. `element_forces` keeps the per-element route, for tests, plots and the nonlinear
elements that will come.

Joint elements act on one coordinate of a one-coordinate joint of the facility's URDF (the
slide, or a specimen's prismatic or revolute joint), named by the joint's URDF name: a linear
spring-dashpot (`JointSpringDashpot`), viscous damping coupling several coordinates
(`JointDamping`), and a hysteretic spring (`HystereticSpring` with a
`BoucWen` law) whose variable ``z`` is an internal state of the kernels. Each
formula here is mirrored by src/twin_kernel.cpp (list in `twin.kernels`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["BoucWen", "ElementSet", "HystereticSpring", "JointDamping", "JointElements", "JointSpringDashpot",
           "LinearSoil",
           "bouc_wen_rate",
           "element_forces", "elongation", "elongation_rate", "linear_sums", "soil_dissipation", "soil_potential",
           "soil_wrench", "soil_wrench_jacobian"]


@dataclass(frozen=True)
class ElementSet:
    """Springs or dashpots as arrays, one row an element.

    Parameters
    ----------
    position : ndarray (n_elements x 2)
        Attachment points (x, y) in the reaction-mass frame, about its centre of gravity [m].
    angle : ndarray (n_elements,)
        Direction of action, counter-clockwise from the world x axis [rad].
    coefficient : ndarray (n_elements,)
        Stiffness [N/m] for springs, damping [N s/m] for dashpots; >= 0.
    """

    position: np.ndarray
    angle: np.ndarray
    coefficient: np.ndarray

    @classmethod
    def from_rows(cls, rows, what: str = "element") -> "ElementSet":
        """Build from rows ``(x [m], y [m], angle [rad], coefficient)``; checks shape and signs."""
        rows = np.asarray(rows if len(rows) else np.zeros((0, 4)), dtype=float)
        if rows.ndim != 2 or rows.shape[1] != 4:
            raise ValueError(f"{what}s: expected rows (x, y, angle, coefficient), got shape {rows.shape}")
        if not np.all(np.isfinite(rows)):
            i = int(np.argwhere(~np.isfinite(rows))[0, 0])
            raise ValueError(f"{what}s[{i}] = {tuple(rows[i].tolist())}: values must be finite")
        negative = np.flatnonzero(rows[:, 3] < 0)
        if negative.size:
            i = int(negative[0])
            raise ValueError(f"{what}s[{i}]: coefficient {float(rows[i, 3])!r} is negative; it must be >= 0")
        return cls(_frozen(rows[:, :2]), _frozen(rows[:, 2]), _frozen(rows[:, 3]))

    def __len__(self) -> int:
        return self.coefficient.size

    @property
    def direction(self) -> np.ndarray:
        """Unit directions n_i in the world frame (n_elements x 2)."""
        return np.column_stack([np.cos(self.angle), np.sin(self.angle)])


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class LinearSoil:
    """The geometry sums that make a linear element set's resultant a closed form.

    With coefficients ``w_i`` (k [N/m] or c [N s/m]): ``N = sum w n n^T`` (2 x 2),
    ``ne = sum w n e``, ``nd = sum w n d`` (2-vectors), ``dd = sum w d^2``,
    ``de = sum w d e``, ``ee = sum w e^2``. Plain floats: the right-hand side reads them.
    """

    nxx: float
    nxy: float
    nyy: float
    nex: float
    ney: float
    ndx: float
    ndy: float
    dd: float
    de: float
    ee: float

    @classmethod
    def of(cls, elements: ElementSet) -> "LinearSoil":
        return cls(*(float(v) for v in linear_sums(elements)))

    def lumped_matrix(self) -> np.ndarray:
        """Lumped 3 x 3 matrix on (Q1, Q2, Q3) at Q = 0 (k_ij or c_ij of the paper's Eq. (47))."""
        return np.array([[self.nxx, self.nxy, self.nex],
                         [self.nxy, self.nyy, self.ney],
                         [self.nex, self.ney, self.ee]])


def linear_sums(elements: ElementSet, weight=1.0) -> np.ndarray:
    """The ten sums of `LinearSoil` (its field order) of ``elements`` with coefficients
    ``w = coefficient x weight`` (``weight`` (n_elements,) or a number, of either sign: the
    sums are linear in w, so weighted sets add up)."""
    n, d, e = _arms(elements)
    w = elements.coefficient * weight
    N = (w[:, None, None] * n[:, :, None] * n[:, None, :]).sum(axis=0)
    ne, nd = (w * e) @ n, (w * d) @ n
    return np.array([N[0, 0], N[0, 1], N[1, 1], ne[0], ne[1], nd[0], nd[1], w @ (d * d), w @ (d * e), w @ (e * e)])


def _arms(elements: ElementSet):
    """Directions n (n_elements x 2), d = p . n and e = p x n (n_elements,) [m]."""
    n = elements.direction
    p = elements.position
    return n, np.einsum("ij,ij->i", p, n), p[:, 0] * n[:, 1] - p[:, 1] * n[:, 0]


def soil_wrench(K: LinearSoil, C: LinearSoil, x, y, c, s, xd, yd, w):
    """Resultant of the soil on the reaction mass's centre of gravity (closed form).

    Parameters
    ----------
    K, C : LinearSoil
        Sums of the spring and dashpot sets.
    x, y : float
        Q1, Q2, world-frame displacement of the centre of gravity [m].
    c, s : float
        cos Q3, sin Q3 (Q3 counter-clockwise [rad]).
    xd, yd, w : float
        Q1', Q2' [m/s], Q3' [rad/s].

    Returns
    -------
    (fx [N], fy [N], mz [N m]) : world-frame force and counter-clockwise moment.
    """
    # springs: u_i = n.Q + (c-1) d + s e pushes -k u n with lever l = c e - s d
    fx = -(K.nxx * x + K.nxy * y + (c - 1.0) * K.ndx + s * K.nex)
    fy = -(K.nxy * x + K.nyy * y + (c - 1.0) * K.ndy + s * K.ney)
    mz = -(c * (K.nex * x + K.ney * y) - s * (K.ndx * x + K.ndy * y)
           + (c - 1.0) * (c * K.de - s * K.dd) + s * (c * K.ee - s * K.de))
    # dashpots: rate n.Q' + Q3' l
    lx = c * C.nex - s * C.ndx
    ly = c * C.ney - s * C.ndy
    fx -= C.nxx * xd + C.nxy * yd + w * lx
    fy -= C.nxy * xd + C.nyy * yd + w * ly
    mz -= lx * xd + ly * yd + w * (c * c * C.ee - 2.0 * c * s * C.de + s * s * C.dd)
    return fx, fy, mz


def soil_dissipation(C: LinearSoil, c, s, xd, yd, w):
    """Power the dashpots dissipate, ``sum c_i u_i'^2`` [W], in closed form over their sums
    (the quadratic form of `soil_wrench`'s dashpot terms; ``c, s`` = cos Q3, sin Q3, rates as there)."""
    lx = c * C.nex - s * C.ndx
    ly = c * C.ney - s * C.ndy
    return (C.nxx * xd * xd + 2.0 * C.nxy * xd * yd + C.nyy * yd * yd
            + 2.0 * w * (lx * xd + ly * yd) + w * w * (c * c * C.ee - 2.0 * c * s * C.de + s * s * C.dd))


def soil_potential(K: LinearSoil, q) -> np.ndarray:
    """Strain energy of the springs, Eq. (21) ``sum k_i u_i^2 / 2`` [J], in closed form over their
    sums (``u_i`` of Eq. (22) squared and summed), for states ``q`` (n_times x n_coordinates,
    Q1..Q3 used) -> (n_times,)."""
    q = np.atleast_2d(q)
    x, y, c1, s = q[:, 0], q[:, 1], np.cos(q[:, 2]) - 1.0, np.sin(q[:, 2])
    return 0.5 * (K.nxx * x * x + 2 * K.nxy * x * y + K.nyy * y * y
                  + 2 * c1 * (K.ndx * x + K.ndy * y) + 2 * s * (K.nex * x + K.ney * y)
                  + c1 * c1 * K.dd + 2 * c1 * s * K.de + s * s * K.ee)


def soil_wrench_jacobian(K: LinearSoil, C: LinearSoil, x, y, th, xd, yd, w):
    """`soil_wrench` (fx [N], fy [N], mz [N m]) and its derivatives (3 x 6) with respect to
    (Q1 [m], Q2 [m], Q3 [rad], Q1' [m/s], Q2' [m/s], Q3' [rad/s]), differentiated in closed form."""
    c, s = math.cos(th), math.sin(th)
    wrench = np.array(soil_wrench(K, C, x, y, c, s, xd, yd, w))
    lx, ly = c * C.nex - s * C.ndx, c * C.ney - s * C.ndy
    lx_t, ly_t = -s * C.nex - c * C.ndx, -s * C.ney - c * C.ndy  # d/dQ3 of the levers
    rot = c * c * C.ee - 2 * c * s * C.de + s * s * C.dd
    rot_t = -2 * c * s * (C.ee - C.dd) - 2 * (c * c - s * s) * C.de
    spring_mz_t = (-s * (K.nex * x + K.ney * y) - c * (K.ndx * x + K.ndy * y)
                   - s * (c * K.de - s * K.dd) + (c - 1) * (-s * K.de - c * K.dd)
                   + c * (c * K.ee - s * K.de) + s * (-s * K.ee - c * K.de))
    jac = np.array([
        [-K.nxx, -K.nxy, -(-s * K.ndx + c * K.nex) - w * lx_t, -C.nxx, -C.nxy, -lx],
        [-K.nxy, -K.nyy, -(-s * K.ndy + c * K.ney) - w * ly_t, -C.nxy, -C.nyy, -ly],
        [-(c * K.nex - s * K.ndx), -(c * K.ney - s * K.ndy),
         -spring_mz_t - (lx_t * xd + ly_t * yd + w * rot_t), -lx, -ly, -rot],
    ])
    return wrench, jac


def elongation(elements: ElementSet, q) -> np.ndarray:
    """Elongations u_i of Eq. (22) [m] for states ``q`` (n_times x 4) -> (n_times x n_elements)."""
    q = np.atleast_2d(q)
    n, d, e = _arms(elements)
    c, s = np.cos(q[:, 2:3]), np.sin(q[:, 2:3])
    return q[:, :2] @ n.T + (c - 1) * d + s * e


def elongation_rate(elements: ElementSet, q, qd) -> np.ndarray:
    """Exact rates du_i/dt [m/s] (n_times x n_elements): n . Q' + Q3' (cos Q3 e - sin Q3 d)."""
    q, qd = np.atleast_2d(q), np.atleast_2d(qd)
    n, d, e = _arms(elements)
    c, s = np.cos(q[:, 2:3]), np.sin(q[:, 2:3])
    return qd[:, :2] @ n.T + qd[:, 2:3] * (c * e - s * d)


def element_forces(springs: ElementSet, dashpots: ElementSet, q, qd):
    """Per-element route to the soil resultant, for checks and plots.

    Returns ``(spring_force, dashpot_force, wrench)``: the axial forces of each element [N]
    (n_times x n_elements, positive in tension, i.e. pulling along -n) and the summed
    world-frame wrench (fx [N], fy [N], mz [N m]) on the centre of gravity (n_times x 3).
    """
    q, qd = np.atleast_2d(q), np.atleast_2d(qd)
    f_spring = springs.coefficient * elongation(springs, q)
    f_dash = dashpots.coefficient * elongation_rate(dashpots, q, qd)
    wrench = np.zeros((q.shape[0], 3))
    for elements, f in ((springs, f_spring), (dashpots, f_dash)):
        n = elements.direction
        c, s = np.cos(q[:, 2:3]), np.sin(q[:, 2:3])
        px, py = elements.position[:, 0], elements.position[:, 1]
        rx, ry = c * px - s * py, s * px + c * py  # lever arm R p in the world frame
        wrench[:, 0] -= f @ n[:, 0]
        wrench[:, 1] -= f @ n[:, 1]
        wrench[:, 2] -= (f * (rx * n[:, 1] - ry * n[:, 0])).sum(axis=1)
    return f_spring, f_dash, wrench


@dataclass(frozen=True)
class JointSpringDashpot:
    """A linear spring and dashpot on one joint coordinate: generalised force
    ``-stiffness (q - rest) - damping q'``.

    joint : the URDF name of a one-coordinate joint (prismatic: q [m]; revolute: q [rad]);
    stiffness [N/m or N m/rad] >= 0; damping [N s/m or N m s/rad] >= 0; rest : the coordinate
    at which the spring is unstressed [m or rad].
    """

    joint: str
    stiffness: float
    damping: float = 0.0
    rest: float = 0.0

    def __post_init__(self):
        _check_numbers(self, stiffness=(0.0, math.inf), damping=(0.0, math.inf), rest=(-math.inf, math.inf))

    def force(self, q, qd):
        """Generalised force on the joint [N or N m] at coordinate ``q`` and rate ``qd``."""
        return -(self.stiffness * (q - self.rest) + self.damping * qd)


@dataclass(frozen=True)
class JointDamping:
    """Viscous damping coupling several joint coordinates: generalised forces ``-C q'`` on
    ``joints`` (e.g. a shear frame's modal damping, `twin.ShearFrame`).

    joints : URDF names of one-coordinate joints (n,); matrix : C (n x n) [N s/m, N m s/rad],
    symmetric and positive semi-definite (it only dissipates).
    """

    joints: tuple
    matrix: np.ndarray

    def __post_init__(self):
        joints = () if isinstance(self.joints, str) else tuple(self.joints)
        if not joints or not all(isinstance(j, str) for j in joints) or len(set(joints)) != len(joints):
            raise ValueError(f"JointDamping: joints = {self.joints!r} must be distinct joint names (a tuple of str)")
        try:
            matrix = np.array(self.matrix, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"JointDamping{joints}: matrix = {self.matrix!r} must be numbers") from None
        if matrix.shape != (len(joints), len(joints)):
            raise ValueError(f"JointDamping{joints}: matrix must be {len(joints)} x {len(joints)} finite "
                             f"numbers, got shape {matrix.shape}")
        if not np.all(np.isfinite(matrix)):
            raise ValueError(f"JointDamping{joints}: matrix = {matrix.tolist()} must be finite")
        scale = max(np.abs(matrix).max(), 1e-300)
        if np.abs(matrix - matrix.T).max() > 1e-12 * scale or np.linalg.eigvalsh(matrix).min() < -1e-12 * scale:
            raise ValueError(f"JointDamping{joints}: matrix must be symmetric and positive semi-definite")
        matrix.flags.writeable = False
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "matrix", matrix)


@dataclass(frozen=True)
class BoucWen:
    """The Bouc-Wen hysteresis law (the form of OpenSees' uniaxialMaterial BoucWen): a spring of
    stiffness k resists ``u`` with ``alpha k u + (1 - alpha) k z``, the hysteretic variable

        z' = u' [A - |z|^n (gamma + beta sign(u' z))],        z(0) = 0.

    alpha : post-yield stiffness ratio [-] in [0, 1]; n : exponent [-] >= 1 (smoothness of the
    transition); beta, gamma : shape [1/m^n or 1/rad^n]; A : amplitude [-] >= 0. With A = 1 the
    yield displacement is ``(beta + gamma)^(-1/n)``; beta = gamma = 0 makes z = u, a linear
    spring. A joint uses it through `HystereticSpring`.
    """

    alpha: float
    n: float
    beta: float
    gamma: float
    A: float = 1.0

    def __post_init__(self):
        _check_numbers(self, alpha=(0.0, 1.0), n=(1.0, math.inf), beta=(-math.inf, math.inf),
                       gamma=(-math.inf, math.inf), A=(0.0, math.inf))
        if self.A > 0 and self.beta + self.gamma < 0:
            raise ValueError(f"BoucWen: beta + gamma = {self.beta + self.gamma!r} < 0 with A = {self.A!r}: "
                             "z would grow without bound on loading")

    def rate(self, ud, z):
        """z' [m/s or rad/s] at the rate ``ud`` and the variable ``z``."""
        return bouc_wen_rate(self.A, self.n, self.beta, self.gamma, ud, z)


@dataclass(frozen=True)
class HystereticSpring:
    """A hysteretic spring on one joint coordinate ``u``: generalised force
    ``-(alpha k u + (1 - alpha) k z)`` with ``z`` the `BoucWen` variable of ``law``, an internal
    state of the kernels.

    joint : URDF name of a one-coordinate joint; stiffness k [N/m or N m/rad] >= 0 (the initial
    stiffness is ``k (alpha + (1 - alpha) A)``: k for the usual A = 1); law : `BoucWen`.
    """

    joint: str
    stiffness: float
    law: BoucWen

    def __post_init__(self):
        _check_numbers(self, stiffness=(0.0, math.inf))
        if not isinstance(self.law, BoucWen):
            raise ValueError(f"HystereticSpring({self.joint!r}): law = {self.law!r} must be a BoucWen")

    def force(self, u, z):
        """Generalised force on the joint [N or N m] at coordinate ``u`` and variable ``z``."""
        return -(self.law.alpha * self.stiffness * u + (1.0 - self.law.alpha) * self.stiffness * z)

    def rate(self, ud, z):
        """z' at the rate ``ud`` and the variable ``z`` (`BoucWen.rate`)."""
        return self.law.rate(ud, z)


def _check_numbers(element, **ranges):
    """Each field a finite number in its closed range, or a ValueError naming element and field."""
    kind = type(element).__name__
    joint = getattr(element, "joint", None)
    if hasattr(element, "joint") and not isinstance(joint, str):
        raise ValueError(f"{kind}: joint = {joint!r} must be a joint's name (str)")
    label = f"{kind}({joint!r})" if joint is not None else kind
    for name, (low, high) in ranges.items():
        value = getattr(element, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{label}: {name} = {value!r} must be a finite number")
        if not low <= value <= high:
            raise ValueError(f"{label}: {name} = {value!r} must be in [{low}, {high}]")


def bouc_wen_rate(A, n, beta, gamma, ud, z):
    """The Bouc-Wen variable's rate ``u' [A - |z|^n (gamma + beta sign(u' z))]``."""
    uz = ud * z
    sign = 1.0 if uz > 0.0 else (-1.0 if uz < 0.0 else 0.0)
    return ud * (A - abs(z) ** n * (gamma + beta * sign))


class JointElements:
    """A facility's joint elements resolved against its model: each element's velocity index
    (the coordinate of its joint in Q), and the internal states they declare (one ``z`` per
    `HystereticSpring`, in the facility's order). Plain lists: the Python kernel's hot path reads them."""

    def __init__(self, model, elements=()):
        self.springs, self.damping, self.hysteretic = [], [], []
        for i, element in enumerate(elements):
            if isinstance(element, JointDamping):
                indices = [joint_coordinate(model, joint, f"joint_elements[{i}]") for joint in element.joints]
                self.damping += [(a, b, float(element.matrix[r, c])) for r, a in enumerate(indices)
                                 for c, b in enumerate(indices) if element.matrix[r, c] != 0.0]
                continue
            index = joint_coordinate(model, element.joint, f"joint_elements[{i}]")
            if isinstance(element, JointSpringDashpot):
                self.springs.append((index, element))
            else:
                self.hysteretic.append((index, element))
        self.n_internal = len(self.hysteretic)
        self.nv = model.nv

    def __bool__(self) -> bool:
        return bool(self.springs or self.damping or self.hysteretic)

    def generalized_forces(self, q, qd, internal) -> list:
        """The elements' generalised forces on Q (nv) at (Q, Q', internal), each coordinate a
        float, or an array over time (``q``, ``qd`` (nv x n_times), ``internal``
        (n_internal x n_times))."""
        forces = [0.0] * self.nv
        for index, e in self.springs:
            forces[index] += e.force(q[index], qd[index])
        for a, b, c in self.damping:  # -C q' over the coupled coordinates
            forces[a] -= c * qd[b]
        for (index, e), z in zip(self.hysteretic, internal):
            forces[index] += e.force(q[index], z)
        return forces

    def forces(self, q, qd, internal):
        """``(generalised forces (nv,), internal rates (n_internal,), dashpot power [W],
        hysteretic power [W])`` at (Q, Q', internal) (floats: the Python kernel's hot path); the
        dashpot power is dissipated, the hysteretic one, ``(1 - alpha) k z u'``, absorbed by the
        springs' z-part (dissipated, or stored in z and given back)."""
        dissipation = 0.0  # summed in the compiled kernel's order
        for index, e in self.springs:
            dissipation += e.damping * qd[index] * qd[index]
        for a, b, c in self.damping:
            dissipation += qd[a] * c * qd[b]
        rates = [e.rate(qd[index], z) for (index, e), z in zip(self.hysteretic, internal)]
        hysteresis = sum((1.0 - e.law.alpha) * e.stiffness * z * qd[index]
                         for (index, e), z in zip(self.hysteretic, internal))
        return self.generalized_forces(q, qd, internal), rates, dissipation, hysteresis

    def settled(self, q) -> list:
        """The internal states of a facility settled statically at ``q`` from rest: each
        Bouc-Wen variable on its elastic branch, z = A u (the virgin curve's slope at z = 0, its
        z(u) to ``O((z / z_yield)^n)``; `twin.static_equilibrium` refuses a settlement past a
        tenth of the yield displacement), so the spring holds with its initial stiffness
        ``k (alpha + (1 - alpha) A)``."""
        return [e.law.A * q[index] for index, e in self.hysteretic]

    def potential(self, q) -> np.ndarray:
        """Strain energy of the linear springs and of the Bouc-Wen springs' alpha-part [J] for
        states ``q`` (n_times x nv) -> (n_times,)."""
        q = np.atleast_2d(q)
        energy = np.zeros(q.shape[0])
        for index, e in self.springs:
            energy += 0.5 * e.stiffness * (q[:, index] - e.rest) ** 2
        for index, e in self.hysteretic:
            energy += 0.5 * e.law.alpha * e.stiffness * q[:, index] ** 2
        return energy

    def arrays(self):
        """The kernels' rows: springs (n x 4: index, stiffness, damping, rest), damping (n x 3:
        index, index, coefficient) and hysteretic (n x 7: index, stiffness, alpha, n, beta,
        gamma, A)."""
        springs = np.array([(i, e.stiffness, e.damping, e.rest) for i, e in self.springs], dtype=float)
        damping = np.array(self.damping, dtype=float)
        hysteretic = np.array([(i, e.stiffness, e.law.alpha, e.law.n, e.law.beta, e.law.gamma, e.law.A)
                               for i, e in self.hysteretic], dtype=float)
        return springs.reshape(-1, 4), damping.reshape(-1, 3), hysteretic.reshape(-1, 7)


def joint_coordinate(model, joint: str, where: str) -> int:
    """Index in Q (= Pinocchio's velocity index) of the one-coordinate joint named ``joint``
    (not the reaction mass's planar joint); a ValueError naming ``where`` otherwise."""
    if not isinstance(joint, str) or not model.existJointName(joint):
        names = [model.names[j] for j in range(2, model.njoints)]
        raise ValueError(f"{where}: joint {joint!r} is not a joint of the model; expected one of {names}")
    j = model.getJointId(joint)
    if j < 2 or model.joints[j].nv != 1:
        raise ValueError(f"{where}: joint {joint!r} has {model.joints[j].nv} coordinates; a joint "
                         "element needs a one-coordinate (prismatic or revolute) joint")
    return int(model.idx_vs[j])
