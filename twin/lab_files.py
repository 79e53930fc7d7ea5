"""Lab files: the signals a data-acquisition system stored, as it stored them (before a channel
map says what they are, `twin.channel_maps`).

Layouts read (each signal a 1-D array of numbers; `read_lab_file` picks the reader by the file's
first bytes, then its suffix):

- **TDMS** (LabVIEW, npTDMS): every channel of every group, known as ``group/channel`` and as
  ``channel`` (a name two groups share is ambiguous there: name the group); its unit the ``unit_string``
  property; a waveform's own time base ``wf_start_offset + k wf_increment`` (in
  ``wf_xunit_string``, default s) where it has ``wf_increment``.
- **HDF5** (h5py): every 1-D numeric dataset, known by its path (``run1/ACC_RM_N_X``, no
  leading ``/``) and by its last name (where unique); every field of a 1-D compound dataset (a
  table) as ``dataset/field`` and ``field``. The unit is the attribute
  ``unit``, ``units`` or ``unit_string``; the waveform attributes as TDMS's (npTDMS's
  ``as_hdf`` writes a TDMS file so), or a step or rate on it, its group or the root.
- **MATLAB .mat**, v5 (``scipy.io.loadmat``) and v7.3 (an HDF5 file in MATLAB's layout:
  ``MATLAB_class`` attributes, arrays transposed, struct arrays and cells as object references
  into ``#refs#``; read with h5py): every numeric vector variable, and every vector field of a
  struct, known as ``struct.field`` (nested: ``a.b.c``) and, where unique, the last name.
- **dSPACE ControlDesk** recordings (.mat v5 or v7.3): a struct per run with ``X`` (the time
  base(s): ``Name``, ``Unit``, ``Data``) and ``Y`` (the signals: ``Name``, ``Path``, ``Unit``,
  ``Data``, optionally ``Raster`` or ``XIndex`` naming their ``X``). A signal is known by its
  ``Name`` where that is unique in the run, else (``In1`` repeated) by the last part of its
  ``Path`` (the one before, when the Path ends in the Name), and always by its ``Path`` and by
  ``Path/Name``.
- **CSV**: the twin's measurement CSV (`twin.measurements`), each column by its header's name,
  its unit the header's ``[unit]``.

A file's own time is, when the map names none: a waveform's properties (TDMS's
``wf_increment``, or, on a signal, its group or the file, a step ``dt`` [s] or a rate ``fs``
[Hz]: `STEP_NAMES`, `RATE_NAMES`, with a start `START_NAMES`; in a .mat a scalar variable or
struct field of those names); ControlDesk's ``X``; a signal called ``t`` or ``time`` in any case
(the CSV's time column).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import MeasurementError

__all__ = ["CLOCK_JITTER", "LAB_SUFFIXES", "RATE_NAMES", "START_NAMES", "STEP_NAMES", "TIME_NAMES", "Recording",
           "Signal", "Waveform", "clock_break", "csv_recording", "read_lab_file", "stamp_jitter"]

# suffixes read as a lab file (anything else: the twin's CSV reader, unless a map is given)
LAB_SUFFIXES = (".tdms", ".h5", ".hdf5", ".hdf", ".mat")
TIME_NAMES = ("t", "time")  # a time signal's name, in any case
# a file's sampling stated as a number (attribute, property or scalar variable) where no time signal is
STEP_NAMES = ("dt", "increment", "sample_interval", "sampling_interval", "StepSize", "Ts")  # [s]
RATE_NAMES = ("fs", "sampling_rate", "sample_rate", "sampling_frequency")  # [Hz]
START_NAMES = ("t0", "start_offset", "time_offset")  # [s]
CLOCK_JITTER = 0.01
"""How far the stamps of a lab file's time base may depart from the even grid of their mean step
[-, of a step]: above a data-acquisition host's jitter in stamping evenly clocked samples (0.15 %
on the LNEC ST1D's dSPACE recordings), far below a dropped or doubled sample or a clock that
changes its rate (`stamp_jitter`)."""
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
_UNIT_ATTRIBUTES = ("unit", "units", "unit_string")


@dataclass(frozen=True)
class Waveform:
    """A signal's own time base: sample k at ``start + k * increment`` in ``unit``."""

    start: float
    increment: float
    unit: str = "s"


@dataclass(frozen=True, eq=False)
class Signal:
    """A stored signal: ``name`` (how a map names it first), ``values`` (n,) as stored, the
    file's ``unit`` (None: it states none), other ``aliases`` that name it, its ``waveform``
    (None: sampled on a time signal), and ``time``, the name of the file's time signal it is
    sampled on when the file says (ControlDesk's raster), else None."""

    name: str
    values: np.ndarray = field(repr=False)
    unit: str | None = None
    aliases: tuple = ()
    waveform: Waveform | None = None
    time: str | None = None


