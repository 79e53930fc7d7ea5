"""The facility: an immutable description of reaction mass, table, soil, actuator, sensors, limits.

The bodies and joints come from a URDF planar chain that Pinocchio builds (``ground`` ->
planar joint -> ``reaction_mass`` -> prismatic joint along its x axis -> ``table`` -> fixed
joint -> optional ``specimen``); the force elements, sensors and limits that URDF cannot say
come from a TOML file (see ``models/eucentre.toml``). A run never mutates a `Facility`: the
work buffers live in `twin.dynamics.Dynamics`.

Conventions (the paper's): plane XY, gravity along -Y; Q1, Q2 the world-frame displacement of
the reaction mass's centre of gravity from its unloaded reference position [m]; Q3 its
rotation, counter-clockwise [rad]; Q4 the table's displacement along the reaction mass's x
axis [m].
"""
from __future__ import annotations

import math
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np
import pinocchio as pin

from .force_elements import BoucWen, ElementSet, JointElements, JointSpringDashpot, LinearSoil

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


class FacilityError(ValueError):
    """A facility file or parameter is malformed or non-physical; the message names it."""


@dataclass(frozen=True)
class Limits:
    """Facility capacities; ``None`` where unknown (that check is then skipped).

    stroke [m] and velocity [m/s] of the table relative to the reaction mass (|Q4|, |Q4'|);
    acceleration [m/s^2], the table's absolute horizontal acceleration; actuator_force [N];
    overturning_moment [N m] of the specimen on the top plate.
    """

    stroke: float | None = None
    velocity: float | None = None
    acceleration: float | None = None
    actuator_force: float | None = None
    overturning_moment: float | None = None


@dataclass(frozen=True)
class Sensor:
    """A point of the reaction mass where motion is recorded.

    position : (x, y) in the reaction-mass frame, about its centre of gravity [m].
    """

    name: str
    label: str
    position: tuple[float, float]


@dataclass(frozen=True)
class Specimen:
    """The payload rigidly fixed to the table.

    mass [kg]; centre_of_mass (x, y) and plate_point (x, y), the point of the top plate
    below the specimen, both in the table joint's frame [m]; inertia about its centre of
    mass, about z [kg m^2].
    """

    mass: float
    centre_of_mass: tuple[float, float]
    plate_point: tuple[float, float]
    inertia: float


