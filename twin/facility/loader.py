"""The facility file's schema: a TOML of force elements, actuator, sensors and limits.

Every quantity is a ``{value, unit, source}`` table in SI units (`QUANTITY_UNITS`); each table may hold
only the keys of `_KEYS`, so a misspelt key or a value in other units is an error naming the
file and the field, never a silent default. See ``models/eucentre.toml``; `twin.facility.writer`
writes a facility as such a file.
"""
from __future__ import annotations

import math
from pathlib import Path

from ..coordinates import FOUNDATIONS
from ..files import check_keys, check_quantity, read_toml
from ..force_elements import ElementSet
from ..specimens import specimen_from_table
from ..servo.hydraulics import COMMAND_UNITS, GAIN_FIELDS, SERVO_UNITS, Servo, servo_units
from ..units import unit as unit_of
from .values import LIMIT_UNITS, FacilityError, Limits, Sensor

__all__ = ["QUANTITY_UNITS", "read_config"]


def read_config(path: Path, *, urdf_required: bool) -> dict:
    """The facility file's values, checked: foundation ("soil", the default, or "rigid"),
    table_mass (``[table.mass]`` [kg], a rigid foundation's platen whose URDF is generated, or
    None), name, urdf (the path it names, relative to the file; None when absent and not
    ``urdf_required``, or with ``[table.mass]``), springs, dashpots (`ElementSet`),
    oil_column_stiffness [N/m], oil_column_damping [N s/m], gravity [m/s^2], sensors (name ->
    `Sensor`), limits (`Limits`), structure (the ``[specimen]``: a `twin.ShearFrame`, a
    `twin.Cantilever`, or None)."""
    config = read_toml(path, "facility file")
    _check_schema(config, path)
    foundation = _foundation(config, path)
    table_mass = _quantity(config, "table.mass", path, required=False)
    if table_mass is not None and "urdf" in config:
        raise FacilityError(f"{path}: fields 'urdf' and 'table.mass' are both given: [table.mass] generates the "
                            "URDF of a platen on a rigid floor; give one of the two")
    if table_mass is not None and foundation != "rigid":
        raise FacilityError(f"{path}: field 'table.mass' needs foundation = \"rigid\" (it generates a platen on a "
                            f"strong floor; a reaction mass on soil needs its URDF), got foundation = {foundation!r}")
    if table_mass is not None and not table_mass > 0:
        raise FacilityError(f"{path}: field 'table.mass.value' = {table_mass!r} must be > 0 [kg]")
    urdf_required = urdf_required and table_mass is None
    return dict(
        foundation=foundation, table_mass=table_mass,
        name=_field(config, "name", path, str) if "name" in config else path.stem,
        urdf=path.parent / _field(config, "urdf", path, str) if urdf_required or "urdf" in config else None,
        springs=_element_groups(config, "springs", "k", path),
        dashpots=_element_groups(config, "dashpots", "c", path),
        oil_column_stiffness=_quantity(config, "actuator.oil_column_stiffness", path),
        oil_column_damping=_quantity(config, "actuator.oil_column_damping", path),
        gravity=_gravity(config, path),
        sensors=_sensors(config, path),
        limits=Limits(**{name: _quantity(config, f"limits.{name}", path, required=False)
                         for name in Limits.__dataclass_fields__}),
        structure=_specimen(config, path),
        servo=_servo(config, path),
    )


def _foundation(config, path) -> str:
    """The top-level ``foundation``: "soil" (the default) or "rigid"."""
    foundation = config.get("foundation", "soil")
    if foundation not in FOUNDATIONS:
        raise FacilityError(f"{path}: field 'foundation' = {foundation!r}: expected one of "
                            f"{', '.join(repr(f) for f in FOUNDATIONS)}")
    return foundation


