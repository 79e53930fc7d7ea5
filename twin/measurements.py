"""Measurements: what the real facility's sensors recorded, read into the twin's channels.

A CSV whose header names the twin's channels as its own ``response.csv`` does
(``t [s], A_acc_x [m/s^2], Q4 [m], ...``), or any header with a mapping from the file's
column names to the twin's channels; units are converted to SI on reading (``mm``, ``cm``,
``g``, ``cm/s^2``, ``mm/s``, ``kN``, ``deg`` ...: `twin.units`) or refused with the column named. Gaps (NaN,
empty fields) stay NaN (the estimator skips them, nothing is interpolated); uneven sampling
is refused with the row named. A lab's own files (TDMS, HDF5, MATLAB .mat, dSPACE ControlDesk, a CSV
with the lab's names and volts) are read through a channel map (``map=``: `twin.lab_files`,
`twin.channel_maps`).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, NamedTuple

import numpy as np

from .channels import dimension as channel_dimension
from .errors import MeasurementError
from .files import write_atomic
from .lab_files import LAB_SUFFIXES
from .records.readers import MAX_GROUND_ACCELERATION
from .units import SI, UNITS, unit as lookup_unit

MEASURABLE = {"acceleration": MAX_GROUND_ACCELERATION, "length": 10.0, "velocity": 10.0, "angle": math.pi,
              "angular velocity": 100.0, "angular acceleration": 1e4, "force": 1e9, "moment": 1e10,
              "pressure": 1e9}
"""The largest magnitude of a measured channel, by dimension [SI]: an acceleration of 50 g (as a
record's, `twin.records.MAX_GROUND_ACCELERATION`), 10 m, 10 m/s, half a turn, a GN (ten times the
largest tables' stroke, speed and force: E-Defense's +-1 m, 2 m/s, 1200 t at 1 g); beyond it a
value is a unit slip or corrupt (1e308 m/s^2 overflowed the filter's covariance)."""

CSV_STEP_TOLERANCE = 1e-3
"""How far a CSV's time step may depart from its median [-, of a step]: far above the rounding of
a file printed to 10 digits, far below a dropped or doubled sample (a lab file's stamps:
`twin.lab_files.CLOCK_JITTER`)."""

__all__ = ["MEASURABLE", "Column", "Measurements", "MeasurementError", "RowError", "UNITS", "channel_dimension",
           "header_columns", "name_unit", "parse_row", "read_measurements", "split_header"]


_HEADER = re.compile(r"^\s*(?P<name>[^\[\]]*?)\s*(\[(?P<unit>[^\]]*)\])?\s*$")


@dataclass(frozen=True, eq=False)
class Measurements:
    """Sampled channels of a facility, in SI units.

    t : (n,) [s], evenly spaced; channels : name -> (n,) values (NaN where a sample is missing);
    units : name -> SI unit; source : where they came from.
    """

    t: np.ndarray
    channels: Mapping[str, np.ndarray]
    units: Mapping[str, str]
    source: str = ""
    notes: tuple = field(default=())

    def __post_init__(self):
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or t.size < 2:
            raise MeasurementError(f"measurements: need >= 2 times, got shape {t.shape}")
        for name, values in self.channels.items():
            if np.shape(values) != t.shape:
                raise MeasurementError(f"measurements: column {name!r} has {np.size(values)} values for {t.size} times")
        channels = {k: np.asarray(v, dtype=float) for k, v in self.channels.items()}
        for name, values in channels.items():
            largest = MEASURABLE.get(channel_dimension(name))
            beyond = np.flatnonzero(np.abs(values) > largest) if largest is not None else ()
            if len(beyond):
                k = int(beyond[0])
                raise MeasurementError(f"{self.source or 'measurements'}: channel {name!r}, sample {k} (t = "
                                       f"{float(t[k])!r} s): {float(values[k])!r} {SI[channel_dimension(name)]} lies "
                                       f"outside the accepted range +-{largest:.4g} (no table's sensor reads that "
                                       "much: a unit slip?)")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "channels", channels)

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    @property
    def names(self) -> tuple:
        return tuple(self.channels)

    def to_csv(self, path) -> Path:
        """Write as the twin's own CSV (``t [s]``, then ``name [unit]``; NaN for a gap)."""
        def write(f):
            names = list(self.channels)
            f.write(",".join(["t [s]"] + [f"{n} [{self.units[n]}]" for n in names]) + "\n")
            np.savetxt(f, np.column_stack([self.t] + [self.channels[n] for n in names]), delimiter=",", fmt="%.10g")
        return write_atomic(path, write)

    def command(self, channel: str = "reference_stroke") -> tuple:
        """``(t [s], stroke [m])`` of the command channel ``channel``, for
        ``twin.simulate(facility, command=...)``: a MeasurementError names the source and the column
        when it is missing or has a gap (a command is followed at every sample, none is invented)."""
        if channel not in self.channels:
            raise MeasurementError(f"{self.source or 'measurements'}: no column {channel!r} (the command, the "
                                   f"reference stroke as the controller received it); columns are {list(self.channels)}")
        stroke = self.channels[channel]
        gaps = np.flatnonzero(~np.isfinite(stroke))
        if gaps.size:
            k = int(gaps[0]) + 1
            raise MeasurementError(f"{self.source or 'measurements'}: row {k} (line {k + 1}), column {channel!r}: "
                                   f"a gap in the command ({gaps.size} in all); a command needs every sample")
        return self.t, stroke

    def select(self, names) -> "Measurements":
        """Only the channels ``names``."""
        missing = [n for n in names if n not in self.channels]
        if missing:
            raise MeasurementError(f"measurements: no channel(s) {missing}; have {list(self.channels)}")
        return Measurements(self.t, {n: self.channels[n] for n in names}, {n: self.units[n] for n in names},
                            self.source, self.notes)

    def with_noise(self, relative_noise: float, seed=None) -> "Measurements":
        """The same channels plus Gaussian noise of standard deviation ``relative_noise`` [-] x each
        channel's RMS (gaps skipped in it, kept as gaps), drawn channel by channel in order."""
        rng = np.random.default_rng(seed)
        out = {}
        for name, v in self.channels.items():
            rms = float(np.sqrt(np.nanmean(v ** 2)))
            out[name] = v + relative_noise * rms * rng.standard_normal(v.size)
        return Measurements(self.t, out, self.units, self.source, self.notes)

    @classmethod
    def from_result(cls, result, names, *, relative_noise: float = 0.0, seed=None, t_end: float | None = None):
        """The channels ``names`` of a `twin.Result` (a synthetic campaign), with Gaussian noise of
        standard deviation ``relative_noise`` x the channel's RMS (`with_noise`), up to ``t_end`` [s]."""
        channels = result.channels()
        keep = slice(None) if t_end is None else result.t <= t_end + 1e-9
        out, units = {}, {}
        for name in names:
            if name not in channels:
                raise MeasurementError(f"from_result: no channel {name!r}")
            v, unit = channels[name]
            out[name] = v[keep]
            units[name] = unit
        clean = cls(result.t[keep], out, units, source=f"twin run {result.facility.name}, {result.record_name}")
        return clean.with_noise(relative_noise, seed)


