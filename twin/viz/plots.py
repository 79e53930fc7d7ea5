"""Figures of a run (matplotlib, Agg, no pyplot state): time histories, reference against
achieved table motion, their response spectra, comparisons of runs, a flexible specimen's
floors and its storeys' hysteresis loops; and the figures of the
notebooks' checks: imposed against computed motion (the paper's Fig. 4), convergence, the design
model (Fig. 5), soil impedances, table tracking, frequency responses; and of drive-signal
iteration (`twin.compensate`): the error per iteration, the tracking before and after, the
identified frequency responses with their coherence.

Each ``*_figure`` function takes arrays or twin objects and returns a `matplotlib.figure.Figure`
(shown inline when it ends a notebook cell); `save_figure` writes one as a PNG atomically,
`save_run_plots` writes the standard set of a run. Notebooks plot through here.
"""
from __future__ import annotations

from pathlib import Path
from io import BytesIO
from typing import Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .. import records
from ..files import write_atomic
from ..results import COORDINATES

__all__ = [
    "SPECTRUM_DAMPING", "SPECTRUM_PERIODS", "bode_figure", "comparison_figure", "compensation_history_figure",
    "compensation_tracking_figure", "convergence_figure", "coordinates_figure", "design_model_figure",
    "estimate_figures", "estimate_parameters_figure", "histories_figure", "identified_frf_figure",
    "hysteresis_figure", "impedance_figure", "imposed_computed_figure", "new_figure", "png_writer", "psa_figure",
    "save_figure", "save_run_plots", "servo_figure", "specimen_figure", "spectra_figure", "table_motion_figure",
    "tracking_figure",
]

SPECTRUM_DAMPING = 0.05
"""Damping ratio of the response spectra [-]."""
SPECTRUM_PERIODS = np.geomspace(0.02, 5.0, 120)
"""Periods of the response spectra [s]."""

# display unit per coordinate: (label, factor from SI)
_DISPLAY = {"Q1": ("mm", 1e3), "Q2": ("mm", 1e3), "Q3": ("mrad", 1e3), "Q4": ("mm", 1e3)}
# the design model's coordinates: (column of DesignResponse.q, display unit, factor from SI)
_DESIGN_DISPLAY = {"Q1": (0, "mm", 1e3), "Q3": (1, "µrad", 1e6)}
_LINESTYLES = ("-", "--", "-.", ":")
_PSA_UNITS = {"m/s^2": 1.0, "g": 1.0 / records.G}


class NotebookFigure(Figure):
    """A `Figure` that a notebook shows as a PNG when it ends a cell (no pyplot needed)."""

    def _repr_png_(self) -> bytes:
        buffer = BytesIO()
        self.savefig(buffer, format="png", dpi=90)
        return buffer.getvalue()


