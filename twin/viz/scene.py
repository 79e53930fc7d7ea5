"""The facility as a meshcat scene: bodies from the URDF's visuals, soil elements, sensors,
and a flexible specimen's floors.

The model's plane is XY with Y up; meshcat's world is Z up, so everything hangs under one root
node ``/meshcat/twin`` turned +90 deg about x. Bodies come from the URDF through
``pin.buildGeomFromUrdfString(..., VISUAL)`` and Pinocchio's `MeshcatVisualizer`.

The reaction mass moves by fractions of a millimetre while the table strokes by decimetres, so
the reaction mass's motion about the static equilibrium is drawn ``exaggeration`` times larger
(Q1, Q2, Q3 shown = equilibrium + exaggeration x deviation); the table's stroke Q4 relative to
the reaction mass stays at true scale. A specimen's coordinates after Q4 (a `twin.ShearFrame`'s
storey drifts, centimetres on a frame of metres) are drawn ``drift_exaggeration`` times larger
about the equilibrium in the same way, on the drawn table. The factors are written in the scene
(a label above the facility) and in the exported page's title and overlay; each floor of a
`twin.ShearFrame` carries its number (a label beside it that moves with it), and each storey
is drawn as two columns from the floor below (or the top plate) to its floor, at the floor's
front corners.

Each soil spring and dashpot is a bar from a fixed ground anchor, ``ELEMENT_LENGTH`` behind its
attachment point along its direction of action, to the (moving) attachment point, drawn just in
front of the reaction mass's front face. Its colour is its force about the static equilibrium,
scaled by the peak of its family (springs, dashpots) over the run: green compression, pale
yellow none, red tension (per `twin.force_elements.element_forces`, positive in tension).
"""
from __future__ import annotations

import io
import math
import warnings
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import umsgpack

with warnings.catch_warnings():  # meshcat 0.3.2 imports pyzmq's deprecated zmq.eventloop.ioloop
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
    import meshcat.geometry as mg
    from meshcat.path import Path as MeshcatPath
    from pinocchio.visualize import MeshcatVisualizer

from ..dynamics.equilibrium import static_equilibrium
from ..dynamics import pinocchio_configuration
from ..force_elements import element_forces
from ..sensors import point_kinematics

__all__ = [
    "DRIFT_EXAGGERATION", "EXAGGERATION", "MAX_FPS", "MAX_FRAMES", "Y_UP_TO_Z_UP", "Scene", "force_colours",
    "frame_indices", "shown_coordinates",
]

EXAGGERATION = 1000.0
"""Default scale of the reaction mass's motion about its equilibrium [-]."""
DRIFT_EXAGGERATION = 10.0
"""Default scale of a specimen's storey drifts (the coordinates after Q4) about the equilibrium
[-]: drifts of centimetres drawn as decimetres on a frame metres tall."""
MAX_FPS = 25.0
"""Default highest frame rate of a recorded animation [1/s]."""
MAX_FRAMES = 600
"""Default most frames of a recorded animation [-]."""
ELEMENT_LENGTH = 1.5
"""Drawn length of a soil element from ground anchor to attachment point [m]."""
ELEMENT_WIDTH = 0.15
"""Drawn cross-section of a soil element's bar [m]."""
SENSOR_RADIUS = 0.35
"""Radius of a sensor's marker [m]."""
COLUMN_WIDTH = 0.12
"""Drawn cross-section of a storey's column [m]."""
FLOOR_LABEL_HEIGHT = 0.5
"""Height of a floor's number label [m], drawn this far to the side of the floor's box."""
ROOT = "twin"
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0, 0.0],
                         [0.0, 0.0, -1.0, 0.0],
                         [0.0, 1.0, 0.0, 0.0],
                         [0.0, 0.0, 0.0, 1.0]])
"""+90 deg about x: the model's Y-up plane into meshcat's Z-up world."""