@dataclass(frozen=True, eq=False)
class Facility:
    """An immutable shaking-table facility (pin.Model + force elements + sensors + limits).

    Build one with `Facility.eucentre`, `Facility.from_files` or `Facility.from_parameters`.
    """

    name: str
    urdf: str = field(repr=False)
    model: pin.Model = field(repr=False)
    springs: ElementSet = field(repr=False)
    dashpots: ElementSet = field(repr=False)
    oil_column_stiffness: float
    oil_column_damping: float
    gravity: float
    sensors: Mapping[str, Sensor] = field(default_factory=dict, repr=False)
    limits: Limits = field(default_factory=Limits)
    specimen: Specimen | None = field(default=None, repr=False)
    joint_elements: tuple = field(default=(), repr=False)
    sources: Mapping[str, str] = field(default_factory=dict, repr=False)
    spring_sums: LinearSoil = field(init=False, repr=False)
    dashpot_sums: LinearSoil = field(init=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "sensors", MappingProxyType(dict(self.sensors)))
        object.__setattr__(self, "sources", MappingProxyType(dict(self.sources)))
        object.__setattr__(self, "spring_sums", LinearSoil.of(self.springs))
        object.__setattr__(self, "dashpot_sums", LinearSoil.of(self.dashpots))

    # --- constructors -------------------------------------------------------------------
    @classmethod
    def eucentre(cls) -> "Facility":
        """The EUCENTRE (Pavia) table with the paper's 60 t payload (bundled model files)."""
        with resources.as_file(bundled_model("eucentre.toml")) as config:
            return cls.from_files(None, config)

    @classmethod
    def from_files(cls, urdf_path, config_path) -> "Facility":
        """Read a facility from a URDF file and a TOML file of force elements.

        ``urdf_path`` may be None: the TOML's ``urdf`` field (relative to the TOML) names it.
        """
        config_path = Path(config_path)
        config = _read_toml(config_path)
        _check_schema(config, config_path)
        if urdf_path is None:
            urdf_path = config_path.parent / _field(config, "urdf", config_path, str)
        urdf_path = Path(urdf_path)
        try:
            urdf = urdf_path.read_text()
        except OSError as err:
            raise FacilityError(f"{urdf_path}: cannot read the URDF file ({err.strerror})") from None
        model, specimen = _build_model(urdf, str(urdf_path))
        springs = _element_groups(config, "springs", "k", config_path)
        dashpots = _element_groups(config, "dashpots", "c", config_path)
        limits = Limits(**{name: _quantity(config, f"limits.{name}", config_path, required=False)
                           for name in Limits.__dataclass_fields__})
        _check_joint_limits(model, limits, urdf_path, config_path)
        return cls._checked(
            name=_field(config, "name", config_path, str) if "name" in config else config_path.stem,
            urdf=urdf,
            model=model,
            springs=springs,
            dashpots=dashpots,
            oil_column_stiffness=_quantity(config, "actuator.oil_column_stiffness", config_path),
            oil_column_damping=_quantity(config, "actuator.oil_column_damping", config_path),
            gravity=_quantity(config, "gravity", config_path),
            sensors=_sensors(config, config_path),
            limits=limits,
            specimen=specimen,
            sources={"urdf": str(urdf_path), "config": str(config_path)},
            where=str(config_path),
        )

    @classmethod
    def from_parameters(cls, m1, I1, m2, I2, table_offset=(0.0, 0.0), springs=(), dampers=(),
                        actuator_stiffness=0.0, actuator_damping=0.0, gravity=9.81, *,
                        sensors=None, limits=None, name="two-body facility") -> "Facility":
        """A two-body facility from its parameters (generates the URDF, then builds it).

        Parameters
        ----------
        m1 : float
            Reaction mass [kg].
        I1 : float
            Reaction mass's moment of inertia about z at its centre of gravity [kg m^2].
        m2, I2 : float
            Table (+ payload) mass [kg] and moment of inertia about its centre of gravity [kg m^2].
        table_offset : (a, b)
            The table's centre of gravity in the reaction-mass frame when Q4 = 0 [m].
        springs, dampers : sequence of (x [m], y [m], angle [rad], k [N/m] or c [N s/m])
            Soil elements in the reaction-mass frame about its centre of gravity.
        actuator_stiffness, actuator_damping : float
            Oil column k4 [N/m] and d4 [N s/m].
        gravity : float
            Acceleration of gravity, along -y [m/s^2].
        sensors : mapping name -> (x, y) [m], optional
        limits : Limits, optional
        """
        for label, value in (("m1", m1), ("I1", I1), ("m2", m2), ("I2", I2)):
            if not (np.isfinite(value) and value > 0):
                raise FacilityError(f"from_parameters: {label} = {value!r} must be finite and > 0")
        a, b = (float(v) for v in table_offset)
        urdf = two_body_urdf(m1, I1, m2, I2, (a, b))
        model, specimen = _build_model(urdf, "from_parameters")
        return cls._checked(
            name=name, urdf=urdf, model=model,
            springs=_rows(springs, "spring", "from_parameters"),
            dashpots=_rows(dampers, "damper", "from_parameters"),
            oil_column_stiffness=float(actuator_stiffness),
            oil_column_damping=float(actuator_damping),
            gravity=float(gravity),
            sensors={n: Sensor(n, n, (float(p[0]), float(p[1]))) for n, p in (sensors or {}).items()},
            limits=limits or Limits(),
            specimen=specimen,
            sources={"urdf": "generated by Facility.from_parameters"},
            where="from_parameters",
        )

    def __reduce__(self):
        # pickles as its text and values (the read-only mappings and pin.Model are rebuilt),
        # so a facility travels to process-pool and cluster workers
        return _unpickle_facility, (self._values(),)

    def _values(self) -> dict:
        values = {name: getattr(self, name) for name in _VALUE_FIELDS}
        values.update(sensors=dict(self.sensors), sources=dict(self.sources))
        return values

    def modified(self, *, note: str, **changes) -> "Facility":
        """A copy with ``changes`` to its values, checked like a new facility.

        ``changes``: any of name, urdf (the bodies are rebuilt from it), springs, dashpots
        (`ElementSet`), oil_column_stiffness [N/m], oil_column_damping [N s/m], gravity
        [m/s^2], sensors, limits, joint_elements (a sequence of `twin.JointSpringDashpot` and
        `twin.BoucWen` on the URDF's one-coordinate joints). ``note`` [text] says what changed; it is kept in ``sources``.
        """
        allowed = set(_VALUE_FIELDS) | {"sensors"}
        unknown = sorted(set(changes) - allowed)
        if unknown:
            raise ValueError(f"Facility.modified: unknown field(s) {unknown}; expected some of {sorted(allowed)}")
        values = {**self._values(), **changes}
        values["sources"] = {**values["sources"], "modified": note}
        return _unpickle_facility(values)

    @classmethod
    def _checked(cls, *, where, **kwargs) -> "Facility":
        for key in ("oil_column_stiffness", "oil_column_damping"):
            value = kwargs[key]
            if not (math.isfinite(value) and value >= 0):
                raise FacilityError(f"{where}: {key} = {value!r} must be finite and >= 0")
        if not (math.isfinite(kwargs["gravity"]) and kwargs["gravity"] >= 0):
            raise FacilityError(f"{where}: gravity = {kwargs['gravity']!r} must be finite and >= 0")
        kwargs["model"].gravity = pin.Motion(np.array([0.0, -kwargs["gravity"], 0, 0, 0, 0]))
        elements = tuple(kwargs.get("joint_elements", ()))
        for i, element in enumerate(elements):
            if not isinstance(element, (JointSpringDashpot, BoucWen)):
                raise FacilityError(f"{where}: joint_elements[{i}] = {element!r}: expected a "
                                    "JointSpringDashpot or a BoucWen")
        try:
            JointElements(kwargs["model"], elements)
        except ValueError as err:
            raise FacilityError(f"{where}: {err}") from None
        kwargs["joint_elements"] = elements
        return cls(**kwargs)

    # --- derived quantities -----------------------------------------------------------------
    @property
    def reaction_mass_mass(self) -> float:
        """m_I, the reaction mass [kg]."""
        return float(self.model.inertias[1].mass)

    @property
    def reaction_mass_inertia(self) -> float:
        """I_I, the reaction mass's moment of inertia about z at its centre of gravity [kg m^2]."""
        return float(self.model.inertias[1].inertia[2, 2])

    @property
    def table_mass(self) -> float:
        """m_II, table plus specimen [kg]."""
        return float(self.model.inertias[2].mass)

    @property
    def table_inertia(self) -> float:
        """I_II, table plus specimen about z at their common centre of gravity [kg m^2]."""
        return float(self.model.inertias[2].inertia[2, 2])

    @property
    def table_offset(self) -> np.ndarray:
        """(a, b): centre of gravity of table plus specimen in the reaction-mass frame at Q4 = 0 [m]."""
        return (self.model.jointPlacements[2].translation + self.model.inertias[2].lever)[:2].copy()

    @property
    def total_mass(self) -> float:
        """m_I + m_II [kg]."""
        return self.reaction_mass_mass + self.table_mass

    def accelerations(self, q, qd, actuator_force: float = 0.0, *, external=None) -> np.ndarray:
        """Q1'', Q2'', Q3'', Q4'' from Pinocchio's ABA with the soil and the actuator.

        Parameters
        ----------
        q : (nv,) Q1 [m], Q2 [m], Q3 [rad], Q4 [m] (paper convention), then one coordinate per
            further joint [m or rad].
        qd : (nv,) their rates [m/s, m/s, rad/s, m/s, ...].
        actuator_force : float
            Force of the actuator [N], +F on the table along the slide and -F on the reaction
            mass; the oil column -k4 Q4 - d4 Q4' acts in parallel.
        external : (nv,), optional
            Further generalised forces on Q [N, N, N m, N, ...]: world-frame force and moment on
            the reaction mass's centre of gravity, force on the table along the slide, then a
            force or moment per further joint. Joint elements are not included (they need the
            internal states; `twin.kernels` adds them).

        Returns
        -------
        ndarray (nv,) [m/s^2, m/s^2, rad/s^2, m/s^2, ...]
        """
        from .dynamics import Dynamics

        nv = self.model.nv
        q, qd = state_vector(q, "q", nv), state_vector(qd, "qd", nv)
        if not math.isfinite(actuator_force):
            raise ValueError(f"actuator_force = {actuator_force!r}: must be finite [N]")
        if external is not None:
            external = state_vector(external, "external", nv).tolist()
        return np.array(Dynamics(self).accelerations(q.tolist(), qd.tolist(), float(actuator_force), external))