# Cells read as a gap (NaN): the estimator skips them; anything else that is not a number is an error.
_GAPS = ("", "nan", "NaN", "NA")


class Column(NamedTuple):
    """A column of a measurement header: its ``index`` in a row, the file's ``name``, the twin's
    ``channel`` (``"t"`` for the time), its SI unit ``si_unit`` and the ``factor`` [SI unit per
    file unit] that converts a value to it."""

    index: int
    name: str
    channel: str
    si_unit: str
    factor: float


class RowError(MeasurementError):
    """A data row that is not a sample: ``reason`` "width" (a number of values other than the
    header's) or "text" (a cell that is not a finite number); the message says which cell."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason

    def at(self, where: str) -> str:
        """The message after ``where`` (e.g. "m.csv: row 3 (line 4)")."""
        return f"{where} {self}" if self.reason == "width" else f"{where}, {self}"


def split_header(line: str) -> tuple:
    """A header line's delimiter (its first of ``,``, tab, ``;``, else None: whitespace) and its
    cells, trailing empty ones (a spreadsheet's empty columns) dropped."""
    delimiter = next((d for d in (",", "\t", ";") if d in line), None)
    header = [_cell(h) for h in line.strip().split(delimiter)]
    while len(header) > 1 and not header[-1]:
        header.pop()
    return delimiter, header


def parse_row(line: str, delimiter, header) -> list:
    """A data line's values (float, NaN for a gap) under ``header`` (its cells), empty cells past
    its width (trailing delimiters) dropped; a `RowError` for the wrong width or a cell that is not
    a finite number."""
    width = len(header)
    cells = [_cell(c) for c in line.rstrip("\r\n").split(delimiter)]
    if len(cells) > width and not any(cells[width:]):
        cells = cells[:width]  # trailing delimiters
    if len(cells) != width:
        raise RowError("width", f"has {len(cells)} values, the header {width} columns")
    row = []
    for cell, column in zip(cells, header):
        if cell in _GAPS:
            row.append(math.nan)
            continue
        try:
            value = float(cell)
        except ValueError:
            raise RowError("text", f"column {column!r}: {cell!r} is not a number (a gap is an empty cell or "
                                   "'nan')") from None
        if not math.isfinite(value):
            raise RowError("text", f"column {column!r}: {cell!r} is not finite (a gap is an empty cell or 'nan')")
        row.append(value)
    return row


def _rows(f, delimiter, header, path, first_line) -> tuple:
    """``(rows, lines)``: the data rows below the header (`parse_row`) and the file's line number
    of each (blank and comment lines skipped; the first line below the header is ``first_line``);
    a MeasurementError names the row, its line and the column of a cell that is not a finite
    number, or a row of the wrong width."""
    rows, lines = [], []
    for number, line in enumerate(f, start=first_line):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        try:
            rows.append(parse_row(line, delimiter, header))
        except RowError as err:
            raise MeasurementError(err.at(f"{path}: row {len(rows) + 1} (line {number})")) from None
        lines.append(number)
    return rows, lines


def _cell(text: str) -> str:
    """A cell without its blanks and a spreadsheet's enclosing double quotes."""
    text = text.strip()
    return text[1:-1].strip() if len(text) >= 2 and text[0] == text[-1] == '"' else text


def _table(f, path):
    """The header's cells, the data rows (n x columns) of an open CSV (`split_header`) and each
    row's line number in the file (n,)."""
    header_line, number = f.readline(), 1
    while header_line and not header_line.strip():
        header_line, number = f.readline(), number + 1
    if not header_line.strip():
        raise MeasurementError(f"{path}: empty file (expected a header row)")
    delimiter, header = split_header(header_line)
    rows, lines = _rows(f, delimiter, header, path, number + 1)
    return header, np.array(rows, dtype=float).reshape(-1, len(header)), np.array(lines, dtype=int)


def name_unit(cell: str) -> tuple:
    """(name, unit or None) of a header cell ``'name [unit]'``."""
    match = _HEADER.match(cell)
    return (match.group("name"), match.group("unit")) if match else (cell, None)


def header_columns(header, source, channels=None, units: Mapping[str, str] | None = None) -> list:
    """The `Column` of each kept cell of a measurement ``header`` (its cells), the time first.

    ``channels``, ``units``: as `read_measurements`. Raises `MeasurementError` naming ``source``
    and the column: one without a name or a unit, an unknown unit, a unit of the wrong dimension
    for its channel, no time column or two, a channel given twice, a column ``channels`` asks
    for that is not there.
    """
    units = dict(units or {})
    parsed = []
    for k, h in enumerate(header, start=1):
        name, unit = name_unit(h)
        if not name:
            raise MeasurementError(f"{source}: column {k} ({h!r}) has no name")
        parsed.append((name, unit))
    names = [n for n, _ in parsed]
    times = [i for i, n in enumerate(names) if n.lower() in ("t", "time")]
    if not times:
        raise MeasurementError(f"{source}: no time column (a header 't [s]', 't' or 'time'); columns are {names}")
    if len(times) > 1:
        raise MeasurementError(f"{source}: columns {[names[i] for i in times]} are both time; keep one")
    time_index = times[0]
    mapping = _mapping(channels, names, time_index, source)
    columns, seen = [], set()
    for i, (name, unit) in enumerate(parsed):
        if i != time_index and name not in mapping:
            continue
        unit = units.get(name, unit)
        if unit is None:
            raise MeasurementError(f"{source}: column {name!r} gives no unit (write it as '{name} [unit]' or pass "
                                   f"units={{{name!r}: ...}})")
        found = lookup_unit(unit)
        if found is None:
            raise MeasurementError(f"{source}: column {name!r}: unknown unit {unit.strip()!r}; known units are "
                                   f"{sorted(UNITS)}")
        dimension, factor = found
        target = "t" if i == time_index else mapping[name]
        expected = channel_dimension(target)
        if expected is not None and expected != dimension:
            raise MeasurementError(f"{source}: column {name!r} ({target}) is in {unit!r} ({dimension}); the channel "
                                   f"is a {expected} ({SI[expected]})")
        if target in seen:
            raise MeasurementError(f"{source}: column {name!r}: channel {target!r} given twice")
        seen.add(target)
        columns.append(Column(i, name, target, SI[dimension], factor))
    return sorted(columns, key=lambda c: c.index != time_index)


def read_measurements(path, channels=None, units: Mapping[str, str] | None = None, *, map=None) -> Measurements:
    """Read a measurement file: the twin's CSV, or a lab's TDMS, HDF5, MATLAB .mat (v5, v7.3,
    dSPACE ControlDesk) or CSV through a channel map.

    Parameters
    ----------
    path : a CSV with a header row, one column time (``t [s]``, ``t``, ``time``, any time unit);
        or a ``.tdms``, ``.h5``/``.hdf5``, ``.mat`` file (the layouts of `twin.lab_files`).
    channels : None, a list of column names to keep, or a mapping file column -> twin channel
        (only the mapped columns are kept); the CSV without a map only.
    units : mapping file column -> unit, for columns whose header gives none (or to override it);
        the CSV without a map only.
    map : a channel map (`twin.channel_maps`): its TOML file, a dict of the same, or a
        `twin.channel_maps.ChannelMap`: per lab channel the twin channel, unit, gain, offset and
        time base. None: a lab file's signals named as twin channels, in their own units.

    Returns
    -------
    Measurements
        In SI units. Raises `MeasurementError` naming the file and the column (unknown unit, a
        unit of the wrong dimension for the channel, a column without a unit or a name, one
        that is all gaps, two time columns) or the row (a cell that is not a finite number, a
        row of the wrong width, uneven or non-increasing sampling, a missing time). A BOM, CRLF
        line ends, quoted cells and trailing delimiters read as the clean file.
    """
    if map is not None or Path(path).suffix.lower() in LAB_SUFFIXES:
        if channels is not None or units is not None:
            raise MeasurementError(f"{path}: channels= and units= are the twin CSV's; with a lab file or a map the "
                                   "map says which signal is which channel and its unit")
        return _read_mapped(Path(path), map)
    path = Path(path)
    header, data, lines = _read_table(path)
    time, *columns = header_columns(header, path, channels, units)
    if data.size == 0:
        raise MeasurementError(f"{path}: no data rows")
    out, out_units = {}, {}
    for column in columns:
        with np.errstate(over="ignore"):  # a value past a double is refused as out of range (Measurements)
            values = data[:, column.index] * column.factor
        if not np.any(np.isfinite(values)):
            raise MeasurementError(f"{path}: column {column.name!r} has no values (every cell a gap)")
        out[column.channel] = values
        out_units[column.channel] = column.si_unit
    t = data[:, time.index] * time.factor
    _check_times(t, path, lines)
    return Measurements(t, out, out_units, source=str(path))


def _read_table(path):
    """The header cells and data rows of the CSV at ``path`` (`_table`), read errors named (as
    `read_measurements` reads the twin's CSV)."""
    try:
        with open(path, encoding="utf-8-sig") as f:
            return _table(f, path)
    except OSError as err:
        raise MeasurementError(f"{path}: cannot read the measurement file ({err.strerror})") from None
    except UnicodeDecodeError as err:
        raise MeasurementError(f"{path}: not a UTF-8 text file (byte {err.start}), so not a measurement CSV") from None


def _read_mapped(path, map) -> Measurements:
    """A lab file (or a CSV) through a channel map (`twin.channel_maps`)."""
    from .channel_maps import ChannelMap, apply_channel_map, default_channel_map, read_channel_map
    from .lab_files import csv_recording, read_lab_file

    if map is None or isinstance(map, ChannelMap):
        channel_map = map
    elif isinstance(map, Mapping):
        channel_map = ChannelMap.from_dict(map)
    else:
        channel_map = read_channel_map(map)
    if path.suffix.lower() in LAB_SUFFIXES:
        recording = read_lab_file(path, run=None if channel_map is None else channel_map.run)
    else:
        header, data, _ = _read_table(path)
        if data.size == 0:
            raise MeasurementError(f"{path}: no data rows")
        recording = csv_recording(path, [name_unit(h) for h in header], data)
    channel_map = channel_map or default_channel_map(recording)
    mapped = apply_channel_map(recording, channel_map)
    for lab, entry in channel_map.channels.items():
        if not np.any(np.isfinite(mapped.channels[entry.channel])):
            raise MeasurementError(f"{path}: channel {lab!r} ({entry.channel}) has no values (every sample a gap)")
    return Measurements(mapped.t, mapped.channels, mapped.units, source=str(path), notes=mapped.notes)


def _mapping(channels, names, time_index, path) -> dict:
    others = [n for i, n in enumerate(names) if i != time_index]
    if channels is None:
        return {n: n for n in others}
    if isinstance(channels, Mapping):
        mapping = dict(channels)
    else:
        mapping = {n: n for n in channels}
    missing = [n for n in mapping if n not in others]
    if missing:
        raise MeasurementError(f"{path}: no column(s) {missing}; columns are {others}")
    return mapping


def _check_times(t, path, lines):
    """Finite, increasing and evenly spaced (each step within `CSV_STEP_TOLERANCE` of the median
    step); the row is named (1 = the first data row) with its line in the file (``lines``)."""
    def row(k):
        return f"row {k + 1} (line {int(lines[k])})"

    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise MeasurementError(f"{path}: {row(bad[0])}: time is missing")
    if t.size < 2:
        raise MeasurementError(f"{path}: need >= 2 rows, got {t.size}")
    steps = np.diff(t)
    if not np.all(steps > 0):
        k = int(np.flatnonzero(~(steps > 0))[0] + 1)
        raise MeasurementError(f"{path}: {row(k)}: t = {float(t[k])!r} s does not follow "
                               f"{float(t[k - 1])!r} s; times must increase")
    # the median step: the step of most rows (the odd one out is the row named)
    dt = float(np.median(steps))
    uneven = np.flatnonzero(np.abs(steps - dt) > CSV_STEP_TOLERANCE * dt)
    if uneven.size:
        k = int(uneven[0] + 1)
        raise MeasurementError(f"{path}: uneven sampling at {row(k)}: t = {float(t[k])!r} s "
                               f"after {float(t[k - 1])!r} s, a step of {float(t[k] - t[k - 1]):.6g} s against "
                               f"{dt:.6g} s; resample the file on an even grid")