@dataclass(frozen=True, eq=False)
class Recording:
    """The signals of a lab file (``layout``: which of the module's layouts), ``default_time``:
    the name of its own time signal (None: none, or waveforms)."""

    source: str
    layout: str
    signals: tuple
    default_time: str | None = None

    def find(self, name: str, what: str | None = None) -> Signal:
        """The signal ``name`` (its name, else an alias); a `MeasurementError` naming it (as
        ``what`` says, default "signal 'name'") and what the file has, or the signals it could be."""
        what = what or f"signal {name!r}"
        exact = [s for s in self.signals if s.name == name]
        found = exact or [s for s in self.signals if name in s.aliases]
        if len(found) == 1:
            return found[0]
        if found:
            raise MeasurementError(f"{self.source}: {what} is ambiguous in this {self.layout} file: it is "
                                   f"{[s.name for s in found]}; name one of those or the map's run (the part of the "
                                   "file the test is in)")
        have = [s.name for s in self.signals]
        raise MeasurementError(f"{self.source}: {what}: the {self.layout} file has no such signal; it "
                               f"has {have}")


def stamp_jitter(t) -> tuple:
    """``(dt, departure)`` of increasing times ``t`` (n,) [s]: their mean step and how far they
    depart from its even grid ``t[0] + k dt`` (the largest, [s])."""
    t = np.asarray(t, dtype=float)
    dt = (t[-1] - t[0]) / (t.size - 1)
    return float(dt), float(np.abs(t - (t[0] + dt * np.arange(t.size))).max())


def clock_break(t) -> str | None:
    """Why the times ``t`` (n >= 2,) [s] are not an evenly clocked acquisition's, naming the first
    sample that breaks it, or None: a time that is not finite or does not follow the one before, a
    step more than twice `CLOCK_JITTER` off the median step (two stamps, each off by the jitter;
    the odd one out is the one named), or a stamp more than `CLOCK_JITTER` of a step off the even
    grid of the mean step (a clock that changes its rate)."""
    t = np.asarray(t, dtype=float)
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        return f"sample {bad[0]} is not a finite time ({float(t[bad[0]])!r})"
    steps = np.diff(t)
    back = np.flatnonzero(~(steps > 0))
    if back.size:
        k = int(back[0]) + 1
        return f"sample {k} at {float(t[k])!r} s does not follow {float(t[k - 1])!r} s"
    typical = float(np.median(steps))
    odd = np.flatnonzero(np.abs(steps - typical) > 2 * CLOCK_JITTER * typical)
    if odd.size:
        k = int(odd[0]) + 1
        return (f"sample {k} at {float(t[k])!r} s follows {float(t[k - 1])!r} s by {float(steps[k - 1]):.6g} s against "
                f"a median step of {typical:.6g} s (at most {2 * CLOCK_JITTER:.0%} off)")
    dt, jitter = stamp_jitter(t)
    if jitter > CLOCK_JITTER * dt:
        k = int(np.argmax(np.abs(t - (t[0] + dt * np.arange(t.size)))))
        return (f"sample {k} at {float(t[k])!r} s is {jitter:.3g} s off the even grid of its mean step {dt:.6g} s (at "
                f"most {CLOCK_JITTER:.0%} of a step)")
    return None


