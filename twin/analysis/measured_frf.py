"""The frequency response measured on a test: H1 from a sampled input and output, with its
coherence and the random error that goes with it, and the twin's response to set beside it.

H1 = G_xy / G_xx (Bendat & Piersol, Random Data, 4th ed. 2010, eq. 9.62), the one- or two-sided
spectra by Welch's method (`scipy.signal.welch`, `scipy.signal.csd`: conj(X) Y, so G_xy / G_xx
is H1): Hann windows, 50 % overlap, each segment's mean removed. H1 is unbiased by noise on the
output; noise on the input biases it low. The coherence ``gamma^2 = |G_xy|^2 / (G_xx G_yy)`` and
the normalised random error of ``|H1|`` (eq. 9.65),

    eps = sqrt(1 - gamma^2) / (|gamma| sqrt(2 n_d)),

with ``n_d`` the number of segments averaged (the phase's standard deviation is eps radians).
With 50 % overlapped Hann windows the segments are not independent; the variance is then about
6 % above that of n_d independent ones (Welch 1967), which the formula leaves out.

The segment: about ``4 / f_low`` long, ``f_low`` the band's lower edge, so that the lowest
frequency of the band lies four lines up (``df = f_low / 4``), beyond the Hann window's main
lobe (two lines each side) and its leakage from the content below the band; rounded up to a
power of two samples; at most 2 / 9 of the record, so that at least 8 segments are averaged
(eps at most a quarter of ``sqrt(1 - gamma^2) / gamma``). When the record is too short for both,
the averages win and ``note`` says that the band's lower edge is resolved with fewer lines.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..drive import measured_data_drive
from ..lab_files import clock_break

__all__ = ["LINES_BELOW_BAND", "MIN_AVERAGES", "MeasuredFRF", "format_measured_frf", "frf_errors", "h1_coherence",
           "measured_frf", "measured_frf_of", "per_reference_stroke", "responses_per_reference_stroke",
           "welch_segment"]

LINES_BELOW_BAND = 4
"""Frequency lines between 0 and the band's lower edge that the segment resolves [-]."""
MIN_AVERAGES = 8
"""Fewest Welch segments averaged [-]."""


@dataclass(frozen=True, eq=False)
class MeasuredFRF:
    """A measured frequency response at the Welch lines inside its band.

    frequency : (n_f,) [Hz]; response : (n_f,) complex H1, output unit per input unit;
    coherence : (n_f,) [-]; random_error : (n_f,) the normalised random error of |H1| [-] (the
    module's eps; inf where the coherence is 0); band : (f_low, f_high) [Hz]; dt : sample interval
    [s]; segment : Welch segment length [s]; segment_samples [-]; overlap : fraction [-];
    window : "hann"; averages : segments averaged n_d [-]; note : how the segment was chosen.
    """

    frequency: np.ndarray
    response: np.ndarray
    coherence: np.ndarray
    random_error: np.ndarray
    band: tuple
    dt: float
    segment: float
    segment_samples: int
    overlap: float
    window: str
    averages: int
    note: str

    @property
    def resolution(self) -> float:
        """Line spacing 1 / segment [Hz]."""
        return 1.0 / self.segment

    def settings(self) -> dict:
        """The Welch settings, as plain values."""
        return {"window": self.window, "segment_s": self.segment, "segment_samples": self.segment_samples,
                "overlap": self.overlap, "averages": self.averages, "resolution_hz": self.resolution,
                "dt_s": self.dt, "band_hz": list(self.band), "note": self.note}


def welch_segment(dt: float, n: int, f_low: float) -> tuple:
    """``(segment samples, note)`` for a record of ``n`` samples every ``dt`` [s] whose band
    starts at ``f_low`` [Hz] (the module's rule)."""
    wanted = 2 ** math.ceil(math.log2(max(LINES_BELOW_BAND / (f_low * dt), 16)))
    longest = 2 ** math.floor(math.log2(max(2 * n / (MIN_AVERAGES + 1), 1)))
    if wanted <= longest:
        return wanted, (f"Hann, 50 % overlap, {wanted} samples ({wanted * dt:.4g} s): {LINES_BELOW_BAND} lines "
                        f"below the band's lower edge {f_low:g} Hz")
    if longest < 16:
        raise ValueError(f"measured_frf: {n} samples are too few for {MIN_AVERAGES} Welch segments of at "
                         "least 16 samples")
    return longest, (f"Hann, 50 % overlap, {longest} samples ({longest * dt:.4g} s), the longest with "
                     f"{MIN_AVERAGES} averages in {n * dt:.4g} s: {f_low * longest * dt:.2g} lines below the "
                     f"band's lower edge {f_low:g} Hz, not {LINES_BELOW_BAND} (a longer record resolves it)")


