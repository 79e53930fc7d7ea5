"""Figures of an estimate (`twin.estimate`): measured against estimated channels, the
parameters' trajectories.
"""
from __future__ import annotations

from typing import Mapping

import numpy as np
from matplotlib.figure import Figure

from .figures import new_figure, _caption
from .histories import histories_figure

__all__ = ["estimate_figures", "estimate_parameters_figure"]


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
