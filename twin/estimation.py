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

The model's input is the record's drive or (``input="actuator_force"``) the measured force on
the table along the slide: the model then runs without its oil column (it is inside the
measured force), the force's noise entering as process noise (`Estimator.input_noise_covariance`).

Parameters are `twin.analysis.calibration.SOIL_PARAMETERS` but the oil column's (which would
change the stroke drive's command itself); ``twin.analysis.calibration.soil_variant`` makes the
estimated facility.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
import scipy.linalg

from .force_elements.soil_parameters import SOIL_PARAMETERS, soil_variant, vertical_elements
from .analysis.equilibrium import static_equilibrium
from .drive import Drive, make_drive, slide_force
from .dynamics import SLIDE_INDEX, Dynamics
from .force_elements import ElementSet, linear_sums
from .kernels import CompiledKernel, MAX_STEPS_PER_SAMPLE, StateLayout
from .kernels.compiled import load
from .measurements import Measurements
from .results import Result, coordinates
from .sensors import point_kinematics

__all__ = ["ESTIMATED_PARAMETERS", "INPUTS", "Estimate", "Estimator", "EquilibriumMap", "SoilMap", "estimate",
           "force_input", "measured_force_drive", "measurement_noise", "tune_disturbance"]

ESTIMATED_PARAMETERS = tuple(n for n in SOIL_PARAMETERS if not n.startswith("oil_column"))
_SOIL = ("horizontal_stiffness", "vertical_stiffness", "horizontal_damping", "vertical_damping",
         "stiffness_tilt", "damping_tilt")
_DEFAULT = {"stiffness_tilt": 0.0, "damping_tilt": 0.0}
# prior standard deviation of a parameter: a factor within about +-50 %, a tilt within +-0.6
PRIOR_SIGMA = {n: (0.3 if "tilt" in n else 0.25) for n in _SOIL}
# default random-walk intensities [1/sqrt(s)] of the parameters: drift of ~0.2 % over 30 s
PARAMETER_RANDOM_WALK = 3e-4
# what drives the model: the record's drive, or the measured actuator force (Estimator's input)
INPUTS = ("drive", "actuator_force")
FORCE_CHANNEL = "actuator_force"
# the measured force's reconstruction between its samples: a cubic spline on a grid this much finer
# (`measured_force_drive`; 1: linear between the samples)
FORCE_UPSAMPLING = 4


def force_input(measurements: Measurements):
    """(t, values) of the measured ``actuator_force`` channel, the estimator's input; refuses a
    missing channel or a gap (NaN), naming the channel and the first gap's time (an input is not
    interpolated across gaps)."""
    if FORCE_CHANNEL not in measurements.channels:
        raise ValueError(f"input = {FORCE_CHANNEL!r}: the measurements have no channel {FORCE_CHANNEL!r} "
                         f"(they have {list(measurements.names)})")
    values = np.asarray(measurements.channels[FORCE_CHANNEL], dtype=float)
    bad = ~np.isfinite(values)
    if bad.any():
        first = int(np.argmax(bad))
        raise ValueError(f"input = {FORCE_CHANNEL!r}: channel {FORCE_CHANNEL!r} has a gap at t = "
                         f"{float(measurements.t[first]):.6g} s (sample {first}; {int(bad.sum())} missing in all); "
                         "the input is not interpolated across gaps: fill the channel or use input='drive'")
    return np.asarray(measurements.t, dtype=float), values


