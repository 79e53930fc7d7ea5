"""Processing ground-motion records: integration, baseline correction, the reference motion
the drives follow, band-pass filtering, resampling and scaling (their spectra: `spectra`).

Everything here is SI: time [s], acceleration [m/s^2], velocity [m/s], displacement [m].
Arrays hold time on axis 0 (``n`` samples, ``t[i] = i * dt``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from ..lab_files import clock_break
from .readers import Record, RecordError

__all__ = ["BASELINES", "ReferenceMotion", "bandpass", "baseline_correct", "command_reference", "integrate",
           "integrate_transfer", "reference_motion", "resample", "scaled_to_pga"]

BASELINES = ("polynomial", None)
"""The baseline corrections `reference_motion` offers (see there)."""

def _check_dt(dt, where):
    try:
        value = float(dt)
    except (TypeError, ValueError):
        raise RecordError(f"{where}: dt={dt!r} is not a number [s]") from None
    if not (math.isfinite(value) and value > 0.0):
        raise RecordError(f"{where}: dt={dt!r} must be finite and > 0 [s]")
    return value


def _history(acc, dt, where, *, min_samples=1):
    """(dt [s], acc as a 1-D float array) checked for ``where``."""
    step = _check_dt(dt, where)
    a = np.asarray(acc, dtype=float)
    if a.ndim != 1 or a.size < min_samples:
        raise RecordError(f"{where}: acc must be 1-D with >= {min_samples} samples, got shape {a.shape}")
    return step, a


def integrate(acc, dt):
    """Velocity and displacement of an acceleration history, exactly, with the acceleration
    linear between samples: the one definition of the reference motion's integrals.

    On each interval ``[t_i, t_i + h]``, ``h = dt``, the acceleration is linear from a_i to
    a_(i+1), so

        v_(i+1) = v_i + h (a_i + a_(i+1)) / 2,
        d_(i+1) = d_i + h v_i + h^2 (2 a_i + a_(i+1)) / 6,

    both from 0 at the first sample. The velocity is the trapezoid rule's; the displacement is
    not the trapezoid of the velocity, which would add ``h^2 (a_i - a_0) / 12`` at sample i.
    Against a smooth acceleration the error is O(dt^2), that of the interpolation.

    Parameters
    ----------
    acc : array_like, shape (n, ...)
        Acceleration [m/s^2], time on axis 0.
    dt : float
        Sample interval [s].

    Returns
    -------
    vel : numpy.ndarray, shape (n, ...)
        Velocity [m/s].
    disp : numpy.ndarray, shape (n, ...)
        Displacement [m].
    """
    step = _check_dt(dt, "integrate")
    a = np.asarray(acc, dtype=float)
    if a.ndim < 1 or a.shape[0] < 1:
        raise RecordError(f"integrate: acc needs at least 1 sample on axis 0, got shape {a.shape}")
    start = np.zeros((1,) + a.shape[1:])
    vel = np.concatenate([start, np.cumsum(step * (a[1:] + a[:-1]) / 2.0, axis=0)])  # the trapezoid: exact here
    steps = step * vel[:-1] + step * step * (2.0 * a[:-1] + a[1:]) / 6.0
    disp = np.concatenate([start, np.cumsum(steps, axis=0)])
    return vel, disp


def integrate_transfer(frequency, dt):
    """`integrate`'s response in steady state, from acceleration samples to velocity and
    displacement samples, at ``frequency`` [Hz] with sample interval ``dt`` [s]: with the delay
    ``z = exp(-2 pi i f dt)``, ``(dt / 2)(1 + z) / (1 - z)`` [s] and
    ``dt^2 (1 + 4 z + z^2) / (6 (1 - z)^2)`` [s^2] (the recurrences of `integrate`, z-transformed;
    periodic in f, infinite at multiples of 1 / dt)."""
    step = _check_dt(dt, "integrate_transfer")
    z = np.exp(-2j * np.pi * np.asarray(frequency, dtype=float) * step)
    return 0.5 * step * (1 + z) / (1 - z), step * step * (1 + 4 * z + z * z) / (6 * (1 - z) ** 2)


def baseline_correct(acc, dt, *, degree=6) -> np.ndarray:
    """Remove a polynomial baseline drift from an acceleration record.

    The record is integrated twice (`integrate`: exactly, the acceleration linear between
    samples) to the displacement d(t). A polynomial

        p(t) = sum_{k=2..degree} a_k (t/T)^k,     T = (n - 1) dt,

    is fitted to d by least squares, subject to the corrected record ending at rest where it
    started, and ``acc - p''(t)`` is returned. The end conditions are stated on that exact
    integral: the `integrate` velocity and displacement of the corrected record are 0 at T (to
    round-off). p has no constant or linear term, so p(0) = p'(0) = 0: the correction does not
    change the initial displacement and velocity, both 0. A reference stroke built from it
    therefore starts and ends at the table's centre. Time is scaled by T to keep the fit well
    conditioned.

    The fit compares d with the `integrate` of each sampled p_k'' (which is (t/T)^k up to
    O(dt^2)) rather than with (t/T)^k itself. The corrected record's displacement by
    `integrate` is then exactly the least-squares residual, so the correction is idempotent
    to round-off, and an acceleration that is a sampled p''(t) is corrected to 0.

    Parameters
    ----------
    acc : array_like, shape (n,)
        Acceleration [m/s^2].
    dt : float
        Sample interval [s].
    degree : int
        Highest power of the baseline polynomial [-], >= 2 and < n.

    Returns
    -------
    numpy.ndarray, shape (n,)
        Corrected acceleration [m/s^2].
    """
    step, a = _history(acc, dt, "baseline_correct")
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 2:
        raise RecordError(f"baseline_correct: degree={degree!r} must be an integer >= 2")
    n = a.size
    if n <= degree:
        raise RecordError(
            f"baseline_correct: degree={degree} needs more than {degree} samples, got {n}"
        )
    T = (n - 1) * step
    tau = np.arange(n) / (n - 1)  # t / T
    k = np.arange(2, degree + 1)
    # d^2/dt^2 (t/T)^k = k (k - 1) (t/T)^(k-2) / T^2, one column per power: shape (n, degree-1)
    basis_acc = (k * (k - 1)) * tau[:, None] ** (k - 2) / T**2
    basis_vel, basis_disp = integrate(basis_acc, step)
    vel, disp = integrate(a, step)
    # least squares with the two end conditions as equality constraints (KKT system)
    m = k.size
    constraints = np.vstack([basis_disp[-1], basis_vel[-1]])
    kkt = np.zeros((m + 2, m + 2))
    kkt[:m, :m] = basis_disp.T @ basis_disp
    kkt[:m, m:] = constraints.T
    kkt[m:, :m] = constraints
    rhs = np.concatenate([basis_disp.T @ disp, [disp[-1], vel[-1]]])
    coef = np.linalg.solve(kkt, rhs)[:m]
    return a - basis_acc @ coef


@dataclass(frozen=True, eq=False)
class ReferenceMotion:
    """The ground motion a drive reproduces, sampled on the record's time grid.

    Parameters
    ----------
    t : numpy.ndarray, shape (n,)
        Time [s], starting at 0.
    acc : numpy.ndarray, shape (n,)
        Acceleration [m/s^2], the scaled record after the correction `baseline`.
    vel : numpy.ndarray, shape (n,)
        Velocity [m/s], the `integrate` of `acc` from 0.
    disp : numpy.ndarray, shape (n,)
        Displacement [m], the `integrate` of `acc` from 0 (exact for `acc` linear between
        samples, the reference acceleration every drive follows); from a command
        (`command_reference`) the command's strokes, its first one the constant of integration.
    name : str
        Label of the record (or command) it was made from, with its scale.
    baseline : str or None
        The correction `acc` received: one of `BASELINES` (see `reference_motion`; None for a
        command).
    """

    t: np.ndarray
    acc: np.ndarray
    vel: np.ndarray
    disp: np.ndarray
    name: str = ""
    baseline: str | None = "polynomial"

    def __post_init__(self):
        _check_baseline(self.baseline, "ReferenceMotion")
        n = None
        for field in ("t", "acc", "vel", "disp"):
            value = np.array(getattr(self, field), dtype=float)
            if value.ndim != 1 or (n is not None and value.size != n):
                raise RecordError(
                    f"ReferenceMotion {field} must be 1-D with the length of t, "
                    f"got shape {value.shape}"
                )
            n = value.size
            value.flags.writeable = False
            object.__setattr__(self, field, value)

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    @property
    def dt(self) -> float:
        """Sample interval [s]."""
        return float(self.t[1] - self.t[0])


def reference_motion(record, *, scale=1.0, baseline="polynomial") -> ReferenceMotion:
    """Scale a record, correct its baseline and integrate it from rest.

    Parameters
    ----------
    record : Record
        Ground-acceleration record.
    scale : float
        Amplitude factor applied to the record [-].
    baseline : {"polynomial", None}
        ``"polynomial"`` (default): remove the drift with `baseline_correct` (degree 6), so the
        stroke starts and ends at rest at the table's centre. None: the record exactly as
        given (already processed records, test signals with a mean stroke); only the
        integration constants are fixed, velocity and displacement 0 at the first sample.

    Returns
    -------
    ReferenceMotion
        t [s], acc [m/s^2], vel [m/s], disp [m] on the record's time grid; vel and disp are
        the `integrate` of acc, so all three are consistent.
    """
    if not isinstance(record, Record):
        raise TypeError(f"reference_motion: record must be a Record, got {type(record).__name__}")
    _check_baseline(baseline, "reference_motion")
    rec = record.scaled(scale)
    try:
        acc = baseline_correct(rec.acc, rec.dt) if baseline == "polynomial" else rec.acc
    except RecordError as err:  # a record of a few samples
        raise RecordError(f"{record.source or record.name or 'record'}: {err} (baseline=None, --baseline none, "
                          "leaves it uncorrected)") from None
    vel, disp = integrate(acc, rec.dt)
    return ReferenceMotion(t=rec.t, acc=acc, vel=vel, disp=disp, name=rec.name, baseline=baseline)


def command_reference(t, stroke, *, name: str = "command") -> ReferenceMotion:
    """The reference motion of a sampled stroke command: the cubic spline through its samples,
    at rest at both ends.

    Every drive reads a `ReferenceMotion` as its acceleration linear between the samples and the
    exact integrals of it (`integrate`; the servo's reference generator
    `twin.servo.reference.reference_at` between the samples too). The stroke of such a motion is
    a cubic with continuous slope and curvature: a cubic spline. So the one reference that such a
    drive sees passing through the command's samples is the interpolating cubic spline, and its
    velocity and acceleration (the servo's feed-forwards) are the spline's exact derivatives at
    the samples. The end conditions are zero velocity at the first and the last sample (a clamped
    spline): the table at rest where a run starts (`twin.servo.servo_start`) and where the drive
    holds the last stroke after the command ends. For a command that is already moving there,
    the end condition's effect decays by ``2 - sqrt(3) = 0.27`` a sample into the command (the
    spline's equations' decay rate), to 1e-3 of its size at the first sample after six samples. The stroke at the samples is the command's,
    unchanged. A record's reference motion ending at rest (``baseline="polynomial"``) is such a
    spline through its own ``disp``, so this gives it back to round-off (the spline is unique).

    The spline's equations are `integrate`'s own recurrences solved for the acceleration (de Boor,
    A Practical Guide to Splines, 1978, ch. IV: the tridiagonal system of the second derivatives).
    The derivatives amplify noise on the samples (a stroke noise of ``e`` [m] gives an
    acceleration noise of order ``6 e / dt^2``): a command read from an acquisition with noise
    on it is best low-passed (`bandpass`) before it drives feed-forwards.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], increasing, evenly spaced to `twin.lab_files.CLOCK_JITTER` of a step (the command's own
        acquisition rate); the reference starts at 0 (``t - t[0]``), on the even grid
        ``arange(n) dt``, ``dt = (t[-1] - t[0]) / (n - 1)``.
    stroke : array_like, shape (n,)
        Reference stroke at ``t`` [m], finite (a gap is an error, not interpolated), n >= 2.
    name : str
        Label of the command (its file, say).

    Returns
    -------
    ReferenceMotion
        t [s] from 0, acc [m/s^2], vel [m/s], disp [m] (= ``stroke``); ``baseline`` None.
    """
    from scipy.linalg import solve_banded  # imported here: scipy.linalg costs 0.3 s at import

    times = np.asarray(t, dtype=float)
    values = np.asarray(stroke, dtype=float)
    if times.ndim != 1 or values.shape != times.shape or times.size < 2:
        raise RecordError(f"command {name!r}: t and stroke must be 1-D of one length >= 2, got shapes "
                          f"{times.shape} and {values.shape}")
    for label, v, unit in (("t", times, "s"), ("stroke", values, "m")):
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise RecordError(f"command {name!r}: sample {bad[0]} ({label}): {float(v[bad[0]])!r} is not a finite "
                              f"number [{unit}] (a command has no gaps)")
    why = clock_break(times)
    if why:
        raise RecordError(f"command {name!r}: t must increase in even steps: {why}")
    dt = (times[-1] - times[0]) / (times.size - 1)
    # The accelerations a_i at the samples: `integrate`'s displacement step on each interval,
    # d_(i+1) = d_i + h v_i + h^2 (2 a_i + a_(i+1)) / 6, written for the intervals either side of a
    # sample and v eliminated, is the spline's three-term equation
    # a_(i-1) + 4 a_i + a_(i+1) = 6 (d_(i+1) - 2 d_i + d_(i-1)) / h^2; v = 0 at the two ends closes it.
    n = values.size
    rhs = np.empty(n)
    rhs[1:-1] = 6.0 * (values[2:] - 2.0 * values[1:-1] + values[:-2]) / dt ** 2
    rhs[0], rhs[-1] = 6.0 * (values[1] - values[0]) / dt ** 2, 6.0 * (values[-2] - values[-1]) / dt ** 2
    bands = np.ones((3, n))
    bands[1] = 4.0
    bands[1, [0, -1]] = 2.0
    acc = solve_banded((1, 1), bands, rhs)
    vel, _ = integrate(acc, dt)  # from rest, exact for the cubic between the samples
    return ReferenceMotion(t=np.arange(n) * dt, acc=acc, vel=vel, disp=values, name=name, baseline=None)


def _check_baseline(baseline, where):
    if not (baseline is None or (isinstance(baseline, str) and baseline in BASELINES)):
        raise RecordError(
            f"{where}: baseline={baseline!r} must be one of {', '.join(map(repr, BASELINES))}"
        )


# --------------------------------------------------------------------------- processing


def bandpass(acc, dt, *, low=0.1, high=25.0, order=4, taper=0.02) -> np.ndarray:
    """Zero-phase Butterworth band-pass of an acceleration record, to apply before integrating.

    The record is multiplied by a cosine (Tukey) taper over a fraction `taper` of its length at
    each end, padded with zeros at both ends over ``1.5 order / low`` seconds (the transient of
    the high-pass, after Converse & Boore's rule for acausal filters), filtered forward and
    backward with `scipy.signal.sosfiltfilt` and cut back to the record's samples. Filtering
    twice squares the magnitude: the gain is ``|H(f)|^2``, 1/2 at each corner (-6 dB), and the
    phase is zero.

    Parameters
    ----------
    acc : array_like, shape (n,)
        Acceleration [m/s^2].
    dt : float
        Sample interval [s].
    low : float or None
        High-pass corner [Hz] (default 0.1 Hz); None for no high-pass.
    high : float or None
        Low-pass corner [Hz] (default 25 Hz, the band a large table reproduces); it must be
        below the Nyquist frequency 1/(2 dt); None for no low-pass.
    order : int
        Order of each Butterworth stage [-] (default 4; 8 in effect after the two passes).
    taper : float
        Fraction of the record tapered at each end [-], in [0, 0.5] (default 0.02: 1.1 s of
        El Centro 1940, whose strong motion starts within 2 s; 0.05 would cut 13 % off its
        spectrum near 0.25 s).

    Returns
    -------
    numpy.ndarray, shape (n,)
        Filtered acceleration [m/s^2].
    """
    from scipy import signal  # imported here: scipy.signal costs 0.5 s at import

    step, a = _history(acc, dt, "bandpass", min_samples=2)
    nyquist = 0.5 / step
    for label, corner in (("low", low), ("high", high)):
        if corner is not None and not (math.isfinite(corner) and 0.0 < corner < nyquist):
            raise RecordError(
                f"bandpass: {label}={corner!r} Hz must be > 0 and below the Nyquist frequency "
                f"{nyquist:g} Hz (dt={step:g} s); pass {label}=None to omit that stage"
            )
    if low is not None and high is not None and not low < high:
        raise RecordError(f"bandpass: low={low!r} Hz must be below high={high!r} Hz")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise RecordError(f"bandpass: order={order!r} must be an integer >= 1")
    if not (math.isfinite(taper) and 0.0 <= taper <= 0.5):
        raise RecordError(f"bandpass: taper={taper!r} must be a fraction in [0, 0.5]")
    if low is None and high is None:
        return a.copy()
    if low is None:
        sos = signal.butter(order, high, btype="lowpass", fs=1.0 / step, output="sos")
    elif high is None:
        sos = signal.butter(order, low, btype="highpass", fs=1.0 / step, output="sos")
    else:
        sos = signal.butter(order, (low, high), btype="bandpass", fs=1.0 / step, output="sos")
    pad = int(math.ceil(1.5 * order / (low if low is not None else high) / step))
    padded = np.concatenate([np.zeros(pad), a * signal.windows.tukey(a.size, 2.0 * taper),
                             np.zeros(pad)])
    return signal.sosfiltfilt(sos, padded, padtype=None)[pad:pad + a.size]


def resample(record, dt, *, max_denominator=1000) -> Record:
    """The record on a new sample interval, by polyphase FIR resampling (anti-aliased).

    The ratio ``record.dt / dt`` is taken as a fraction up/down with down <= `max_denominator`
    and must reproduce `dt` to 1e-9 relative; `scipy.signal.resample_poly` then low-passes at
    the smaller of the two Nyquist frequencies (Kaiser window), so content above the new
    Nyquist frequency is removed, not folded back.

    Parameters
    ----------
    record : Record
    dt : float
        New sample interval [s].
    max_denominator : int
        Largest up or down factor tried [-].

    Returns
    -------
    Record
        ``ceil(n up / down)`` samples at `dt`, first sample at t = 0.
    """
    from scipy import signal  # imported here: scipy.signal costs 0.5 s at import

    if not isinstance(record, Record):
        raise TypeError(f"resample: record must be a Record, got {type(record).__name__}")
    step = _check_dt(dt, "resample")
    ratio = Fraction(record.dt / step).limit_denominator(max_denominator)
    up, down = ratio.numerator, ratio.denominator
    if up == 0 or up > max_denominator or abs(record.dt * down / up - step) > 1e-9 * step:
        raise RecordError(
            f"resample: dt={step!r} s is not a simple fraction of the record's dt={record.dt!r} s "
            f"(factors up to {max_denominator})"
        )
    acc = signal.resample_poly(record.acc, up, down) if (up, down) != (1, 1) else record.acc
    name = f"{record.name} @dt={step:g}s" if record.name else f"@dt={step:g}s"
    return Record(step, acc, name=name, source=record.source)


def scaled_to_pga(record, pga) -> Record:
    """The record scaled so that its peak ground acceleration is `pga` [m/s^2] (> 0)."""
    if not isinstance(record, Record):
        raise TypeError(f"scaled_to_pga: record must be a Record, got {type(record).__name__}")
    if not (isinstance(pga, (int, float)) and math.isfinite(pga) and pga > 0.0):
        raise RecordError(f"scaled_to_pga: pga={pga!r} must be a finite number > 0 [m/s^2]")
    if record.pga == 0.0:
        raise RecordError(f"scaled_to_pga: record {record.name!r} is all zeros; it cannot be scaled")
    return record.scaled(pga / record.pga)
