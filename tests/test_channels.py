"""The channel registry (`twin.channels`) against the histories runs really have: every
channel a run of a facility writes is in the registry with the unit it is written in, and
nothing else is; the name-only lookup agrees with the per-facility registry."""
import numpy as np
import pytest

import twin
from twin import channels as registry
from twin.specimens import ShearFrame, Cantilever

from conftest import record_head


def _runs(eucentre):
    record = record_head(1.0)
    frame = eucentre.with_specimen(ShearFrame(masses=(8e3, 6e3), stiffnesses=(4e7, 3e7), damping_ratio=0.02))
    pier = eucentre.with_specimen(Cantilever(mass=5e3, height=3.0, stiffness=2e8, damping_ratio=0.02))
    return {"stroke": (eucentre, twin.simulate(eucentre, record, drive="stroke"), False),
            "servo": (eucentre, twin.simulate(eucentre, record, drive="servo"), True),
            "frame": (frame, twin.simulate(frame, record), False),
            "pier": (pier, twin.simulate(pier, record), False)}


@pytest.fixture(scope="module")
def runs(eucentre):
    return _runs(eucentre)


@pytest.mark.parametrize("case", ["stroke", "servo", "frame", "pier"])
def test_every_channel_of_a_run_is_its_history(runs, case):
    # the registry's sources against the run's own arrays, read here without the registry
    facility, result, servo = runs[case]
    channels = result.channels()
    assert list(channels) == list(registry.channels(facility, servo=servo))
    n = result.t.size
    assert all(values.shape == (n,) for values, _ in channels.values())
    np.testing.assert_array_equal(channels["Q4"][0], result.q[:, 3] - result.equilibrium[3])
    np.testing.assert_array_equal(channels["Q3_ddot"][0], result.qdd[:, 2])
    np.testing.assert_array_equal(channels["B_acc_y"][0], result.sensors["B"].acceleration[:, 1])
    np.testing.assert_array_equal(channels["table_acc_x"][0], result.table_acceleration[:, 0])
    assert channels["Q3_dot"][1] == "rad/s" and channels["reference_stroke"][1] == "m"
    if servo:
        np.testing.assert_array_equal(channels["valve_command"][0], result.servo.command)
    if facility.structure is not None:
        last = len(facility.structure.joints)
        np.testing.assert_array_equal(channels[f"floor_{last}_acc"][0], result.specimen_response.floor_acceleration[:, -1])
        assert channels["specimen_moment"][1] == "N m"


def test_a_run_written_as_csv_reads_back_through_the_names_alone(runs, tmp_path):
    # read_measurements knows no facility: each column's dimension comes from its name
    facility, result, _ = runs["frame"]
    path = result.to_csv(tmp_path / "response.csv")
    data = twin.read_measurements(path)
    for name, (values, unit) in result.channels().items():
        if registry.dimension(name) is not None:
            np.testing.assert_allclose(data.channels[name], values, rtol=1e-9, atol=1e-300)
            assert data.units[name] == unit


@pytest.mark.parametrize("case", ["stroke", "servo", "frame", "pier"])
def test_name_alone_gives_each_channels_dimension(runs, case):
    facility, _, servo = runs[case]
    for channel in registry.channels(facility, servo=servo).values():
        if channel.name.startswith(("storey_", "rocking")) and "force" not in channel.name:
            continue  # a specimen joint's own name says nothing of its dimension
        assert registry.dimension(channel.name) == channel.dimension, channel.name


def test_dimension_of_names_no_channel_has():
    for name in ("A_acc_z", "Q5", "table_acc", "floor_x_disp", "pressure"):
        assert registry.dimension(name) is None, name
    assert registry.dimension("t") == "time"


def test_coordinates_name_the_specimen_joints_with_their_units(eucentre):
    pier = eucentre.with_specimen(Cantilever(mass=5e3, height=3.0, stiffness=2e8, damping_ratio=0.02))
    assert [(c.name, c.unit) for c in registry.channels(pier).values()][:6] == [
        ("Q1", "m"), ("Q1_dot", "m/s"), ("Q1_ddot", "m/s^2"), ("Q2", "m"), ("Q2_dot", "m/s"), ("Q2_ddot", "m/s^2")]
    assert [(n, u) for n, u in twin.coordinates.coordinates(pier)] == [
        ("Q1", "m"), ("Q2", "m"), ("Q3", "rad"), ("Q4", "m"), ("rocking", "rad")]
