"""The facility's URDF: the chain it must describe, checked before Pinocchio builds it.

The chain: the root link -> planar joint (axis 0 0 1) -> ``reaction_mass`` -> prismatic joint
along the reaction mass's x axis -> ``table``; below the table any further joints of one
coordinate each (a specimen's storeys or rocking blocks), prismatic along an axis in the plane
XY or revolute about z, and fixed joints anywhere (their links move with their parent). Every
refusal names the file (or ``from_parameters``), the element and what is wrong, so Pinocchio's
and the XML parser's messages never reach the user.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from ..dynamics import REACTION_MASS_JOINT, TABLE_JOINT
from .values import FacilityError, Limits, PayloadInertia

__all__ = ["locked_foundation_urdf", "rigid_floor_urdf", "two_body_urdf"]

# the joint types below the table, each one coordinate (nq == nv == 1) moving in the plane XY
_SPECIMEN_JOINT_TYPES = ("prismatic", "revolute")
_TOLERANCE = 1e-12  # of a unit axis or an rpy angle [rad]: "exactly" up to the file's round-off


def two_body_urdf(m1, I1, m2, I2, table_offset) -> str:
    """URDF text of the two-body chain of `Facility.from_parameters`.

    m1 [kg], I1 [kg m^2] the reaction mass, m2 [kg], I2 [kg m^2] the table; table_offset (a, b)
    [m] the slide's origin in the reaction-mass frame. Both links get a spherical inertia (Ixx =
    Iyy = Izz, physical for any value > 0) and, for the viewer, a box visual: the cube of side
    sqrt(6 I / m) that has that inertia.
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
            f'<origin xyz="{float(a)!r} {float(b)!r} 0"/><axis xyz="1 0 0"/>'
            '<limit lower="-1e3" upper="1e3" velocity="1e3" effort="1e12"/></joint>\n'
            '</robot>\n')


# A rigid foundation's generated platen (`rigid_floor_urdf`): a cube of this mean density [kg/m^3]
# (a ribbed steel platen's, order of magnitude; it sizes the drawing only), on a floor slab drawn
# this many times the platen's side wide and this thick [m].
_PLATEN_DENSITY = 1000.0
_FLOOR_WIDTH = 4.0
_FLOOR_THICKNESS = 0.5


def rigid_floor_urdf(table_mass, limits: Limits | None = None) -> str:
    """URDF text of a platen of ``table_mass`` [kg] on a rigid foundation (the facility file's
    ``[table.mass]``).

    The chain the facility needs: ``reaction_mass`` is the strong floor (its planar joint is
    locked, so its inertia enters nothing: 1 kg, 1 kg m^2 fill the field URDF requires), the
    ``table`` a cube of the platen's mass at `_PLATEN_DENSITY` (its inertia about z enters
    nothing either, the platen only slides), its centre of gravity above the floor's top
    surface at y = 0, and a massless ``specimen`` link fixed at its top plate's centre, where
    `twin.Facility.with_specimen` mounts a specimen. ``limits`` (`Limits`): the slide's stroke,
    velocity and actuator force become the prismatic joint's limits (1e3 m, 1e3 m/s, 1e12 N
    where not given), so the file's limits and the URDF's agree.
    """
    mass = float(table_mass)
    side = (mass / _PLATEN_DENSITY) ** (1.0 / 3.0)
    inertia = mass * side * side / 6.0
    limits = limits or Limits()
    stroke = 1e3 if limits.stroke is None else float(limits.stroke)
    velocity = 1e3 if limits.velocity is None else float(limits.velocity)
    effort = 1e12 if limits.actuator_force is None else float(limits.actuator_force)
    floor = _FLOOR_WIDTH * side
    return ('<?xml version="1.0"?>\n<robot name="rigid_floor_facility">\n'
            '  <link name="ground"/>\n'
            '  <link name="reaction_mass">\n'
            '    <inertial><origin xyz="0 0 0"/><mass value="1.0"/>'
            '<inertia ixx="1.0" iyy="1.0" izz="1.0" ixy="0" ixz="0" iyz="0"/></inertial>\n'
            f'    <visual><origin xyz="0 {-_FLOOR_THICKNESS / 2!r} 0"/><geometry><box size="{floor!r} '
            f'{_FLOOR_THICKNESS!r} {floor!r}"/></geometry><material name="floor"><color rgba="0.62 0.62 0.60 1"/>'
            '</material></visual>\n'
            '  </link>\n'
            '  <link name="table">\n'
            f'    <inertial><origin xyz="0 0 0"/><mass value="{mass!r}"/><inertia ixx="{inertia!r}" '
            f'iyy="{inertia!r}" izz="{inertia!r}" ixy="0" ixz="0" iyz="0"/></inertial>\n'
            f'    <visual><geometry><box size="{side!r} {side!r} {side!r}"/></geometry><material name="table">'
            '<color rgba="0.20 0.35 0.75 1"/></material></visual>\n'
            '  </link>\n'
            '  <link name="specimen"/>\n'
            '  <joint name="floor" type="planar"><parent link="ground"/><child link="reaction_mass"/>'
            '<origin xyz="0 0 0"/><axis xyz="0 0 1"/></joint>\n'
            f'  <joint name="slide" type="prismatic"><parent link="reaction_mass"/><child link="table"/>'
            f'<origin xyz="0 {side / 2!r} 0"/><axis xyz="1 0 0"/>'
            f'<limit lower="{-stroke!r}" upper="{stroke!r}" velocity="{velocity!r}" effort="{effort!r}"/></joint>\n'
            f'  <joint name="payload" type="fixed"><parent link="table"/><child link="specimen"/>'
            f'<origin xyz="0 {side / 2!r} 0"/></joint>\n'
            '</robot>\n')


