"""Units: each unit string the twin reads, its dimension and its factor to SI; standard gravity.

`UNITS` maps a unit (as the twin writes it: ``m/s^2``, ``kN m``, ``deg/s``) to a `Unit`
(dimension, factor: a value in that unit times the factor is in SI); `SI` names the SI unit of
each dimension; `ALIASES` are other spellings of the same units. `unit` looks one up. Readers
(measurements, records, the paper's tables, plots) name the column, file or field themselves when
a unit is unknown.
"""
from __future__ import annotations

import math
from typing import NamedTuple

__all__ = ["ALIASES", "G", "SI", "UNITS", "Unit", "unit"]

G = 9.80665
"""Standard gravity [m/s^2] (CGPM 1901): the unit ``g``, records given in g."""


class Unit(NamedTuple):
    """A unit's ``dimension`` (a key of `SI`) and ``factor`` to SI [SI unit per unit]."""

    dimension: str
    factor: float


UNITS = {
    "s": Unit("time", 1.0), "ms": Unit("time", 1e-3),
    "m": Unit("length", 1.0), "mm": Unit("length", 1e-3), "cm": Unit("length", 1e-2), "um": Unit("length", 1e-6),
    "m/s": Unit("velocity", 1.0), "mm/s": Unit("velocity", 1e-3), "cm/s": Unit("velocity", 1e-2),
    "m/s^2": Unit("acceleration", 1.0), "mm/s^2": Unit("acceleration", 1e-3), "cm/s^2": Unit("acceleration", 1e-2),
    "gal": Unit("acceleration", 1e-2), "g": Unit("acceleration", G),
    "rad": Unit("angle", 1.0), "mrad": Unit("angle", 1e-3), "urad": Unit("angle", 1e-6),
    "deg": Unit("angle", math.pi / 180),
    "rad/s": Unit("angular velocity", 1.0), "mrad/s": Unit("angular velocity", 1e-3),
    "deg/s": Unit("angular velocity", math.pi / 180),
    "rad/s^2": Unit("angular acceleration", 1.0), "mrad/s^2": Unit("angular acceleration", 1e-3),
    "deg/s^2": Unit("angular acceleration", math.pi / 180),
    "N": Unit("force", 1.0), "kN": Unit("force", 1e3), "MN": Unit("force", 1e6),
    "N m": Unit("moment", 1.0), "kN m": Unit("moment", 1e3), "MN m": Unit("moment", 1e6),
    "Pa": Unit("pressure", 1.0), "kPa": Unit("pressure", 1e3), "MPa": Unit("pressure", 1e6),
    "bar": Unit("pressure", 1e5),
    "1": Unit("dimensionless", 1.0), "-": Unit("dimensionless", 1.0),
    "m^3/s": Unit("flow", 1.0), "l/min": Unit("flow", 1e-3 / 60),
}
SI = {"time": "s", "length": "m", "velocity": "m/s", "acceleration": "m/s^2", "angle": "rad",
      "angular velocity": "rad/s", "angular acceleration": "rad/s^2", "force": "N", "moment": "N m",
      "pressure": "Pa", "dimensionless": "1", "flow": "m^3/s"}
ALIASES = {"m/s2": "m/s^2", "cm/s2": "cm/s^2", "mm/s2": "mm/s^2", "m/s/s": "m/s^2", "cm/s/s": "cm/s^2",
           "mm/s/s": "mm/s^2", "Nm": "N m", "kNm": "kN m", "MNm": "MN m", "rad/s2": "rad/s^2", "µm": "um",
           "μm": "um"}


def unit(text: str) -> Unit | None:
    """The `Unit` of ``text`` (a key of `UNITS` or of `ALIASES`, blanks around it ignored);
    None when unknown."""
    text = text.strip()
    return UNITS.get(ALIASES.get(text, text))
