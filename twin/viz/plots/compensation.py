"""Figures of drive-signal iteration (`twin.compensate`): the error per iteration, the tracking
before and after, the identified frequency responses with their coherence.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np
from matplotlib.figure import Figure

from .figures import new_figure, _caption
from .spectra import tracking_figure

__all__ = ["compensation_history_figure", "compensation_tracking_figure", "identified_frf_figure"]


def compensation_history_figure(compensations: Mapping[str, object], *, tol: float | None = None,
                                title: str | None = None) -> Figure:
    """The error of drive-signal iteration per iteration: NRMSE (log) and peak ratio.

    compensations : label -> `twin.analysis.compensation.Compensation` (or anything with
    ``history`` and ``peak_ratios``, (k + 1,) each, the first the uncompensated run); tol : a
    target NRMSE [-] drawn as a dotted line.
    """
    if not compensations:
        raise ValueError("compensation_history_figure: no compensations to draw")
    fig, axes = new_figure(1, 2, width=11.0, row_height=3.5, sharex=False)
    error, peak = axes[0]
    for label, comp in compensations.items():
        history = np.asarray(comp.history, dtype=float)
        peaks = np.asarray(comp.peak_ratios, dtype=float)
        if history.ndim != 1 or peaks.shape != history.shape or not np.all(history > 0):
            raise ValueError(f"compensation_history_figure: '{label}': history and peak_ratios must be 1-D of one "
                             "length, the history > 0")
        k = np.arange(history.size)
        error.semilogy(k, history, "o-", ms=4, lw=1.0, label=label)
        peak.plot(k, peaks, "o-", ms=4, lw=1.0, label=label)
    if tol is not None:
        error.axhline(tol, color="k", ls=":", lw=1.0, label=f"{tol:g}")
    peak.axhline(1.0, color="k", lw=0.8)
    error.set_ylabel("NRMSE of the table acceleration [-]")
    peak.set_ylabel("peak ratio achieved / target [-]")
    for ax in (error, peak):
        ax.set_xlabel("iteration (0: uncompensated)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    return _caption(fig, title)


def compensation_tracking_figure(compensation, *, window=None, title: str | None = None) -> Figure:
    """The table acceleration before (uncompensated) and after drive-signal iteration against
    the target: histories and PSA spectra (`tracking_figure` of the first and the final run).

    compensation : `twin.analysis.compensation.Compensation`; window : (start, end) [s] of the
    histories shown, None = all.
    """
    tracks = {"uncompensated": compensation.uncompensated,
              f"compensated, iteration {compensation.best}": compensation.final}
    return tracking_figure(tracks, window=window, title=title)


def identified_frf_figure(responses: Mapping[str, object], *, band=None, title: str | None = None) -> Figure:
    """Identified frequency responses (drive acceleration to table acceleration): magnitude,
    phase [deg] and coherence against frequency.

    responses : label -> `twin.analysis.compensation.IdentifiedFRF` (frequency [Hz], complex
    response, coherence); band : (low, high) [Hz] shaded, the band the drive is corrected in.
    """
    if not responses:
        raise ValueError("identified_frf_figure: no frequency responses to draw")
    fig, axes = new_figure(3, 1, width=9.0, row_height=2.4)
    magnitude, phase, coherence = axes[:, 0]
    for label, frf in responses.items():
        f = np.asarray(frf.frequency, dtype=float)
        h = np.asarray(frf.response, dtype=complex)
        c = np.asarray(frf.coherence, dtype=float)
        if h.shape != f.shape or c.shape != f.shape:
            raise ValueError(f"identified_frf_figure: '{label}': frequency, response and coherence differ in shape")
        magnitude.loglog(f, np.abs(h), lw=1.0, label=label)
        phase.semilogx(f, np.degrees(np.unwrap(np.angle(h))), lw=1.0, label=label)
        coherence.semilogx(f, c, lw=1.0, label=label)
    magnitude.set_ylabel("|H| [-]")
    phase.set_ylabel("phase [deg]")
    coherence.set_ylabel("coherence [-]")
    coherence.set_ylim(0.0, 1.05)
    coherence.set_xlabel("frequency [Hz]")
    for ax in axes[:, 0]:
        ax.grid(alpha=0.3, which="both")
        if band is not None:
            ax.axvspan(band[0], band[1], color="0.92", zorder=0)
    magnitude.legend(fontsize=8)
    return _caption(fig, title)
