"""The facility's value types, shared by the `Facility` class and its readers, and its error
(`twin.errors`)."""
from __future__ import annotations

import re
from dataclasses import dataclass

from ..errors import FacilityError

__all__ = ["FacilityError", "Limits", "PayloadInertia", "Sensor", "Specimen"]


@dataclass(frozen=True)
class Limits:
    """Facility capacities; ``None`` where unknown (that check is then skipped).

    stroke [m] and velocity [m/s] of the table relative to the reaction mass (|Q4|, |Q4'|; on a
    rigid foundation relative to the floor); acceleration [m/s^2], the table's absolute
    horizontal acceleration; actuator_force [N]; overturning_moment [N m] of the specimen on
    the top plate (`twin.Result.overturning_moment`): what the table's bearings must carry into
    the reaction mass, or on a rigid foundation into the floor, whose own capacity is not
    modelled.
    """

    stroke: float | None = None
    velocity: float | None = None
    acceleration: float | None = None
    actuator_force: float | None = None
    overturning_moment: float | None = None


# the unit of each limit, for the facility file's schema and the parameters' messages
LIMIT_UNITS = {"stroke": "m", "velocity": "m/s", "acceleration": "m/s^2", "actuator_force": "N",
               "overturning_moment": "N m"}


MAX_SENSOR_DISTANCE = 100.0
"""How far from the reaction mass's centre a sensor may sit, along either axis [m]: four times
the 24 m EUCENTRE block; further is a unit slip (mm for m)."""


@dataclass(frozen=True)
class Sensor:
    """A point of the reaction mass where motion is recorded.

    position : (x, y) in the reaction-mass frame, about its centre of gravity [m].
    """

    name: str
    label: str
    position: tuple[float, float]

    def __post_init__(self):
        # its channels NAME_acc_x, ... are CSV columns beside the table's own table_acc_x, table_acc_y
        if not (isinstance(self.name, str) and re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", self.name)) \
                or self.name.lower() == "table":
            raise FacilityError(f"sensor name {self.name!r}: a name is a letter, then letters, digits or '_' (its "
                                "channels NAME_acc_x, ... are CSV columns), and not 'table' (the table's own "
                                "table_acc_x, table_acc_y)")
        if not all(abs(v) <= MAX_SENSOR_DISTANCE for v in self.position):
            raise FacilityError(f"sensor {self.name!r}: position = {self.position!r} m lies outside the accepted range "
                                f"+-{MAX_SENSOR_DISTANCE:g} m of the reaction mass's centre (a unit slip, mm?)")


@dataclass(frozen=True)
class PayloadInertia:
    """The rigid payload's inertia: the payload fixed to the table (the URDF's link ``specimen``
    on a fixed joint), `Facility.payload`. (A flexible specimen is a structure,
    `Facility.structure`.)

    mass [kg]; centre_of_mass (x, y) and plate_point (x, y), the point of the top plate
    below the specimen, both in the table joint's frame [m]; inertia about its centre of
    mass, about z [kg m^2].
    """

    mass: float
    centre_of_mass: tuple[float, float]
    plate_point: tuple[float, float]
    inertia: float


Specimen = PayloadInertia
"""Deprecated name of `PayloadInertia`."""