def read_lab_file(path, run: str | None = None) -> Recording:
    """The `Recording` of a TDMS, HDF5 or MATLAB file; ``run``: the part of the file one test is
    in, when it holds several (a ControlDesk struct or MATLAB variable, a TDMS group, an HDF5
    group path), its signals then named within it."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            head = f.read(1024)
    except OSError as err:
        raise MeasurementError(f"{path}: cannot read the measurement file ({err.strerror})") from None
    hdf5 = _HDF5_SIGNATURE in (head[:8], head[512:520])  # a userblock (MATLAB's header) before it
    if head.startswith(b"TDSm"):
        return _in_run(_tdms(path), run)
    if head.startswith(b"MATLAB 7.3 MAT-file") or (hdf5 and path.suffix.lower() == ".mat"):
        return _matlab(path, _matlab_v73(path), "MATLAB v7.3", run)
    if head.startswith(b"MATLAB 5.0 MAT-file") or path.suffix.lower() == ".mat":
        return _matlab(path, _matlab_v5(path), "MATLAB v5", run)
    if hdf5:
        return _in_run(_hdf5(path), run)
    raise MeasurementError(f"{path}: not a TDMS, HDF5 or MATLAB file (its first bytes {head[:8]!r}); lab files "
                           f"read are {', '.join(LAB_SUFFIXES)} and CSV")


def csv_recording(source, columns, data) -> Recording:
    """The `Recording` of a CSV's ``columns`` ((name, unit or None) per column, as its header says)
    and ``data`` (n x columns)."""
    signals = tuple(Signal(name, data[:, i], unit) for i, (name, unit) in enumerate(columns))
    return Recording(str(source), "CSV", signals, _default_time_of(signals))


def _in_run(recording, run) -> Recording:
    """Only the signals of the group ``run`` (a TDMS group, an HDF5 group path), named within it."""
    if run is None:
        return recording
    prefix = run.strip("/") + "/"
    inside = [Signal(s.name[len(prefix):], s.values, s.unit, (), s.waveform, s.time) for s in recording.signals
              if s.name.startswith(prefix)]
    if not inside:
        groups = sorted({s.name.rpartition("/")[0] for s in recording.signals} - {""})
        raise MeasurementError(f"{recording.source}: no group {run!r} (the map's run); it has {groups}")
    signals = _with_short_names(inside, "/")
    return Recording(recording.source, recording.layout, signals, _default_time_of(signals))


def _with_short_names(signals, separator) -> tuple:
    """``signals`` with the last part of each name as an alias (one that several have names
    none of them: `Recording.find` says it is ambiguous)."""
    return tuple(Signal(s.name, s.values, s.unit, s.aliases + ((short,) if short != s.name else ()), s.waveform,
                        s.time)
                 for s in signals for short in (s.name.rsplit(separator, 1)[-1],))


def _numbers(values):
    """``values`` as a float vector, or None when it is not a vector of numbers."""
    values = np.asarray(values)
    if values.dtype.kind not in "fiub" or values.ndim > 2 or (values.ndim == 2 and min(values.shape) != 1):
        return None
    values = values.astype(float).ravel()
    return values if values.size >= 2 else None


def _waveform(*levels) -> Waveform | None:
    """The time base the first of ``levels`` (property or attribute mappings: a signal's, then
    its group's, then the file's) that states one says: NI's ``wf_increment`` [s] (with
    ``wf_start_offset``, ``wf_xunit_string``), else a step (`STEP_NAMES` [s]) or a rate
    (`RATE_NAMES` [Hz]) with a start (`START_NAMES` [s], default 0)."""
    for properties in levels:
        if "wf_increment" in properties:
            unit = properties.get("wf_xunit_string", "s")
            unit = unit.decode() if isinstance(unit, bytes) else str(unit)
            return Waveform(_scalar(properties.get("wf_start_offset", 0.0)), _scalar(properties["wf_increment"]),
                            unit or "s")
        start = next((_scalar(properties[k]) for k in START_NAMES if _is_number(properties.get(k))), 0.0)
        for k in STEP_NAMES:
            if _is_number(properties.get(k)) and _scalar(properties[k]) > 0:
                return Waveform(start, _scalar(properties[k]))
        for k in RATE_NAMES:
            if _is_number(properties.get(k)) and _scalar(properties[k]) > 0:
                return Waveform(start, 1.0 / _scalar(properties[k]))
    return None


def _is_number(value) -> bool:
    return value is not None and np.size(value) == 1 and np.asarray(value).dtype.kind in "fiu"


def _scalar(value) -> float:
    return float(np.asarray(value).ravel()[0])


def _unit(properties) -> str | None:
    for key in _UNIT_ATTRIBUTES:
        if key in properties:
            value = properties[key]
            value = value.decode() if isinstance(value, bytes) else str(np.asarray(value).ravel()[0]
                                                                         if np.ndim(value) else value)
            return value.strip() or None
    return None


# --------------------------------------------------------------------------- TDMS


def _tdms(path) -> Recording:
    from nptdms import TdmsFile  # lazy: only for TDMS files

    try:
        tdms = TdmsFile.read(path)
    except Exception as err:  # npTDMS raises plain ValueError/KeyError on a damaged file
        raise MeasurementError(f"{path}: not a readable TDMS file ({type(err).__name__}: {err})") from None
    signals = []
    for group in tdms.groups():
        for channel in group.channels():
            values = _numbers(channel[:])
            if values is None:
                continue
            props = channel.properties
            signals.append(Signal(f"{group.name}/{channel.name}", values, _unit(props),
                                  waveform=_waveform(props, group.properties, tdms.properties)))
    signals = _with_short_names(signals, "/")
    return Recording(str(path), "TDMS", signals, _default_time_of(signals))


def _default_time_of(signals) -> str | None:
    """The file's time signal: one whose name or alias is a time name."""
    names = [s.name for s in signals if any(n.lower() in TIME_NAMES for n in (s.name, *s.aliases))]
    return names[0] if len(names) == 1 else None