_VALUE_FIELDS = ("name", "urdf", "springs", "dashpots", "oil_column_stiffness", "oil_column_damping",
                 "gravity", "limits", "joint_elements")


def _unpickle_facility(values):
    """A facility from the values of `Facility._values` (its bodies rebuilt from the URDF)."""
    values = dict(values)
    model, specimen = _build_model(values["urdf"], values["name"])
    return Facility._checked(model=model, specimen=specimen, where=values["name"], **values)


def bundled_model(name: str):
    """A file of the bundled models: in the installed package (``twin.models``) or, when running
    from a source checkout, in its ``models/`` folder."""
    try:
        return resources.files("twin.models") / name
    except ModuleNotFoundError:
        return Path(__file__).resolve().parents[1] / "models" / name


def state_vector(value, name: str, size: int = 4) -> np.ndarray:
    """``value`` as ``size`` finite floats, one per coordinate Q1, Q2, Q3, Q4, ..., or a
    ValueError naming ``name``."""
    v = np.asarray(value, dtype=float)
    if v.shape != (size,):
        coordinates = ", ".join(f"Q{i + 1}" for i in range(size))
        raise ValueError(f"{name}: expected {size} values (one per {coordinates}), got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} = {v.tolist()}: values must be finite")
    return v


# --- URDF ---------------------------------------------------------------------------------

