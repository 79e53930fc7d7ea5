"""Parameter sweeps: many runs on a process pool, or on any `concurrent.futures.Executor`.

`sweep` runs ``variant(facility, values)`` (see `twin.analysis.calibration`: soil factors,
tilts, ``scale``, initial offsets) for every point of a grid or of a random sample, and
returns a `Sweep`: the points, the peaks of the chosen channels per run, each run's error
("" for a run that worked; a failed run keeps its point, its message and NaN peaks, and the
others go on) and wall time; ``Sweep.table()`` is one table, a dict of columns
(``pandas.DataFrame(sweep.table())`` turns it into a frame).

By default the runs go to a local ``ProcessPoolExecutor`` with 2 workers; pass any executor
to go further, e.g. a Dask cluster's::

    from dask.distributed import Client
    with Client("tcp://scheduler:8786") as client:
        runs = twin.sweep(facility, {"vertical_stiffness": [0.5, 1, 2]}, record,
                          executor=client.get_executor())

Everything sent to a worker must pickle: ``variant`` must be a module-level function (a
`Facility` pickles as its URDF text and values).
"""
from __future__ import annotations

import itertools
import math
import time
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from ..drive import DEFAULT_DRIVE
from .calibration import run_with, soil_variant
from .sensitivity import DEFAULT_CHANNELS

__all__ = ["Sweep", "grid_points", "random_points", "sweep"]


@dataclass(frozen=True)
class Sweep:
    """The runs of a `sweep`, in the order of its points.

    points : (n_runs,) dicts parameter name -> value; parameters : their names; channels :
    names of the tabled `twin.Result.channels`; maximum, minimum : (n_runs x n_channels) each
    channel's peaks per run, in its unit (NaN for a failed run); errors : (n_runs,) str, ""
    for a run that worked; wall_times : (n_runs,) [s].
    """

    points: tuple
    parameters: tuple
    channels: tuple
    maximum: np.ndarray
    minimum: np.ndarray
    errors: tuple
    wall_times: np.ndarray

    def __len__(self) -> int:
        return len(self.points)

    @property
    def failed(self) -> np.ndarray:
        """(n_runs,) bool: the runs that raised."""
        return np.array([e != "" for e in self.errors], dtype=bool)

    def table(self) -> dict:
        """One row per run, as a dict of columns: the parameters, ``<channel>.max`` and
        ``<channel>.min``, ``wall_time_s`` and ``error`` (str)."""
        table = {name: np.array([p[name] for p in self.points]) for name in self.parameters}
        for j, name in enumerate(self.channels):
            table[f"{name}.max"], table[f"{name}.min"] = self.maximum[:, j], self.minimum[:, j]
        table["wall_time_s"] = self.wall_times
        table["error"] = np.array(self.errors, dtype=object)
        return table

    def format(self, *, columns=None) -> str:
        """`table` as aligned text (``columns``: which, default all; an unknown one named)."""
        table = self.table()
        names = list(columns) if columns is not None else list(table)
        for n in names:
            if n not in table:
                raise ValueError(f"columns: {n!r} is not a column of this sweep; have {list(table)}")
        lines = ["".join(f"{n[:15]:>16}" for n in names)]
        for i in range(len(self)):
            cells = []
            for n in names:
                v = table[n][i]
                cells.append(f"{v[:15]:>16}" if isinstance(v, str) else f"{v:>16.5g}")
            lines.append("".join(cells))
        return "\n".join(lines)


def grid_points(parameters: Mapping) -> list:
    """Every combination of ``parameters`` (name -> sequence of values), as dicts."""
    names = list(parameters)
    for name in names:
        values = parameters[name]
        if isinstance(values, (str, bytes)) or not hasattr(values, "__len__") or len(values) == 0:
            raise ValueError(f"parameters[{name!r}] = {values!r}: a grid needs a non-empty sequence of values")
    return [dict(zip(names, map(float, combo))) for combo in itertools.product(*(parameters[n] for n in names))]


