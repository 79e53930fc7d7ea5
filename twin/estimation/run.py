"""`estimate`: the filter over a whole measurement file, its noise and tuning, then the smoother.

The measurements' times must overlap the record's: samples before the record's first are left
out with a warning (the model has no input there); samples after its last are kept (the drive
holds its last command, the facility rings down under it). Every column must be a channel of the
facility (a typo is refused, naming it); a channel the filter cannot predict is named in a
warning and left out. An estimate whose innovations say the model does not explain the data
warns with the statistic and its bound (`Estimate.consistency`).
"""
from __future__ import annotations

import time
import warnings

import numpy as np

from ..drive import DEFAULT_DRIVE
from ..channels import channels as channel_registry
from ..measurements import Measurements
from .filter import Estimator, record_span
from .force_input import FORCE_CHANNEL, FORCE_UPSAMPLING, INPUTS, force_input
from .noise import measurement_noise, tune_disturbance
from .result import Estimate, assemble
from .smoother import filtered_states, rts_smooth

__all__ = ["MAX_MEASUREMENT_STEP", "estimate"]

MAX_MEASUREMENT_STEP = 0.1
"""The longest sample interval of the measurements [s]: a shaking table's sensors are sampled at
100 Hz or faster, and a filter stepping further cannot follow the oil column's and the soil's
modes (5-20 Hz); longer is a unit slip (ms read as s)."""


def estimate(facility, record, measurements: Measurements, parameters=("horizontal_stiffness", "vertical_stiffness",
             "horizontal_damping", "vertical_damping"), drive: str = DEFAULT_DRIVE, *, noise=None, process_noise=None,
             channels=None, smoother: bool = True, rtol: float = 1e-6, scale: float = 1.0,
             tune: bool = True, disturbance=None, rematch_noise: bool = False, input: str = "drive",
             force_upsampling: int = FORCE_UPSAMPLING) -> Estimate:
    """Run the `Estimator` over ``measurements`` and (``smoother``) the Rauch-Tung-Striebel
    smoother back over it.

    Parameters
    ----------
    facility : the nominal Facility; record : the Record the facility was driven with (its first
    sample at the measurements' t = 0 s); measurements : `twin.Measurements` (`read_measurements`),
    their times overlapping the record's (see the module's docstring for the samples outside it).
    parameters : names (or a mapping name -> start, or (start, prior sigma)), `ESTIMATED_PARAMETERS`
        (the soil's factors and tilts, ``payload_mass`` [kg]).
    drive : "stroke" or "force" (the record's drive, the filter's input); "servo" with
        ``input="actuator_force"`` (the servo's hydraulics inside the measured force).
    noise : channel -> standard deviation (SI); missing channels: `measurement_noise` of the data.
    process_noise : as `Estimator` (coordinates: white acceleration noise, default 0; parameters:
        random walks, default `PARAMETER_RANDOM_WALK`).
    disturbance : as `Estimator`; default (``tune``): `tune_disturbance` adds disturbance states
        when the innovations show model error, with the intensity that brings the normalised
        innovations' variance to 1.
    rematch_noise : re-estimate the noise not given from the innovations (covariance matching)
        before the tuning; off by default: under model error it takes the model's misfit for
        noise (measured: the dynamic Q3 error 1.7 % -> 8 % on the non-uniform soil).
    channels : the measurement channels to use (default: all the filter can predict; a column that
        is no channel of ``facility`` is refused).
    input : "drive" (default: the record's ``drive`` drives the model) or "actuator_force" (the
        measurements' ``actuator_force`` channel does, the model without its oil column; see
        `Estimator`): the channel is then the input, not a measurement; its noise is
        ``noise["actuator_force"]`` or estimated from it (`measurement_noise`) and goes in as
        process noise; a gap in it is refused. ``force_upsampling``: as `measured_force_drive`.
    """
    started = time.perf_counter()
    if input not in INPUTS:
        raise ValueError(f"estimate: input = {input!r}: expected one of {INPUTS}")
    measurements = _within_record(measurements, record)
    noise = dict(noise or {})
    force = force_input(measurements) if input == "actuator_force" else None
    probe = Estimator(facility, parameters, drive=drive, record=record, rtol=rtol, scale=scale,
                      t0=float(measurements.t[0]), input=input, force=force, force_upsampling=force_upsampling)
    usable = _usable_channels(probe, measurements, channels, input)
    data = measurements.select(usable)
    estimated = measurement_noise(data)
    given = set(noise)
    if force is not None:
        given_force = noise.get(FORCE_CHANNEL)
        force_noise = float(given_force if given_force is not None
                            else measurement_noise(measurements.select([FORCE_CHANNEL]))[FORCE_CHANNEL])
    noise = {n: float(noise.get(n, estimated[n])) for n in usable}
    if force is not None:
        noise[FORCE_CHANNEL] = force_noise  # the input's noise (process noise), not a measurement's
    process = dict(process_noise or {})
    tuning = {}
    if tune and disturbance is None:
        disturbance, tuning = tune_disturbance(facility, record, data, parameters, drive=drive, noise=noise,
                                               process_noise=process, rtol=rtol, scale=scale,
                                               rematch=[n for n in usable if n not in given] if rematch_noise else (),
                                               input=input, force=force, force_upsampling=force_upsampling)
    est = Estimator(facility, parameters, drive=drive, record=record, noise=noise, process_noise=process,
                    disturbance=disturbance, rtol=rtol, scale=scale, t0=float(data.t[0]), input=input, force=force,
                    force_upsampling=force_upsampling)
    est.run(data, usable)
    filtered_at = time.perf_counter()
    states = rts_smooth(est) if smoother else filtered_states(est)
    out = assemble(est, data, usable, states, facility, record, smoother, noise, process)
    out.stats.update(wall_time_s=time.perf_counter() - started, filter_s=filtered_at - started,
                     samples=int(data.t.size), tuning=tuning, input=input)
    if not out.model_consistent:
        warnings.warn(f"estimate: {out.consistency.message()}", stacklevel=2)
    return out