def measured_force_drive(t, force, *, reference, upsampling: int = 1) -> Drive:
    """A force drive whose command is the measured force ``force`` [N] at ``t`` [s] (even grid,
    no gaps), held after the last sample; ``reference``: the record's reference motion
    (`twin.drive.Drive`). ``upsampling`` 1: linear between the samples; n > 1: the not-a-knot
    cubic spline through them, on a grid n times finer (the drive stays piecewise linear, on
    that grid). Why: the chord of a smooth force misses it by ~ F'' h^2 / 12 on average over a
    sample, (2 pi f h)^2 / 12 of a component at f: 4 % at the oil column's 11 Hz at h = 10 ms;
    measured on the twin (a smooth stroke, its force sampled at 100 Hz, the model driven by it
    on the true soil): Q1'' 3.0 % RMS off linearly, 0.23 % with the spline x 4."""
    t = np.array(t, dtype=float)
    command = np.array(force, dtype=float)
    if t.ndim != 1 or t.shape != command.shape or t.size < 2:
        raise ValueError(f"measured_force_drive: t {t.shape} and force {command.shape} must be equal 1-d, >= 2 samples")
    if not np.all(np.isfinite(command)):
        first = int(np.argmax(~np.isfinite(command)))
        raise ValueError(f"measured_force_drive: channel {FORCE_CHANNEL!r} has a gap at t = {t[first]:.6g} s")
    steps = np.diff(t)
    if not np.allclose(steps, steps[0], rtol=1e-6, atol=0.0) or not steps[0] > 0:
        raise ValueError("measured_force_drive: the force's samples must be evenly spaced")
    if int(upsampling) > 1:
        from scipy.interpolate import CubicSpline

        fine = np.linspace(t[0], t[-1], (t.size - 1) * int(upsampling) + 1)
        command = CubicSpline(t, command)(fine)
        t = fine
    t.flags.writeable = False
    command.flags.writeable = False
    return Drive("force", t, command, float(command[-1]), reference)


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
        vertical = vertical_elements(elements)
        k = elements.coefficient
        x = elements.position[:, 0]
        shape = np.where(vertical, x / max(np.abs(x[vertical]).max(), 1e-300), 0.0) if vertical.any() else 0 * x
        H, V0, V1 = (linear_sums(elements, w) for w in ((~vertical).astype(float), vertical.astype(float),
                                                         vertical * shape))
        total, first = float(k[vertical].sum()), float((k * vertical * shape).sum())
        return H, V0, V1, total, first

    @staticmethod
    def _coefficients(basis, h, v, tilt):
        """The basis sets' coefficients (N x 3): ``h``, ``v g(t)``, ``v g(t) t``."""
        _, _, _, total, first = basis
        g = total / (total + tilt * first) if total > 0 else np.ones_like(v)
        return np.column_stack([h, v * g, v * g * tilt])

    def spring_coefficients(self, values: np.ndarray) -> np.ndarray:
        """The spring basis sets' coefficients (N x 3) for ``values`` (N x 6) in `_SOIL` order."""
        return self._coefficients(self._springs, values[:, 0], values[:, 1], values[:, 4])

    def sums(self, values: np.ndarray):
        """(spring sums, dashpot sums), each (N x 10), for ``values`` (N x 6) in `_SOIL` order."""
        dashpots = self._coefficients(self._dashpots, values[:, 2], values[:, 3], values[:, 5])
        return (self.spring_coefficients(values) @ np.array(self._springs[:3]),
                dashpots @ np.array(self._dashpots[:3]))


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
    input : "drive" (default) or "actuator_force"
        What drives the model. "drive": the command of the record's ``drive``. "actuator_force":
        the measured total force on the table along the slide, ``force`` = (t, values) [s, N] on
        an even grid without gaps (the channel ``actuator_force`` of `twin.Result.channels`, oil
        column included): the model then runs without its oil column (k4 = d4 = 0, the oil column
        is inside the measured force) under a force drive whose command is that force, linear
        between its samples or (``force_upsampling`` > 1, the default) the cubic spline through
        them, `measured_force_drive`. The compiled kernel's command table is fixed
        when the filter is made, so the force history is given up front (online use: make the
        filter over the horizon known). ``noise["actuator_force"]`` (SI), when given, is the
        force's noise, taken as process noise (`input_noise_covariance`); the force is then an
        input, not a channel of `update`. ``record`` still gives the reference motion (the
        filter's scaling of the slide, `twin.Result`'s reference channels).
    """

    def __init__(self, facility, parameters, *, drive: str = "stroke", record=None, noise=None,
                 process_noise=None, disturbance=None, rtol: float = 1e-6, scale: float = 1.0,
                 t0: float | None = None, input: str = "drive", force=None, force_upsampling: int = FORCE_UPSAMPLING):
        if record is None:
            raise ValueError("Estimator: record is needed (the drive's input is the record's stroke or force)")
        if drive not in ("stroke", "force"):
            raise ValueError(f"Estimator: drive = {drive!r}: the estimator runs the open-loop drives 'stroke' or 'force'")
        if input not in INPUTS:
            raise ValueError(f"Estimator: input = {input!r}: expected one of {INPUTS}")
        if input == "actuator_force" and force is None:
            raise ValueError("Estimator: input = 'actuator_force' needs force = (t, values), the measured "
                             "actuator_force history [s, N]")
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
        self.input = input
        # the static equilibrium is the nominal facility's, oil column included, for either input:
        # at rest the measured force is the static force -k4 Q4_eq (the record's command is 0 at
        # t = 0), the force the oil column holds the table with, so Q_eq is also where the model
        # without oil column rests under that force (it has no static stiffness along the slide
        # of its own; Q4 is held there, below)
        self.q_eq = static_equilibrium(facility)
        if input == "actuator_force":
            self.model = facility.modified(oil_column_stiffness=0.0, oil_column_damping=0.0,
                                           note="estimation: driven by the measured actuator force (oil column inside it)")
            reference = make_drive(facility, record, "force", scale=scale).reference
            force_t = np.asarray(force[0], dtype=float)
            self.force_dt = float(force_t[1] - force_t[0])
            self.drive = measured_force_drive(force_t, force[1], reference=reference, upsampling=force_upsampling)
            kind = "force"
        else:
            self.model = facility
            self.drive = make_drive(facility, record, drive, scale=scale)
            kind = drive
        self.kernel = CompiledKernel(self.model, self.drive, self.q_eq)
        self._k = self.kernel._kernel
        self.layout = StateLayout.of(self.model, kind)
        nv = self.nv = facility.model.nv
        self.rtol = float(rtol)
        self.atol = self.rtol * self.layout.default_atol_scale()
        self.soil = SoilMap(facility)
        self._index = [_SOIL.index(n) for n in self.names]
        self._base = np.array([_DEFAULT.get(n, 1.0) for n in _SOIL])
        t_start = float(self.drive.t[0] if t0 is None else t0)
        if input == "actuator_force":
            # each parameter point's equilibrium with Q4 held at the nominal Q4_eq (offset 0): on
            # the nominal facility (its oil column in place, a zero command) the rows Q1..Q3 at
            # dQ4 = 0 are those of the force-driven model under the static force, since the oil
            # column's force -k4 (Q4_eq + dQ4) is then exactly it; the slide's own row is left out
            # (without oil column the slide has no static stiffness: a table held by a force on a
            # reaction mass the soil tilts otherwise is a genuine, slow drift of the model, which
            # the measured force's static part, the true facility's, balances at the true soil)
            still = Drive("force", np.array([t_start, t_start + 1.0]), np.zeros(2), 0.0, reference)
            self._nominal_kernel = CompiledKernel(facility, still, self.q_eq)._kernel
            self.equilibrium_map = EquilibriumMap(self._nominal_kernel, self.soil, nv, self.layout.size, t_start,
                                                  held=(SLIDE_INDEX,))
        else:
            self.equilibrium_map = EquilibriumMap(self._k, self.soil, nv, self.layout.size, t_start)
        self.p = len(self.names)
        # disturbance states: an unknown generalised acceleration on a coordinate (model error
        # as a force the model lacks), random walks of the intensities given [unit/s^2/sqrt(s)]
        coordinate_names = [n for n, _ in coordinates(facility)]
        disturbance = dict(disturbance or {})
        bad = [k for k in disturbance if k not in coordinate_names]
        if bad:
            raise ValueError(f"Estimator: disturbance on {bad}: expected coordinates {coordinate_names}")
        self.disturbed = [coordinate_names.index(k) for k in disturbance]
        self.nd = len(self.disturbed)
        self.n = 2 * nv + self.p + self.nd
        self._th = slice(2 * nv, 2 * nv + self.p)
        self._d = slice(2 * nv + self.p, self.n)
        # scaling of the filter's coordinates (conditioning only): reaction mass ~0.1 mm, 10 urad,
        # the slide the reference stroke's RMS, rates x 2 pi 5 Hz, parameters 1
        stroke = max(float(np.sqrt(np.mean(self.drive.reference.disp ** 2))), 1e-3)
        position = np.full(nv, 1e-4)
        position[2] = 1e-5
        position[SLIDE_INDEX] = stroke
        acc_scale = np.where(np.arange(nv) == 2, 1e-4, 1e-3)[self.disturbed]
        self.D = np.concatenate([position, 2 * math.pi * 5 * position, np.ones(self.p), acc_scale])
        self.t = t_start
        self.mean = np.zeros(self.n)
        self.mean[self._th] = start
        sigma0 = np.concatenate([1e-3 * position, 1e-3 * 2 * math.pi * 5 * position, np.array(prior), 1e-2 * acc_scale])
        self.cov = np.diag((sigma0 / self.D) ** 2)
        self.noise = dict(noise or {})
        self._process = self._process_density(process_noise or {})
        self._process[self._d] = np.array([float(v) for v in disturbance.values()]) ** 2
        # white accelerations' covariance density on Q (nv x nv): the coordinates' own (diagonal)
        # plus the measured force's noise when it is the input
        self.acceleration_density = np.diag(self._process[nv:2 * nv])
        if input == "actuator_force" and "actuator_force" in self.noise:
            force_noise = float(self.noise["actuator_force"])
            self.acceleration_density = self.acceleration_density + self.input_noise_covariance(force_noise)
        self._q_cache = {}
        self._plans = {}
        self.sensors = {name: tuple(map(float, s.position)) for name, s in facility.sensors.items()}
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

    def input_noise_covariance(self, sigma: float) -> np.ndarray:
        """The white-acceleration density on Q (nv x nv) [unit^2/s^3] of a white noise of
        standard deviation ``sigma`` [N] on each sample of the measured force.

        The force acts on Q4 alone (the slide is the relative coordinate: F on the table, -F on
        the reaction mass), so an error dF accelerates Q by b dF, b = M^-1 e4 (`Dynamics` at the
        equilibrium: the slide and, through the reaction, Q1..Q3). Between samples the command is
        linear in two independent errors; the velocity error it leaves over a long run is that of
        a white acceleration of density h sigma^2 b b^T (h the force's sample interval: the sum of
        h (e_k + e_k+1) / 2 over N samples has variance N h^2 sigma^2). That is the estimator's
        model of process noise (white accelerations over each sample, `_process_covariance`),
        exact at low frequencies; the approximation: the per-sample error is in fact correlated
        over two neighbouring intervals and its one-interval variance is half the model's, and b is
        frozen at the equilibrium (the rotation of ~1e-5 rad changes it by as little)."""
        dyn = Dynamics(self.model)
        q, qd = self.q_eq.tolist(), [0.0] * self.nv
        b = np.array(dyn.accelerations(q, qd, 1.0)) - np.array(dyn.accelerations(q, qd, 0.0))
        return self.force_dt * sigma ** 2 * np.outer(b, b)

    def process_covariance(self, dt: float) -> np.ndarray:
        key = round(dt, 12)
        if key not in self._q_cache:
            self._q_cache[key] = self._process_covariance(dt)
        return self._q_cache[key]

    def _process_covariance(self, dt: float) -> np.ndarray:
        """The process noise over ``dt`` [s] in the filter's scaled coordinates: white acceleration
        on each coordinate (dt^3/3, dt^2/2, dt), random walks on the parameters."""
        nv, Q = self.nv, np.zeros((self.n, self.n))
        a = self.acceleration_density
        Q[:nv, :nv] = a * dt ** 3 / 3
        Q[:nv, nv:2 * nv] = Q[nv:2 * nv, :nv] = a * dt ** 2 / 2
        Q[nv:2 * nv, nv:2 * nv] = a * dt
        j = np.arange(2 * nv, self.n)
        Q[j, j] = self._process[j] * dt
        return Q / np.outer(self.D, self.D)

    def _split(self, X):
        """Filter points (N x n, unscaled) -> (kernel states, spring and dashpot sums, equilibrium offsets)."""
        nv = self.nv
        theta = np.maximum(X[:, self._th], self._clip)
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
        if self.nd:  # a constant disturbing acceleration over the interval
            h = t - self.t
            d = Y[:, self._d]
            Y[:, self.disturbed] += 0.5 * h * h * d
            Y[:, [self.nv + i for i in self.disturbed]] += h * d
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
        if self.nd:
            qdd[:, self.disturbed] += X[:, self._d]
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
            elif name == "actuator_force" and self.input == "actuator_force":
                raise ValueError("Estimator: channel 'actuator_force' is the filter's input (input='actuator_force'), "
                                 "not a measurement of its update")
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
        out = np.empty((q.shape[0], len(names)))
        points = {}  # the kinematics of each point once (twin.sensors.point_kinematics)

        def kinematics(where):
            if where not in points:
                if where == "table":  # the table's point, as twin.Result.of_run: p = (Q4 + a, b)
                    zero = np.zeros(q.shape[0])
                    slide = np.column_stack([q[:, SLIDE_INDEX], zero])
                    points[where] = point_kinematics(q, qd, qdd, slide + self.table_point,
                                                     np.column_stack([qd[:, SLIDE_INDEX], zero]),
                                                     np.column_stack([qdd[:, SLIDE_INDEX], zero]))
                else:
                    points[where] = point_kinematics(q, qd, qdd, where)
            return points[where]

        for j, (kind, where) in enumerate(self.channel_plan(names)):
            if kind in ("acc_x", "acc_y", "vel_x", "vel_y"):
                _, velocity, acceleration = kinematics(where)
                v = (acceleration if kind.startswith("acc") else velocity)[:, 0 if kind.endswith("x") else 1]
            elif kind == "q":
                v = X[:, where]  # about the equilibrium, as Result.channels
            elif kind == "qd":
                v = qd[:, where]
            elif kind == "qdd":
                v = qdd[:, where]
            elif kind == "actuator_force":
                f = self.model
                v = slide_force(self.drive.command_at(float(t)), q[:, SLIDE_INDEX], qd[:, SLIDE_INDEX],
                                f.oil_column_stiffness, f.oil_column_damping)
            else:  # table_acc_x, table_acc_y
                v = kinematics("table")[2][:, 0 if kind == "table_acc_x" else 1]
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
            self.records.append((t, (), np.zeros(0), math.nan, np.zeros(0), np.zeros(0)))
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
        gain = scipy.linalg.cho_solve((L, True), Cxz.T).T  # S's factor, once
        self.mean = self.mean + gain @ nu
        cov = self.cov - gain @ S @ gain.T
        self.cov = 0.5 * (cov + cov.T)
        white = np.linalg.solve(L, nu)
        nis = float(white @ white)
        normalised = nu / np.sqrt(np.diag(S))
        self.records.append((t, tuple(names), normalised, nis, nu, np.diag(S) - r))
        return dict(zip(names, normalised.tolist()))

    # --- what it says -------------------------------------------------------------------------
    @property
    def parameters(self) -> dict:
        return dict(zip(self.names, (self.mean[self._th] * self.D[self._th]).tolist()))

    @property
    def standard_errors(self) -> dict:
        j = self._th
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


@dataclass(frozen=True, eq=False)
class Estimate:
    """What `estimate` found.

    parameters, standard_errors : name -> value (the names of `twin.calibrate`); at the end of
    the file (the smoother's are those of its start, equal for random walks this slow).
    t : (n,) [s]; q, qd : (n x nv) estimated Q (absolute, from the unloaded reference, as
    `twin.Result.q`) and Q'; sigma_q, sigma_qd : their standard deviations; theta, sigma_theta :
    (n x p) the parameters' trajectories and standard deviations; innovations : channel -> (n,)
    normalised innovations (NaN where a sample was missing); nis : (n,) normalised innovation
    squared; nis_dof : (n,) its degrees of freedom; noise : the measurement noise used; facility :
    `soil_variant` of the nominal facility with the estimated parameters; result : a `twin.Result`
    of the estimated states; smoothed : whether the states are the smoother's; stats : timings.
    """

    names: tuple
    parameters: dict
    standard_errors: dict
    sigma_q: np.ndarray = field(repr=False)
    sigma_qd: np.ndarray = field(repr=False)
    theta: np.ndarray = field(repr=False)
    sigma_theta: np.ndarray = field(repr=False)
    innovations: dict = field(repr=False)
    nis: np.ndarray = field(repr=False)
    nis_dof: np.ndarray = field(repr=False)
    noise: dict = field(repr=False)
    process_noise: dict = field(repr=False)
    result: Result = field(repr=False)
    smoothed: bool = True
    stats: dict = field(default_factory=dict)

    @property
    def t(self) -> np.ndarray:
        """The measurements' times [s] (`result`'s)."""
        return self.result.t

    @property
    def q(self) -> np.ndarray:
        """The estimated Q (absolute, as `twin.Result.q`; `result`'s)."""
        return self.result.q

    @property
    def qd(self) -> np.ndarray:
        """The estimated Q' (`result`'s)."""
        return self.result.qd

    @property
    def facility(self):
        """`soil_variant` of the nominal facility with the estimated parameters (`result`'s)."""
        return self.result.facility

    @property
    def nis_mean(self) -> float:
        """Mean NIS per degree of freedom (1 for a consistent filter)."""
        ok = self.nis_dof > 0
        return float(self.nis[ok].sum() / self.nis_dof[ok].sum())

    def innovation_whiteness(self, lags: int = 5) -> dict:
        """channel -> (variance, autocorrelations at lags 1..lags) of its normalised innovations
        (1 and zeros when white with unit variance)."""
        out = {}
        for name, v in self.innovations.items():
            v = v[np.isfinite(v)]
            v0 = v - v.mean()
            var = float(v0 @ v0 / v0.size)
            out[name] = (float(np.mean(v * v)), [float(v0[:-k] @ v0[k:] / (v0.size * var)) for k in range(1, lags + 1)])
        return out

    def nees(self, truth: Result, *, coordinates=(0, 1, 2, 3)) -> float:
        """Mean normalised estimation error squared per degree of freedom of the coordinates
        ``coordinates`` (dynamic Q and Q' about the equilibria) against a ``truth`` run (1 for a
        consistent filter; diagonal: the states' own variances)."""
        idx = list(coordinates)
        dq_true = np.column_stack([np.interp(self.t, truth.t, (truth.q - truth.equilibrium)[:, i]) for i in idx])
        dqd_true = np.column_stack([np.interp(self.t, truth.t, truth.qd[:, i]) for i in idx])
        dq = (self.q - self.result.equilibrium)[:, idx]
        e = np.concatenate([(dq - dq_true) / self.sigma_q[:, idx], (self.qd[:, idx] - dqd_true) / self.sigma_qd[:, idx]], axis=1)
        return float(np.mean(e * e))

    def format(self) -> str:
        lines = [f"{'parameter':<24}{'estimate':>12}{'std error':>12}"]
        for n in self.names:
            lines.append(f"{n:<24}{self.parameters[n]:>12.5g}{self.standard_errors[n]:>12.3g}")
        lines.append(f"NIS per degree of freedom {self.nis_mean:.3f} ({int(self.nis_dof.sum())} dof); "
                     f"{'smoothed' if self.smoothed else 'filtered'} states; {self.stats.get('wall_time_s', 0):.2f} s")
        for name, (var, acf) in self.innovation_whiteness(3).items():
            lines.append(f"  {name:<18} innovation variance {var:.3f}, autocorrelation {', '.join(f'{a:+.3f}' for a in acf)}")
        return "\n".join(lines)


def estimate(facility, record, measurements: Measurements, parameters=("horizontal_stiffness", "vertical_stiffness",
             "horizontal_damping", "vertical_damping"), drive: str = "stroke", *, noise=None, process_noise=None,
             channels=None, smoother: bool = True, rtol: float = 1e-6, scale: float = 1.0,
             tune: bool = True, disturbance=None, rematch_noise: bool = False, input: str = "drive",
             force_upsampling: int = FORCE_UPSAMPLING) -> Estimate:
    """Run the `Estimator` over ``measurements`` and (``smoother``) the Rauch-Tung-Striebel
    smoother back over it.

    Parameters
    ----------
    facility : the nominal Facility; record : the Record the facility was driven with (its
    samples start with the measurements'); measurements : `twin.Measurements` (`read_measurements`).
    parameters : names (or a mapping name -> start, or (start, prior sigma)), `ESTIMATED_PARAMETERS`.
    drive : "stroke" or "force" (the record's drive, the filter's input).
    noise : channel -> standard deviation (SI); missing channels: `measurement_noise` of the data.
    process_noise : as `Estimator` (coordinates: white acceleration noise, default 0; parameters:
        random walks, default `PARAMETER_RANDOM_WALK`).
    disturbance : as `Estimator`; default (``tune``): `tune_disturbance` adds disturbance states
        when the innovations show model error, with the intensity that brings the normalised
        innovations' variance to 1.
    rematch_noise : re-estimate the noise not given from the innovations (covariance matching)
        before the tuning; off by default: under model error it takes the model's misfit for
        noise (measured: the dynamic Q3 error 1.7 % -> 8 % on the non-uniform soil).
    channels : the measurement channels to use (default: all the filter can predict).
    input : "drive" (default: the record's ``drive`` drives the model) or "actuator_force" (the
        measurements' ``actuator_force`` channel does, the model without its oil column; see
        `Estimator`): the channel is then the input, not a measurement; its noise is
        ``noise["actuator_force"]`` or estimated from it (`measurement_noise`) and goes in as
        process noise; a gap in it is refused. ``force_upsampling``: as `measured_force_drive`.
    """
    started = time.perf_counter()
    noise = dict(noise or {})
    force = force_input(measurements) if input == "actuator_force" else None
    if input not in INPUTS:
        raise ValueError(f"estimate: input = {input!r}: expected one of {INPUTS}")
    probe = Estimator(facility, parameters, drive=drive, record=record, rtol=rtol, scale=scale,
                      t0=float(measurements.t[0]), input=input, force=force, force_upsampling=force_upsampling)
    usable = []
    for name in (channels or measurements.names):
        try:
            probe.channel_plan([name])
            usable.append(name)
        except ValueError:
            if channels is not None:
                raise
    if not usable:
        raise ValueError(f"estimate: none of the channels {list(measurements.names)} is one the filter predicts")
    data = measurements.select(usable)
    estimated = measurement_noise(data)
    given = set(noise)
    if force is not None:
        given_force = noise.get(FORCE_CHANNEL)
        force_noise = float(given_force if given_force is not None
                            else measurement_noise(measurements.select([FORCE_CHANNEL]))[FORCE_CHANNEL])
    noise = {n: float(noise.get(n, estimated[n])) for n in usable}
    if force is not None:
        noise[FORCE_CHANNEL] = force_noise  # the input's noise (process noise), not a measurement's
    process = dict(process_noise or {})
    tuning = {}
    if tune and disturbance is None:
        disturbance, tuning = tune_disturbance(facility, record, data, parameters, drive=drive, noise=noise,
                                               process_noise=process, rtol=rtol, scale=scale,
                                               rematch=[n for n in usable if n not in given] if rematch_noise else (),
                                               input=input, force=force, force_upsampling=force_upsampling)
    est = Estimator(facility, parameters, drive=drive, record=record, noise=noise, process_noise=process,
                    disturbance=disturbance, rtol=rtol, scale=scale, t0=float(data.t[0]), input=input, force=force,
                    force_upsampling=force_upsampling)
    _run(est, data, usable)
    filtered_at = time.perf_counter()
    X, P = _smooth(est) if smoother else _filtered(est)
    out = _assemble(est, data, usable, X, P, facility, record, smoother, noise, process)
    out.stats.update(wall_time_s=time.perf_counter() - started, filter_s=filtered_at - started,
                     samples=int(data.t.size), tuning=tuning, input=input)
    return out


def _run(est: Estimator, data: Measurements, names):
    columns = np.column_stack([data.channels[n] for n in names])
    for k in range(data.t.size):  # no prediction at the first sample: the filter starts there
        est.update(float(data.t[k]), dict(zip(names, columns[k].tolist())))


def tune_disturbance(facility, record, data: Measurements, parameters, *, drive, noise, process_noise,
                     rtol, scale, window: float = 5.0, adequate: float = 1.3, levels=(3.0, 10.0, 30.0, 100.0),
                     rematch=(), input: str = "drive", force=None, force_upsampling: int = FORCE_UPSAMPLING):
    """Model error, seen in the innovations: over the first ``window`` seconds the filter runs
    without disturbance states; if the mean NIS per degree of freedom stays below ``adequate``
    the model is taken as adequate (None). Otherwise disturbance states (`Estimator`) go on Q1..Q3
    with intensities ``level`` x (the accelerometers' noise, over the sensors' arm for Q3) per
    sqrt(s), the level searched among ``levels`` for a NIS per degree of freedom closest to 1
    (in log). ``rematch``: channels whose noise (in ``noise``, updated in place) is re-estimated
    from the innovations first; ``input``, ``force``: as `Estimator`. Returns (disturbance or
    None, figures)."""
    names = list(data.names)
    keep = data.t <= data.t[0] + window + 1e-9
    short = Measurements(data.t[keep], {n: v[keep] for n, v in data.channels.items()}, data.units)
    acc = [noise[n] for n in names if "_acc_" in n] or [1e-3]
    arm = max([float(np.hypot(*facility.sensors[n.split("_")[0]].position)) for n in names if "_acc_" in n] or [1.0])
    base = {"Q1": float(np.median(acc)), "Q2": float(np.median(acc)), "Q3": float(np.median(acc)) / arm}

    def run(disturbance):
        est = Estimator(facility, parameters, drive=drive, record=record, noise=noise, process_noise=process_noise,
                        disturbance=disturbance, rtol=rtol, scale=scale, t0=float(short.t[0]), input=input,
                        force=force, force_upsampling=force_upsampling)
        est.keep_history = False
        _run(est, short, names)
        return est

    def ratio(disturbance):
        est = run(disturbance)
        nis = np.array([r[3] for r in est.records])
        dof = np.array([len(r[1]) for r in est.records])
        return float(np.nansum(nis) / max(dof.sum(), 1))

    figures = {}
    if rematch:
        # covariance matching (Mehra): a channel's innovation variance is its predicted part plus
        # its noise; the difference-based first guess includes what of the signal is left at the
        # highest frequencies, the innovations do not
        est = run(None)
        matched = {}
        for name in rematch:
            rows = [(r[4][r[1].index(name)], r[5][r[1].index(name)]) for r in est.records if name in r[1]]
            nu, predicted = np.array(rows).T
            matched[name] = math.sqrt(max(float(np.mean(nu * nu) - np.mean(predicted)), 0.01 * noise[name] ** 2))
        figures["noise matched"] = {k: matched[k] / noise[k] for k in matched}
        noise.update(matched)
    figures["none"] = ratio(None)
    if figures["none"] <= adequate:
        return None, {"nis_per_dof": figures, "chosen": None, "base": base}
    # a short search: the middle level, then the side it points to
    order = sorted(levels)
    i = len(order) // 2
    tried = {}
    while 0 <= i < len(order) and order[i] not in tried:
        tried[order[i]] = ratio({k: order[i] * v for k, v in base.items()})
        i += 1 if tried[order[i]] > 1.0 else -1
    chosen = min(tried, key=lambda level: abs(math.log(tried[level])))
    figures.update({f"level {k:g}": v for k, v in tried.items()})
    return {k: chosen * v for k, v in base.items()}, {"nis_per_dof": figures, "chosen": chosen, "base": base}


def _filtered(est: Estimator):
    # history[i] holds the filtered state at t_i (before the prediction to t_{i+1})
    means = [h[1] for h in est.history] + [est.mean]
    covs = [h[2] for h in est.history] + [est.cov]
    return np.array(means), np.array(covs)


def _smooth(est: Estimator):
    """Rauch-Tung-Striebel backwards over the filter's history (the sigma-point form: the gain
    from the prediction's cross-covariance)."""
    n = len(est.history)
    X = np.empty((n + 1, est.n))
    P = np.empty((n + 1, est.n, est.n))
    X[n], P[n] = est.mean, est.cov
    for i in range(n - 1, -1, -1):
        _, m, Pf, mp, Pp, cross = est.history[i][:6]
        G = np.linalg.solve(Pp, cross.T).T
        X[i] = m + G @ (X[i + 1] - mp)
        Pi = Pf + G @ (P[i + 1] - Pp) @ G.T
        P[i] = 0.5 * (Pi + Pi.T)
    return X, P


def _assemble(est, data, names, Xs, Ps, facility, record, smoothed, noise, process) -> Estimate:
    nv, D = est.nv, est.D
    X = Xs * D
    sd = np.sqrt(np.clip(np.einsum("kii->ki", Ps), 0.0, None)) * D
    z, K, C, offsets = est._split(X)
    t = data.t
    qdd = np.empty((t.size, nv))
    for k in range(t.size):
        qdd[k] = est._k.rhs_batch(float(t[k]), z[k:k + 1], K[k:k + 1], C[k:k + 1])[0, nv:2 * nv]
    theta = X[:, est._th]
    for j, i in enumerate(est.disturbed):
        qdd[:, i] += X[:, est._d][:, j]
    final = dict(zip(est.names, theta[-1].tolist()))
    errors = dict(zip(est.names, sd[-1, est._th].tolist()))
    if smoothed:
        final = dict(zip(est.names, theta[0].tolist()))
        errors = dict(zip(est.names, sd[0, est._th].tolist()))
    values = np.tile(est._base, (1, 1))
    values[0, est._index] = np.maximum(np.array([final[n] for n in est.names]), est._clip)
    equilibrium = est.q_eq + est.equilibrium_map.offsets(values, est._base)[0]
    # absolute Q: the dynamic part (the filter's deviation from each point's own equilibrium) on
    # the equilibrium of the estimated parameters, so that Result.channels' Q1..Q4 are the
    # filter's own dynamic estimates
    q = equilibrium + X[:, :nv]
    qd = z[:, nv:2 * nv]
    variant = soil_variant(facility, {n: v for n, v in zip(est.names, values[0, est._index].tolist())})
    f = est.model  # the oil column is inside the command when the measured force is the input
    command = np.array([est.drive.command_at(tk) for tk in t.tolist()])
    force = slide_force(command, q[:, SLIDE_INDEX], qd[:, SLIDE_INDEX], f.oil_column_stiffness, f.oil_column_damping)
    result = Result.of_run(variant, record, est.drive, scale=1.0, t=t, q=q, qd=qd, qdd=qdd, actuator_force=force,
                           equilibrium=equilibrium, internal=np.zeros((t.size, 0)), energy=np.zeros((t.size, 9)),
                           mechanical=np.zeros((t.size, 2)),
                           stats={"rtol": est.rtol, "kernel": "compiled", "estimated": True})
    innovations = {n: np.full(t.size, np.nan) for n in names}
    nis = np.full(t.size, np.nan)
    dof = np.zeros(t.size, dtype=int)
    for k, (_, used, normalised, value, *_) in enumerate(est.records):
        for n, v in zip(used, normalised):
            innovations[n][k] = v
        nis[k], dof[k] = value, len(used)
    return Estimate(names=est.names, parameters=final, standard_errors=errors, sigma_q=sd[:, :nv], sigma_qd=sd[:, nv:2 * nv], theta=theta, sigma_theta=sd[:, est._th],
                    innovations=innovations, nis=np.nan_to_num(nis), nis_dof=dof, noise=dict(noise),
                    process_noise=dict(process), result=result, smoothed=smoothed, stats={})
