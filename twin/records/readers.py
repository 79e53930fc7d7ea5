"""Ground-motion records: the `Record` type and reading record files.

Everything here is SI: time [s], acceleration [m/s^2], velocity [m/s], displacement [m].
Records published in g are converted on reading with `G`. Arrays hold time on axis 0
(``n`` samples, ``t[i] = i * dt``).

Formats read by `read_record` (chosen from the file's content, not its extension):

- PEER ``.AT2`` files, 4 header lines then free-format values (Fortran ``E`` or ``D``
  format, several per line). Line 2 is the title, line 3 states the units
  (``ACCELERATION TIME SERIES IN UNITS OF G``; also GAL, CM/S^2, M/S^2 and their
  spellings), line 4 the sample count and interval in either style PEER has published::

      NPTS=   5372, DT=   .0100 SEC,        (NGA-West2; trailing comma optional)
        4096    0.0100    NPTS, DT          (NGA-West1)

- two-column text, one sample per line ``time acc`` (time [s], acc [m/s^2]), ``#`` starts
  a comment; the time column must be uniformly spaced and may start anywhere.

Numbers are separated by blanks, commas or semicolons; files are UTF-8 (with or without a
byte-order mark) or Latin-1, with any line endings. Every way of making a `Record` refuses
an acceleration beyond `MAX_GROUND_ACCELERATION` (50 g).

The bundled default record is El Centro 1940 (PEER NGA-West2 RSN6, ELC180), see
`el_centro` and `DEFAULT_RECORD_NOTE`.
"""
from __future__ import annotations

import functools
import io
import math
import os
import re
import warnings
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from ..units import G, unit

__all__ = ["DEFAULT_RECORD_NOTE", "EL_CENTRO_FILE", "G", "MAX_GROUND_ACCELERATION", "MIN_RECORD_DT", "Record",
           "RecordError", "el_centro", "read_record"]

EL_CENTRO_FILE = "RSN6_IMPVALL.I_I-ELC180-hor1.AT2"
"""File name of the bundled El Centro 1940 record inside ``twin/data``."""

MIN_RECORD_DT = 1e-5
"""Shortest sample interval of a Record [s]: 100 kHz, ten times the fastest acquisition of a
table's command or a strong-motion record; a record finer than it is a unit slip, and its run's
output grid would hold ~1e5 samples a second (a time column off by 1e-6 asked 5e7 for 0.5 s)."""

MAX_GROUND_ACCELERATION = 50.0 * G
"""Largest |acceleration| a Record may hold [m/s^2]: 50 g, an order of magnitude above the
largest peak ground acceleration recorded (about 4.4 g); beyond it a record is in the wrong
units or corrupt."""

DEFAULT_RECORD_NOTE = (
    "The paper's Coalinga 1983 record is not available here; El Centro 1940 "
    "(PEER NGA-West2 RSN6, Imperial Valley-02, El Centro Array #9, ELC180) stands in for it."
)
"""One line to quote wherever a result was computed with the default record."""

# Relative tolerance on the spacing of a two-column file's time column.
_DT_RTOL = 1e-6

_UNITS_RE = re.compile(r"UNITS\s+OF\s+(.*?)\s*$", re.IGNORECASE)
_WEST1_RE = re.compile(r"^\s*(\S+)\s+(\S+)\s+NPTS\s*,\s*DT\b", re.IGNORECASE)
_NPTS_EQ_RE = re.compile(r"\bNPTS\s*=\s*([^\s,]*)", re.IGNORECASE)
_DT_EQ_RE = re.compile(r"\bDT\s*=\s*([^\s,]*)", re.IGNORECASE)
_NPTS_WORD_RE = re.compile(r"\bNPTS\b", re.IGNORECASE)
_DT_WORD_RE = re.compile(r"\bDT\b", re.IGNORECASE)
# Between the numbers of a data line: blanks, commas or semicolons.
_SEPARATORS = str.maketrans(",;", "  ")
# Fortran's double-precision exponent, 1.0D-03.
_FORTRAN_EXPONENT_RE = re.compile(r"(?<=[0-9.])[Dd](?=[+-]?[0-9])")
# A sign inside a token that is not an exponent's: two values printed without a blank.
_RUN_TOGETHER_RE = re.compile(r"[0-9.][+-]")
_HEADER_EXAMPLE = "'NPTS=   5372, DT=   .0100 SEC' or '  5372    0.0100    NPTS, DT'"


