"""The estimator's filter: a cubature (sigma-point) Kalman filter of a facility's state and soil
parameters, `Estimator`, with its per-step records (`Step`, `Update`) named."""
from __future__ import annotations

import math
from typing import Mapping, NamedTuple

import numpy as np

from ..channels import channels as channel_registry, name_list
from ..dynamics.equilibrium import static_equilibrium
from ..drive import DEFAULT_DRIVE, Drive, linear_pieces, make_drive, slide_force
from ..dynamics import SLIDE_INDEX, TABLE_JOINT, Dynamics
from ..kernels import CompiledKernel, MAX_STEPS_PER_SAMPLE, StateLayout
from ..kernels.compiled import load
from ..measurements import Measurements
from ..coordinates import coordinates, held_coordinates
from ..force_elements.soil_parameters import check_soil_parameters, soil_variant
from ..specimens import with_payload_mass
from ..sensors import point_kinematics, riding_point_kinematics
from .force_input import FORCE_CHANNEL, FORCE_UPSAMPLING, INPUTS, measured_force_drive
from .maps import ESTIMATED_PARAMETERS, PAYLOAD_MASS, SOIL_ORDER, SOIL_START, EquilibriumMap, PayloadMap, SoilMap

__all__ = ["PARAMETER_RANDOM_WALK", "PRIOR_SIGMA", "ChannelPlan", "Estimator", "SigmaStates", "Step", "Update",
           "record_span"]

# prior standard deviation of a parameter: a factor within about +-50 %, a tilt within +-0.6; the
# payload's mass: 30 % of the nominal (`PRIOR_SIGMA[PAYLOAD_MASS]` x facility.payload.mass)
PRIOR_SIGMA = {**{n: (0.3 if "tilt" in n else 0.25) for n in SOIL_ORDER}, PAYLOAD_MASS: 0.3}
# default random-walk intensities [1/sqrt(s)] of the parameters: drift of ~0.2 % over 30 s (the
# payload's mass: relative to the nominal, [kg/sqrt(s)] per kg)
PARAMETER_RANDOM_WALK = 3e-4
# where the sigma points' parameters are clipped (the soil's factors and the mass positive, a
# tilt short of turning an edge element's coefficient negative); the mass's relative to the nominal
PARAMETER_BOUNDS = {**{n: ((-0.95, 0.95) if "tilt" in n else (1e-3, math.inf)) for n in SOIL_ORDER},
                    PAYLOAD_MASS: (1e-3, math.inf)}


def record_span(record) -> tuple[float, float]:
    """The times [s] of a record's first and last samples."""
    return float(record.t[0]), float(record.t[0] + record.duration)


class Step(NamedTuple):
    """One prediction, from ``t`` [s]: the filtered ``mean`` and ``cov`` there, the ``predicted_mean``
    and ``predicted_cov`` at the next sample and the ``cross`` covariance between them (scaled
    coordinates; what the smoother needs)."""

    t: float
    mean: np.ndarray
    cov: np.ndarray
    predicted_mean: np.ndarray
    predicted_cov: np.ndarray
    cross: np.ndarray


class Update(NamedTuple):
    """One correction at ``t`` [s]: the ``channels`` used, their ``normalised`` innovations, the
    ``nis`` (normalised innovation squared, NaN without channels), the raw ``innovation`` (SI) and
    the ``predicted_variance`` of each channel's prediction (the innovation variance less the noise)."""

    t: float
    channels: tuple
    normalised: np.ndarray
    nis: float
    innovation: np.ndarray
    predicted_variance: np.ndarray


class SigmaStates(NamedTuple):
    """Filter points mapped to the kernel: its ``states`` (N x size), the soil's ``springs`` and
    ``dashpots`` sums (N x 10 each), the points' equilibrium ``offsets`` (N x nv) and the table
    body's ``inertias`` (N x 10, `PayloadMap`; None when the payload's mass is not estimated)."""

    states: np.ndarray
    springs: np.ndarray
    dashpots: np.ndarray
    offsets: np.ndarray
    inertias: np.ndarray | None = None


