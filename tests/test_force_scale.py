"""`actuator_force_scale` follows the reference's baseline choice."""
import pytest

from conftest import record_head
from twin.planning import actuator_force_scale
from twin.records import RecordError, baseline_correct


def test_force_scale_without_baseline_uses_the_record_as_given(eucentre):
    record = record_head(8)
    # with baseline=None the reference is the record itself: its peak is the record's PGA
    scale = actuator_force_scale(eucentre, record, 1.5e6, baseline=None)
    assert scale * eucentre.table_mass * record.pga == pytest.approx(1.5e6, rel=1e-14)
    corrected_peak = abs(baseline_correct(record.acc, record.dt)).max()
    default = actuator_force_scale(eucentre, record, 1.5e6)
    assert default * eucentre.table_mass * corrected_peak == pytest.approx(1.5e6, rel=1e-14)
    assert default != scale


def test_force_scale_bad_baseline(eucentre):
    with pytest.raises(RecordError, match=r"^reference_motion: baseline='raw' must be one of "):
        actuator_force_scale(eucentre, record_head(2), 1e6, baseline="raw")