def random_points(parameters: Mapping, samples: int, *, seed=0) -> list:
    """``samples`` points drawn uniformly in ``parameters`` (name -> (low, high)), fixed ``seed``."""
    if not (isinstance(samples, int) and samples > 0):
        raise ValueError(f"samples = {samples!r}: must be a positive integer")
    rng = np.random.default_rng(seed)
    columns = {}
    for name, bounds in parameters.items():
        try:
            low, high = (float(v) for v in bounds)
        except (TypeError, ValueError):
            raise ValueError(f"parameters[{name!r}] = {bounds!r}: random sampling needs (low, high)") from None
        if not (math.isfinite(low) and math.isfinite(high) and low <= high):
            raise ValueError(f"parameters[{name!r}] = {bounds!r}: need finite low <= high")
        columns[name] = rng.uniform(low, high, samples)
    return [{n: float(columns[n][i]) for n in columns} for i in range(samples)]


def sweep(facility, parameters: Mapping, record, executor: Executor | None = None, *,
          samples: int | None = None, seed=0, variant: Callable = soil_variant, drive: str = DEFAULT_DRIVE,
          scale: float = 1.0, t_end=None, rtol: float = 1e-6, channels=DEFAULT_CHANNELS,
          max_workers: int = 2, progress: bool = True) -> Sweep:
    """Run the twin at many parameter points; one row per run.

    Parameters
    ----------
    facility : Facility
        The nominal facility ``variant`` starts from.
    parameters : mapping
        name -> sequence of values (a full grid), or, with ``samples``, name -> (low, high).
    record : Record
    executor : concurrent.futures.Executor, optional
        Where the runs go (not shut down here); default a ProcessPoolExecutor of
        ``max_workers`` processes, closed on return.
    samples : int, optional
        Draw this many uniform random points (``seed`` fixes them) instead of a grid.
    variant, drive, scale, t_end, rtol : as `twin.analysis.calibration.run_with`.
    channels : names of `twin.Result.channels` channels whose peaks are tabled.
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    Sweep, its runs in the order of the points.
    """
    points = grid_points(parameters) if samples is None else random_points(parameters, samples, seed=seed)
    options = dict(variant=variant, drive=drive, scale=scale, t_end=t_end, rtol=rtol)
    channels = tuple(channels)
    rows = [None] * len(points)
    owned = executor is None
    pool = ProcessPoolExecutor(max_workers=max_workers) if owned else executor
    try:
        futures = {pool.submit(run_point, facility, record, point, channels, options): i
                   for i, point in enumerate(points)}
        from tqdm import tqdm

        for future in tqdm(as_completed(futures), total=len(futures), disable=not progress,
                           desc="sweep", unit="run"):
            i = futures[future]
            try:
                rows[i] = future.result()
            except Exception as err:  # the worker itself died (e.g. a pickling failure)
                rows[i] = {"error": f"{type(err).__name__}: {err}", "wall_time_s": math.nan, "peaks": {}}
    finally:
        if owned:
            pool.shutdown()
    return _sweep(points, rows, channels)


def run_point(facility, record, point, channels, options) -> dict:
    """One run of a sweep (on a worker): peaks of ``channels``, or the error's message."""
    started = time.perf_counter()
    try:
        result = run_with(facility, record, point, **options)
        available = result.channels()
        peaks = {}
        for name in channels:
            if name not in available:
                raise ValueError(f"channel {name!r}: not a channel of a run; have {sorted(available)}")
            values = available[name][0]
            peaks[name] = (float(values.max()), float(values.min()))
        return {"error": "", "wall_time_s": time.perf_counter() - started, "peaks": peaks}
    except Exception as err:
        return {"error": f"{type(err).__name__}: {err}", "wall_time_s": time.perf_counter() - started,
                "peaks": {}}


def _sweep(points, rows, channels) -> Sweep:
    peaks = np.array([[r["peaks"].get(name, (math.nan, math.nan)) for name in channels] for r in rows],
                     dtype=float).reshape(len(rows), len(channels), 2)
    return Sweep(points=tuple(points), parameters=tuple(points[0]) if points else (), channels=channels,
                 maximum=peaks[:, :, 0], minimum=peaks[:, :, 1], errors=tuple(r["error"] for r in rows),
                 wall_times=np.array([r["wall_time_s"] for r in rows], dtype=float))
