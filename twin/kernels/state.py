"""The state both kernels integrate, laid out once.

    z = [ Q - Q_eq (nv) | Q' (nv) | internal (n_internal) | servo (n_servo) ]

``Q`` in the paper's coordinates: Q1, Q2 [m] and Q3 [rad] of the reaction mass on the planar
joint (world frame), Q4 [m] on the slide, then one coordinate per further joint of the URDF
(a specimen's), in Pinocchio's joint order. The internal states are the joint elements'
(one ``z`` per `twin.force_elements.HystereticSpring`, in the facility's element order); with
the servo drive, its four states follow (`twin.servo.hydraulics.ServoState`: spool opening [-]
and its rate [1/s], chamber pressures p_A, p_B [Pa]). Offsets into the state come from
`StateLayout` only.

Beside the state, both kernels integrate the powers of `ENERGY_CHANNELS` [W] along each
accepted step with the weights of Dormand-Prince's fifth-order solution (`DOPRI5_WEIGHTS`): the
value an extra state would get, without entering the error test, so the steps stay those the
motion needs.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..servo.hydraulics import ServoState

__all__ = ["DOPRI5_WEIGHTS", "ENERGY_CHANNELS", "HYDRAULIC_CHANNELS", "KernelRun", "SERVO_STATES", "ServoState",
           "StateLayout"]

# Integrated powers, in this order in both kernels: the actuator's work on the table (the
# force along the slide, oil column included, times Q4'), and the energy dissipated by the
# soil's dashpots, by the joints' dashpots and absorbed by the Bouc-Wen springs' z-part; then
# the servo's (zero with the open-loop drives): the hydraulic power the supply delivers, and
# what valve throttling (lands, relief and anti-cavitation valves), leakage, the oil's
# compression and the seals' friction take of it (`twin.servo.servo_rates`).
HYDRAULIC_CHANNELS = ("hydraulic_supply", "valve_throttling", "leakage", "oil_compression", "seal_friction")
ENERGY_CHANNELS = ("actuator_work", "soil_dashpots", "joint_dashpots", "hysteresis", *HYDRAULIC_CHANNELS)


# The servo drive's states (`twin.servo.hydraulics.ServoState`) and their absolute tolerances
# per unit of rtol.
SERVO_STATES = ServoState._fields
SERVO_ATOL = ServoState(valve_opening=1e-4, valve_opening_rate=1e-2, pressure_a=1e3, pressure_b=1e3)

# Absolute tolerances per unit of rtol: a micrometre (a tenth of a microradian) on the reaction
# mass, a tenth of a millimetre (or milliradian) on the slide, any further joint and Bouc-Wen
# variable; rates x 100/s. (The slide's was a millimetre, sized for the stroke drive's ~0.1 m
# strokes; the force drive's ~1 mm ones then sat at atol, and its peak error was 1.0e-6 of the
# peak response at rtol 1e-6 on El Centro, 0.86e-6 now, for 0.1 % more evaluations.)
REACTION_MASS_ATOL = (1e-6, 1e-6, 1e-7)
JOINT_ATOL = 1e-4
RATE_FACTOR = 100.0

# Dormand & Prince (1980): the fifth-order solution's weights of stages 1..6 (stage 7's is 0),
# as SciPy's dopri5 and src/twin_kernel.cpp use them.
DOPRI5_WEIGHTS = (35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0)


@dataclass(frozen=True)
class StateLayout:
    """Sizes and slices of the state of a facility: ``nv`` coordinates, ``n_internal`` internal
    states of its joint elements, ``n_servo`` of the servo drive (0 or 4)."""

    nv: int
    n_internal: int = 0
    n_servo: int = 0

    @classmethod
    def of(cls, facility, drive: str = "stroke") -> "StateLayout":
        """The layout of ``facility``'s state under ``drive`` (its kind): its model's nv, its joint
        elements' internal states, the servo's."""
        return cls(facility.model.nv, facility.resolved_elements.n_internal,
                   len(SERVO_STATES) if drive == "servo" else 0)

    @property
    def size(self) -> int:
        return 2 * self.nv + self.n_internal + self.n_servo

    @property
    def position(self) -> slice:
        return slice(0, self.nv)

    @property
    def velocity(self) -> slice:
        return slice(self.nv, 2 * self.nv)

    @property
    def internal(self) -> slice:
        return slice(2 * self.nv, 2 * self.nv + self.n_internal)

    @property
    def servo(self) -> slice:
        return slice(2 * self.nv + self.n_internal, self.size)

    def servo_index(self, name: str) -> int:
        """The index in the state of the servo state ``name`` (a `ServoState` field)."""
        if not self.n_servo:
            raise ValueError("StateLayout: this state has no servo states")
        return self.servo.start + SERVO_STATES.index(name)

    def default_atol_scale(self) -> np.ndarray:
        """Absolute tolerances per unit of rtol (size,), see the module's constants."""
        position = np.full(self.nv, JOINT_ATOL)
        position[:3] = REACTION_MASS_ATOL
        return np.concatenate([position, RATE_FACTOR * position, np.full(self.n_internal, JOINT_ATOL),
                               SERVO_ATOL[:self.n_servo]])

    def initial_state(self, dq=None, qd=None) -> np.ndarray:
        """The state at the start: offsets ``dq`` from the equilibrium and rates ``qd`` (nv,),
        internal states zero."""
        z = np.zeros(self.size)
        if dq is not None:
            z[self.position] = dq
        if qd is not None:
            z[self.velocity] = qd
        return z


class KernelRun(NamedTuple):
    """What a kernel's ``run`` returns, at each output time (n_times on axis 0).

    states (n_times x size): the state; qdd (n_times x nv): Q''; command (n_times,): F_cmd [N]
    (the servo drive: the controller's valve command [-], before saturation); energy
    (n_times x 9): the integrated powers of `ENERGY_CHANNELS` [J]; mechanical
    (n_times x 2): kinetic and gravity's potential energy [J] (Pinocchio's); peaks (the servo
    drive's, else None): the largest |valve command| [-] and chamber pressure excursion from
    mid-pressure [Pa] over every controller tick, not only the samples.
    """

    states: np.ndarray
    qdd: np.ndarray
    command: np.ndarray
    energy: np.ndarray
    mechanical: np.ndarray
    peaks: np.ndarray | None = None
