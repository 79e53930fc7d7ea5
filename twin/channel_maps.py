"""Channel maps: what a lab's stored signals are in the twin's terms, and their calibration.

A channel map is a TOML file (or the same as a dict, or a `ChannelMap`)::

    run = "exp_03"          # optional: the part of the file the test is in (a ControlDesk run, a
                            #   MATLAB variable, a TDMS group, an HDF5 group) when it has several

    [time.t_fast]           # a time signal of the file, by its lab name (optional table)
    unit = "ms"             # its unit after calibration (default: the file's, else s)
    gain = 1.0              # optional, the time in `unit` is gain * stored + offset;
    offset = 0.0            #   offset: the trigger offset of this time base [unit]

    [channels.ACC_RM_N_X]   # a signal of the file, by its lab name
    channel = "A_acc_x"     # the twin channel it is (`twin.channels`)
    unit = "g"              # the unit of gain * stored + offset (default: the file's own unit)
    gain = 0.102            # [unit per stored unit], default 1
    offset = -0.003         # [unit], default 0
    time = "t_fast"         # its time base: a [time] entry (or any time signal of the file, in
                            #   its own unit, else s), or "waveform" (the signal's own
                            #   wf_start_offset + k wf_increment, TDMS or HDF5 attributes)

A channel's time base, when it names none: the one [time] entry; else its waveform; else the
time signal the file gives it (ControlDesk's X, or the X its Raster or XIndex names); else the
file's own time signal (``t``/``time``, a CSV's time column). A time signal without a unit is
read as seconds (a note says so).

Signals on several time bases are aligned when those have one sampling rate (within 1e-6 of a
step) and start a whole number of samples apart (within 1e-3 of a step): each is shifted and all
are cut to the samples they share (a note says how many each lost); anything else (two rates, a
fraction of a sample apart) is refused with the reason: nothing is interpolated. Refused with a
`MeasurementError` naming the lab channel: a signal the file lacks, a unit unknown to
`twin.units` or of another dimension than the twin channel's (`twin.channels.dimension`), a time
base that does not match the signal (another length, no waveform, not increasing or evenly
spaced), a twin channel given twice, an unknown key.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from .channels import dimension as channel_dimension
from .errors import FacilityError, MeasurementError
from .files import read_toml
from .lab_files import clock_break, stamp_jitter
from .units import SI, UNITS, unit as lookup_unit

__all__ = ["WAVEFORM", "ChannelMap", "MappedChannel", "MappedSignals", "TimeBase", "apply_channel_map",
           "default_channel_map", "read_channel_map"]

WAVEFORM = "waveform"
"""The ``time`` of a channel sampled on its own waveform properties."""

_CHANNEL_KEYS = ("channel", "unit", "gain", "offset", "time")
_TIME_KEYS = ("unit", "gain", "offset")
# tolerances of alignment, in steps: rates that agree to rounding; starts a whole number of steps apart
_RATE_TOLERANCE = 1e-6
_OFFSET_TOLERANCE = 1e-3


@dataclass(frozen=True)
class MappedChannel:
    """A lab signal ``lab`` as the twin's ``channel``: the value in ``unit`` (None: the file's) is
    ``gain * stored + offset`` (``gain`` [unit per stored unit], ``offset`` [unit]); ``time``: its
    time base (a `ChannelMap.times` name or a time signal of the file, `WAVEFORM`, or None: the
    default)."""

    lab: str
    channel: str
    unit: str | None = None
    gain: float = 1.0
    offset: float = 0.0
    time: str | None = None

    def to_si(self, stored, file_unit: str | None = None, where: str = "channel map"):
        """``(gain * stored + offset)`` in ``unit`` (None: ``file_unit``, the file's) as SI values
        (an array like ``stored``) and their SI unit; a `MeasurementError` naming the lab channel
        for a missing or unknown unit or one of another dimension than the twin channel's. A
        stream (a followed file) calibrates each sample so."""
        unit = self.unit if self.unit is not None else file_unit
        if unit is None:
            raise MeasurementError(f"{where}: channel {self.lab!r} ({self.channel}): neither the map nor the file "
                                   "gives its unit; add unit = \"...\"")
        found = lookup_unit(unit)
        if found is None:
            raise MeasurementError(f"{where}: channel {self.lab!r} ({self.channel}): unknown unit {unit!r}; known "
                                   f"units are {sorted(UNITS)}")
        expected = channel_dimension(self.channel)
        if found.dimension != expected:
            raise MeasurementError(f"{where}: channel {self.lab!r} ({self.channel}) is in {unit!r} "
                                   f"({found.dimension}); the twin channel is a {expected} ({SI[expected]})")
        return (self.gain * np.asarray(stored, dtype=float) + self.offset) * found.factor, SI[found.dimension]


@dataclass(frozen=True)
class TimeBase:
    """A time signal ``lab`` of the file: the time in ``unit`` (None: the file's, else s) is
    ``gain * stored + offset``."""

    lab: str
    unit: str | None = None
    gain: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class ChannelMap:
    """A channel map: ``channels`` lab name -> `MappedChannel`, ``times`` name -> `TimeBase`,
    ``run`` (the run of a file with several), ``source`` (the file it came from)."""

    channels: Mapping[str, MappedChannel]
    times: Mapping[str, TimeBase] = field(default_factory=dict)
    run: str | None = None
    source: str = "channel map"

    @classmethod
    def from_dict(cls, data: Mapping, source: str = "channel map") -> "ChannelMap":
        """The map of a parsed TOML table (the file's layout, in the module's docstring)."""
        data = dict(data)
        unknown = sorted(set(data) - {"run", "time", "channels"})
        if unknown:
            raise MeasurementError(f"{source}: unknown key(s) {unknown}; a channel map has run, [time], [channels]")
        run = data.get("run")
        if run is not None and not isinstance(run, str):
            raise MeasurementError(f"{source}: run = {run!r}: expected the run's name (a string)")
        times = {name: TimeBase(name, **_fields(entry, _TIME_KEYS, f"{source}: [time.{name}]"))
                 for name, entry in _table(data, "time", source).items()}
        channels, targets = {}, {}
        for lab, entry in _table(data, "channels", source).items():
            where = f"{source}: [channels.{lab}]"
            values = _fields(entry, _CHANNEL_KEYS, where)
            if "channel" not in values:
                raise MeasurementError(f"{where}: no 'channel' (the twin channel this signal is)")
            target = values["channel"]
            if channel_dimension(target) is None or target in ("t", "time"):
                raise MeasurementError(f"{where}: channel = {target!r} is no channel of the twin (Q1..Q4, "
                                       "<sensor>_acc_x, actuator_force, ...: twin.channels)")
            if target in targets:
                raise MeasurementError(f"{where}: channel {target!r} is also [channels.{targets[target]}]'s")
            targets[target] = lab
            channels[lab] = MappedChannel(lab, **values)
        if not channels:
            raise MeasurementError(f"{source}: no [channels.<lab name>] tables")
        return cls(channels, times, run, source)


def read_channel_map(path) -> ChannelMap:
    """The `ChannelMap` of a TOML file; a `MeasurementError` naming the file and field."""
    try:
        data = read_toml(path, "channel map")
    except FacilityError as err:
        raise MeasurementError(str(err)) from None
    return ChannelMap.from_dict(data, str(path))


def _table(data, key, source) -> dict:
    table = data.get(key, {})
    if not isinstance(table, dict) or not all(isinstance(v, dict) for v in table.values()):
        raise MeasurementError(f"{source}: [{key}] must hold one table per lab signal ([{key}.<lab name>])")
    return table


def _fields(entry, keys, where) -> dict:
    unknown = sorted(set(entry) - set(keys))
    if unknown:
        raise MeasurementError(f"{where}: unknown key(s) {unknown}; the keys are {list(keys)}")
    out = {}
    for key, value in entry.items():
        if key in ("gain", "offset"):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise MeasurementError(f"{where}: {key} = {value!r}: expected a finite number")
            if key == "gain" and value == 0:
                raise MeasurementError(f"{where}: gain = 0 would make every sample the offset")
            out[key] = float(value)
        elif not isinstance(value, str) or not value.strip():
            raise MeasurementError(f"{where}: {key} = {value!r}: expected a name (a string)")
        else:
            out[key] = value.strip()
    return out


def default_channel_map(recording) -> ChannelMap:
    """The map of a file whose signals are named (or, as in `twin.Result.to_hdf5`'s
    ``channels/Q4``, end in a name) as the twin's channels, each in the unit the file states."""
    candidates = {}
    for s in recording.signals:
        last = s.name.replace(".", "/").rsplit("/", 1)[-1]
        if s.unit is not None and channel_dimension(last) is not None and last not in ("t", "time"):
            candidates.setdefault(last, []).append(s.name)
    channels = {labs[0]: MappedChannel(labs[0], name) for name, labs in candidates.items() if len(labs) == 1}
    if not channels:
        raise MeasurementError(f"{recording.source}: no signal is named as a twin channel with its unit; its "
                               f"signals are {[s.name for s in recording.signals]}: give a channel map (map=...)")
    return ChannelMap(channels, source="the file's own names")


@dataclass(frozen=True, eq=False)
class MappedSignals:
    """What a map makes of a recording: ``t`` (n,) [s], ``channels`` twin channel -> (n,) SI
    values, ``units`` their SI units, ``notes`` on what was assumed or aligned."""

    t: np.ndarray
    channels: dict
    units: dict
    notes: tuple


def apply_channel_map(recording, channel_map: ChannelMap) -> MappedSignals:
    """The twin's channels of a `twin.lab_files.Recording` through ``channel_map``, in SI, on one
    time grid (the module's docstring: alignment and refusals)."""
    where = f"{recording.source} through {channel_map.source}"
    notes, values, units, bases, users = [], {}, {}, {}, {}
    for lab, mapped in channel_map.channels.items():
        try:
            signal = recording.find(lab, f"channel {lab!r} ({mapped.channel})")
        except MeasurementError as err:  # the file or the map may be the wrong one: name both
            raise MeasurementError(f"{err} ([channels.{lab}] of {channel_map.source})") from None
        values[mapped.channel], units[mapped.channel] = mapped.to_si(signal.values, signal.unit, where)
        key, t = _time_base(recording, channel_map, signal, mapped, where, notes, bases)
        if t.size != signal.values.size:
            raise MeasurementError(f"{where}: channel {lab!r} ({mapped.channel}) has {signal.values.size} samples, "
                                   f"its time base "
                                   f"{key!r} {t.size}: the time base does not match the channel")
        bases.setdefault(key, t)
        users.setdefault(key, []).append(lab)
        values[mapped.channel] = (key, values[mapped.channel])
    t, cuts = _aligned(bases, users, where)
    channels = {}
    for name, (key, v) in values.items():
        first = cuts[key]
        channels[name] = v[first:first + t.size]
    notes += [f"time base {key!r} starts {first} sample(s) earlier than the common grid: cut" for key, first in
              cuts.items() if first]
    return MappedSignals(t, channels, units, tuple(dict.fromkeys(notes)))


def _time_base(recording, channel_map, signal, mapped, where, notes, bases):
    """(key, times [s]) of the channel's time base."""
    time = mapped.time
    if time is None:
        if len(channel_map.times) == 1:
            time = next(iter(channel_map.times))
        elif signal.waveform is not None:
            time = WAVEFORM
        else:
            time = signal.time or recording.default_time
            if time is None:
                raise MeasurementError(f"{where}: channel {mapped.lab!r} ({mapped.channel}): no time base (the file "
                                       "names none for it); give it one: time = \"<a [time] entry>\" or \"waveform\"")
    if time == WAVEFORM:
        wave = signal.waveform
        if wave is None:
            raise MeasurementError(f"{where}: channel {mapped.lab!r} ({mapped.channel}): time = 'waveform', but the "
                                   "signal has no waveform properties (wf_increment): the time base does not match")
        key = f"{mapped.lab} (waveform)"
        if key in bases:
            return key, bases[key]
        factor = _time_factor(wave.unit, f"{where}: channel {mapped.lab!r}'s waveform (wf_xunit_string)")
        t = (wave.start + wave.increment * np.arange(signal.values.size)) * factor
        return key, _even(t, key, where, notes)
    if time in bases:
        return time, bases[time]
    base = channel_map.times.get(time, TimeBase(time))
    try:
        stored = recording.find(base.lab, f"time base {base.lab!r}")
    except MeasurementError as err:
        raise MeasurementError(f"{where}: channel {mapped.lab!r} ({mapped.channel}): {err}") from None
    unit = base.unit if base.unit is not None else stored.unit
    if unit is None:
        notes.append(f"time {base.lab!r}: no unit stated, read as s")
        unit = "s"
    factor = _time_factor(unit, f"{where}: time base {time!r}")
    return time, _even((base.gain * stored.values + base.offset) * factor, time, where, notes)


def _time_factor(unit, where) -> float:
    found = lookup_unit(unit)
    if found is None or found.dimension != "time":
        raise MeasurementError(f"{where}: unit {unit!r} is no unit of time (s, ms)")
    return found.factor


def _even(t, key, where, notes):
    """A time base ``t`` [s], checked: finite, increasing and even, its stamps kept as the file
    has them. A host stamps evenly clocked samples with a jitter (0.15 % of a step on the LNEC
    ST1D's dSPACE recordings): the stamps may depart from the even grid of their mean step by
    `twin.lab_files.CLOCK_JITTER` of a step, said in ``notes`` when they do by more than round-off
    (what needs an even grid takes that one); further is refused (`twin.lab_files.clock_break`: a
    dropped or doubled sample, a clock that changes its rate)."""
    if t.size < 2:
        raise MeasurementError(f"{where}: time base {key!r} has {t.size} sample(s): need >= 2")
    why = clock_break(t)
    if why:
        raise MeasurementError(f"{where}: time base {key!r} is not evenly spaced: {why}")
    dt, jitter = stamp_jitter(t)
    if jitter > 1e-9 * dt:
        notes.append(f"time base {key!r}: its stamps depart from an even grid of {dt:.9g} s by up to "
                     f"{jitter:.3g} s ({jitter / dt:.2%} of a step)")
    return t


def _aligned(bases, users, where):
    """The common grid of ``bases`` (key -> times) and each one's first sample on it; ``users``:
    key -> the lab channels on it (named in a refusal)."""
    keys = list(bases)
    steps = {key: (t[-1] - t[0]) / (t.size - 1) for key, t in bases.items()}
    dt = steps[keys[0]]

    def named(key):
        return f"{key!r} (of {', '.join(map(repr, users[key]))})"

    for key in keys[1:]:
        if abs(steps[key] - dt) > _RATE_TOLERANCE * dt:
            raise MeasurementError(f"{where}: time bases {named(keys[0])} at {1 / dt:.6g} Hz and {named(key)} at "
                                   f"{1 / steps[key]:.6g} Hz have different rates: resample to one rate (nothing is "
                                   "interpolated)")
    latest = max(keys, key=lambda key: bases[key][0])
    start = bases[latest][0]
    end = min(t[-1] for t in bases.values())
    cuts = {}
    for key, t in bases.items():
        shift = (start - t[0]) / dt
        if abs(shift - round(shift)) > _OFFSET_TOLERANCE:
            raise MeasurementError(f"{where}: time base {named(key)} starts {start - t[0]:.9g} s ({shift:.4f} "
                                   f"samples) before {named(latest)}: not a whole number of samples (nothing is "
                                   "interpolated)")
        cuts[key] = int(round(shift))
    count = int(round((end - start) / dt)) + 1
    if count < 2:
        raise MeasurementError(f"{where}: the time bases {', '.join(map(named, keys))} share no samples")
    return bases[latest][:count], cuts
