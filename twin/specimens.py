"""Flexible specimens on the table: a shear frame whose storeys are Pinocchio joints.

`ShearFrame` describes N storeys; `with_specimen` puts it on a facility's top plate in place of
the rigid payload: the URDF gains one prismatic joint per storey along the table's stroke axis,
each relative to the floor below (its coordinate is the storey drift u_i [m]), with the floor's
mass at its height above the plate, and the facility gains the storeys' joint elements:

- a linear spring k_i per storey (`twin.JointSpringDashpot`), or a hysteretic one
  (`twin.HystereticSpring` with the frame's `twin.BoucWen` law);
- modal damping on the drifts, ``C = M Phi diag(2 zeta omega) Phi^T M`` with the fixed-base
  modes of the initial stiffness (`twin.JointDamping`), so that every fixed-base mode has the
  damping ratio ``zeta``.

In drift coordinates the floors' displacements are ``x = L u`` (L lower-triangular ones), so the
fixed-base mass matrix is ``M = L^T diag(m) L`` and the stiffness ``K = diag(k)``. The response
of the specimen in a run (`SpecimenResponse`) comes from the run's coordinates and the exact
kinematics of `twin.sensors`.
"""
from __future__ import annotations

import math
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .dynamics import SLIDE_INDEX
from .facility.values import FacilityError
from .force_elements import BoucWen, HystereticSpring, JointDamping, JointSpringDashpot, joint_coordinate
from .sensors import moment_about, point_kinematics

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["ShearFrame", "SpecimenResponse", "read_specimen", "specimen_from_table", "specimen_response",
           "with_specimen"]

# The floors' rotational inertia per unit mass [m^2] (a slab's radius of gyration of 1 m): the
# floors only translate along the stroke relative to each other, so it enters only through the
# reaction mass's rocking.
_FLOOR_GYRATION = 1.0


