"""Estimation: the twin follows the real facility, sample by sample, from its sensors.

`Estimator` is a sigma-point Kalman filter (the cubature rule: 2n points x +- sqrt(n) L,
equal weights) on the state augmented with soil parameters (random walks):

    x = [ Q - Q_eq(theta) (nv) | Q' (nv) | theta (p) ]

The position block is the deviation from the static equilibrium *of the point's own
parameters*: a stiffer vertical soil settles less, and a state counted from one fixed
equilibrium would turn every change of the vertical stiffness into a weight-sized force that
no sensor sees (the accelerometers, the stroke transducer about its rest). ``Q_eq(theta)``
comes from one Newton step about the nominal equilibrium in the kernel's own accelerations
(`EquilibriumMap`; exact in Q1, Q2 and the soil's sums, the rotation's nonlinearity is
~1e-10 of the settlement).

The prediction between samples is the compiled kernel's (`twin_kernel.Kernel.propagate_batch`:
all 2n points over one sample interval in one call, each with its own ten spring and ten
dashpot sums, Dormand-Prince as in `twin.simulate`); the measurement function is the kernel's
accelerations at the sample (``rhs_batch``) through the sensor kinematics of `twin.sensors`.

`estimate` runs the filter over a whole `twin.Measurements` file, with the measurement noise
estimated from the data when not given (`measurement_noise`), and a Rauch-Tung-Striebel
smoother; it returns an `Estimate` whose ``result`` is a `twin.Result`.

Parameters are `twin.analysis.calibration.SOIL_PARAMETERS` but the oil column's (which would
change the stroke drive's command itself); ``twin.analysis.calibration.soil_variant`` makes the
estimated facility.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from .analysis.calibration import SOIL_PARAMETERS, soil_variant
from .analysis.equilibrium import static_equilibrium
from .drive import make_drive, slide_force
from .dynamics import SLIDE_INDEX
from .force_elements import ElementSet, _arms
from .kernels import CompiledKernel, MAX_STEPS_PER_SAMPLE, StateLayout
from .kernels.compiled import load
from .measurements import Measurements
from .results import COORDINATES, Result, coordinates

__all__ = ["ESTIMATED_PARAMETERS", "Estimate", "Estimator", "EquilibriumMap", "SoilMap", "estimate",
           "measurement_noise"]

ESTIMATED_PARAMETERS = tuple(n for n in SOIL_PARAMETERS if not n.startswith("oil_column"))
_SOIL = ("horizontal_stiffness", "vertical_stiffness", "horizontal_damping", "vertical_damping",
         "stiffness_tilt", "damping_tilt")
_DEFAULT = {"stiffness_tilt": 0.0, "damping_tilt": 0.0}
# prior standard deviation of a parameter: a factor within about +-50 %, a tilt within +-0.6
PRIOR_SIGMA = {n: (0.3 if "tilt" in n else 0.25) for n in _SOIL}
# default random-walk intensities [1/sqrt(s)] of the parameters: drift of ~0.2 % over 30 s
PARAMETER_RANDOM_WALK = 3e-4


class SoilMap:
    """The soil's sums (`twin.force_elements.LinearSoil`) as functions of the soil parameters,
    vectorised: the sums are linear in the coefficients, so ``sums = h H + v g(t) (V0 + t V1)``
    over three basis sets per element set (H: horizontal elements, V0: vertical ones, V1: vertical
    ones weighted by x / max|x|; ``g(t) = T / (T + t S1)`` keeps their total as `soil_variant`
    does)."""

    def __init__(self, facility):
        self._springs = self._basis(facility.springs)
        self._dashpots = self._basis(facility.dashpots)

    @staticmethod
    def _basis(elements: ElementSet):
        vertical = np.abs(np.sin(elements.angle)) > np.abs(np.cos(elements.angle))
        k = elements.coefficient

        n, d, e = _arms(elements)

        def sums(weight):  # LinearSoil.of with coefficients k * weight (of either sign)
            w = k * weight
            N = (w[:, None, None] * n[:, :, None] * n[:, None, :]).sum(axis=0)
            ne, nd = (w * e) @ n, (w * d) @ n
            return np.array([N[0, 0], N[0, 1], N[1, 1], ne[0], ne[1], nd[0], nd[1], w @ (d * d), w @ (d * e),
                             w @ (e * e)])

        x = elements.position[:, 0]
        shape = np.where(vertical, x / max(np.abs(x[vertical]).max(), 1e-300), 0.0) if vertical.any() else 0 * x
        H, V0, V1 = sums((~vertical).astype(float)), sums(vertical.astype(float)), sums(vertical * shape)
        total, first = float(k[vertical].sum()), float((k * vertical * shape).sum())
        return H, V0, V1, total, first

    @staticmethod
    def _of(basis, h, v, tilt):
        H, V0, V1, total, first = basis
        g = total / (total + tilt * first) if total > 0 else np.ones_like(v)
        vg = v * g
        return np.column_stack([h, vg, vg * tilt]) @ np.array([H, V0, V1])

    def sums(self, values: np.ndarray):
        """(spring sums, dashpot sums), each (N x 10), for ``values`` (N x 6) in `_SOIL` order."""
        return (self._of(self._springs, values[:, 0], values[:, 1], values[:, 4]),
                self._of(self._dashpots, values[:, 2], values[:, 3], values[:, 5]))


class EquilibriumMap:
    """``Q_eq(theta) - Q_eq(nominal)`` (N x nv) for soil values (N x 6), from one Newton step in
    the kernel's accelerations at zero velocity: ``qdd(dQ; S) = u(dQ) + sum_b c_b w_b(dQ)`` with
    the three basis sums of `SoilMap` (the soil is linear in its sums), each linearised about the
    nominal equilibrium by forward differences."""

    def __init__(self, kernel, soil: SoilMap, nv: int, size: int, t: float):
        self.nv = nv
        H, V0, V1, _, _ = soil._springs
        zero = np.zeros(10)
        bases = [zero, H, V0, V1]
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
        K0, _ = soil.sums(np.array([[1.0, 1.0, 1.0, 1.0, 0.0, 0.0]]))
        self.a0 = kernel.rhs_batch(t, np.zeros((1, size)), K0, np.zeros((1, 10)))[0, nv:2 * nv]

    def coefficients(self, values):
        _, _, _, total, first = self._soil._springs
        kh, kv, kt = values[:, 0], values[:, 1], values[:, 4]
        g = total / (total + kt * first) if total > 0 else np.ones_like(kv)
        return np.column_stack([kh, kv * g, kv * g * kt])

    def offsets(self, values, nominal, K=None):
        """The offsets (N x nv) for soil ``values`` (N x 6) from those of ``nominal`` (6,);
        ``K``: their spring sums (N x 10) when already known."""
        c = self.coefficients(values)
        c0 = self.coefficients(nominal[None, :])
        A_inv = np.linalg.inv(self.U[None] + np.einsum("nb,bij->nij", c, self.W))
        delta = np.einsum("nij,nj->ni", A_inv, (c0 - c) @ self.w0)
        # a second Newton step on the exact accelerations (the rotation's nonlinearity)
        z = np.zeros((values.shape[0], self.size))
        z[:, :self.nv] = delta
        if K is None:
            K = self._soil.sums(values)[0]
        residual = self._kernel.rhs_batch(self.t, z, K, np.zeros_like(K))[:, self.nv:2 * self.nv] - self.a0
        return delta - np.einsum("nij,nj->ni", A_inv, residual)


def measurement_noise(measurements: Measurements, order: int = 4) -> dict:
    """Each channel's white-noise standard deviation, estimated from its ``order``-th differences
    (a white noise's have variance C(2 order, order) sigma^2, a signal sampled well above its
    content hardly any), robustly (median absolute deviation), gaps skipped."""
    out = {}
    scale = math.sqrt(math.comb(2 * order, order))
    for name, v in measurements.channels.items():
        d = np.diff(v, order)
        d = d[np.isfinite(d)]
        if d.size < 10:
            raise ValueError(f"measurement_noise: channel {name!r} has too few samples without gaps")
        sigma = 1.4826 * float(np.median(np.abs(d - np.median(d)))) / scale
        out[name] = max(sigma, 1e-12 * max(float(np.nanmax(np.abs(v))), 1e-300))
    return out


class Estimator:
    """A cubature (sigma-point) Kalman filter of ``facility``'s state and soil ``parameters``.

    Parameters
    ----------
    facility : Facility
        The nominal model (closed-form linear soil; no Bouc-Wen elements, no servo drive).
    parameters : sequence of names, or mapping name -> start value, or name -> (start, prior sigma)
        Some of `ESTIMATED_PARAMETERS`; a factor starts at 1, a tilt at 0, by default.
    drive : "stroke" or "force"
        The drive of ``record`` (its command is the filter's input).
    record : Record
        The record the facility is driven with.
    noise : mapping channel -> standard deviation (SI)
        Measurement noise of each channel the updates will bring.
    process_noise : mapping, optional
        ``"Q1".."Q4"`` (and further coordinates): white acceleration noise density [unit/s^2/sqrt(Hz)]
        on that coordinate (model error as a random force); a parameter name: its random walk
        [1/sqrt(s)] (default `PARAMETER_RANDOM_WALK`). Coordinates default to 0.
    rtol : tolerance of the kernel's Dormand-Prince [-].
    """

    def __init__(self, facility, parameters, *, drive: str = "stroke", record=None, noise=None,
                 process_noise=None, rtol: float = 1e-6, scale: float = 1.0, t0: float | None = None):
        if record is None:
            raise ValueError("Estimator: record is needed (the drive's input is the record's stroke or force)")
        if drive not in ("stroke", "force"):
            raise ValueError(f"Estimator: drive = {drive!r}: the estimator runs the open-loop drives 'stroke' or 'force'")
        module, reason = load()
        if module is None:
            raise RuntimeError(f"Estimator: the compiled kernel is needed ({reason})")
        if facility.resolved_elements.n_internal:
            raise ValueError("Estimator: facilities with Bouc-Wen elements (internal states) are not supported")
        if isinstance(parameters, str):
            parameters = [p.strip() for p in parameters.split(",") if p.strip()]
        spec = dict(parameters) if isinstance(parameters, Mapping) else {n: None for n in parameters}
        unknown = [n for n in spec if n not in ESTIMATED_PARAMETERS]
        if unknown:
            raise ValueError(f"Estimator: parameter(s) {unknown} cannot be estimated; expected some of "
                             f"{list(ESTIMATED_PARAMETERS)} (names of twin.analysis.calibration.soil_variant)")
        self.names = tuple(spec)
        start, prior = [], []
        for n, v in spec.items():
            s0, p0 = _DEFAULT.get(n, 1.0), PRIOR_SIGMA[n]
            if isinstance(v, (tuple, list)):
                s0, p0 = float(v[0]), float(v[1])
            elif v is not None:
                s0 = float(v)
            start.append(s0)
            prior.append(p0)
        self.facility = facility
        self.record = record
        self.drive = make_drive(facility, record, drive, scale=scale)
        self.q_eq = static_equilibrium(facility)
        self.kernel = CompiledKernel(facility, self.drive, self.q_eq)
        self._k = self.kernel._kernel
        self.layout = StateLayout.of(facility, drive)
        nv = self.nv = facility.model.nv
        self.rtol = float(rtol)
        self.atol = self.rtol * self.layout.default_atol_scale()
        self.soil = SoilMap(facility)
        self._index = [_SOIL.index(n) for n in self.names]
        self._base = np.array([_DEFAULT.get(n, 1.0) for n in _SOIL])
        t_start = float(self.drive.t[0] if t0 is None else t0)
        self.equilibrium_map = EquilibriumMap(self._k, self.soil, nv, self.layout.size, t_start)
        self.p = len(self.names)
        self.n = 2 * nv + self.p
        # scaling of the filter's coordinates (conditioning only): reaction mass ~0.1 mm, 10 urad,
        # the slide the reference stroke's RMS, rates x 2 pi 5 Hz, parameters 1
        stroke = max(float(np.sqrt(np.mean(self.drive.reference.disp ** 2))), 1e-3)
        position = np.full(nv, 1e-4)
        position[2] = 1e-5
        position[SLIDE_INDEX] = stroke
        self.D = np.concatenate([position, 2 * math.pi * 5 * position, np.ones(self.p)])
        self.t = t_start
        self.mean = np.zeros(self.n)
        self.mean[2 * nv:] = start
        self.start = np.array(start)
        sigma0 = np.concatenate([1e-3 * position, 1e-3 * 2 * math.pi * 5 * position, np.array(prior)])
        self.cov = np.diag((sigma0 / self.D) ** 2)
        self.noise = dict(noise or {})
        self._process = self._process_density(process_noise or {})
        self._q_cache = {}
        self._plans = {}
        self.sensors = {name: np.asarray(s.position, dtype=float) for name, s in facility.sensors.items()}
        self.table_point = np.asarray(facility.table_offset, dtype=float)
        self.history = []          # per step: (t, mean, cov, predicted mean, predicted cov, cross cov)
        self.records = []          # per update: (channels, innovation, S diag, nis)
        self.keep_history = True
        self._clip = np.array([0.0 if "tilt" in n else 1e-3 for n in self.names])

    # --- model ------------------------------------------------------------------------------
    def _process_density(self, spec) -> np.ndarray:
        names = [name for name, _ in coordinates(self.facility)]
        q = np.zeros(self.n)
        unknown = [k for k in spec if k not in names and k not in self.names]
        if unknown:
            raise ValueError(f"Estimator: process_noise for {unknown}: expected coordinates {names} or "
                             f"parameters {list(self.names)}")
        for i, name in enumerate(names):
            q[self.nv + i] = float(spec.get(name, 0.0)) ** 2
        for j, name in enumerate(self.names):
            q[2 * self.nv + j] = float(spec.get(name, PARAMETER_RANDOM_WALK)) ** 2
        return q

    def process_covariance(self, dt: float) -> np.ndarray:
        key = round(dt, 12)
        if key not in self._q_cache:
            self._q_cache[key] = self._process_covariance(dt)
        return self._q_cache[key]

    def _process_covariance(self, dt: float) -> np.ndarray:
        """The process noise over ``dt`` [s] in the filter's scaled coordinates: white acceleration
        on each coordinate (dt^3/3, dt^2/2, dt), random walks on the parameters."""
        nv, Q = self.nv, np.zeros((self.n, self.n))
        a = self._process[nv:2 * nv]
        i = np.arange(nv)
        Q[i, i] = a * dt ** 3 / 3
        Q[i, nv + i] = Q[nv + i, i] = a * dt ** 2 / 2
        Q[nv + i, nv + i] = a * dt
        j = np.arange(2 * nv, self.n)
        Q[j, j] = self._process[j] * dt
        return Q / np.outer(self.D, self.D)

    def _split(self, X):
        """Filter points (N x n, unscaled) -> (kernel states, spring and dashpot sums, equilibrium offsets)."""
        nv = self.nv
        theta = np.maximum(X[:, 2 * nv:], self._clip)
        values = np.tile(self._base, (X.shape[0], 1))
        values[:, self._index] = theta
        K, C = self.soil.sums(values)
        offsets = self.equilibrium_map.offsets(values, self._base, K)
        z = np.zeros((X.shape[0], self.layout.size))
        z[:, :2 * nv] = X[:, :2 * nv]
        z[:, :nv] += offsets
        return z, K, C, offsets

    def _sigma(self, mean, cov):
        L = _cholesky(cov)
        spread = math.sqrt(self.n) * L
        return np.concatenate([mean + spread.T, mean - spread.T])  # (2n x n), scaled

    def predict(self, t: float):
        """Move the filter from its time to ``t`` [s] (through the record's samples in between)."""
        if not t > self.t:
            raise ValueError(f"Estimator.predict: t = {t!r} s is not after the filter's {self.t!r} s")
        Xi = self._sigma(self.mean, self.cov)
        z, K, C, offsets = self._split(Xi * self.D)
        times = self._substeps(self.t, t)
        for a, b in zip(times[:-1], times[1:]):
            z, _ = self._k.propagate_batch(a, b, z, K, C, self.rtol, self.atol, MAX_STEPS_PER_SAMPLE)
        Y = np.empty_like(Xi)
        Y[:, :2 * self.nv] = z[:, :2 * self.nv]
        Y[:, :self.nv] -= offsets
        Y[:, 2 * self.nv:] = Xi[:, 2 * self.nv:] * self.D[2 * self.nv:]
        Y /= self.D
        mean = Y.mean(axis=0)
        dy = Y - mean
        cov = dy.T @ dy / Y.shape[0] + self.process_covariance(t - self.t)
        cross = (Xi - self.mean).T @ dy / Y.shape[0]
        if self.keep_history:
            self.history.append([self.t, self.mean, self.cov, mean, cov, cross])
        self.mean, self.cov, self.t = mean, 0.5 * (cov + cov.T), t

    def _substeps(self, a, b):
        t = self.drive.t
        inner = t[(t > a + 1e-9 * self.drive_dt) & (t < b - 1e-9 * self.drive_dt)]
        return np.concatenate([[a], inner, [b]])

    @property
    def drive_dt(self) -> float:
        return float(self.drive.t[1] - self.drive.t[0])

    def predicted_channels(self, t: float, X, names) -> np.ndarray:
        """The channels ``names`` (N x m) at ``t`` of the filter points X (N x n, unscaled)."""
        z, K, C, offsets = self._split(X)
        rate = self._k.rhs_batch(float(t), z, K, C)
        nv = self.nv
        q = self.q_eq + z[:, :nv]
        qd = z[:, nv:2 * nv]
        qdd = rate[:, nv:2 * nv]
        return self._channels(t, q, qd, qdd, X, names)

    def channel_plan(self, names) -> list:
        """How each channel is computed: (kind, index or point); refuses a channel the filter
        cannot predict, naming it."""
        key = tuple(names)
        if key in self._plans:
            return self._plans[key]
        coordinate_names = [n for n, _ in coordinates(self.facility)]
        plan = []
        for name in names:
            sensor, _, rest = name.partition("_")
            if sensor in self.sensors and rest in ("acc_x", "acc_y", "vel_x", "vel_y"):
                plan.append((rest, self.sensors[sensor]))
            elif name in coordinate_names:
                plan.append(("q", coordinate_names.index(name)))
            elif name.endswith("_ddot") and name[:-5] in coordinate_names:
                plan.append(("qdd", coordinate_names.index(name[:-5])))
            elif name.endswith("_dot") and name[:-4] in coordinate_names:
                plan.append(("qd", coordinate_names.index(name[:-4])))
            elif name in ("table_acc_x", "table_acc_y", "actuator_force"):
                plan.append((name, None))
            else:
                raise ValueError(f"Estimator: channel {name!r} is not one the filter can predict (the sensors' "
                                 f"accelerations and velocities {sorted(self.sensors)}, {coordinate_names} and "
                                 "their rates, table_acc_x/y, actuator_force)")
        self._plans[key] = plan
        return plan

    def _channels(self, t, q, qd, qdd, X, names):
        """The channels from absolute Q, Q', Q'' (N x nv) and the filter points X (N x n)."""
        c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
        w, wd = qd[:, 2], qdd[:, 2]
        w2 = w * w
        out = np.empty((q.shape[0], len(names)))
        for j, (kind, where) in enumerate(self.channel_plan(names)):
            if kind in ("acc_x", "acc_y", "vel_x", "vel_y"):
                px, py = where
                rx, ry = c * px - s * py, s * px + c * py
                if kind == "acc_x":
                    v = qdd[:, 0] - wd * ry - w2 * rx
                elif kind == "acc_y":
                    v = qdd[:, 1] + wd * rx - w2 * ry
                elif kind == "vel_x":
                    v = qd[:, 0] - w * ry
                else:
                    v = qd[:, 1] + w * rx
            elif kind == "q":
                v = X[:, where]  # about the equilibrium, as Result.channels
            elif kind == "qd":
                v = qd[:, where]
            elif kind == "qdd":
                v = qdd[:, where]
            elif kind == "actuator_force":
                f = self.facility
                v = slide_force(self.drive.command_at(float(t)), q[:, SLIDE_INDEX], qd[:, SLIDE_INDEX],
                                f.oil_column_stiffness, f.oil_column_damping)
            else:  # the table's point (twin.Result.of_run): p = (Q4 + a, b), p' = (Q4', 0), p'' = (Q4'', 0)
                a, b = self.table_point
                u, ud, udd = q[:, SLIDE_INDEX] + a, qd[:, SLIDE_INDEX], qdd[:, SLIDE_INDEX]
                rx, ry = c * u - s * b, s * u + c * b
                if kind == "table_acc_x":
                    v = qdd[:, 0] - wd * ry - w2 * rx - 2 * w * s * ud + c * udd
                else:
                    v = qdd[:, 1] + wd * rx - w2 * ry + 2 * w * c * ud + s * udd
            out[:, j] = v
        return out

    def update(self, t: float, values: Mapping[str, float]):
        """Take the measurements ``values`` (channel -> value, SI; NaN skipped) at ``t`` [s]:
        predict to ``t`` if the filter is behind, then correct. Returns the normalised
        innovations (channel -> value)."""
        if t > self.t + 1e-12:
            self.predict(t)
        names = [k for k, v in values.items() if v is not None and math.isfinite(v)]
        if not names:
            self.records.append((t, (), np.zeros(0), math.nan))
            return {}
        missing = [k for k in names if k not in self.noise]
        if missing:
            raise ValueError(f"Estimator.update: no measurement noise for {missing}; give noise={{...}}")
        y = np.array([values[k] for k in names], dtype=float)
        r = np.array([self.noise[k] for k in names], dtype=float) ** 2
        Xi = self._sigma(self.mean, self.cov)
        Z = self.predicted_channels(t, Xi * self.D, names)
        zm = Z.mean(axis=0)
        dz = Z - zm
        dx = Xi - self.mean
        S = dz.T @ dz / Z.shape[0] + np.diag(r)
        Cxz = dx.T @ dz / Z.shape[0]
        L = _cholesky(S)
        nu = y - zm
        gain = np.linalg.solve(S, Cxz.T).T
        self.mean = self.mean + gain @ nu
        cov = self.cov - gain @ S @ gain.T
        self.cov = 0.5 * (cov + cov.T)
        white = np.linalg.solve(L, nu)
        nis = float(white @ white)
        normalised = nu / np.sqrt(np.diag(S))
        self.records.append((t, tuple(names), normalised, nis))
        if self.keep_history and self.history:
            self.history[-1].append((self.mean, self.cov))
        return dict(zip(names, normalised.tolist()))

    # --- what it says -------------------------------------------------------------------------
    @property
    def parameters(self) -> dict:
        return dict(zip(self.names, (self.mean[2 * self.nv:] * self.D[2 * self.nv:]).tolist()))

    @property
    def standard_errors(self) -> dict:
        j = slice(2 * self.nv, self.n)
        return dict(zip(self.names, (np.sqrt(np.diag(self.cov)[j]) * self.D[j]).tolist()))

    def state(self) -> np.ndarray:
        """The mean (unscaled): [Q - Q_eq(theta), Q', theta]."""
        return self.mean * self.D


def _cholesky(A):
    try:
        return np.linalg.cholesky(A)
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh(0.5 * (A + A.T))
        w = np.maximum(w, 1e-15 * max(w.max(), 1e-300))
        return np.linalg.cholesky((V * w) @ V.T)
