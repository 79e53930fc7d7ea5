"""The closed-loop drive of one run: a servo, its reference and its start."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dynamics import SLIDE_INDEX
from .controller import ControllerNumbers
from .hydraulics import Servo, ServoState

__all__ = ["ServoDrive", "servo_start"]


def servo_start(facility, servo: Servo, q_eq) -> tuple:
    """``(stroke_zero [m], servo state (`twin.servo.hydraulics.ServoState`))`` at the static
    equilibrium ``q_eq``: the LVDT zeroed at Q4_eq, the spool closed and at rest, the chambers at
    mid-pressure +- half the difference whose force holds the table where the oil column ``k4``
    held it in `twin.static_equilibrium`."""
    stroke = float(q_eq[SLIDE_INDEX])
    holding = -facility.oil_column_stiffness * stroke / servo.piston_area
    middle = servo.mid_pressure
    return stroke, ServoState(valve_opening=0.0, valve_opening_rate=0.0, pressure_a=middle + 0.5 * holding,
                              pressure_b=middle - 0.5 * holding)


@dataclass(frozen=True, eq=False)
class ServoDrive:
    """The closed-loop drive of one run (``kind`` "servo"): the `twin.Servo` (its gains resolved
    by `twin.simulate`), the reference (a `twin.ReferenceMotion` on the record's grid; the
    controller's reference generator is `twin.servo.reference.reference_at` it) and the
    accelerometer's point on the table (reaction-mass frame at Q4 = 0 [m], the table's centre
    of gravity)."""

    kind: str
    servo: Servo
    reference: object
    table_point: tuple

    @property
    def t(self) -> np.ndarray:
        return self.reference.t

    def start(self, facility, q_eq) -> tuple:
        """`servo_start` of this drive's servo."""
        return servo_start(facility, self.servo, q_eq)

    def controller_numbers(self) -> ControllerNumbers:
        """The kernels' controller row (`twin.servo.controller.ControllerNumbers`)."""
        if self.servo.gains is None:
            raise ValueError("servo drive: the servo has no gains; twin.servo.tuned_servo(facility) gives "
                             "it twin.default_tuning's (twin.simulate does so itself)")
        return ControllerNumbers.of(self.servo)
