"""Ground-motion records: reading them, and the reference motion the drives follow.

Everything here is SI: time [s], acceleration [m/s^2], velocity [m/s], displacement [m].
Records published in g are converted on reading with `G`. Arrays hold time on axis 0
(``n`` samples, ``t[i] = i * dt``).

Formats read by `read_record` (chosen from the file's content, not its extension):

- PEER ``.AT2`` files, 4 header lines then free-format values (Fortran ``E`` format,
  several per line). Line 2 is the title, line 3 states the units
  (``ACCELERATION TIME SERIES IN UNITS OF G``), line 4 the sample count and interval in
  either style PEER has published::

      NPTS=   5372, DT=   .0100 SEC,        (NGA-West2; trailing comma optional)
        4096    0.0100    NPTS, DT          (NGA-West1)

- two-column text, one sample per line ``time acc`` (time [s], acc [m/s^2]), separated by
  whitespace or commas, ``#`` starts a comment; the time column must be uniformly spaced
  and may start anywhere.

The bundled default record is El Centro 1940 (PEER NGA-West2 RSN6, ELC180), see
`el_centro` and `DEFAULT_RECORD_NOTE`.
"""

from __future__ import annotations

import io
import math
import os
import re
import warnings
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.integrate import cumulative_trapezoid

__all__ = [
    "G",
    "RecordError",
    "Record",
    "read_record",
    "integrate",
    "baseline_correct",
    "ReferenceMotion",
    "reference_motion",
    "el_centro",
    "bandpass",
    "resample",
    "scaled_to_pga",
    "response_spectrum",
    "EL_CENTRO_FILE",
    "DEFAULT_RECORD_NOTE",
]

G = 9.80665
"""Standard gravity [m/s^2] (CGPM 1901), used to convert records given in g."""

EL_CENTRO_FILE = "RSN6_IMPVALL.I_I-ELC180-hor1.AT2"
"""File name of the bundled El Centro 1940 record inside ``twin/data``."""

DEFAULT_RECORD_NOTE = (
    "The paper's Coalinga 1983 record is not available here; El Centro 1940 "
    "(PEER NGA-West2 RSN6, Imperial Valley-02, El Centro Array #9, ELC180) stands in for it."
)
"""One line to quote wherever a result was computed with the default record."""

# Relative tolerance on the spacing of a two-column file's time column.
_DT_RTOL = 1e-6

# Acceleration units a PEER header may state -> factor to [m/s^2]. Keys are upper case
# with the blanks removed.
_UNIT_FACTORS = {
    "G": G,
    "CM/S/S": 0.01,
    "CM/S^2": 0.01,
    "CM/S2": 0.01,
    "CM/SEC/SEC": 0.01,
    "CM/SEC^2": 0.01,
    "CM/SEC2": 0.01,
    "M/S/S": 1.0,
    "M/S^2": 1.0,
    "M/S2": 1.0,
    "M/SEC/SEC": 1.0,
    "M/SEC^2": 1.0,
    "M/SEC2": 1.0,
}

_UNITS_RE = re.compile(r"UNITS\s+OF\s+(.*?)\s*$", re.IGNORECASE)
_WEST1_RE = re.compile(r"^\s*(\S+)\s+(\S+)\s+NPTS\s*,\s*DT\b", re.IGNORECASE)
_NPTS_EQ_RE = re.compile(r"\bNPTS\s*=\s*([^\s,]*)", re.IGNORECASE)
_DT_EQ_RE = re.compile(r"\bDT\s*=\s*([^\s,]*)", re.IGNORECASE)
_NPTS_WORD_RE = re.compile(r"\bNPTS\b", re.IGNORECASE)
_DT_WORD_RE = re.compile(r"\bDT\b", re.IGNORECASE)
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
        Ground acceleration [m/s^2], n >= 2 finite samples. Stored as a read-only copy.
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
            dt = float(self.dt)
        except (TypeError, ValueError):
            raise RecordError(f"{where}Record dt={self.dt!r} is not a number [s]") from None
        if not (math.isfinite(dt) and dt > 0.0):
            raise RecordError(f"{where}Record dt={self.dt!r} must be finite and > 0 [s]")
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
        a non-uniform time column (line named).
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
    return _parse_text(raw.decode("utf-8", errors="replace"), src=src, stem=p.stem, name=name)


