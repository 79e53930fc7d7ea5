"""The soil's springs and dashpots on the reaction mass: element sets, their closed-form
resultant and the per-element route.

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
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ElementSet", "LinearSoil", "element_forces", "elongation", "elongation_rate", "linear_sums",
           "soil_dissipation", "soil_potential", "soil_wrench", "soil_wrench_jacobian"]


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