# --------------------------------------------------------------------------- HDF5


def _hdf5(path) -> Recording:
    import h5py  # lazy: only for HDF5 files

    signals = []

    def visit(name, node):
        if not isinstance(node, h5py.Dataset):
            return
        attrs = dict(node.attrs)
        levels, parent = [attrs], node.parent
        while True:
            levels.append(dict(parent.attrs))
            if parent.name == "/":
                break
            parent = parent.parent
        if node.dtype.names and node.ndim == 1:
            for field_name in node.dtype.names:
                values = _numbers(node[field_name])
                if values is not None:
                    signals.append(Signal(f"{name}/{field_name}", values, waveform=_waveform(*levels)))
            return
        vector = node.ndim == 1 or (node.ndim == 2 and min(node.shape) == 1)  # before reading it
        values = _numbers(node[()]) if vector else None
        if values is not None:
            signals.append(Signal(name, values, _unit(attrs), waveform=_waveform(*levels)))

    try:
        with h5py.File(path, "r") as f:
            f.visititems(visit)
    except OSError as err:
        raise MeasurementError(f"{path}: not a readable HDF5 file ({err})") from None
    signals = _with_short_names(signals, "/")
    return Recording(str(path), "HDF5", signals, _default_time_of(signals))


# --------------------------------------------------------------------------- MATLAB


def _matlab_v5(path) -> dict:
    import scipy.io  # lazy: only for .mat files

    try:
        variables = scipy.io.loadmat(path, simplify_cells=True)
    except Exception as err:  # scipy raises ValueError, TypeError, MatReadError on a file it cannot read
        raise MeasurementError(f"{path}: not a readable MATLAB v5 file ({type(err).__name__}: {err})") from None
    return {k: v for k, v in variables.items() if not k.startswith("__")}


def _matlab_v73(path) -> dict:
    """A MATLAB v7.3 file's variables as ``scipy.io.loadmat(..., simplify_cells=True)`` gives a
    v5 file's: numbers as arrays (squeezed), char as str, structs as dicts, struct arrays and
    cells as lists."""
    import h5py  # lazy: only for v7.3 files

    def decode(node, f):
        cls = _matlab_class(node)
        if isinstance(node, h5py.Group):
            fields = {k: v for k, v in node.items()}
            if cls == "struct" and fields and all(_references(v) and _matlab_class(v) != "cell"
                                                  for v in fields.values()):
                count = {v.size for v in fields.values()}
                if len(count) == 1:  # a struct array: element k's fields behind the k-th references
                    refs = {k: v[()].T.ravel() for k, v in fields.items()}
                    items = [{k: decode(f[r[i]], f) for k, r in refs.items()} for i in range(count.pop())]
                    return items[0] if len(items) == 1 else items
            return {k: decode(v, f) for k, v in fields.items()}
        if "MATLAB_empty" in node.attrs:
            return "" if cls == "char" else np.zeros(0)
        if cls == "char" or node.dtype.kind in "SUO":
            return _text(node[()]) if node.dtype.kind in "SUO" else "".join(map(chr, np.asarray(node[()]).T.ravel()))
        if _references(node):
            items = [decode(f[r], f) for r in node[()].T.ravel()]
            return items[0] if len(items) == 1 else items
        values = np.asarray(node[()]).T
        return values.squeeze() if values.size != 1 else values.ravel()[0]

    try:
        with h5py.File(path, "r") as f:
            return {k: decode(v, f) for k, v in f.items() if not k.startswith("#")}
    except OSError as err:
        raise MeasurementError(f"{path}: not a readable MATLAB v7.3 (HDF5) file ({err})") from None


def _matlab_class(node) -> str:
    cls = node.attrs.get("MATLAB_class", "")
    return cls.decode() if isinstance(cls, bytes) else str(cls)


def _references(node) -> bool:
    import h5py

    return isinstance(node, h5py.Dataset) and node.dtype == h5py.ref_dtype


