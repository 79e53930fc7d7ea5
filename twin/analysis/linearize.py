"""Linearisation: the `linearize` dispatcher over the two linear models.

``drive="force"`` and ``"stroke"``: the mechanical model of `twin.dynamics.linear`
(`mechanical_linearization`), a `LinearModel`. ``drive="servo"``: the servo drive's digital
closed loop of `twin.servo.loop` (`twin.servo.tuning.servo_closed_loop`, tuned when the
facility gives no gains), a `DiscreteLinearModel`. Both modules' names are re-exported here for
old imports.
"""
from __future__ import annotations

from ..drive import DEFAULT_DRIVE
from ..dynamics.linear import (INPUT_NAMES, AccelerationJacobian, LinearModel, LinearSystem, acceleration_jacobian,
                               mechanical_linearization, output_index, state_names)
from ..servo.loop import REFERENCE_INPUTS, SERVO_OUTPUTS, DiscreteLinearModel, reference_vector, sampled_plant, servo_plant
from ..servo.tuning import TUNING_BAND, default_tuning, servo_closed_loop, tuned_servo

__all__ = ["AccelerationJacobian", "DiscreteLinearModel", "INPUT_NAMES", "LinearModel", "LinearSystem", "REFERENCE_INPUTS",
           "SERVO_OUTPUTS", "TUNING_BAND", "acceleration_jacobian", "default_tuning", "linearize",
           "mechanical_linearization", "output_index", "reference_vector", "sampled_plant", "servo_closed_loop",
           "servo_plant", "state_names", "tuned_servo"]


def linearize(facility, *, drive: str = DEFAULT_DRIVE, q=None, qd=None, actuator_force: float = 0.0,
              stroke_rate_rms: float = 0.0) -> LinearSystem:
    """The linear model of ``facility`` about ``(q, qd)`` (default: static equilibrium, at rest),
    internal states settled (z = A u): a `LinearSystem` whatever the drive — for "force" and
    "stroke" the continuous `LinearModel` (`mechanical_linearization`, ``dt = 0.0``), for
    "servo" the digital closed loop about the start of a run, a `DiscreteLinearModel`
    (`servo_closed_loop`, ``dt`` the controller's period; ``q``, ``qd``, ``actuator_force`` not
    given).

    Parameters
    ----------
    facility : Facility
    drive : "force", "stroke" or "servo"
        Input ``u = F`` [N], or ``u = (r [m], r' [m/s])`` (`twin.dynamics.linear`), or the
        reference generator's signals (`twin.servo.loop`); default `twin.drive.DEFAULT_DRIVE`.
    q : (nv,), optional
        Operating point Q1, Q2 [m], Q3 [rad], Q4 [m], then the further joints' [m or rad];
        default `twin.static_equilibrium`.
    qd : (nv,), optional
        Operating rates [m/s, m/s, rad/s, m/s, ...]; default 0.
    actuator_force : float
        Command force at the operating point [N].
    stroke_rate_rms : float
        ``drive="servo"``: the stroke rate's standard deviation [m/s] at which the seals'
        Coulomb friction is linearised (`twin.servo.friction_slope`; 0: at rest).
    """
    if drive == "servo":
        if q is not None or qd is not None or actuator_force != 0.0:
            raise ValueError("linearize: drive = 'servo' is linearised about the start of a run "
                             "(static equilibrium, valve closed); q, qd and actuator_force are not taken")
        return servo_closed_loop(facility, stroke_rate_rms=stroke_rate_rms)
    if stroke_rate_rms != 0.0:
        raise ValueError(f"linearize: stroke_rate_rms is for drive = 'servo' (its seals' friction), not {drive!r}")
    if drive not in INPUT_NAMES:
        raise ValueError(f"drive = {drive!r}: expected one of {(*INPUT_NAMES, 'servo')}")
    return mechanical_linearization(facility, drive=drive, q=q, qd=qd, actuator_force=actuator_force)
