"""Drives: what the actuator is told to do during a run.

Both drives reduce to a command force ``F_cmd(t)`` [N] on the table (and ``-F_cmd`` on the
reaction mass), a polynomial between the record's samples, with the oil column
``-k4 Q4 - d4 Q4'`` always in parallel (`twin.force_elements.slide_force`, the one definition of
the force along the slide):

- ``"force"``: the paper's follower load, ``F_cmd = m_II a_ref(t)`` (Eq. (35)'s ``Q4*``, signed,
  not its absolute value; see ERRATA), linear between samples as the acceleration is;
- ``"stroke"``: the piston follows the reference stroke ``r(t)`` and the oil column sits in
  series, ``F = k4 (r - Q4) + d4 (r' - Q4')``, i.e. ``F_cmd = k4 r + d4 r'``, with r and r' the
  exact integrals of the piecewise-linear reference acceleration at every time (the
  reference's ``disp`` and ``vel`` at the samples, `twin.records.integrate`; a cubic and a
  quadratic between them, `stroke_pieces`): a run does not depend on how finely its record is
  sampled.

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

__all__ = ["DEFAULT_DRIVE", "DRIVES", "Drive", "linear_pieces", "make_drive", "measured_data_drive", "slide_force",
           "stroke_pieces"]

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
    """A command force, a polynomial of time between the record's samples.

    kind : "force" or "stroke"; t : sample times [s], evenly spaced; command : F_cmd at t [N];
    after_end : F_cmd held after the last sample [N] (0 for "force": the table is let go;
    k4 r_end for "stroke": the piston holds its last position); reference : the scaled
    record (baseline-corrected or as given) and its integrals; pieces : (n - 1, 4) [N, N/s,
    N/s^2, N/s^3], F_cmd on [t_k, t_k+1] is ``c0 + c1 tau + c2 tau^2 + c3 tau^3`` with
    ``tau = t - t_k`` (None: linear between the samples, `linear_pieces`).
    """

    kind: str
    t: np.ndarray
    command: np.ndarray
    after_end: float
    reference: ReferenceMotion
    pieces: np.ndarray | None = None

    def __post_init__(self):
        if self.pieces is None:
            object.__setattr__(self, "pieces", linear_pieces(self.command, float(self.t[1] - self.t[0])))

    @functools.cached_property
    def _table(self) -> tuple:
        # plain floats: `command_at` is on the Python kernel's hot path
        dt = float(self.t[1] - self.t[0])
        values = self.command.tolist()
        return float(self.t[0]), dt, len(values) - 1, values, [tuple(p) for p in self.pieces.tolist()], \
            float(self.after_end)

    def command_at(self, t: float) -> float:
        """F_cmd(t) [N] at one time ``t`` [s]: its piece between samples, the first value held
        before the first sample, ``after_end`` after the last (mirrored by the compiled kernel)."""
        t0, dt, last, values, pieces, after_end = self._table
        u = (t - t0) / dt
        if not u < last:
            return values[-1] if t <= t0 + last * dt else after_end
        if not u > 0.0:
            return values[0]
        k = int(u)
        c0, c1, c2, c3 = pieces[k]
        tau = t - t0 - k * dt
        return c0 + tau * (c1 + tau * (c2 + tau * c3))


def linear_pieces(values, dt: float) -> np.ndarray:
    """`Drive.pieces` of a command linear between its samples ``values`` (n,) [N], ``dt`` [s]
    apart: (n - 1, 4)."""
    values = np.asarray(values, dtype=float)
    pieces = np.zeros((values.size - 1, 4))
    pieces[:, 0], pieces[:, 1] = values[:-1], np.diff(values) / dt
    return pieces


def stroke_pieces(oil_column_stiffness: float, oil_column_damping: float, reference: ReferenceMotion) -> np.ndarray:
    """`Drive.pieces` of the stroke drive's ``F_cmd = k4 d_r + d4 v_r`` [N] (k4 [N/m], d4
    [N s/m]) with d_r and v_r the exact integrals of the reference acceleration, linear between
    its samples (jerk ``j_k`` on [t_k, t_k+1]): a cubic and a quadratic in ``tau``, so that the
    run does not depend on how finely the record is sampled. (n - 1, 4)."""
    k4, d4 = float(oil_column_stiffness), float(oil_column_damping)
    dt = float(reference.t[1] - reference.t[0])
    a, v, d = (np.asarray(x, dtype=float)[:-1] for x in (reference.acc, reference.vel, reference.disp))
    jerk = np.diff(np.asarray(reference.acc, dtype=float)) / dt
    return np.column_stack([k4 * d + d4 * v, k4 * v + d4 * a, 0.5 * (k4 * a + d4 * jerk), k4 * jerk / 6.0])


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
        after_end, pieces = 0.0, None
    else:
        command = facility.oil_column_stiffness * ref.disp + facility.oil_column_damping * ref.vel
        after_end = float(facility.oil_column_stiffness * ref.disp[-1])
        pieces = stroke_pieces(facility.oil_column_stiffness, facility.oil_column_damping, ref)
    command = np.array(command, dtype=float)
    command.flags.writeable = False
    return Drive(kind, ref.t, command, after_end, ref, pieces)
