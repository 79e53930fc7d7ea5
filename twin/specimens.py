"""Flexible specimens on the table: a shear frame whose storeys, or a pier whose base rotation,
are Pinocchio joints.

`ShearFrame` describes N storeys, `Cantilever` a pier (a mass on a rigid column, a rotational
spring at its base, gravity's P-Delta from the dynamics themselves: the RC bridge pier of the
paper's Section 3.3); `with_specimen` puts one on a facility's top plate in place of the rigid
payload. For the frame: the URDF gains one prismatic joint per storey along the table's stroke axis,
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
import numbers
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

__all__ = ["Cantilever", "RigidBlock", "ShearFrame", "facility_with_payload", "plate_point", "SpecimenResponse", "read_specimen", "specimen_from_table", "specimen_response",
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
        zeta = _damping_ratio(self.damping_ratio, "ShearFrame")
        heights = tuple(3.0 * (i + 1) for i in range(n)) if self.heights is None else _positive(self.heights, "heights")
        if len(heights) != n or any(b <= a for a, b in zip(heights[:-1], heights[1:])):
            raise ValueError(f"ShearFrame: heights = {self.heights!r} must be {n} increasing heights [m]")
        laws = self.hysteresis
        if laws is not None:
            try:
                laws = (laws,) * n if isinstance(laws, BoucWen) else tuple(laws)
            except TypeError:
                laws = ()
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

    def joint_elements(self, gravity: float = 0.0) -> list:
        """The storeys' springs (linear or hysteretic) and the modal damping (``gravity`` [m/s^2]
        does not enter a frame's)."""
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
            origin = (plate_point[0], plate_point[1] + height) if i == 0 else (0.0, height - level)
            elements += [_link(floor, mass, mass * _FLOOR_GYRATION ** 2, (0.0, 0.0), "2.0 0.3 2.0", (0.0, 0.0)),
                         _joint(joint, "prismatic", below, floor, origin, axis="1 0 0",
                                limit=dict(lower="-1000", upper="1000", velocity="1000", effort="1e12"))]
            below, level = floor, height
        return elements


@dataclass(frozen=True)
class Cantilever:
    """A pier on the table: its mass at the top of a rigid column of ``height``, on a revolute
    joint ``rocking`` at the top plate with a rotational spring; the rotation theta [rad] is
    positive leaning towards +x (the stroke's direction), and gravity's P-Delta moment
    ``m g h sin(theta)`` comes from the dynamics.

    Parameters
    ----------
    mass : float
        Mass at the top [kg] > 0.
    height : float
        Of the mass above the plate [m] > 0.
    stiffness : float
        Rotational stiffness of the base [N m/rad]; above the P-Delta's ``m g h``, so that the
        pier stands.
    damping_ratio : float
        zeta of its fixed-base mode [-] in [0, 1): a dashpot ``2 zeta sqrt((k - m g h) J)`` with
        ``J = m h^2 + inertia``.
    inertia : float
        Of the top mass about its centre [kg m^2] > 0 (default: a 1 m radius of gyration).
    hysteresis : BoucWen, optional
        The base's law on theta (beta, gamma [1/rad^n]); None for a linear base.
    """

    mass: float
    height: float
    stiffness: float
    damping_ratio: float
    inertia: float | None = None
    hysteresis: BoucWen | None = None

    def __post_init__(self):
        for name in ("mass", "height", "stiffness", "inertia"):
            value = getattr(self, name)
            if value is None and name == "inertia":
                continue
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real) \
                    or not (math.isfinite(value) and value > 0):
                raise ValueError(f"Cantilever: {name} = {value!r} must be a finite number > 0")
            object.__setattr__(self, name, float(value))
        object.__setattr__(self, "damping_ratio", _damping_ratio(self.damping_ratio, "Cantilever"))
        if self.hysteresis is not None and not isinstance(self.hysteresis, BoucWen):
            raise ValueError(f"Cantilever: hysteresis = {self.hysteresis!r} must be a BoucWen")

    joints = ("rocking",)
    n_storeys = 1

    @property
    def top_inertia(self) -> float:
        """Of the top mass about its centre [kg m^2]."""
        return self.mass * _FLOOR_GYRATION ** 2 if self.inertia is None else float(self.inertia)

    def base_damping(self, gravity: float) -> float:
        """The base dashpot [N m s/rad] for ``damping_ratio`` under ``gravity`` [m/s^2]."""
        inertia = self.mass * self.height ** 2 + self.top_inertia
        standing = self.stiffness - self.mass * gravity * self.height
        if not standing > 0:
            raise FacilityError(f"Cantilever: stiffness = {self.stiffness!r} N m/rad does not hold the pier up "
                                f"against gravity's P-Delta m g h = {self.mass * gravity * self.height:.4g} N m/rad")
        return 2.0 * self.damping_ratio * math.sqrt(standing * inertia)

    def joint_elements(self, gravity: float) -> list:
        """The base's spring (linear or hysteretic) with its dashpot."""
        damping = self.base_damping(gravity)
        if self.hysteresis is None:
            return [JointSpringDashpot("rocking", self.stiffness, damping)]
        return [HystereticSpring("rocking", self.stiffness, self.hysteresis), JointSpringDashpot("rocking", 0.0, damping)]

    def urdf_elements(self, parent: str, plate_point) -> list:
        """The pier's link and its revolute joint on ``parent`` at ``plate_point`` (x, y) [m]."""
        link = _link("pier", self.mass, self.top_inertia, (0.0, self.height), "0.3 %r 0.3" % self.height,
                     (0.0, self.height / 2))
        joint = _joint("rocking", "revolute", parent, "pier", plate_point, axis="0 0 -1",
                       limit=dict(lower="-1.5", upper="1.5", velocity="100", effort="1e12"))
        return [link, joint]