_COMPRESSION, _NEUTRAL, _TENSION = (0.05, 0.6, 0.1), (0.95, 0.93, 0.55), (0.85, 0.05, 0.05)
_FAMILIES = ("springs", "dashpots")


def check_exaggeration(exaggeration, name: str = "exaggeration") -> float:
    try:
        value = float(exaggeration)
    except (TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} = {exaggeration!r}: must be a finite number > 0")
    return value


def shown_coordinates(q, equilibrium, exaggeration, drift_exaggeration: float = 1.0) -> np.ndarray:
    """Q as drawn (n_frames x nv): the reaction mass's Q1, Q2 [m], Q3 [rad] about the
    equilibrium times ``exaggeration``, Q4 [m] as it is, the specimen's coordinates after Q4
    (storey drifts [m]) about the equilibrium times ``drift_exaggeration``."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    eq = np.asarray(equilibrium, dtype=float)
    shown = q.copy()
    shown[:, :3] = eq[:3] + exaggeration * (q[:, :3] - eq[:3])
    shown[:, 4:] = eq[4:] + drift_exaggeration * (q[:, 4:] - eq[4:])
    return shown


def frame_indices(t, *, max_fps: float = MAX_FPS, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """Samples kept in an animation: ``m = min(n_samples, max_frames, floor(duration x max_fps)
    + 1)`` frames at ``round(linspace(0, n_samples - 1, m))`` (first and last kept).

    t : (n_samples,) [s]; max_fps [1/s]; max_frames [-] (>= 2).
    """
    if not (math.isfinite(max_fps) and max_fps > 0):
        raise ValueError(f"max_fps = {max_fps!r}: must be a finite number > 0 [1/s]")
    if int(max_frames) < 2:
        raise ValueError(f"max_frames = {max_frames!r}: must be >= 2")
    n = len(t)
    if n < 2:
        return np.arange(n)
    m = min(n, int(max_frames), int(math.floor((t[-1] - t[0]) * max_fps)) + 1)
    return np.unique(np.round(np.linspace(0, n - 1, max(m, 2))).astype(int))


def force_colours(force, scale) -> np.ndarray:
    """RGB in [0, 1] (... x 3) of element forces [N] on the scale ``scale`` [N] (> 0):
    -scale green (compression), 0 pale yellow, +scale red (tension)."""
    x = np.clip(np.asarray(force, dtype=float) / scale, -1.0, 1.0)[..., None]
    neutral = np.array(_NEUTRAL)
    toward = np.where(x < 0, np.array(_COMPRESSION), np.array(_TENSION))
    return neutral + np.abs(x) * (toward - neutral)


@dataclass(frozen=True)
class _Element:
    node: str
    uuid: str
    family: str
    index: int


class Scene:
    """A facility drawn in a meshcat visualizer (live, or recording for an HTML export).

    Parameters
    ----------
    vis : meshcat.Visualizer
    facility : twin.Facility
    exaggeration : float
        Scale of the reaction mass's motion about the equilibrium [-]; the table's stroke is
        drawn at true scale relative to the reaction mass.
    drift_exaggeration : float
        Scale of the specimen's coordinates after Q4 (storey drifts) about the equilibrium [-].
    equilibrium : (nv,), optional
        Q the exaggerations are taken about [m, m, rad, m, then the specimen's] (default: the
        static equilibrium).
    """

    def __init__(self, vis: meshcat.Visualizer, facility, *, exaggeration: float = EXAGGERATION,
                 drift_exaggeration: float = DRIFT_EXAGGERATION, equilibrium=None):
        self.vis = vis
        self.facility = facility
        self.exaggeration = check_exaggeration(exaggeration)
        self.drift_exaggeration = check_exaggeration(drift_exaggeration, "drift_exaggeration")
        nv = facility.model.nv
        self.equilibrium = np.asarray(static_equilibrium(facility) if equilibrium is None
                                      else equilibrium, dtype=float)
        if self.equilibrium.shape != (nv,):
            raise ValueError(f"equilibrium: shape {self.equilibrium.shape}, expected ({nv},) "
                             f"(Q1..Q4 and the specimen's coordinates of {facility.name})")
        self._static_spring_force = element_forces(facility.springs, facility.dashpots,
                                                   self.equilibrium, np.zeros(4))[0][0]
        self.visual_model = pin.buildGeomFromUrdfString(facility.model, facility.urdf,
                                                        pin.GeometryType.VISUAL)
        self.bodies = MeshcatVisualizer(facility.model, None, self.visual_model)
        self.bodies.initViewer(viewer=vis)
        self.bodies.loadViewerModel(rootNodeName=f"{ROOT}/facility")
        vis[ROOT].set_transform(Y_UP_TO_Z_UP)
        self.bodies.setBackgroundColor(col_top=[1.0, 1.0, 1.0], col_bot=[1.0, 1.0, 1.0])
        for node in ("/Grid", "/Axes"):
            vis[node].set_property("visible", False)
        self.extent = _extent(facility.model, self.visual_model)
        self._front = self.extent[1][2] + ELEMENT_WIDTH
        self.elements = self._draw_elements()
        self.sensor_nodes = self._draw_sensors()
        self.floor_label_nodes = self._draw_floor_labels()
        self.column_nodes = self._draw_columns()
        self._draw_label()
        self._place_camera()
        self.show(self.equilibrium)

    @property
    def caption(self) -> str:
        drifts = f", specimen drifts x{self.drift_exaggeration:g}" if self.facility.model.nv > 4 else ""
        return (f"{self.facility.name}: reaction-mass motion x{self.exaggeration:g}, "
                f"table stroke at true scale{drifts}")

    def body_nodes(self) -> list[str]:
        """Scene paths (under ``vis``) of the URDF's visual bodies."""
        return [self.bodies.getViewerNodeName(g, pin.GeometryType.VISUAL)
                for g in self.visual_model.geometryObjects]

    def floor_nodes(self) -> list[str]:
        """Scene paths of a `twin.ShearFrame`'s floors, bottom to top (none without one)."""
        return [node for node, _ in self._floors()]

    def _floors(self) -> list:
        """(scene path, half sizes (3,) [m]) of the box on each storey's joint, bottom to top."""
        structure = self.facility.structure
        if structure is None:
            return []
        bodies = list(zip(self.body_nodes(), self.visual_model.geometryObjects))
        out = []
        for joint in structure.joints:
            j = self.facility.model.getJointId(joint)
            node, g = next((node, g) for node, g in bodies if g.parentJoint == j)
            out.append((node, np.asarray(g.geometry.halfSide)))
        return out

    # --- drawing ----------------------------------------------------------------------------
    def _draw_elements(self) -> list[_Element]:
        elements = []
        for family in _FAMILIES:
            for i in range(len(getattr(self.facility, family))):
                node = f"{ROOT}/soil/{family}/{i}"
                mesh = mg.Mesh(mg.Box([1.0, ELEMENT_WIDTH, ELEMENT_WIDTH]),
                               mg.MeshLambertMaterial(color=_hex(_NEUTRAL)))
                self.vis[node].set_object(mesh)
                elements.append(_Element(node, mesh.uuid, family, i))
        return elements

    def _draw_sensors(self) -> dict:
        nodes = {}
        for name in self.facility.sensors:
            node = f"{ROOT}/sensors/{name}"
            self.vis[node].set_object(mg.Sphere(SENSOR_RADIUS), mg.MeshLambertMaterial(color=0x8e24aa))
            nodes[name] = node
        return nodes

    def _draw_floor_labels(self) -> list[str]:
        """``floor i`` beside each floor, a child of its node (so it moves with it)."""
        nodes = []
        for i, (node, half) in enumerate(self._floors()):
            png, aspect = _text_png(f"floor {i + 1}")
            width = FLOOR_LABEL_HEIGHT * aspect
            path = f"{node}/label"
            self.vis[path].set_object(mg.Box([width, FLOOR_LABEL_HEIGHT, 0.01]), _label_material(png))
            self.vis[path].set_transform(_translation(half[0] + FLOOR_LABEL_HEIGHT + 0.5 * width, 0.0, 0.0))
            nodes.append(path)
        return nodes

    def _draw_columns(self) -> list[tuple[str, str]]:
        """Two bars per storey (left, right), bottom to top."""
        nodes = []
        for i in range(len(self.floor_nodes())):
            pair = tuple(f"{ROOT}/specimen/columns/{i + 1}/{side}" for side in ("left", "right"))
            for node in pair:
                self.vis[node].set_object(mg.Box([1.0, COLUMN_WIDTH, COLUMN_WIDTH]),
                                          mg.MeshLambertMaterial(color=0x4a4a4a))
            nodes.append(pair)
        return nodes

    def _draw_label(self):
        (x0, _, _), (x1, y1, _) = self.extent
        png, aspect = _text_png(self.caption)
        width = 0.8 * (x1 - x0)
        height = width / aspect
        node = self.vis[f"{ROOT}/label"]
        node.set_object(mg.Box([width, height, 0.01]), _label_material(png))
        node.set_transform(_translation(0.5 * (x0 + x1), y1 + 0.8 * height, 0.0))

    def _place_camera(self):
        (x0, y0, _), (x1, y1, _) = self.extent
        centre = np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1) - ELEMENT_LENGTH / 2, 0.0])
        distance = 0.8 * max(x1 - x0, 1.5 * (y1 - y0))  # fits the width in meshcat's 75 deg view
        # the camera node's frame is meshcat's (Z up); its child's position is in three.js's Y up
        self.vis["/Cameras/default"].set_transform(_translation(*(Y_UP_TO_Z_UP[:3, :3] @ centre)))
        self.vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [0.0, 0.05 * distance, distance])

    # --- poses ------------------------------------------------------------------------------
    def poses(self, q):
        """Poses of everything for histories ``q`` (n_frames x nv, true Q):
        node -> (positions (n_frames x 3), quaternions (x, y, z, w) (n_frames x 4) or None,
        scales (n_frames x 3) or None), in the root node's (model) frame."""
        shown = shown_coordinates(q, self.equilibrium, self.exaggeration, self.drift_exaggeration)
        n = len(shown)
        poses = {}
        data, geometry_data = self.bodies.data, self.bodies.visual_data
        body = {node: (np.zeros((n, 3)), np.zeros((n, 4))) for node in self.body_nodes()}
        model, storeys = self.facility.model, self._storey_bases()
        base = np.zeros((len(storeys), n, 3))  # each storey's foot below its floor, drift zero
        for k, Q in enumerate(shown):
            pin.forwardKinematics(model, data, pinocchio_configuration(Q))
            pin.updateGeometryPlacements(model, data, self.visual_model, geometry_data)
            for (node, (pos, quat)), placement in zip(body.items(), geometry_data.oMg):
                pos[k] = placement.translation
                quat[k] = pin.Quaternion(placement.rotation).coeffs()
            for i, (parent, foot) in enumerate(storeys):
                base[i, k] = data.oMi[parent].act(foot)
        poses.update({node: (pos, quat, None) for node, (pos, quat) in body.items()})
        zero = np.zeros_like(shown)
        for e in self.elements:
            elements = getattr(self.facility, e.family)
            p, n_dir = elements.position[e.index], elements.direction[e.index]
            attach = point_kinematics(shown, zero, zero, p)[0]
            poses[e.node] = _bar(p - ELEMENT_LENGTH * n_dir, attach, self._front)
        axis = np.column_stack([np.cos(shown[:, 2]), np.sin(shown[:, 2])])  # the drawn table's
        for foot, (floor, (half_x, _, half_z)), pair in zip(base, self._floors(), self.column_nodes):
            for side, node in zip((-1.0, 1.0), pair):
                offset = side * (half_x - 0.5 * COLUMN_WIDTH) * axis
                poses[node] = _bar(foot[:, :2] + offset, poses[floor][0][:, :2] + offset,
                                   half_z - 0.5 * COLUMN_WIDTH)
        for name, node in self.sensor_nodes.items():
            point = point_kinematics(shown, zero, zero, self.facility.sensors[name].position)[0]
            poses[node] = (np.column_stack([point, np.full(n, self._front)]), None, None)
        return poses

    def _storey_bases(self) -> list:
        """(parent joint id, foot (3,) in its frame [m]) of each storey: the point below the
        storey's joint by the storey's height (the top plate under the first storey)."""
        structure = self.facility.structure
        if not hasattr(structure, "heights"):  # no specimen, or a pier (its own box is its column)
            return []
        model, out = self.facility.model, []
        for joint, below, height in zip(structure.joints, (0.0, *structure.heights[:-1]), structure.heights):
            j = model.getJointId(joint)
            out.append((model.parents[j], model.jointPlacements[j].translation - (0.0, height - below, 0.0)))
        return out

    def colours(self, q, qd, scale=None) -> dict:
        """node -> (n_frames x 3) RGB of every soil element for true histories ``q, qd``
        (n_frames x nv); ``scale``: family -> force [N] at full colour (default: the peak)."""
        springs, dashpots, _ = element_forces(self.facility.springs, self.facility.dashpots, q, qd)
        forces = {"springs": springs - self._static_spring_force, "dashpots": dashpots}
        scale = dict(scale or {})
        for family, f in forces.items():
            scale.setdefault(family, float(np.abs(f).max()) if f.size else 0.0)
            if not scale[family] > 0:
                scale[family] = 1.0
        return {e.node: force_colours(forces[e.family][:, e.index], scale[e.family])
                for e in self.elements}

    def show(self, q, qd=None) -> None:
        """Draw one state Q (nv,) [m, m, rad, m, ...] (rates (nv,) for the dashpots' colour)."""
        q = np.asarray(q, dtype=float)[None]
        qd = np.zeros_like(q) if qd is None else np.asarray(qd, dtype=float)[None]
        for node, (pos, quat, scale) in self.poses(q).items():
            self.vis[node].set_transform(_matrix(pos[0], None if quat is None else quat[0],
                                                 None if scale is None else scale[0]))
        for node, rgb in self.colours(q, qd).items():
            self.vis[node].set_property("color", [*map(float, rgb[0]), 1.0])

    def animation(self, result, *, max_fps: float = MAX_FPS, max_frames: int = MAX_FRAMES):
        """A `KeyframeAnimation` of ``result`` on the frames `frame_indices` keeps."""
        keep = frame_indices(result.t, max_fps=max_fps, max_frames=max_frames)
        t = result.t[keep] - result.t[keep[0]]
        q, qd = result.q[keep], result.qd[keep]
        animation = KeyframeAnimation(t)
        for node, (pos, quat, scale) in self.poses(q).items():
            animation.track(node, "position", "vector3", pos)
            if quat is not None:
                animation.track(node, "quaternion", "quaternion", quat)
            if scale is not None:
                animation.track(node, "scale", "vector3", scale)
        uuids = {e.node: e.uuid for e in self.elements}
        for node, rgb in self.colours(q, qd).items():
            # the bar's mesh is the node's child; a track reaches it by its uuid
            animation.track(node, f"{uuids[node]}.material.color", "color", rgb)
        return animation