class RecordError(ValueError):
    """A ground-motion record or record file is invalid; the message names file, field, value."""


# --------------------------------------------------------------------------- Record


@dataclass(frozen=True, eq=False)
class Record:
    """A uniformly sampled ground-acceleration time history.

    Parameters
    ----------
    dt : float
        Sample interval [s], finite and > 0.
    acc : array_like, shape (n,)
        Ground acceleration [m/s^2], n >= 2 finite samples, each within
        `MAX_GROUND_ACCELERATION` (50 g). Stored as a read-only copy.
    name : str
        Label of the record, e.g. its PEER title line.
    source : str
        File path or description of where the record came from.
    """

    dt: float
    acc: np.ndarray
    name: str = ""
    source: str = ""

    def __post_init__(self):
        name = _check_text(self.name, "name")
        source = _check_text(self.source, "source")
        where = f"{source}: " if source else (f"{name!r}: " if name else "")
        try:
            if isinstance(self.dt, bool):
                raise TypeError
            dt = float(self.dt)
        except (TypeError, ValueError):
            raise RecordError(f"{where}Record dt={self.dt!r} is not a number [s]") from None
        if not (math.isfinite(dt) and dt > 0.0):
            raise RecordError(f"{where}Record dt={self.dt!r} must be finite and > 0 [s]")
        if dt < MIN_RECORD_DT:
            raise RecordError(f"{where}Record dt={dt:.6g} s lies outside the accepted range [{MIN_RECORD_DT:g}, inf) "
                              "s: records and commands are sampled at 10 kHz or slower; finer than 100 kHz is a time "
                              "column in another unit")
        try:
            raw = np.asarray(self.acc)
        except (TypeError, ValueError) as exc:
            raise RecordError(f"{where}Record acc is not an array of numbers ({exc})") from None
        if raw.dtype.kind not in "iuf":
            raise RecordError(
                f"{where}Record acc must hold real numbers [m/s^2], got dtype {raw.dtype}"
            )
        acc = np.array(raw, dtype=float)  # always a private copy
        if acc.ndim != 1:
            raise RecordError(f"{where}Record acc must be 1-D (n samples), got shape {acc.shape}")
        if acc.size < 2:
            raise RecordError(f"{where}Record acc needs at least 2 samples, got {acc.size}")
        bad = np.flatnonzero(~np.isfinite(acc))
        if bad.size:
            i = int(bad[0])
            raise RecordError(
                f"{where}Record acc[{i}]={float(acc[i])!r} is not finite "
                f"({bad.size} non-finite samples)"
            )
        beyond = np.flatnonzero(np.abs(acc) > MAX_GROUND_ACCELERATION)
        if beyond.size:
            i = int(beyond[0])
            a = float(acc[i])
            raise RecordError(
                f"{where}Record acc[{i}] (t={i * dt:g} s) = {a:.6g} m/s^2 ({a / G:.4g} g) is beyond "
                f"any ground motion: |acc| must be <= {MAX_GROUND_ACCELERATION / G:g} g "
                f"({MAX_GROUND_ACCELERATION:g} m/s^2); wrong units? ({beyond.size} of {acc.size} "
                f"samples are beyond)"
            )
        acc.flags.writeable = False
        object.__setattr__(self, "dt", dt)
        object.__setattr__(self, "acc", acc)
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "source", source)

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.acc.size)

    @property
    def t(self) -> np.ndarray:
        """Time of each sample [s], shape (n,), ``t[i] = i * dt``."""
        return np.arange(self.n) * self.dt

    @property
    def duration(self) -> float:
        """Time from the first to the last sample, (n - 1) * dt [s]."""
        return (self.n - 1) * self.dt

    @property
    def pga(self) -> float:
        """Peak ground acceleration, max |acc| [m/s^2]."""
        return float(np.max(np.abs(self.acc)))

    def scaled(self, factor) -> "Record":
        """The same record with its acceleration times `factor`.

        Parameters
        ----------
        factor : float
            Amplitude factor [-], finite (negative flips the polarity).
        """
        try:
            f = float(factor)
        except (TypeError, ValueError):
            raise RecordError(f"scale factor={factor!r} is not a number") from None
        if not math.isfinite(f):
            raise RecordError(f"scale factor={factor!r} must be finite")
        name = f"{self.name} x{f:g}" if self.name else f"x{f:g}"
        return Record(self.dt, self.acc * f, name=name, source=self.source)

    def __eq__(self, other):
        if not isinstance(other, Record):
            return NotImplemented
        return (
            self.dt == other.dt
            and self.name == other.name
            and self.source == other.source
            and np.array_equal(self.acc, other.acc)
        )

    def __hash__(self):
        return hash((self.dt, self.n, self.name, self.source))

    def __repr__(self):
        return (
            f"Record(name={self.name!r}, n={self.n}, dt={self.dt!r}, "
            f"pga={self.pga:.6g} m/s^2, source={self.source!r})"
        )