def _link(name, mass, inertia, com, box, box_centre):
    """A URDF link: ``mass`` [kg] at ``com`` (x, y) [m] with ``inertia`` [kg m^2], a box visual."""
    link = ET.Element("link", name=name)
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=f"{com[0]!r} {com[1]!r} 0", rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=repr(float(mass)))
    value = repr(float(inertia))
    ET.SubElement(inertial, "inertia", ixx=value, iyy=value, izz=value, ixy="0", ixz="0", iyz="0")
    visual = ET.SubElement(link, "visual")
    ET.SubElement(visual, "origin", xyz=f"{box_centre[0]!r} {box_centre[1]!r} 0", rpy="0 0 0")
    ET.SubElement(ET.SubElement(visual, "geometry"), "box", size=box)
    ET.SubElement(ET.SubElement(visual, "material", name=name), "color", rgba="0.85 0.55 0.25 1")
    return link


def _joint(name, kind, parent, child, origin, *, axis, limit):
    """A URDF joint from ``parent`` to ``child`` at ``origin`` (x, y) [m]."""
    joint = ET.Element("joint", name=name, type=kind)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    ET.SubElement(joint, "origin", xyz=f"{origin[0]!r} {origin[1]!r} 0", rpy="0 0 0")
    ET.SubElement(joint, "axis", xyz=axis)
    ET.SubElement(joint, "limit", **limit)
    return joint


@dataclass(frozen=True)
class RigidBlock:
    """A rigid specimen block fixed on the top plate (the default payload; `twin.Payload` is
    its earlier name).

    mass [kg] > 0; height: its centre of mass above the plate [m] > 0 (the block is 2 x height
    tall); footprint: (x along the stroke, z across) [m], each > 0. Inertia of a uniform block.
    """

    mass: float
    height: float
    footprint: tuple = (2.4, 2.4)

    def __post_init__(self):
        if isinstance(self.footprint, (str, bytes)) or np.shape(self.footprint) != (2,):
            raise FacilityError(f"RigidBlock footprint = {self.footprint!r} must be 2 numbers (x, z) [m]")
        object.__setattr__(self, "footprint", tuple(self.footprint))
        values = {"mass": self.mass, "height": self.height,
                  "footprint[0]": self.footprint[0], "footprint[1]": self.footprint[1]}
        for label, value in values.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value <= 0:
                raise FacilityError(f"RigidBlock {label} = {value!r} must be a finite number > 0 "
                                    "[kg for mass, m otherwise]")

    def inertia(self) -> tuple:
        """(ixx, iyy, izz) about its centre of mass [kg m^2]: box x, 2 height, z."""
        x, y, z = self.footprint[0], 2.0 * self.height, self.footprint[1]
        m = self.mass / 12.0
        return m * (y * y + z * z), m * (x * x + z * z), m * (x * x + y * y)


