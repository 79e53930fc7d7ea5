"""Drives: what the actuator is told to do during a run.

Both drives reduce to a piecewise-linear command force ``F_cmd(t)`` [N] on the table (and
``-F_cmd`` on the reaction mass), with the oil column ``-k4 Q4 - d4 Q4'`` always in parallel
(`twin.force_elements.slide_force`, the one definition of the force along the slide):

- ``"force"``: the paper's follower load, ``F_cmd = m_II a_ref(t)`` (Eq. (35)'s ``Q4*``, signed,
  not its absolute value; see ERRATA);
- ``"stroke"``: the piston follows the reference stroke ``r(t)`` and the oil column sits in
  series, ``F = k4 (r - Q4) + d4 (r' - Q4')``, i.e. ``F_cmd = k4 r + d4 r'``; at the samples
  r and r' are the reference's ``disp`` and ``vel`` (the exact integrals of its piecewise-linear
  acceleration, `twin.records.integrate`), between them F_cmd is linear (a first-order hold:
  the kernels take the command at the samples only).

The reference motion is the scaled record, baseline-corrected (``baseline="polynomial"``, the
default) or exactly as given (``baseline=None``: records already processed, test signals with a
mean stroke); see `twin.records.reference_motion`. A measured command (the reference stroke
as the controller received it) becomes the same kind of reference, the cubic spline through its
samples (`twin.records.command_reference`). The third drive, ``"servo"``, closes the loop:
the servo-valve, the oil in two chambers and the digital controller (`twin.servo.ServoDrive`).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .force_elements import slide_force
from .records import G, MAX_GROUND_ACCELERATION, Record, RecordError, ReferenceMotion, reference_motion

__all__ = ["DEFAULT_DRIVE", "DRIVES", "Drive", "make_drive", "measured_data_drive", "slide_force"]

DRIVES = ("force", "stroke", "servo")
DEFAULT_DRIVE = "stroke"
"""The drive every function and command takes by default: the open-loop stroke drive, which every
facility has (no ``[servo]`` section needed)."""


def measured_data_drive(facility) -> str:
    """The drive that a running table's data are compared with when none is named (``twin live``,
    ``twin simulate --command``, ``twin frf --measured``): the facility's closed servo loop where
    it has a ``[servo]`` (the measured command is what its controller received), else
    `DEFAULT_DRIVE`."""
    return "servo" if facility.servo is not None else DEFAULT_DRIVE


@dataclass(frozen=True, eq=False)
class Drive:
    """A piecewise-linear command force at the record's samples.

    kind : "force" or "stroke"; t : sample times [s], evenly spaced; command : F_cmd at t [N];
    after_end : F_cmd held after the last sample [N] (0 for "force": the table is let go;
    k4 r_end for "stroke": the piston holds its last position); reference : the scaled
    record (baseline-corrected or as given) and its integrals.
    """

    kind: str
    t: np.ndarray
    command: np.ndarray
    after_end: float
    reference: ReferenceMotion

    @functools.cached_property
    def _table(self) -> tuple:
        # plain floats: `command_at` is on the Python kernel's hot path
        dt = float(self.t[1] - self.t[0])
        values = self.command.tolist()
        slopes = [(b - a) / dt for a, b in zip(values[:-1], values[1:])]
        return float(self.t[0]), dt, len(values) - 1, values, slopes, float(self.after_end)

    def command_at(self, t: float) -> float:
        """F_cmd(t) [N] at one time ``t`` [s]: linear between samples, the first value held
        before the first sample, ``after_end`` after the last (mirrored by the compiled kernel)."""
        t0, dt, last, values, slopes, after_end = self._table
        u = (t - t0) / dt
        if not u < last:
            return values[-1] if t <= t0 + last * dt else after_end
        if not u > 0.0:
            return values[0]
        k = int(u)
        return values[k] + (t - t0 - k * dt) * slopes[k]


def make_drive(facility, record: Record | ReferenceMotion, kind: str = DEFAULT_DRIVE, *, scale: float = 1.0,
               baseline: str | None = "polynomial"):
    """The drive of ``kind`` for ``record`` (acceleration scaled by ``scale`` [-]) on
    ``facility``: a `Drive`, or for "servo" a `twin.servo.ServoDrive` (the facility's
    ``[servo]``; without gains `twin.simulate` gives it `twin.default_tuning`'s); ``baseline`` as
    `twin.records.reference_motion`. ``record`` may instead be a `ReferenceMotion` (a command's,
    `twin.records.command_reference`), followed as it is (``scale`` 1, ``baseline`` not used)."""
    if kind not in DRIVES:
        raise ValueError(f"drive = {kind!r}: expected one of {DRIVES}")
    if kind == "servo" and facility.servo is None:
        raise ValueError(f"drive = 'servo': {facility.name} has no [servo] section (actuator, valve and "
                         "controller); use drive='stroke' or 'force', or give the facility a twin.Servo")
    if kind == "stroke" and not facility.oil_column_stiffness > 0:
        raise ValueError(f"drive = 'stroke': {facility.name} has oil_column_stiffness = "
                         f"{facility.oil_column_stiffness!r} N/m; the stroke drive needs > 0 (the oil "
                         "column is what connects the piston to the table); use drive='force'")
    if not math.isfinite(scale):
        raise ValueError(f"scale = {scale!r}: must be finite")
    if isinstance(record, ReferenceMotion):
        if scale != 1.0:
            raise ValueError(f"scale = {scale!r}: a ReferenceMotion is followed as it is; scale the command instead")
        ref = record
    else:
        peak = abs(scale) * float(np.abs(record.acc).max())
        if peak > MAX_GROUND_ACCELERATION:
            raise RecordError(f"scale = {scale!r}: {record.name or record.source or 'the record'} scaled reaches "
                              f"{peak:.4g} m/s^2 ({peak / G:.3g} g), beyond any ground motion (at most "
                              f"{MAX_GROUND_ACCELERATION / G:g} g)")
        ref = reference_motion(record, scale=scale, baseline=baseline)
    if kind == "servo":
        from .servo.drive import ServoDrive

        return ServoDrive("servo", facility.servo, ref, tuple(float(v) for v in facility.table_offset))
    if kind == "force":
        command = facility.table_mass * ref.acc
        after_end = 0.0
    else:
        command = facility.oil_column_stiffness * ref.disp + facility.oil_column_damping * ref.vel
        after_end = float(facility.oil_column_stiffness * ref.disp[-1])
    command = np.array(command, dtype=float)
    command.flags.writeable = False
    return Drive(kind, ref.t, command, after_end, ref)
