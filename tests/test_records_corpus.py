"""Record files broken the way users break them, and accelerations no ground motion has.

Each file of the corpus is written into tmp_path; every one either reads to the numbers
written into it (checked against the values typed here, not against twin's parser) or is
refused with a RecordError whose whole message is asserted: file, line or field, value.
"""
import re

import numpy as np
import pytest

from twin.records import MAX_GROUND_ACCELERATION, Record, RecordError, read_record

G_STD = 9.80665  # standard gravity [m/s^2], written out so that a wrong G in twin fails
TITLE = "Test title"
VALUES = [0.01, 0.02, -0.03, 0.04, 0.05, -0.06, 0.07, 0.08]  # in the file's units
DATA = [" .1000000E-01  .2000000E-01 -.3000000E-01  .4000000E-01  .5000000E-01",
        " -.6000000E-01  .7000000E-01  .8000000E-01"]


def peer(data=DATA, *, npts=8, dt=".0100", units="G"):
    """Text of a PEER NGA-West2 .AT2 file."""
    return "\n".join(["PEER NGA STRONG MOTION DATABASE RECORD", TITLE,
                      f"ACCELERATION TIME SERIES IN UNITS OF {units}",
                      f"NPTS=  {npts}, DT=  {dt} SEC,", *data]) + "\n"


COLUMNS = "0.0 0.1\n0.01 0.2\n0.02 0.3\n"

# name -> (file text, factor from the file's values to [m/s^2]) for files read as written
READ = {
    "windows_line_endings": (peer().replace("\n", "\r\n"), G_STD),
    "old_mac_line_endings": (peer().replace("\n", "\r"), G_STD),
    "commas_between_values": (peer([", ".join(line.split()) for line in DATA]), G_STD),
    "tabs_between_values": (peer(["\t".join(line.split()) for line in DATA]), G_STD),
    "fortran_d_exponent": (peer([line.replace("E", "D") for line in DATA]), G_STD),
    "byte_order_mark": ("\ufeff" + peer(), G_STD),
    "blank_lines_after_data": (peer(DATA + ["", "   "]), G_STD),
    "units_cm_s2": (peer(units="CM/S^2"), 0.01),
    "units_cm_sec_sec": (peer(units="CM/SEC/SEC"), 0.01),
    "units_gal": (peer(units="GAL"), 0.01),
    "units_lower_case_g": (peer(units="g"), G_STD),
    "units_fortran_power": (peer(units="M/S**2"), 1.0),
    "units_m_s2": (peer(units="M/S^2"), 1.0),
}

# name -> (two-column text, dt [s], acc [m/s^2])
READ_COLUMNS = {
    "columns_windows_line_endings": (COLUMNS.replace("\n", "\r\n"), 0.01, [0.1, 0.2, 0.3]),
    "columns_semicolons": (COLUMNS.replace(" ", ";"), 0.01, [0.1, 0.2, 0.3]),
    "columns_mixed_separators": ("0.0, 0.1\n0.01\t0.2\n0.02 ;0.3\n", 0.01, [0.1, 0.2, 0.3]),
    "columns_trailing_commas": ("0.0, 0.1,\n0.01, 0.2,\n", 0.01, [0.1, 0.2]),
    "columns_byte_order_mark": ("\ufeff" + COLUMNS, 0.01, [0.1, 0.2, 0.3]),
    "columns_fortran_d_exponent": ("0.0 1.0D-01\n0.01 2.0d-01\n", 0.01, [0.1, 0.2]),
    "columns_comments": ("# time [s], acc [m/s^2]\n0.0 0.1  # first\n\n0.01 0.2\n", 0.01, [0.1, 0.2]),
    "columns_start_late": ("5.0 0.1\n5.5 0.2\n6.0 0.3\n", 0.5, [0.1, 0.2, 0.3]),
}

