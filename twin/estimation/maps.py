"""The parameters the estimator carries and what they map to: the soil's spring and dashpot sums
(`SoilMap`), the table body's inertia with the payload's mass (`PayloadMap`) and the static
equilibrium's offset (`EquilibriumMap`), vectorised over the filter's sigma points."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..coordinates import TABLE_JOINT
from ..dynamics.linear import acceleration_jacobian
from ..force_elements.soil_parameters import SOIL_PARAMETERS, TiltBasis, tilt_basis, tilt_gain
from ..force_elements import ElementSet, linear_sums
from ..specimens import with_payload_mass

__all__ = ["ESTIMATED_PARAMETERS", "PAYLOAD_MASS", "SOIL_ORDER", "SOIL_START", "EquilibriumMap", "PayloadMap",
           "SoilMap"]

# the rigid payload's mass [kg] (`twin.specimens.with_payload_mass`), beside the soil's factors
PAYLOAD_MASS = "payload_mass"
ESTIMATED_PARAMETERS = (*(n for n in SOIL_PARAMETERS if not n.startswith("oil_column")), PAYLOAD_MASS)
# the order of the six soil values of `SoilMap` and `EquilibriumMap` ((N x 6) arrays)
SOIL_ORDER = ("horizontal_stiffness", "vertical_stiffness", "horizontal_damping", "vertical_damping",
              "stiffness_tilt", "damping_tilt")
# a parameter's nominal value (a factor's is 1)
SOIL_START = {"stiffness_tilt": 0.0, "damping_tilt": 0.0}


class _Basis(NamedTuple):
    """One element set's three basis ``sums`` (3 x 10: horizontal, vertical, vertical weighted by
    x / max|x|) and its `TiltBasis`."""

    sums: np.ndarray
    tilt: TiltBasis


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
        weights = ((~tilt.vertical).astype(float), tilt.vertical.astype(float), tilt.position)
        return _Basis(np.array([linear_sums(elements, w) for w in weights]), tilt)

    @staticmethod
    def _coefficients(basis, h, v, tilt):
        """The basis sets' coefficients (N x 3): ``h``, ``v g(t)``, ``v g(t) t`` (`tilt_gain`)."""
        out = np.empty((np.shape(v)[0], 3))
        out[:, 0] = h
        out[:, 1] = v * tilt_gain(basis.tilt, tilt)
        out[:, 2] = out[:, 1] * tilt
        return out

    def spring_coefficients(self, values: np.ndarray) -> np.ndarray:
        """The spring basis sets' coefficients (N x 3) for ``values`` (N x 6) in `SOIL_ORDER`."""
        return self._coefficients(self.spring_basis, values[:, 0], values[:, 1], values[:, 4])

    def sums(self, values: np.ndarray):
        """(spring sums, dashpot sums), each (N x 10), for ``values`` (N x 6) in `SOIL_ORDER`."""
        dashpots = self._coefficients(self.dashpot_basis, values[:, 2], values[:, 3], values[:, 5])
        return self.spring_coefficients(values) @ self.spring_basis.sums, dashpots @ self.dashpot_basis.sums


