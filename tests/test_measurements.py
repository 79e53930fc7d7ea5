"""twin.units, the one table of units: the measurement reader, the records' PEER header, the
paper's tables and the plots convert through it, against factors written out here."""
import math

import numpy as np
import pytest

import twin
from twin import units
from twin.measurements import MeasurementError, read_measurements
from twin.records import read_record


def test_gravity_is_one_constant():
    assert units.G == 9.80665  # CGPM 1901
    assert twin.records.G is units.G and units.UNITS["g"].factor is units.G


@pytest.mark.parametrize("text, dimension, factor", [
    ("mm", "length", 1e-3), ("g", "acceleration", 9.80665), ("gal", "acceleration", 0.01),
    ("cm/s/s", "acceleration", 0.01), (" kNm ", "moment", 1e3), ("deg/s", "angular velocity", math.pi / 180),
    ("bar", "pressure", 1e5), ("l/min", "flow", 1e-3 / 60),
])
def test_unit_lookup(text, dimension, factor):
    found = units.unit(text)
    assert found.dimension == dimension and found.factor == pytest.approx(factor, rel=1e-15)
    assert units.SI[dimension] in units.UNITS and units.UNITS[units.SI[dimension]].factor == 1.0
    assert units.unit("furlong") is None


def test_measurements_and_records_convert_through_the_same_table(tmp_path):
    csv = tmp_path / "m.csv"
    csv.write_text("t [ms],A_acc_x [cm/s/s],Q4 [um]\n0,1,2\n10,3,4\n")
    m = read_measurements(csv)
    np.testing.assert_allclose(m.t, [0.0, 0.01])
    np.testing.assert_allclose(m.channels["A_acc_x"], [0.01, 0.03])
    np.testing.assert_allclose(m.channels["Q4"], [2e-6, 4e-6])
    at2 = tmp_path / "r.AT2"
    for spelled, factor in (("G", 9.80665), ("CM/SEC/SEC", 0.01), ("M/S**2", 1.0)):
        at2.write_text(f"PEER\ntitle\nACCELERATION TIME SERIES IN UNITS OF {spelled}\nNPTS=   3, DT=   .0100 SEC\n"
                       "0.1 0.2 0.3\n")
        np.testing.assert_allclose(read_record(at2).acc, factor * np.array([0.1, 0.2, 0.3]), rtol=1e-15)
    at2.write_text("PEER\ntitle\nACCELERATION TIME SERIES IN UNITS OF MM\nNPTS=   3, DT=   .0100 SEC\n0 0 0\n")
    with pytest.raises(twin.records.RecordError, match=r"r\.AT2, line 3: unknown units 'MM'"):
        read_record(at2)  # a length is no acceleration
    csv.write_text("t [s],A_acc_x [furlong/s^2]\n0,1\n1,2\n")
    with pytest.raises(MeasurementError, match=r"m\.csv: column 'A_acc_x': unknown unit 'furlong/s\^2'"):
        read_measurements(csv)


def test_paper_tables_in_si():
    peaks = twin.tracking.paper_peaks()
    velocity = peaks["table_3"]
    assert velocity["quantity"] == "velocity" and velocity["unit"] == "m/s"
    import tomllib
    from importlib import resources
    raw = tomllib.loads((resources.files("twin") / "data" / "paper_peaks.toml").read_text())["table_3"]
    column, values = next(iter(raw["horizontal"].items()))
    assert raw["unit"] == "mm/s"
    np.testing.assert_allclose(velocity["horizontal"][column], 1e-3 * np.array(values))