# name -> (file text, message after "<path>")
REFUSED = {
    "empty": ("", ": file is empty"),
    "blanks_only": ("  \n\n \t\n", ": file is empty"),
    "header_only": (peer([]), ": header says NPTS=8 but the file holds 0 values (truncated file?)"),
    "npts_larger_than_data": (peer(npts=10),
                              ": header says NPTS=10 but the file holds 8 values (truncated file?)"),
    "npts_smaller_than_data": (peer(npts=5), ": header says NPTS=5 but the file holds 8 values "
                                             "(extra values after the data?)"),
    "npts_not_whole": (peer(npts="8.0"), ", line 4: NPTS='8.0' is not a whole number"),
    "npts_negative": (peer(npts=-8), ", line 4: NPTS=-8 but a record needs at least 2 samples"),
    "single_sample": (peer([" .1000000E-01"], npts=1),
                      ", line 4: NPTS=1 but a record needs at least 2 samples"),
    "dt_zero": (peer(dt="0.0"), ", line 4: DT=0.0 must be finite and > 0 [s]"),
    "dt_negative": (peer(dt="-.01"), ", line 4: DT=-.01 must be finite and > 0 [s]"),
    "dt_nan": (peer(dt="NaN"), ", line 4: DT=NaN must be finite and > 0 [s]"),
    "dt_infinite": (peer(dt="inf"), ", line 4: DT=inf must be finite and > 0 [s]"),
    "dt_missing": (peer(dt=""), ", line 4: DT='' is not a number [s]"),
    "word_mid_data": (peer([DATA[0], " -.6000000E-01  abc  .8000000E-01"]),
                      ", line 6: cannot read 'abc' as a number"),
    "nan_mid_data": (peer([DATA[0], " -.6000000E-01  NaN  .8000000E-01"]),
                     ", line 6: value 'NaN' is not finite"),
    "inf_mid_data": (peer([DATA[0], " -.6000000E-01  -inf  .8000000E-01"]),
                     ", line 6: value '-inf' is not finite"),
    "overflowing_value": (peer([DATA[0], " -.6000000E-01  1E400  .8000000E-01"]),
                          ", line 6: value '1E400' is not finite"),
    "values_run_together": (peer([DATA[0].replace(" -", "-"), DATA[1]]),
                            ", line 5: cannot read '.2000000E-01-.3000000E-01' as a number "
                            "(two values run together?)"),
    "trailing_junk": (peer(DATA + ["END OF DATA"]), ", line 7: cannot read 'END' as a number"),
    "units_unknown": (peer(units="FT/S^2"), ", line 3: unknown units 'FT/S^2' in 'ACCELERATION "
                      "TIME SERIES IN UNITS OF FT/S^2' (known: G, GAL, CM/S/S, CM/S^2, M/S/S, M/S^2)"),
    "sixty_g": (peer([DATA[0], " -.6000000E-01  60.0  .8000000E-01"]),
                ": Record acc[6] (t=0.06 s) = 588.399 m/s^2 (60 g) is beyond any ground motion: "
                "|acc| must be <= 50 g (490.332 m/s^2); wrong units? (1 of 8 samples are beyond)"),
    "columns_uneven_sampling": ("0.0 0.1\n0.01 0.2\n0.025 0.3\n0.03 0.4\n",
                                ", line 3: time column is not uniformly spaced: step 0.015 s "
                                "differs from the mean DT=0.01 s by more than 1e-06 relative"),
    # a time column off by 1e-6: read as 1e-8 s steps, a 0.5 s run asked ~5e7 output samples
    "columns_microseconds": ("0.0 0.1\n1e-08 0.2\n2e-08 0.3\n3e-08 0.4\n",
                             ": Record dt=1e-08 s lies outside the accepted range [1e-05, inf) s: records and "
                             "commands are sampled at 10 kHz or slower; finer than 100 kHz is a time column in "
                             "another unit"),
    "columns_repeated_time": ("0.0 0.1\n0.0 0.2\n0.01 0.3\n",
                              ", line 2: time column must increase, t=0.0 s follows t=0.0 s"),
    "columns_single_sample": ("0.0 0.1\n", ": two-column file needs at least 2 rows 'time acc', "
                                           "found 1"),
    "columns_three": ("0.0 0.1 5\n0.01 0.2 5\n",
                      ", line 1: expected 2 columns 'time acc', got 3: '0.0 0.1 5'"),
    "columns_word_mid_data": ("0.0 0.1\n0.01 x\n0.02 0.3\n", ", line 2: cannot read 'x' as a number"),
    "columns_nan": ("0.0 0.1\n0.01 nan\n0.02 0.3\n", ", line 2: value is not finite: '0.01 nan'"),
    "columns_trailing_junk": (COLUMNS + "end\n", ", line 4: cannot read 'end' as a number"),
    "columns_trailing_number": (COLUMNS + "7\n",
                                ", line 4: expected 2 columns 'time acc', got 1: '7'"),
    "columns_in_cm_s2": ("0.0 12.5\n0.01 -612.0\n0.02 3.0\n",
                         ": Record acc[1] (t=0.01 s) = -612 m/s^2 (-62.41 g) is beyond any ground "
                         "motion: |acc| must be <= 50 g (490.332 m/s^2); wrong units? "
                         "(1 of 3 samples are beyond)"),
    "columns_header_without_hash": ("time acc\n" + COLUMNS,
                                    ", line 1: unrecognised format: 'time acc' is neither a PEER "
                                    ".AT2 header (no NPTS/DT in the first 4 lines) nor a row of "
                                    "two numbers 'time acc' (comments start with '#')"),
}


