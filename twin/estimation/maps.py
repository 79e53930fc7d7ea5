"""The soil parameters the estimator carries and what they map to: the soil's spring and dashpot
sums (`SoilMap`) and the static equilibrium's offset (`EquilibriumMap`), vectorised over the
filter's sigma points."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..force_elements.soil_parameters import SOIL_PARAMETERS, TiltBasis, tilt_basis, tilt_gain
from ..force_elements import ElementSet, linear_sums

__all__ = ["ESTIMATED_PARAMETERS", "SOIL_ORDER", "SOIL_START", "EquilibriumMap", "SoilMap"]

ESTIMATED_PARAMETERS = tuple(n for n in SOIL_PARAMETERS if not n.startswith("oil_column"))
# the order of the six soil values of `SoilMap` and `EquilibriumMap` ((N x 6) arrays)
SOIL_ORDER = ("horizontal_stiffness", "vertical_stiffness", "horizontal_damping", "vertical_damping",
              "stiffness_tilt", "damping_tilt")
# a parameter's nominal value (a factor's is 1)
SOIL_START = {"stiffness_tilt": 0.0, "damping_tilt": 0.0}


class _Basis(NamedTuple):
    """One element set's three basis sums (10,) each and its `TiltBasis`."""

    horizontal: np.ndarray
    vertical: np.ndarray
    vertical_tilt: np.ndarray
    tilt: TiltBasis

    @property
    def sums(self) -> np.ndarray:
        """The three basis sums (3 x 10)."""
        return np.array([self.horizontal, self.vertical, self.vertical_tilt])


class SoilMap:
    """The soil's sums (`twin.force_elements.LinearSoil`) as functions of the soil parameters,
    vectorised: the sums are linear in the coefficients, so ``sums = h H + v g(t) (V0 + t V1)``
    over three basis sets per element set (H: horizontal elements, V0: vertical ones, V1: vertical
    ones weighted by x / max|x|; ``g(t) = T / (T + t S1)`` keeps their total as `soil_variant`
    does)."""

    def __init__(self, facility):
        self.spring_basis = self._basis(facility.springs)
        self.dashpot_basis = self._basis(facility.dashpots)

    @staticmethod
    def _basis(elements: ElementSet) -> _Basis:
        tilt = tilt_basis(elements)
        H, V0, V1 = (linear_sums(elements, w) for w in ((~tilt.vertical).astype(float), tilt.vertical.astype(float),
                                                         tilt.position))
        return _Basis(H, V0, V1, tilt)

    @staticmethod
    def _coefficients(basis, h, v, tilt):
        """The basis sets' coefficients (N x 3): ``h``, ``v g(t)``, ``v g(t) t`` (`tilt_gain`)."""
        g = tilt_gain(basis.tilt, tilt) * np.ones_like(v)
        return np.column_stack([h, v * g, v * g * tilt])

    def spring_coefficients(self, values: np.ndarray) -> np.ndarray:
        """The spring basis sets' coefficients (N x 3) for ``values`` (N x 6) in `SOIL_ORDER`."""
        return self._coefficients(self.spring_basis, values[:, 0], values[:, 1], values[:, 4])

    def sums(self, values: np.ndarray):
        """(spring sums, dashpot sums), each (N x 10), for ``values`` (N x 6) in `SOIL_ORDER`."""
        dashpots = self._coefficients(self.dashpot_basis, values[:, 2], values[:, 3], values[:, 5])
        return self.spring_coefficients(values) @ self.spring_basis.sums, dashpots @ self.dashpot_basis.sums


class EquilibriumMap:
    """``Q_eq(theta) - Q_eq(nominal)`` (N x nv) for soil values (N x 6), from one Newton step in
    the kernel's accelerations at zero velocity: ``qdd(dQ; S) = u(dQ) + sum_b c_b w_b(dQ)`` with
    the three basis sums of `SoilMap` (the soil is linear in its sums), each linearised about the
    nominal equilibrium by forward differences."""

    def __init__(self, kernel, soil: SoilMap, nv: int, size: int, t: float, held=()):
        self.nv = nv
        # coordinates held at the nominal equilibrium (offset 0, their rows not solved): the slide
        # when the measured actuator force drives the model (see `Estimator`)
        self.held = tuple(int(i) for i in held)
        self.free = np.array([i for i in range(nv) if i not in self.held], dtype=int)
        bases = [np.zeros(10), *soil.spring_basis.sums]
        steps = np.full(nv, 1e-7)
        steps[2] = 1e-8
        rows = [np.zeros(size)]
        for j in range(nv):
            z = np.zeros(size)
            z[j] = steps[j]
            rows.append(z)
        states = np.array(rows)
        k = len(rows)
        out = []
        for b in bases:
            rate = kernel.rhs_batch(t, states, np.tile(b, (k, 1)), np.zeros((k, 10)))[:, nv:2 * nv]
            out.append((rate[0], (rate[1:] - rate[0]).T / steps))
        (u0, U), *w = out
        self.w0 = np.array([wb[0] - u0 for wb in w])          # (3, nv)
        self.W = np.array([wb[1] - U for wb in w])            # (3, nv, nv)
        self.U = U
        self._soil = soil
        self._kernel, self.size, self.t = kernel, size, t
        K0, _ = soil.sums(np.array([[SOIL_START.get(n, 1.0) for n in SOIL_ORDER]]))
        self.a0 = kernel.rhs_batch(t, np.zeros((1, size)), K0, np.zeros((1, 10)))[0, nv:2 * nv]

    def offsets(self, values, nominal, K=None):
        """The offsets (N x nv) for soil ``values`` (N x 6) from those of ``nominal`` (6,);
        ``K``: their spring sums (N x 10) when already known."""
        c = self._soil.spring_coefficients(values)
        c0 = self._soil.spring_coefficients(nominal[None, :])
        f = self.free
        A = self.U[None] + np.einsum("nb,bij->nij", c, self.W)
        A_inv = np.linalg.inv(A[:, f[:, None], f[None, :]])
        delta = np.zeros((values.shape[0], self.nv))
        delta[:, f] = np.einsum("nij,nj->ni", A_inv, ((c0 - c) @ self.w0)[:, f])
        # a second Newton step on the exact accelerations (the rotation's nonlinearity)
        z = np.zeros((values.shape[0], self.size))
        z[:, :self.nv] = delta
        if K is None:
            K = self._soil.sums(values)[0]
        residual = self._kernel.rhs_batch(self.t, z, K, np.zeros_like(K))[:, self.nv:2 * self.nv] - self.a0
        delta[:, f] -= np.einsum("nij,nj->ni", A_inv, residual[:, f])
        return delta
