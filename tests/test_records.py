"""Tests of twin.records: reading PEER / two-column records, Record, integration,
baseline correction, the reference motion and the bundled El Centro record.

Fixture files are written into pytest's tmp_path from the bundled RSN6 file, so only the
tests of the three shared PEER files need ../shared/records (skipped when it is absent).
"""

import dataclasses
import math
import re
from importlib import resources

import numpy as np
import pytest

from conftest import SHARED_RECORDS
from twin.records import (
    DEFAULT_RECORD_NOTE,
    EL_CENTRO_FILE,
    G,
    Record,
    RecordError,
    ReferenceMotion,
    baseline_correct,
    el_centro,
    integrate,
    read_record,
    reference_motion,
)

G_STD = 9.80665  # standard gravity [m/s^2], written out so that a wrong G in twin fails
SHARED_FILES = [
    # file name, NPTS, DT [s] as printed in each header
    ("RSN6_IMPVALL.I_I-ELC180-hor1.AT2", 5372, 0.01),
    ("RSN1690_NORTH151_SYL090-hor1_AFTERSHOCK.AT2", 1000, 0.02),
    ("RSN753_LOMAP_CLS000-hor1.AT2", 7997, 0.005),
]


def bundled_lines():
    """Lines of the bundled RSN6 file (NGA-West2 header, units of g)."""
    text = (resources.files("twin") / "data" / EL_CENTRO_FILE).read_text()
    return text.splitlines()


def naive_peer(lines):
    """Reference reader, independent of twin.records: title, NPTS, DT, values in g."""
    npts, dt = re.search(r"NPTS=\s*(\d+),\s*DT=\s*([.\d]+)", lines[3]).groups()
    values = [float(tok) for line in lines[4:] for tok in line.split()]
    return lines[1].strip(), int(npts), float(dt), values


def write(tmp_path, name, lines):
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


# --------------------------------------------------------------------------- real PEER files


@pytest.mark.parametrize("fname, npts, dt", SHARED_FILES)
def test_shared_peer_files_read(fname, npts, dt):
    path = SHARED_RECORDS / fname
    if not path.exists():
        pytest.skip(f"{path} not available")
    lines = path.read_text().splitlines()
    title, npts_ref, dt_ref, values = naive_peer(lines)
    assert (npts_ref, dt_ref) == (npts, dt)

    rec = read_record(path)

    assert rec.n == npts
    assert rec.dt == dt
    assert rec.name == title
    assert rec.source == str(path)
    # Both readers parse each decimal token to the correctly rounded double and multiply
    # by the same 9.80665, so the results agree bit for bit.
    np.testing.assert_array_equal(rec.acc, np.array(values) * G_STD)


def test_rsn6_first_value_converted_from_g():
    assert G == G_STD
    rec = el_centro()
    assert rec.acc[0] == float(".9984852E-03") * G_STD
    assert rec.acc[-1] == float("-.1790158E-03") * G_STD


def test_nga_west1_header_reads_to_same_record(tmp_path):
    lines = bundled_lines()
    assert lines[3].strip().startswith("NPTS=")
    west2 = read_record(write(tmp_path, "west2.AT2", lines))
    lines[3] = "  5372    0.0100    NPTS, DT"
    west1 = read_record(write(tmp_path, "west1.AT2", lines))
    assert west1 == dataclasses.replace(west2, source=west1.source)
    assert west1.dt == 0.01 and west1.n == 5372


def test_west2_header_without_trailing_comma(tmp_path):
    lines = bundled_lines()
    lines[3] = "NPTS=   5372, DT=   .0100 SEC"
    rec = read_record(write(tmp_path, "nocomma.AT2", lines))
    assert rec == dataclasses.replace(el_centro(), source=rec.source)


def test_format_decided_by_content_not_extension(tmp_path):
    peer_as_txt = read_record(write(tmp_path, "elcentro.txt", bundled_lines()))
    assert peer_as_txt.n == 5372 and peer_as_txt.dt == 0.01
    np.testing.assert_array_equal(peer_as_txt.acc, el_centro().acc)

    columns_as_at2 = read_record(write(tmp_path, "cols.AT2", ["0.0 1.0", "0.5 2.0", "1.0 3.0"]))
    assert columns_as_at2.dt == 0.5
    np.testing.assert_array_equal(columns_as_at2.acc, [1.0, 2.0, 3.0])