def h1_coherence(x, y, dt: float, segment_samples: int, *, detrend="constant") -> tuple:
    """``(f [Hz], H1, coherence, n_d)`` of input ``x`` and output ``y`` (n,) sampled every ``dt``
    [s]: Welch with Hann windows of ``segment_samples``, half overlap, ``detrend`` per segment
    (scipy's: "constant" removes each segment's mean, False nothing); the one H1 estimator."""
    from scipy import signal  # imported here: scipy.signal costs 0.5 s at import

    options = dict(fs=1.0 / dt, window="hann", nperseg=segment_samples, noverlap=segment_samples // 2,
                   detrend=detrend)
    f, gxx = signal.welch(x, **options)
    _, gyy = signal.welch(y, **options)
    _, gxy = signal.csd(x, y, **options)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(gxx > 0, gxy / gxx, 0.0)
        coherence = np.where((gxx > 0) & (gyy > 0), np.abs(gxy) ** 2 / (gxx * gyy), 0.0)
    step = segment_samples - segment_samples // 2
    averages = (len(x) - segment_samples) // step + 1
    return f, h, np.clip(coherence.real, 0.0, 1.0), averages


def measured_frf(t, input, output, *, band: tuple, segment: float | None = None,
                 labels: tuple = ("the input", "the output")) -> MeasuredFRF:
    """The frequency response from ``input`` to ``output`` measured on a test (see the module).

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times [s], evenly spaced.
    input, output : array_like, shape (n,)
        The input (the command ``reference_stroke`` [m], say) and the response (``Q4`` [m]), in
        SI units, without gaps.
    band : (f_low, f_high)
        The band the test excited [Hz], 0 < f_low < f_high <= the Nyquist frequency.
    segment : float, optional
        Welch segment length [s] (rounded to whole samples) in place of the module's rule.
    labels : (str, str)
        What the refusals call the input and the output (a file's columns, say).

    Returns
    -------
    MeasuredFRF
        At the Welch lines inside ``band``, with the settings used.
    """
    t = np.asarray(t, dtype=float)
    x, y = np.asarray(input, dtype=float), np.asarray(output, dtype=float)
    if t.ndim != 1 or x.shape != t.shape or y.shape != t.shape or t.size < 32:
        raise ValueError(f"measured_frf: t, input and output must be 1-D of one length >= 32, got shapes "
                         f"{t.shape}, {x.shape}, {y.shape}")
    for label, v in (("t", t), ("input", x), ("output", y)):
        if not np.all(np.isfinite(v)):
            raise ValueError(f"measured_frf: {label} has a gap or a value that is not finite at sample "
                             f"{int(np.flatnonzero(~np.isfinite(v))[0])}")
    why = clock_break(t)
    if why:
        raise ValueError(f"measured_frf: t must increase in even steps: {why}")
    dt = (t[-1] - t[0]) / (t.size - 1)
    try:
        f_low, f_high = (float(b) for b in band)
    except (TypeError, ValueError):
        raise ValueError(f"measured_frf: band = {band!r}: expected (f_low, f_high) [Hz]") from None
    nyquist = 0.5 / dt
    if not (0 < f_low < f_high <= nyquist * (1 + 1e-12)):
        raise ValueError(f"measured_frf: band = {band!r} Hz: need 0 < f_low < f_high <= {nyquist:g} Hz "
                         f"(the Nyquist frequency of dt = {dt:g} s)")
    if np.ptp(x) == 0:
        raise ValueError(f"measured_frf: {labels[0]} is constant ({float(x[0])!r} throughout): it excites nothing, "
                         "there is no response per it")
    if np.ptp(y) == 0:
        raise ValueError(f"measured_frf: {labels[1]} is constant ({float(y[0])!r} throughout): a sensor that "
                         "read nothing (a dead or unplugged channel?), not a response")
    if segment is None:
        samples, note = welch_segment(dt, t.size, f_low)
    else:
        if not (isinstance(segment, (int, float)) and math.isfinite(segment) and segment > 0):
            raise ValueError(f"measured_frf: segment = {segment!r} must be a length > 0 [s]")
        samples = int(round(segment / dt))
        if not 16 <= samples <= t.size // 2:
            raise ValueError(f"measured_frf: segment = {segment!r} s is {samples} samples; need 16 to "
                             f"{t.size // 2} (two segments at least)")
        note = f"Hann, 50 % overlap, {samples} samples ({samples * dt:.4g} s), as given"
    f, h, coherence, averages = h1_coherence(x, y, dt, samples)
    keep = (f >= f_low) & (f <= f_high)
    if not keep.any():
        raise ValueError(f"measured_frf: no Welch line in band = {band!r} Hz (lines every {1 / (samples * dt):.4g} Hz)")
    g = coherence[keep]
    with np.errstate(divide="ignore", invalid="ignore"):
        error = np.where(g > 0, np.sqrt(1.0 - g) / (np.sqrt(g) * math.sqrt(2 * averages)), np.inf)
    return MeasuredFRF(f[keep], h[keep], g, error, (f_low, f_high), float(dt), samples * float(dt), samples, 0.5,
                       "hann", int(averages), note)