def new_figure(n_rows: int = 1, n_cols: int = 1, *, width: float = 9.0, row_height: float = 2.2,
               sharex: bool = True):
    """A Figure with an Agg canvas and its axes array (n_rows x n_cols); width, height [in]."""
    fig = NotebookFigure(figsize=(width, max(row_height * n_rows, 3.0)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n_rows, n_cols, sharex=sharex, squeeze=False)
    return fig, axes


def coordinates_figure(result) -> Figure:
    """Q1..Q4 about the static equilibrium against time."""
    fig, axes = new_figure(4)
    dq = result.q - result.equilibrium
    for i, (ax, name) in enumerate(zip(axes[:, 0], COORDINATES)):
        unit, factor = _DISPLAY[name]
        ax.plot(result.t, factor * dq[:, i], lw=0.8)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    _title(fig, result, "coordinates about the static equilibrium")
    return fig


def actuator_figure(result) -> Figure:
    """Actuator force against time, with the facility's capacity where stated."""
    fig, axes = new_figure(1, row_height=3.0)
    ax = axes[0, 0]
    ax.plot(result.t, 1e-3 * result.actuator_force, lw=0.8, label="actuator force")
    capacity = result.facility.limits.actuator_force
    if capacity is not None:
        for sign in (1, -1):
            ax.axhline(sign * 1e-3 * capacity, color="tab:red", ls="--", lw=0.8,
                       label="capacity" if sign > 0 else None)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("force [kN]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right")
    _title(fig, result, "actuator force (oil column included)")
    return fig


def sensors_figure(result) -> Figure:
    """Every sensor's horizontal and vertical acceleration against time."""
    names = list(result.sensors)
    fig, axes = new_figure(max(len(names), 1), 2, width=11.0)
    for row, name in enumerate(names):
        acc = result.sensors[name].acceleration
        for col, axis in enumerate(("horizontal", "vertical")):
            ax = axes[row, col]
            ax.plot(result.t, acc[:, col], lw=0.7)
            ax.set_ylabel(f"{name} [m/s$^2$]")
            ax.grid(alpha=0.3)
            if row == 0:
                ax.set_title(f"{axis} acceleration")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    _title(fig, result, "sensors on the reaction mass")
    return fig


def table_motion_figure(result) -> Figure:
    """Reference against achieved table motion: acceleration and stroke."""
    fig, axes = new_figure(2, row_height=3.0)
    acc, stroke = axes[0, 0], axes[1, 0]
    acc.plot(result.t, result.reference_acceleration, lw=0.8, label="reference")
    acc.plot(result.t, result.table_acceleration[:, 0], lw=0.8, ls="--", label="achieved (table CG)")
    acc.set_ylabel("acceleration [m/s$^2$]")
    stroke.plot(result.t, 1e3 * result.reference_stroke, lw=0.8, label="reference")
    stroke.plot(result.t, 1e3 * result.q[:, 3], lw=0.8, ls="--", label="achieved Q4")
    stroke.set_ylabel("stroke [mm]")
    stroke.set_xlabel("t [s]")
    for ax in (acc, stroke):
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right")
    _title(fig, result, f"reference and achieved table motion ({result.drive} drive)")
    return fig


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


def specimen_figure(result) -> Figure:
    """A flexible specimen's floors against time (`Result.specimen`): displacements relative to
    the top plate along the stroke axis [mm] above, absolute accelerations along it [m/s^2]
    below, one curve per floor, then the top plate's own acceleration (dashed, black)."""
    s = _specimen(result, "specimen_figure")
    fig, axes = new_figure(2, row_height=3.0)
    displacement, acceleration = axes[:, 0]
    for i in range(s.displacement.shape[1]):
        displacement.plot(result.t, 1e3 * s.displacement[:, i], lw=0.8, label=f"floor {i + 1}")
        acceleration.plot(result.t, s.floor_acceleration[:, i], lw=0.8, label=f"floor {i + 1}")
    acceleration.plot(result.t, s.base_acceleration, color="k", ls="--", lw=0.7, label="top plate")
    displacement.set_ylabel("displacement [mm]\n(relative to the table)")
    acceleration.set_ylabel("absolute acceleration [m/s$^2$]")
    acceleration.set_xlabel("t [s]")
    for ax in (displacement, acceleration):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
    _title(fig, result, "specimen: floor displacements and accelerations along the stroke axis")
    return fig


def hysteresis_figure(result) -> Figure:
    """Each storey's force (springs and damping, `SpecimenResponse.storey_force`) [kN] against
    its drift [mm]: the hysteresis loops, one panel per storey (bottom storey first)."""
    s = _specimen(result, "hysteresis_figure")
    n = s.drift.shape[1]
    n_cols = min(n, 3)
    fig, axes = new_figure(-(-n // n_cols), n_cols, width=max(3.6 * n_cols, 7.0), row_height=3.2, sharex=False)
    for i, ax in enumerate(axes.flat):
        if i >= n:
            ax.set_visible(False)
            continue
        ax.plot(1e3 * s.drift[:, i], 1e-3 * s.storey_force[:, i], lw=0.7)
        ax.axhline(0.0, color="0.6", lw=0.6, zorder=0)
        ax.axvline(0.0, color="0.6", lw=0.6, zorder=0)
        ax.set_title(f"storey {i + 1}", fontsize=10)
        ax.set_xlabel("drift [mm]")
        ax.set_ylabel("storey force [kN]")
        ax.grid(alpha=0.3)
    _title(fig, result, "specimen: storey force against drift")
    return fig


def comparison_figure(results: Mapping[str, object], channels=("Q1", "Q4")) -> Figure:
    """Channels of several runs overlaid, one row per channel.

    results : label -> Result; channels : names of `Result.channels` (Q1..Q4 about the
    equilibrium, actuator_force, sensor channels such as ``A_acc_x``...).
    """
    if not results:
        raise ValueError("comparison_figure: no results to compare")
    fig, axes = new_figure(len(channels))
    for ax, name in zip(axes[:, 0], channels):
        for label, result in results.items():
            table = result.channels()
            if name not in table:
                raise ValueError(f"comparison_figure: channel '{name}' is not one of {sorted(table)}")
            values, unit = table[name]
            ax.plot(result.t, values, lw=0.8, label=label)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right")
    axes[-1, 0].set_xlabel("t [s]")
    return fig


def histories_figure(t, panels: Mapping[str, Mapping[str, object]], *, ncols: int = 1, xlim=None,
                     title: str | None = None) -> Figure:
    """Labelled histories against time, one panel per quantity.

    t : (n,) [s]; panels : y-axis label with its unit (``"Q4 [m]"``) -> {curve label: (n,)
    values in that unit}; ncols : panels per row; xlim : (start, end) [s] shown, None = all.
    """
    if not panels:
        raise ValueError("histories_figure: no panels to draw")
    if ncols < 1:
        raise ValueError(f"histories_figure: ncols = {ncols}, expected >= 1")
    n_rows = -(-len(panels) // ncols)
    fig, axes = new_figure(n_rows, ncols, width=9.0 if ncols == 1 else 4.3 * ncols, row_height=2.6)
    for k, (ax, (ylabel, curves)) in enumerate(zip(axes.flat, panels.items())):
        _draw_curves(ax, t, curves, where=f"histories_figure: panel '{ylabel}'")
        ax.set_ylabel(ylabel)
        if k + ncols >= len(panels):  # nothing drawn below it: its own time axis
            ax.set_xlabel("t [s]")
            ax.tick_params(labelbottom=True)
        if xlim is not None:
            ax.set_xlim(*xlim)
        ax.legend(fontsize=8, loc="upper right")
    for ax in axes.flat[len(panels):]:
        ax.set_visible(False)
    return _caption(fig, title)


def design_model_figure(t, responses: Mapping[str, object], *, coordinates: Sequence[str] = ("Q1", "Q3"),
                        xlim=None, title: str | None = None) -> Figure:
    """Responses of the reaction mass in the design model's coordinates, overlaid (the paper's
    Fig. 5: Q_RK against Q_FT).

    t : (n,) [s]; responses : label -> (n x 2) Q1 [m], Q3 [rad] (the columns of
    `twin.analytic.design_model.DesignResponse.q`); coordinates : which of "Q1", "Q3" to draw
    (shown in mm and µrad); xlim : (start, end) [s] shown, None = all.
    """
    unknown = [c for c in coordinates if c not in _DESIGN_DISPLAY]
    if unknown or not coordinates:
        raise ValueError(f"design_model_figure: coordinates {list(coordinates)}, expected some of "
                         f"{list(_DESIGN_DISPLAY)}")
    panels = {}
    for name in coordinates:
        column, unit, factor = _DESIGN_DISPLAY[name]
        panels[f"{name} [{unit}]"] = {label: factor * _columns(q, 2, f"design_model_figure: '{label}'")[:, column]
                                      for label, q in responses.items()}
    return histories_figure(t, panels, xlim=xlim, title=title)


def imposed_computed_figure(t, imposed, computed: Mapping[str, object], *, errors: Mapping[str, object] | None = None,
                            name: str = "Q", unit: str = "m", title: str | None = None) -> Figure:
    """A manufactured solution (the paper's Fig. 4): the imposed history against the computed
    ones and, below, the error of other computed ones on a log scale.

    t : (n,) [s]; imposed : (n,) [unit]; computed : label -> (n,) [unit], drawn over the
    imposed history; errors : label -> (n,) [unit], drawn as |value - imposed|; name, unit :
    the coordinate's symbol and unit for the axis labels.
    """
    imposed = _series(t, imposed, "imposed_computed_figure: imposed")
    fig, axes = new_figure(2 if errors else 1, row_height=2.8)
    top = axes[0, 0]
    top.plot(t, imposed, color="k", lw=3, alpha=0.35, label="imposed")
    _draw_curves(top, t, computed, where="imposed_computed_figure: computed", styles=("--",))
    top.set_ylabel(f"{name} [{unit}]")
    top.legend(fontsize=8, loc="upper right")
    if errors:
        bottom = axes[1, 0]
        deviation = {label: np.abs(_series(t, values, f"imposed_computed_figure: errors '{label}'") - imposed)
                     for label, values in errors.items()}
        _draw_curves(bottom, t, deviation, where="imposed_computed_figure: errors")
        bottom.set_yscale("log", nonpositive="mask")
        bottom.set_ylabel(f"|{name} error| [{unit}]")
        bottom.legend(fontsize=8, loc="lower right")
    axes[-1, 0].set_xlabel("t [s]")
    return _caption(fig, title)


def convergence_figure(series: Mapping[str, tuple], *, xlabel: str, ylabel: str,
                       references: Mapping[str, tuple] | None = None, columns: Sequence[str] | None = None,
                       title: str | None = None) -> Figure:
    """Errors (or any positive measure) against a step, tolerance or scale, log-log.

    series : label -> (x (m,), y (m,) or (m x k)); a 2-D y draws one panel per column, named
    by ``columns`` (k names); references : label -> (x (m,), y (m,)) drawn dotted in black on
    every panel (an order of convergence, y = x...); xlabel, ylabel : axis labels with units.
    """
    if not series:
        raise ValueError("convergence_figure: no series to draw")
    values = {label: _xy(xy, f"convergence_figure: series '{label}'") for label, xy in series.items()}
    widths = {y.shape[1] for _, y in values.values()}
    n_panels = len(columns) if columns is not None else 1
    if widths != {n_panels}:
        raise ValueError(f"convergence_figure: series have {sorted(widths)} columns, expected "
                         f"{n_panels} (one per name in columns={columns})")
    lines = {label: _xy(xy, f"convergence_figure: reference '{label}'") for label, xy in (references or {}).items()}
    fig, axes = new_figure(1, n_panels, width=max(6.0, 3.4 * n_panels), row_height=3.5, sharex=False)
    for k, ax in enumerate(axes[0]):
        for label, (x, y) in values.items():
            ax.loglog(x, y[:, k], "o-", ms=4, lw=1.0, label=label)
        for label, (x, y) in lines.items():
            ax.loglog(x, y[:, 0], "k:", lw=1.0, label=label)
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3, which="both")
        if columns is not None:
            ax.set_title(columns[k], fontsize=10)
    axes[0, 0].set_ylabel(ylabel)
    axes[0, 0].legend(fontsize=8)
    return _caption(fig, title)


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


def bode_figure(responses: Mapping[str, object], *, mode_frequencies: Sequence[float] = (),
                title: str | None = None) -> Figure:
    """Bode plots of frequency responses: magnitude (log-log) above phase [deg], one column per
    `twin.analysis.modes.FrequencyResponse`, one curve per output.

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


def servo_figure(result) -> Figure:
    """The servo drive's valve and chambers against time: the controller's valve command
    (before its saturation at +-1) and the spool's opening, the chamber pressures with the
    supply and return lines, and the valve's flows into the chambers."""
    if result.servo is None:
        raise ValueError(f"servo_figure: the run of {result.facility.name} has no servo history "
                         f"(drive {result.drive!r}; result.servo is None, see drive='servo')")
    history, servo = result.servo, result.facility.servo
    fig, axes = new_figure(3, row_height=2.6)
    valve, pressure, flow = axes[:, 0]
    valve.plot(result.t, history.command, lw=0.8, label="command")
    valve.plot(result.t, history.valve_opening, lw=0.8, ls="--", label="spool opening")
    for sign in (1, -1):
        valve.axhline(sign, color="tab:red", ls=":", lw=0.8, label="saturation" if sign > 0 else None)
    valve.set_ylabel("valve [-]")
    pressure.plot(result.t, 1e-6 * history.pressure_a, lw=0.8, label="chamber A")
    pressure.plot(result.t, 1e-6 * history.pressure_b, lw=0.8, ls="--", label="chamber B")
    for level, label, color in ((servo.supply_pressure, "supply", "tab:red"),
                                (servo.return_pressure, "return", "tab:purple")):
        pressure.axhline(1e-6 * level, color=color, ls=":", lw=0.8, label=label)
    pressure.set_ylabel("pressure [MPa]")
    flow.plot(result.t, 1e3 * history.flow_a, lw=0.8, label="into A")
    flow.plot(result.t, 1e3 * history.flow_b, lw=0.8, ls="--", label="into B")
    flow.set_ylabel("valve flow [l/s]")
    flow.set_xlabel("t [s]")
    for ax in (valve, pressure, flow):
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    _title(fig, result, "servo-valve and chambers (servo drive)")
    return fig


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


def estimate_parameters_figure(estimates: Mapping[str, object], *, truth: Mapping[str, float] | None = None,
                               title: str | None = None) -> Figure:
    """Each estimated parameter's trajectory with its +-2 sigma band, one panel per parameter,
    one curve per estimate.

    estimates : label -> `twin.Estimate` (``.t``, ``.names``, ``.theta``, ``.sigma_theta``);
    truth : parameter name -> true value, drawn dotted in black where given.
    """
    if not estimates:
        raise ValueError("estimate_parameters_figure: no estimates to draw")
    names = []
    for found in estimates.values():
        names += [n for n in found.names if n not in names]
    fig, axes = new_figure(len(names), 1, row_height=1.9)
    for ax, name in zip(axes[:, 0], names):
        for k, (label, found) in enumerate(estimates.items()):
            if name not in found.names:
                continue
            j = list(found.names).index(name)
            m, s = np.asarray(found.theta)[:, j], np.asarray(found.sigma_theta)[:, j]
            ax.fill_between(found.t, m - 2 * s, m + 2 * s, color=f"C{k}", alpha=0.25, lw=0)
            ax.plot(found.t, m, color=f"C{k}", lw=1.0, label=label)
        if truth and name in truth:
            ax.axhline(truth[name], color="k", ls=":", lw=1.0, label="truth")
        ax.set_ylabel(name.replace("_", "\n"), fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("t [s]")
    return _caption(fig, title)


def save_figure(fig: Figure, path, *, dpi: int = 110) -> Path:
    """Write ``fig`` as a PNG at ``path`` (atomically), ``dpi`` pixels per inch."""
    return write_atomic(path, png_writer(fig, dpi=dpi))


def png_writer(fig: Figure, *, dpi: int = 110):
    """A write function of ``fig`` as a PNG for `twin.files.write_together` (a figure among a
    run's other files: all of them or none)."""
    return lambda f: fig.savefig(f.buffer, format="png", dpi=dpi)


def save_run_plots(result, out_dir, *, dpi: int = 110) -> list[Path]:
    """Write a run's figures as PNGs into ``out_dir`` (created): coordinates, actuator,
    sensors, table_motion, spectra; with a flexible specimen also specimen and hysteresis; with
    the servo drive also servo (`servo_figure`)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = {"coordinates": coordinates_figure(result), "actuator": actuator_figure(result),
               "sensors": sensors_figure(result), "table_motion": table_motion_figure(result),
               "spectra": spectra_figure(result)}
    if result.specimen is not None:
        figures.update(specimen=specimen_figure(result), hysteresis=hysteresis_figure(result))
    if result.servo is not None:
        figures["servo"] = servo_figure(result)
    return [save_figure(fig, out_dir / f"{name}.png", dpi=dpi) for name, fig in figures.items()]


def _title(fig, result, what: str) -> None:
    fig.suptitle(f"{what}\n{result.facility.name}; {result.record_name} x{result.scale:g}", fontsize=10)


def _specimen(result, where: str):
    if result.specimen is None:
        raise ValueError(f"{where}: the run of {result.facility.name} has no flexible specimen "
                         "(result.specimen is None; see twin.Facility.with_specimen)")
    return result.specimen


def _caption(fig, title: str | None) -> Figure:
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def _series(t, values, where: str) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if values.shape != np.shape(t):
        raise ValueError(f"{where}: shape {values.shape}, expected {np.shape(t)} (one value per time)")
    return values


def _columns(values, width: int, where: str) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if values.ndim != 2 or values.shape[1] != width:
        raise ValueError(f"{where}: shape {values.shape}, expected (n x {width})")
    return values


def _xy(xy, where: str):
    """(x (m,), y (m x k)) from a pair whose y is (m,) or (m x k)."""
    x, y = (np.asarray(v, dtype=float) for v in xy)
    y = y.reshape(y.shape[0], -1) if y.ndim else y
    if x.ndim != 1 or y.ndim != 2 or y.shape[0] != x.size:
        raise ValueError(f"{where}: x {x.shape} and y {y.shape}, expected (m,) and (m,) or (m x k)")
    return x, y


def _draw_curves(ax, t, curves: Mapping[str, object], *, where: str, styles=_LINESTYLES) -> None:
    for k, (label, values) in enumerate(curves.items()):
        ax.plot(t, _series(t, values, f"{where} '{label}'"), ls=styles[k % len(styles)], lw=0.9, label=label)
    ax.grid(alpha=0.3)


def _draw_spectra(ax, periods, spectra: Mapping[str, object], *, unit: str, damping: float, where: str,
                  reference=None, styles=_LINESTYLES) -> None:
    """PSA curves [m/s^2] shown in ``unit``; ``reference`` (n_periods,), if given, in black first."""
    if unit not in _PSA_UNITS:
        raise ValueError(f"{where}: unit '{unit}', expected one of {list(_PSA_UNITS)}")
    factor = _PSA_UNITS[unit]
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


def _unit_text(unit: str) -> str:
    """A unit as axis text: squares as superscripts (``m/s^2`` -> ``m/s$^2$``)."""
    return unit.replace("^2", "$^2$")


def estimate_figures(found, measurements) -> dict:
    """The figures of an estimate (`twin.estimate`), name -> Figure: each measured channel
    against the estimated one (``measured_vs_estimated``, `histories_figure`) and each
    parameter's trajectory with its +-2 sigma band (``parameters``, `estimate_parameters_figure`)."""
    channels = found.result.channels()
    panels = {f"{name} [{channels[name][1]}]": {"measured": measurements.channels[name], "estimated": channels[name][0]}
              for name in measurements.names if name in channels}
    figures = {"measured_vs_estimated": histories_figure(found.t, panels)}
    if found.names:
        figures["parameters"] = estimate_parameters_figure({"estimate": found})
    return figures