class ChannelPlan(NamedTuple):
    """How the filter predicts a channel: ``kind`` ("q", "qd", "qdd", "velocity", "acceleration",
    "actuator_force"), ``where`` (a coordinate's index, a sensor's point (x, y) [m], "table", or
    None) and ``axis`` (0 world x, 1 world y; None)."""

    kind: str
    where: object
    axis: int | None = None


class Estimator:
    """A cubature (sigma-point) Kalman filter of ``facility``'s state and soil ``parameters``.

    Parameters
    ----------
    facility : Facility
        The nominal model (closed-form linear soil; no Bouc-Wen elements).
    parameters : sequence of names, or mapping name -> start value, or name -> (start, prior sigma)
        Some of `ESTIMATED_PARAMETERS`; a factor starts at 1, a tilt at 0, by default;
        ``payload_mass`` [kg] (the rigid payload's mass, `twin.specimens.with_payload_mass`) at
        ``facility.payload.mass``, its prior sigma 30 % of it.
    drive : "stroke", "force" or "servo"
        The drive of ``record`` (its command is the filter's input). "servo" only with
        ``input="actuator_force"``: the servo's hydraulics are then inside the measured force
        and the model runs force-driven without oil column; the servo loop itself is not in
        the filter's state (refused otherwise).
    record : Record
        The record the facility is driven with.
    noise : mapping channel -> standard deviation (SI)
        Measurement noise of each channel the updates will bring.
    process_noise : mapping, optional
        ``"Q1".."Q4"`` (and further coordinates): white acceleration noise density [unit/s^2/sqrt(Hz)]
        on that coordinate (model error as a random force); a parameter name: its random walk
        [1/sqrt(s); payload_mass kg/sqrt(s)] (default `PARAMETER_RANDOM_WALK`, x the nominal mass
        for payload_mass). Coordinates default to 0.
    rtol : tolerance of the kernel's Dormand-Prince [-].
    input : "drive" (default) or "actuator_force"
        What drives the model. "drive": the command of the record's ``drive``. "actuator_force":
        the measured total force on the table along the slide, ``force`` = (t, values) [s, N] on
        an even grid without gaps (the channel ``actuator_force`` of `twin.Result.channels`, oil
        column included): the model then runs without its oil column (k4 = d4 = 0, the oil column
        is inside the measured force) under a force drive whose command is that force, linear
        between its samples or (``force_upsampling`` > 1, the default) the cubic spline through
        them, `measured_force_drive`. ``force=None``: streamed, causal — each `update` brings the
        force at its ``t`` in ``values["actuator_force"]``, and the prediction to it runs on the
        line between the force at the filter's time and that sample (the numbers of the history
        given with ``force_upsampling=1``; a missing force holds the last one, counted in
        ``force_gaps``). ``noise["actuator_force"]`` (SI), when given, is the
        force's noise, taken as process noise (`input_noise_covariance`); the force is then an
        input, not a measurement. ``record`` still gives the reference motion (the
        filter's scaling of the slide, `twin.Result`'s reference channels).
    """

    def __init__(self, facility, parameters, *, drive: str = DEFAULT_DRIVE, record=None, noise=None,
                 process_noise=None, disturbance=None, rtol: float = 1e-6, scale: float = 1.0,
                 t0: float | None = None, input: str = "drive", force=None, force_upsampling: int = FORCE_UPSAMPLING):
        if record is None:
            raise ValueError("Estimator: record is needed (the drive's input is the record's stroke or force)")
        if input not in INPUTS:
            raise ValueError(f"Estimator: input = {input!r}: expected one of {INPUTS}")
        if drive == "servo" and input != "actuator_force":
            raise ValueError("Estimator: drive = 'servo' needs input = 'actuator_force' (the measured force, the "
                             "servo's hydraulics inside it, drives the model); the servo loop itself in the filter's "
                             "state is not supported")
        if drive not in ("stroke", "force", "servo"):
            raise ValueError(f"Estimator: drive = {drive!r}: expected 'stroke', 'force' or 'servo' (with "
                             "input = 'actuator_force')")
        module, reason = load()
        if module is None:
            raise RuntimeError(f"Estimator: the compiled kernel is needed ({reason})")
        if facility.resolved_elements.n_internal:
            raise ValueError("Estimator: facilities with Bouc-Wen elements (internal states) are not supported")
        if isinstance(parameters, str):
            parameters = name_list(parameters)
        spec = dict(parameters) if isinstance(parameters, Mapping) else {n: None for n in parameters}
        unknown = [n for n in spec if n not in ESTIMATED_PARAMETERS]
        if unknown:
            raise ValueError(f"Estimator: parameter(s) {unknown} cannot be estimated; expected some of "
                             f"{list(ESTIMATED_PARAMETERS)} (names of twin.analysis.calibration.soil_variant)")
        check_soil_parameters(facility, spec, "Estimator")
        self.names = tuple(spec)
        self.payload = PayloadMap(facility) if PAYLOAD_MASS in spec else None
        # a parameter's unit in the filter's coordinates: 1, the nominal mass for payload_mass
        self._unit = np.array([self.payload.nominal if n == PAYLOAD_MASS else 1.0 for n in self.names])
        start, prior = [], []
        for n, unit in zip(spec, self._unit):
            v = spec[n]
            s0, p0 = SOIL_START.get(n, unit), PRIOR_SIGMA[n] * unit
            if isinstance(v, (tuple, list)):
                s0, p0 = float(v[0]), float(v[1])
            elif v is not None:
                s0 = float(v)
            start.append(s0)
            prior.append(p0)
        self.facility = facility
        self.record = record
        self.input = input
        self.streamed = input == "actuator_force" and force is None
        self.force_gaps = 0
        self._force = None  # streamed: the force [N] at the filter's time
        self._forces = []  # streamed: (t [s], force [N]) taken without measurements since, `take_force`
        self._last_interval = 0.0  # of the last prediction [s]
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
            if force is None:  # streamed: each prediction's segment is set from the samples (`_set_force`)
                first = record_span(record)[0] if t0 is None else float(t0)
                self.force_dt = None
                self.drive_input = Drive("force", np.array([first, first + 1.0]), np.zeros(2), 0.0, reference)
            else:
                force_t = np.asarray(force[0], dtype=float)
                self.force_dt = float(force_t[1] - force_t[0])
                self.drive_input = measured_force_drive(force_t, force[1], reference=reference,
                                                        upsampling=force_upsampling)
            kind = "force"
        else:
            self.model = facility
            self.drive_input = make_drive(facility, record, drive, scale=scale)
            kind = drive
        self.kernel = CompiledKernel(self.model, self.drive_input, self.q_eq)
        self._k = self.kernel._kernel
        self.layout = StateLayout.of(self.model, kind)
        nv = self.nv = facility.model.nv
        self.rtol = float(rtol)
        self.atol = self.rtol * self.layout.default_atol_scale()
        self.soil = SoilMap(facility)
        self._soil_columns = [j for j, n in enumerate(self.names) if n != PAYLOAD_MASS]
        self._index = [SOIL_ORDER.index(self.names[j]) for j in self._soil_columns]
        self._mass_column = self.names.index(PAYLOAD_MASS) if self.payload else None
        self._base = np.array([SOIL_START.get(n, 1.0) for n in SOIL_ORDER])
        t_start = float(self.drive_input.t[0] if t0 is None else t0)
        first, last = record_span(record)
        if not first <= t_start <= last:
            raise ValueError(f"Estimator: t0 = {t_start:g} s is outside the record's span {first:.1f}-{last:.1f} s "
                             "(the filter starts within the record that drives the model)")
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
                                                  held=(*held_coordinates(facility), SLIDE_INDEX), payload=self.payload,
                                                  q_eq=self.q_eq, fixed=held_coordinates(facility))
        else:
            self.equilibrium_map = EquilibriumMap(self._k, self.soil, nv, self.layout.size, t_start,
                                                  held=held_coordinates(facility), payload=self.payload, q_eq=self.q_eq,
                                                  fixed=held_coordinates(facility))
        self.p = len(self.names)
        # disturbance states: an unknown generalised acceleration on a coordinate (model error
        # as a force the model lacks), random walks of the intensities given [unit/s^2/sqrt(s)]
        coordinate_names = [n for n, _ in coordinates(facility)]
        disturbance = dict(disturbance or {})
        bad = [k for k in disturbance if k not in coordinate_names]
        if bad:
            raise ValueError(f"Estimator: disturbance on {bad}: expected coordinates {coordinate_names}")
        self.disturbed = [coordinate_names.index(k) for k in disturbance]
        held = [coordinate_names[i] for i in self.disturbed if i in held_coordinates(facility)]
        if held:
            raise ValueError(f"Estimator: disturbance on {held}: the rigid foundation holds them at 0")
        self.nd = len(self.disturbed)
        self.n = 2 * nv + self.p + self.nd
        self._th = slice(2 * nv, 2 * nv + self.p)
        self._d = slice(2 * nv + self.p, self.n)
        # scaling of the filter's coordinates (conditioning only): reaction mass ~0.1 mm, 10 urad,
        # the slide the reference stroke's RMS, rates x 2 pi 5 Hz, parameters 1
        stroke = max(float(np.sqrt(np.mean(self.drive_input.reference.disp ** 2))), 1e-3)
        position = np.full(nv, 1e-4)
        position[2] = 1e-5
        position[SLIDE_INDEX] = stroke
        acc_scale = np.where(np.arange(nv) == 2, 1e-4, 1e-3)[self.disturbed]
        self.D = np.concatenate([position, 2 * math.pi * 5 * position, self._unit, acc_scale])
        self.t = t_start
        self.mean = np.zeros(self.n)
        self.mean[self._th] = np.array(start) / self._unit
        moving = np.ones(nv)
        moving[list(held_coordinates(facility))] = 0.0  # a rigid foundation's Q1..Q3 stay 0, known
        sigma0 = np.concatenate([1e-3 * moving * position, 1e-3 * 2 * math.pi * 5 * moving * position, np.array(prior),
                                 1e-2 * acc_scale])
        self.cov = np.diag((sigma0 / self.D) ** 2)
        self.noise = dict(noise or {})
        self._process = self._process_density(process_noise or {})
        self._process[self._d] = np.array([float(v) for v in disturbance.values()]) ** 2
        # white accelerations' covariance density on Q (nv x nv): the coordinates' own (diagonal)
        # plus the measured force's noise when it is the input
        self.acceleration_density = np.diag(self._process[nv:2 * nv])
        self._force_noise = None
        if input == "actuator_force" and "actuator_force" in self.noise:
            self._force_noise = float(self.noise["actuator_force"])
            if not self.streamed:  # streamed: the sample interval is each prediction's (`_process_covariance`)
                self.acceleration_density = self.acceleration_density + self.input_noise_covariance(self._force_noise)
        self._q_cache = {}
        self._plans = {}
        self.sensors = {name: tuple(map(float, s.position)) for name, s in facility.sensors.items()}
        self.table_point = np.asarray(facility.table_offset, dtype=float)
        self.history: list[Step] = []      # per prediction
        self.records: list[Update] = []    # per update
        self.keep_history = True
        bounds = np.array([PARAMETER_BOUNDS[n] for n in self.names]).reshape(-1, 2) * self._unit[:, None]
        self._low, self._high = bounds[:, 0], bounds[:, 1]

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
            q[2 * self.nv + j] = float(spec.get(name, PARAMETER_RANDOM_WALK * self._unit[j])) ** 2
        return q

    def input_noise_covariance(self, sigma: float, interval: float | None = None) -> np.ndarray:
        """The white-acceleration density on Q (nv x nv) [unit^2/s^3] of a white noise of
        standard deviation ``sigma`` [N] on each sample of the measured force, sampled every
        ``interval`` [s] (default the given history's).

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
        b = self.force_gain
        return (self.force_dt if interval is None else interval) * sigma ** 2 * np.outer(b, b)

    @property
    def force_gain(self) -> np.ndarray:
        """b = M^-1 e4 (nv,): Q'' per newton of the command force, at the nominal equilibrium."""
        if not hasattr(self, "_force_gain"):
            dyn = Dynamics(self.model)
            q, qd = self.q_eq.tolist(), [0.0] * self.nv
            self._force_gain = np.array(dyn.accelerations(q, qd, 1.0)) - np.array(dyn.accelerations(q, qd, 0.0))
        return self._force_gain

    def process_covariance(self, dt: float, force_interval: float | None = None) -> np.ndarray:
        key = (round(dt, 12), None if force_interval is None else round(force_interval, 12))
        if key not in self._q_cache:
            if len(self._q_cache) > 64:  # a stream's uneven intervals: keep the cache small
                self._q_cache.clear()
            self._q_cache[key] = self._process_covariance(dt, force_interval)
        return self._q_cache[key]

    def _process_covariance(self, dt: float, force_interval: float | None = None) -> np.ndarray:
        """The process noise over ``dt`` [s] in the filter's scaled coordinates: white acceleration
        on each coordinate (dt^3/3, dt^2/2, dt), random walks on the parameters; streamed, the
        force's noise as a white acceleration of its samples ``force_interval`` [s] apart (default
        ``dt``: one force sample at its end)."""
        nv, Q = self.nv, np.zeros((self.n, self.n))
        a = self.acceleration_density
        if self.streamed and self._force_noise is not None:
            a = a + self.input_noise_covariance(self._force_noise, dt if force_interval is None else force_interval)
        Q[:nv, :nv] = a * dt ** 3 / 3
        Q[:nv, nv:2 * nv] = Q[nv:2 * nv, :nv] = a * dt ** 2 / 2
        Q[nv:2 * nv, nv:2 * nv] = a * dt
        j = np.arange(2 * nv, self.n)
        Q[j, j] = self._process[j] * dt
        return Q / np.outer(self.D, self.D)

    def parameter_values(self, theta):
        """Parameters (N x p, unscaled, in ``names``' order) -> (the soil's values (N x 6) in
        `SOIL_ORDER`, the payload's masses (N,) [kg] or None), clipped to `PARAMETER_BOUNDS`."""
        theta = np.clip(theta, self._low, self._high)
        values = np.empty((theta.shape[0], self._base.size))
        values[:] = self._base
        values[:, self._index] = theta[:, self._soil_columns]
        return values, (None if self._mass_column is None else theta[:, self._mass_column])

    def facility_of(self, values, mass=None):
        """The nominal facility with the soil's ``values`` (6,) in `SOIL_ORDER` (`soil_variant`)
        and the payload's ``mass`` [kg] (`with_payload_mass`; None: the nominal)."""
        variant = soil_variant(self.facility, {n: float(values[SOIL_ORDER.index(n)]) for n in self.names
                                                if n != PAYLOAD_MASS})
        return variant if mass is None else with_payload_mass(variant, float(mass))

    def _split(self, X) -> SigmaStates:
        """Filter points (N x n, unscaled) -> `SigmaStates`."""
        nv = self.nv
        values, masses = self.parameter_values(X[:, self._th])
        K, C = self.soil.sums(values)
        inertias = None if masses is None else self.payload.inertias(masses)
        offsets = self.equilibrium_map.offsets(values, K=K, masses=masses, inertias=inertias)
        z = np.zeros((X.shape[0], self.layout.size))
        z[:, :2 * nv] = X[:, :2 * nv]
        z[:, :nv] += offsets
        return SigmaStates(z, K, C, offsets, inertias)

    def _sigma(self, mean, cov):
        L = _cholesky(cov)
        spread = math.sqrt(self.n) * L
        return np.concatenate([mean + spread.T, mean - spread.T])  # (2n x n), scaled

    def predict(self, t: float, force: float | None = None):
        """Move the filter from its time to ``t`` [s] (through the record's samples in between);
        ``force``: the streamed measured force at ``t`` [N] (streamed input only)."""
        if not t > self.t:
            raise ValueError(f"Estimator.predict: t = {t!r} s is not after the filter's {self.t!r} s")
        Xi = self._sigma(self.mean, self.cov)
        z, K, C, offsets, inertias = self._split(Xi * self.D)
        if self.streamed:  # piecewise linear through the force samples taken since (`take_force`)
            ends = [(s, f) for s, f in self._forces if self.t < s < t] + [(t, force)]
            self._forces = []
            a = self.t
            for b, f in ends:
                self._set_force(a, b, f)
                z, _ = self._k.propagate_batch(a, b, z, K, C, self.rtol, self.atol, MAX_STEPS_PER_SAMPLE, inertias,
                                               TABLE_JOINT)
                a_last, a = a, b
        else:
            times = self._substeps(self.t, t)
            for a, b in zip(times[:-1], times[1:]):
                z, _ = self._k.propagate_batch(a, b, z, K, C, self.rtol, self.atol, MAX_STEPS_PER_SAMPLE, inertias,
                                               TABLE_JOINT)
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
        lines = len(ends) if self.streamed else 1  # the force's lines (samples) over the interval
        cov = dy.T @ dy / Y.shape[0] + self.process_covariance(t - self.t, (t - self.t) / lines)
        cross = (Xi - self.mean).T @ dy / Y.shape[0]
        if self.keep_history:
            self.history.append(Step(self.t, self.mean, self.cov, mean, cov, cross))
        self._last_interval = t - (a_last if self.streamed else self.t)  # the last force line's
        self.mean, self.cov, self.t = mean, 0.5 * (cov + cov.T), t

    def _take_force(self, force):
        """The streamed force sample: a finite value, or (a gap) None, counted in ``force_gaps``."""
        if force is not None and math.isfinite(force):
            return float(force)
        self.force_gaps += 1
        return None

    def take_force(self, t: float, force: float):
        """A streamed force sample [N] at ``t`` [s] that comes without its measurements (a sample the
        caller does not estimate): the next prediction's force runs through it, so that leaving a
        sample's measurements out does not leave its force out of the model's input."""
        if not self.streamed:
            raise ValueError("Estimator.take_force: only with input = 'actuator_force' streamed")
        if t > (self._forces[-1][0] if self._forces else self.t) and force is not None and math.isfinite(force):
            self._forces.append((float(t), float(force)))

    def _set_force(self, a, b, force):
        """The kernel's command over (``a``, ``b``) [s]: the line from the force at ``a`` to ``force``
        at ``b`` (a missing end holds the other)."""
        end = self._take_force(force)
        start = self._force if self._force is not None else end
        if start is None:
            raise ValueError(f"Estimator.predict: no measured actuator_force yet at t = {b!r} s (streamed input: "
                             "each update brings values['actuator_force'])")
        end = start if end is None else end
        ends = np.array([start, end])
        self._k.set_command(a, b - a, ends, linear_pieces(ends, b - a), end)
        self._force = end

    def _substeps(self, a, b):
        if self.streamed:
            return np.array([a, b])
        t, tiny = self.drive_input.t, 1e-9 * self.drive_dt
        inner = t[np.searchsorted(t, a + tiny, "right"):np.searchsorted(t, b - tiny, "left")]
        return np.concatenate([[a], inner, [b]])

    @property
    def drive_dt(self) -> float:
        return float(self.drive_input.t[1] - self.drive_input.t[0])

    def predicted_channels(self, t: float, X, names, *, force_sensitivity: bool = False):
        """The channels ``names`` (N x m) at ``t`` of the filter points X (N x n, unscaled);
        ``force_sensitivity``: also their change per newton of the command force at ``t`` (m,)
        (through Q'' = ... + b F, `force_gain`; at the first point: the channels are linear in Q''
        and their coefficients hardly vary over the points)."""
        z, K, C, offsets, inertias = self._split(X)
        rate = self._k.rhs_batch(float(t), z, K, C, inertias, TABLE_JOINT)
        nv = self.nv
        q = self.q_eq + z[:, :nv]
        qd = z[:, nv:2 * nv]
        qdd = rate[:, nv:2 * nv]
        if self.nd:
            qdd[:, self.disturbed] += X[:, self._d]
        if not force_sensitivity:
            return self._channels(t, q, qd, qdd, X, names)
        # the first point once more, pushed by a newton, in the same call
        q, qd, X = (np.concatenate([a, a[:1]]) for a in (q, qd, X))
        qdd = np.concatenate([qdd, qdd[:1] + self.force_gain])
        Z = self._channels(t, q, qd, qdd, X, names)
        return Z[:-1], Z[-1] - Z[0]

    def _with_force_noise(self, S, Cxz, g):
        """The measured force's noise e at the sample (variance s^2) in the update: the predicted
        channels see it directly (g e, g per newton), and the prediction that ended on that sample
        carried it into the state (a e: b h^2/6 on Q, b h/2 on Q' from the line's end over the
        interval h). So S += s^2 g g^T and Cxz += s^2 a g^T (the state's own share of g, H a g^T,
        is left out: ~(w h)^2 of it). Without it the filter takes the force's noise on the
        accelerations for information (measured: 2 % force noise at 200 Hz drove the soil factors
        negative within 0.5 s)."""
        variance = self._force_noise ** 2
        S = S + variance * np.outer(g, g)
        h = self._last_interval
        if h:
            a = np.zeros(self.n)
            b = self.force_gain
            a[:self.nv] = b * h * h / 6.0
            a[self.nv:2 * self.nv] = b * h / 2.0
            Cxz = Cxz + variance * np.outer(a / self.D, g)
        return S, Cxz

    def channel_plan(self, names) -> list[ChannelPlan]:
        """How each channel is computed (`ChannelPlan`, from the channel's source in
        `twin.channels`); refuses a channel the filter cannot predict, naming it."""
        key = tuple(names)
        if key in self._plans:
            return self._plans[key]
        known = channel_registry(self.facility)
        plan = []
        for name in names:
            group, *keys = known[name].source if name in known else ("",)
            if group == "q":
                plan.append(ChannelPlan(("q", "qd", "qdd")[keys[1]], keys[0]))
            elif group == "sensor":
                plan.append(ChannelPlan(keys[1], self.sensors[keys[0]], keys[2]))
            elif name == FORCE_CHANNEL and self.input == "actuator_force":
                raise ValueError("Estimator: channel 'actuator_force' is the filter's input (input='actuator_force'), "
                                 "not a measurement of its update")
            elif keys[:1] == ["table_acceleration"]:
                plan.append(ChannelPlan("acceleration", "table", keys[1]))
            elif name == FORCE_CHANNEL:
                plan.append(ChannelPlan(FORCE_CHANNEL, None))
            else:
                raise ValueError(f"Estimator: channel {name!r} is not one the filter can predict (the sensors' "
                                 f"accelerations and velocities {sorted(self.sensors)}, the coordinates and "
                                 "their rates, table_acc_x/y, actuator_force)")
        self._plans[key] = plan
        return plan

    def _channels(self, t, q, qd, qdd, X, names):
        """The channels from absolute Q, Q', Q'' (N x nv) and the filter points X (N x n)."""
        plan = self.channel_plan(names)
        out = np.empty((q.shape[0], len(names)))
        points = list(dict.fromkeys(where for kind, where, _ in plan if kind in ("velocity", "acceleration")))
        kinematics = {}  # point -> (velocity, acceleration) (N x 2 each)
        sensors = [p for p in points if p != "table"]
        if sensors:  # every sensor's point at once (twin.sensors.point_kinematics: N x points x 2)
            _, velocity, acceleration = point_kinematics(q[:, None], qd[:, None], qdd[:, None], np.array(sensors))
            kinematics.update((p, (velocity[:, i], acceleration[:, i])) for i, p in enumerate(sensors))
        if "table" in points:  # the table's point, as twin.Result.of_run
            kinematics["table"] = riding_point_kinematics(q, qd, qdd, self.table_point)[1:]
        for j, (kind, where, axis) in enumerate(plan):
            if kind in ("velocity", "acceleration"):
                velocity, acceleration = kinematics[where]
                v = (acceleration if kind == "acceleration" else velocity)[:, axis]
            elif kind == "q":
                v = X[:, where]  # about the equilibrium, as Result.channels
            elif kind == "qd":
                v = qd[:, where]
            elif kind == "qdd":
                v = qdd[:, where]
            else:  # the actuator's force
                f = self.model
                v = slide_force(self.drive_input.command_at(float(t)), q[:, SLIDE_INDEX], qd[:, SLIDE_INDEX],
                                f.oil_column_stiffness, f.oil_column_damping)
            out[:, j] = v
        return out

    def update(self, t: float, values: Mapping[str, float]):
        """Take the measurements ``values`` (channel -> value, SI; NaN skipped) at ``t`` [s]:
        predict to ``t`` if the filter is behind, then correct. Returns the normalised
        innovations (channel -> value)."""
        # LAPACK's Cholesky solve (scipy.linalg.cho_solve's without its checks, S's finiteness checked
        # below); imported here: scipy.linalg costs 0.3 s at import
        from scipy.linalg.lapack import dpotrs

        if self.streamed:
            values = dict(values)
            force = values.pop(FORCE_CHANNEL, None)
            if t > self.t + 1e-12:
                self.predict(t, force)
            else:  # a sample at the filter's time: its force starts the next segment
                value = self._take_force(force)
                self._force = self._force if value is None else value
                if self._force is not None:  # the command the measurement's prediction sees
                    held = np.array([self._force, self._force])
                    self._k.set_command(t, 1.0, held, linear_pieces(held, 1.0), self._force)
        elif t > self.t + 1e-12:
            self.predict(t)
        names = [k for k, v in values.items() if v is not None and math.isfinite(v)]
        if not names:
            self.records.append(Update(t, (), np.zeros(0), math.nan, np.zeros(0), np.zeros(0)))
            return {}
        missing = [k for k in names if k not in self.noise]
        if missing:
            raise ValueError(f"Estimator.update: no measurement noise for {missing}; give noise={{...}}")
        y = np.array([values[k] for k in names], dtype=float)
        r = np.array([self.noise[k] for k in names], dtype=float) ** 2
        Xi = self._sigma(self.mean, self.cov)
        with_force = self.input == "actuator_force" and self._force_noise is not None
        Z = self.predicted_channels(t, Xi * self.D, names, force_sensitivity=with_force)
        if with_force:
            Z, g = Z
        zm = Z.mean(axis=0)
        dz = Z - zm
        dx = Xi - self.mean
        S = dz.T @ dz / Z.shape[0] + np.diag(r)
        Cxz = dx.T @ dz / Z.shape[0]
        if with_force:
            S, Cxz = self._with_force_noise(S, Cxz, g)
        if not np.isfinite(S).all():
            raise ValueError(f"Estimator.update: at t = {t!r} s the predicted channels {names} are not all finite "
                             "(the model diverged)")
        L = _cholesky(S)
        nu = y - zm
        gain = dpotrs(L, Cxz.T, lower=1)[0].T  # S's factor, once
        self.mean = self.mean + gain @ nu
        cov = self.cov - gain @ S @ gain.T
        self.cov = 0.5 * (cov + cov.T)
        white = np.linalg.solve(L, nu)
        nis = float(white @ white)
        variance = S.diagonal()
        normalised = nu / np.sqrt(variance)
        self.records.append(Update(t, tuple(names), normalised, nis, nu, variance - r))
        return dict(zip(names, normalised.tolist()))

    def run(self, measurements: Measurements, names):
        """`update` with the channels ``names`` of every sample of ``measurements``, in order (no
        prediction at the first sample when the filter starts there)."""
        if self.streamed and FORCE_CHANNEL not in names:
            names = [*names, FORCE_CHANNEL]
        columns = np.column_stack([measurements.channels[n] for n in names])
        for k in range(measurements.t.size):
            self.update(float(measurements.t[k]), dict(zip(names, columns[k].tolist())))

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