@pytest.mark.parametrize("case", sorted(READ))
def test_peer_variants_read_to_the_numbers_written(tmp_path, case):
    text, factor = READ[case]
    path = tmp_path / f"{case}.AT2"
    path.write_bytes(text.encode("utf-8"))
    rec = read_record(path)
    assert (rec.n, rec.dt, rec.name) == (8, 0.01, TITLE)
    np.testing.assert_array_equal(rec.acc, np.array(VALUES) * factor)


@pytest.mark.parametrize("case", sorted(READ_COLUMNS))
def test_two_column_variants_read_to_the_numbers_written(tmp_path, case):
    text, dt, acc = READ_COLUMNS[case]
    path = tmp_path / f"{case}.txt"
    path.write_bytes(text.encode("utf-8"))
    rec = read_record(path)
    assert rec.dt == pytest.approx(dt, rel=1e-12)
    np.testing.assert_array_equal(rec.acc, acc)


def test_latin1_title_read(tmp_path):
    path = tmp_path / "latin1.AT2"
    path.write_bytes(peer().replace(TITLE, "Sismo de M\xe9xico").encode("latin-1"))
    assert read_record(path).name == "Sismo de M\xe9xico"


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_malformed_files_refused_with_file_field_and_value(tmp_path, case):
    text, message = REFUSED[case]
    path = tmp_path / f"{case}.txt"
    path.write_bytes(text.encode("utf-8"))
    with pytest.raises(RecordError) as info:
        read_record(path)
    assert str(info.value) == f"{path}{message}"


# --------------------------------------------------------------------------- 50 g


def test_limit_is_fifty_standard_g():
    assert MAX_GROUND_ACCELERATION == 50 * G_STD


def test_constructor_refuses_beyond_fifty_g():
    dt = 0.02
    acc = np.zeros(10)
    acc[3] = -51 * G_STD
    acc[7] = 60 * G_STD
    with pytest.raises(RecordError) as info:
        Record(dt, acc)
    assert str(info.value) == (
        "Record acc[3] (t=0.06 s) = -500.139 m/s^2 (-51 g) is beyond any ground motion: "
        "|acc| must be <= 50 g (490.332 m/s^2); wrong units? (2 of 10 samples are beyond)"
    )
    with pytest.raises(RecordError, match=r"^lab/file\.txt: Record acc\[3\] \(t=0\.06 s\)"):
        Record(dt, acc, source="lab/file.txt")
    with pytest.raises(RecordError, match=r"^'shake': Record acc\[3\] "):
        Record(dt, acc, name="shake")


def test_fifty_g_itself_is_a_record():
    edge = Record(0.01, [0.0, MAX_GROUND_ACCELERATION, -MAX_GROUND_ACCELERATION, 0.0])
    assert edge.pga == MAX_GROUND_ACCELERATION
    with pytest.raises(RecordError, match=r"acc\[1\] \(t=0\.01 s\) = 490\.333 m/s\^2 \(50 g\)"):
        Record(0.01, [0.0, np.nextafter(MAX_GROUND_ACCELERATION, np.inf), 0.0])


def test_scaling_beyond_fifty_g_refused():
    rec = Record(0.01, [0.0, G_STD, 0.0], source="probe")
    assert rec.scaled(50).pga == pytest.approx(MAX_GROUND_ACCELERATION, rel=1e-15)
    with pytest.raises(RecordError, match=r"^probe: Record acc\[1\] \(t=0\.01 s\) = 588\.399 m/s\^2"):
        rec.scaled(60)


def test_boolean_dt_refused():
    with pytest.raises(RecordError, match=r"^Record dt=True is not a number \[s\]$"):
        Record(True, [0.0, 1.0])


def test_a_record_too_short_for_its_baseline_names_the_file(tmp_path):
    """Two samples read, then the baseline's polynomial (degree 6) refused them naming no file."""
    from twin.records import reference_motion

    path = tmp_path / "two.txt"
    path.write_text("0.0 0.1\n0.01 0.2\n")
    record = read_record(path)
    with pytest.raises(RecordError, match=re.escape(f"{path}: baseline_correct: degree=6 needs more than 6 samples, "
                                                    "got 2 (baseline=None")):
        reference_motion(record)
    assert reference_motion(record, baseline=None).acc.size == 2