def _matlab(path, variables, layout, run) -> Recording:
    runs = {k: v for k, v in variables.items() if isinstance(v, dict) and "X" in v and "Y" in v}
    if runs:
        if run is None and len(runs) > 1:
            raise MeasurementError(f"{path}: holds the ControlDesk runs {sorted(runs)}; name one (the map's "
                                   "run = \"...\")")
        name = run if run is not None else next(iter(runs))
        if name not in runs:
            raise MeasurementError(f"{path}: no ControlDesk run {name!r}; it holds {sorted(runs)}")
        return _controldesk(path, name, runs[name], layout)
    everything = variables
    if run is not None:
        if run not in variables:
            raise MeasurementError(f"{path}: no variable {run!r}; it holds {sorted(variables)}")
        variables = {run: variables[run]}
    signals = []

    def visit(name, value, sampling):
        if isinstance(value, dict):
            for key, item in value.items():
                visit(f"{name}.{key}", item, (value, *sampling))
            return
        values = _numbers(value) if isinstance(value, np.ndarray) else None
        if values is not None:
            signals.append(Signal(name, values, waveform=_waveform(*sampling)))

    for name, value in variables.items():
        visit(name, value, (everything,))  # a struct's or the file's scalar dt, fs: the sampling
    signals = _with_short_names(signals, ".")
    return Recording(str(path), layout, signals, _default_time_of(signals))


def _as_list(value) -> list:
    return value if isinstance(value, list) else [value]


def _text(value) -> str:
    """A name or unit as text ("" for anything that is none: a number, an empty array)."""
    if isinstance(value, np.ndarray) and value.dtype.kind in "SUO" and value.size == 1:
        value = value.ravel()[0]
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    return value if isinstance(value, str) else ""


def _controldesk(path, run, struct, layout) -> Recording:
    where = f"{path}: ControlDesk run {run!r}"
    bases = _as_list(struct["X"])
    entries = _as_list(struct["Y"])
    signals, base_names = [], []
    x_names = [_text(x.get("Name")) if isinstance(x, dict) else "" for x in bases]
    for k, (x, name) in enumerate(zip(bases, x_names), start=1):
        values = _numbers(x.get("Data")) if isinstance(x, dict) else None
        if values is None:
            raise MeasurementError(f"{where}: X({k}) has no Data vector (the time)")
        unique = name if name and x_names.count(name) == 1 else f"X({k})"  # rasters all called "Time": X(k)
        base_names.append(unique)
        signals.append(Signal(unique, values, _text(x.get("Unit")) or None,
                              tuple(a for a in (f"X({k})", name) if a and a != unique)))
    names = [_text(y.get("Name")) if isinstance(y, dict) else "" for y in entries]
    paths = []
    for k, (y, name) in enumerate(zip(entries, names), start=1):
        parts = [p for p in _text(y.get("Path") if isinstance(y, dict) else "").split("/") if p]
        if parts and parts[-1] == name:
            parts = parts[:-1]
        paths.append(parts)
    shorts = [parts[-1] if parts else None for parts in paths]
    for k, (y, name, parts, short) in enumerate(zip(entries, names, paths, shorts), start=1):
        values = _numbers(y.get("Data")) if isinstance(y, dict) else None
        if values is None:
            raise MeasurementError(f"{where}: Y({k}) ({name!r}) has no Data vector")
        full = "/".join(parts + [name])
        # a Name that repeats (In1) names none of its signals: they go by their Path's last part
        if names.count(name) == 1 and name:
            primary = name
        elif short is not None and shorts.count(short) == 1:
            primary = short
        else:
            primary = full
        path_text = _text(y.get("Path")).strip("/")
        aliases = tuple(dict.fromkeys(a for a in (name, short, full, path_text) if a and a != primary))
        signals.append(Signal(primary, values, _text(y.get("Unit")) or None, aliases,
                              time=_raster(y, bases, base_names, where, k)))
    return Recording(str(path), f"ControlDesk ({layout})", tuple(signals), base_names[0] if len(bases) == 1 else None)


def _raster(y, bases, base_names, where, k) -> str | None:
    """The name of the X a Y entry is sampled on, when the file says (one X: that one)."""
    if len(bases) == 1:
        return base_names[0]
    index = y.get("XIndex")
    if index is not None and np.size(index) == 1:
        i = int(np.asarray(index).ravel()[0])
        if not 1 <= i <= len(bases):
            raise MeasurementError(f"{where}: Y({k}).XIndex = {i}: the run has X(1..{len(bases)})")
        return base_names[i - 1]
    raster = _text(y.get("Raster"))
    matches = [unique for unique, x in zip(base_names, bases)
               if raster and raster in (_text(x.get("Name")), _text(x.get("Raster")))]
    return matches[0] if len(matches) == 1 else None