@dataclass(frozen=True)
class ShearFrame:
    """A shear frame of N storeys on the table.

    Parameters
    ----------
    masses : sequence of N floats
        Floor masses, bottom to top [kg], each > 0.
    stiffnesses : sequence of N floats
        Storey stiffnesses k_i, bottom to top [N/m], each > 0 (the initial one with hysteresis).
    damping_ratio : float
        zeta in every fixed-base mode [-], in [0, 1).
    heights : sequence of N floats, optional
        The floors' heights above the table's top plate [m], increasing; default 3 m per storey.
    hysteresis : BoucWen or sequence of N BoucWen, optional
        The storeys' hysteresis law (one for all, or one per storey); None for linear storeys.
    """

    masses: tuple
    stiffnesses: tuple
    damping_ratio: float
    heights: tuple | None = None
    hysteresis: object = None

    def __post_init__(self):
        masses = _positive(self.masses, "masses")
        n = len(masses)
        stiffnesses = _positive(self.stiffnesses, "stiffnesses")
        if len(stiffnesses) != n:
            raise ValueError(f"ShearFrame: {n} masses and {len(stiffnesses)} stiffnesses; one of each per storey")
        zeta = self.damping_ratio
        if isinstance(zeta, bool) or not isinstance(zeta, (int, float)) or not 0.0 <= zeta < 1.0:
            raise ValueError(f"ShearFrame: damping_ratio = {zeta!r} must be a number in [0, 1)")
        heights = tuple(3.0 * (i + 1) for i in range(n)) if self.heights is None else _positive(self.heights, "heights")
        if len(heights) != n or any(b <= a for a, b in zip(heights[:-1], heights[1:])):
            raise ValueError(f"ShearFrame: heights = {self.heights!r} must be {n} increasing heights [m]")
        laws = self.hysteresis
        if laws is not None:
            laws = (laws,) * n if isinstance(laws, BoucWen) else tuple(laws)
            if len(laws) != n or not all(isinstance(law, BoucWen) for law in laws):
                raise ValueError(f"ShearFrame: hysteresis = {self.hysteresis!r} must be a BoucWen or {n} of them")
        for name, value in (("masses", masses), ("stiffnesses", stiffnesses), ("heights", heights),
                            ("hysteresis", laws), ("damping_ratio", float(zeta))):
            object.__setattr__(self, name, value)

    @property
    def n_storeys(self) -> int:
        return len(self.masses)

    @property
    def joints(self) -> tuple:
        """The storeys' joint names, bottom to top: ``storey_1`` ... ``storey_N``."""
        return tuple(f"storey_{i + 1}" for i in range(self.n_storeys))

    def mass_matrix(self) -> np.ndarray:
        """Fixed-base mass matrix on the drifts, ``L^T diag(m) L`` (N x N) [kg]."""
        L = np.tril(np.ones((self.n_storeys, self.n_storeys)))
        return L.T @ np.diag(self.masses) @ L

    def stiffness_matrix(self) -> np.ndarray:
        """Fixed-base (initial) stiffness on the drifts, ``diag(k)`` (N x N) [N/m]."""
        return np.diag(self.stiffnesses)

    def fixed_base_modes(self):
        """``(omega (N,) [rad/s], Phi (N x N))``: the fixed-base modes in drift coordinates,
        ascending, mass-normalised (``Phi^T M Phi = I``)."""
        M, K = self.mass_matrix(), self.stiffness_matrix()
        factor = np.linalg.cholesky(M)
        inverse = np.linalg.inv(factor)
        eigenvalues, vectors = np.linalg.eigh(inverse @ K @ inverse.T)
        return np.sqrt(eigenvalues), inverse.T @ vectors

    def damping_matrix(self) -> np.ndarray:
        """``C = M Phi diag(2 zeta omega) Phi^T M`` (N x N) [N s/m]."""
        omega, phi = self.fixed_base_modes()
        M = self.mass_matrix()
        return M @ phi @ np.diag(2.0 * self.damping_ratio * omega) @ phi.T @ M

    def joint_elements(self) -> list:
        """The storeys' springs (linear or hysteretic) and the modal damping."""
        if self.hysteresis is None:
            elements = [JointSpringDashpot(j, k) for j, k in zip(self.joints, self.stiffnesses)]
        else:
            elements = [HystereticSpring(j, k, law) for j, k, law in zip(self.joints, self.stiffnesses, self.hysteresis)]
        if self.damping_ratio > 0:
            elements.append(JointDamping(self.joints, self.damping_matrix()))
        return elements

    def urdf_elements(self, parent: str, plate_point) -> list:
        """URDF ``<link>`` and ``<joint>`` elements of the floors and storeys, the first storey's
        joint on ``parent`` at ``plate_point`` (x, y) in its frame [m]."""
        elements, below, level = [], parent, 0.0
        for i, (joint, mass, height) in enumerate(zip(self.joints, self.masses, self.heights)):
            floor = f"floor_{i + 1}"
            link = ET.Element("link", name=floor)
            inertial = ET.SubElement(link, "inertial")
            ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
            ET.SubElement(inertial, "mass", value=repr(mass))
            inertia = repr(mass * _FLOOR_GYRATION ** 2)
            ET.SubElement(inertial, "inertia", ixx=inertia, iyy=inertia, izz=inertia, ixy="0", ixz="0", iyz="0")
            visual = ET.SubElement(link, "visual")
            ET.SubElement(ET.SubElement(visual, "geometry"), "box", size="2.0 0.3 2.0")
            ET.SubElement(ET.SubElement(visual, "material", name=floor), "color", rgba="0.85 0.55 0.25 1")
            origin = (plate_point[0], plate_point[1] + height) if i == 0 else (0.0, height - level)
            storey = ET.Element("joint", name=joint, type="prismatic")
            ET.SubElement(storey, "parent", link=below)
            ET.SubElement(storey, "child", link=floor)
            ET.SubElement(storey, "origin", xyz=f"{origin[0]!r} {origin[1]!r} 0", rpy="0 0 0")
            ET.SubElement(storey, "axis", xyz="1 0 0")
            ET.SubElement(storey, "limit", lower="-1000", upper="1000", velocity="1000", effort="1e12")
            elements += [link, storey]
            below, level = floor, height
        return elements