def _servo(config, path):
    """The ``[servo]`` section as a `twin.Servo` (None without one): every parameter a
    ``{value, unit, source}`` table in the unit of `twin.servo.SERVO_UNITS`; the gains and the
    flow gain in any unit of `twin.units` of their dimension (a controller manual's V/cm,
    V/mm, l/min/V), converted to SI, the gains all per volt or all per unit opening."""
    if "servo" not in config:
        return None
    values, command_units = {}, {}
    for name in SERVO_UNITS:
        if name in _CONVERTED_SERVO_FIELDS:
            found = _servo_quantity(config, name, path)
            if found is not None and name in GAIN_FIELDS:
                command_units[name] = found[1]
            values[name] = None if found is None else found[0]
        else:
            values[name] = _quantity(config, f"servo.{name}", path, required=False)
    if values["displacement_gain"] == 0:
        raise FacilityError(f"{path}: field 'servo.displacement_gain.value' = 0.0 must be > 0: without it the "
                            "controller does not feed the stroke back, and the table does not follow the reference "
                            "(leave the gains out for twin.default_tuning's)")
    if len(set(command_units.values())) > 1:
        per = {unit: [n for n, u in command_units.items() if u == unit] for unit in COMMAND_UNITS}
        raise FacilityError(f"{path}: [servo]: gains {per['V']} are per volt but {per['1']} per unit of normalised "
                            "valve opening: give every gain in one of the two")
    try:
        return Servo.from_values({name: v for name, v in values.items() if v is not None},
                                 command_unit=next(iter(command_units.values()), None))
    except (TypeError, ValueError) as err:
        message = str(err)
        if isinstance(err, TypeError):  # a required parameter missing
            missing = [n for n in ("supply_pressure", "return_pressure", "piston_area", "half_stroke",
                                   "dead_volume", "bulk_modulus")
                       if values[n] is None]
            message = f"missing field(s) {', '.join(repr('servo.' + n) for n in missing)}"
        raise FacilityError(f"{path}: [servo]: {message}") from None


# [servo] fields read in any unit of their dimension (`_servo_quantity`).
_CONVERTED_SERVO_FIELDS = (*GAIN_FIELDS, "flow_gain")


def _servo_quantity(config, name, path):
    """``(SI value, command unit)`` of ``[servo.<name>]`` given in any unit of `twin.units` whose
    dimension is the field's with a normalised ("1") or a volt ("V") command
    (`twin.servo.servo_units`); None when absent."""
    dotted = f"servo.{name}"
    node = _quantity_table(config, dotted, path, required=False)
    if node is None:
        return None
    accepted = {unit_of(servo_units(c)[name]).dimension: c for c in COMMAND_UNITS}
    given = node.get("unit")
    found = unit_of(given) if isinstance(given, str) else None
    if found is None or found.dimension not in accepted:
        examples = sorted({servo_units(c)[name] for c in COMMAND_UNITS})
        raise FacilityError(f"{path}: field '{dotted}.unit' = {given!r}: expected a unit of "
                            f"{' or '.join(repr(e) for e in examples)} (e.g. V/cm, V/mm for a displacement gain in volts)")
    return _quantity_value(node, dotted, path) * found.factor, accepted[found.dimension]


def _specimen(config, path):
    """The ``[specimen]`` table as a `twin.ShearFrame` or `twin.Cantilever` (None without one)."""
    if "specimen" not in config:
        return None
    if not isinstance(config["specimen"], dict):
        raise FacilityError(f"{path}: field 'specimen' must be a table ([specimen])")
    return specimen_from_table(config["specimen"], str(path))


def _lookup(config, dotted, path, required=True):
    node = config
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            if required:
                raise FacilityError(f"{path}: missing field '{dotted}'")
            return None
        node = node[part]
    return node


def _field(config, dotted, path, kind):
    value = _lookup(config, dotted, path)
    if not isinstance(value, kind):
        raise FacilityError(f"{path}: field '{dotted}' = {value!r} must be a {kind.__name__}")
    return value


# The facility file's quantities with their SI units, and the keys each table may hold: a
# misspelt key or a value in other units is an error, not a silent default.
QUANTITY_UNITS = {"gravity": "m/s^2", "table.mass": "kg", "actuator.oil_column_stiffness": "N/m",
          "actuator.oil_column_damping": "N s/m",
          **{f"limits.{name}": unit for name, unit in LIMIT_UNITS.items()},
          **{f"servo.{name}": unit for name, unit in SERVO_UNITS.items()}}
_KEYS = {"": {"name", "urdf", "foundation", "table", "gravity", "actuator", "soil", "sensors", "limits", "specimen",
             "servo"},
         "table": {"mass"},
         "actuator": {"oil_column_stiffness", "oil_column_damping"}, "soil": {"springs", "dashpots"},
         "limits": set(Limits.__dataclass_fields__), "servo": set(SERVO_UNITS)}


def _check_schema(config, path):
    for section, allowed in _KEYS.items():
        node = config if not section else config.get(section, {})
        if not isinstance(node, dict):
            raise FacilityError(f"{path}: field '{section}' = {node!r} must be a table ([{section}])")
        check_keys(node, allowed, f"{section}." if section else "", path)