def _specimen_urdf(urdf: str, payload: RigidBlock, where: str) -> str:
    """The URDF text with the ``specimen`` link's inertial and visual set to `payload`."""
    root = ET.fromstring(urdf)
    link = next((ln for ln in root.findall("link") if ln.get("name") == "specimen"), None)
    if link is None or link.find("inertial") is None:
        raise FacilityError(f"{where}: the URDF has no 'specimen' link with an <inertial> to "
                            "replace (add one, fixed to the table, to plan with a payload)")
    centre = f"0 {payload.height!r} 0"
    inertial = link.find("inertial")
    for tag in ("origin", "mass", "inertia"):
        if inertial.find(tag) is None:
            ET.SubElement(inertial, tag)
    inertial.find("origin").attrib = {"xyz": centre, "rpy": "0 0 0"}
    inertial.find("mass").attrib = {"value": repr(float(payload.mass))}
    ixx, iyy, izz = payload.inertia()
    inertial.find("inertia").attrib = {"ixx": repr(ixx), "iyy": repr(iyy), "izz": repr(izz),
                                       "ixy": "0", "ixz": "0", "iyz": "0"}
    size = f"{payload.footprint[0]!r} {2.0 * payload.height!r} {payload.footprint[1]!r}"
    for visual in link.findall("visual"):
        if visual.find("origin") is not None:
            visual.find("origin").attrib = {"xyz": centre, "rpy": "0 0 0"}
        box = visual.find("geometry/box")
        if box is not None:
            box.set("size", size)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode")


def facility_with_payload(facility, payload: RigidBlock):
    """`facility` with its ``specimen`` link replaced by `payload` (URDF edited, rebuilt).

    The soil, oil column, sensors and limits are those of `facility`.
    """
    where = f"{facility.name} with payload {payload.mass:g} kg"
    urdf = _specimen_urdf(facility.urdf, payload, where)
    return facility.modified(urdf=urdf, note=f"twin.with_specimen: {payload}")


def with_specimen(facility, specimen):
    """``facility`` with ``specimen`` on its top plate in place of the rigid payload (the URDF's
    ``specimen`` link fixed to the table, whose frame is the top plate's point: the specimen
    stands at its (x, y); its z and orientation are not used); soil, actuator, sensors and
    limits unchanged. `twin.Facility.with_specimen` calls it."""
    if facility.structure is not None:
        raise FacilityError(f"{facility.name} already carries a {type(facility.structure).__name__}; mount a "
                            "specimen on the facility without one")
    if isinstance(specimen, RigidBlock):
        return facility_with_payload(facility, specimen)
    if not isinstance(specimen, (ShearFrame, Cantilever)):
        raise FacilityError(f"with_specimen: specimen = {specimen!r} must be a twin.ShearFrame, a "
                            "twin.Cantilever or a twin.RigidBlock")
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
    elements = specimen.joint_elements(facility.gravity)
    return facility.modified(urdf=urdf, joint_elements=(*facility.joint_elements, *elements),
                             structure=specimen, note=f"twin.with_specimen: {specimen}")