def with_specimen(facility, specimen: ShearFrame):
    """``facility`` with ``specimen`` on its top plate in place of the rigid payload (the URDF's
    ``specimen`` link fixed to the table, whose frame is the top plate's point); soil, actuator,
    sensors and limits unchanged. `twin.Facility.with_specimen` calls it."""
    if not isinstance(specimen, ShearFrame):
        raise FacilityError(f"with_specimen: specimen = {specimen!r} must be a twin.ShearFrame")
    root = ET.fromstring(facility.urdf)
    payload = next((j for j in root.findall("joint") if j.find("child") is not None
                    and j.find("child").get("link") == "specimen" and j.get("type") == "fixed"), None)
    if payload is None or payload.find("parent").get("link") != "table":
        raise FacilityError(f"{facility.name}: with_specimen needs the URDF's 'specimen' link fixed to "
                            "'table' (its frame marks the top plate)")
    names = {e.get("name") for e in root if e.tag in ("link", "joint")}
    clash = sorted(names & {e.get("name") for e in specimen.urdf_elements("table", (0, 0))})
    if clash:
        raise FacilityError(f"{facility.name}: with_specimen: the URDF already has {clash}")
    origin = payload.find("origin")
    xyz = [float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()]
    root.remove(next(link for link in root.findall("link") if link.get("name") == "specimen"))
    root.remove(payload)
    for element in specimen.urdf_elements("table", xyz[:2]):
        root.append(element)
    urdf = '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode")
    return facility.modified(urdf=urdf, joint_elements=(*facility.joint_elements, *specimen.joint_elements()),
                             structure=specimen, note=f"twin.with_specimen: {specimen}")


@dataclass(frozen=True, eq=False)
class SpecimenResponse:
    """A specimen's response in a run (time on axis 0; storeys bottom to top).

    displacement : (n_times x n_storeys) the floors relative to the table's top plate along its
        stroke axis [m]; drift : (n_times x n_storeys) the storeys' drifts [m];
    base_acceleration : (n_times,) the top plate's absolute acceleration along the stroke axis
        [m/s^2]; floor_acceleration : (n_times x n_storeys) the floors' absolute accelerations
        along it [m/s^2]; storey_force : (n_times x n_storeys) the force each storey's springs
        and damping resist its drift with [N]; base_shear : (n_times,) the first storey's [N];
        overturning_moment : (n_times,) the specimen's moment on the top plate [N m],
        counter-clockwise, gravity included.
    """

    displacement: np.ndarray
    drift: np.ndarray
    base_acceleration: np.ndarray
    floor_acceleration: np.ndarray
    storey_force: np.ndarray
    base_shear: np.ndarray
    overturning_moment: np.ndarray


def specimen_response(facility, q, qd, qdd, internal) -> SpecimenResponse:
    """The `SpecimenResponse` of ``facility.structure`` for the histories ``q, qd, qdd``
    (n_times x nv) and the internal states (n_times x n_internal)."""
    frame = facility.structure
    model = facility.model
    index = [joint_coordinate(model, joint, "specimen") for joint in frame.joints]
    drift, drift_d, drift_dd = (np.asarray(h)[:, index] for h in (q, qd, qdd))
    displacement = np.cumsum(drift, axis=1)
    along = np.column_stack([np.cos(q[:, 2]), np.sin(q[:, 2])])  # the stroke axis in the world
    storey_joint = model.getJointId(frame.joints[0])
    plate = model.jointPlacements[model.parents[storey_joint]].translation[:2] \
        + model.jointPlacements[storey_joint].translation[:2] - (0.0, frame.heights[0])
    zeros = np.zeros(len(q))

    def on_table(offset, rate, acceleration, height):
        """World position and acceleration of a point ``offset`` along the stroke from the plate."""
        p = np.column_stack([q[:, SLIDE_INDEX] + offset, zeros + height]) + plate
        pd = np.column_stack([qd[:, SLIDE_INDEX] + rate, zeros])
        pdd = np.column_stack([qdd[:, SLIDE_INDEX] + acceleration, zeros])
        position, _, world_acceleration = point_kinematics(q, qd, qdd, p, pd, pdd)
        return position, world_acceleration

    plate_position, plate_acceleration = on_table(0.0, 0.0, 0.0, 0.0)
    base_acceleration = (plate_acceleration * along).sum(axis=1)
    floor_acceleration = np.empty_like(displacement)
    moment = np.zeros(len(q))
    for i, (mass, height) in enumerate(zip(frame.masses, frame.heights)):
        position, acceleration = on_table(displacement[:, i], np.cumsum(drift_d, axis=1)[:, i],
                                          np.cumsum(drift_dd, axis=1)[:, i], height)
        floor_acceleration[:, i] = (acceleration * along).sum(axis=1)
        moment += moment_about(position - plate_position, mass, mass * _FLOOR_GYRATION ** 2, acceleration,
                               qdd[:, 2], facility.gravity)
    storey_force = _storey_forces(frame, drift, drift_d, internal, facility)
    return SpecimenResponse(displacement=displacement, drift=drift, base_acceleration=base_acceleration,
                            floor_acceleration=floor_acceleration, storey_force=storey_force,
                            base_shear=storey_force[:, 0].copy(), overturning_moment=moment)