@pytest.mark.parametrize(
    "units, factor",
    [("G", G_STD), ("CM/S/S", 0.01), ("CM/S^2", 0.01), ("M/S/S", 1.0), ("M/S^2", 1.0)],
)
def test_peer_units_converted(tmp_path, units, factor):
    lines = bundled_lines()
    lines[2] = f"ACCELERATION TIME SERIES IN UNITS OF {units}"
    rec = read_record(write(tmp_path, "units.AT2", lines))
    _, _, _, values = naive_peer(lines)
    # same parse, same single multiplication: bit-for-bit
    np.testing.assert_array_equal(rec.acc, np.array(values) * factor)


def test_name_defaults_and_override(tmp_path):
    lines = bundled_lines()
    assert read_record(write(tmp_path, "a.AT2", lines)).name.startswith("Imperial Valley-02")
    assert read_record(write(tmp_path, "b.AT2", lines), name="ELC").name == "ELC"
    lines[1] = "   "
    assert read_record(write(tmp_path, "untitled.AT2", lines)).name == "untitled"


# --------------------------------------------------------------------------- bad PEER input


def test_truncated_file(tmp_path):
    lines = bundled_lines()[:-2]  # drop the last full line (5 values) and the last (2)
    path = write(tmp_path, "RSN6_cut.AT2", lines)
    expected = r"RSN6_cut\.AT2: header says NPTS=5372 but the file holds 5365 values"
    with pytest.raises(RecordError, match=expected):
        read_record(path)


def test_extra_values(tmp_path):
    lines = bundled_lines() + ["   .1000000E-02"]
    path = write(tmp_path, "RSN6_extra.AT2", lines)
    expected = r"RSN6_extra\.AT2: header says NPTS=5372 but the file holds 5373 values"
    with pytest.raises(RecordError, match=expected):
        read_record(path)


def test_bad_token_names_line_and_token(tmp_path):
    lines = bundled_lines()
    tokens = lines[9].split()
    tokens[2] = ".99X4852E-03"
    lines[9] = "   ".join(tokens)
    path = write(tmp_path, "RSN6_bad.AT2", lines)
    expected = r"RSN6_bad\.AT2, line 10: cannot read '\.99X4852E-03' as a number"
    with pytest.raises(RecordError, match=expected):
        read_record(path)


def test_nonfinite_value_names_line(tmp_path):
    lines = bundled_lines()
    lines[6] = lines[6] + "  nan"
    path = write(tmp_path, "RSN6_nan.AT2", lines)  # checked before the NPTS count
    with pytest.raises(RecordError, match=r"RSN6_nan\.AT2, line 7: value 'nan' is not finite"):
        read_record(path)


@pytest.mark.parametrize(
    "line4, message",
    [
        ("DT=   .0100 SEC,", r"line 4: header has no NPTS"),
        ("NPTS=   5372,", r"line 4: header has no DT"),
        ("NPTS=   53x2, DT=   .0100 SEC,", r"line 4: NPTS='53x2' is not a whole number"),
        ("NPTS=   5372, DT=   .0x00 SEC,", r"line 4: DT='\.0x00' is not a number"),
    ],
)
def test_bad_npts_dt_header(tmp_path, line4, message):
    lines = bundled_lines()
    lines[3] = line4
    path = write(tmp_path, "RSN6_hdr.AT2", lines)
    with pytest.raises(RecordError, match=r"RSN6_hdr\.AT2, " + message):
        read_record(path)


@pytest.mark.parametrize(
    "line4, shown",
    [
        ("NPTS=   5372, DT=   .0000 SEC,", "DT=.0000"),
        ("NPTS=   5372, DT=  -.0100 SEC,", "DT=-.0100"),
        ("  5372    0.0000    NPTS, DT", "DT=0.0000"),
    ],
)
def test_nonpositive_dt(tmp_path, line4, shown):
    lines = bundled_lines()
    lines[3] = line4
    path = write(tmp_path, "RSN6_dt.AT2", lines)
    expected = r"RSN6_dt\.AT2, line 4: " + re.escape(shown) + r" must be finite and > 0"
    with pytest.raises(RecordError, match=expected):
        read_record(path)