class PayloadMap:
    """The table body's inertia as a function of the payload's mass ``m`` [kg]: Pinocchio holds the
    fixed payload inside the table's body (joint `TABLE_JOINT`), and `with_payload_mass` scales the
    payload's mass and inertia together about its kept centre, so the body's dynamic parameters
    (mass, first moment, inertia about the joint's frame; Pinocchio's ``toDynamicParameters``) are
    affine in ``m``: ``pi(m) = pi(m0) + (m - m0) pi'``. ``mass_matrix(q, m)``: the mass matrix on Q
    (nv x nv), affine in ``m`` too."""

    def __init__(self, facility):
        if facility.payload is None:
            raise ValueError(f"{facility.name}: no rigid payload (a 'specimen' link fixed to the table): "
                             f"{PAYLOAD_MASS!r} cannot be estimated")
        self.facility = facility
        self.nominal = float(facility.payload.mass)
        self.heavier = with_payload_mass(facility, 2.0 * self.nominal)
        self.pi0 = self._parameters(facility)
        self.slope = (self._parameters(self.heavier) - self.pi0) / self.nominal

    @staticmethod
    def _parameters(facility) -> np.ndarray:
        return np.array(facility.model.inertias[TABLE_JOINT].toDynamicParameters()).ravel()

    def inertias(self, masses) -> np.ndarray:
        """The table body's dynamic parameters (N x 10) for payload masses (N,) [kg]."""
        return self.pi0 + (np.asarray(masses, dtype=float) - self.nominal)[:, None] * self.slope

    def mass_matrices(self, q):
        """(M at the nominal mass, dM/dm) on Q (nv x nv each) at ``q`` (nv,) [m, rad]."""
        nv = self.facility.model.nv
        m0, m1 = (acceleration_jacobian(f, q, np.zeros(nv)).mass_matrix for f in (self.facility, self.heavier))
        return m0, (m1 - m0) / self.nominal


