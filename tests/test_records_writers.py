"""`twin.records.write_at2` and `write_csv`: what `twin.read_record` reads back."""
import numpy as np
import pytest

import twin
from twin.records import RecordError, write_at2, write_csv


@pytest.mark.parametrize("dt, factor", [(0.01, 1.0), (0.007, np.pi), (1e-5, -1e-3)])
def test_at2_reads_back_exactly(tmp_path, dt, factor):
    record = twin.Record(dt, twin.el_centro().acc[:1003] * factor, name="a  title\nover lines")
    back = twin.read_record(write_at2(record, tmp_path / "r.AT2"))
    assert back.dt == record.dt and np.array_equal(back.acc, record.acc)
    assert back.name == "a title over lines"
    lines = (tmp_path / "r.AT2").read_text().splitlines()
    assert lines[2] == "ACCELERATION TIME SERIES IN UNITS OF M/S^2" and lines[3] == f"NPTS= 1003, DT= {dt!r} SEC"
    assert len(lines) == 4 + 201  # five values a line


def test_csv_reads_back(tmp_path):
    record = twin.el_centro()
    back = twin.read_record(write_csv(record, tmp_path / "r.csv"))
    assert np.array_equal(back.acc, record.acc) and back.dt == pytest.approx(record.dt, rel=1e-12)


def test_writers_refuse_what_is_not_a_record(tmp_path):
    with pytest.raises(TypeError, match="twin.Record"):
        write_at2(np.zeros(4), tmp_path / "r.AT2")
    with pytest.raises(TypeError, match="twin.Record"):
        write_csv([0.0, 1.0], tmp_path / "r.csv")
    with pytest.raises(RecordError, match="title"):
        write_at2(twin.Record(0.01, [0.0, 1.0]), tmp_path / "r.AT2", title="  ")