def test_unknown_units(tmp_path):
    lines = bundled_lines()
    lines[2] = "ACCELERATION TIME SERIES IN UNITS OF FURLONGS/FORTNIGHT^2"
    path = write(tmp_path, "RSN6_units.AT2", lines)
    expected = r"RSN6_units\.AT2, line 3: unknown units 'FURLONGS/FORTNIGHT\^2'"
    with pytest.raises(RecordError, match=expected):
        read_record(path)


def test_velocity_file_rejected(tmp_path):
    lines = bundled_lines()
    lines[2] = "VELOCITY TIME SERIES IN UNITS OF CM/S"
    path = write(tmp_path, "RSN6.VT2", lines)
    expected = r"RSN6\.VT2, line 3: .* not an acceleration time series"
    with pytest.raises(RecordError, match=expected):
        read_record(path)


def test_short_peer_header(tmp_path):
    path = write(tmp_path, "short.AT2", bundled_lines()[:3])
    expected = r"short\.AT2: a PEER \.AT2 header has 4 lines but the file has only 3"
    with pytest.raises(RecordError, match=expected):
        read_record(path)


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere" / "RSN0.AT2"
    with pytest.raises(RecordError, match=re.escape(str(path)) + ": no such file"):
        read_record(path)


def test_empty_file(tmp_path):
    path = tmp_path / "empty.AT2"
    path.write_text("\n  \n")
    with pytest.raises(RecordError, match=r"empty\.AT2: file is empty"):
        read_record(path)


def test_unrecognised_format(tmp_path):
    path = write(tmp_path, "cols.txt", ["time acc", "0 1", "1 2"])
    with pytest.raises(RecordError, match=r"cols\.txt, line 1: unrecognised format"):
        read_record(path)


# --------------------------------------------------------------------------- two-column text


def two_column_data(t0=3.7, n=500, dt=0.005, seed=0):
    rng = np.random.default_rng(seed)
    t = t0 + np.arange(n) * dt
    acc = rng.normal(scale=2.0, size=n)
    return t, acc


@pytest.mark.parametrize("sep", [" ", ", ", ","])
def test_two_column_round_trip(tmp_path, sep):
    t, acc = two_column_data()
    lines = ["# synthetic record", "# time [s]  acc [m/s^2]", ""]
    lines += [f"{ti:.17g}{sep}{ai:.17g}" for ti, ai in zip(t, acc)]
    lines[10] += "   # an inline comment"
    path = write(tmp_path, "synthetic.txt", lines)

    rec = read_record(path)

    assert rec.n == t.size
    assert rec.name == "synthetic" and rec.source == str(path)
    # %.17g round-trips every double, so acc is exact; dt is (t[-1]-t[0])/(n-1) of times
    # that carry ~1 ulp of t (~6 s) each, so relative error ~ eps * t_max / duration ~ 1e-15.
    np.testing.assert_array_equal(rec.acc, acc)
    assert rec.dt == pytest.approx(0.005, rel=1e-12)
    np.testing.assert_allclose(rec.t, t - t[0], rtol=0, atol=1e-12)


def test_two_column_tolerates_print_rounding(tmp_path):
    # Times printed with 12 significant digits (t ~ 15 s) are off by <= 5e-12 s, so each
    # step is off by <= 1e-11 s = 2e-9 of the 0.005 s step: far inside the 1e-6 tolerance.
    t, acc = two_column_data(t0=12.345678)
    lines = [f"{ti:.12g} {ai:.17g}" for ti, ai in zip(t, acc)]
    rec = read_record(write(tmp_path, "rounded.txt", lines))
    assert rec.dt == pytest.approx(0.005, rel=1e-8)


