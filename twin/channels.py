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

__all__ = ["COORDINATES", "Channel", "SI_UNITS", "channels", "coordinates", "dimension"]

# The paper's generalised coordinates and their units: the reaction mass's centre of gravity
# (Q1, Q2) [m], its rotation (Q3) [rad], the table along the slide (Q4) [m].
COORDINATES = ("Q1", "Q2", "Q3", "Q4")
_COORDINATE_UNITS = {"Q1": "m", "Q2": "m", "Q3": "rad", "Q4": "m"}

# dimension -> its SI unit (every channel's unit is one of these)
SI_UNITS = {"time": "s", "length": "m", "velocity": "m/s", "acceleration": "m/s^2", "angle": "rad",
            "angular velocity": "rad/s", "angular acceleration": "rad/s^2", "force": "N", "moment": "N m",
            "pressure": "Pa", "dimensionless": "1", "flow": "m^3/s"}
_DIMENSION = {unit: name for name, unit in SI_UNITS.items()}
# a coordinate's unit -> the units of its rate and its acceleration
_RATES = {"m": ("m/s", "m/s^2"), "rad": ("rad/s", "rad/s^2")}


@dataclass(frozen=True)
class Channel:
    """One channel: ``name``, its SI ``unit``, its ``dimension`` (a key of `SI_UNITS`) and a
    short ``description``."""

    name: str
    unit: str
    description: str

    @property
    def dimension(self) -> str:
        return _DIMENSION[self.unit]


# The channels every run has after the coordinates and the drive's own, in their order.
_RUN = (("actuator_force", "N", "actuator force, + on the table along the slide"),
        ("overturning_moment", "N m", "overturning moment the table exerts on the reaction mass"),
        ("table_acc_x", "m/s^2", "table's absolute acceleration, world x"),
        ("table_acc_y", "m/s^2", "table's absolute acceleration, world y"),
        ("reference_acc", "m/s^2", "reference (record x scale) acceleration"),
        ("reference_stroke", "m", "reference stroke: the exact double integral of reference_acc"))
_SERVO = (("valve_command", "1", "controller's command to the servo-valve (saturates at +-1)"),
          ("valve_opening", "1", "servo-valve spool opening (+-1 full open)"),
          ("pressure_a", "Pa", "pressure in chamber A"),
          ("pressure_b", "Pa", "pressure in chamber B"),
          ("flow_a", "m^3/s", "flow into chamber A"),
          ("flow_b", "m^3/s", "flow into chamber B"))
_FLOOR = (("floor_{i}_disp", "m", "floor {i} relative to the table's top plate along the stroke"),
          ("floor_{i}_acc", "m/s^2", "floor {i} absolute acceleration along the stroke"),
          ("storey_{i}_force", "N", "force storey {i} resists its drift with"))
_SPECIMEN = (("base_acc", "m/s^2", "top plate's absolute acceleration along the stroke"),
             ("base_shear", "N", "specimen's base shear"),
             ("specimen_moment", "N m", "moment the top plate exerts on the specimen"))
_SENSOR = (("{s}_vel_{a}", "m/s", "sensor {s}'s velocity, world {a}"),
           ("{s}_acc_{a}", "m/s^2", "sensor {s}'s acceleration, world {a}"))

# name patterns -> unit, for names met before the facility is known (`dimension`); a sensor's
# or a joint's name is any word
_PATTERNS = tuple((re.compile(p), unit) for p, unit in (
    (r"Q[124]", "m"), (r"Q3", "rad"), (r"Q[124]_dot", "m/s"), (r"Q3_dot", "rad/s"),
    (r"Q[124]_ddot", "m/s^2"), (r"Q3_ddot", "rad/s^2"),
    *((re.escape(name), unit) for name, unit, _ in (*_RUN, *_SERVO, *_SPECIMEN)),
    *((template.replace("{i}", r"\d+"), unit) for template, unit, _ in _FLOOR),
    *((template.format(s=r"\w+", a="[xy]"), unit) for template, unit, _ in _SENSOR),
    (r"t|time", "s")))


def coordinates(facility) -> tuple:
    """The `Channel` of each coordinate of ``facility``'s Q: Q1..Q4, then each joint below the
    table by its URDF name, [m] for a prismatic joint, [rad] for a revolute one."""
    from .dynamics import TABLE_JOINT

    model = facility.model
    extra = [(model.names[j], "m" if model.joints[j].shortname().startswith("JointModelP") else "rad")
             for j in range(TABLE_JOINT + 1, model.njoints)]
    described = [(name, _COORDINATE_UNITS[name], f"the paper's {name}") for name in COORDINATES]
    described += [(name, unit, f"joint {name}'s coordinate") for name, unit in extra]
    return tuple(Channel(*c) for c in described)


def channels(facility, *, servo: bool = False) -> dict:
    """name -> `Channel` of every history a run of ``facility`` has, in `twin.Result.channels`'
    order; ``servo``: the run is driven by the closed-loop servo (its valve and chamber channels)."""
    out = []
    coords = coordinates(facility)
    for c in coords:
        rate, acceleration = _RATES[c.unit]
        out += [c, Channel(f"{c.name}_dot", rate, f"rate of {c.name}"),
                Channel(f"{c.name}_ddot", acceleration, f"acceleration of {c.name}")]
    units = [c.unit for c in coords]
    for index, element in facility.resolved_elements.hysteretic:
        out.append(Channel(f"{element.joint}_z", units[index], f"Bouc-Wen variable of joint {element.joint}"))
    floors = _floors(facility.structure)
    for i in range(1, floors + 1):
        out += [Channel(t.format(i=i), unit, d.format(i=i)) for t, unit, d in _FLOOR]
    if floors:
        out += [Channel(*c) for c in _SPECIMEN]
    if servo:
        out += [Channel(*c) for c in _SERVO]
    out += [Channel(*c) for c in _RUN]
    for name in facility.sensors:
        for axis in "xy":
            out += [Channel(t.format(s=name, a=axis), unit, d.format(s=name, a=axis)) for t, unit, d in _SENSOR]
    return {c.name: c for c in out}


def dimension(name: str) -> str | None:
    """The dimension a channel called ``name`` has, from its name alone (None: no channel of
    the twin is called so)."""
    for pattern, unit in _PATTERNS:
        if pattern.fullmatch(name):
            return _DIMENSION[unit]
    return None


def _floors(structure) -> int:
    """How many floors a flexible specimen reports: one per joint (a shear frame's storeys, a
    pier's one top)."""
    return 0 if structure is None else len(structure.joints)
