"""A specimen's response in a run: the floors' motion relative to the plate and in the world,
the storeys' forces and the moment on the plate, from the run's coordinates and the exact
kinematics of `twin.sensors`."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..coordinates import ROTATION_INDEX
from ..force_elements import joint_coordinate
from ..sensors import moment_about, riding_point_kinematics
from .types import FLOOR_GYRATION, Cantilever, ShearFrame

__all__ = ["SpecimenResponse", "plate_point", "specimen_response"]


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
    along = np.column_stack([np.cos(q[:, ROTATION_INDEX]), np.sin(q[:, ROTATION_INDEX])])  # the stroke axis in the world
    plate = plate_point(facility)
    if isinstance(specimen, ShearFrame):
        sway, sway_d, sway_dd = (np.cumsum(h, axis=1) for h in (u, ud, udd))
        rise = np.broadcast_to(np.asarray(specimen.heights), u.shape)
        rise_d = rise_dd = np.zeros_like(u)
        masses, inertias, turn = specimen.masses, [m * FLOOR_GYRATION ** 2 for m in specimen.masses], 0.0
    else:
        h, th, w, wd = specimen.height, u, ud, udd
        sway, rise = h * np.sin(th), h * np.cos(th)
        sway_d, rise_d = h * np.cos(th) * w, -h * np.sin(th) * w
        sway_dd, rise_dd = h * (np.cos(th) * wd - np.sin(th) * w * w), -h * (np.sin(th) * wd + np.cos(th) * w * w)
        masses, inertias, turn = (specimen.mass,), (specimen.top_inertia,), -udd[:, 0]  # axis 0 0 -1
    zeros = np.zeros(len(q))

    def on_table(x, xd, xdd, y, yd, ydd):
        """World position and acceleration of the point (x, y) from the plate in the table's frame."""
        position, _, world_acceleration = riding_point_kinematics(
            q, qd, qdd, np.column_stack([x, y]) + plate, np.column_stack([xd, yd]), np.column_stack([xdd, ydd]))
        return position, world_acceleration

    plate_position, plate_acceleration = on_table(zeros, zeros, zeros, zeros, zeros, zeros)
    floor_acceleration = np.empty_like(sway)
    moment = np.zeros(len(q))
    for i, (mass, inertia) in enumerate(zip(masses, inertias)):
        position, acceleration = on_table(sway[:, i], sway_d[:, i], sway_dd[:, i], rise[:, i], rise_d[:, i],
                                          rise_dd[:, i])
        floor_acceleration[:, i] = (acceleration * along).sum(axis=1)
        moment += moment_about(position - plate_position, mass, inertia, acceleration, qdd[:, ROTATION_INDEX] + turn,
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