def per_reference_stroke(facility, frequency, *, drive: str | None = None, output: str = "stroke",
                         stroke_rate_rms: float = 0.0) -> np.ndarray:
    """The twin's linear response of ``output`` (a channel, "stroke" = Q4) per unit of the
    reference stroke [output unit / m] at ``frequency`` [Hz] > 0: `twin.frequency_response` per
    reference acceleration times ``(i w)^2`` (the reference generator's ``d_r = a_r / (i w)^2``),
    the twin's counterpart of a `measured_frf` from ``reference_stroke``; ``drive`` default
    `twin.drive.measured_data_drive`'s; ``stroke_rate_rms`` [m/s] as there (the seals' friction
    linearised at that level; 0: at rest)."""
    return responses_per_reference_stroke(facility, frequency, [output], drive=drive,
                                          stroke_rate_rms=stroke_rate_rms)[output]


def responses_per_reference_stroke(facility, frequency, outputs, *, drive: str | None = None,
                                   stroke_rate_rms: float = 0.0) -> dict:
    """`per_reference_stroke` of several ``outputs`` from one linearisation: name -> (n_f,)
    complex [output unit / m]."""
    from .frequency_response import frequency_response

    f = np.asarray(frequency, dtype=float)
    names = list(outputs)
    drive = measured_data_drive(facility) if drive is None else drive
    response = frequency_response(facility, f, names, drive=drive, stroke_rate_rms=stroke_rate_rms)
    per_stroke = (2j * np.pi * f) ** 2
    return {name: response.of(name) * per_stroke for name in names}


def measured_frf_of(measurements, input: str = "reference_stroke", output: str = "Q4", *, band: tuple,
                    segment: float | None = None) -> MeasuredFRF:
    """`measured_frf` from the channels ``input`` and ``output`` of ``measurements``
    (`twin.Measurements`); a missing column or a gap is a ValueError naming the source and the
    column, `measured_frf`'s refusals name the source."""
    where = measurements.source or "measurements"
    for name in (input, output):
        if name not in measurements.channels:
            raise ValueError(f"{where}: no column {name!r} (the FRF is {output} per {input}); columns are "
                             f"{list(measurements.channels)}")
        gaps = np.flatnonzero(~np.isfinite(measurements.channels[name]))
        if gaps.size:
            raise ValueError(f"{where}: row {gaps[0] + 1} (line {gaps[0] + 2}), column {name!r}: a gap; Welch "
                             "averaging needs every sample")
    try:
        return measured_frf(measurements.t, measurements.channels[input], measurements.channels[output], band=band,
                            segment=segment, labels=(f"column {input!r}", f"column {output!r}"))
    except ValueError as err:  # too few samples, a band past the file's Nyquist frequency, a dead column: the file's
        raise ValueError(f"{where}: {err}") from None


def frf_errors(measured: MeasuredFRF, twin_response, *, band: tuple | None = None) -> dict:
    """How far ``twin_response`` ((n_f,) complex, at ``measured.frequency``) is from the measured
    H1 over ``band`` [Hz] (default the measurement's): ``{"magnitude": mean | |H_twin| / |H1| - 1 |
    [-], "phase_deg": mean |angle(H_twin / H1)| [deg], "lines": n}``."""
    low, high = measured.band if band is None else band
    keep = (measured.frequency >= low) & (measured.frequency <= high)
    if not keep.any():
        raise ValueError(f"frf_errors: no measured line in band = {(low, high)} Hz")
    ratio = np.asarray(twin_response)[keep] / measured.response[keep]
    return {"magnitude": float(np.mean(np.abs(np.abs(ratio) - 1.0))),
            "phase_deg": float(np.degrees(np.mean(np.abs(np.angle(ratio))))), "lines": int(keep.sum())}


def format_measured_frf(measured: MeasuredFRF, twin_response=None, *, title: str | None = None) -> str:
    """The measured FRF as aligned text, one line per Welch line (magnitude, phase [deg],
    coherence, random error), with the twin's beside it when given."""
    lines = [title] if title else []
    lines.append(f"Welch: {measured.note}; {measured.averages} averages, lines every {measured.resolution:.4g} Hz")
    header = f"{'f [Hz]':>10}{'|H1|':>12}{'phase':>9}{'coh':>7}{'eps':>8}"
    if twin_response is not None:
        header += f"{'|H twin|':>12}{'phase':>9}{'ratio':>8}{'dphase':>8}"
    lines.append(header)
    for k, f in enumerate(measured.frequency):
        h = measured.response[k]
        row = (f"{f:>10.4g}{abs(h):>12.5g}{math.degrees(np.angle(h)):>9.2f}{measured.coherence[k]:>7.3f}"
               f"{measured.random_error[k]:>8.3f}")
        if twin_response is not None:
            g = twin_response[k]
            row += (f"{abs(g):>12.5g}{math.degrees(np.angle(g)):>9.2f}{abs(g) / abs(h):>8.3f}"
                    f"{math.degrees(np.angle(g / h)):>8.2f}")
        lines.append(row)
    return "\n".join(lines)