def _quantity(config, dotted, path, required=True):
    """A ``{value, unit, source}`` table; the value must be a finite number >= 0 in `QUANTITY_UNITS`."""
    node = _quantity_table(config, dotted, path, required)
    if node is None:
        return None
    if node.get("unit") != QUANTITY_UNITS[dotted]:
        raise FacilityError(f"{path}: field '{dotted}.unit' = {node.get('unit')!r}: expected "
                            f"{QUANTITY_UNITS[dotted]!r} (the file holds SI values)")
    return _quantity_value(node, dotted, path)


EARTH_GRAVITY = (9.76, 9.84)
"""The range of g at the Earth's surface [m/s^2] (9.78 at the equator to 9.83 at the poles, with a
margin); a facility file's gravity is in it, or 0 (a weightless study)."""


def _gravity(config, path) -> float:
    g = _quantity(config, "gravity", path)
    if g != 0.0 and not EARTH_GRAVITY[0] <= g <= EARTH_GRAVITY[1]:
        raise FacilityError(f"{path}: field 'gravity.value' = {g!r} m/s^2 lies outside the accepted range "
                            f"[{EARTH_GRAVITY[0]}, {EARTH_GRAVITY[1]}] m/s^2, or 0 (a unit slip, cm/s^2?)")
    return g


def _quantity_table(config, dotted, path, required):
    """The ``{value, unit, source}`` table at ``dotted``, its keys and source checked (None when
    absent and not ``required``)."""
    node = _lookup(config, dotted, path, required)
    return None if node is None else check_quantity(node, dotted, path)


def _quantity_value(node, dotted, path) -> float:
    """A quantity table's value: a finite number >= 0, in its file's unit."""
    value = node["value"]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise FacilityError(f"{path}: field '{dotted}.value' = {value!r} must be a finite number")
    if value < 0:
        raise FacilityError(f"{path}: field '{dotted}.value' = {value!r} is negative; it must be >= 0")
    return float(value)


def _element_groups(config, kind, coefficient, path) -> ElementSet:
    groups = _lookup(config, f"soil.{kind}", path, required=False) or []
    if not isinstance(groups, list):
        raise FacilityError(f"{path}: field 'soil.{kind}' must be an array of tables ([[soil.{kind}]])")
    rows = []
    for g, group in enumerate(groups):
        where = f"soil.{kind}[{g}]"
        if not isinstance(group, dict):
            raise FacilityError(f"{path}: field '{where}' = {group!r} must be a table ([[soil.{kind}]])")
        check_keys(group, ("source", "x", "y", "angle_deg", coefficient), f"{where}.", path)
        columns = []
        for key in ("x", "y", "angle_deg", coefficient):
            values = group.get(key)
            if not isinstance(values, list) or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
                raise FacilityError(f"{path}: field '{where}.{key}' = {values!r} must be a list of numbers")
            columns.append(values)
        lengths = {len(c) for c in columns}
        if len(lengths) != 1:
            raise FacilityError(f"{path}: {where}: columns x, y, angle_deg, {coefficient} have different "
                                f"lengths {[len(c) for c in columns]}")
        for i, (x, y, angle, w) in enumerate(zip(*columns)):
            if not all(math.isfinite(v) for v in (x, y, angle, w)):
                raise FacilityError(f"{path}: {where} element {i}: values must be finite, got "
                                    f"x={x!r}, y={y!r}, angle_deg={angle!r}, {coefficient}={w!r}")
            if w < 0:
                what = "stiffness" if coefficient == "k" else "damping"
                raise FacilityError(f"{path}: field '{where}.{coefficient}[{i}]' = {w!r}: negative {what}; "
                                    "it must be >= 0")
            rows.append((x, y, math.radians(angle), w))
    return ElementSet.from_rows(rows, kind[:-1])


def _sensors(config, path) -> dict:
    table = _lookup(config, "sensors", path, required=False) or {}
    if not isinstance(table, dict):
        raise FacilityError(f"{path}: field 'sensors' = {table!r} must be a table of sensors ([sensors.NAME])")
    sensors = {}
    for name, spec in table.items():
        check_keys(spec, ("label", "x", "y", "source"), f"sensors.{name}.", path)
        x, y = spec.get("x") if isinstance(spec, dict) else None, spec.get("y") if isinstance(spec, dict) else None
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in (x, y)):
            raise FacilityError(f"{path}: sensor '{name}' needs finite numbers x and y, got x={x!r}, y={y!r}")
        try:
            sensors[name] = Sensor(name, str(spec.get("label", name)), (float(x), float(y)))
        except FacilityError as err:
            raise FacilityError(f"{path}: [sensors.{name}]: {err}") from None
    return sensors
