"""The facility: an immutable description of reaction mass, table, soil, actuator, sensors, limits.

The bodies and joints come from a URDF planar chain that Pinocchio builds (``ground`` ->
planar joint -> ``reaction_mass`` -> prismatic joint along its x axis -> ``table`` -> fixed
joint -> optional ``specimen``, and any joints of one coordinate below the table: see
`twin.facility.urdf`); the force elements, sensors and limits that URDF cannot say
come from a TOML file (see ``models/eucentre.toml``). A run never mutates a `Facility`: the
work buffers live in `twin.dynamics.Dynamics`.

Conventions (the paper's): plane XY, gravity along -Y; Q1, Q2 the world-frame displacement of
the reaction mass's centre of gravity from its unloaded reference position [m]; Q3 its
rotation, counter-clockwise [rad]; Q4 the table's displacement along the reaction mass's x
axis [m]. On a rigid foundation (``foundation = "rigid"``, a platen over a strong floor) the
``reaction_mass`` link is the floor: its planar joint is locked, Q1..Q3 are held at 0, Q4 is the
table's displacement relative to the floor (`twin.coordinates.held_coordinates`).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np
import pinocchio as pin

from ..coordinates import FOUNDATIONS
from ..dynamics import REACTION_MASS_JOINT, TABLE_JOINT, Dynamics, state_vector
from ..force_elements import ElementSet, HystereticSpring, JointDamping, JointElements, JointSpringDashpot, LinearSoil
from ..specimens import Cantilever, ShearFrame, with_specimen
from ..errors import renamed_keywords
from .loader import read_config
from .parameters import checked_parameters
from .urdf import (build_model, check_end_caps, check_joint_limits, locked_foundation_urdf, rigid_floor_urdf,
                   two_body_urdf)
from .values import FacilityError, Limits, PayloadInertia, Sensor, Specimen

__all__ = ["Facility", "FacilityError", "Limits", "PayloadInertia", "Sensor", "Specimen", "bundled_facilities", "bundled_model",
           "state_vector"]


@dataclass(frozen=True, eq=False)
class Facility:
    """An immutable shaking-table facility (pin.Model + force elements + sensors + limits).

    Build one with `Facility.bundled` (or `Facility.eucentre`), `Facility.from_files` or
    `Facility.from_parameters`. ``servo`` (a `twin.Servo`, the facility file's ``[servo]``, or
    None) is the actuator, servo-valve and controller of the closed-loop drive: its parameters,
    ``no_load_velocity`` [m/s] and ``max_force`` [N]. ``foundation``: "soil" (the reaction mass
    on its springs and dashpots) or "rigid" (a strong floor: the planar joint locked, Q1..Q3 held
    at 0, no soil elements and no sensors on the reaction mass); ``free_model``, on a rigid
    foundation, the chain above the locked joint (the URDF with the planar joint fixed), else None.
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
    payload: PayloadInertia | None = field(default=None, repr=False)
    joint_elements: tuple = field(default=(), repr=False)
    structure: object = field(default=None, repr=False)
    servo: object = field(default=None, repr=False)
    foundation: str = "soil"
    sources: Mapping[str, str] = field(default_factory=dict, repr=False)
    free_model: pin.Model | None = field(init=False, repr=False)
    spring_sums: LinearSoil = field(init=False, repr=False)
    dashpot_sums: LinearSoil = field(init=False, repr=False)
    resolved_elements: JointElements = field(init=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "sensors", MappingProxyType(dict(self.sensors)))
        object.__setattr__(self, "sources", MappingProxyType(dict(self.sources)))
        object.__setattr__(self, "spring_sums", LinearSoil.of(self.springs))
        object.__setattr__(self, "dashpot_sums", LinearSoil.of(self.dashpots))
        # the joint elements against the model once: their coordinates and internal states
        object.__setattr__(self, "resolved_elements", JointElements(self.model, self.joint_elements))
        free = None
        if self.foundation == "rigid":  # the chain above the locked planar joint, gravity kept
            free = pin.buildModelFromXML(locked_foundation_urdf(self.urdf))
            free.gravity = self.model.gravity
        object.__setattr__(self, "free_model", free)

    # --- constructors -------------------------------------------------------------------
    @classmethod
    def bundled(cls, name: str) -> "Facility":
        """A bundled facility by name: the stem of a ``models/*.toml`` file (``eucentre``,
        ``eucentre_rocking``, ...); see `bundled_facilities`."""
        available = bundled_facilities()
        if name not in available:
            raise FacilityError(f"no bundled facility '{name}': the bundled ones are {', '.join(available)}")
        with resources.as_file(bundled_model(f"{name}.toml")) as config:
            return cls.from_files(None, config)

    @classmethod
    def eucentre(cls) -> "Facility":
        """The EUCENTRE (Pavia) table with the paper's 60 t payload (bundled model files)."""
        return cls.bundled("eucentre")

    @classmethod
    def from_files(cls, urdf_path, config_path) -> "Facility":
        """Read a facility from a URDF file and a TOML file of force elements.

        ``urdf_path`` may be None: the TOML's ``urdf`` field (relative to the TOML) names it, or
        on a rigid foundation its ``[table.mass]`` generates it (`rigid_floor_urdf`).
        """
        config_path = Path(config_path)
        config = read_config(config_path, urdf_required=urdf_path is None)
        named_urdf = config.pop("urdf")
        table_mass = config.pop("table_mass")
        if table_mass is not None and urdf_path is not None:
            raise FacilityError(f"{config_path}: [table.mass] generates the URDF of a platen on a rigid floor; "
                                f"a URDF ({urdf_path}) was given as well: give one of the two")
        if table_mass is not None:
            urdf, urdf_path = rigid_floor_urdf(table_mass, config["limits"]), "generated from [table.mass]"
        else:
            urdf_path = Path(urdf_path) if urdf_path is not None else named_urdf
            try:
                urdf = urdf_path.read_text(encoding="utf-8")
            except OSError as err:
                raise FacilityError(f"{urdf_path}: cannot read the URDF file ({err.strerror})") from None
            except UnicodeDecodeError as err:
                raise FacilityError(f"{urdf_path}: not a UTF-8 text file (byte {err.start}), so not a URDF") from None
        model, payload = build_model(urdf, str(urdf_path))
        check_joint_limits(model, config["limits"], urdf_path, config_path)
        check_end_caps(config["limits"], config.get("servo"), config_path)  # after: limits.stroke is the URDF's
        structure = config.pop("structure")
        facility = cls._checked(urdf=urdf, model=model, payload=payload,
                                sources={"urdf": str(urdf_path), "config": str(config_path)},
                                where=str(config_path), **config)
        return facility if structure is None else facility.with_specimen(structure)

    @classmethod
    def from_parameters(cls, reaction_mass_mass=None, reaction_mass_inertia=None, table_mass=None, table_inertia=None,
                        table_offset=(0.0, 0.0), springs=(), dashpots=(), oil_column_stiffness=0.0,
                        oil_column_damping=0.0, gravity=9.81, *, sensors=None, limits=None,
                        name="two-body facility", foundation="soil", **deprecated) -> "Facility":
        """A two-body facility from its parameters (checks them all, then generates the URDF);
        each name is the facility's field or property that returns it. A platen on a rigid floor:
        ``Facility.from_parameters(table_mass=..., foundation="rigid", ...)``.

        Parameters
        ----------
        reaction_mass_mass : float
            m_I, the reaction mass [kg].
        reaction_mass_inertia : float
            I_I, its moment of inertia about z at its centre of gravity [kg m^2].
        table_mass, table_inertia : float
            m_II, I_II: the table (+ payload) mass [kg] and moment of inertia about its centre of
            gravity [kg m^2].
        table_offset : (a, b)
            The table's centre of gravity in the reaction-mass frame when Q4 = 0 [m].
        springs, dashpots : sequence of (x [m], y [m], angle [rad], k [N/m] or c [N s/m])
            Soil elements in the reaction-mass frame about its centre of gravity (``dampers=``:
            deprecated name).
        oil_column_stiffness, oil_column_damping : float
            Oil column k4 [N/m] and d4 [N s/m] (``actuator_stiffness=``, ``actuator_damping=``:
            deprecated names).
        gravity : float
            Acceleration of gravity, along -y [m/s^2].
        sensors : mapping name -> (x, y) [m], optional
        limits : Limits, optional
        name : str
        foundation : "soil" or "rigid"
            "rigid": a platen of ``table_mass`` on a strong floor (`rigid_floor_urdf`, its stroke,
            velocity and force limits from ``limits``); ``reaction_mass_mass``,
            ``reaction_mass_inertia`` and ``table_inertia`` must then be None (the floor does not
            move, the platen only slides), ``table_offset``, springs, dashpots and sensors left
            out.
        """
        renamed = renamed_keywords("Facility.from_parameters", deprecated, {
            "dampers": "dashpots", "actuator_stiffness": "oil_column_stiffness", "actuator_damping": "oil_column_damping"})
        given = dict(dashpots=dashpots, oil_column_stiffness=oil_column_stiffness, oil_column_damping=oil_column_damping)
        rigid = foundation == "rigid"
        if rigid:
            named = {k: v for k, v in (("reaction_mass_mass", reaction_mass_mass),
                                       ("reaction_mass_inertia", reaction_mass_inertia),
                                       ("table_inertia", table_inertia)) if v is not None}
            if named:
                raise FacilityError(f"from_parameters: foundation = 'rigid' with {named}: a rigid floor has no "
                                    "reaction mass and the platen only slides (rigid_floor_urdf); give table_mass alone")
            reaction_mass_mass = reaction_mass_inertia = table_inertia = 1.0  # placeholders, not used
        p = checked_parameters(reaction_mass_mass=reaction_mass_mass, reaction_mass_inertia=reaction_mass_inertia,
                               table_mass=table_mass, table_inertia=table_inertia, table_offset=table_offset,
                               springs=springs, gravity=gravity, sensors=sensors, limits=limits, name=name,
                               **{**given, **renamed})
        if rigid and p["table_offset"] != (0.0, 0.0):
            raise FacilityError(f"from_parameters: foundation = 'rigid' with table_offset = {table_offset!r}: the "
                                "generated platen stands on the floor's centre (rigid_floor_urdf)")
        urdf = (rigid_floor_urdf(p["table_mass"], p["limits"]) if rigid else
                two_body_urdf(p["reaction_mass_mass"], p["reaction_mass_inertia"], p["table_mass"], p["table_inertia"],
                              p["table_offset"]))
        model, payload = build_model(urdf, "from_parameters")
        return cls._checked(
            name=p["name"], urdf=urdf, model=model, springs=p["springs"], dashpots=p["dashpots"],
            oil_column_stiffness=p["oil_column_stiffness"], oil_column_damping=p["oil_column_damping"],
            gravity=p["gravity"], sensors=p["sensors"], limits=p["limits"], payload=payload, foundation=foundation,
            sources={"urdf": "generated by Facility.from_parameters" + (" (rigid foundation)" if rigid else "")},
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
        [m/s^2], sensors, limits, joint_elements (a list or tuple of `twin.JointSpringDashpot`,
        `twin.JointDamping` and `twin.HystereticSpring` on the URDF's one-coordinate joints below
        the reaction mass), structure (the flexible specimen those joints are, `twin.ShearFrame`
        or `twin.Cantilever`; see `with_specimen`), servo (the closed-loop drive's actuator and
        controller, `twin.Servo`, or None), foundation ("soil" or "rigid"). ``note``
        [text] says what changed; it is kept in ``sources["modified"]``, after the notes of
        earlier changes.
        """
        allowed = set(_VALUE_FIELDS) | {"sensors"}
        unknown = sorted(set(changes) - allowed)
        if unknown:
            raise ValueError(f"Facility.modified: unknown field(s) {unknown}; expected some of {sorted(allowed)}")
        values = {**self._values(), **changes}
        before = values["sources"].get("modified")
        values["sources"] = {**values["sources"], "modified": f"{before}; then {note}" if before else note}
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
        foundation = kwargs.get("foundation", "soil")
        if foundation not in FOUNDATIONS:
            raise FacilityError(f"{where}: foundation = {foundation!r}: expected one of "
                                f"{', '.join(repr(f) for f in FOUNDATIONS)}")
        if foundation == "rigid":
            present = [what for what, found in (
                (f"{len(kwargs['springs'])} soil spring(s)", len(kwargs["springs"])),
                (f"{len(kwargs['dashpots'])} soil dashpot(s)", len(kwargs["dashpots"])),
                (f"sensors {sorted(kwargs.get('sensors') or {})}", kwargs.get("sensors"))) if found]
            if present:
                raise FacilityError(
                    f"{where}: foundation = 'rigid' with {' and '.join(present)}: a rigid foundation has no reaction "
                    "mass that moves: no soil to hold it ([soil] springs, dashpots) and no sensors on it ([sensors], "
                    "they would read 0); remove them, or use foundation = 'soil'")
        elements = kwargs.get("joint_elements", ())
        if not isinstance(elements, (list, tuple)):
            raise FacilityError(f"{where}: joint_elements = {elements!r} must be a list or tuple of joint elements")
        elements = tuple(elements)
        for i, element in enumerate(elements):
            if not isinstance(element, (JointSpringDashpot, JointDamping, HystereticSpring)):
                raise FacilityError(f"{where}: joint_elements[{i}] = {element!r}: expected a "
                                    "JointSpringDashpot, a JointDamping or a HystereticSpring")
        kwargs["joint_elements"] = elements
        servo = kwargs.get("servo")
        if servo is not None:
            from ..servo.hydraulics import Servo

            if not isinstance(servo, Servo):
                raise FacilityError(f"{where}: servo = {servo!r} must be a twin.Servo or None")
        structure = kwargs.get("structure")
        if structure is not None:
            if not isinstance(structure, (ShearFrame, Cantilever)):
                raise FacilityError(f"{where}: structure = {structure!r} must be a twin.ShearFrame, a "
                                    "twin.Cantilever or None")
            missing = [j for j in structure.joints if not kwargs["model"].existJointName(j)]
            if missing:
                raise FacilityError(f"{where}: structure {type(structure).__name__}'s joints {missing} are not "
                                    "in the URDF (mount it with with_specimen)")
        try:
            return cls(**kwargs)
        except ValueError as err:  # an element on a joint the model has not (from JointElements)
            raise FacilityError(f"{where}: {err}") from None

    # --- derived quantities -----------------------------------------------------------------
    @property
    def reaction_mass_mass(self) -> float:
        """m_I, the reaction mass [kg]; infinite on a rigid foundation (the floor does not move)."""
        if self.foundation == "rigid":
            return math.inf
        return float(self.model.inertias[REACTION_MASS_JOINT].mass)

    @property
    def reaction_mass_inertia(self) -> float:
        """I_I, the reaction mass's moment of inertia about z at its centre of gravity [kg m^2];
        infinite on a rigid foundation."""
        if self.foundation == "rigid":
            return math.inf
        return float(self.model.inertias[REACTION_MASS_JOINT].inertia[2, 2])

    @property
    def table_mass(self) -> float:
        """m_II, the table body plus the links fixed to it (the specimen) [kg]."""
        return float(self.model.inertias[TABLE_JOINT].mass)

    @property
    def specimen(self) -> PayloadInertia | None:
        """Deprecated name of `payload` (a DeprecationWarning)."""
        import warnings

        warnings.warn("Facility.specimen is deprecated; use Facility.payload", DeprecationWarning, stacklevel=2)
        return self.payload

    @property
    def table_inertia(self) -> float:
        """I_II, table body plus fixed links about z at their common centre of gravity [kg m^2]."""
        return float(self.model.inertias[TABLE_JOINT].inertia[2, 2])

    @property
    def table_offset(self) -> np.ndarray:
        """(a, b): centre of gravity of table plus fixed links in the reaction-mass frame at Q4 = 0 [m]."""
        placement, inertia = self.model.jointPlacements[TABLE_JOINT], self.model.inertias[TABLE_JOINT]
        return placement.act(inertia.lever)[:2].copy()

    @property
    def total_mass(self) -> float:
        """Mass of every body that moves [kg]: m_I + m_II, plus the links of any joints below the
        table (on a rigid foundation m_II and those links: the floor does not move)."""
        first = TABLE_JOINT if self.foundation == "rigid" else REACTION_MASS_JOINT
        return float(sum(self.model.inertias[j].mass for j in range(first, self.model.njoints)))

    def with_specimen(self, specimen) -> "Facility":
        """This facility with ``specimen`` (`twin.ShearFrame`, `twin.Cantilever` or
        `twin.RigidBlock`) on its top plate in place of the rigid payload: a flexible one's
        storeys (or base rotation) become joints of the URDF, its springs and damping joint
        elements, and runs report its response (`Result.specimen_response`)."""
        return with_specimen(self, specimen)

    def accelerations(self, q, qd, actuator_force: float = 0.0, *, external=None) -> np.ndarray:
        """Q'' from Pinocchio's ABA with the soil and the actuator (joint elements excluded:
        they need the internal states; `twin.kernels` adds them).

        Parameters
        ----------
        q : (nv,) Q1 [m], Q2 [m], Q3 [rad], Q4 [m] (paper convention), then one coordinate per
            joint below the table [m or rad].
        qd : (nv,) their rates [m/s, m/s, rad/s, m/s, ...].
        actuator_force : float
            Force of the actuator [N], +F on the table along the slide and -F on the reaction
            mass; the oil column -k4 Q4 - d4 Q4' acts in parallel.
        external : (nv,), optional
            Further generalised forces on Q [N, N, N m, N, ...]: world-frame force and moment
            on the reaction mass's centre of gravity, force on the table along the slide, then
            a force or moment per further joint.

        Returns
        -------
        ndarray (nv,) [m/s^2, m/s^2, rad/s^2, m/s^2, ...]
        """
        nv = self.model.nv
        q, qd = state_vector(q, "q", nv), state_vector(qd, "qd", nv)
        if not math.isfinite(actuator_force):
            raise ValueError(f"actuator_force = {actuator_force!r}: must be finite [N]")
        if external is not None:
            external = state_vector(external, "external", nv).tolist()
        return np.array(Dynamics(self).accelerations(q.tolist(), qd.tolist(), float(actuator_force), external))


_VALUE_FIELDS = ("name", "urdf", "springs", "dashpots", "oil_column_stiffness", "oil_column_damping",
                 "gravity", "limits", "joint_elements", "structure", "servo", "foundation")


def _unpickle_facility(values):
    """A facility from the values of `Facility._values` (its bodies rebuilt from the URDF)."""
    values = dict(values)
    model, payload = build_model(values["urdf"], values["name"])
    return Facility._checked(model=model, payload=payload, where=values["name"], **values)


def bundled_model(name: str):
    """A file of the bundled models: in the installed package (``twin.models``) or, when running
    from a source checkout, in its ``models/`` folder."""
    return _models_folder() / name


@functools.lru_cache(maxsize=1)
def _models_folder():
    try:
        return resources.files("twin.models")
    except ModuleNotFoundError:  # a source checkout: twin/facility/facility.py -> models/
        return Path(__file__).resolve().parents[2] / "models"


def bundled_facilities() -> list[str]:
    """Names of the bundled facilities (the ``models/*.toml`` files), sorted."""
    return sorted(entry.name[:-len(".toml")] for entry in _models_folder().iterdir()
                  if entry.name.endswith(".toml"))
