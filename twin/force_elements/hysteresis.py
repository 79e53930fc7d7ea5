"""Hysteresis: the Bouc-Wen law and the hysteretic spring on a joint coordinate, whose variable
``z`` is an internal state of the kernels."""
from __future__ import annotations

import math
from dataclasses import dataclass

from .joints import _check_numbers

__all__ = ["MIN_YIELD_DISPLACEMENT", "BoucWen", "HystereticSpring", "bouc_wen_rate"]

MIN_YIELD_DISPLACEMENT = 1e-6
"""The smallest yield displacement of a Bouc-Wen law, ``(A / (beta + gamma))^(1/n)`` [m or rad]:
a micrometre; storeys yield at millimetres, and below it the law is a step its integrator cannot
follow (beta = 1e300 was read, then the run refused a spring settled beyond its yield)."""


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
        if self.A > 0 and self.beta + self.gamma > 0:
            yield_displacement = (self.A / (self.beta + self.gamma)) ** (1.0 / self.n)
            if not yield_displacement >= MIN_YIELD_DISPLACEMENT:
                raise ValueError(f"BoucWen: beta + gamma = {self.beta + self.gamma!r} (A = {self.A!r}, n = {self.n!r}) "
                                 f"give a yield displacement (A / (beta + gamma))^(1/n) = {yield_displacement:.3g}, "
                                 f"below {MIN_YIELD_DISPLACEMENT:g} [m or rad]: a unit slip?")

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


def bouc_wen_rate(A, n, beta, gamma, ud, z):
    """The Bouc-Wen variable's rate ``u' [A - |z|^n (gamma + beta sign(u' z))]``."""
    uz = ud * z
    sign = 1.0 if uz > 0.0 else (-1.0 if uz < 0.0 else 0.0)
    return ud * (A - abs(z) ** n * (gamma + beta * sign))