def two_body_urdf(m1, I1, m2, I2, table_offset) -> str:
    """URDF text of the two-body chain of `Facility.from_parameters`.

    Both links get a spherical inertia (Ixx = Iyy = Izz, physical for any value > 0) and, for
    the viewer, a box visual: the cube of side sqrt(6 I / m) that has that inertia.
    """
    a, b = table_offset

    def link(name, mass, inertia, rgba):
        side = math.sqrt(6.0 * inertia / mass)
        return (f'  <link name="{name}">\n'
                f'    <inertial><origin xyz="0 0 0"/><mass value="{mass!r}"/>'
                f'<inertia ixx="{inertia!r}" iyy="{inertia!r}" izz="{inertia!r}" ixy="0" ixz="0" iyz="0"/></inertial>\n'
                f'    <visual><geometry><box size="{side!r} {side!r} {side!r}"/></geometry>'
                f'<material name="{name}"><color rgba="{rgba}"/></material></visual>\n'
                f'  </link>\n')

    return ('<?xml version="1.0"?>\n<robot name="two_body_facility">\n'
            '  <link name="ground"/>\n'
            + link("reaction_mass", float(m1), float(I1), "0.62 0.62 0.60 1")
            + link("table", float(m2), float(I2), "0.20 0.35 0.75 1")
            + '  <joint name="soil" type="planar"><parent link="ground"/><child link="reaction_mass"/>'
              '<origin xyz="0 0 0"/><axis xyz="0 0 1"/></joint>\n'
            f'  <joint name="slide" type="prismatic"><parent link="reaction_mass"/><child link="table"/>'
            f'<origin xyz="{a!r} {b!r} 0"/><axis xyz="1 0 0"/>'
            '<limit lower="-1e3" upper="1e3" velocity="1e3" effort="1e12"/></joint>\n'
            '</robot>\n')