class KeyframeAnimation:
    """Keyframe tracks for meshcat's ``set_animation``, times in seconds (clip fps = 1),
    times and values packed as float32 typed arrays (a third of meshcat's per-key maps).

    t : (n_frames,) [s], from 0.
    """

    def __init__(self, t):
        self.t = np.asarray(t, dtype=np.float32)
        self.clips: dict[str, list] = {}

    @property
    def n_frames(self) -> int:
        return self.t.size

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if self.t.size else 0.0

    def track(self, node: str, prop: str, jstype: str, values) -> None:
        values = np.asarray(values, dtype=np.float32)
        if values.shape[0] != self.t.size:
            raise ValueError(f"track {node}.{prop}: {values.shape[0]} values for {self.t.size} frames")
        self.clips.setdefault(node, []).append({
            "name": f".{prop}" if "." not in prop else prop,
            "type": jstype,
            "times": umsgpack.Ext(0x17, self.t.tobytes()),
            "values": umsgpack.Ext(0x17, values.tobytes()),
        })

    def lower(self) -> list:
        return [{"path": MeshcatPath(("meshcat",)).append(node).lower(),
                 "clip": {"fps": 1.0, "name": "default", "tracks": tracks}}
                for node, tracks in self.clips.items()]


# --- helpers ------------------------------------------------------------------------------------

