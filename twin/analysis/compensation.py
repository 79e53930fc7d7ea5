"""Drive-signal iteration: the drive that makes the table reproduce its target, rehearsed on the twin.

No controller makes a table reproduce a record on the first try; laboratories iterate the drive
signal offline before the test (issue 13; /work/shared/SERVO.md, "Drive-signal iteration as
practised"). `compensate` does it on the twin:

1. **Identification** of the frequency response ``H(f)`` from the drive's acceleration (the
   reference the controller is given) to the table's absolute horizontal acceleration
   (``Result.table_acceleration[:, 0]``): ``"noise"``, a low-level band-limited white-noise run
   of the twin, ``H1 = G_xy / G_xx`` by Welch averaging (Hann windows, half overlap) with the
   coherence ``|G_xy|^2 / (G_xx G_yy)`` (Bendat & Piersol, Random Data, ch. 9); or ``"linear"``,
   the linear model (`twin.linearize`) as the sampled drive and output see it, with the
   acceleration's first-order hold between samples and its aliases
   (`twin.analysis.frequency_response.sampled_frequency_response`); or a given
   `IdentifiedFRF`.
2. **Regularised inverse** ``H+ = conj(H) / (|H|^2 + eps^2)``, ``eps`` = ``regularisation`` x
   max |H| in the band, set to 0 outside ``band`` and where the coherence is below
   ``min_coherence``. There the drive carries the target unchanged: the controller's own tracking.
3. **Iteration** on the record's samples, by FFT (zero-padded to at least twice the record):
   ``D_0 = H+ A_target``, ``D_{k+1} = D_k + alpha H+ (A_target - A_k)`` with ``A_k`` the table's
   acceleration of the run under ``D_k``; optionally re-identified from ``(D_k, A_k)``. Per
   frequency the error then obeys ``E_{k+1} = (1 - alpha H / H_model) E_k``: it shrinks while
   ``|1 - alpha H / H_model| < 1``, for a small alpha while the model's phase error is below 90
   degrees.

**The drive is a real artefact.** `twin.simulate` turns any record into its reference motion by
`twin.records.baseline_correct` (the default ``baseline="polynomial"``), a linear projection,
idempotent to round-off. Each drive is projected by it before it runs, so it is its own
reference motion: ``twin.simulate(facility, comp.drive_signal, drive=...)`` with the default processing
(or with ``baseline=None``) replays exactly the run that gave the final error. The iterations
run through that very call.

The target is ``twin.reference_motion(record).acc`` (the record baseline-corrected, what the
uncompensated run is asked for). The stroke is checked against the facility's stroke limit: the
target's displacement before anything runs, each drive's reference stroke before it runs (servo
and stroke drives; the force drive's reference is a force per unit mass) and the stroke Q4 each
run reached. Beyond it, `CompensationError` says how much the target needs.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..drive import DEFAULT_DRIVE, DRIVES
from ..errors import renamed_keywords
from ..dynamics import SLIDE_INDEX
from ..records import Record, baseline_correct, reference_motion
from ..simulation import simulate
from ..tracking import Tracking, tracking_of
from .frequency_response import HOLD_ALIASES, sampled_frequency_response
from .measured_frf import h1_coherence

__all__ = ["Compensation", "CompensationError", "IDENTIFICATIONS", "IdentifiedFRF", "band_limited_noise",
           "compensate", "identify_frf", "inverse_filter"]

IDENTIFICATIONS = ("noise", "linear")


class CompensationError(ValueError):
    """A compensation cannot be done as asked: the target needs more stroke than the table has."""


@dataclass(frozen=True, eq=False)
class IdentifiedFRF:
    """An identified frequency response from the drive's acceleration to the table's.

    frequency : (m,) [Hz], increasing; response : (m,) complex [(m/s^2)/(m/s^2)]; coherence :
    (m,) [-] (1 for a model); method : how it was obtained ("noise", "linear", "given",
    "re-identified", with "perturbed ..." appended by `perturbed`); level : RMS of the
    identification's drive [m/s^2] (nan for a model); note : one line on its validity.
    """

    frequency: np.ndarray
    response: np.ndarray
    coherence: np.ndarray
    method: str = "given"
    level: float = math.nan
    note: str = ""

    def __post_init__(self):
        f = np.array(self.frequency, dtype=float)
        h = np.array(self.response, dtype=complex)
        c = np.array(self.coherence, dtype=float)
        if f.ndim != 1 or f.size < 2 or h.shape != f.shape or c.shape != f.shape:
            raise ValueError(f"IdentifiedFRF: frequency, response and coherence must be 1-D of one length >= 2, "
                             f"got {f.shape}, {h.shape}, {c.shape}")
        if not (np.all(np.isfinite(f)) and np.all(np.diff(f) > 0)):
            raise ValueError("IdentifiedFRF: frequency must be finite and increasing [Hz]")
        for name, value in (("frequency", f), ("response", h), ("coherence", c)):
            value.flags.writeable = False
            object.__setattr__(self, name, value)

    def at(self, frequency) -> tuple:
        """``(H, coherence)`` at ``frequency`` [Hz], linear in real and imaginary parts between
        the identified points; outside their range H is 0 and the coherence 0 (not identified)."""
        f = np.asarray(frequency, dtype=float)
        inside = (f >= self.frequency[0]) & (f <= self.frequency[-1])
        h = (np.interp(f, self.frequency, self.response.real)
             + 1j * np.interp(f, self.frequency, self.response.imag))
        c = np.interp(f, self.frequency, self.coherence)
        return np.where(inside, h, 0.0), np.where(inside, c, 0.0)

    def perturbed(self, *, gain: float = 1.0, phase: float = 0.0, delay: float = 0.0) -> "IdentifiedFRF":
        """A copy with its response times ``gain exp(i phase) exp(-i 2 pi f delay)`` (``phase`` in
        degrees, ``delay`` [s]): a model with a known error, for studying the iteration's
        convergence law (a delay makes the phase error grow with frequency, 90 degrees at
        ``1 / (4 delay)``)."""
        if not (math.isfinite(gain) and gain > 0):
            raise ValueError(f"IdentifiedFRF.perturbed: gain = {gain!r} must be a finite number > 0")
        if not (math.isfinite(phase) and math.isfinite(delay)):
            raise ValueError(f"IdentifiedFRF.perturbed: phase = {phase!r} [deg] and delay = {delay!r} [s] must be finite")
        factor = gain * np.exp(1j * math.radians(phase)) * np.exp(-2j * math.pi * self.frequency * delay)
        what = f"x{gain:g} at {phase:+g} deg" + (f", delay {delay:g} s" if delay else "")
        return replace(self, response=self.response * factor, method=f"{self.method}, perturbed {what}")


@dataclass(frozen=True, eq=False)
class Compensation:
    """The outcome of `compensate`.

    drive_signal : `twin.Record`, the signal to give in place of the record (that of the run with the
    least error: the last one when the error fell throughout, the record itself when no iteration
    beat it; invariant under the default processing of
    `twin.simulate`); target : (n,) the table acceleration aimed at, ``reference_motion(record).acc``
    [m/s^2]; history : (k + 1,) NRMSE of the table acceleration against the target, the first the
    uncompensated run, then one per iteration [-]; peak_ratios : (k + 1,) max|achieved| / max|target|
    [-]; trackings : the `twin.Tracking` of each run against the target; drive_signals : the drive signal of each
    run (the first the target itself); frf : the `IdentifiedFRF` used; result : the `twin.Result`
    of the run under `drive_signal`; best : index of `drive_signal` in the history; gain, regularisation, band
    [Hz], min_coherence : the settings; converged : whether the error reached ``tol``; note : how
    it was identified and what that implies; wall_time_s : the whole compensation [s].
    """

    drive_signal: Record
    target: np.ndarray
    history: np.ndarray
    peak_ratios: np.ndarray
    trackings: tuple
    drive_signals: tuple
    frf: IdentifiedFRF
    result: object
    best: int
    drive_kind: str
    gain: float
    regularisation: float
    band: tuple
    min_coherence: float
    tol: float
    converged: bool
    note: str
    wall_time_s: float
    identifications: tuple = field(default=(), repr=False)

    @property
    def uncompensated(self) -> Tracking:
        """The tracking of the uncompensated run (the record as it is)."""
        return self.trackings[0]

    @property
    def final(self) -> Tracking:
        """The tracking of the run under `drive_signal`."""
        return self.trackings[self.best]

    def history_table(self) -> str:
        """The history as aligned text: iteration, NRMSE, peak ratio, change of the error."""
        lines = [f"{'iteration':>9}  {'NRMSE':>8}  {'peak ratio':>10}  {'change':>8}"]
        for k, (e, p) in enumerate(zip(self.history, self.peak_ratios)):
            change = "" if k == 0 else f"{e / self.history[k - 1]:8.3f}"
            label = "uncomp." if k == 0 else str(k)
            mark = "  <- drive" if k == self.best else ""
            lines.append(f"{label:>9}  {e:8.4f}  {p:10.4f}  {change:>8}{mark}")
        return "\n".join(lines)

    def format(self) -> str:
        """A summary: settings, history, the final tracking, the note."""
        lo, hi = self.band
        head = (f"drive-signal iteration, drive {self.drive_kind}: {self.frf.method} FRF, gain {self.gain:g}, "
                f"regularisation {self.regularisation:g}, band {lo:g}-{hi:g} Hz, coherence >= {self.min_coherence:g}; "
                f"{self.wall_time_s:.1f} s")
        return "\n".join([head, self.history_table(), "final run:", self.final.format(), f"note: {self.note}"])

    def history_csv(self) -> str:
        """The history as CSV text: iteration, nrmse, peak_ratio."""
        rows = ["iteration,nrmse,peak_ratio"]
        rows += [f"{k},{e:.8g},{p:.8g}" for k, (e, p) in enumerate(zip(self.history, self.peak_ratios))]
        return "\n".join(rows) + "\n"


# --------------------------------------------------------------------------- noise and identification


def band_limited_noise(dt: float, duration: float, band: tuple, rms: float, *, seed: int = 0,
                       taper: float = 1.0) -> Record:
    """Gaussian white noise limited to ``band`` (low, high) [Hz] by an ideal filter in the
    frequency domain, with ``rms`` [m/s^2] and cosine tapers of ``taper`` [s] at both ends (so
    that the table starts and ends at rest); sampled at ``dt`` [s] over ``duration`` [s]."""
    n = int(round(duration / dt)) + 1
    rng = np.random.default_rng(seed)
    spectrum = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, dt)
    spectrum[(f < band[0]) | (f > band[1])] = 0.0
    x = np.fft.irfft(spectrum, n)
    m = min(int(round(taper / dt)), n // 4)
    if m > 0:
        ramp = 0.5 * (1.0 - np.cos(np.pi * np.arange(m) / m))
        x[:m] *= ramp
        x[n - m:] *= ramp[::-1]
    x *= rms / np.sqrt(np.mean(x ** 2))
    return Record(dt, x, name=f"band-limited noise {band[0]:g}-{band[1]:g} Hz, {rms:.3g} m/s^2 rms",
                  source="twin.analysis.compensation.band_limited_noise")


def _welch_segment(dt: float, resolution: float, n: int) -> int:
    """Welch segment length: the power of 2 nearest to 1 / (resolution dt), at most n / 4."""
    target = 1.0 / (resolution * dt)
    length = 2 ** int(round(math.log2(max(target, 16))))
    while length > max(n // 4, 16):
        length //= 2
    return length


def h1_estimate(x, y, dt: float, *, resolution: float = 0.1) -> tuple:
    """H1 = G_xy / G_xx and the coherence of input ``x`` and output ``y`` (n,), Welch with Hann
    windows and half overlap (`twin.analysis.measured_frf.h1_coherence`, segments not detrended),
    segments about 1 / ``resolution`` [Hz] long: ``(f [Hz], H, coherence)``."""
    f, h, coherence, _ = h1_coherence(x, y, dt, _welch_segment(dt, resolution, len(x)), detrend=False)
    return f, h, coherence


def identify_frf(facility, dt: float, *, drive: str = DEFAULT_DRIVE, identification: str = "noise",
                 band: tuple = (0.2, 40.0), level: float = 0.3, duration: float = 120.0,
                 resolution: float = 0.1, seed: int = 0) -> IdentifiedFRF:
    """The FRF from the drive's acceleration to the table's on ``facility`` under ``drive``, at the
    sample interval ``dt`` [s] of the record it is for (see the module's doc).

    identification : "noise" (a run under `band_limited_noise` of RMS ``level`` [m/s^2] in
    ``band`` [Hz] over ``duration`` [s], H1 with Welch segments of about 1 / ``resolution`` s)
    or "linear" (`twin.analysis.frequency_response.sampled_frequency_response` on a grid of ``resolution`` up
    to the Nyquist frequency).
    """
    nyquist = 0.5 / dt
    if identification == "noise":
        noise = band_limited_noise(dt, duration, band, level, seed=seed)
        run = simulate(facility, noise, drive=drive)
        f, h, coherence = h1_estimate(run.reference_acceleration, run.table_acceleration[:, 0], dt,
                                      resolution=resolution)
        excited = (f >= band[0]) & (f <= band[1])  # outside the noise's band H1 is noise over noise
        return IdentifiedFRF(f[excited], h[excited], coherence[excited], method="noise", level=float(level),
                             note=f"H1 from {duration:g} s of band-limited noise ({band[0]:g}-{band[1]:g} Hz, "
                                  f"{level:.3g} m/s^2 rms), Welch, {1 / resolution:g} s segments")
    if identification == "linear":
        f = np.arange(1, int(nyquist / resolution) + 1) * resolution
        f = f[f < nyquist]
        h = sampled_frequency_response(facility, f, dt, drive=drive)
        return IdentifiedFRF(f, h, np.ones_like(f), method="linear",
                             note="the linear model about the static equilibrium, as the sampled drive and output see "
                                  f"it (first-order hold, {HOLD_ALIASES} aliases each side)")
    raise ValueError(f"compensate: identification = {identification!r}: expected one of {IDENTIFICATIONS} "
                     "or an IdentifiedFRF")


def inverse_filter(frf: IdentifiedFRF, frequency, *, band: tuple, regularisation: float,
                   min_coherence: float) -> tuple:
    """``(H+, mask)`` at ``frequency`` [Hz]: ``conj(H) / (|H|^2 + eps^2)`` with ``eps`` =
    ``regularisation`` x max |H| over the mask, the mask the band where the coherence is at least
    ``min_coherence`` and H is identified; H+ is 0 off the mask."""
    h, coherence = frf.at(frequency)
    f = np.asarray(frequency, dtype=float)
    mask = (f >= band[0]) & (f <= band[1]) & (coherence >= min_coherence) & (np.abs(h) > 0)
    if not mask.any():
        raise ValueError(f"compensate: no frequency in band = {band} Hz has an identified response with "
                         f"coherence >= {min_coherence:g}; widen band= or lower min_coherence=")
    eps = regularisation * float(np.abs(h[mask]).max())
    h_plus = np.zeros_like(h)
    np.divide(np.conj(h), np.abs(h) ** 2 + eps ** 2, out=h_plus, where=mask)
    return h_plus, mask


# --------------------------------------------------------------------------- the iteration


def compensate(facility, record: Record, *, drive: str = DEFAULT_DRIVE, max_iterations: int = 8, tol: float = 0.01,
               gain: float = 0.8, regularisation: float = 0.05, band: tuple | None = None,
               identification="noise", min_coherence: float = 0.8, reidentify: bool = False,
               noise_level: float = 0.1, noise_duration: float = 120.0, resolution: float = 0.05,
               start: str = "record", seed: int = 0, **deprecated) -> Compensation:
    """Iterate the drive signal of ``record`` on ``facility`` until the table reproduces it.

    Parameters
    ----------
    facility : Facility
        With its payload or specimen (`twin.Facility.with_specimen`).
    record : Record
        The ground motion the table must reproduce; the target is
        ``twin.reference_motion(record).acc``.
    drive : "stroke", "servo" or "force"
        The drive of every run (`twin.simulate`; default `twin.drive.DEFAULT_DRIVE`).
    max_iterations : int
        Compensated runs at most (>= 1), after the uncompensated one.
    tol : float
        Stop when the normalised RMS error reaches it [-] (0: run every iteration).
    gain : float
        alpha of the update, in (0, 2) [-] (about 0.5-0.9 in practice).
    regularisation : float
        eps of the inverse as a fraction of max |H| in the band [-], >= 0.
    band : (low, high), optional
        The band the drive is corrected in [Hz]; default ``(0.2, min(50, 0.9 f_Nyquist))``.
    identification : "noise", "linear" or IdentifiedFRF
        How H is obtained (see the module's doc); an `IdentifiedFRF` is used as given.
    min_coherence : float
        Frequencies with a lower coherence are not corrected [-], in [0, 1].
    reidentify : bool
        After each run, replace H where the run's own H1 from (D_k, A_k) has coherence >=
        ``min_coherence``.
    noise_level : float
        RMS of the identification noise as a fraction of the target's RMS [-] (low level: a
        yielding specimen stays near-elastic).
    noise_duration : float
        Length of the noise run [s] (120 by default: about ten half-overlapped Welch segments at
        the default resolution, so where the coherence passes the default ``min_coherence`` (0.8)
        the normalised random error of H1 over n_d segments, ``sqrt(1 - coh) / (sqrt(coh)
        sqrt(2 n_d))`` (Bendat & Piersol, Random Data, ch. 9), is at most ~0.12, and each
        correction shrinks the error by ``|1 - gain H / H_model|`` <= 1 - gain + 0.12 gain
        there (0.30 at the default gain, against 0.26 from 240 s); the noise run is most of an
        identification's cost).
    resolution : float
        Frequency resolution of the identification [Hz] (0.05 by default: a specimen's
        antiresonance is a few tenths of a hertz wide, and a coarser estimate smears it and
        loses coherence there).
    start : "record" or "inverse"
        The first correction: ``"record"`` (default) corrects the uncompensated run like every
        other, ``D_1 = A_target + alpha H+ (A_target - A_0)``, so its error is ``(1 - alpha H /
        H_model) E_0``; ``"inverse"`` drives ``D_0 = H+ A_target`` (the whole inverse at once,
        error ``(1 - H / H_model) A_target``: worse than the uncompensated run when the controller
        already tracks within the model's error at the test's level, e.g. the servo's seal
        friction, which a noise run sees at another level).
    seed : int
        Seed of the noise.

    Returns
    -------
    Compensation

    Raises
    ------
    CompensationError
        The target, or a drive on the way, needs more stroke than ``facility.limits.stroke``.
    ValueError, TypeError
        A bad argument (named in the message).
    """
    started = time.perf_counter()
    iterations = renamed_keywords("compensate", deprecated, {"iterations": "max_iterations"}).get(
        "max_iterations", max_iterations)
    settings = _check_arguments(facility, record, drive, iterations, tol, gain, regularisation, band,
                                identification, min_coherence, noise_level, noise_duration, resolution)
    if start not in ("record", "inverse"):
        raise ValueError(f"compensate: start = {start!r}: expected 'record' or 'inverse'")
    band = settings["band"]
    dt, n = record.dt, record.n
    reference = reference_motion(record)
    target = np.array(reference.acc)
    limit = getattr(facility.limits, "stroke", None)
    _check_stroke(reference.disp, limit, "the target (the record itself)")  # the table's motion

    if isinstance(identification, IdentifiedFRF):
        frf = identification
    else:
        level = noise_level * float(np.sqrt(np.mean(target ** 2)))
        frf = identify_frf(facility, dt, drive=drive, identification=identification, band=band, level=level,
                           duration=noise_duration, resolution=resolution, seed=seed)
    nfft = _fft_length(n)
    f = np.fft.rfftfreq(nfft, dt)
    h_plus, mask = inverse_filter(frf, f, band=band, regularisation=regularisation, min_coherence=min_coherence)
    target_spectrum = np.fft.rfft(target, nfft)

    def run(acc, k):
        name = record.name or "record"
        label = "uncompensated" if k == 0 else f"compensated drive, iteration {k}"
        d = Record(dt, acc, name=f"{name} [{label}]", source=f"twin.compensate({record.source or name!r})")
        if drive != "force":  # the force drive's reference is a force per mass, not a stroke
            _check_stroke(reference_motion(d).disp, limit, f"the drive of iteration {k}")
        result = simulate(facility, d, drive=drive)
        _check_stroke(result.q[:, SLIDE_INDEX], limit, f"the run of iteration {k}", reached=True)
        achieved = np.array(result.table_acceleration[:, 0])
        return d, result, tracking_of(achieved, target, dt)

    drives, results, trackings, frfs = [], [], [], [frf]
    current = target.copy()  # iteration 0: the record as it is (already its own reference motion)
    for k in range(iterations + 1):
        d, result, track = run(current, k)
        drives.append(d)
        results.append(result)
        trackings.append(track)
        if track.nrmse <= tol or k == iterations:
            break
        error = target - track.achieved
        if k == 0 and start == "inverse":
            spectrum = np.where(mask, h_plus * target_spectrum, target_spectrum)
            proposal = np.fft.irfft(spectrum, nfft)[:n]
        else:
            if reidentify:
                frf = _reidentified(frf, d.acc, track.achieved, dt, resolution, min_coherence)
                frfs.append(frf)
                h_plus, mask = inverse_filter(frf, f, band=band, regularisation=regularisation,
                                              min_coherence=min_coherence)
            proposal = current + gain * np.fft.irfft(h_plus * np.fft.rfft(error, nfft), nfft)[:n]
        current = baseline_correct(proposal, dt)

    history = np.array([t.nrmse for t in trackings])
    best = int(np.argmin(history))  # the uncompensated run when no iteration beat it
    note = _note(facility, frf, drive, reidentify)
    return Compensation(
        drive_signal=_named_drive(drives[best], record, best), target=target, history=history,
        peak_ratios=np.array([t.peak_ratio for t in trackings]), trackings=tuple(trackings), drive_signals=tuple(drives),
        frf=frf, result=results[best], best=best, drive_kind=drive, gain=float(gain),
        regularisation=float(regularisation), band=tuple(float(b) for b in band),
        min_coherence=float(min_coherence), tol=float(tol), converged=bool(history[best] <= tol), note=note,
        wall_time_s=time.perf_counter() - started, identifications=tuple(frfs))


def _named_drive(d: Record, record: Record, best: int) -> Record:
    name = record.name or "record"
    return Record(d.dt, d.acc, name=f"{name} [compensated drive, iteration {best}]", source=d.source)


def _fft_length(n: int) -> int:
    """A fast FFT length of at least 2 n (the inverse filter's response does not wrap onto the record)."""
    from scipy import fft

    return int(fft.next_fast_len(2 * n, real=True))


def _reidentified(frf: IdentifiedFRF, x, y, dt, resolution, min_coherence) -> IdentifiedFRF:
    f, h, coherence = h1_estimate(x, y, dt, resolution=resolution)
    old_h, old_c = frf.at(f)
    good = coherence >= min_coherence
    new_h = np.where(good, h, old_h)[1:]
    new_c = np.where(good, coherence, old_c)[1:]
    return IdentifiedFRF(f[1:], new_h, new_c, method=f"{frf.method.split(',')[0]}, re-identified", level=frf.level,
                         note=frf.note + "; re-identified from each iteration's drive and response where coherent")


def _note(facility, frf, drive, reidentify) -> str:
    parts = [f"{frf.method} identification: {frf.note}" if frf.note else f"{frf.method} identification"]
    structure = getattr(facility, "structure", None)
    if structure is not None and getattr(structure, "hysteresis", None) is not None:
        level = "" if math.isnan(frf.level) else f" ({frf.level:.3g} m/s^2 rms)"
        parts.append(f"the specimen yields (Bouc-Wen): H was identified at low level{level}, where it stays "
                     "near-elastic; at the test's level it softens and dissipates, which the iterations correct "
                     "from the measured error" + ("" if reidentify else " (reidentify=True follows it)"))
    if drive == "force":
        parts.append("force drive: the oil column takes the low frequencies, |H| -> 0 there and the "
                     "regularisation bounds the inverse")
    return "; ".join(parts)


def _check_stroke(stroke, limit, what, *, reached=False):
    if limit is None or not math.isfinite(limit):
        return
    peak = float(np.max(np.abs(stroke)))
    if peak > limit:
        verb = "reached" if reached else "needs"
        raise CompensationError(
            f"compensate: {what} {verb} a stroke of {peak:.4g} m, beyond the facility's stroke limit "
            f"{limit:.4g} m: the target needs more stroke than the table has (scale the record down, or "
            f"raise band=(low, ...) so that the low frequencies are not corrected)")


def _number(value, name, *, low=None, high=None, low_open=False, high_open=False):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(value):
        raise ValueError(f"compensate: {name} = {value!r} must be a finite number")
    if low is not None and (value < low or (low_open and value == low)):
        raise ValueError(f"compensate: {name} = {value!r} must be {'>' if low_open else '>='} {low:g}")
    if high is not None and (value > high or (high_open and value == high)):
        raise ValueError(f"compensate: {name} = {value!r} must be {'<' if high_open else '<='} {high:g}")
    return float(value)


def _check_arguments(facility, record, drive, iterations, tol, gain, regularisation, band, identification,
                     min_coherence, noise_level, noise_duration, resolution) -> dict:
    if not isinstance(record, Record):
        raise TypeError(f"compensate: record must be a twin.Record, got {type(record).__name__}")
    if not hasattr(facility, "limits") or not hasattr(facility, "model"):
        raise TypeError(f"compensate: facility must be a twin.Facility, got {type(facility).__name__}")
    if drive not in DRIVES:
        raise ValueError(f"compensate: drive = {drive!r}: expected one of {DRIVES}")
    if drive == "servo" and getattr(facility, "servo", None) is None:
        raise ValueError(f"compensate: drive = 'servo': {facility.name} has no [servo] section (actuator, valve and "
                         "controller); use drive='stroke' or 'force', or give the facility a twin.Servo")
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 1:
        raise ValueError(f"compensate: max_iterations = {iterations!r} must be an integer >= 1")
    _number(tol, "tol", low=0.0)
    _number(gain, "gain", low=0.0, high=2.0, low_open=True, high_open=True)
    _number(regularisation, "regularisation", low=0.0)
    _number(min_coherence, "min_coherence", low=0.0, high=1.0)
    _number(noise_level, "noise_level", low=0.0, low_open=True)
    _number(resolution, "resolution", low=0.0, low_open=True)
    nyquist = 0.5 / record.dt
    if band is None:
        band = (0.2, min(50.0, 0.9 * nyquist))
    try:
        low, high = (float(b) for b in band)
    except (TypeError, ValueError):
        raise ValueError(f"compensate: band = {band!r} must be (low, high) [Hz]") from None
    if not (math.isfinite(low) and math.isfinite(high) and 0.0 <= low < high <= nyquist):
        raise ValueError(f"compensate: band = {band!r} must be 0 <= low < high <= the Nyquist frequency "
                         f"{nyquist:g} Hz [Hz]")
    _number(noise_duration, "noise_duration", low=4.0 / max(resolution, 1e-9))
    if not (isinstance(identification, IdentifiedFRF) or identification in IDENTIFICATIONS):
        raise ValueError(f"compensate: identification = {identification!r}: expected one of {IDENTIFICATIONS} "
                         "or an IdentifiedFRF")
    return {"band": (low, high)}