def locked_foundation_urdf(urdf: str) -> str:
    """The (checked) facility URDF with its planar joint fixed at its origin: the chain above a
    rigid foundation, the model both kernels integrate the free coordinates on (Pinocchio's
    parser merges the locked reaction mass into the root, as ``buildReducedModel`` at the
    neutral configuration does)."""
    root = ET.fromstring(urdf)
    planar = [joint for joint in root.findall("joint") if joint.get("type") == "planar"]
    if len(planar) != 1:
        raise FacilityError(f"locked_foundation_urdf: expected one planar joint (the soil's), found {len(planar)}")
    joint = planar[0]
    joint.set("type", "fixed")
    for tag in ("axis", "limit", "dynamics"):
        for element in joint.findall(tag):
            joint.remove(element)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode")


def build_model(urdf: str, where: str):
    """Check the URDF's structure, numbers and inertias, build it with Pinocchio.

    Returns (model, specimen): the ``pin.Model`` and the `PayloadInertia` of the payload fixed to the table (None
    without a link ``specimen`` fixed to it). ``where`` names the source in messages.
    """
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as err:
        raise FacilityError(f"{where}: malformed URDF XML ({err})") from None
    if root.tag != "robot":
        raise FacilityError(f"{where}: the URDF's root element is <{root.tag}>, expected <robot>")
    links = _unique(root.findall("link"), "link", where)
    joints = _unique(root.findall("joint"), "joint", where)
    for required in ("reaction_mass", "table"):
        if required not in links:
            raise FacilityError(f"{where}: missing link '{required}' (links found: {sorted(links)})")
    parent_joint = _tree(links, joints, where)
    soil = _chain_joint(parent_joint, "reaction_mass", "planar", where)
    slide = _chain_joint(parent_joint, "table", "prismatic", where)
    roots = sorted(set(links) - set(parent_joint))
    if roots != [_link_of(soil, "parent")]:
        raise FacilityError(f"{where}: the links must form one tree whose root is the parent of the planar joint "
                            f"'{soil.get('name')}', '{_link_of(soil, 'parent')}'; found root links {roots}")
    if _link_of(slide, "parent") != "reaction_mass":
        raise FacilityError(f"{where}: joint '{slide.get('name')}' must have parent link 'reaction_mass', "
                            f"got {_link_of(slide, 'parent')!r}")
    _check_axis(soil, (0, 0, 1), "planar joint", "must be 0 0 1 (the normal of the plane XY of Q1, Q2, Q3)", where)
    _check_axis(slide, (1, 0, 0), "prismatic joint", "must be 1 0 0 (Q4 is along the reaction mass's x axis)",
                where)
    for joint in joints.values():
        _check_joint(joint, parent_joint, where)
    for link in links.values():
        _check_inertial(link, where)
    for required in ("reaction_mass", "table"):
        if links[required].find("inertial") is None:
            raise FacilityError(f"{where}: link '{required}' has no <inertial>")
    try:
        model = pin.buildModelFromXML(urdf)
    except (RuntimeError, ValueError) as err:  # the checks above leave no case known to reach here
        raise FacilityError(f"{where}: Pinocchio cannot build the URDF ({err})") from None
    if np.linalg.norm(model.inertias[REACTION_MASS_JOINT].lever) > _TOLERANCE:
        raise FacilityError(f"{where}: link 'reaction_mass' inertial origin = "
                            f"{model.inertias[REACTION_MASS_JOINT].lever.tolist()}: must be 0 0 0, the planar "
                            "joint's frame (Q1, Q2 are the displacement of its centre of gravity)")
    for j in range(TABLE_JOINT + 1, model.njoints):
        if not model.inertias[j].mass > 0:
            raise FacilityError(f"{where}: joint '{model.names[j]}' moves no mass: its child link "
                                f"'{_link_of(joints[model.names[j]], 'child')}' (with the links fixed to it) "
                                "needs an <inertial>")
    return model, _payload(model)