def _storey_forces(frame, drift, drift_d, internal, facility):
    """Spring (linear or hysteretic) plus damping force of each storey [N] (n_times x n_storeys)."""
    if frame.hysteresis is None:
        elastic = drift * np.asarray(frame.stiffnesses)
    else:
        from .force_elements import JointElements

        elements = JointElements(facility.model, facility.joint_elements)
        z_of = {e.joint: internal[:, j] for j, (_, e) in enumerate(elements.hysteretic)}
        k, alpha = np.asarray(frame.stiffnesses), np.array([law.alpha for law in frame.hysteresis])
        z = np.column_stack([z_of[joint] for joint in frame.joints])
        elastic = alpha * k * drift + (1 - alpha) * k * z
    damping = drift_d @ frame.damping_matrix().T if frame.damping_ratio > 0 else 0.0
    return elastic + damping


# The specimen file's quantities ({value, unit, source} tables, SI) and their units.
_FRAME_UNITS = {"masses": "kg", "stiffnesses": "N/m", "damping_ratio": "-", "heights": "m"}
_LAW_UNITS = {"alpha": "-", "n": "-", "beta": "1/m^n", "gamma": "1/m^n", "A": "-"}


def read_specimen(path) -> ShearFrame:
    """The specimen of a TOML file's ``[specimen]`` table (`specimen_from_table`); errors name
    the file and the field."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            config = tomllib.load(f)
    except OSError as err:
        raise FacilityError(f"{path}: cannot read the specimen file ({err.strerror})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise FacilityError(f"{path}: malformed TOML ({err})") from None
    if not isinstance(config.get("specimen"), dict):
        raise FacilityError(f"{path}: no [specimen] table")
    return specimen_from_table(config["specimen"], str(path))


def specimen_from_table(table: dict, where: str) -> ShearFrame:
    """A `ShearFrame` from a ``[specimen]`` table: ``kind = "shear_frame"``, ``source``, and
    ``{value, unit}`` tables masses [kg], stiffnesses [N/m], damping_ratio [-], optional heights
    [m], optional ``[specimen.hysteresis]`` (alpha, n [-], beta, gamma [1/m^n], A [-]) for every
    storey."""
    allowed = {"kind", "source", "hysteresis", *_FRAME_UNITS}
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise FacilityError(f"{where}: unknown field(s) {', '.join(f'specimen.{k}' for k in unknown)} "
                            f"(expected some of {sorted(allowed)})")
    if table.get("kind") != "shear_frame":
        raise FacilityError(f"{where}: field 'specimen.kind' = {table.get('kind')!r}: expected 'shear_frame'")
    values = {name: _specimen_quantity(table, name, unit, where, required=name != "heights")
              for name, unit in _FRAME_UNITS.items()}
    law = table.get("hysteresis")
    if law is not None:
        if not isinstance(law, dict) or sorted(set(law) - set(_LAW_UNITS) - {"source"}):
            raise FacilityError(f"{where}: field 'specimen.hysteresis' must be a table of {sorted(_LAW_UNITS)}")
        values["hysteresis"] = BoucWen(**{name: _specimen_quantity(law, name, unit, where, prefix="specimen.hysteresis",
                                                                   required=name != "A")
                                          for name, unit in _LAW_UNITS.items() if name in law or name != "A"})
    try:
        return ShearFrame(**values)
    except ValueError as err:
        raise FacilityError(f"{where}: {err}") from None


def _specimen_quantity(table, name, unit, where, *, prefix="specimen", required=True):
    node = table.get(name)
    if node is None:
        if required:
            raise FacilityError(f"{where}: missing field '{prefix}.{name}'")
        return None
    if not isinstance(node, dict) or "value" not in node:
        raise FacilityError(f"{where}: field '{prefix}.{name}' must be a table with 'value' and 'unit'")
    if node.get("unit") != unit:
        raise FacilityError(f"{where}: field '{prefix}.{name}.unit' = {node.get('unit')!r}: expected {unit!r}")
    return node["value"]


def _positive(values, name) -> tuple:
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise ValueError(f"ShearFrame: {name} = {values!r} must be a sequence of numbers") from None
    if not out or not all(math.isfinite(v) and v > 0 for v in out):
        raise ValueError(f"ShearFrame: {name} = {values!r} must be finite numbers > 0")
    return out
