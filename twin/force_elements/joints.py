"""Joint elements on one coordinate of a one-coordinate joint of the facility's URDF (the slide,
or a specimen's prismatic or revolute joint), named by the joint's URDF name: a linear
spring-dashpot (`JointSpringDashpot`), viscous damping coupling several coordinates
(`JointDamping`), and the hysteretic springs of `twin.force_elements.hysteresis`; `JointElements`
resolves them against a facility's model.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["JointDamping", "JointElements", "JointSpringDashpot", "joint_coordinate"]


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