def check_joint_limits(model: pin.Model, limits: Limits, urdf_path, config_path):
    """The URDF's slide limits and the facility file's limits must say the same thing."""
    iq, iv = model.idx_qs[TABLE_JOINT], model.idx_vs[TABLE_JOINT]
    pairs = (("stroke", float(model.upperPositionLimit[iq])), ("stroke", -float(model.lowerPositionLimit[iq])),
             ("velocity", float(model.velocityLimit[iv])), ("actuator_force", float(model.effortLimit[iv])))
    for name, urdf_value in pairs:
        value = getattr(limits, name)
        if value is not None and not math.isclose(value, urdf_value, rel_tol=1e-9):
            raise FacilityError(f"{config_path}: limits.{name} = {value!r} disagrees with the prismatic "
                                f"joint's limit {urdf_value!r} in {urdf_path}")


def check_end_caps(limits: Limits, servo, config_path):
    """The servo's ``half_stroke`` (the piston's travel to an end cap) lies at the file's stroke
    limit (``limits.stroke``, the URDF's slide limit: `check_joint_limits`) or past it by less
    than the limit again: end caps sit just past the working stroke."""
    stroke = limits.stroke
    if servo is None or stroke is None:
        return
    if not stroke <= servo.half_stroke <= 2.0 * stroke:
        raise FacilityError(f"{config_path}: field 'servo.half_stroke' = {servo.half_stroke!r} m lies outside the "
                            f"accepted range [{stroke:g}, {2.0 * stroke:g}] m: the piston's end caps lie at the "
                            f"table's stroke limit (limits.stroke = {stroke:g} m) or just past it; a unit slip?")


def _unique(elements, tag, where) -> dict:
    by_name = {}
    for element in elements:
        name = element.get("name")
        if not name:
            raise FacilityError(f"{where}: a <{tag}> has no name")
        if name in by_name:
            raise FacilityError(f"{where}: {tag} name '{name}' is used twice")
        by_name[name] = element
    return by_name


def _link_of(joint, end):
    element = joint.find(end)
    return element.get("link") if element is not None else None