def _extent(model, visual_model):
    """Bounding box (lower (3,), upper (3,)) of the boxes of the visual model at Q = 0 [m]."""
    data, geometry_data = model.createData(), visual_model.createData()
    pin.forwardKinematics(model, data, pinocchio_configuration(np.zeros(model.nv)))
    pin.updateGeometryPlacements(model, data, visual_model, geometry_data)
    lower, upper = np.full(3, np.inf), np.full(3, -np.inf)
    for g, placement in zip(visual_model.geometryObjects, geometry_data.oMg):
        half = np.asarray(getattr(g.geometry, "halfSide", np.zeros(3)))
        corners = np.abs(placement.rotation) @ half
        lower = np.minimum(lower, placement.translation - corners)
        upper = np.maximum(upper, placement.translation + corners)
    return lower, upper


def _text_png(text: str):
    """A PNG of dark text on a transparent background, and its width / height."""
    from PIL import Image, ImageDraw, ImageFont

    font = ImageFont.load_default(size=56)
    left, top, right, bottom = ImageDraw.Draw(Image.new("RGBA", (1, 1))).textbbox((0, 0), text, font=font)
    pad = 12
    image = Image.new("RGBA", (right - left + 2 * pad, bottom - top + 2 * pad), (255, 255, 255, 0))
    ImageDraw.Draw(image).text((pad - left, pad - top), text, font=font, fill=(20, 20, 20, 255))
    buffer = io.BytesIO()
    image.save(buffer, format="PNG")
    return buffer.getvalue(), image.width / image.height