class EquilibriumMap:
    """``Q_eq(theta) - Q_eq(nominal)`` (N x nv) for soil values (N x 6), from one Newton step in
    the kernel's accelerations at zero velocity: ``qdd(dQ; S) = u(dQ) + sum_b c_b w_b(dQ)`` with
    the three basis sums of `SoilMap` (the soil is linear in its sums), each linearised about the
    nominal equilibrium by forward differences."""

    def __init__(self, kernel, soil: SoilMap, nv: int, size: int, t: float, held=(), payload: PayloadMap = None,
                 q_eq=None, fixed=()):
        self.nv = nv
        # coordinates held at the nominal equilibrium (offset 0, their rows not solved): the slide
        # when the measured actuator force drives the model (see `Estimator`), and those a rigid
        # foundation fixes, ``fixed`` (their accelerations 0: M's block of the others is inverted)
        self.held = tuple(int(i) for i in held)
        self.free = np.array([i for i in range(nv) if i not in self.held], dtype=int)
        self.moving = np.array([i for i in range(nv) if i not in fixed], dtype=int)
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
        out, rates = [], []
        for b in bases:
            rate = kernel.rhs_batch(t, states, np.tile(b, (k, 1)), np.zeros((k, 10)))[:, nv:2 * nv]
            out.append((rate[0], (rate[1:] - rate[0]).T / steps))
            rates.append(rate)
        (u0, U), *w = out
        self.w0 = np.array([wb[0] - u0 for wb in w])          # (3, nv)
        self.W = np.array([wb[1] - U for wb in w])            # (3, nv, nv)
        self.U = U
        self._soil = soil
        self._kernel, self.size, self.t = kernel, size, t
        nominal = np.array([[SOIL_START.get(n, 1.0) for n in SOIL_ORDER]])
        self.c0 = soil.spring_coefficients(nominal)           # (1, 3): the nominal's coefficients
        K0, _ = soil.sums(nominal)
        self.a0 = kernel.rhs_batch(t, np.zeros((1, size)), K0, np.zeros((1, 10)))[0, nv:2 * nv]
        self.payload = payload
        if payload is not None:
            self._mass_terms(states, steps, rates, K0, q_eq)

    def _mass_terms(self, states, steps, rates, K0, q_eq):
        """The payload's mass makes the accelerations rational, not affine: the generalised forces
        at rest, F = M(Q) Q'' (v = 0), are affine in it (gravity is linear in the inertia) and in
        the soil's coefficients, ``F = F_u + sum_b c_b F_b + (m - m0) F_m``, each linearised in dQ
        (M at each perturbed Q, `PayloadMap.mass_matrices`)."""
        nv, k, payload = self.nv, states.shape[0], self.payload
        masses = [payload.mass_matrices(q_eq + z[:nv]) for z in states]
        M0 = np.array([m[0] for m in masses])                     # (k, nv, nv)
        dM = np.array([m[1] for m in masses])
        heavier = np.full(k, 2.0 * payload.nominal)
        rate = self._kernel.rhs_batch(self.t, states, np.tile(K0[0], (k, 1)), np.zeros((k, 10)),
                                      payload.inertias(heavier), TABLE_JOINT)[:, nv:2 * nv]
        u = rates[0]
        forces = [np.einsum("kij,kj->ki", M0, u)] + [np.einsum("kij,kj->ki", M0, r - u) for r in rates[1:]]
        nominal = u + sum(c * (r - u) for c, r in zip(self.c0[0], rates[1:]))
        forces.append((np.einsum("kij,kj->ki", M0 + payload.nominal * dM, rate)
                       - np.einsum("kij,kj->ki", M0, nominal)) / payload.nominal)
        self.F0 = np.array([f[0] for f in forces])               # (5, nv): u, 3 bases, mass
        self.G = np.array([((f[1:] - f[0]).T / steps) for f in forces])  # (5, nv, nv)
        self.M0, self.dM = M0[0], dM[0]

    def offsets(self, values, *, K=None, masses=None, inertias=None):
        """The offsets (N x nv) for soil ``values`` (N x 6) from the nominal's; ``K``: their spring
        sums (N x 10) when already known; ``masses`` (N,): the payload's [kg] (needs the map's
        ``payload``; None: the nominal), ``inertias`` their `PayloadMap.inertias` when known."""
        c = self._soil.spring_coefficients(values)
        f = self.free
        if masses is None:
            A = self.U[None] + np.einsum("nb,bij->nij", c, self.W)
            A_inv = np.linalg.inv(A[:, f[:, None], f[None, :]])
            first = (self.c0 - c) @ self.w0
        else:
            A_inv, first = self._mass_step(c, np.asarray(masses, dtype=float))
            inertias = self.payload.inertias(masses) if inertias is None else inertias
        delta = np.zeros((values.shape[0], self.nv))
        delta[:, f] = np.einsum("nij,nj->ni", A_inv, first[:, f])
        # a second Newton step on the exact accelerations (the rotation's nonlinearity)
        z = np.zeros((values.shape[0], self.size))
        z[:, :self.nv] = delta
        if K is None:
            K = self._soil.sums(values)[0]
        residual = self._kernel.rhs_batch(self.t, z, K, np.zeros_like(K), inertias, TABLE_JOINT)[:, self.nv:2 * self.nv]
        delta[:, f] -= np.einsum("nij,nj->ni", A_inv, (residual - self.a0)[:, f])
        return delta

    def _mass_step(self, c, masses):
        """The first Newton step with each point's payload mass: on the free rows of Q'' = M(m)^-1 F
        (M at the nominal equilibrium, affine in m; its moving block), F and its Jacobian from
        `_mass_terms`. Returns
        (the inverse of the free block of its Jacobian (N x f x f), its right-hand side (N x nv))."""
        dm = masses - self.payload.nominal
        weights = np.column_stack([np.ones_like(dm), c, dm])   # (N, 5): u, 3 bases, mass
        F0 = weights @ self.F0                                   # (N, nv)
        G = np.einsum("nb,bij->nij", weights, self.G)            # (N, nv, nv)
        mv = self.moving[:, None], self.moving[None, :]
        B = np.zeros((dm.size, self.nv, self.nv))
        B[:, mv[0], mv[1]] = np.linalg.inv((self.M0[None] + dm[:, None, None] * self.dM[None])[:, mv[0], mv[1]])
        f = self.free
        A_inv = np.linalg.inv((B @ G)[:, f[:, None], f[None, :]])
        return A_inv, self.a0 - np.einsum("nij,nj->ni", B, F0)