def _tree(links, joints, where) -> dict:
    """link name -> the joint whose child it is; each link has one parent joint, without loops."""
    parent_joint = {}
    for name, joint in joints.items():
        for end in ("parent", "child"):
            link = _link_of(joint, end)
            if link is None:
                raise FacilityError(f"{where}: joint '{name}' has no <{end} link=\"...\"/>")
            if link not in links:
                raise FacilityError(f"{where}: joint '{name}' {end} link '{link}' is not a link of the URDF "
                                    f"(links found: {sorted(links)})")
        child = _link_of(joint, "child")
        if child in parent_joint:
            raise FacilityError(f"{where}: link '{child}' is the child of two joints, "
                                f"'{parent_joint[child].get('name')}' and '{name}'")
        parent_joint[child] = joint
    for link in links:
        seen = set()
        while link in parent_joint:
            if link in seen:
                raise FacilityError(f"{where}: the joints form a loop through link '{link}'")
            seen.add(link)
            link = _link_of(parent_joint[link], "parent")
    return parent_joint


def _chain_joint(parent_joint, child, kind, where):
    joint = parent_joint.get(child)
    if joint is None:
        raise FacilityError(f"{where}: missing joint: no joint has child link '{child}' (a {kind} joint is required)")
    if joint.get("type") != kind:
        raise FacilityError(f"{where}: joint '{joint.get('name')}' (child '{child}') has type "
                            f"'{joint.get('type')}', expected '{kind}'")
    rpy = _origin(joint, "rpy", where)
    if any(abs(v) > _TOLERANCE for v in rpy):
        raise FacilityError(f"{where}: joint '{joint.get('name')}' origin rpy = {rpy}: must be 0 0 0 "
                            "(Q1..Q4 are measured along the parent's axes)")
    return joint


def _check_joint(joint, parent_joint, where):
    """Numbers of every joint; the kind, axis and place of a joint below the table."""
    name, kind = joint.get("name"), joint.get("type")
    _origin(joint, "xyz", where)
    _origin(joint, "rpy", where)
    if kind in _SPECIMEN_JOINT_TYPES:
        _check_limit(joint, where)
    if kind == "fixed" or _link_of(joint, "child") in ("reaction_mass", "table"):
        return
    if "table" not in _ancestors(_link_of(joint, "parent"), parent_joint):
        raise FacilityError(f"{where}: joint '{name}' (type '{kind}', parent link '{_link_of(joint, 'parent')}') "
                            "does not descend from the table: only the planar joint of 'reaction_mass' and "
                            "the slide of 'table' may carry links elsewhere (or a fixed joint)")
    if kind not in _SPECIMEN_JOINT_TYPES:
        why = (" (Pinocchio gives it two coordinates, cos and sin; use 'revolute' with limits)"
               if kind == "continuous" else "")
        raise FacilityError(f"{where}: joint '{name}' below the table has type '{kind}'{why}: expected one of "
                            f"{list(_SPECIMEN_JOINT_TYPES)} (one coordinate each) or 'fixed'")
    axis = _world_axis(joint, parent_joint, where)
    if kind == "prismatic" and abs(axis[2]) > _TOLERANCE:
        raise FacilityError(f"{where}: prismatic joint '{name}' axis = {_axis(joint, where)} is "
                            f"{np.round(axis, 12).tolist()} in the world: it must lie in the plane XY (z = 0)")
    if kind == "revolute" and np.hypot(axis[0], axis[1]) > _TOLERANCE:
        raise FacilityError(f"{where}: revolute joint '{name}' axis = {_axis(joint, where)} is "
                            f"{np.round(axis, 12).tolist()} in the world: it must be along z (rotation in the "
                            "plane XY)")


def _check_axis(joint, expected, what, why, where):
    axis = _axis(joint, where)
    if not np.allclose(axis, expected, rtol=0, atol=_TOLERANCE):
        raise FacilityError(f"{where}: {what} '{joint.get('name')}' axis = {axis}: {why}")


def _ancestors(link, parent_joint) -> list:
    """``link`` and the links above it, up to the root."""
    chain = [link]
    while chain[-1] in parent_joint:
        chain.append(_link_of(parent_joint[chain[-1]], "parent"))
    return chain


