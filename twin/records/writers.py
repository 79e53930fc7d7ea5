"""Writing ground-motion records in the formats `twin.read_record` reads.

- `write_at2`: a PEER ``.AT2`` file (NGA-West2 header: 4 lines, ``NPTS=..., DT=... SEC``),
  acceleration in m/s^2 (``UNITS OF M/S^2``, which `read_record` converts by 1), each value with
  17 significant digits so that `read_record` gives back exactly the same floats and dt;
- `write_csv`: two columns ``time [s], acc [m/s^2]`` with a ``#`` comment header.

Both write atomically (`twin.files.write_atomic`): a failed write leaves no half-written file.
"""
from __future__ import annotations

from pathlib import Path

from ..files import write_atomic
from .readers import Record, RecordError

__all__ = ["at2_text", "csv_text", "write_at2", "write_csv"]

AT2_VALUES_PER_LINE = 5
"""Values per data line of a written ``.AT2`` file (PEER's own files have 5)."""


def _single_line(text: str, what: str) -> str:
    line = " ".join(str(text).split())
    if not line:
        raise RecordError(f"write_at2: {what} is empty; a PEER title line needs text")
    return line


def write_at2(record: Record, path, *, title: str | None = None, description: str | None = None) -> Path:
    """Write ``record`` as a PEER ``.AT2`` file at ``path`` (`at2_text`, atomically); returns the path."""
    text = at2_text(record, title=title, description=description)
    return write_atomic(path, lambda f: f.write(text))


def at2_text(record: Record, *, title: str | None = None, description: str | None = None) -> str:
    """``record`` as the text of a PEER ``.AT2`` file.

    Parameters
    ----------
    record : Record
    title : str, optional
        Line 2, which `read_record` takes as the record's name (default: the record's name, or
        "twin record"); blanks and line breaks are collapsed to one blank.
    description : str, optional
        Line 1 (default: says the file was written by twin).
    """
    if not isinstance(record, Record):
        raise TypeError(f"write_at2: record must be a twin.Record, got {type(record).__name__}")
    title = _single_line(record.name or "twin record" if title is None else title, "title")
    first = _single_line("PEER-format record written by twin (twin.records.write_at2)"
                         if description is None else description, "description")
    values = record.acc.tolist()
    rows = ["".join(f"{v:25.17E}" for v in values[i:i + AT2_VALUES_PER_LINE])
            for i in range(0, len(values), AT2_VALUES_PER_LINE)]
    return "\n".join([first, title, "ACCELERATION TIME SERIES IN UNITS OF M/S^2",
                      f"NPTS= {record.n:d}, DT= {record.dt!r} SEC", *rows]) + "\n"


def write_csv(record: Record, path) -> Path:
    """Write ``record`` as `csv_text` at ``path`` (atomically); returns the path."""
    text = csv_text(record)
    return write_atomic(path, lambda f: f.write(text))


def csv_text(record: Record) -> str:
    """``record`` as two columns ``time [s], acc [m/s^2]`` (17 significant digits);
    `read_record` reads it back (the acceleration exactly, dt to round-off)."""
    if not isinstance(record, Record):
        raise TypeError(f"write_csv: record must be a twin.Record, got {type(record).__name__}")
    name = " ".join(record.name.split())
    lines = [f"# {name}" if name else "# twin record", "# time [s], acc [m/s^2]"]
    lines += [f"{i * record.dt!r},{v!r}" for i, v in enumerate(record.acc.tolist())]
    return "\n".join(lines) + "\n"