def _within_record(measurements: Measurements, record) -> Measurements:
    """``measurements`` from the record's first sample on; refuses times that miss the record."""
    first, last = record_span(record)
    t = measurements.t
    where = f"{measurements.source}: " if measurements.source else ""
    if not measurements.dt <= MAX_MEASUREMENT_STEP:
        raise ValueError(f"estimate: {where}the measurements are sampled every {measurements.dt:.6g} s (the times of "
                         f"their first two rows, {float(t[0])!r} and {float(t[1])!r} s), outside the accepted range (0, "
                         f"{MAX_MEASUREMENT_STEP:g}] s: a shaking table's sensors run at 100 Hz or faster (times "
                         "in ms read as s?)")
    span = f"{where}measurements span {t[0]:.1f}-{t[-1]:.1f} s, record {first:.1f}-{last:.1f} s"
    if t[-1] < first or t[0] > last:
        raise ValueError(f"estimate: {span}: no overlap (the record drives the model; the measurements' "
                         "times are counted from the record's start)")
    before = int(np.count_nonzero(t < first - 1e-9 * measurements.dt))
    if not before:
        return measurements
    if t.size - before < 2:
        raise ValueError(f"estimate: {span}: fewer than 2 samples within the record")
    warnings.warn(f"estimate: {span}: the {before} samples before the record's start are left out", stacklevel=3)
    return Measurements(t[before:], {n: v[before:] for n, v in measurements.channels.items()}, measurements.units,
                        measurements.source, measurements.notes)


def _usable_channels(probe: Estimator, measurements: Measurements, channels, input: str) -> list:
    """The channels the filter updates with: ``channels``, or every column it can predict. A column
    that is no channel of the facility is refused, naming it; one the filter cannot predict is named
    in a warning (given in ``channels``, refused)."""
    if channels is not None:
        for name in channels:
            probe.channel_plan([name])  # refuses, naming the channel
        return list(channels)
    sensors = sorted(probe.facility.sensors)
    known = channel_registry(probe.facility, servo=probe.facility.servo is not None)
    foreign = [n for n in measurements.names if n not in known]
    if foreign:
        raise ValueError(f"estimate: column(s) {foreign} of {measurements.source or 'the measurements'} are no "
                         f"channel of {probe.facility.name} (its sensors {sensors}: <sensor>_acc_x/y, "
                         "<sensor>_vel_x/y; Q1..Q4 and their _dot/_ddot; table_acc_x/y; actuator_force; ...); "
                         "rename the column, map it with read_measurements(channels={file column: channel}) or "
                         "pick the channels with channels=[...]")
    usable, unused = [], []
    for name in measurements.names:
        if input == FORCE_CHANNEL and name == FORCE_CHANNEL:
            continue  # the input, not a measurement
        try:
            probe.channel_plan([name])
            usable.append(name)
        except ValueError:
            unused.append(name)
    if unused:
        warnings.warn(f"estimate: channel(s) {unused} are not used: the filter does not predict them", stacklevel=3)
    if not usable:
        raise ValueError(f"estimate: none of the channels {list(measurements.names)} of "
                         f"{measurements.source or 'the measurements'} is one the filter predicts")
    return usable
