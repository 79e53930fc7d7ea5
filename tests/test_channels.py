"""The channel registry (`twin.channels`) against the histories runs really have: every
channel a run of a facility writes is in the registry with the unit it is written in, and
nothing else is; the name-only lookup agrees with the per-facility registry."""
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
def test_registry_lists_exactly_the_channels_a_run_writes(runs, case):
    facility, result, servo = runs[case]
    written = {name: unit for name, (_, unit) in result.channels().items()}
    listed = registry.channels(facility, servo=servo)
    assert list(listed) == list(written)
    assert {n: c.unit for n, c in listed.items()} == written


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
    assert [(c.name, c.unit) for c in registry.coordinates(pier)] == [
        ("Q1", "m"), ("Q2", "m"), ("Q3", "rad"), ("Q4", "m"), ("rocking", "rad")]
