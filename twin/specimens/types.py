"""The specimens a facility can carry: `ShearFrame` (storeys on prismatic joints), `Cantilever`
(a pier on a revolute joint) and `RigidBlock` (the rigid payload), each checked on construction.

In drift coordinates a frame's floors' displacements are ``x = L u`` (L lower-triangular ones),
so its fixed-base mass matrix is ``M = L^T diag(m) L`` and its stiffness ``K = diag(k)``; its
modal damping ``C = M Phi diag(2 zeta omega) Phi^T M`` gives every fixed-base mode its damping
ratio ``zeta`` (one for all modes, or one per mode).
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from ..errors import FacilityError
from ..force_elements import BoucWen, HystereticSpring, JointDamping, JointSpringDashpot
from .urdf import joint_element, link_element

__all__ = ["FLOOR_GYRATION", "MAX_SPECIMEN_FREQUENCY", "MAX_SPECIMEN_MASS", "MAX_SPECIMEN_SIZE",
           "MIN_SPECIMEN_FREQUENCY", "Cantilever", "RigidBlock", "ShearFrame"]


# The floors' rotational inertia per unit mass [m^2] (a slab's radius of gyration of 1 m): the
# floors only translate along the stroke relative to each other, so it enters only through the
# reaction mass's rocking.
FLOOR_GYRATION = 1.0

MAX_SPECIMEN_FREQUENCY = 1.0e4
"""The highest fixed-base frequency a flexible specimen may have [Hz]. Tables reproduce motion
below ~100 Hz, so a mode above this is rigid for every test, and the explicit integrator would
need steps shorter than its period (16 us) to follow it: such a specimen is a rigid payload."""

MIN_SPECIMEN_FREQUENCY = 0.01
"""The lowest fixed-base frequency a flexible specimen may have [Hz]: a period of 100 s, far below
the 0.4 Hz of a base-isolated specimen (models/specimens/lnec_isolated_2dof.toml) and below every
test's band; lower is a unit slip (kN/mm read as N/m: a 0.006 Hz frame drifted 0.34 m at rest)."""

MAX_SPECIMEN_SIZE = 100.0
"""The largest height or footprint of a specimen [m]: three times the tallest a table carries (a
full-scale ten-storey building, ~30 m), so a larger one is a unit slip (mm for m)."""

MAX_SPECIMEN_MASS = 1.0e8
"""The heaviest specimen (payload, frame or pier, all its masses) [kg]: ~80 times the heaviest a
table carries (E-Defense, Miki: 1200 t), so a larger one is a unit slip; far beyond it the static
equilibrium is lost in round-off instead."""


