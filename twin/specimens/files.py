"""Specimen files: the ``[specimen]`` table of a TOML file (``{value, unit}`` quantities in SI)
read into a `ShearFrame` or a `Cantilever`; errors name the file and the field."""
from __future__ import annotations

from pathlib import Path

from ..errors import FacilityError
from ..files import check_quantity, check_source, read_toml
from ..force_elements import BoucWen
from .types import Cantilever, ShearFrame

__all__ = ["read_specimen", "specimen_from_table", "specimen_table"]

# The specimen file's quantities ({value, unit, source} tables, SI) and their units, per kind;
# the optional ones (None: absent is the default).
_KINDS = {"shear_frame": (ShearFrame, {"masses": "kg", "stiffnesses": "N/m", "damping_ratio": "-", "heights": "m"},
                          "m", {"heights"}),
          "cantilever": (Cantilever, {"mass": "kg", "height": "m", "stiffness": "N m/rad", "damping_ratio": "-",
                                      "inertia": "kg m^2"}, "rad", {"inertia"})}


def read_specimen(path):
    """The specimen of a TOML file's ``[specimen]`` table (`specimen_from_table`); errors name
    the file and the field."""
    path = Path(path)
    config = read_toml(path, "specimen file")
    if not isinstance(config.get("specimen"), dict):
        raise FacilityError(f"{path}: no [specimen] table")
    unknown = sorted(set(config) - {"specimen"})
    if unknown:
        raise FacilityError(f"{path}: unknown field(s) {', '.join(repr(k) for k in unknown)} beside [specimen] "
                            "(a specimen file holds the [specimen] table and its [specimen.hysteresis])")
    return specimen_from_table(config["specimen"], str(path))


def specimen_from_table(table: dict, where: str):
    """A `ShearFrame` or `Cantilever` from a ``[specimen]`` table: ``kind`` ("shear_frame" or
    "cantilever"), ``source``, and ``{value, unit}`` tables in SI: for a frame masses [kg],
    stiffnesses [N/m], damping_ratio [-] (one, or one per mode), optional heights [m]; for a
    pier mass [kg], height [m], stiffness [N m/rad], damping_ratio [-], optional inertia
    [kg m^2]; and an optional
    ``[specimen.hysteresis]`` (alpha, n [-], beta, gamma [1/m^n or 1/rad^n], optional A [-])."""
    kind = table.get("kind")
    if not isinstance(kind, str) or kind not in _KINDS:
        raise FacilityError(f"{where}: field 'specimen.kind' = {kind!r}: expected one of {sorted(_KINDS)}")
    cls, units, length, optional = _KINDS[kind]
    allowed = {"kind", "source", "hysteresis", *units}
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise FacilityError(f"{where}: unknown field(s) {', '.join(f'specimen.{k}' for k in unknown)} "
                            f"(expected some of {sorted(allowed)})")
    check_source(table, "specimen", where)
    values = {name: _specimen_quantity(table, name, unit, where, required=name not in optional)
              for name, unit in units.items()}
    law = table.get("hysteresis")
    law_units = _law_units(length)
    if law is not None:
        if not isinstance(law, dict):
            raise FacilityError(f"{where}: field 'specimen.hysteresis' = {law!r} must be a table "
                                f"([specimen.hysteresis]) of {sorted(law_units)}")
        unknown = sorted(set(law) - set(law_units) - {"source"})
        if unknown:
            raise FacilityError(f"{where}: unknown field(s) {', '.join(f'specimen.hysteresis.{k}' for k in unknown)} "
                                f"(expected some of {sorted(law_units)})")
        check_source(law, "specimen.hysteresis", where)
        numbers = {name: _specimen_quantity(law, name, unit, where, prefix="specimen.hysteresis")
                   for name, unit in law_units.items() if name in law or name != "A"}
        try:
            values["hysteresis"] = BoucWen(**numbers)
        except ValueError as err:
            raise FacilityError(f"{where}: {_field_message(err, 'specimen.hysteresis')}") from None
    try:
        return cls(**values)
    except ValueError as err:
        raise FacilityError(f"{where}: {_field_message(err, 'specimen')}") from None


def specimen_table(specimen, source: str) -> dict:
    """The ``[specimen]`` table of ``specimen`` (a `ShearFrame` or `Cantilever`) that
    `specimen_from_table` reads back as an equal one, with ``source`` [text]; a `FacilityError`
    for a frame whose storeys have different hysteresis laws (the table holds one for all)."""
    kind = next((name for name, (cls, *_) in _KINDS.items() if type(specimen) is cls), None)
    if kind is None:
        raise FacilityError(f"specimen_table: specimen = {specimen!r} must be a ShearFrame or a Cantilever")
    _, units, length, _ = _KINDS[kind]
    table = {"kind": kind, "source": source}
    for name, unit in units.items():
        value = getattr(specimen, name)
        if value is not None:
            table[name] = {"value": list(value) if isinstance(value, tuple) else value, "unit": unit}
    laws = specimen.hysteresis
    if isinstance(laws, tuple):
        if any(law != laws[0] for law in laws):
            raise FacilityError(f"specimen.hysteresis: the storeys have different laws {list(laws)}; the "
                                "[specimen.hysteresis] table holds one law for every storey")
        laws = laws[0]
    if laws is not None:
        table["hysteresis"] = {name: {"value": getattr(laws, name), "unit": unit}
                               for name, unit in _law_units(length).items()}
    return table


def _law_units(length) -> dict:
    """The `BoucWen` parameters' units on a coordinate in ``length`` ("m" or "rad")."""
    return {"alpha": "-", "n": "-", "beta": f"1/{length}^n", "gamma": f"1/{length}^n", "A": "-"}


def _field_message(err, prefix) -> str:
    """A specimen type's or `BoucWen`'s ``"<Type>: name = value ..."`` as the file's table:
    ``"[<prefix>] name = value ..."``."""
    return f"[{prefix}] {str(err).split(': ', 1)[-1]}"


def _specimen_quantity(table, name, unit, where, *, prefix="specimen", required=True):
    node = table.get(name)
    if node is None:
        if required:
            raise FacilityError(f"{where}: missing field '{prefix}.{name}'")
        return None
    check_quantity(node, f"{prefix}.{name}", where)
    if node.get("unit") != unit:
        raise FacilityError(f"{where}: field '{prefix}.{name}.unit' = {node.get('unit')!r}: expected {unit!r}")
    return node["value"]