@dataclass(frozen=True, eq=False)
class SpecimenResponse:
    """A specimen's response in a run (time on axis 0; storeys bottom to top).

    displacement : (n_times x n_storeys) the floors relative to the table's top plate along its
        stroke axis [m]; drift : (n_times x n_storeys) the storeys' drifts [m];
    base_acceleration : (n_times,) the top plate's absolute acceleration along the stroke axis
        [m/s^2]; floor_acceleration : (n_times x n_storeys) the floors' absolute accelerations
        along it [m/s^2]; storey_force : (n_times x n_storeys) the force each storey's springs
        and damping resist its drift with [N] (a pier's: its base moment over its height);
        base_shear : (n_times,) the first storey's force (a pier's: minus its top mass times
        the top's acceleration along the stroke, the base's horizontal reaction) [N];
        overturning_moment : (n_times,) the moment the top plate exerts on the specimen about
        the plate point [N m], counter-clockwise, gravity included (the specimen's overturning
        moment on the plate is its negative; `Result.overturning_moment` has the same sign).
    """

    displacement: np.ndarray
    drift: np.ndarray
    base_acceleration: np.ndarray
    floor_acceleration: np.ndarray
    storey_force: np.ndarray
    base_shear: np.ndarray
    overturning_moment: np.ndarray

    def format(self) -> str:
        """The peaks per floor as aligned text: displacement relative to the table, drift,
        absolute acceleration, storey force; then the base's."""
        lines = [f"{'floor':<8}{'displacement [m]':>18}{'drift [m]':>12}{'acceleration [m/s^2]':>22}"
                 f"{'storey force [N]':>18}"]
        for i in range(self.displacement.shape[1]):
            lines.append(f"{i + 1:<8}{abs(self.displacement[:, i]).max():>18.4g}{abs(self.drift[:, i]).max():>12.4g}"
                         f"{abs(self.floor_acceleration[:, i]).max():>22.4g}{abs(self.storey_force[:, i]).max():>18.4g}")
        lines.append(f"base acceleration {abs(self.base_acceleration).max():.4g} m/s^2, base shear "
                     f"{abs(self.base_shear).max():.4g} N, overturning moment {abs(self.overturning_moment).max():.4g} N m")
        return "\n".join(lines)


def plate_point(facility) -> np.ndarray:
    """The top-plate point a mounted specimen stands on, in the reaction mass's frame at Q4 = 0
    (x, y) [m]: its first joint's origin, less the first storey's height for a frame."""
    specimen, model = facility.structure, facility.model
    base = model.getJointId(specimen.joints[0])
    plate = model.jointPlacements[model.parents[base]].translation[:2] + model.jointPlacements[base].translation[:2]
    return plate - (0.0, specimen.heights[0]) if isinstance(specimen, ShearFrame) else plate


def specimen_response(facility, q, qd, qdd, internal) -> SpecimenResponse:
    """The `SpecimenResponse` of ``facility.structure`` for the histories ``q, qd, qdd``
    (n_times x nv) and the internal states (n_times x n_internal). For a `Cantilever` the one
    "floor" is the top mass: displacement and drift are its sway ``h sin(theta)`` [m], the
    storey force the base's moment over ``h`` [N]."""
    specimen = facility.structure
    model = facility.model
    index = [joint_coordinate(model, joint, "specimen") for joint in specimen.joints]
    u, ud, udd = (np.asarray(h)[:, index] for h in (q, qd, qdd))
    along = np.column_stack([np.cos(q[:, 2]), np.sin(q[:, 2])])  # the stroke axis in the world
    plate = plate_point(facility)
    if isinstance(specimen, ShearFrame):
        sway, sway_d, sway_dd = (np.cumsum(h, axis=1) for h in (u, ud, udd))
        rise = np.broadcast_to(np.asarray(specimen.heights), u.shape)
        rise_d = rise_dd = np.zeros_like(u)
        masses, inertias, turn = specimen.masses, [m * _FLOOR_GYRATION ** 2 for m in specimen.masses], 0.0
    else:
        h, th, w, wd = specimen.height, u, ud, udd
        sway, rise = h * np.sin(th), h * np.cos(th)
        sway_d, rise_d = h * np.cos(th) * w, -h * np.sin(th) * w
        sway_dd, rise_dd = h * (np.cos(th) * wd - np.sin(th) * w * w), -h * (np.sin(th) * wd + np.cos(th) * w * w)
        masses, inertias, turn = (specimen.mass,), (specimen.top_inertia,), -udd[:, 0]  # axis 0 0 -1
    zeros = np.zeros(len(q))

    def on_table(x, xd, xdd, y, yd, ydd):
        """World position and acceleration of the point (x, y) from the plate in the table's frame."""
        p = np.column_stack([q[:, SLIDE_INDEX] + x, y]) + plate
        pd = np.column_stack([qd[:, SLIDE_INDEX] + xd, yd])
        pdd = np.column_stack([qdd[:, SLIDE_INDEX] + xdd, ydd])
        position, _, world_acceleration = point_kinematics(q, qd, qdd, p, pd, pdd)
        return position, world_acceleration

    plate_position, plate_acceleration = on_table(zeros, zeros, zeros, zeros, zeros, zeros)
    floor_acceleration = np.empty_like(sway)
    moment = np.zeros(len(q))
    for i, (mass, inertia) in enumerate(zip(masses, inertias)):
        position, acceleration = on_table(sway[:, i], sway_d[:, i], sway_dd[:, i], rise[:, i], rise_d[:, i],
                                          rise_dd[:, i])
        floor_acceleration[:, i] = (acceleration * along).sum(axis=1)
        moment += moment_about(position - plate_position, mass, inertia, acceleration, qdd[:, 2] + turn,
                               facility.gravity)
    storey_force = _storey_forces(specimen, index, q, qd, internal, facility)
    # a frame's base shear is its first storey's force; a pier's, the top mass's inertia along
    # the stroke (the base's horizontal reaction, with a storey's sign)
    base_shear = storey_force[:, 0].copy() if isinstance(specimen, ShearFrame) else -specimen.mass * floor_acceleration[:, 0]
    return SpecimenResponse(displacement=sway, drift=sway if isinstance(specimen, Cantilever) else u,
                            base_acceleration=(plate_acceleration * along).sum(axis=1),
                            floor_acceleration=floor_acceleration, storey_force=storey_force,
                            base_shear=base_shear, overturning_moment=moment)