def _bar(a, b, z: float):
    """Pose (centre, quaternion, scale) of a unit bar along x stretched from ``a`` to ``b``
    (n_frames x 2, model plane [m]) at depth ``z`` [m]."""
    span = b - a
    n = len(span)
    half = 0.5 * np.arctan2(span[:, 1], span[:, 0])
    centre = np.column_stack([0.5 * (a + b), np.full(n, z)])
    quat = np.column_stack([np.zeros(n), np.zeros(n), np.sin(half), np.cos(half)])
    scale = np.column_stack([np.hypot(span[:, 0], span[:, 1]), np.ones(n), np.ones(n)])
    return centre, quat, scale


def _label_material(png: bytes):
    """A texture of ``png``, front face only (the back would show the text mirrored)."""
    return mg.MeshBasicMaterial(map=mg.ImageTexture(image=mg.PngImage(png)), transparent=True, side=0)


def _hex(rgb) -> int:
    r, g, b = (int(round(255 * c)) for c in rgb)
    return (r << 16) + (g << 8) + b


def _translation(x, y, z) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def _matrix(position, quaternion=None, scale=None) -> np.ndarray:
    T = np.eye(4)
    if quaternion is not None:
        x, y, z, w = quaternion
        T[:3, :3] = pin.Quaternion(w, x, y, z).toRotationMatrix()
    if scale is not None:
        T[:3, :3] = T[:3, :3] @ np.diag(scale)
    T[:3, 3] = position
    return T