@dataclass(frozen=True)
class ShearFrame:
    """A shear frame of N storeys on the table.

    Parameters
    ----------
    masses : sequence of N floats
        Floor masses, bottom to top [kg], each > 0.
    stiffnesses : sequence of N floats
        Storey stiffnesses k_i, bottom to top [N/m], each > 0 (the initial one with hysteresis).
    damping_ratio : float or sequence of N floats
        zeta of the fixed-base modes [-], each in [0, 1): one for every mode, or one per mode in
        ascending frequency (an isolated specimen's damped isolation mode beside a lightly damped
        superstructure).
    heights : sequence of N floats, optional
        The floors' heights above the table's top plate [m], increasing; default 3 m per storey.
    hysteresis : BoucWen or sequence of N BoucWen, optional
        The storeys' hysteresis law (one for all, or one per storey); None for linear storeys.
    """

    masses: tuple
    stiffnesses: tuple
    damping_ratio: float | tuple
    heights: tuple | None = None
    hysteresis: object = None

    def __post_init__(self):
        masses = _positive(self.masses, "masses")
        n = len(masses)
        stiffnesses = _positive(self.stiffnesses, "stiffnesses")
        if len(stiffnesses) != n:
            raise ValueError(f"ShearFrame: {n} masses and {len(stiffnesses)} stiffnesses; one of each per storey")
        _below_max_mass(sum(masses), "ShearFrame", f"masses = {list(masses)!r}")
        zeta = _modal_damping_ratios(self.damping_ratio, n)
        heights = tuple(3.0 * (i + 1) for i in range(n)) if self.heights is None else _positive(self.heights, "heights")
        if len(heights) != n or any(b <= a for a, b in zip(heights[:-1], heights[1:])):
            raise ValueError(f"ShearFrame: heights = {self.heights!r} must be {n} increasing heights [m]")
        _within_size(heights[-1], "ShearFrame", f"heights = {list(heights)!r}")
        laws = self.hysteresis
        if laws is not None:
            try:
                laws = (laws,) * n if isinstance(laws, BoucWen) else tuple(laws)
            except TypeError:
                laws = ()
            if len(laws) != n or not all(isinstance(law, BoucWen) for law in laws):
                raise ValueError(f"ShearFrame: hysteresis = {self.hysteresis!r} must be a BoucWen or {n} of them")
        for name, value in (("masses", masses), ("stiffnesses", stiffnesses), ("heights", heights),
                            ("hysteresis", laws), ("damping_ratio", zeta)):
            object.__setattr__(self, name, value)
        omega = self.fixed_base_modes()[0]
        _below_max_frequency(omega.max(), "ShearFrame", "masses and stiffnesses")
        _above_min_frequency(omega.min(), "ShearFrame", "masses and stiffnesses")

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
        try:
            factor = np.linalg.cholesky(M)
        except np.linalg.LinAlgError:  # positive masses whose sums round off: 1e-300 kg beside 2000
            raise ValueError(f"ShearFrame: masses = {list(self.masses)!r} [kg] are too far apart for a mass matrix "
                             "in double precision (a floor lighter than round-off of the others)") from None
        inverse = np.linalg.inv(factor)
        eigenvalues, vectors = np.linalg.eigh(inverse @ K @ inverse.T)
        return np.sqrt(eigenvalues), inverse.T @ vectors

    def modal_damping_ratios(self) -> np.ndarray:
        """zeta of each fixed-base mode, ascending frequency (N,) [-]."""
        return np.broadcast_to(np.asarray(self.damping_ratio, dtype=float), (self.n_storeys,)).copy()

    def damping_matrix(self) -> np.ndarray:
        """``C = M Phi diag(2 zeta omega) Phi^T M`` (N x N) [N s/m]."""
        omega, phi = self.fixed_base_modes()
        M = self.mass_matrix()
        return M @ phi @ np.diag(2.0 * self.modal_damping_ratios() * omega) @ phi.T @ M

    def joint_elements(self, gravity: float = 0.0) -> list:
        """The storeys' springs (linear or hysteretic) and the modal damping (``gravity`` [m/s^2]
        does not enter a frame's)."""
        if self.hysteresis is None:
            elements = [JointSpringDashpot(j, k) for j, k in zip(self.joints, self.stiffnesses)]
        else:
            elements = [HystereticSpring(j, k, law) for j, k, law in zip(self.joints, self.stiffnesses, self.hysteresis)]
        if np.any(self.modal_damping_ratios() > 0):
            elements.append(JointDamping(self.joints, self.damping_matrix()))
        return elements

    def urdf_elements(self, parent: str, plate_point) -> list:
        """URDF ``<link>`` and ``<joint>`` elements of the floors and storeys, the first storey's
        joint on ``parent`` at ``plate_point`` (x, y) in its frame [m]."""
        elements, below, level = [], parent, 0.0
        for i, (joint, mass, height) in enumerate(zip(self.joints, self.masses, self.heights)):
            floor = f"floor_{i + 1}"
            origin = (plate_point[0], plate_point[1] + height) if i == 0 else (0.0, height - level)
            elements += [link_element(floor, mass, mass * FLOOR_GYRATION ** 2, (0.0, 0.0), "2.0 0.3 2.0", (0.0, 0.0)),
                         joint_element(joint, "prismatic", below, floor, origin, axis="1 0 0",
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
        _below_max_mass(self.mass, "Cantilever", f"mass = {self.mass!r}")
        object.__setattr__(self, "damping_ratio", _damping_ratio(self.damping_ratio, "Cantilever"))
        _within_size(self.height, "Cantilever", f"height = {self.height!r}")
        # gravity only lowers it: sqrt(k / J) bounds the pier's frequency from above (a pier too
        # soft for gravity is refused where it is mounted, P-Delta named)
        _below_max_frequency(math.sqrt(self.stiffness / (self.mass * self.height ** 2 + self.top_inertia)),
                             "Cantilever", "mass, height and stiffness")
        if self.hysteresis is not None and not isinstance(self.hysteresis, BoucWen):
            raise ValueError(f"Cantilever: hysteresis = {self.hysteresis!r} must be a BoucWen")

    joints = ("rocking",)
    n_storeys = 1

    @property
    def top_inertia(self) -> float:
        """Of the top mass about its centre [kg m^2]."""
        return self.mass * FLOOR_GYRATION ** 2 if self.inertia is None else float(self.inertia)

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
        link = link_element("pier", self.mass, self.top_inertia, (0.0, self.height), "0.3 %r 0.3" % self.height,
                     (0.0, self.height / 2))
        joint = joint_element("rocking", "revolute", parent, "pier", plate_point, axis="0 0 -1",
                       limit=dict(lower="-1.5", upper="1.5", velocity="100", effort="1e12"))
        return [link, joint]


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
        _below_max_mass(self.mass, "RigidBlock", f"mass = {self.mass!r}", FacilityError)
        for label in ("height", "footprint[0]", "footprint[1]"):
            _within_size(values[label], "RigidBlock", f"{label} = {values[label]!r}", FacilityError)

    def inertia(self) -> tuple:
        """(ixx, iyy, izz) about its centre of mass [kg m^2]: box x, 2 height, z."""
        x, y, z = self.footprint[0], 2.0 * self.height, self.footprint[1]
        m = self.mass / 12.0
        return m * (y * y + z * z), m * (x * x + z * z), m * (x * x + y * y)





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


def _below_max_mass(total, kind, what, error=ValueError):
    """An ``error`` naming ``what`` when the ``total`` mass [kg] is above `MAX_SPECIMEN_MASS`."""
    if not total <= MAX_SPECIMEN_MASS:
        raise error(f"{kind}: {what} [kg] lies outside the accepted range: {total:.4g} kg in all, above "
                         f"{MAX_SPECIMEN_MASS:g} kg (no table carries a specimen that heavy: a unit slip?)")


def _within_size(length, kind, what, error=ValueError):
    """An ``error`` naming ``what`` when ``length`` [m] is above `MAX_SPECIMEN_SIZE`."""
    if not length <= MAX_SPECIMEN_SIZE:
        raise error(f"{kind}: {what} [m] lies outside the accepted range: {length:.4g} m, above "
                         f"{MAX_SPECIMEN_SIZE:g} m (no table carries a specimen that large: a unit slip?)")


def _below_max_frequency(omega, kind, what):
    """A ValueError naming ``what`` when ``omega`` [rad/s] is above `MAX_SPECIMEN_FREQUENCY`."""
    if not omega / (2.0 * math.pi) <= MAX_SPECIMEN_FREQUENCY:
        raise ValueError(f"{kind}: {what} give a fixed-base mode at {omega / (2.0 * math.pi):.4g} Hz, above "
                         f"{MAX_SPECIMEN_FREQUENCY:g} Hz: a specimen that stiff is rigid at every frequency a "
                         "table reproduces (give it as the rigid payload)")


def _above_min_frequency(omega, kind, what):
    """A ValueError naming ``what`` when ``omega`` [rad/s] is below `MIN_SPECIMEN_FREQUENCY`."""
    if not omega / (2.0 * math.pi) >= MIN_SPECIMEN_FREQUENCY:
        raise ValueError(f"{kind}: {what} give a fixed-base mode at {omega / (2.0 * math.pi):.4g} Hz, below "
                         f"{MIN_SPECIMEN_FREQUENCY:g} Hz (a period of {1 / MIN_SPECIMEN_FREQUENCY:g} s), below every "
                         "test's band: a unit slip (kN/mm for N/m)?")


def _modal_damping_ratios(value, n):
    """A frame's damping ratio: a float, or a tuple of ``n`` floats (one per mode), each in [0, 1)."""
    if isinstance(value, (list, tuple, np.ndarray)):
        if len(value) != n:
            raise ValueError(f"ShearFrame: damping_ratio = {list(value)!r} must be one number or {n} (one per mode)")
        try:
            return tuple(_damping_ratio(v, "ShearFrame") for v in value)
        except ValueError:
            raise ValueError(f"ShearFrame: damping_ratio = {list(value)!r} must be numbers in [0, 1)") from None
    return _damping_ratio(value, "ShearFrame")


def _damping_ratio(value, kind) -> float:
    """A specimen's damping ratio as a float in [0, 1), or a ValueError naming ``kind``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real) or not 0.0 <= value < 1.0:
        raise ValueError(f"{kind}: damping_ratio = {value!r} must be a number in [0, 1)")
    return float(value)
