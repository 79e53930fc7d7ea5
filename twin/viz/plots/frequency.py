"""Figures of frequency responses: Bode diagrams and soil impedances.
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from .figures import new_figure, _caption, _unit_text

__all__ = ["bode_figure", "impedance_figure"]


def bode_figure(responses: Mapping[str, object], *, mode_frequencies: Sequence[float] = (),
                title: str | None = None) -> Figure:
    """Bode plots of frequency responses: magnitude (log-log) above phase [deg], one column per
    `twin.analysis.frequency_response.FrequencyResponse`, one curve per output.

    responses : column title -> FrequencyResponse; mode_frequencies : [Hz] marked by grey lines
    (the modes' `frequency`).
    """
    if not responses:
        raise ValueError("bode_figure: no frequency responses to draw")
    fig, axes = new_figure(2, len(responses), width=5.5 * len(responses), row_height=3.0)
    for (column_title, fr), (magnitude, phase) in zip(responses.items(), axes.T):
        units = set(fr.units)
        for output, unit in zip(fr.outputs, fr.units):
            label = output if len(units) == 1 else f"{output} [{_unit_text(unit)}]"
            magnitude.loglog(fr.frequency, np.abs(fr[output]), lw=1.0, label=label)
            phase.semilogx(fr.frequency, np.degrees(np.angle(fr[output])), lw=1.0, label=label)
        magnitude.set_ylabel(f"|H| [{_unit_text(units.pop())}]" if len(units) == 1 else "|H|")
        magnitude.set_title(column_title, fontsize=10)
        magnitude.legend(fontsize=8)
        phase.set_ylabel("phase [deg]")
        phase.set_xlabel("frequency [Hz]")
    for ax in axes.flat:
        ax.grid(alpha=0.3, which="both")
        for f in mode_frequencies:
            ax.axvline(f, color="0.75", lw=0.8, zorder=0)
    return _caption(fig, title)


def impedance_figure(frequency, stiffness, damping, *, reference_stiffness, reference_damping,
                     dofs: Sequence[str] = ("1", "3"), title: str | None = None) -> Figure:
    """Frequency-dependent soil stiffness and damping as ratios to reference values (the
    design model's K(f), C(f) of Eq. (47) against Table 1's averages).

    frequency : (n_f,) [Hz]; stiffness, damping : (n_f x d x d) [N/m, N/rad; N m/rad...];
    reference_stiffness, reference_damping : (d x d), same units; dofs : the d coordinate
    indices that name the entries (k11, k13, k33 for ("1", "3")). One curve per upper-triangle
    entry; the damping panel is logarithmic.
    """
    fig, axes = new_figure(1, 2, width=11.0, row_height=3.5, sharex=False)
    for ax, symbol, values, reference in ((axes[0, 0], "k", stiffness, reference_stiffness),
                                          (axes[0, 1], "c", damping, reference_damping)):
        values, reference = np.asarray(values, dtype=float), np.asarray(reference, dtype=float)
        d = len(dofs)
        if values.shape != (np.size(frequency), d, d) or reference.shape != (d, d):
            raise ValueError(f"impedance_figure: {symbol}: shapes {values.shape} and {reference.shape}, "
                             f"expected ({np.size(frequency)}, {d}, {d}) and ({d}, {d})")
        for i, j in zip(*np.triu_indices(d)):
            if reference[i, j] == 0:
                raise ValueError(f"impedance_figure: reference {symbol}{dofs[i]}{dofs[j]} = 0, cannot normalise")
            if symbol == "c" and np.any(values[:, i, j] / reference[i, j] <= 0):
                raise ValueError(f"impedance_figure: c{dofs[i]}{dofs[j]}(f) changes sign against its reference: "
                                 "the damping panel is logarithmic")
            ax.plot(frequency, values[:, i, j] / reference[i, j], lw=1.0,
                    label=f"{symbol}{dofs[i]}{dofs[j]}(f) / {symbol}{dofs[i]}{dofs[j]},ref")
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel(f"{symbol}(f) / {symbol} reference [-]")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    axes[0, 1].set_yscale("log")
    return _caption(fig, title)
