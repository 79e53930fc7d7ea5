"""Files: writing them atomically (a failed write never leaves a half-written or half-replaced
file) and reading the TOML files the model is described in (facility and specimen files)."""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from .errors import FacilityError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["QUANTITY_KEYS", "check_keys", "check_source", "package_version", "read_toml", "tomllib", "write_atomic",
           "write_together"]


def package_version() -> str:
    """The installed twin's version, as the files it writes record it."""
    from importlib import metadata

    try:
        return metadata.version("twin")
    except metadata.PackageNotFoundError:
        return "(not installed)"


def read_toml(path, what: str) -> dict:
    """The TOML file ``path`` as a dict; a `twin.FacilityError` naming the file and ``what`` it
    is (e.g. "facility file") when it cannot be read, is not UTF-8 or is not TOML. A UTF-8 byte
    order mark (an editor's on Windows) reads as the file without it."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            return tomllib.loads(f.read().decode("utf-8").removeprefix("\ufeff"))
    except OSError as err:
        raise FacilityError(f"{path}: cannot read the {what} ({err.strerror})") from None
    except tomllib.TOMLDecodeError as err:
        raise FacilityError(f"{path}: malformed TOML ({err})") from None
    except UnicodeDecodeError as err:
        raise FacilityError(f"{path}: not a UTF-8 text file (byte {err.start}), so not TOML") from None


QUANTITY_KEYS = ("value", "unit", "source")
"""The keys of a quantity's table in a facility or specimen file."""


def check_keys(node, allowed, where, path):
    """A table ``node`` of the file ``path`` has only the keys ``allowed``; the unknown ones are
    named with their dotted prefix ``where`` (``"servo.flow_gain."``)."""
    unknown = sorted(set(node) - set(allowed)) if isinstance(node, dict) else []
    if unknown:
        raise FacilityError(f"{path}: unknown field(s) {', '.join(repr(f'{where}{k}') for k in unknown)} "
                            f"(expected some of {sorted(allowed)})")


def check_source(table, field, path):
    """A table's optional ``source`` (where its numbers come from) is text."""
    source = table.get("source") if isinstance(table, dict) else None
    if source is not None and not isinstance(source, str):
        raise FacilityError(f"{path}: field '{field}.source' = {source!r} must be a string (where the numbers "
                            "come from)")


def check_quantity(node, field, path) -> dict:
    """The quantity table ``node`` at ``field`` of the file ``path``: a table with ``value`` and
    only `QUANTITY_KEYS`, its source text."""
    if not isinstance(node, dict) or "value" not in node:
        raise FacilityError(f"{path}: field '{field}' must be a table with 'value' (and 'unit', 'source')")
    check_keys(node, QUANTITY_KEYS, f"{field}.", path)
    check_source(node, field, path)
    return node


def write_atomic(path, write, *, binary: bool = False) -> Path:
    """Call ``write(file)`` on a temporary file beside ``path`` (text, UTF-8; ``binary``: a binary
    file open for reading too, as h5py wants one), then move it into place: a failed write never
    leaves a half-written ``path``."""
    return write_together({path: write}, binary=(path,) if binary else ())[0]


def write_together(writers, *, binary=()) -> list:
    """`write_atomic` for several files (path -> write function; ``binary``: those of the paths
    written as binary files): every file is written to its temporary first, and only then are
    they moved into place, so a failure in any of them leaves none of them new."""
    binary = {Path(p) for p in binary}
    umask = os.umask(0)
    os.umask(umask)
    written = []
    try:
        for path, write in writers.items():
            path = Path(path)
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
            written.append((tmp, path))
            with (os.fdopen(fd, "w+b") if path in binary else os.fdopen(fd, "w", encoding="utf-8", newline="")) as f:
                write(f)
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual permissions
        for tmp, path in written:
            os.replace(tmp, path)
    except BaseException:
        for tmp, _ in written:
            if os.path.exists(tmp):
                os.unlink(tmp)
        raise
    return [path for _, path in written]
