"""Figures of records and their spectra: a run's reference against achieved response spectra,
pseudo-spectral accelerations, table tracking (time and spectra).
"""
from __future__ import annotations

from typing import Mapping

import numpy as np
from matplotlib.figure import Figure

from ... import records
from ...records.spectra import SPECTRUM_DAMPING
from ...units import UNITS
from .figures import new_figure, _LINESTYLES, _caption, _draw_curves, _series, _title, _unit_text

__all__ = ["SPECTRUM_PERIODS", "psa_figure", "spectra_figure", "tracking_figure"]


SPECTRUM_PERIODS = np.geomspace(0.02, 5.0, 120)
"""Periods of the response spectra [s]."""


# the units a spectrum is shown in (`twin.units`)
_PSA_UNITS = ("m/s^2", "g")


def spectra_figure(result, *, periods=SPECTRUM_PERIODS, damping: float = SPECTRUM_DAMPING) -> Figure:
    """Pseudo-acceleration spectra (`twin.records.response_spectrum`) of the reference and the
    achieved table acceleration. periods : (n_periods,) [s]; damping : ratio of critical [-]."""
    dt = float(np.median(np.diff(result.t)))
    fig, axes = new_figure(1, row_height=3.5)
    ax = axes[0, 0]
    for label, acc, style in (("reference", result.reference_acceleration, "-"),
                              ("achieved (table CG)", result.table_acceleration[:, 0], "--")):
        ax.plot(periods, records.response_spectrum(acc, dt, periods, damping=damping), ls=style, label=label)
    ax.set_xscale("log")
    ax.set_xlabel("period [s]")
    ax.set_ylabel("pseudo-acceleration [m/s$^2$]")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    _title(fig, result, f"{100 * damping:g}%-damped pseudo-acceleration spectra")
    return fig


def psa_figure(periods, spectra: Mapping[str, object], *, unit: str = "m/s^2",
               damping: float = SPECTRUM_DAMPING, title: str | None = None) -> Figure:
    """Pseudo-acceleration spectra, log-log.

    periods : (n_periods,) [s]; spectra : label -> (n_periods,) PSA [m/s^2]; unit : "m/s^2"
    or "g" (shown in); damping : the spectra's damping ratio [-], for the axis label.
    """
    fig, axes = new_figure(1, row_height=3.5)
    _draw_spectra(axes[0, 0], periods, spectra, unit=unit, damping=damping, where="psa_figure")
    return _caption(fig, title)


def tracking_figure(tracks: Mapping[str, object], *, window=None, title: str | None = None) -> Figure:
    """Achieved against reference table acceleration of several runs (`twin.tracking.Tracking`
    of one reference): histories on the left, PSA spectra on the right.

    tracks : label -> Tracking; window : (start, end) [s] of the histories shown, None = all.
    """
    if not tracks:
        raise ValueError("tracking_figure: no tracks to draw")
    first_label, first = next(iter(tracks.items()))
    for label, track in tracks.items():
        if not (track.dt == first.dt and np.array_equal(track.reference, first.reference)
                and np.array_equal(track.periods, first.periods) and track.damping == first.damping):
            raise ValueError(f"tracking_figure: track '{label}' has another reference, dt, periods or "
                             f"damping than '{first_label}'")
    fig, axes = new_figure(1, 2, width=12.0, row_height=3.8, sharex=False)
    history, spectrum = axes[0]
    t = first.dt * np.arange(first.reference.size)
    history.plot(t, first.reference, color="k", lw=0.8, label="reference")
    _draw_curves(history, t, {f"achieved, {label}": tr.achieved for label, tr in tracks.items()},
                 where="tracking_figure", styles=("-",))
    history.set_xlabel("t [s]")
    history.set_ylabel("table acceleration x [m/s$^2$]")
    if window is not None:
        history.set_xlim(*window)
    history.legend(fontsize=8, loc="upper right")
    _draw_spectra(spectrum, first.periods, {f"achieved, {label}": tr.achieved_spectrum for label, tr in tracks.items()},
                  unit="m/s^2", damping=first.damping, where="tracking_figure", reference=first.reference_spectrum,
                  styles=("-",))
    return _caption(fig, title)


def _draw_spectra(ax, periods, spectra: Mapping[str, object], *, unit: str, damping: float, where: str,
                  reference=None, styles=_LINESTYLES) -> None:
    """PSA curves [m/s^2] shown in ``unit``; ``reference`` (n_periods,), if given, in black first."""
    if unit not in _PSA_UNITS:
        raise ValueError(f"{where}: unit '{unit}', expected one of {list(_PSA_UNITS)}")
    factor = 1.0 / UNITS[unit].factor
    if reference is not None:
        ax.loglog(periods, factor * _series(periods, reference, f"{where}: reference spectrum"),
                  color="k", lw=1.0, label="reference")
    for k, (label, values) in enumerate(spectra.items()):
        psa = _series(periods, values, f"{where}: spectrum '{label}'")
        ax.loglog(periods, factor * psa, ls=styles[k % len(styles)], lw=1.0, label=label)
    ax.set_xlabel("period [s]")
    ax.set_ylabel(f"PSA, {100 * damping:g} % damping [{_unit_text(unit)}]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