def _world_axis(joint, parent_joint, where) -> np.ndarray:
    """The joint's unit axis in the world frame at the reference configuration."""
    rotation = pin.rpy.rpyToMatrix(*_origin(joint, "rpy", where))
    for link in _ancestors(_link_of(joint, "parent"), parent_joint)[:-1]:
        rotation = pin.rpy.rpyToMatrix(*_origin(parent_joint[link], "rpy", where)) @ rotation
    axis = np.array(_axis(joint, where))
    return rotation @ axis / np.linalg.norm(axis)


def _axis(joint, where) -> list:
    """The joint's axis (URDF's default 1 0 0 when absent); a non-zero vector of 3 finite numbers."""
    element = joint.find("axis")
    axis = _floats(element.get("xyz", "1 0 0") if element is not None else "1 0 0", where,
                   f"joint '{joint.get('name')}' axis xyz")
    if not any(axis):
        raise FacilityError(f"{where}: joint '{joint.get('name')}' axis xyz = {axis}: must be a non-zero vector")
    return axis


def _origin(parent, attribute, where, what=None) -> list:
    """The xyz [m] or rpy [rad] of the <origin> of a joint (or of ``what``, e.g. an inertial)."""
    element = parent.find("origin")
    return _floats(element.get(attribute, "0 0 0") if element is not None else "0 0 0", where,
                   f"{what or 'joint ' + repr(parent.get('name'))} origin {attribute}")


def _check_limit(joint, where):
    """A prismatic or revolute joint's <limit>: finite numbers, velocity and effort >= 0, lower <= upper."""
    name = joint.get("name")
    limit = joint.find("limit")
    if limit is None:
        raise FacilityError(f"{where}: {joint.get('type')} joint '{name}' has no <limit> (URDF requires "
                            "effort and velocity)")
    values = {}
    for key, default in (("lower", "0"), ("upper", "0"), ("velocity", None), ("effort", None)):
        text = limit.get(key, default)
        if text is None:
            raise FacilityError(f"{where}: joint '{name}' <limit> has no {key} (URDF requires effort and velocity)")
        (values[key],) = _floats(text, where, f"joint '{name}' limit {key}", count=1)
    for key in ("velocity", "effort"):
        if values[key] < 0:
            raise FacilityError(f"{where}: joint '{name}' limit {key} = {values[key]!r}: must be >= 0")
    if values["lower"] > values["upper"]:
        raise FacilityError(f"{where}: joint '{name}' limit lower = {values['lower']!r} is above "
                            f"upper = {values['upper']!r}")


def _payload(model: pin.Model) -> PayloadInertia | None:
    if not model.existFrame("specimen"):
        return None
    frame = model.frames[model.getFrameId("specimen")]
    if frame.parentJoint != TABLE_JOINT or model.frames[frame.parentFrame].type != pin.FrameType.FIXED_JOINT:
        return None  # a link on a specimen's joint moves relative to the table: not a rigid payload
    # Pinocchio keeps a fixed link's inertia on the frame of the joint that fixes it
    inertia = model.frames[frame.parentFrame].inertia
    com = frame.placement.act(inertia.lever)
    return PayloadInertia(mass=float(inertia.mass), centre_of_mass=(float(com[0]), float(com[1])),
                    plate_point=(float(frame.placement.translation[0]), float(frame.placement.translation[1])),
                    inertia=float(inertia.inertia[2, 2]))


def _floats(text, where, what, count=3) -> list:
    """``count`` finite numbers of an attribute's text, or a FacilityError naming ``what``."""
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        values = None
    if values is None or len(values) != count or not all(math.isfinite(v) for v in values):
        raise FacilityError(f"{where}: {what} = '{text}': expected "
                            f"{count} finite number{'s' if count > 1 else ''}")
    return values


def _check_inertial(link, where):
    inertial = link.find("inertial")
    if inertial is None:
        return
    name = link.get("name")
    mass_el, inertia_el = inertial.find("mass"), inertial.find("inertia")
    if mass_el is None or inertia_el is None:
        raise FacilityError(f"{where}: link '{name}' <inertial> needs <mass> and <inertia>")
    _origin(inertial, "xyz", where, f"link '{name}' inertial")
    _origin(inertial, "rpy", where, f"link '{name}' inertial")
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
