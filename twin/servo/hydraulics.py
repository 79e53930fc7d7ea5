"""The servo-hydraulic actuator: servo-valve, two oil chambers, piston and seals.

The actuator (internal states of both kernels, after the joint elements'; `ServoState`):

- **spool** ``x`` and its rate, in the unit of the valve's command (`Servo.command_unit`: a
  normalised opening, +-1 full open, for the orifice law; volts for a linear valve): second
  order, ``x'' = w_v^2 (u_held - x) - 2 zeta_v w_v x'`` (valve_frequency, valve_damping), or
  first order, ``x' = (u_held - x) / tau_v`` (valve_time_constant; the rate state then stays
  0), ``u_held`` the controller's command after its zero-order hold, an optional pure delay and
  the saturation at +-1 of the orifice law's valve (the spool stops at +-1; a linear valve has
  no stop);
- **critically centred four-way valve**, the orifice law per land (Merritt 1967):
  ``Q_A = Q_r x phi(P_s - p_A)`` for ``x > 0``, ``Q_r x phi(p_A - P_r)`` for ``x < 0`` and the
  mirror for B, with ``phi(dp) = dp / ((dp^2 + p_t^2)^(1/4) sqrt(dp_r))``: ``sqrt(dp / dp_r)``
  beyond the laminar transition ``p_t``, signed (a pressure above supply pushes oil back);
  or a **linear valve** (flow_gain ``K_q`` [m^3/(s V)]): ``Q_A = K_q x``, ``Q_B = -K_q x``,
  whatever the pressures. Leakage across the piston ``C_l (p_A - p_B)``; anti-cavitation and
  relief valves (laminar, conductance ``G``) hold the pressures between return and supply;
- **chambers** whose volumes follow the stroke, ``V_A = V_0 + A Q4``, ``V_B = V_0 - A Q4``
  (``V_0 = A s_half + V_dead``), ``p_A' = beta / V_A (Q_A - A Q4' - C_l (p_A - p_B))``, the
  bulk modulus falling in proportion below the cavitation pressure (`cavitation_factor`).
  With the linear valve the two chambers are kept, each fed ``+-K_q x``: at mid-stroke their
  load pressure ``p_L = p_A - p_B`` obeys ``p_L' = (4 beta / V_t) (K_q x - A Q4' - C_l p_L)``,
  Merritt's load-pressure model with ``Q_L = K_q x - C_l p_L`` (the leakage on the load
  pressure), and the mean pressure stays at mid-pressure; the chambers add what the
  load-pressure model lacks (volumes that follow the stroke, cavitation, relief) and keep one
  state layout, pressure channels and energy audit for both valve laws;
- **piston force** ``A (p_A - p_B)`` on the table along the slide (minus on the reaction mass),
  less the seal friction ``c_f Q4' + F_c tanh(Q4' / v_f)`` (`seal_friction`).

The oil column's stiffness is not a parameter here: it follows as ``4 beta A^2 / V_t`` at
mid-stroke (`Servo.oil_column_stiffness`); the open-loop drives keep the facility's ``k4``.

Every formula here is mirrored by src/twin_kernel.cpp (list in `twin.kernels`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from .controller import ServoGains

__all__ = ["COMMAND_UNITS", "GAIN_FIELDS", "MAX_CONTROLLER_RATE", "MAX_DELAY_PERIODS", "SERVO_UNITS", "Servo",
           "ServoNumbers", "ServoState", "cavitation_factor", "friction_slope", "orifice", "piston_force",
           "seal_friction", "servo_rates", "servo_units"]

# Each parameter's SI unit, as the facility file's [servo] section gives it (the gains: with
# the orifice law's normalised valve command; `servo_units` for a linear valve's volts).
SERVO_UNITS = {
    "supply_pressure": "Pa", "return_pressure": "Pa", "piston_area": "m^2", "half_stroke": "m",
    "dead_volume": "m^3", "bulk_modulus": "Pa", "rated_flow": "m^3/s", "rated_pressure_drop": "Pa",
    "flow_gain": "m^3/(s V)",
    "leakage": "m^3/(s Pa)", "valve_frequency": "Hz", "valve_damping": "1", "valve_time_constant": "s",
    "valve_delay": "s",
    "viscous_friction": "N s/m", "coulomb_friction": "N", "friction_velocity": "m/s",
    "transition_pressure": "Pa", "relief_conductance": "m^3/(s Pa)", "cavitation_pressure": "Pa",
    "controller_rate": "Hz",
    "pressure_highpass": "Hz", "flow_compensation": "1",
    "displacement_gain": "1/m", "velocity_gain": "s/m", "acceleration_gain": "s^2/m",
    "velocity_feedforward": "s/m", "acceleration_feedforward": "s^2/m", "jerk_feedforward": "s^3/m",
    "pressure_gain": "1/Pa", "displacement_integral_gain": "1/(m s)",
}
# The valve command's units: "1", the orifice law's normalised opening (+-1 full open); "V",
# the volts a linear valve's flow_gain is given per.
COMMAND_UNITS = ("1", "V")
# The gains' units with a command in volts (a controller manual's V/cm is 100 V/m).
_VOLT_GAIN_UNITS = {
    "displacement_gain": "V/m", "velocity_gain": "V s/m", "acceleration_gain": "V s^2/m",
    "velocity_feedforward": "V s/m", "acceleration_feedforward": "V s^2/m", "jerk_feedforward": "V s^3/m",
    "pressure_gain": "V/Pa", "displacement_integral_gain": "V/(m s)",
}
GAIN_FIELDS = tuple(_VOLT_GAIN_UNITS)
"""The [servo] fields that are controller gains (their unit follows the valve command's)."""
# The second-order valve's parameters when none of either valve's is given.
_SECOND_ORDER_DEFAULTS = {"valve_frequency": 50.0, "valve_damping": 0.7}


def servo_units(command_unit: str = "1") -> dict:
    """Each [servo] parameter's SI unit with the valve command in ``command_unit`` (one of
    `COMMAND_UNITS`): `SERVO_UNITS`, the gains per volt for "V"."""
    if command_unit not in COMMAND_UNITS:
        raise ValueError(f"servo_units: command_unit = {command_unit!r}: expected one of {COMMAND_UNITS}")
    return dict(SERVO_UNITS) if command_unit == "1" else {**SERVO_UNITS, **_VOLT_GAIN_UNITS}


# The fastest controller accepted [Hz]. Shaking-table controllers tick at about a kilohertz
# (MTS 469D class: 1024 Hz); 100 kHz is two decades past that, and a rate beyond it is a
# unit slip (kHz for Hz) that would otherwise end in the integrator ("step size too small"),
# which lands on every tick.
MAX_CONTROLLER_RATE = 1e5
# The longest valve delay accepted, in controller periods: a servo-valve's transport delay is a
# few milliseconds (OpenFresco's MTS model: 5 ms, five periods at 1024 Hz), and the linear loop
# carries one state per period of it (`twin.servo.loop.servo_closed_loop`).
MAX_DELAY_PERIODS = 100
# A first-order valve's slowest time constant [s]: servo-valves answer in milliseconds (the LNEC
# ST1D's 12-25 ms); a second longer puts its corner (0.16 Hz) below every test's band, which is a
# unit slip (ms for s).
MAX_VALVE_TIME_CONSTANT = 1.0
# The largest damping ratio of a second-order valve [-]: spools are damped 0.5-1 (MTS, 0.67 at
# 50 Hz: SERVO.md); ten is a percentage typed as a ratio.
MAX_VALVE_DAMPING = 10.0
# The narrowest smoothing of the seals' Coulomb friction [m/s]: below a micrometre per second it is
# a step that no integrator steps through (the linear loop's friction slope F_c / v_f and the
# servo's tuning with it turn to inf and nan).
MIN_FRICTION_VELOCITY = 1e-6

# The three-variable law's seven gains (a file gives all, none, or displacement_gain alone),
# then the optional integral gain, by their fields in `ServoGains`.
_GAIN_KEYS = {"displacement_gain": "displacement", "velocity_gain": "velocity",
              "acceleration_gain": "acceleration", "velocity_feedforward": "velocity_feedforward",
              "acceleration_feedforward": "acceleration_feedforward", "jerk_feedforward": "jerk_feedforward",
              "pressure_gain": "pressure"}
_INTEGRAL_KEY = ("displacement_integral_gain", "displacement_integral")


class ServoNumbers(NamedTuple):
    """The actuator's numbers as the kernels take them (`servo_rates`; src/twin_kernel.cpp's
    ``Servo``, in this order): P_s, P_r [Pa], A [m^2], V_0 [m^3], beta [Pa], the valve's
    coefficient ``Q_r / sqrt(dp_r)`` [m^3/(s Pa^(1/2))], C_l [m^3/(s Pa)], w_v [rad/s],
    zeta_v [-], c_f [N s/m], F_c [N], v_f [m/s], p_t^2 [Pa^2], G [m^3/(s Pa)], the cavitation
    pressure [Pa], a linear valve's flow gain K_q [m^3/(s V)] (0: the orifice law) and a
    first-order valve's time constant tau_v [s] (0: the second-order valve)."""

    supply_pressure: float
    return_pressure: float
    piston_area: float
    mid_volume: float
    bulk_modulus: float
    valve_coefficient: float
    leakage: float
    valve_omega: float
    valve_damping: float
    viscous_friction: float
    coulomb_friction: float
    friction_velocity: float
    transition_pressure2: float
    relief_conductance: float
    cavitation_pressure: float
    flow_gain: float = 0.0
    valve_time_constant: float = 0.0


class ServoState(NamedTuple):
    """The actuator's states, in their order in the kernels' state
    (`twin.kernels.state.StateLayout.servo`) and in `twin.servo.loop.servo_plant`'s: the spool's
    ``valve_opening`` [-] and ``valve_opening_rate`` [1/s], the chamber pressures ``pressure_a``,
    ``pressure_b`` [Pa] (floats, or arrays of a run's samples)."""

    valve_opening: float
    valve_opening_rate: float
    pressure_a: float
    pressure_b: float


@dataclass(frozen=True)
class Servo:
    """The servo-hydraulic actuator and its controller (the facility file's ``[servo]``).

    supply_pressure P_s, return_pressure P_r [Pa]; piston_area A [m^2]; half_stroke: the piston's
    travel from mid-stroke to either end cap [m]; dead_volume: each chamber's oil at its end cap
    (hoses, manifold) [m^3]; bulk_modulus beta [Pa] (effective: oil, hoses, entrained air);
    the valve's flow law, one of: the orifice law's rated_flow Q_r [m^3/s] through one land at
    full opening and the rated_pressure_drop dp_r [Pa] across it, or a linear valve's
    flow_gain K_q [m^3/(s V)] (its command in volts; module docstring); leakage C_l across the
    piston [m^3/(s Pa)]; the spool, one of: second order, valve_frequency [Hz] and
    valve_damping [-] (50 Hz and 0.7 when neither valve's parameters are given), or first
    order, valve_time_constant [s]; valve_delay [s] of the spool; viscous_friction [N s/m],
    coulomb_friction [N] of the seals, smoothed over friction_velocity [m/s];
    transition_pressure p_t of the orifice law [Pa]; relief_conductance G of the
    anti-cavitation and relief valves [m^3/(s Pa)]; cavitation_pressure: the absolute pressure
    below which the oil's effective bulk modulus falls in proportion (`cavitation_factor`)
    [Pa]; controller_rate [Hz] (at most `MAX_CONTROLLER_RATE`); pressure_highpass: the corner
    of the differential pressure's high-pass [Hz]; flow_compensation: 1 to divide the command
    by the load's flow factor (`twin.servo.controller.flow_compensation`), 0 not to (default 1
    with the orifice law; a linear valve's flow does not depend on the load: 0); gains
    (`ServoGains`, in `command_unit` per unit of each signal; None: `twin.default_tuning`'s,
    which `twin.simulate` and `twin.linearize` use then).

    The valve may not be faster than the controller's Nyquist frequency (``valve_frequency``,
    or a first-order valve's corner ``1 / (2 pi valve_time_constant)``, ``<= controller_rate /
    2``): the spool follows the held command, a staircase of the controller's
    period, and a spool faster than half the rate follows its steps rather than the command
    the controller can shape (nor could the controller read, let alone damp, a mode there); nor
    may it wait more than `MAX_DELAY_PERIODS` periods. The pressure high-pass's corner lies below
    that Nyquist frequency too, and the cavitation pressure below the supply.
    """

    supply_pressure: float
    return_pressure: float
    piston_area: float
    half_stroke: float
    dead_volume: float
    bulk_modulus: float
    rated_flow: float | None = None
    rated_pressure_drop: float | None = None
    leakage: float = 0.0
    valve_frequency: float | None = None
    valve_damping: float | None = None
    valve_delay: float = 0.0
    viscous_friction: float = 0.0
    coulomb_friction: float = 0.0
    friction_velocity: float = 0.01
    transition_pressure: float = 1e5
    relief_conductance: float = 0.0
    cavitation_pressure: float = 1e5
    controller_rate: float = 1024.0
    pressure_highpass: float = 0.5
    flow_compensation: float | None = None
    flow_gain: float | None = None
    valve_time_constant: float | None = None
    gains: ServoGains | None = None

    def __post_init__(self):
        self._resolve_variants()
        for f in fields(self):
            if f.name == "gains":
                continue
            value = getattr(self, f.name)
            if value is None:  # the other valve's parameter
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f"servo: {f.name} = {value!r} must be a finite number >= 0 [{SERVO_UNITS[f.name]}]")
        positive = ("supply_pressure", "piston_area", "half_stroke", "bulk_modulus", "rated_flow",
                    "rated_pressure_drop", "flow_gain", "valve_frequency", "valve_damping", "valve_time_constant",
                    "friction_velocity", "transition_pressure", "cavitation_pressure", "controller_rate")
        for name in positive:
            if getattr(self, name) is not None and not getattr(self, name) > 0:
                raise ValueError(f"servo: {name} = {getattr(self, name)!r} must be > 0 [{SERVO_UNITS[name]}]")
        if self.flow_compensation not in (0.0, 1.0):
            raise ValueError(f"servo: flow_compensation = {self.flow_compensation!r} must be 1 (on) or 0 (off)")
        if self.flow_gain is not None and self.flow_compensation:
            raise ValueError("servo: flow_compensation = 1 with flow_gain (a linear valve): its flow does not depend "
                             "on the load, there is nothing to compensate; give 0 or leave it out")
        if not self.supply_pressure > self.return_pressure:
            raise ValueError(f"servo: supply_pressure = {self.supply_pressure!r} Pa must exceed "
                             f"return_pressure = {self.return_pressure!r} Pa")
        if not self.cavitation_pressure < self.supply_pressure:
            raise ValueError(f"servo: cavitation_pressure = {self.cavitation_pressure!r} Pa lies outside the accepted "
                             f"range (0, supply_pressure = {self.supply_pressure!r} Pa): the oil releases its air "
                             "well below the supply (about atmospheric pressure)")
        if self.controller_rate > MAX_CONTROLLER_RATE:
            raise ValueError(f"servo: controller_rate = {self.controller_rate!r} Hz lies outside the accepted range "
                             f"(0, {MAX_CONTROLLER_RATE:g}] Hz (no shaking-table controller ticks faster; "
                             "a unit slip?)")
        nyquist = 0.5 * self.controller_rate
        if self.valve_time_constant is None and self.valve_frequency > nyquist:
            raise ValueError(f"servo: valve_frequency = {self.valve_frequency!r} Hz lies outside the accepted range "
                             f"(0, {nyquist:g}] Hz: a valve faster than the controller's Nyquist frequency "
                             f"(controller_rate / 2, controller_rate = {self.controller_rate!r} Hz) follows the steps "
                             "of its held command")
        if self.valve_time_constant is not None and self.valve_time_constant * math.pi * self.controller_rate < 1.0:
            raise ValueError(f"servo: valve_time_constant = {self.valve_time_constant!r} s lies outside the accepted "
                             f"range [{1.0 / (math.pi * self.controller_rate):g}, inf) s: a first-order valve whose "
                             "corner 1 / (2 pi valve_time_constant) lies past the controller's Nyquist frequency "
                             f"(controller_rate / 2, controller_rate = {self.controller_rate!r} Hz) follows the steps "
                             "of its held command")
        if not self.pressure_highpass < nyquist:
            raise ValueError(f"servo: pressure_highpass = {self.pressure_highpass!r} Hz lies outside the accepted range "
                             f"(0, {nyquist:g}) Hz: a digital filter's corner lies below the controller's Nyquist "
                             f"frequency (controller_rate / 2, controller_rate = {self.controller_rate!r} Hz)")
        longest = MAX_DELAY_PERIODS / self.controller_rate
        if self.valve_delay > longest:
            raise ValueError(f"servo: valve_delay = {self.valve_delay!r} s lies outside the accepted range "
                             f"[0, {longest:g}] s ({MAX_DELAY_PERIODS} controller periods at "
                             f"controller_rate = {self.controller_rate!r} Hz; a valve's delay is a few milliseconds)")
        if self.valve_time_constant is not None and self.valve_time_constant > MAX_VALVE_TIME_CONSTANT:
            raise ValueError(f"servo: valve_time_constant = {self.valve_time_constant!r} s lies outside the accepted "
                             f"range (0, {MAX_VALVE_TIME_CONSTANT:g}] s (a servo-valve answers in milliseconds; "
                             "a unit slip?)")
        if self.valve_time_constant is None and self.valve_damping > MAX_VALVE_DAMPING:
            raise ValueError(f"servo: valve_damping = {self.valve_damping!r} lies outside the accepted range "
                             f"(0, {MAX_VALVE_DAMPING:g}] [-] (a damping ratio: a spool's is 0.5-1; a percentage?)")
        if self.friction_velocity < MIN_FRICTION_VELOCITY:
            raise ValueError(f"servo: friction_velocity = {self.friction_velocity!r} m/s lies outside the accepted "
                             f"range [{MIN_FRICTION_VELOCITY:g}, inf) m/s: the Coulomb friction smoothed over less "
                             "is a step no integrator steps through")
        if not self.coulomb_friction < self.max_force:
            raise ValueError(f"servo: coulomb_friction = {self.coulomb_friction!r} N lies outside the accepted range "
                             f"[0, {self.max_force:.6g}) N: the seals would hold the piston against the actuator's "
                             "stall force piston_area (supply_pressure - return_pressure)")
        if not self.leakage * self.pressure_span < self.no_load_flow:
            raise ValueError(f"servo: leakage = {self.leakage!r} m^3/(s Pa) lies outside the accepted range [0, "
                             f"{self.no_load_flow / self.pressure_span:.6g}) m^3/(s Pa): across the supply-return "
                             "span it would pass more than the valve's no-load flow, and no pressure would build")
        if self.gains is None:
            return
        if not isinstance(self.gains, ServoGains):
            raise ValueError(f"servo: gains = {self.gains!r} must be a ServoGains or None")

    def _resolve_variants(self):
        """The valve's law and order from the parameters given (both of either refused, naming
        the fields); the second-order valve's and the flow compensation's defaults set."""
        if self.valve_time_constant is None:
            for name, default in _SECOND_ORDER_DEFAULTS.items():
                if getattr(self, name) is None:
                    object.__setattr__(self, name, default)
        else:
            both = [name for name in _SECOND_ORDER_DEFAULTS if getattr(self, name) is not None]
            if both:
                raise ValueError(f"servo: valve_time_constant (a first-order valve) and {' and '.join(both)} (a "
                                 "second-order valve) are both given: give one valve's parameters")
        orifice_law = [name for name in ("rated_flow", "rated_pressure_drop") if getattr(self, name) is not None]
        if self.flow_gain is not None and orifice_law:
            raise ValueError(f"servo: flow_gain (a linear valve) and {' and '.join(orifice_law)} (the orifice law) are "
                             "both given: give one valve law")
        if self.flow_gain is None and len(orifice_law) < 2:
            missing = [name for name in ("rated_flow", "rated_pressure_drop") if name not in orifice_law]
            raise ValueError(f"servo: missing field(s) {', '.join(repr('servo.' + n) for n in missing)}: the orifice "
                             "law needs rated_flow and rated_pressure_drop (a linear valve: flow_gain instead)")
        if self.flow_compensation is None:
            object.__setattr__(self, "flow_compensation", 0.0 if self.flow_gain is not None else 1.0)

    @classmethod
    def from_values(cls, values: dict, *, command_unit: str | None = None) -> "Servo":
        """From a flat mapping of `SERVO_UNITS` names to SI values (the facility file's), gains:
        all seven of the three-variable law, displacement_gain alone (displacement-only
        control), or none (then `twin.default_tuning`'s are used); displacement_integral_gain
        beside either makes the displacement loop PI. ``command_unit``: the gains' command unit
        as the file gave it (`COMMAND_UNITS`), which must be the valve's (`command_unit`)."""
        given = [k for k in _GAIN_KEYS if k in values]
        integral = _INTEGRAL_KEY[0] in values
        displacement_only = given == ["displacement_gain"]
        if (given and len(given) < len(_GAIN_KEYS) and not displacement_only) or (integral and not given):
            missing = [k for k in _GAIN_KEYS if k not in values]
            raise ValueError(f"gains {given + [_INTEGRAL_KEY[0]] * integral} are given but not {missing}: give all "
                             "seven gains or none (none: twin.default_tuning's), or displacement_gain alone "
                             "(displacement-only control; with displacement_integral_gain: PI)")
        gains = {_GAIN_KEYS[k]: v for k, v in values.items() if k in _GAIN_KEYS}
        if integral:
            gains[_INTEGRAL_KEY[1]] = values[_INTEGRAL_KEY[0]]
        servo = cls(**{k: v for k, v in values.items() if k not in _GAIN_KEYS and k != _INTEGRAL_KEY[0]},
                    gains=ServoGains(**gains) if gains else None)
        if gains and command_unit is not None and command_unit != servo.command_unit:
            valve = ("flow_gain (a linear valve) takes volts" if servo.flow_gain is not None else
                     "the orifice law (rated_flow, rated_pressure_drop) takes a normalised opening (+-1 full open)")
            raise ValueError(f"the gains ({', '.join(given + [_INTEGRAL_KEY[0]] * integral)}) are given per "
                             f"{'volt' if command_unit == 'V' else 'unit of normalised valve opening'}, but "
                             f"{valve}: give them in {servo.units['displacement_gain']} (and alike)"
                             + (", or the valve's flow_gain [m^3/(s V)]" if command_unit == "V" else ""))
        return servo

    def values(self) -> dict:
        """The flat mapping of `SERVO_UNITS` names to SI values that `from_values` reads back
        (the parameters of the servo's valve law and order; the gains only when set, the
        displacement gain alone when the other six are 0)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)
                  if f.name != "gains" and getattr(self, f.name) is not None}
        if self.gains is not None:
            keys = list(_GAIN_KEYS) if self.control_law == "three-variable" else ["displacement_gain"]
            values.update({key: getattr(self.gains, _GAIN_KEYS[key]) for key in keys})
            if self.gains.displacement_integral:
                values[_INTEGRAL_KEY[0]] = self.gains.displacement_integral
        return values

    def with_gains(self, gains: ServoGains) -> "Servo":
        """A copy with ``gains``."""
        return replace(self, gains=gains)

    # --- derived ---------------------------------------------------------------------------
    @property
    def command_unit(self) -> str:
        """The valve command's unit (`COMMAND_UNITS`): "V" for a linear valve, "1" (the
        normalised opening) for the orifice law."""
        return "V" if self.flow_gain is not None else "1"

    @property
    def units(self) -> dict:
        """Each parameter's SI unit, the gains' in `command_unit` (`servo_units`)."""
        return servo_units(self.command_unit)

    @property
    def command_limit(self) -> float:
        """The held command's saturation [`command_unit`]: 1 (full opening) for the orifice
        law's valve, none (inf) for a linear valve."""
        return math.inf if self.flow_gain is not None else 1.0

    @property
    def valve_order(self) -> int:
        """1 (valve_time_constant) or 2 (valve_frequency, valve_damping)."""
        return 1 if self.valve_time_constant is not None else 2

    @property
    def control_law(self) -> str | None:
        """"displacement" (P, or PI with an integral gain: every other gain 0),
        "three-variable", or None (no gains: `twin.default_tuning`'s)."""
        if self.gains is None:
            return None
        others = (getattr(self.gains, name) for key, name in _GAIN_KEYS.items() if key != "displacement_gain")
        return "three-variable" if any(others) else "displacement"

    @property
    def valve_flow_gain(self) -> float:
        """K_q, the valve's flow per unit command at null and no load [m^3/s per
        `command_unit`]: flow_gain, or the orifice law's `no_load_flow` (its flow at no load is
        linear in the opening)."""
        return self.flow_gain if self.flow_gain is not None else self.no_load_flow

    @property
    def mid_volume(self) -> float:
        """V_0, each chamber's volume at mid-stroke [m^3]."""
        return self.piston_area * self.half_stroke + self.dead_volume

    @property
    def mid_pressure(self) -> float:
        """(P_s + P_r) / 2 [Pa]: both chambers' pressure with the valve at null and no load."""
        return 0.5 * (self.supply_pressure + self.return_pressure)

    @property
    def pressure_span(self) -> float:
        """P_s - P_r [Pa]: the pressure the valve has to spend on a load and its lands."""
        return self.supply_pressure - self.return_pressure

    @property
    def oil_column_stiffness(self) -> float:
        """4 beta A^2 / V_t at mid-stroke, V_t = 2 V_0 [N/m] (the two chambers in series)."""
        return 4.0 * self.bulk_modulus * self.piston_area ** 2 / (2.0 * self.mid_volume)

    @property
    def no_load_flow(self) -> float:
        """Flow at full opening with no load, both chambers at `mid_pressure` [m^3/s] (a linear
        valve has no full opening: inf)."""
        if self.flow_gain is not None:
            return math.inf
        return self.rated_flow * math.sqrt(0.5 * self.pressure_span / self.rated_pressure_drop)

    @property
    def no_load_velocity(self) -> float:
        """The stroke rate at full opening and no load, `no_load_flow` / A [m/s] (inf for a
        linear valve)."""
        return self.no_load_flow / self.piston_area

    @property
    def max_force(self) -> float:
        """A (P_s - P_r), the stall force [N]."""
        return self.piston_area * self.pressure_span

    def pressure_range(self) -> tuple:
        """``(mid_pressure, pressure_span / 2)`` [Pa]: a chamber's excursion from the first
        reaching the second is a chamber at supply or return."""
        return self.mid_pressure, 0.5 * self.pressure_span

    def numbers(self) -> ServoNumbers:
        """The actuator's numbers as the kernels take them (`ServoNumbers`)."""
        return ServoNumbers(
            supply_pressure=self.supply_pressure, return_pressure=self.return_pressure, piston_area=self.piston_area,
            mid_volume=self.mid_volume, bulk_modulus=self.bulk_modulus,
            valve_coefficient=0.0 if self.flow_gain is not None else self.rated_flow / math.sqrt(self.rated_pressure_drop),
            leakage=self.leakage,
            valve_omega=0.0 if self.valve_order == 1 else 2.0 * math.pi * self.valve_frequency,
            valve_damping=0.0 if self.valve_order == 1 else self.valve_damping,
            viscous_friction=self.viscous_friction, coulomb_friction=self.coulomb_friction,
            friction_velocity=self.friction_velocity,
            transition_pressure2=self.transition_pressure * self.transition_pressure,
            relief_conductance=self.relief_conductance, cavitation_pressure=self.cavitation_pressure,
            flow_gain=self.flow_gain or 0.0, valve_time_constant=self.valve_time_constant or 0.0)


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