def _check_text(value, field):
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    if not isinstance(value, str):
        raise RecordError(f"Record {field} must be a string, got {value!r}")
    return value


# --------------------------------------------------------------------------- reading


def read_record(path, *, name=None) -> Record:
    """Read a ground-acceleration record from a PEER ``.AT2`` or a two-column text file.

    The format is decided by the content: a file whose first 4 lines mention NPTS, whose
    line 3 states ``UNITS OF ...`` or whose line 1 mentions PEER is read as PEER ``.AT2``
    (both NGA-West2 and NGA-West1 headers); a file whose first line is numbers or a ``#``
    comment is read as two columns ``time [s], acc [m/s^2]``. PEER values in g or cm/s^2
    are converted to [m/s^2].

    Parameters
    ----------
    path : str or os.PathLike
        File to read.
    name : str, optional
        Label for the record; default the PEER title line (line 2), else the file stem.

    Returns
    -------
    Record
        With ``source`` the path as given.

    Raises
    ------
    RecordError
        Missing or empty file, bad header (no NPTS/DT, DT <= 0, unknown units), NPTS not
        matching the number of values, a token that is not a number (line and token named),
        a non-uniform time column (line named), an acceleration beyond
        `MAX_GROUND_ACCELERATION` (sample, time and value named).
    """
    if name is not None and not isinstance(name, str):
        raise RecordError(f"read_record name must be a string or None, got {name!r}")
    try:
        p = Path(os.fspath(path))
    except TypeError:
        raise RecordError(f"read_record path must be a file path, got {path!r}") from None
    src = str(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise RecordError(f"{src}: no such file") from None
    except IsADirectoryError:
        raise RecordError(f"{src}: is a directory, not a record file") from None
    except OSError as exc:
        raise RecordError(f"{src}: cannot read the file ({exc.strerror})") from None
    return _parse_text(_decode(raw), src=src, stem=p.stem, name=name)


def _decode(raw):
    """Text of a record file: UTF-8 (a byte-order mark dropped), else Latin-1, which older
    PEER and agency files use for accented station names."""
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _parse_text(text, *, src, stem, name):
    if not text.strip():
        raise RecordError(f"{src}: file is empty")
    lines = text.splitlines()
    if _looks_like_peer(lines):
        return _parse_peer(lines, src=src, stem=stem, name=name)
    first = next(i for i, line in enumerate(lines) if line.strip())
    head = lines[first].strip()
    if head.startswith("#") or _is_number(_tokens(head)[0]):
        return _parse_columns(lines, src=src, stem=stem, name=name)
    raise RecordError(
        f"{src}, line {first + 1}: unrecognised format: {head!r} is neither a PEER .AT2 header "
        f"(no NPTS/DT in the first 4 lines) nor a row of two numbers 'time acc' "
        f"(comments start with '#')"
    )


def _looks_like_peer(lines):
    if any(_NPTS_WORD_RE.search(line) for line in lines[:4]):
        return True
    if len(lines) >= 3 and _UNITS_RE.search(lines[2]):
        return True
    return "PEER" in lines[0].upper()


def _tokens(line):
    """The numbers of a data line as text, Fortran ``D`` exponents written ``E``."""
    if "D" in line or "d" in line:  # the regex on every line would triple the reading time
        line = _FORTRAN_EXPONENT_RE.sub("E", line)
    return line.translate(_SEPARATORS).split()


def _is_number(token):
    try:
        float(token)
    except ValueError:
        return False
    return True


def _parse_peer(lines, *, src, stem, name):
    if len(lines) < 4:
        raise RecordError(
            f"{src}: a PEER .AT2 header has 4 lines but the file has only {len(lines)}"
        )
    title = lines[1].strip()
    factor = _peer_units(lines[2], src)
    npts, dt = _peer_npts_dt(lines[3], src)
    values = _peer_values(lines[4:], src, first_lineno=5)
    if values.size != npts:
        hint = "truncated file?" if values.size < npts else "extra values after the data?"
        raise RecordError(
            f"{src}: header says NPTS={npts} but the file holds {values.size} values ({hint})"
        )
    values *= factor
    label = name if name is not None else (title or stem)
    return Record(dt, values, name=label, source=src)


def _peer_units(line, src):
    text = line.strip()
    if re.search(r"VELOCITY|DISPLACEMENT", text, re.IGNORECASE):
        raise RecordError(f"{src}, line 3: {text!r} is not an acceleration time series")
    match = _UNITS_RE.search(text)
    if match is None:
        raise RecordError(
            f"{src}, line 3: expected the units, e.g. 'ACCELERATION TIME SERIES IN UNITS OF G', "
            f"got {text!r}"
        )
    # the header's spelling (any case, no blanks, SEC for S, ** for ^) as `twin.units` writes it
    spelled = re.sub(r"\s+", "", match.group(1)).lower().rstrip(".").replace("**", "^").replace("sec", "s")
    found = unit(spelled)
    if found is None or found.dimension != "acceleration":
        raise RecordError(
            f"{src}, line 3: unknown units {match.group(1)!r} in {text!r} "
            f"(known: G, GAL, CM/S/S, CM/S^2, M/S/S, M/S^2)"
        )
    return found.factor


def _peer_npts_dt(line, src):
    text = line.strip()
    west1 = _WEST1_RE.match(line)
    if west1 is not None:
        npts_tok, dt_tok = west1.groups()
    else:
        if not _NPTS_WORD_RE.search(line):
            raise RecordError(
                f"{src}, line 4: header has no NPTS (expected {_HEADER_EXAMPLE}), got {text!r}"
            )
        if not _DT_WORD_RE.search(line):
            raise RecordError(
                f"{src}, line 4: header has no DT (expected {_HEADER_EXAMPLE}), got {text!r}"
            )
        npts_eq, dt_eq = _NPTS_EQ_RE.search(line), _DT_EQ_RE.search(line)
        if npts_eq is None or dt_eq is None:
            raise RecordError(
                f"{src}, line 4: cannot read NPTS and DT (expected {_HEADER_EXAMPLE}), "
                f"got {text!r}"
            )
        npts_tok = npts_eq.group(1)
        dt_tok = re.sub(r"(?i)sec$", "", dt_eq.group(1))
    try:
        npts = int(npts_tok)
    except ValueError:
        raise RecordError(f"{src}, line 4: NPTS={npts_tok!r} is not a whole number") from None
    try:
        dt = float(dt_tok)
    except ValueError:
        raise RecordError(f"{src}, line 4: DT={dt_tok!r} is not a number [s]") from None
    if not (math.isfinite(dt) and dt > 0.0):
        raise RecordError(f"{src}, line 4: DT={dt_tok} must be finite and > 0 [s]")
    if npts < 2:
        raise RecordError(f"{src}, line 4: NPTS={npts} but a record needs at least 2 samples")
    return npts, dt


def _peer_values(lines, src, *, first_lineno):
    values = []
    for lineno, line in enumerate(lines, start=first_lineno):
        for token in _tokens(line):
            try:
                value = float(token)
            except ValueError:
                raise RecordError(_not_a_number(src, lineno, token)) from None
            if not math.isfinite(value):
                raise RecordError(f"{src}, line {lineno}: value {token!r} is not finite")
            values.append(value)
    return np.array(values)


def _not_a_number(src, lineno, token):
    hint = " (two values run together?)" if _RUN_TOGETHER_RE.search(token) else ""
    return f"{src}, line {lineno}: cannot read {token!r} as a number{hint}"


def _parse_columns(lines, *, src, stem, name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # loadtxt warns on input without data rows
        try:
            rows = "\n".join(" ".join(_tokens(line.split("#", 1)[0])) for line in lines)
            data = np.loadtxt(io.StringIO(rows), ndmin=2)
        except ValueError:
            data = None
    if data is None or (data.size and data.shape[1] != 2):
        _raise_bad_row(lines, src)
    if data.shape[0] < 2:
        raise RecordError(
            f"{src}: two-column file needs at least 2 rows 'time acc', found {data.shape[0]}"
        )
    if not np.isfinite(data).all():
        row = int(np.flatnonzero(~np.isfinite(data).all(axis=1))[0])
        lineno = _data_line_numbers(lines)[row]
        row_text = lines[lineno - 1].strip()
        raise RecordError(f"{src}, line {lineno}: value is not finite: {row_text!r}")
    t, acc = data[:, 0], data[:, 1]
    steps = np.diff(t)
    if not (steps > 0.0).all():
        i = int(np.flatnonzero(steps <= 0.0)[0])
        lineno = _data_line_numbers(lines)[i + 1]
        raise RecordError(
            f"{src}, line {lineno}: time column must increase, t={float(t[i + 1])!r} s follows "
            f"t={float(t[i])!r} s"
        )
    dt = (t[-1] - t[0]) / (t.size - 1)
    off = np.abs(steps - dt) > _DT_RTOL * dt
    if off.any():
        i = int(np.flatnonzero(off)[0])
        lineno = _data_line_numbers(lines)[i + 1]
        raise RecordError(
            f"{src}, line {lineno}: time column is not uniformly spaced: step {steps[i]:.9g} s "
            f"differs from the mean DT={dt:.9g} s by more than {_DT_RTOL:g} relative"
        )
    label = name if name is not None else stem
    return Record(float(dt), acc, name=label, source=src)


def _data_line_numbers(lines):
    """1-based line numbers of the data rows of a two-column file (error path only)."""
    return [i for i, line in enumerate(lines, start=1) if _tokens(line.split("#", 1)[0])]


def _raise_bad_row(lines, src):
    for lineno in _data_line_numbers(lines):
        tokens = _tokens(lines[lineno - 1].split("#", 1)[0])
        for token in tokens:
            if not _is_number(token):
                raise RecordError(_not_a_number(src, lineno, token))
        if len(tokens) != 2:
            raise RecordError(
                f"{src}, line {lineno}: expected 2 columns 'time acc', got {len(tokens)}: "
                f"{lines[lineno - 1].strip()!r}"
            )
    raise RecordError(f"{src}: cannot read the file as two columns 'time acc'")


@functools.lru_cache(maxsize=1)  # parsed once per process (5 ms a parse): a Record's samples are read-only
def el_centro() -> Record:
    """The bundled default record: El Centro 1940, PEER NGA-West2 RSN6, component 180.

    Imperial Valley-02 (19 May 1940), El Centro Array #9; 5372 samples at 0.01 s, PGA about
    0.28 g, acceleration in [m/s^2]. It stands in for the paper's Coalinga 1983 record
    (see `DEFAULT_RECORD_NOTE`).
    """
    resource = resources.files("twin") / "data" / EL_CENTRO_FILE
    try:
        text = _decode(resource.read_bytes())
    except FileNotFoundError:
        raise RecordError(
            f"{resource}: bundled record missing (is twin/data installed as package data?)"
        ) from None
    return _parse_text(text, src=str(resource), stem=Path(EL_CENTRO_FILE).stem, name=None)
