"""The estimator's input when the measured actuator force drives the model: the channel read from
the measurements and the force drive built from it."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..drive import Drive
from ..lab_files import clock_break
from ..measurements import Measurements

__all__ = ["FORCE_CHANNEL", "FORCE_UPSAMPLING", "INPUTS", "ForceInput", "force_input", "measured_force_drive"]

# what drives the model: the record's drive, or the measured actuator force (Estimator's input)
INPUTS = ("drive", "actuator_force")
FORCE_CHANNEL = "actuator_force"
# the measured force's reconstruction between its samples: a cubic spline on a grid this much finer
# (`measured_force_drive`; 1: linear between the samples)
FORCE_UPSAMPLING = 4


class ForceInput(NamedTuple):
    """The measured force history: ``t`` (n,) [s] on an even grid, ``values`` (n,) [N]."""

    t: np.ndarray
    values: np.ndarray


def force_input(measurements: Measurements) -> ForceInput:
    """`ForceInput` of the measured ``actuator_force`` channel, the estimator's input; refuses a
    missing channel or a gap (NaN), naming the channel and the first gap's time (an input is not
    interpolated across gaps)."""
    of = f" of {measurements.source}" if measurements.source else ""
    if FORCE_CHANNEL not in measurements.channels:
        raise ValueError(f"input = {FORCE_CHANNEL!r}: the measurements{of} have no channel {FORCE_CHANNEL!r} "
                         f"(they have {list(measurements.names)})")
    values = np.asarray(measurements.channels[FORCE_CHANNEL], dtype=float)
    bad = ~np.isfinite(values)
    if bad.any():
        first = int(np.argmax(bad))
        raise ValueError(f"input = {FORCE_CHANNEL!r}: channel {FORCE_CHANNEL!r}{of} has a gap at t = "
                         f"{float(measurements.t[first]):.6g} s (sample {first}; {int(bad.sum())} missing in all); "
                         "the input is not interpolated across gaps: fill the channel or use input='drive'")
    return ForceInput(np.asarray(measurements.t, dtype=float), values)


def measured_force_drive(t, force, *, reference, upsampling: int = 1) -> Drive:
    """A force drive whose command is the measured force ``force`` [N] at ``t`` [s] (even grid,
    no gaps), held after the last sample; ``reference``: the record's reference motion
    (`twin.drive.Drive`). ``upsampling`` 1: linear between the samples; n > 1: the not-a-knot
    cubic spline through them, on a grid n times finer (the drive stays piecewise linear, on
    that grid). Why: the chord of a smooth force misses it by ~ F'' h^2 / 12 on average over a
    sample, (2 pi f h)^2 / 12 of a component at f: 4 % at the oil column's 11 Hz at h = 10 ms;
    measured on the twin (a smooth stroke, its force sampled at 100 Hz, the model driven by it
    on the true soil): Q1'' 3.0 % RMS off linearly, 0.23 % with the spline x 4."""
    t = np.array(t, dtype=float)
    command = np.array(force, dtype=float)
    if t.ndim != 1 or t.shape != command.shape or t.size < 2:
        raise ValueError(f"measured_force_drive: t {t.shape} and force {command.shape} must be equal 1-d, >= 2 samples")
    if not np.all(np.isfinite(command)):
        first = int(np.argmax(~np.isfinite(command)))
        raise ValueError(f"measured_force_drive: channel {FORCE_CHANNEL!r} has a gap at t = {t[first]:.6g} s")
    why = clock_break(t)
    if why:
        raise ValueError(f"measured_force_drive: the force's samples must be evenly spaced: {why}")
    dt = (t[-1] - t[0]) / (t.size - 1)
    t = t[0] + dt * np.arange(t.size)  # a host's jittered stamps: the samples' own even clock
    if int(upsampling) > 1:
        from scipy.interpolate import CubicSpline

        fine = np.linspace(t[0], t[-1], (t.size - 1) * int(upsampling) + 1)
        command = CubicSpline(t, command)(fine)
        t = fine
    t.flags.writeable = False
    command.flags.writeable = False
    return Drive("force", t, command, float(command[-1]), reference)
