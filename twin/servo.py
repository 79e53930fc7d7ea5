"""The closed-loop servo-hydraulic drive: servo-valve, two oil chambers, digital three-variable
controller (`drive="servo"`).

The actuator (internal states of both kernels, after the joint elements'):

- **spool** ``x`` (normalised opening, +-1 full open) and its rate: second order,
  ``x'' = w_v^2 (u_held - x) - 2 zeta_v w_v x'``, ``u_held`` the controller's command after its
  zero-order hold, an optional pure delay and the saturation at +-1 (the spool stops at +-1);
- **critically centred four-way valve**, the orifice law per land (Merritt 1967):
  ``Q_A = Q_r x phi(P_s - p_A)`` for ``x > 0``, ``Q_r x phi(p_A - P_r)`` for ``x < 0`` and the
  mirror for B, with ``phi(dp) = dp / ((dp^2 + p_t^2)^(1/4) sqrt(dp_r))``: ``sqrt(dp / dp_r)``
  beyond the laminar transition ``p_t``, signed (a pressure above supply pushes oil back);
  leakage across the piston ``C_l (p_A - p_B)``; anti-cavitation and relief valves (laminar,
  conductance ``G``) hold the pressures between return and supply;
- **chambers** whose volumes follow the stroke, ``V_A = V_0 + A Q4``, ``V_B = V_0 - A Q4``
  (``V_0 = A s_half + V_dead``), ``p_A' = beta / V_A (Q_A - A Q4' - C_l (p_A - p_B))``, the
  bulk modulus falling in proportion below the cavitation pressure (`cavitation_factor`);
- **piston force** ``A (p_A - p_B)`` on the table along the slide (minus on the reaction mass),
  less the seal friction ``c_f Q4' + F_c tanh(Q4' / v_f)``.

The oil column's stiffness is not a parameter here: it follows as ``4 beta A^2 / V_t`` at
mid-stroke (`Servo.oil_column_stiffness`); the open-loop drives keep the facility's ``k4``.

The controller (`ServoController`, digital at ``controller_rate``, 1024 Hz by default): at each
tick it reads the stroke ``d`` (the LVDT, zeroed at the start), its rate ``v``, the table's
absolute acceleration ``a`` (its accelerometer, `table_acceleration_x`) and the differential
pressure, and sets

    u = K_d (d_r - d) + K_v (v_r - v) + K_a (a_r - a) + K_vf v_r + K_af a_r + K_jf j_r
        - K_dp HP(p_A - p_B),

with ``d_r, v_r, a_r, j_r`` the reference generator's (`reference_at`: exact integrals and slope
of the piecewise-linear reference acceleration of `twin.reference_motion`) and HP a first-order
high-pass (backward Euler, `highpass_step`); the command is then divided by the orifice law's
load factor (`flow_compensation`: the same opening passes less flow against the load, more with
it) and saturated at +-1. ``K_jf j_r`` feeds forward the flow that
compresses the oil column (the reference is known before the test, so its jerk is exact); the
issue's three-variable law is the case ``K_jf = 0``. `twin.default_tuning` derives every gain
from the linear model of the facility (`analytic_gains`, then a fit of the feed-forwards).

Every formula here is mirrored by src/twin_kernel.cpp (list in `twin.kernels`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

__all__ = ["SERVO_UNITS", "Servo", "ServoDrive", "ServoGains", "ServoHistory", "analytic_gains", "cavitation_factor",
           "controller_command", "event_grid", "flow_compensation", "friction_slope", "highpass_alpha", "highpass_step",
           "orifice", "piston_force", "reference_at", "servo_rates", "servo_start", "table_acceleration_x"]

# Each parameter's SI unit, as the facility file's [servo] section must give it.
SERVO_UNITS = {
    "supply_pressure": "Pa", "return_pressure": "Pa", "piston_area": "m^2", "half_stroke": "m",
    "dead_volume": "m^3", "bulk_modulus": "Pa", "rated_flow": "m^3/s", "rated_pressure_drop": "Pa",
    "leakage": "m^3/(s Pa)", "valve_frequency": "Hz", "valve_damping": "1", "valve_delay": "s",
    "viscous_friction": "N s/m", "coulomb_friction": "N", "friction_velocity": "m/s",
    "transition_pressure": "Pa", "relief_conductance": "m^3/(s Pa)", "cavitation_pressure": "Pa",
    "controller_rate": "Hz",
    "pressure_highpass": "Hz", "flow_compensation": "1",
    "displacement_gain": "1/m", "velocity_gain": "s/m", "acceleration_gain": "s^2/m",
    "velocity_feedforward": "s/m", "acceleration_feedforward": "s^2/m", "jerk_feedforward": "s^3/m",
    "pressure_gain": "1/Pa",
}


@dataclass(frozen=True)
class ServoGains:
    """The controller's gains: valve command [-] per unit of each signal.

    displacement [1/m], velocity [s/m], acceleration [s^2/m] on the errors; velocity_feedforward
    [s/m], acceleration_feedforward [s^2/m], jerk_feedforward [s^3/m] on the reference;
    pressure [1/Pa] on the high-passed differential pressure.
    """

    displacement: float = 0.0
    velocity: float = 0.0
    acceleration: float = 0.0
    velocity_feedforward: float = 0.0
    acceleration_feedforward: float = 0.0
    jerk_feedforward: float = 0.0
    pressure: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"ServoGains: {f.name} = {value!r} must be a finite number")

    def as_tuple(self) -> tuple:
        return tuple(float(getattr(self, f.name)) for f in fields(self))


_GAIN_KEYS = {"displacement_gain": "displacement", "velocity_gain": "velocity",
              "acceleration_gain": "acceleration", "velocity_feedforward": "velocity_feedforward",
              "acceleration_feedforward": "acceleration_feedforward", "jerk_feedforward": "jerk_feedforward",
              "pressure_gain": "pressure"}


@dataclass(frozen=True)
class Servo:
    """The servo-hydraulic actuator and its controller (the facility file's ``[servo]``).

    supply_pressure P_s, return_pressure P_r [Pa]; piston_area A [m^2]; half_stroke: the piston's
    travel from mid-stroke to either end cap [m]; dead_volume: each chamber's oil at its end cap
    (hoses, manifold) [m^3]; bulk_modulus beta [Pa] (effective: oil, hoses, entrained air);
    rated_flow Q_r [m^3/s] through one land at full opening and the rated_pressure_drop dp_r
    [Pa] across it; leakage C_l across the piston [m^3/(s Pa)]; valve_frequency [Hz],
    valve_damping [-], valve_delay [s] of the spool; viscous_friction [N s/m], coulomb_friction
    [N] of the seals, smoothed over friction_velocity [m/s]; transition_pressure p_t of the
    orifice law [Pa]; relief_conductance G of the anti-cavitation and relief valves
    [m^3/(s Pa)]; cavitation_pressure: the absolute pressure below which the oil's effective
    bulk modulus falls in proportion (`cavitation_factor`) [Pa]; controller_rate [Hz]; pressure_highpass: the corner of the differential
    pressure's high-pass [Hz]; flow_compensation: 1 to divide the command by the load's flow
    factor (`flow_compensation`), 0 not to; gains (`ServoGains`; None: `twin.default_tuning`'s,
    which `twin.simulate` and `twin.linearize` use then).
    """

    supply_pressure: float
    return_pressure: float
    piston_area: float
    half_stroke: float
    dead_volume: float
    bulk_modulus: float
    rated_flow: float
    rated_pressure_drop: float
    leakage: float = 0.0
    valve_frequency: float = 50.0
    valve_damping: float = 0.7
    valve_delay: float = 0.0
    viscous_friction: float = 0.0
    coulomb_friction: float = 0.0
    friction_velocity: float = 0.01
    transition_pressure: float = 1e5
    relief_conductance: float = 0.0
    cavitation_pressure: float = 1e5
    controller_rate: float = 1024.0
    pressure_highpass: float = 0.5
    flow_compensation: float = 1.0
    gains: ServoGains | None = None

    def __post_init__(self):
        for f in fields(self):
            if f.name == "gains":
                continue
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"servo: {f.name} = {value!r} must be a finite number >= 0 [{SERVO_UNITS[f.name]}]")
        positive = ("supply_pressure", "piston_area", "half_stroke", "bulk_modulus", "rated_flow",
                    "rated_pressure_drop", "valve_frequency", "valve_damping", "friction_velocity",
                    "transition_pressure", "cavitation_pressure", "controller_rate")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"servo: {name} = {getattr(self, name)!r} must be > 0 [{SERVO_UNITS[name]}]")
        if self.flow_compensation not in (0.0, 1.0):
            raise ValueError(f"servo: flow_compensation = {self.flow_compensation!r} must be 1 (on) or 0 (off)")
        if not self.supply_pressure > self.return_pressure:
            raise ValueError(f"servo: supply_pressure = {self.supply_pressure!r} Pa must exceed "
                             f"return_pressure = {self.return_pressure!r} Pa")
        if self.gains is None:
            return
        if not isinstance(self.gains, ServoGains):
            raise ValueError(f"servo: gains = {self.gains!r} must be a ServoGains or None")

    @classmethod
    def from_values(cls, values: dict) -> "Servo":
        """From a flat mapping of `SERVO_UNITS` names to SI values (the facility file's): all
        seven gains, or none (then `twin.default_tuning`'s are used)."""
        given = [k for k in _GAIN_KEYS if k in values]
        if given and len(given) < len(_GAIN_KEYS):
            missing = [k for k in _GAIN_KEYS if k not in values]
            raise ValueError(f"gains {given} are given but not {missing}: give all seven gains or none "
                             "(none: twin.default_tuning's)")
        gains = {_GAIN_KEYS[k]: v for k, v in values.items() if k in _GAIN_KEYS}
        return cls(**{k: v for k, v in values.items() if k not in _GAIN_KEYS},
                   gains=ServoGains(**gains) if gains else None)

    def with_gains(self, gains: ServoGains) -> "Servo":
        """A copy with ``gains``."""
        return replace(self, gains=gains)

    # --- derived ---------------------------------------------------------------------------
    @property
    def mid_volume(self) -> float:
        """V_0, each chamber's volume at mid-stroke [m^3]."""
        return self.piston_area * self.half_stroke + self.dead_volume

    @property
    def oil_column_stiffness(self) -> float:
        """4 beta A^2 / V_t at mid-stroke, V_t = 2 V_0 [N/m] (the two chambers in series)."""
        return 4.0 * self.bulk_modulus * self.piston_area ** 2 / (2.0 * self.mid_volume)

    @property
    def no_load_flow(self) -> float:
        """Flow at full opening with no load, both chambers at (P_s + P_r)/2 [m^3/s]."""
        drop = 0.5 * (self.supply_pressure - self.return_pressure)
        return self.rated_flow * math.sqrt(drop / self.rated_pressure_drop)

    @property
    def no_load_velocity(self) -> float:
        """The stroke rate at full opening and no load, `no_load_flow` / A [m/s]."""
        return self.no_load_flow / self.piston_area

    @property
    def max_force(self) -> float:
        """A (P_s - P_r), the stall force [N]."""
        return self.piston_area * (self.supply_pressure - self.return_pressure)

    def pressure_range(self) -> tuple:
        """``(mid-pressure (P_s + P_r)/2, half the range (P_s - P_r)/2)`` [Pa]: a chamber's
        excursion from the first reaching the second is a chamber at supply or return."""
        return 0.5 * (self.supply_pressure + self.return_pressure), 0.5 * (self.supply_pressure - self.return_pressure)

    def numbers(self) -> tuple:
        """The actuator's numbers in the order of the kernels' ``servo`` rows (`servo_rates`)."""
        return (self.supply_pressure, self.return_pressure, self.piston_area, self.mid_volume,
                self.bulk_modulus, self.rated_flow / math.sqrt(self.rated_pressure_drop), self.leakage,
                2.0 * math.pi * self.valve_frequency, self.valve_damping, self.viscous_friction,
                self.coulomb_friction, self.friction_velocity, self.transition_pressure * self.transition_pressure,
                self.relief_conductance, self.cavitation_pressure)


def orifice(drop, transition2):
    """The orifice law per unit opening and rated flow, phi(dp) sqrt(dp_r) = ``dp / (dp^2 +
    p_t^2)^(1/4)`` [Pa^(1/2)], signed; ``transition2`` is p_t^2 [Pa^2]."""
    return drop / math.sqrt(math.sqrt(drop * drop + transition2))


def cavitation_factor(pressure, cavitation_pressure):
    """The effective bulk modulus's share [-] at an absolute ``pressure`` [Pa]: 1 above the
    ``cavitation_pressure``, ``pressure / cavitation_pressure`` below it (the air the oil
    releases takes the stiffness with it, so no chamber's pressure reaches zero), 0 at or below
    zero."""
    if pressure >= cavitation_pressure:
        return 1.0
    return pressure / cavitation_pressure if pressure > 0.0 else 0.0


def servo_rates(n, stroke, stroke_rate, x, xd, pa, pb, command):
    """The actuator at one state, on plain floats (the Python kernel's hot path).

    n : `Servo.numbers`; stroke Q4 [m] and its rate [m/s]; spool x [-] and its rate [1/s];
    chamber pressures [Pa]; command: the held, saturated valve command [-].
    Returns ``(force [N] on the table along the slide, x', x'', p_A', p_B', powers, flows)`` with
    the powers [W] ``(hydraulic supply, valve throttling, leakage, oil compression, seal
    friction)`` and the valve's flows into the chambers ``(Q_A, Q_B)`` [m^3/s].
    """
    Ps, Pr, A, V0, beta, Kv, Cl, wv, zv, cv, Fc, vf, pt2, G, pc = n
    xdd = wv * wv * (command - x) - 2.0 * zv * wv * xd
    opening = x if -1.0 <= x <= 1.0 else (1.0 if x > 1.0 else -1.0)
    if opening >= 0.0:  # supply -> A, B -> return
        qa = Kv * opening * orifice(Ps - pa, pt2)
        qb = -Kv * opening * orifice(pb - Pr, pt2)
        supply = Ps * qa + Pr * qb
        throttling = (Ps - pa) * qa + (Pr - pb) * qb
    else:  # A -> return, supply -> B
        qa = Kv * opening * orifice(pa - Pr, pt2)
        qb = -Kv * opening * orifice(Ps - pb, pt2)
        supply = Pr * qa + Ps * qb
        throttling = (Pr - pa) * qa + (Ps - pb) * qb
    # anti-cavitation (from return) and relief (to return) valves
    ra = G * (Pr - pa) if pa < Pr else (G * (Ps - pa) if pa > Ps else 0.0)
    rb = G * (Pr - pb) if pb < Pr else (G * (Ps - pb) if pb > Ps else 0.0)
    supply += Pr * (ra + rb)
    throttling += (Pr - pa) * ra + (Pr - pb) * rb
    leak = Cl * (pa - pb)
    va = V0 + A * stroke
    vb = V0 - A * stroke
    na = qa + ra - A * stroke_rate - leak  # net flows into the chambers
    nb = qb + rb + A * stroke_rate + leak
    pad = beta * cavitation_factor(pa, pc) / va * na
    pbd = beta * cavitation_factor(pb, pc) / vb * nb
    friction = cv * stroke_rate + Fc * math.tanh(stroke_rate / vf)
    force = A * (pa - pb) - friction
    powers = (supply, throttling, leak * (pa - pb), pa * na + pb * nb, friction * stroke_rate)
    return force, xd, xdd, pad, pbd, powers, (qa, qb)


@dataclass(frozen=True)
class ServoHistory:
    """The servo's channels of a run (n_times,): the controller's valve ``command`` [-] (before
    the saturation at +-1), the spool's ``valve_opening`` [-], the chamber pressures
    ``pressure_a``, ``pressure_b`` [Pa] and the valve's ``flow_a``, ``flow_b`` into them
    [m^3/s]; ``peak_command`` [-] and ``peak_pressure_excursion`` (from mid-pressure) [Pa]
    over every controller tick, between the samples too."""

    command: np.ndarray
    valve_opening: np.ndarray
    pressure_a: np.ndarray
    pressure_b: np.ndarray
    flow_a: np.ndarray
    flow_b: np.ndarray
    peak_command: float = 0.0
    peak_pressure_excursion: float = 0.0

    @property
    def pressure_difference(self) -> np.ndarray:
        """p_A - p_B [Pa]."""
        return self.pressure_a - self.pressure_b

    @classmethod
    def of_run(cls, servo: Servo, stroke, stroke_rate, states, command, peaks=(0.0, 0.0)) -> "ServoHistory":
        """From a run's stroke [m], its rate [m/s], the servo states (n_times x 4, `twin.kernels.SERVO_STATES`),
        the controller's command (n_times,) [-] and the kernel's peaks over the ticks
        (`twin.kernels.KernelRun.peaks`)."""
        n = servo.numbers()
        flows = np.array([servo_rates(n, q, qd, x, xd, pa, pb, 0.0)[6]
                          for q, qd, (x, xd, pa, pb) in zip(stroke.tolist(), stroke_rate.tolist(), states.tolist())])
        flows = flows.reshape(-1, 2)
        arrays = [np.array(v, dtype=float) for v in (command, states[:, 0], states[:, 2], states[:, 3])]
        return cls(*arrays, flows[:, 0].copy(), flows[:, 1].copy(), float(peaks[0]), float(peaks[1]))


def piston_force(servo: Servo, stroke_rate, pa, pb):
    """The actuator's force on the table along the slide [N], ``A (p_A - p_B)`` less the seal
    friction (arrays or floats; `servo_rates`' force)."""
    friction = servo.viscous_friction * stroke_rate + servo.coulomb_friction * np.tanh(
        stroke_rate / servo.friction_velocity)
    return servo.piston_area * (pa - pb) - friction


def friction_slope(servo: Servo, stroke_rate_rms: float = 0.0) -> float:
    """The seals' friction linearised [N s/m]: ``c_f + F_c E[d tanh(v / v_f) / dv]`` over a
    Gaussian stroke rate of standard deviation ``stroke_rate_rms`` [m/s] (statistical
    linearisation; 0: the slope at rest, ``c_f + F_c / v_f``). The Coulomb term's equivalent
    damping falls as ``2 F_c / (sqrt(2 pi) stroke_rate_rms)`` once the rate passes v_f, so a
    linear model of a run at a given level needs that level."""
    if not (math.isfinite(stroke_rate_rms) and stroke_rate_rms >= 0):
        raise ValueError(f"stroke_rate_rms = {stroke_rate_rms!r}: must be a finite number >= 0 [m/s]")
    vf = servo.friction_velocity
    if stroke_rate_rms == 0.0:
        return servo.viscous_friction + servo.coulomb_friction / vf
    ratio = stroke_rate_rms / vf
    if ratio <= 1.0:  # over the Gaussian: sech^2 is smooth on its scale
        nodes, weights = np.polynomial.hermite_e.hermegauss(80)
        mean = float(weights @ (1.0 / np.cosh(ratio * nodes) ** 2)) / math.sqrt(2.0 * math.pi)
    else:  # over u = v / v_f, where sech^2 lives (|u| < 40 holds it to 1e-34)
        nodes, weights = np.polynomial.legendre.leggauss(400)
        u = 40.0 * nodes
        mean = float(40.0 * weights @ (np.exp(-0.5 * (u / ratio) ** 2) / np.cosh(u) ** 2)) / (ratio * math.sqrt(2.0 * math.pi))
    return servo.viscous_friction + servo.coulomb_friction / vf * mean


def table_acceleration_x(c, s, px, py, x_dd, w, w_d, stroke_rate, stroke_dd):
    """The world-horizontal acceleration [m/s^2] of the table point at ``(px, py)`` in the
    reaction-mass frame (its accelerometer; `twin.sensors.point_kinematics` for one point
    riding the slide): ``Q1'' + Q3'' (-s px - c py) - Q3'^2 (c px - s py) - 2 Q3' s Q4' + c Q4''``,
    with c, s = cos Q3, sin Q3, Q1'' ``x_dd``, Q3' ``w``, Q3'' ``w_d``."""
    return x_dd + w_d * (-s * px - c * py) - w * w * (c * px - s * py) - 2.0 * w * s * stroke_rate + c * stroke_dd


def controller_command(g, d_r, v_r, a_r, j_r, d, v, a, dp_filtered):
    """The controller's valve command u [-] before saturation; ``g`` is `ServoGains.as_tuple`."""
    Kd, Kv, Ka, Kvf, Kaf, Kjf, Kdp = g
    return (Kd * (d_r - d) + Kv * (v_r - v) + Ka * (a_r - a) + Kvf * v_r + Kaf * a_r + Kjf * j_r
            - Kdp * dp_filtered)


def flow_compensation(u, pressure_difference, span):
    """The valve command that gives the flow ``u`` asks for under load [-]: ``u / sqrt(1 -
    sign(u) (p_A - p_B) / span)`` with ``span = P_s - P_r`` [Pa] (the orifice law's flow at
    opening x under the load pressure is ``x sqrt(1 - sign(x) dp / span)`` times the no-load
    one), the root floored at a tenth; ``span = 0`` leaves u as it is. At no load it is u, so
    the linear model does not see it."""
    if span == 0.0:
        return u
    ratio = 1.0 - pressure_difference / span if u > 0.0 else 1.0 + pressure_difference / span
    return u / math.sqrt(ratio if ratio > 0.1 else 0.1)


def highpass_step(alpha, previous_output, value, previous_value):
    """One tick of the first-order high-pass s/(s + w_c) by backward Euler,
    ``y_k = alpha (y_(k-1) + x_k - x_(k-1))``, ``alpha = 1 / (1 + w_c T)``."""
    return alpha * (previous_output + value - previous_value)


def highpass_alpha(servo: Servo) -> float:
    """`highpass_step`'s alpha for the servo's corner and rate."""
    return 1.0 / (1.0 + 2.0 * math.pi * servo.pressure_highpass / servo.controller_rate)


def reference_at(reference, times) -> np.ndarray:
    """The reference generator: ``(d_r [m], v_r [m/s], a_r [m/s^2], j_r [m/s^3])`` at ``times``
    (n,) [s] -> (n x 4), from a `twin.ReferenceMotion`: its acceleration linear between samples,
    ``a_r`` that interpolation, ``j_r`` its slope, ``v_r`` and ``d_r`` its exact integrals from
    rest (at the samples the reference's ``vel`` and ``disp``, `twin.records.integrate`'s;
    between them the interval's polynomials from there). At a sample, where the slope jumps,
    ``j_r`` is the mean of the two (a slope is the derivative at its interval's middle: a tick
    on every sample would otherwise always read it half a sample ahead, a phase lead of
    w dt / 2). After the last sample the table holds its last position (a, j, v = 0)."""
    t0, dt = float(reference.t[0]), float(reference.t[1] - reference.t[0])
    acc = np.asarray(reference.acc, dtype=float)
    slope = np.diff(acc) / dt
    vel, disp = np.asarray(reference.vel, dtype=float), np.asarray(reference.disp, dtype=float)
    times = np.asarray(times, dtype=float)
    last = acc.size - 1
    k = np.clip(np.floor((times - t0) / dt + 1e-9).astype(int), 0, last - 1)
    tau = times - (t0 + k * dt)
    a, j, v, d = acc[k], slope[k], vel[k], disp[k]
    on_sample = (np.abs(tau) <= 1e-9 * dt) & (k > 0)
    j = np.where(on_sample, 0.5 * (slope[np.maximum(k - 1, 0)] + slope[k]), j)
    out = np.column_stack([d + v * tau + a * tau ** 2 / 2 + j * tau ** 3 / 6,
                           v + a * tau + j * tau ** 2 / 2, a + j * tau, j])
    after = times > t0 + last * dt * (1 + 1e-12)
    end = np.array([disp[-1], vel[-1], acc[-1], 0.0])
    out[times >= t0 + last * dt - 1e-9 * dt] = end
    out[after] = (disp[-1], 0.0, 0.0, 0.0)
    return out


def event_grid(t_out, rate: float, delay: float):
    """The times the integrator lands on: the output samples, the controller's ticks
    ``k / rate`` and the instants ``k / rate + delay`` a tick's command reaches the spool.

    Returns ``(times (m,), output (m,), tick (m,), apply (m,))``: at each time the output
    sample's index, the tick's index and the index of the tick whose command takes effect there
    (-1 where none); times within 1e-9 of a tick interval of each other are one.
    """
    t_out = np.asarray(t_out, dtype=float)
    period = 1.0 / rate
    n_ticks = int(math.floor((t_out[-1] - t_out[0]) / period + 1e-9)) + 1
    ticks = t_out[0] + period * np.arange(n_ticks)
    applies = ticks + delay
    keep = applies <= t_out[-1] + 1e-9 * period
    labelled = [(t_out, 0), (ticks, 1), (applies[keep], 2)]
    times = np.concatenate([t for t, _ in labelled])
    kinds = np.concatenate([np.full(t.size, kind) for t, kind in labelled])
    index = np.concatenate([np.arange(t.size) for t, _ in labelled])
    order = np.lexsort((kinds, times))
    times, kinds, index = times[order], kinds[order], index[order]
    new = np.concatenate([[True], np.diff(times) > 1e-9 * period])
    group = np.cumsum(new) - 1
    m = int(group[-1]) + 1
    grid = times[new].copy()
    # a group's time: the output sample's if it has one (the kernels return states there)
    columns = [np.full(m, -1, dtype=np.int64) for _ in range(3)]
    for kind in range(3):
        sel = kinds == kind
        columns[kind][group[sel]] = index[sel]
    has_output = columns[0] >= 0
    grid[has_output] = t_out[columns[0][has_output]]
    return grid, columns[0], columns[1], columns[2]


def servo_start(facility, servo: Servo, q_eq) -> tuple:
    """``(stroke_zero [m], servo state (4,))`` at the static equilibrium ``q_eq``: the LVDT
    zeroed at Q4_eq, the spool closed and at rest, the chambers at mid-pressure +- half the
    difference whose force holds the table where the oil column ``k4`` held it in
    `twin.static_equilibrium`."""
    holding = -facility.oil_column_stiffness * float(q_eq[3]) / servo.piston_area
    middle = servo.pressure_range()[0]
    return float(q_eq[3]), [0.0, 0.0, middle + 0.5 * holding, middle - 0.5 * holding]


@dataclass(frozen=True, eq=False)
class ServoDrive:
    """The closed-loop drive of one run (``kind`` "servo"): the `Servo` (its gains resolved by `twin.simulate`), the reference
    (a `twin.ReferenceMotion` on the record's grid; the controller's reference generator is
    `reference_at` it) and the accelerometer's point on the table (reaction-mass frame at
    Q4 = 0 [m], the table's centre of gravity)."""

    kind: str
    servo: Servo
    reference: object
    table_point: tuple

    @property
    def t(self) -> np.ndarray:
        return self.reference.t

    def start(self, facility, q_eq) -> tuple:
        """`servo_start` of this drive's servo."""
        return servo_start(facility, self.servo, q_eq)

    def controller_numbers(self) -> tuple:
        """The kernels' controller row: the seven gains, the high-pass's alpha, the span of
        `flow_compensation` [Pa] (0: off), the controller's period [s] (the integrator's first
        step in each interval of the event grid, which no interval exceeds: Hairer's initial-step
        guess would cost an evaluation per interval)."""
        s = self.servo
        if s.gains is None:
            raise ValueError("servo drive: the servo has no gains; twin.analysis.linearize.tuned_servo(facility) gives "
                             "it twin.default_tuning's (twin.simulate does so itself)")
        span = (s.supply_pressure - s.return_pressure) if s.flow_compensation else 0.0
        return (*s.gains.as_tuple(), highpass_alpha(s), span, 1.0 / s.controller_rate)


def analytic_gains(facility, servo: Servo | None = None, *, damping: float = 0.7,
                   displacement_bandwidth: float = 1.0) -> ServoGains:
    """Gains for ``servo`` on ``facility`` (default its own) from a rigid model of the loop (the
    starting point of `twin.default_tuning`, which then fits the feed-forwards on the full one):
    rigid reaction mass, valve flow gain at null (``v_nl`` = `Servo.no_load_velocity` per unit
    command), oil column ``k_oil`` = `Servo.oil_column_stiffness` between the masses,
    ``w_h^2 = k_oil (1/m_table + 1/m_reaction)``. With ``a = s^2 d``, ``d / u = v_nl / (s (1 +
    s^2 / w_h^2))`` and the loop's characteristic polynomial
    ``s^3 / w_h^2 + v_nl K_A s^2 + (1 + v_nl K_v) s + v_nl K_d`` (``K_A`` the acceleration-like
    feedback, ``K_a + K_dp m_table / A``):

    - differential-pressure gain: ``K_A = 2 damping / (v_nl w_h)`` places the oil-column pair
      at ``damping`` [-] (0.7 by default: the valve's lag and the soil take their share);
    - displacement gain ``K_d = 2 pi displacement_bandwidth / v_nl`` (1 Hz: the stroke's drift);
    - feed-forwards that make the reference path the characteristic polynomial itself (flat
      magnitude and phase): ``K_vf = 1 / v_nl``, ``K_af = K_A`` (it undoes the pressure
      feedback's share of the table's own inertia), ``K_jf = 1 / (v_nl w_h^2)`` (the oil
      column's compression flow); then the valve's second order and the hold's half period
      inverted on the velocity path, ``v_r (1 + (2 zeta_v / w_v + T/2) s + s^2 / w_v^2) / v_nl``,
      which adds ``(2 zeta_v / w_v + T/2) / v_nl`` to ``K_af`` and ``1 / (v_nl w_v^2)`` to ``K_jf``.

    The reaction mass's mass is its URDF link's [kg].
    """
    servo = facility.servo if servo is None else servo
    if servo is None:
        raise ValueError(f"tuning: {facility.name} has no [servo]; pass a Servo")
    m_table = facility.table_mass
    w_h = math.sqrt(servo.oil_column_stiffness * (1.0 / m_table + 1.0 / facility.reaction_mass_mass))
    w_v = 2.0 * math.pi * servo.valve_frequency
    v_nl = servo.no_load_velocity
    k_total = 2.0 * damping / (v_nl * w_h)
    valve_lead = 2.0 * servo.valve_damping / w_v + 0.5 / servo.controller_rate
    return ServoGains(displacement=2.0 * math.pi * displacement_bandwidth / v_nl, velocity=0.0, acceleration=0.0,
                      velocity_feedforward=1.0 / v_nl, acceleration_feedforward=k_total + valve_lead / v_nl,
                      jerk_feedforward=(1.0 / (w_h * w_h) + 1.0 / (w_v * w_v)) / v_nl,
                      pressure=k_total * servo.piston_area / m_table)