def _build_model(urdf: str, where: str):
    """Check the URDF's structure and inertias, build it with Pinocchio; returns (model, specimen)."""
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as err:
        raise FacilityError(f"{where}: malformed URDF XML ({err})") from None
    links = {link.get("name"): link for link in root.findall("link")}
    joints = root.findall("joint")
    for required in ("reaction_mass", "table"):
        if required not in links:
            raise FacilityError(f"{where}: missing link '{required}' (links found: {sorted(links)})")
    by_child = {j.find("child").get("link") if j.find("child") is not None else None: j for j in joints}
    expected = {"reaction_mass": ("planar", None), "table": ("prismatic", "reaction_mass")}
    for child, (kind, parent) in expected.items():
        joint = by_child.get(child)
        if joint is None:
            raise FacilityError(f"{where}: missing joint: no joint has child link '{child}' "
                                f"(a {kind} joint is required)")
        if joint.get("type") != kind:
            raise FacilityError(f"{where}: joint '{joint.get('name')}' (child '{child}') has type "
                                f"'{joint.get('type')}', expected '{kind}'")
        origin = joint.find("origin")
        rpy = _floats(origin.get("rpy", "0 0 0") if origin is not None else "0 0 0", where, joint, "rpy")
        if any(abs(v) > 1e-12 for v in rpy):
            raise FacilityError(f"{where}: joint '{joint.get('name')}' origin rpy = {rpy}: must be 0 0 0 "
                                "(Q1..Q4 are measured along the parent's axes)")
        parent_link = joint.find("parent").get("link") if joint.find("parent") is not None else None
        if parent is not None and parent_link != parent:
            raise FacilityError(f"{where}: joint '{joint.get('name')}' must have parent link '{parent}', "
                                f"got {parent_link!r}")
    slide = by_child["table"]
    axis = _floats(slide.find("axis").get("xyz", "1 0 0") if slide.find("axis") is not None else "1 0 0",
                   where, slide, "axis")
    if not np.allclose(axis, (1, 0, 0), atol=1e-12):
        raise FacilityError(f"{where}: prismatic joint '{slide.get('name')}' axis = {axis}: must be 1 0 0 "
                            "(Q4 is along the reaction mass's x axis)")
    for name, link in links.items():
        _check_inertial(link, where)
    for required in ("reaction_mass", "table"):
        if links[required].find("inertial") is None:
            raise FacilityError(f"{where}: link '{required}' has no <inertial>")
    try:
        model = pin.buildModelFromXML(urdf)
    except (RuntimeError, ValueError) as err:
        raise FacilityError(f"{where}: Pinocchio cannot build the URDF ({err})") from None
    if model.njoints != 3 or model.joints[1].shortname() != "JointModelPlanar" \
            or model.joints[2].shortname() != "JointModelPX":
        found = [model.joints[i].shortname() for i in range(1, model.njoints)]
        raise FacilityError(f"{where}: expected exactly a planar joint then a prismatic joint along x "
                            f"(ground -> reaction_mass -> table, other links fixed), got {found}")
    if np.linalg.norm(model.inertias[1].lever) > 1e-12:
        raise FacilityError(f"{where}: link 'reaction_mass' inertial origin = "
                            f"{model.inertias[1].lever.tolist()}: must be 0 0 0, the planar joint's frame "
                            "(Q1, Q2 are the displacement of its centre of gravity)")
    return model, _specimen(model)


def _specimen(model: pin.Model) -> Specimen | None:
    if not model.existFrame("specimen"):
        return None
    frame = model.frames[model.getFrameId("specimen")]
    # Pinocchio keeps a fixed link's inertia on the frame of the joint that fixes it
    inertia = model.frames[frame.parentFrame].inertia
    com = frame.placement.act(inertia.lever)
    return Specimen(mass=float(inertia.mass), centre_of_mass=(float(com[0]), float(com[1])),
                    plate_point=(float(frame.placement.translation[0]), float(frame.placement.translation[1])),
                    inertia=float(inertia.inertia[2, 2]))


def _floats(text, where, element, attribute):
    try:
        return [float(v) for v in text.split()]
    except ValueError:
        raise FacilityError(f"{where}: {element.tag} '{element.get('name')}' {attribute} = '{text}' "
                            "is not a list of numbers") from None


def _check_inertial(link, where):
    inertial = link.find("inertial")
    if inertial is None:
        return
    name = link.get("name")
    mass_el, inertia_el = inertial.find("mass"), inertial.find("inertia")
    if mass_el is None or inertia_el is None:
        raise FacilityError(f"{where}: link '{name}' <inertial> needs <mass> and <inertia>")
    try:
        mass = float(mass_el.get("value"))
        keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        ixx, ixy, ixz, iyy, iyz, izz = (float(inertia_el.get(k, "0")) for k in keys)
    except (TypeError, ValueError):
        raise FacilityError(f"{where}: link '{name}' has a non-numeric mass or inertia") from None
    if not (math.isfinite(mass) and mass > 0):
        raise FacilityError(f"{where}: link '{name}' mass = {mass!r}: must be finite and > 0")
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    principal = np.linalg.eigvalsh(tensor) if np.all(np.isfinite(tensor)) else np.array([np.nan] * 3)
    scale = max(abs(principal).max(), 1e-300)
    if not np.all(principal > 0) or (principal[0] + principal[1] < principal[2] * (1 - 1e-9)):
        raise FacilityError(
            f"{where}: link '{name}' inertia (ixx={ixx!r}, iyy={iyy!r}, izz={izz!r}, ixy={ixy!r}, "
            f"ixz={ixz!r}, iyz={iyz!r}) is not physical: principal moments {principal.tolist()} must be "
            f"> 0 and satisfy the triangle inequality (relative tolerance 1e-9 of {scale:.3g})")


