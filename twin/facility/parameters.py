"""The arguments of `Facility.from_parameters`, checked in one place before any URDF is written.

Each refusal is a `FacilityError` that starts ``from_parameters:`` and names the argument (and
the index of an element row), shows the value and says what was expected, so no NumPy or
Pinocchio message reaches the user.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from numbers import Real

from ..force_elements import ElementSet
from .values import LIMIT_UNITS, FacilityError, Limits, Sensor

__all__ = ["checked_parameters"]

_WHERE = "from_parameters"


def checked_parameters(*, reaction_mass_mass, reaction_mass_inertia, table_mass, table_inertia, table_offset,
                       springs, dashpots, oil_column_stiffness, oil_column_damping, gravity, sensors, limits,
                       name) -> dict:
    """The arguments as plain floats, `ElementSet`, sensors and `Limits`, or a `FacilityError`."""
    masses = {label: _number(value, label, unit) for label, value, unit in
              (("reaction_mass_mass", reaction_mass_mass, "kg"), ("reaction_mass_inertia", reaction_mass_inertia, "kg m^2"),
               ("table_mass", table_mass, "kg"), ("table_inertia", table_inertia, "kg m^2"))}
    for label, value in masses.items():
        if not (math.isfinite(value) and value > 0):
            raise FacilityError(f"{_WHERE}: {label} = {value!r} must be finite and > 0")
    if not isinstance(name, str):
        raise FacilityError(f"{_WHERE}: name = {name!r} must be a str")
    return dict(
        masses,
        table_offset=_point(table_offset, "table_offset"),
        springs=_elements(springs, "springs", "k [N/m]"),
        dashpots=_elements(dashpots, "dashpots", "c [N s/m]"),
        oil_column_stiffness=_number(oil_column_stiffness, "oil_column_stiffness", "N/m"),
        oil_column_damping=_number(oil_column_damping, "oil_column_damping", "N s/m"),
        gravity=_number(gravity, "gravity", "m/s^2"),
        sensors=_sensors(sensors),
        limits=_limits(limits),
        name=name,
    )


def _is_number(value) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool)


def _number(value, label, unit) -> float:
    if not _is_number(value):
        raise FacilityError(f"{_WHERE}: {label} = {value!r} must be a number [{unit}]")
    return float(value)


def _point(value, label) -> tuple[float, float]:
    """(x, y) [m]: two finite numbers."""
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__len__") or len(value) != 2 \
            or not all(_is_number(v) and math.isfinite(v) for v in value):
        raise FacilityError(f"{_WHERE}: {label} = {value!r}: expected (x, y), two finite numbers [m]")
    return float(value[0]), float(value[1])


def _elements(rows, label, coefficient) -> ElementSet:
    """Rows (x [m], y [m], angle [rad], coefficient) of four numbers; ElementSet checks the values."""
    if isinstance(rows, (str, bytes, Mapping)) or not hasattr(rows, "__iter__"):
        raise FacilityError(f"{_WHERE}: {label} = {rows!r}: expected a sequence of rows "
                            f"(x [m], y [m], angle [rad], {coefficient})")
    rows = list(rows)
    for i, row in enumerate(rows):
        if isinstance(row, (str, bytes, Mapping)) or not hasattr(row, "__len__") or len(row) != 4 \
                or not all(_is_number(v) for v in row):
            raise FacilityError(f"{_WHERE}: {label}[{i}] = {row!r}: expected 4 numbers "
                                f"(x [m], y [m], angle [rad], {coefficient})")
    try:
        return ElementSet.from_rows(rows, label[:-1])
    except ValueError as err:  # non-finite values, negative coefficients: its message names the row
        raise FacilityError(f"{_WHERE}: {err}") from None


def _sensors(sensors) -> dict:
    """name -> (x, y) [m] in the reaction-mass frame, as `Sensor`."""
    if sensors is None:
        return {}
    if not isinstance(sensors, Mapping):
        raise FacilityError(f"{_WHERE}: sensors = {sensors!r}: expected a mapping name -> (x, y) [m]")
    checked = {}
    for name, position in sensors.items():
        if not isinstance(name, str):
            raise FacilityError(f"{_WHERE}: sensors: name {name!r} must be a str")
        checked[name] = Sensor(name, name, _point(position, f"sensors[{name!r}]"))
    return checked


def _limits(limits) -> Limits:
    """A `Limits` whose known values are finite numbers >= 0 in their units."""
    if limits is None:
        return Limits()
    if not isinstance(limits, Limits):
        raise FacilityError(f"{_WHERE}: limits = {limits!r} must be a twin.Limits")
    for key, unit in LIMIT_UNITS.items():
        value = getattr(limits, key)
        if value is not None and not (_is_number(value) and math.isfinite(value) and value >= 0):
            raise FacilityError(f"{_WHERE}: limits.{key} = {value!r} must be a finite number >= 0 [{unit}] "
                                "or None")
    return limits
