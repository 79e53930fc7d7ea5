"""The twin's channels: every history a run, a linear model, a measurement file, the estimator,
the plots and the command line can name, with its SI unit and physical dimension — one registry.

A channel is known two ways: for a given facility (`channels`: exactly the histories a run of
it has, in the order `twin.Result.channels` and ``response.csv`` list them), and by its name
alone (`dimension`: what a measurement file's column must measure, before the facility is
known). Both come from the same templates below, so a name and its unit are written once.

Names: the paper's coordinates Q1..Q4 and any joint below the table (its URDF name), each with
``_dot`` and ``_ddot``, about the static equilibrium; ``<joint>_z`` a Bouc-Wen spring's
hysteretic variable; ``<sensor>_vel_x|y`` and ``<sensor>_acc_x|y`` a sensor's world-frame
motion; ``table_acc_x|y`` the table's absolute acceleration; ``actuator_force`` (+ on the
table), ``overturning_moment``, ``reference_acc``, ``reference_stroke``; with the servo drive
the valve's and chambers' (``valve_command`` ... ``flow_b``); with a flexible specimen its
floors' (``floor_<i>_disp|acc``, ``storey_<i>_force``, ``base_acc``, ``base_shear``,
``specimen_moment``), floors counted from 1 at the bottom.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

from .coordinates import COORDINATES, coordinates
from .units import SI

__all__ = ["Channel", "channels", "dimension", "name_list"]

_DIMENSION = {unit: name for name, unit in SI.items()}  # every channel's unit is an SI one
# a coordinate's unit -> the units of its rate and its acceleration
_RATES = {"m": ("m/s", "m/s^2"), "rad": ("rad/s", "rad/s^2")}


@dataclass(frozen=True)
class Channel:
    """One channel: ``name``, its SI ``unit``, its ``dimension`` (a key of `twin.units.SI`), a short
    ``description``, and ``source``, where a run keeps its history: ``("q", i, order)`` the
    coordinate i about the equilibrium (order 0), its rate (1) or acceleration (2);
    ``("internal", j)`` the j-th internal state; ``("run", attribute, column)`` a `twin.Result`
    array (column None: one-dimensional); ``("sensor", name, attribute, axis)``;
    ``("specimen", attribute, floor)`` a `twin.specimens.SpecimenResponse` array (floor None:
    one-dimensional); ``("servo", attribute)`` a `twin.servo.ServoHistory` array."""

    name: str
    unit: str
    description: str
    source: tuple = ()

    @property
    def dimension(self) -> str:
        return _DIMENSION[self.unit]


# (name, unit, description, source) of the channels every run has after the coordinates and the
# drive's own, in their order
_RUN = (("actuator_force", "N", "actuator force, + on the table along the slide", ("run", "actuator_force", None)),
        ("overturning_moment", "N m", "overturning moment the table exerts on the reaction mass",
         ("run", "overturning_moment", None)),
        ("table_acc_x", "m/s^2", "table's absolute acceleration, world x", ("run", "table_acceleration", 0)),
        ("table_acc_y", "m/s^2", "table's absolute acceleration, world y", ("run", "table_acceleration", 1)),
        ("reference_acc", "m/s^2", "reference (record x scale) acceleration", ("run", "reference_acceleration", None)),
        ("reference_stroke", "m", "reference stroke: the exact double integral of reference_acc",
         ("run", "reference_stroke", None)))
_SERVO = (("valve_command", "1", "controller's command to the servo-valve (saturates at +-1)", ("servo", "command")),
          ("valve_opening", "1", "servo-valve spool opening (+-1 full open)", ("servo", "valve_opening")),
          ("pressure_a", "Pa", "pressure in chamber A", ("servo", "pressure_a")),
          ("pressure_b", "Pa", "pressure in chamber B", ("servo", "pressure_b")),
          ("flow_a", "m^3/s", "flow into chamber A", ("servo", "flow_a")),
          ("flow_b", "m^3/s", "flow into chamber B", ("servo", "flow_b")))
# what a channel means on a rigid foundation (`twin.coordinates.held_coordinates`), where it differs
_ON_RIGID_FLOOR = {
    **{name: f"the paper's {name}, held at 0 by the rigid foundation" for name in COORDINATES[:3]},
    "Q4": "the paper's Q4: the table's displacement relative to the rigid floor",
    "overturning_moment": "overturning moment of the specimen on the top plate, which the platen's bearings carry "
                          "into the rigid floor"}
# the command and spool of a linear valve (`twin.Servo.command_unit` "V") instead of _SERVO's
_LINEAR_VALVE = {"valve_command": "controller's command to the linear servo-valve, volts (no saturation)",
                 "valve_opening": "linear servo-valve's spool signal, volts (flow = flow_gain x this)"}
# a floor's, ``{i}`` counted from 1 at the bottom; the source's floor index from 0
_FLOOR = (("floor_{i}_disp", "m", "floor {i} relative to the table's top plate along the stroke", "displacement"),
          ("floor_{i}_acc", "m/s^2", "floor {i} absolute acceleration along the stroke", "floor_acceleration"),
          ("storey_{i}_force", "N", "force storey {i} resists its drift with", "storey_force"))
_SPECIMEN = (("base_acc", "m/s^2", "top plate's absolute acceleration along the stroke", "base_acceleration"),
             ("base_shear", "N", "specimen's base shear", "base_shear"),
             ("specimen_moment", "N m", "moment the top plate exerts on the specimen", "overturning_moment"))
_SENSOR = (("{s}_vel_{a}", "m/s", "sensor {s}'s velocity, world {a}", "velocity"),
           ("{s}_acc_{a}", "m/s^2", "sensor {s}'s acceleration, world {a}", "acceleration"))

# name patterns -> unit, for names met before the facility is known (`dimension`); a sensor's
# or a joint's name is any word
_PATTERNS = tuple((re.compile(p), unit) for p, unit in (
    (r"Q[124]", "m"), (r"Q3", "rad"), (r"Q[124]_dot", "m/s"), (r"Q3_dot", "rad/s"),
    (r"Q[124]_ddot", "m/s^2"), (r"Q3_ddot", "rad/s^2"),
    *((re.escape(name), unit) for name, unit, *_ in (*_RUN, *_SERVO, *_SPECIMEN)),
    *((template.replace("{i}", r"\d+"), unit) for template, unit, *_ in _FLOOR),
    *((template.format(s=r"\w+", a="[xy]"), unit) for template, unit, *_ in _SENSOR),
    (r"t|time", "s")))


def channels(facility, *, servo: bool = False) -> dict:
    """name -> `Channel` of every history a run of ``facility`` has, in `twin.Result.channels`'
    order; ``servo``: the run is driven by the closed-loop servo (its valve and chamber channels)."""
    out = []
    coords = coordinates(facility)
    rigid = facility.foundation == "rigid"
    for i, (name, unit) in enumerate(coords):
        what = f"the paper's {name}" if name in COORDINATES else f"joint {name}'s coordinate"
        what = _ON_RIGID_FLOOR.get(name, what) if rigid else what
        rate, acceleration = _RATES[unit]
        out += [Channel(name, unit, what, ("q", i, 0)), Channel(f"{name}_dot", rate, f"rate of {what}", ("q", i, 1)),
                Channel(f"{name}_ddot", acceleration, f"acceleration of {what}", ("q", i, 2))]
    for j, (index, element) in enumerate(facility.resolved_elements.hysteretic):
        out.append(Channel(f"{element.joint}_z", coords[index][1], f"Bouc-Wen variable of joint {element.joint}",
                           ("internal", j)))
    floors = 0 if facility.structure is None else len(facility.structure.joints)  # a pier: its one top
    for i in range(floors):
        out += [Channel(t.format(i=i + 1), unit, d.format(i=i + 1), ("specimen", a, i)) for t, unit, d, a in _FLOOR]
    if floors:
        out += [Channel(n, unit, d, ("specimen", a, None)) for n, unit, d, a in _SPECIMEN]
    if servo:
        volts = getattr(facility.servo, "command_unit", "1") == "V"  # a linear valve's command
        out += [Channel(*c) if not volts or c[1] != "1" else Channel(c[0], "V", _LINEAR_VALVE[c[0]], c[3])
                for c in _SERVO]
    out += [Channel(*c) if not (rigid and c[0] in _ON_RIGID_FLOOR) else Channel(c[0], c[1], _ON_RIGID_FLOOR[c[0]], c[3])
            for c in _RUN]
    for name in facility.sensors:
        for j, axis in enumerate("xy"):
            out += [Channel(t.format(s=name, a=axis), unit, d.format(s=name, a=axis), ("sensor", name, a, j))
                    for t, unit, d, a in _SENSOR]
    return {c.name: c for c in out}


def dimension(name: str) -> str | None:
    """The dimension a channel called ``name`` has, from its name alone (None: no channel of
    the twin is called so)."""
    for pattern, unit in _PATTERNS:
        if pattern.fullmatch(name):
            return _DIMENSION[unit]
    return None


def name_list(text: str) -> list:
    """The names of ``text``, one comma-separated string (the command line's form), blanks
    around them and empty items left out."""
    return [name.strip() for name in text.split(",") if name.strip()]