def _parse_text(text, *, src, stem, name):
    if not text.strip():
        raise RecordError(f"{src}: file is empty")
    lines = text.splitlines()
    if _looks_like_peer(lines):
        return _parse_peer(lines, src=src, stem=stem, name=name)
    first = next(i for i, line in enumerate(lines) if line.strip())
    head = lines[first].strip()
    token = head.replace(",", " ").split()[0]
    if head.startswith("#") or _is_number(token):
        return _parse_columns(text, lines, src=src, stem=stem, name=name)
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
    unit = re.sub(r"\s+", "", match.group(1)).upper().rstrip(".")
    try:
        return _UNIT_FACTORS[unit]
    except KeyError:
        raise RecordError(
            f"{src}, line 3: unknown units {match.group(1)!r} in {text!r} "
            f"(known: G, CM/S/S, CM/S^2, M/S/S, M/S^2)"
        ) from None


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
    tokens = " ".join(lines).split()
    try:
        values = np.array(tokens, dtype=float)
    except ValueError:
        lineno, token = _find_token(lines, first_lineno, lambda tok: not _is_number(tok))
        raise RecordError(f"{src}, line {lineno}: cannot read {token!r} as a number") from None
    if not np.isfinite(values).all():
        lineno, token = _find_token(lines, first_lineno, lambda tok: not math.isfinite(float(tok)))
        raise RecordError(f"{src}, line {lineno}: value {token!r} is not finite")
    return values


def _find_token(lines, first_lineno, is_bad):
    """Line number and text of the first token for which `is_bad` holds (error path only)."""
    for lineno, line in enumerate(lines, start=first_lineno):
        for token in line.replace(",", " ").split():
            if is_bad(token):
                return lineno, token
    return "?", "?"