def test_two_column_non_uniform_time(tmp_path):
    t, acc = two_column_data()
    t[123] += 1e-4 * 0.005  # 1e-4 relative to dt, 100x the 1e-6 tolerance
    lines = ["# header line"] + [f"{ti:.17g} {ai:.17g}" for ti, ai in zip(t, acc)]
    path = write(tmp_path, "jitter.txt", lines)
    # sample 123 is on line 125 (one comment line, 1-based lines); the first bad step is
    # the one into sample 123
    expected = r"jitter\.txt, line 125: time column is not uniformly spaced"
    with pytest.raises(RecordError, match=expected):
        read_record(path)


def test_two_column_decreasing_time(tmp_path):
    lines = ["0.0 1.0", "0.1 1.0", "0.05 1.0", "0.3 1.0"]
    with pytest.raises(RecordError, match=r"back\.txt, line 3: time column must increase"):
        read_record(write(tmp_path, "back.txt", lines))


def test_two_column_bad_rows(tmp_path):
    with pytest.raises(RecordError, match=r"tok\.txt, line 3: cannot read '1\.0e' as a number"):
        read_record(write(tmp_path, "tok.txt", ["0.0 1.0", "0.1 1.0", "0.2 1.0e"]))
    expected = r"three\.txt, line 2: expected 2 columns 'time acc', got 3"
    with pytest.raises(RecordError, match=expected):
        read_record(write(tmp_path, "three.txt", ["0.0 1.0", "0.1 1.0 7", "0.2 1.0"]))
    with pytest.raises(RecordError, match=r"one\.txt: two-column file needs at least 2 rows"):
        read_record(write(tmp_path, "one.txt", ["# only", "0.0 1.0"]))
    with pytest.raises(RecordError, match=r"nan\.txt, line 3: value is not finite: '0\.1 nan'"):
        read_record(write(tmp_path, "nan.txt", ["# t a", "0.0 1.0", "0.1 nan", "0.2 1.0"]))


# --------------------------------------------------------------------------- Record


def test_record_properties_and_copy():
    src = np.array([0.0, 1.0, -3.0, 2.0])
    rec = Record(0.02, src, name="toy", source="made up")
    src[0] = 99.0  # the record holds its own copy
    assert rec.acc[0] == 0.0
    assert rec.n == 4
    np.testing.assert_array_equal(rec.t, [0.0, 0.02, 0.04, 0.06])
    assert rec.duration == pytest.approx(0.06, rel=1e-15)
    assert rec.pga == 3.0
    with pytest.raises(ValueError):
        rec.acc[1] = 5.0  # read-only
    with pytest.raises(dataclasses.FrozenInstanceError):
        rec.dt = 1.0
    assert Record(0.02, [0, 1, -3, 2], name="toy", source="made up") == rec
    assert Record(0.02, [0, 1, -3, 2.5], name="toy", source="made up") != rec


def test_record_scaled():
    rec = Record(0.01, [0.0, 2.0, -4.0], name="El Centro")
    half = rec.scaled(0.5)
    assert half.name == "El Centro x0.5"
    assert half.pga == 2.0 and half.dt == 0.01
    np.testing.assert_array_equal(half.acc, [0.0, 1.0, -2.0])
    with pytest.raises(RecordError, match=r"scale factor=inf must be finite"):
        rec.scaled(math.inf)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(dt=-1, acc=[0.0, 1.0]), r"Record dt=-1 must be finite and > 0"),
        (dict(dt=0.0, acc=[0.0, 1.0]), r"Record dt=0\.0 must be finite and > 0"),
        (dict(dt=math.nan, acc=[0.0, 1.0]), r"Record dt=nan must be finite and > 0"),
        (dict(dt="fast", acc=[0.0, 1.0]), r"Record dt='fast' is not a number"),
        (dict(dt=0.01, acc=[0.0, math.nan, 1.0]), r"Record acc\[1\]=nan is not finite"),
        (dict(dt=0.01, acc=[0.0, 1.0, math.inf]), r"Record acc\[2\]=inf is not finite"),
        (dict(dt=0.01, acc=[1.0]), r"Record acc needs at least 2 samples, got 1"),
        (dict(dt=0.01, acc=np.zeros((3, 2))), r"Record acc must be 1-D .* shape \(3, 2\)"),
        (dict(dt=0.01, acc=["a", "b"]), r"Record acc must hold real numbers"),
        (dict(dt=0.01, acc=[1.0, 2.0], name=3), r"Record name must be a string"),
    ],
)
def test_record_validation(kwargs, message):
    with pytest.raises(RecordError, match=message):
        Record(**kwargs)