def seal_friction(viscous, coulomb, velocity_scale, stroke_rate):
    """The seals' friction force [N] against the stroke rate [m/s] (a float, or an array):
    ``c_f Q4' + F_c tanh(Q4' / v_f)`` with ``viscous`` c_f [N s/m], ``coulomb`` F_c [N] and
    ``velocity_scale`` v_f [m/s]."""
    tanh = math.tanh if isinstance(stroke_rate, float) else np.tanh
    return viscous * stroke_rate + coulomb * tanh(stroke_rate / velocity_scale)


def servo_rates(n, stroke, stroke_rate, x, xd, pa, pb, command):
    """The actuator at one state, on plain floats (the Python kernel's hot path).

    n : `ServoNumbers` (`Servo.numbers`); stroke Q4 [m] and its rate [m/s]; spool x and its
    rate [`Servo.command_unit`, per s]; chamber pressures [Pa]; command: the held, saturated
    valve command [`Servo.command_unit`].
    Returns ``(force [N] on the table along the slide, x', x'', p_A', p_B', powers, flows)`` with
    the powers [W] ``(hydraulic supply, valve throttling, leakage, oil compression, seal
    friction)`` and the valve's flows into the chambers ``(Q_A, Q_B)`` [m^3/s]; a first-order
    valve's ``x'' = 0`` (its rate state stays 0).
    """
    Ps, Pr, A, V0, beta, Kv, Cl, wv, zv, cv, Fc, vf, pt2, G, pc, Kq, tv = n
    if tv > 0.0:  # first-order valve
        xd, xdd = (command - x) / tv, 0.0
    else:
        xdd = wv * wv * (command - x) - 2.0 * zv * wv * xd
    if Kq > 0.0:  # linear valve: no stop, flows whatever the pressures
        opening, qa, qb = x, Kq * x, -Kq * x
    else:
        opening = x if -1.0 <= x <= 1.0 else (1.0 if x > 1.0 else -1.0)
    if opening >= 0.0:  # supply -> A, B -> return
        if Kq == 0.0:
            qa = Kv * opening * orifice(Ps - pa, pt2)
            qb = -Kv * opening * orifice(pb - Pr, pt2)
        supply = Ps * qa + Pr * qb
        throttling = (Ps - pa) * qa + (Pr - pb) * qb
    else:  # A -> return, supply -> B
        if Kq == 0.0:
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
    friction = seal_friction(cv, Fc, vf, stroke_rate)
    force = A * (pa - pb) - friction
    powers = (supply, throttling, leak * (pa - pb), pa * na + pb * nb, friction * stroke_rate)
    return force, xd, xdd, pad, pbd, powers, (qa, qb)