def _parse_columns(text, lines, *, src, stem, name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # loadtxt warns on input without data rows
        try:
            data = np.loadtxt(io.StringIO(text.replace(",", " ")), comments="#", ndmin=2)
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
            f"{src}, line {lineno}: time column must increase, t={t[i + 1]!r} s follows "
            f"t={t[i]!r} s"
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
    return [i for i, line in enumerate(lines, start=1) if line.split("#", 1)[0].strip(" \t,")]


def _raise_bad_row(lines, src):
    for lineno in _data_line_numbers(lines):
        tokens = lines[lineno - 1].split("#", 1)[0].replace(",", " ").split()
        for token in tokens:
            if not _is_number(token):
                raise RecordError(f"{src}, line {lineno}: cannot read {token!r} as a number")
        if len(tokens) != 2:
            raise RecordError(
                f"{src}, line {lineno}: expected 2 columns 'time acc', got {len(tokens)}: "
                f"{lines[lineno - 1].strip()!r}"
            )
    raise RecordError(f"{src}: cannot read the file as two columns 'time acc'")


# --------------------------------------------------------------------------- ground motion


def _check_dt(dt, where):
    try:
        value = float(dt)
    except (TypeError, ValueError):
        raise RecordError(f"{where}: dt={dt!r} is not a number [s]") from None
    if not (math.isfinite(value) and value > 0.0):
        raise RecordError(f"{where}: dt={dt!r} must be finite and > 0 [s]")
    return value


def _history(acc, dt, where, *, min_samples=1):
    """(dt [s], acc as a 1-D float array) checked for ``where``."""
    step = _check_dt(dt, where)
    a = np.asarray(acc, dtype=float)
    if a.ndim != 1 or a.size < min_samples:
        raise RecordError(f"{where}: acc must be 1-D with >= {min_samples} samples, got shape {a.shape}")
    return step, a


def integrate(acc, dt):
    """Velocity and displacement of an acceleration history by the cumulative trapezoid rule.

    Both start from 0 at the first sample. The error is O(dt^2).

    Parameters
    ----------
    acc : array_like, shape (n, ...)
        Acceleration [m/s^2], time on axis 0.
    dt : float
        Sample interval [s].

    Returns
    -------
    vel : numpy.ndarray, shape (n, ...)
        Velocity [m/s].
    disp : numpy.ndarray, shape (n, ...)
        Displacement [m].
    """
    step = _check_dt(dt, "integrate")
    a = np.asarray(acc, dtype=float)
    if a.ndim < 1 or a.shape[0] < 1:
        raise RecordError(f"integrate: acc needs at least 1 sample on axis 0, got shape {a.shape}")
    vel = cumulative_trapezoid(a, dx=step, axis=0, initial=0.0)
    disp = cumulative_trapezoid(vel, dx=step, axis=0, initial=0.0)
    return vel, disp


def baseline_correct(acc, dt, *, degree=6) -> np.ndarray:
    """Remove a polynomial baseline drift from an acceleration record.

    The record is integrated twice (`integrate`) to the displacement d(t). A polynomial

        p(t) = sum_{k=2..degree} a_k (t/T)^k,     T = (n - 1) dt,

    is fitted to d by least squares, subject to the corrected record ending at rest where it
    started (displacement and velocity 0 at T), and ``acc - p''(t)`` is returned. p has no
    constant or linear term, so p(0) = p'(0) = 0: the correction does not change the initial
    displacement and velocity, both 0. A reference stroke built from it therefore starts and
    ends at the table's centre. Time is scaled by T to keep the fit well conditioned.

    The fit compares d with the trapezoid double integral of each p_k'' (which is (t/T)^k up
    to O(dt^2)) rather than with (t/T)^k itself. The corrected record's displacement by
    `integrate` is then exactly the least-squares residual, so the correction is idempotent
    to round-off, and an acceleration that is a sampled p''(t) is corrected to 0.

    Parameters
    ----------
    acc : array_like, shape (n,)
        Acceleration [m/s^2].
    dt : float
        Sample interval [s].
    degree : int
        Highest power of the baseline polynomial [-], >= 2 and < n.

    Returns
    -------
    numpy.ndarray, shape (n,)
        Corrected acceleration [m/s^2].
    """
    step, a = _history(acc, dt, "baseline_correct")
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or degree < 2:
        raise RecordError(f"baseline_correct: degree={degree!r} must be an integer >= 2")
    n = a.size
    if n <= degree:
        raise RecordError(
            f"baseline_correct: degree={degree} needs more than {degree} samples, got {n}"
        )
    T = (n - 1) * step
    tau = np.arange(n) / (n - 1)  # t / T
    k = np.arange(2, degree + 1)
    # d^2/dt^2 (t/T)^k = k (k - 1) (t/T)^(k-2) / T^2, one column per power: shape (n, degree-1)
    basis_acc = (k * (k - 1)) * tau[:, None] ** (k - 2) / T**2
    basis_vel, basis_disp = integrate(basis_acc, step)
    vel, disp = integrate(a, step)
    # least squares with the two end conditions as equality constraints (KKT system)
    m = k.size
    constraints = np.vstack([basis_disp[-1], basis_vel[-1]])
    kkt = np.zeros((m + 2, m + 2))
    kkt[:m, :m] = basis_disp.T @ basis_disp
    kkt[:m, m:] = constraints.T
    kkt[m:, :m] = constraints
    rhs = np.concatenate([basis_disp.T @ disp, [disp[-1], vel[-1]]])
    coef = np.linalg.solve(kkt, rhs)[:m]
    return a - basis_acc @ coef


@dataclass(frozen=True, eq=False)
class ReferenceMotion:
    """The ground motion a drive reproduces, sampled on the record's time grid.

    Parameters
    ----------
    t : numpy.ndarray, shape (n,)
        Time [s], starting at 0.
    acc : numpy.ndarray, shape (n,)
        Acceleration [m/s^2], scaled and baseline-corrected.
    vel : numpy.ndarray, shape (n,)
        Velocity [m/s], trapezoid integral of `acc` from 0.
    disp : numpy.ndarray, shape (n,)
        Displacement [m], trapezoid integral of `vel` from 0.
    name : str
        Label of the record it was made from, with its scale.
    """

    t: np.ndarray
    acc: np.ndarray
    vel: np.ndarray
    disp: np.ndarray
    name: str = ""

    def __post_init__(self):
        n = None
        for field in ("t", "acc", "vel", "disp"):
            value = np.array(getattr(self, field), dtype=float)
            if value.ndim != 1 or (n is not None and value.size != n):
                raise RecordError(
                    f"ReferenceMotion {field} must be 1-D with the length of t, "
                    f"got shape {value.shape}"
                )
            n = value.size
            value.flags.writeable = False
            object.__setattr__(self, field, value)

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    @property
    def dt(self) -> float:
        """Sample interval [s]."""
        return float(self.t[1] - self.t[0])


def reference_motion(record, *, scale=1.0, baseline="polynomial") -> ReferenceMotion:
    """Scale, baseline-correct (`baseline_correct`, degree 6) and integrate a record.

    Parameters
    ----------
    record : Record
        Ground-acceleration record.
    scale : float
        Amplitude factor applied to the record [-].

    Returns
    -------
    ReferenceMotion
        t [s], acc [m/s^2], vel [m/s], disp [m] on the record's time grid; vel and disp are
        the `integrate` of the corrected acc, so all three are consistent.
    """
    if not isinstance(record, Record):
        raise TypeError(f"reference_motion: record must be a Record, got {type(record).__name__}")
    rec = record.scaled(scale)
    acc = baseline_correct(rec.acc, rec.dt) if baseline == "polynomial" else rec.acc
    vel, disp = integrate(acc, rec.dt)
    return ReferenceMotion(t=rec.t, acc=acc, vel=vel, disp=disp, name=rec.name)


def el_centro() -> Record:
    """The bundled default record: El Centro 1940, PEER NGA-West2 RSN6, component 180.

    Imperial Valley-02 (19 May 1940), El Centro Array #9; 5372 samples at 0.01 s, PGA about
    0.28 g, acceleration in [m/s^2]. It stands in for the paper's Coalinga 1983 record
    (see `DEFAULT_RECORD_NOTE`).
    """
    resource = resources.files("twin") / "data" / EL_CENTRO_FILE
    try:
        text = resource.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        raise RecordError(
            f"{resource}: bundled record missing (is twin/data installed as package data?)"
        ) from None
    return _parse_text(text, src=str(resource), stem=Path(EL_CENTRO_FILE).stem, name=None)


# --------------------------------------------------------------------------- processing


def bandpass(acc, dt, *, low=0.1, high=25.0, order=4, taper=0.02) -> np.ndarray:
    """Zero-phase Butterworth band-pass of an acceleration record, to apply before integrating.

    The record is multiplied by a cosine (Tukey) taper over a fraction `taper` of its length at
    each end, padded with zeros at both ends over ``1.5 order / low`` seconds (the transient of
    the high-pass, after Converse & Boore's rule for acausal filters), filtered forward and
    backward with `scipy.signal.sosfiltfilt` and cut back to the record's samples. Filtering
    twice squares the magnitude: the gain is ``|H(f)|^2``, 1/2 at each corner (-6 dB), and the
    phase is zero.

    Parameters
    ----------
    acc : array_like, shape (n,)
        Acceleration [m/s^2].
    dt : float
        Sample interval [s].
    low : float or None
        High-pass corner [Hz] (default 0.1 Hz); None for no high-pass.
    high : float or None
        Low-pass corner [Hz] (default 25 Hz, the band a large table reproduces); it must be
        below the Nyquist frequency 1/(2 dt); None for no low-pass.
    order : int
        Order of each Butterworth stage [-] (default 4; 8 in effect after the two passes).
    taper : float
        Fraction of the record tapered at each end [-], in [0, 0.5] (default 0.02: 1.1 s of
        El Centro 1940, whose strong motion starts within 2 s; 0.05 would cut 13 % off its
        spectrum near 0.25 s).

    Returns
    -------
    numpy.ndarray, shape (n,)
        Filtered acceleration [m/s^2].
    """
    from scipy import signal  # imported here: scipy.signal costs 0.5 s at import

    step, a = _history(acc, dt, "bandpass", min_samples=2)
    nyquist = 0.5 / step
    for label, corner in (("low", low), ("high", high)):
        if corner is not None and not (math.isfinite(corner) and 0.0 < corner < nyquist):
            raise RecordError(
                f"bandpass: {label}={corner!r} Hz must be > 0 and below the Nyquist frequency "
                f"{nyquist:g} Hz (dt={step:g} s); pass {label}=None to omit that stage"
            )
    if low is not None and high is not None and not low < high:
        raise RecordError(f"bandpass: low={low!r} Hz must be below high={high!r} Hz")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise RecordError(f"bandpass: order={order!r} must be an integer >= 1")
    if not (math.isfinite(taper) and 0.0 <= taper <= 0.5):
        raise RecordError(f"bandpass: taper={taper!r} must be a fraction in [0, 0.5]")
    if low is None and high is None:
        return a.copy()
    if low is None:
        sos = signal.butter(order, high, btype="lowpass", fs=1.0 / step, output="sos")
    elif high is None:
        sos = signal.butter(order, low, btype="highpass", fs=1.0 / step, output="sos")
    else:
        sos = signal.butter(order, (low, high), btype="bandpass", fs=1.0 / step, output="sos")
    pad = int(math.ceil(1.5 * order / (low if low is not None else high) / step))
    padded = np.concatenate([np.zeros(pad), a * signal.windows.tukey(a.size, 2.0 * taper),
                             np.zeros(pad)])
    return signal.sosfiltfilt(sos, padded, padtype=None)[pad:pad + a.size]


def resample(record, dt, *, max_denominator=1000) -> Record:
    """The record on a new sample interval, by polyphase FIR resampling (anti-aliased).

    The ratio ``record.dt / dt`` is taken as a fraction up/down with down <= `max_denominator`
    and must reproduce `dt` to 1e-9 relative; `scipy.signal.resample_poly` then low-passes at
    the smaller of the two Nyquist frequencies (Kaiser window), so content above the new
    Nyquist frequency is removed, not folded back.

    Parameters
    ----------
    record : Record
    dt : float
        New sample interval [s].
    max_denominator : int
        Largest up or down factor tried [-].

    Returns
    -------
    Record
        ``ceil(n up / down)`` samples at `dt`, first sample at t = 0.
    """
    from scipy import signal  # imported here: scipy.signal costs 0.5 s at import

    from fractions import Fraction

    if not isinstance(record, Record):
        raise TypeError(f"resample: record must be a Record, got {type(record).__name__}")
    step = _check_dt(dt, "resample")
    ratio = Fraction(record.dt / step).limit_denominator(max_denominator)
    up, down = ratio.numerator, ratio.denominator
    if up == 0 or up > max_denominator or abs(record.dt * down / up - step) > 1e-9 * step:
        raise RecordError(
            f"resample: dt={step!r} s is not a simple fraction of the record's dt={record.dt!r} s "
            f"(factors up to {max_denominator})"
        )
    acc = signal.resample_poly(record.acc, up, down) if (up, down) != (1, 1) else record.acc
    name = f"{record.name} @dt={step:g}s" if record.name else f"@dt={step:g}s"
    return Record(step, acc, name=name, source=record.source)


def scaled_to_pga(record, pga) -> Record:
    """The record scaled so that its peak ground acceleration is `pga` [m/s^2] (> 0)."""
    if not isinstance(record, Record):
        raise TypeError(f"scaled_to_pga: record must be a Record, got {type(record).__name__}")
    if not (isinstance(pga, (int, float)) and math.isfinite(pga) and pga > 0.0):
        raise RecordError(f"scaled_to_pga: pga={pga!r} must be a finite number > 0 [m/s^2]")
    if record.pga == 0.0:
        raise RecordError(f"scaled_to_pga: record {record.name!r} is all zeros; it cannot be scaled")
    return record.scaled(pga / record.pga)


def response_spectrum(acc, dt, periods, *, damping=0.05) -> np.ndarray:
    """Pseudo-acceleration response spectrum ``PSA(T) = w^2 max_t |u(t)|``, w = 2 pi / T.

    u is the relative displacement of a linear oscillator ``u'' + 2 z w u' + w^2 u = -a_g(t)``
    at rest before the record. The excitation is taken piecewise linear between samples (zero
    before t = 0, rising to acc[0] over the step before) and the oscillator is advanced by the
    exact solution over each step (Nigam & Jennings 1969): ``x_{k+1} = Phi x_k + B0 a_k +
    B1 a_{k+1}`` with ``Phi = exp(F dt)`` and B0, B1 from the integrals of Phi against the
    linear ramp. That recurrence is a second-order IIR filter of u, run by
    `scipy.signal.lfilter` (compiled loop over time, one call per period). The peak is taken
    over the record's duration.

    Parameters
    ----------
    acc : array_like, shape (n,)
        Ground acceleration [m/s^2].
    dt : float
        Sample interval [s].
    periods : array_like, shape (n_periods,)
        Oscillator periods [s], > 0.
    damping : float
        Fraction of critical damping z [-], in [0, 1) (default 0.05).

    Returns
    -------
    numpy.ndarray, shape (n_periods,)
        PSA [m/s^2].
    """
    from scipy import signal  # imported here: scipy.signal costs 0.5 s at import

    step, a = _history(acc, dt, "response_spectrum")
    T = np.atleast_1d(np.asarray(periods, dtype=float))
    if T.ndim != 1 or not np.all(np.isfinite(T) & (T > 0.0)):
        raise RecordError(f"response_spectrum: periods must be finite and > 0 [s], got {periods!r}")
    if not (math.isfinite(damping) and 0.0 <= damping < 1.0):
        raise RecordError(f"response_spectrum: damping={damping!r} must be in [0, 1)")
    b, den = _oscillator_filters(2.0 * np.pi / T, damping, step)
    peak = np.array([np.abs(signal.lfilter(b[i], den[i], a)).max() for i in range(T.size)])
    return (2.0 * np.pi / T) ** 2 * peak


def _oscillator_filters(w, z, h):
    """IIR coefficients (numerator, denominator), each (n_periods x 3), of the exact
    piecewise-linear recurrence of u for ground acceleration input (see `response_spectrum`)."""
    wd = w * np.sqrt(1.0 - z * z)
    e = np.exp(-z * w * h)
    cs, sn = np.cos(wd * h), np.sin(wd * h)
    # Phi = exp(F h), F = [[0, 1], [-w^2, -2 z w]]
    p11 = e * (cs + z * w / wd * sn)
    p12 = e * sn / wd
    p21 = -e * w * w / wd * sn
    p22 = e * (cs - z * w / wd * sn)
    # J0 g = F^-1 (Phi - I) g and J1 g = F^-1 (J0 g - h g), g = (0, -1), F^-1 = [[-2zw, -1], [w^2, 0]] / w^2
    def f_inv(v1, v2):
        return (-2.0 * z * w * v1 - v2) / w**2, v1

    j0 = f_inv(-p12, 1.0 - p22)
    j1 = f_inv(j0[0], j0[1] + h)
    b1 = (j1[0] / h, j1[1] / h)             # weight of a_{k+1}
    b0 = (j0[0] - b1[0], j0[1] - b1[1])     # weight of a_k
    numerator = np.column_stack([b1[0], b0[0] - p22 * b1[0] + p12 * b1[1],
                                 p12 * b0[1] - p22 * b0[0]])
    denominator = np.column_stack([np.ones_like(w), -(p11 + p22), p11 * p22 - p12 * p21])
    return numerator, denominator