def _check_joint_limits(model, limits: Limits, urdf_path, config_path):
    """The URDF's prismatic limits and the TOML's limits must say the same thing."""
    pairs = (("stroke", float(model.upperPositionLimit[4])), ("stroke", -float(model.lowerPositionLimit[4])),
             ("velocity", float(model.velocityLimit[3])), ("actuator_force", float(model.effortLimit[3])))
    for name, urdf_value in pairs:
        value = getattr(limits, name)
        if value is not None and not math.isclose(value, urdf_value, rel_tol=1e-9):
            raise FacilityError(f"{config_path}: limits.{name} = {value!r} disagrees with the prismatic "
                                f"joint's limit {urdf_value!r} in {urdf_path}")


# --- TOML ---------------------------------------------------------------------------------

def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except OSError as err:
        raise FacilityError(f"{path}: cannot read the facility file ({err.strerror})") from None
    except tomllib.TOMLDecodeError as err:
        raise FacilityError(f"{path}: malformed TOML ({err})") from None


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
_UNITS = {"gravity": "m/s^2", "actuator.oil_column_stiffness": "N/m",
          "actuator.oil_column_damping": "N s/m", "limits.stroke": "m", "limits.velocity": "m/s",
          "limits.acceleration": "m/s^2", "limits.actuator_force": "N", "limits.overturning_moment": "N m"}
_KEYS = {"": {"name", "urdf", "gravity", "actuator", "soil", "sensors", "limits"},
         "actuator": {"oil_column_stiffness", "oil_column_damping"}, "soil": {"springs", "dashpots"},
         "limits": set(Limits.__dataclass_fields__)}


def _check_keys(node, allowed, where, path):
    unknown = sorted(set(node) - set(allowed)) if isinstance(node, dict) else []
    if unknown:
        raise FacilityError(f"{path}: unknown field(s) {', '.join(repr(f'{where}{k}') for k in unknown)} "
                            f"(expected some of {sorted(allowed)})")


def _check_schema(config, path):
    for section, allowed in _KEYS.items():
        _check_keys(config if not section else config.get(section, {}), allowed,
                    f"{section}." if section else "", path)


def _quantity(config, dotted, path, required=True):
    """A ``{value, unit, source}`` table; the value must be a finite number >= 0 in `_UNITS`."""
    node = _lookup(config, dotted, path, required)
    if node is None:
        return None
    if not isinstance(node, dict) or "value" not in node:
        raise FacilityError(f"{path}: field '{dotted}' must be a table with 'value' (and 'unit', 'source')")
    _check_keys(node, ("value", "unit", "source"), f"{dotted}.", path)
    if node.get("unit") != _UNITS[dotted]:
        raise FacilityError(f"{path}: field '{dotted}.unit' = {node.get('unit')!r}: expected "
                            f"{_UNITS[dotted]!r} (the file holds SI values)")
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
        _check_keys(group, ("source", "x", "y", "angle_deg", coefficient), f"{where}.", path)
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


def _rows(rows, what, where) -> ElementSet:
    try:
        return ElementSet.from_rows(list(rows), what)
    except ValueError as err:
        raise FacilityError(f"{where}: {err}") from None


def _sensors(config, path) -> dict:
    sensors = {}
    for name, spec in (_lookup(config, "sensors", path, required=False) or {}).items():
        _check_keys(spec, ("label", "x", "y", "source"), f"sensors.{name}.", path)
        x, y = spec.get("x") if isinstance(spec, dict) else None, spec.get("y") if isinstance(spec, dict) else None
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in (x, y)):
            raise FacilityError(f"{path}: sensor '{name}' needs finite numbers x and y, got x={x!r}, y={y!r}")
        sensors[name] = Sensor(name, str(spec.get("label", name)), (float(x), float(y)))
    return sensors