def piston_force(servo: Servo, stroke_rate, pa, pb):
    """The actuator's force on the table along the slide [N], ``A (p_A - p_B)`` less the
    `seal_friction` (arrays or floats; `servo_rates`' force)."""
    friction = seal_friction(servo.viscous_friction, servo.coulomb_friction, servo.friction_velocity, stroke_rate)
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
        nodes, weights = _quadrature("hermite_e", 80)
        mean = float(weights @ (1.0 / np.cosh(ratio * nodes) ** 2)) / math.sqrt(2.0 * math.pi)
    else:  # over u = v / v_f, where sech^2 lives (|u| < 40 holds it to 1e-34)
        nodes, weights = _quadrature("legendre", 400)
        u = 40.0 * nodes
        mean = float(40.0 * weights @ (np.exp(-0.5 * (u / ratio) ** 2) / np.cosh(u) ** 2)) / (ratio * math.sqrt(2.0 * math.pi))
    return servo.viscous_friction + servo.coulomb_friction / vf * mean


@lru_cache(maxsize=None)
def _quadrature(kind: str, n: int) -> tuple:
    """Gauss nodes and weights of numpy's ``kind`` ("legendre", "hermite_e"), computed once (400
    Legendre nodes cost a quarter of a second, a fit linearises hundreds of times)."""
    if kind == "legendre":
        return np.polynomial.legendre.leggauss(n)
    return np.polynomial.hermite_e.hermegauss(n)