def test_record_error_names_source():
    with pytest.raises(RecordError, match=r"^RSN6\.AT2: Record dt=-1"):
        Record(-1, [0.0, 1.0], source="RSN6.AT2")


# --------------------------------------------------------------------------- integrate


def test_integrate_against_naive_loop():
    rng = np.random.default_rng(3)
    acc, dt = rng.normal(size=257), 0.013
    vel_ref, disp_ref = np.zeros_like(acc), np.zeros_like(acc)
    for i in range(1, acc.size):  # the exact integrals of the acceleration linear between samples
        vel_ref[i] = vel_ref[i - 1] + 0.5 * dt * (acc[i - 1] + acc[i])
        disp_ref[i] = disp_ref[i - 1] + dt * vel_ref[i - 1] + dt * dt * (2 * acc[i - 1] + acc[i]) / 6
    vel, disp = integrate(acc, dt)
    # same sums in a possibly different order: round-off only (~1e-16 * n)
    np.testing.assert_allclose(vel, vel_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(disp, disp_ref, rtol=0, atol=1e-12)


def sine_errors(dt, A=2.0, freq=1.5, duration=10.0):
    w = 2 * np.pi * freq
    t = np.arange(round(duration / dt) + 1) * dt
    vel, disp = integrate(A * np.sin(w * t), dt)
    vel_exact = A / w * (1 - np.cos(w * t))
    disp_exact = A / w * (t - np.sin(w * t) / w)
    return t, vel - vel_exact, disp - disp_exact, A, w


def test_integrate_sine_within_its_bounds():
    dt = 0.01
    t, e_vel, e_disp, A, w = sine_errors(dt)
    # Composite trapezoid on [0, t]: |error| <= t dt^2 / 12 max|f''|.
    # vel: f = A sin(wt), |f''| <= A w^2.
    bound_vel = t * dt**2 / 12 * A * w**2
    # disp = the exact double integral of the linear interpolant, off a by at most
    # dt^2 / 8 max|a''| everywhere: |error| <= t^2 / 2 * dt^2 / 8 * A w^2.
    bound_disp = t**2 * dt**2 / 16 * A * w**2
    assert np.all(np.abs(e_vel) <= bound_vel + 1e-15)
    assert np.all(np.abs(e_disp) <= bound_disp + 1e-15)
    assert e_vel[0] == 0.0 and e_disp[0] == 0.0


def test_integrate_sine_second_order():
    # Halving dt must divide the error by ~4 (O(dt^2)); a first-order rule would give ~2.
    _, ev1, ed1, *_ = sine_errors(0.01)
    _, ev2, ed2, *_ = sine_errors(0.005)
    assert np.max(np.abs(ev1)) / np.max(np.abs(ev2)) == pytest.approx(4.0, rel=0.05)
    assert np.max(np.abs(ed1)) / np.max(np.abs(ed2)) == pytest.approx(4.0, rel=0.05)


def test_integrate_rejects_bad_dt():
    with pytest.raises(RecordError, match=r"integrate: dt=0 must be finite and > 0"):
        integrate([1.0, 2.0], 0)


# --------------------------------------------------------------------------- baseline_correct


def poly_acc(coef, n, dt):
    """p''(t) for p(t) = sum_k coef[k-2] (t/T)^k, k = 2..len(coef)+1 [m/s^2]."""
    T = (n - 1) * dt
    tau = np.arange(n) / (n - 1)
    k = np.arange(2, len(coef) + 2)
    return (k * (k - 1) * tau[:, None] ** (k - 2) / T**2) @ coef


def naive_baseline_correct(acc, dt, degree=6):
    """The literal recipe by another route: least squares of d(t) on the monomials (t/T)^k
    themselves, the end conditions p(T) = d(T), p'(T) = v(T) imposed by null-space elimination."""
    from scipy.linalg import null_space

    n = acc.size
    T = (n - 1) * dt
    tau = np.arange(n) / (n - 1)
    k = np.arange(2, degree + 1)
    vel, disp = integrate(acc, dt)
    basis = tau[:, None] ** k
    constraints = np.vstack([np.ones(k.size), k / T])  # p(T) and p'(T) of each monomial
    particular = np.linalg.lstsq(constraints, [disp[-1], vel[-1]], rcond=None)[0]
    Z = null_space(constraints)
    z = np.linalg.lstsq(basis @ Z, disp - basis @ particular, rcond=None)[0]
    coef = particular + Z @ z
    return acc - (k * (k - 1) * tau[:, None] ** (k - 2) / T**2) @ coef


def test_baseline_removes_a_pure_polynomial():
    rng = np.random.default_rng(7)
    acc = poly_acc(rng.normal(scale=0.1, size=5), 2001, 0.01)
    corrected = baseline_correct(acc, 0.01)
    # acc is exactly in the span of the baseline: only round-off of the fit remains
    # (condition number ~5.5e3 for the powers 2..6 on [0, 1]; measured ~1e-14).
    assert np.max(np.abs(corrected)) <= 1e-11 * np.max(np.abs(acc))


def test_baseline_idempotent():
    rec = el_centro()
    once = baseline_correct(rec.acc, rec.dt)
    twice = baseline_correct(once, rec.dt)
    # The corrected displacement is the least-squares residual, orthogonal to the basis,
    # so a second fit finds 0: round-off only (measured ~1e-16 of the PGA). 1e-12 is far
    # below the ~5e-10 a fit against the continuous monomials would leave.
    assert np.max(np.abs(twice - once)) <= 1e-12 * rec.pga


def test_baseline_ignores_an_added_drift():
    # A record with an acceleration offset and a linear trend (both in the baseline's
    # span) is corrected to the same record as without them, and its end drift of ~17 m
    # is removed.
    rec = el_centro()
    offset = 0.01 + 0.002 * rec.t / rec.duration  # [m/s^2]
    clean = baseline_correct(rec.acc, rec.dt)
    drifted = baseline_correct(rec.acc + offset, rec.dt)
    # linear fit: the two differ by round-off on an offset ~0.004 of the PGA
    assert np.max(np.abs(drifted - clean)) <= 1e-12 * rec.pga
    _, d_raw = integrate(rec.acc + offset, rec.dt)
    _, d_cor = integrate(drifted, rec.dt)
    assert abs(d_raw[-1]) > 10.0  # metres of drift before
    assert abs(d_cor[-1]) < 1e-3 * abs(d_raw[-1])


@pytest.mark.parametrize("fname, npts, dt", SHARED_FILES)
def test_baseline_ends_at_rest(fname, npts, dt):
    # The fit is constrained so that the corrected record ends where it started: zero
    # displacement and velocity at T, to the round-off of a KKT solve on metre-scale sums.
    path = SHARED_RECORDS / fname
    if not path.exists():
        pytest.skip(f"{path} not available")
    rec = read_record(path)
    v_cor, d_cor = integrate(baseline_correct(rec.acc, rec.dt), rec.dt)
    assert abs(d_cor[-1]) <= 1e-9 * np.abs(d_cor).max()
    assert abs(v_cor[-1]) <= 1e-9 * np.abs(v_cor).max()


def test_baseline_agrees_with_naive_recipe():
    rec = el_centro()
    ours = baseline_correct(rec.acc, rec.dt)
    naive = naive_baseline_correct(rec.acc, rec.dt)
    # The two fits differ only by `integrate`'s error on the basis, O((dt/T)^2) ~ 3.5e-8
    # relative per column; measured 1.1e-11 of the PGA (6e-10 when `integrate` took the
    # trapezoid of the trapezoid). 1e-6 keeps a margin and still catches
    # a wrong derivative (factor or power), which shows at the 1e-2 level.
    assert np.max(np.abs(ours - naive)) <= 1e-6 * rec.pga
    assert np.max(np.abs(ours - rec.acc)) > 1e-5 * rec.pga  # the correction is not nil (7e-5 m/s^2)


def test_baseline_degree_two_removes_constant_offset():
    acc = np.full(101, 0.3)
    np.testing.assert_allclose(baseline_correct(acc, 0.01, degree=2), 0.0, atol=1e-13)


@pytest.mark.parametrize("degree", [1, 0, 2.5, True, "6"])
def test_baseline_bad_degree(degree):
    with pytest.raises(RecordError, match=r"baseline_correct: degree=.* must be an integer >= 2"):
        baseline_correct(np.ones(50), 0.01, degree=degree)


def test_baseline_too_few_samples():
    with pytest.raises(RecordError, match=r"degree=6 needs more than 6 samples, got 5"):
        baseline_correct(np.ones(5), 0.01)


# --------------------------------------------------------------------------- reference_motion


def test_reference_motion_consistent():
    rec = el_centro()
    ref = reference_motion(rec, scale=0.5)
    assert isinstance(ref, ReferenceMotion)
    assert ref.n == rec.n and ref.dt == rec.dt
    np.testing.assert_array_equal(ref.t, rec.t)
    expected_acc = baseline_correct(rec.acc * 0.5, rec.dt)
    np.testing.assert_array_equal(ref.acc, expected_acc)
    vel, disp = integrate(expected_acc, rec.dt)
    np.testing.assert_array_equal(ref.vel, vel)
    np.testing.assert_array_equal(ref.disp, disp)
    assert ref.name.endswith(" x0.5")
    for channel in (ref.t, ref.acc, ref.vel, ref.disp):
        assert not channel.flags.writeable


def test_reference_motion_linear_in_scale():
    rec = el_centro()
    one, two = reference_motion(rec), reference_motion(rec, scale=2.0)
    # every step is linear in the amplitude; differences are round-off of the fit
    atol = 1e-12 * np.max(np.abs(one.disp))
    np.testing.assert_allclose(two.disp, 2 * one.disp, rtol=0, atol=atol)
    np.testing.assert_allclose(two.acc, 2 * one.acc, rtol=0, atol=1e-12 * rec.pga)


def test_reference_motion_bad_input():
    with pytest.raises(TypeError, match=r"record must be a Record"):
        reference_motion(np.zeros(10))
    with pytest.raises(RecordError, match=r"scale factor=nan must be finite"):
        reference_motion(el_centro(), scale=math.nan)


def test_reference_motion_polynomial_unchanged_on_el_centro():
    # printed by reference_motion(el_centro()) once the displacement became the exact integral
    # (issue 18; twin 0.1.0's trapezoid of the trapezoid gave a disp peak of -0.08628574383089006,
    # 6.7e-6 m less): (index, value) of the peak and of sample 1000 of each channel
    today = {"acc": [(218, -2.7536467029709617), (1000, 0.0600049047894227)],
             "vel": [(442, -0.3092060656644846), (1000, -0.06250554176506039)],
             "disp": [(514, -0.08629243205177964), (1000, 0.02341206730083536)]}
    for ref in (reference_motion(el_centro()), reference_motion(el_centro(), baseline="polynomial")):
        assert ref.baseline == "polynomial"
        for channel, samples in today.items():
            values = getattr(ref, channel)
            assert int(np.argmax(np.abs(values))) == samples[0][0]
            for i, value in samples:
                assert values[i] == pytest.approx(value, rel=1e-12, abs=0)


def test_reference_motion_without_baseline_is_the_record():
    rec = el_centro()
    ref = reference_motion(rec, scale=0.5, baseline=None)
    assert ref.baseline is None
    np.testing.assert_array_equal(ref.acc, rec.acc * 0.5)
    vel, disp = integrate(rec.acc * 0.5, rec.dt)
    np.testing.assert_array_equal(ref.vel, vel)
    np.testing.assert_array_equal(ref.disp, disp)


def test_reference_motion_without_baseline_closed_forms():
    # `integrate` is exact for an acceleration linear between samples, so a constant and a
    # ramp are integrated to their closed forms:
    #   a = a0:    v = a0 t,       d = a0 t^2 / 2
    #   a = c t:   v = c t^2 / 2,  d = c t^3 / 6
    # and the only difference left is round-off (the trapezoid of the trapezoid would add
    # c h^2 t / 12 to the ramp's d, 1.25e-7 of it at the end).
    h, n = 0.01, 2001
    t = np.arange(n) * h
    a0, c = 0.3, 0.05  # [m/s^2], [m/s^3]
    const = reference_motion(Record(h, np.full(n, a0)), baseline=None)
    np.testing.assert_allclose(const.vel, a0 * t, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(const.disp, a0 * t**2 / 2, rtol=1e-12, atol=1e-15)
    ramp = reference_motion(Record(h, c * t), baseline=None)
    np.testing.assert_allclose(ramp.vel, c * t**2 / 2, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(ramp.disp, c * t**3 / 6, rtol=1e-12, atol=1e-15)


def test_reference_motion_without_baseline_keeps_a_mean_stroke():
    # d = D (1 - cos w t) from rest: a = D w^2 cos w t. The displacement is the exact double
    # integral of a's linear interpolant, off a by at most h^2 max|a''| / 8 = h^2 D w^4 / 8
    # everywhere, so it is off d by at most t^2 h^2 D w^4 / 16.
    D, w, h = 0.05, 2 * np.pi, 0.005  # [m], [rad/s], [s]
    t = np.arange(2001) * h
    ref = reference_motion(Record(h, D * w**2 * np.cos(w * t)), baseline=None)
    bound = t**2 * h**2 * D * w**4 / 16
    assert np.all(np.abs(ref.disp - D * (1 - np.cos(w * t))) <= bound + 1e-15)
    assert ref.disp.mean() == pytest.approx(D, rel=1e-3)  # the stroke is not re-centred
    corrected = reference_motion(Record(h, D * w**2 * np.cos(w * t)))
    assert corrected.disp.mean() < 0.2 * D  # what the polynomial baseline does to it


def test_reference_motion_bad_baseline():
    for bad in ("none", "Polynomial", 0, False):
        with pytest.raises(RecordError) as info:
            reference_motion(el_centro(), baseline=bad)
        assert str(info.value) == (
            f"reference_motion: baseline={bad!r} must be one of 'polynomial', None"
        )
    ref = reference_motion(el_centro())
    with pytest.raises(RecordError, match=r"^ReferenceMotion: baseline='linear' must be one of "):
        ReferenceMotion(t=ref.t, acc=ref.acc, vel=ref.vel, disp=ref.disp, baseline="linear")


# --------------------------------------------------------------------------- el_centro


def test_el_centro_bundled():
    rec = el_centro()
    assert rec.n == 5372
    assert rec.dt == 0.01
    assert rec.name == "Imperial Valley-02, 5/19/1940, El Centro Array #9, 180"
    _, npts, dt, values = naive_peer(bundled_lines())
    assert (npts, dt) == (5372, 0.01)
    file_pga_g = max(abs(v) for v in values)
    # PGA against the file's own maximum (1e-3 relative; the conversion is exact anyway)
    assert rec.pga / G == pytest.approx(file_pga_g, rel=1e-3)
    assert rec.pga / G == pytest.approx(0.28, abs=0.005)


def test_el_centro_is_parsed_once_and_cannot_be_changed():
    assert el_centro() is el_centro()
    with pytest.raises(ValueError, match="read-only"):
        el_centro().acc[0] = 1.0


def test_el_centro_matches_shared_copy():
    path = SHARED_RECORDS / EL_CENTRO_FILE
    if not path.exists():
        pytest.skip(f"{path} not available")
    assert read_record(path) == dataclasses.replace(el_centro(), source=str(path))


def test_default_record_note():
    assert "\n" not in DEFAULT_RECORD_NOTE
    for word in ("Coalinga", "1983", "El Centro", "1940", "RSN6", "ELC180"):
        assert word in DEFAULT_RECORD_NOTE
