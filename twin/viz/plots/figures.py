"""Figure helpers shared by the plots: a figure with an Agg canvas that a notebook shows, PNG
writing (atomic, or among a run's other files), captions and argument checks.
"""
from __future__ import annotations

from pathlib import Path
from io import BytesIO
from typing import Mapping

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ...files import write_atomic

__all__ = ["new_figure", "png_writer", "save_figure"]


_LINESTYLES = ("-", "--", "-.", ":")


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


def save_figure(fig: Figure, path, *, dpi: int = 110) -> Path:
    """Write ``fig`` as a PNG at ``path`` (atomically), ``dpi`` pixels per inch."""
    return write_atomic(path, png_writer(fig, dpi=dpi))


def png_writer(fig: Figure, *, dpi: int = 110):
    """A write function of ``fig`` as a PNG for `twin.files.write_together` (a figure among a
    run's other files: all of them or none)."""
    return lambda f: fig.savefig(f.buffer, format="png", dpi=dpi)


def _title(fig, result, what: str) -> None:
    fig.suptitle(f"{what}\n{result.facility.name}; {result.record_name} x{result.scale:g}", fontsize=10)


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


def _unit_text(unit: str) -> str:
    """A unit as axis text: squares as superscripts (``m/s^2`` -> ``m/s$^2$``)."""
    return unit.replace("^2", "$^2$")
