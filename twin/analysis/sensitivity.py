"""Local sensitivity of peak responses to parameters and to initial conditions.

For a parameter ``p`` (a `twin.analysis.calibration` name: soil factors, ``scale``, or an
initial offset ``initial_Q3`` ... - the settlement rotation the paper's conclusions list as
future work) and a channel's absolute peak ``P = max_t |y(t)|``, central differences give
``dP/dp`` and the normalised (logarithmic) sensitivity ``d ln P / d ln p = (p / P) dP/dp``,
the percent change of the peak per percent change of the parameter. For a parameter at 0
(an initial offset, a tilt) the logarithmic form is undefined (NaN): read ``derivative``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from ..drive import DEFAULT_DRIVE
from .calibration import PARAMETER_RANGES, run_with, soil_variant

__all__ = ["DEFAULT_CHANNELS", "Sensitivity", "sensitivity"]

DEFAULT_CHANNELS = ("A_acc_x", "A_acc_y", "B_acc_x", "B_acc_y", "B_vel_x", "B_vel_y", "Q3", "table_acc_x")


@dataclass(frozen=True)
class Sensitivity:
    """Peaks and their derivatives.

    parameters : names (n_parameters,); values : where the derivatives were taken;
    channels : names (n_channels,); peaks : (n_channels,) absolute peaks at ``values``, in
    the channels' units; derivative : (n_channels x n_parameters) dP/dp [channel unit per
    parameter unit]; normalised : (n_channels x n_parameters) d ln P / d ln p [-] (NaN at p = 0).
    """

    parameters: tuple
    values: np.ndarray
    channels: tuple
    peaks: np.ndarray
    derivative: np.ndarray
    normalised: np.ndarray

    def format(self) -> str:
        """The normalised table (or dP/dp, marked *, where p = 0) as aligned text."""
        lines = [f"{'channel':<14}{'peak':>12}" + "".join(f"{p[:18]:>20}" for p in self.parameters)]
        for i, ch in enumerate(self.channels):
            cells = [f"{self.normalised[i, j]:>20.3f}" if math.isfinite(self.normalised[i, j])
                     else f"{self.derivative[i, j]:>19.3g}*" for j in range(len(self.parameters))]
            lines.append(f"{ch:<14}{self.peaks[i]:>12.4g}{''.join(cells)}")
        lines.append("d ln(peak) / d ln(p); * = d(peak)/dp where p = 0")
        return "\n".join(lines)


def sensitivity(facility, record, parameters: Mapping[str, float], *, channels=DEFAULT_CHANNELS,
                variant: Callable = soil_variant, drive: str = DEFAULT_DRIVE, scale: float = 1.0,
                t_end=None, rtol: float = 1e-8, relative_step: float = 1e-3) -> Sensitivity:
    """Sensitivities of the absolute peaks of ``channels`` to ``parameters`` at their values.

    Parameters
    ----------
    facility, record : the nominal facility and the input record
    parameters : mapping name -> value at which to differentiate (e.g. 1.0 for a soil
        factor, 0.0 for ``initial_Q3`` [rad])
    channels : names of `twin.Result.channels` channels
    variant, drive, scale, t_end, rtol : as `twin.analysis.calibration.calibrate`
    relative_step : central-difference step, relative to max(|p|, the parameter's typical
        magnitude: 1 for factors, 1e-3 m / 1e-4 rad for initial offsets) [-]

    Returns
    -------
    Sensitivity (2 n_parameters + 1 simulations).
    """
    names = tuple(parameters)
    values = np.array([float(parameters[n]) for n in names])
    channels = tuple(channels)

    def peaks(vals):
        result = run_with(facility, record, dict(zip(names, vals)), variant=variant, drive=drive,
                          scale=scale, t_end=t_end, rtol=rtol)
        available = result.channels()
        missing = [c for c in channels if c not in available]
        if missing:
            raise ValueError(f"channels {missing}: not channels of a run; have {sorted(available)}")
        return np.array([np.abs(available[c][0]).max() for c in channels])

    base = peaks(values.tolist())
    derivative = np.empty((len(channels), len(names)))
    for j, name in enumerate(names):
        typical = PARAMETER_RANGES.get(name, (0, 0, 1.0))[2]
        h = relative_step * max(abs(values[j]), typical)
        up, down = values.copy(), values.copy()
        up[j] += h
        down[j] -= h
        derivative[:, j] = (peaks(up.tolist()) - peaks(down.tolist())) / (2 * h)
    with np.errstate(divide="ignore", invalid="ignore"):
        normalised = np.where(values != 0, derivative * values / base[:, None], np.nan)
    return Sensitivity(names, values, channels, base, derivative, normalised)