def _storey_forces(specimen, index, q, qd, internal, facility):
    """The force each storey's elements resist its drift with [N] (n_times x n_storeys): minus
    their generalised force on its coordinate (`twin.force_elements.JointElements`, the very
    elements the run integrated); a pier's base moment over its height."""
    forces = facility.resolved_elements.generalized_forces(
        np.asarray(q).T, np.asarray(qd).T, np.asarray(internal).T)
    resisting = -np.column_stack([np.broadcast_to(forces[i], (len(q),)) for i in index])
    return resisting if isinstance(specimen, ShearFrame) else resisting / specimen.height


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


def specimen_from_table(table: dict, where: str):
    """A `ShearFrame` or `Cantilever` from a ``[specimen]`` table: ``kind`` ("shear_frame" or
    "cantilever"), ``source``, and ``{value, unit}`` tables in SI: for a frame masses [kg],
    stiffnesses [N/m], damping_ratio [-], optional heights [m]; for a pier mass [kg], height
    [m], stiffness [N m/rad], damping_ratio [-], optional inertia [kg m^2]; and an optional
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
    values = {name: _specimen_quantity(table, name, unit, where, required=name not in optional)
              for name, unit in units.items()}
    law = table.get("hysteresis")
    law_units = {"alpha": "-", "n": "-", "beta": f"1/{length}^n", "gamma": f"1/{length}^n", "A": "-"}
    if law is not None and (not isinstance(law, dict) or sorted(set(law) - set(law_units) - {"source"})):
        raise FacilityError(f"{where}: field 'specimen.hysteresis' must be a table of {sorted(law_units)}")
    try:
        if law is not None:
            values["hysteresis"] = BoucWen(**{name: _specimen_quantity(law, name, unit, where, prefix="specimen.hysteresis")
                                              for name, unit in law_units.items() if name in law or name != "A"})
        return cls(**values)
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
    """A ShearFrame's sequence ``values`` as floats, each finite and > 0."""
    try:
        sequence = not isinstance(values, (str, bytes, dict, set)) and np.ndim(values) == 1 \
            and not any(isinstance(v, (bool, np.bool_, str, bytes)) for v in values)
        out = tuple(float(v) for v in values) if sequence else None
    except (TypeError, ValueError):  # not iterable, ragged, or not numbers
        out = None
    if out is None:
        raise ValueError(f"ShearFrame: {name} = {values!r} must be a sequence of numbers")
    if not out or not all(math.isfinite(v) and v > 0 for v in out):
        raise ValueError(f"ShearFrame: {name} = {values!r} must be finite numbers > 0")
    return out


def _damping_ratio(value, kind) -> float:
    """A specimen's damping ratio as a float in [0, 1), or a ValueError naming ``kind``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real) or not 0.0 <= value < 1.0:
        raise ValueError(f"{kind}: damping_ratio = {value!r} must be a number in [0, 1)")
    return float(value)
