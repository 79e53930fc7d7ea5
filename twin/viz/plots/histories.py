"""Figures of a run's time histories: coordinates, actuator, sensors, table motion, a flexible
specimen's floors and hysteresis, comparisons of runs and the notebooks' checks (imposed against
computed motion, the paper's Fig. 4; convergence; the design model, Fig. 5); `save_run_plots`.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from ...coordinates import COORDINATES, SLIDE_INDEX
from .figures import new_figure, save_figure, _caption, _columns, _draw_curves, _series, _title, _xy
from .servo import servo_figure
from .spectra import spectra_figure

__all__ = ["actuator_figure", "comparison_figure", "convergence_figure", "coordinates_figure", "design_model_figure", "histories_figure", "hysteresis_figure", "imposed_computed_figure", "save_run_plots", "sensors_figure", "specimen_figure", "table_motion_figure"]


# display unit per coordinate: (label, factor from SI)
_DISPLAY = {"Q1": ("mm", 1e3), "Q2": ("mm", 1e3), "Q3": ("mrad", 1e3), "Q4": ("mm", 1e3)}


# the design model's coordinates: (column of DesignResponse.q, display unit, factor from SI)
_DESIGN_DISPLAY = {"Q1": (0, "mm", 1e3), "Q3": (1, "µrad", 1e6)}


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
    stroke.plot(result.t, 1e3 * result.q[:, SLIDE_INDEX], lw=0.8, ls="--", label="achieved Q4")
    stroke.set_ylabel("stroke [mm]")
    stroke.set_xlabel("t [s]")
    for ax in (acc, stroke):
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right")
    _title(fig, result, f"reference and achieved table motion ({result.drive} drive)")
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


def save_run_plots(result, out_dir, *, dpi: int = 110) -> list[Path]:
    """Write a run's figures as PNGs into ``out_dir`` (created): coordinates, actuator,
    sensors, table_motion, spectra; with a flexible specimen also specimen and hysteresis; with
    the servo drive also servo (`servo_figure`)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = {"coordinates": coordinates_figure(result), "actuator": actuator_figure(result),
               "sensors": sensors_figure(result), "table_motion": table_motion_figure(result),
               "spectra": spectra_figure(result)}
    if result.specimen_response is not None:
        figures.update(specimen=specimen_figure(result), hysteresis=hysteresis_figure(result))
    if result.servo is not None:
        figures["servo"] = servo_figure(result)
    return [save_figure(fig, out_dir / f"{name}.png", dpi=dpi) for name, fig in figures.items()]


def _specimen(result, where: str):
    if result.specimen_response is None:
        raise ValueError(f"{where}: the run of {result.facility.name} has no flexible specimen "
                         "(result.specimen_response is None; see twin.Facility.with_specimen)")
    return result.specimen_response
