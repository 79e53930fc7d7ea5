"""Sweeps: a process pool and a Dask cluster give the same table as serial runs; a failed run
keeps its row and its message."""
import math

import numpy as np
import pytest

import twin
from twin.analysis.calibration import run_with
from twin.analysis.sweep import Sweep, grid_points, random_points, sweep
from twin.records import Record

CHANNELS = ("B_acc_x", "Q3")


EUCENTRE = twin.Facility.eucentre()
_FULL = twin.el_centro()
RECORD = Record(dt=_FULL.dt, acc=_FULL.acc[:201], name=f"{_FULL.name} (0-2 s)", source=_FULL.source)


def serial_peaks(point):
    channels = run_with(EUCENTRE, RECORD, point).channels()
    return [float(channels[c][0].max()) for c in CHANNELS]


def test_process_pool_sweep_matches_serial_runs_and_keeps_failures():
    grid = {"vertical_stiffness": [0.5, 2.0], "stiffness_tilt": [0.0, 0.5, 3.0]}  # tilt 3 fails
    runs = sweep(EUCENTRE, grid, RECORD, channels=CHANNELS, progress=False)
    assert isinstance(runs, Sweep) and isinstance(twin.sweep(EUCENTRE, {}, RECORD, progress=False), Sweep)
    table = runs.table()
    points = grid_points(grid)
    assert list(runs.points) == points and runs.parameters == ("vertical_stiffness", "stiffness_tilt")
    assert list(runs.failed) == [p["stiffness_tilt"] == 3.0 for p in points]
    assert np.all(runs.wall_times[~runs.failed] > 0) and runs.maximum.shape == (6, len(CHANNELS))
    assert len(table["error"]) == len(points) == 6
    for i, point in enumerate(points):
        assert table["vertical_stiffness"][i] == point["vertical_stiffness"]
        if point["stiffness_tilt"] == 3.0:
            assert "stiffness_tilt = 3.0 must be in [-1, 1]" in table["error"][i]
            assert math.isnan(table["B_acc_x.max"][i])
        else:
            assert table["error"][i] == ""
            # the same deterministic computation in another process: identical bits
            assert [table[f"{c}.max"][i] for c in CHANNELS] == serial_peaks(point)
    text = runs.format(columns=["vertical_stiffness", "B_acc_x.max", "error"])
    assert text.splitlines()[0].split() == ["vertical_stiffn", "B_acc_x.max", "error"] and len(text.splitlines()) == 7
    with pytest.raises(ValueError, match="columns: 'nonsense' is not a column"):
        runs.format(columns=["nonsense"])


def test_dask_cluster_executor_gives_the_same_table():
    distributed = pytest.importorskip("distributed")
    parameters = {"horizontal_damping": (0.5, 1.5)}
    # one worker process of one thread: the runs still go through Dask to another process, and the
    # cluster takes no more than its share of the cores beside the test suite's own workers
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        table = sweep(EUCENTRE, parameters, RECORD, executor=client.get_executor(), samples=3, seed=7,
                      channels=CHANNELS, progress=False).table()
    points = random_points(parameters, 3, seed=7)
    assert list(table["error"]) == ["", "", ""]
    assert np.array_equal(table["horizontal_damping"], [p["horizontal_damping"] for p in points])
    for i, point in enumerate(points):
        assert [table[f"{c}.max"][i] for c in CHANNELS] == serial_peaks(point)


def test_sweep_arguments_are_checked():
    with pytest.raises(ValueError, match="a grid needs a non-empty sequence"):
        grid_points({"scale": 2.0})
    with pytest.raises(ValueError, match="random sampling needs"):
        random_points({"scale": 2.0}, 3)
    with pytest.raises(ValueError, match="samples = 0"):
        random_points({"scale": (1, 2)}, 0)
    runs = sweep(EUCENTRE, {"scale": [1.0]}, RECORD, channels=("nonsense",), progress=False, max_workers=1)
    assert "channel 'nonsense'" in runs.errors[0] and np.isnan(runs.maximum[0, 0])


def test_the_study_functions_are_exported_beside_their_results():
    from twin.analysis import sensitivity as sensitivity_module
    from twin.analysis import sweep as sweep_module

    assert twin.sensitivity is sensitivity_module.sensitivity and twin.Sensitivity is sensitivity_module.Sensitivity
    assert twin.sweep is sweep_module.sweep and twin.Sweep is sweep_module.Sweep
    assert {"sensitivity", "Sensitivity", "sweep", "Sweep"} <= set(twin.__all__)
