"""Commands as histories: a facility driven by a measured reference stroke
(`twin.records.command_reference`, ``twin.simulate(..., command=(t, stroke))``, ``twin simulate
--command FILE --compare``), against the record-driven run it must reproduce, and the comparison
of a run with measurements (`twin.analysis.comparison`).

Tolerances. A record's reference motion that ends at rest is the cubic spline through its own
strokes with zero end velocities (acceleration linear between samples, stroke its exact double
integral: a C2 piecewise cubic; the interpolating clamped spline is unique), so the command built
from those strokes is the same reference up to the round-off of the spline's tridiagonal solve
(measured 7e-12 of the peak acceleration); the two runs take the same steps and differ by that
round-off through the integrator: 1e-9 of each channel's peak is asserted. Sampled at half the
rate, the command's spline departs from the record's reference by its interpolation error,
measured here on a fine grid; the closed loop follows a stroke error with a gain of at most 1.73
(|Q4 / d_r| of the EUCENTRE servo loop, at the oil column, 25 Hz) plus the feed-forwards' share,
so the tables' difference is bounded by 3 x the reference's (measured 1.95 x).
"""
import json
import re

import numpy as np
import pytest

import twin
from conftest import record_head
from twin.analysis.comparison import compare_with_measurements
from twin.cli import main
from twin.records import RecordError, command_reference
from twin.servo import reference_at

SECONDS = 4.0


@pytest.fixture(scope="module")
def record():
    return record_head(SECONDS)


@pytest.fixture(scope="module")
def servo_run(eucentre, record):
    return twin.simulate(eucentre, record, drive="servo")


def test_a_records_strokes_give_back_its_reference(record):
    ref = twin.reference_motion(record)
    command = command_reference(ref.t, ref.disp)
    for field in ("acc", "vel", "disp"):
        exact, got = getattr(ref, field), getattr(command, field)
        assert np.abs(got - exact).max() <= 1e-10 * np.abs(exact).max(), field
    assert command.baseline is None and np.array_equal(command.t, ref.t)
    # the stroke between the samples: the same cubic for the controller's reference generator
    fine = np.linspace(0.0, SECONDS, 3001)
    np.testing.assert_allclose(reference_at(command, fine), reference_at(ref, fine), rtol=0,
                               atol=1e-9 * np.abs(ref.acc).max())


@pytest.mark.parametrize("drive", ["servo", "stroke"])
def test_the_command_reproduces_the_record_driven_run(eucentre, record, servo_run, drive):
    from_record = servo_run if drive == "servo" else twin.simulate(eucentre, record, drive=drive)
    ref = twin.reference_motion(record)
    from_command = twin.simulate(eucentre, command=(ref.t + 7.0, ref.disp), drive=drive)  # times from t[0]
    assert np.array_equal(from_command.t, from_record.t)
    np.testing.assert_array_equal(from_command.reference_stroke, ref.disp)  # the command at its samples
    expected, got = from_record.channels(), from_command.channels()
    for name in ("Q1", "Q4", "Q4_dot", "table_acc_x", "actuator_force"):
        peak = np.abs(expected[name][0]).max()
        assert np.abs(got[name][0] - expected[name][0]).max() <= 1e-9 * peak, name
    assert from_command.record_name == "command"


def test_a_command_at_half_the_rate_within_its_interpolation_error(eucentre, record, servo_run):
    ref = twin.reference_motion(record)
    coarse = command_reference(ref.t[::2], ref.disp[::2])
    fine = np.arange(0.0, SECONDS, 1 / 1024)
    stroke_error = np.abs(reference_at(coarse, fine)[:, 0] - reference_at(ref, fine)[:, 0]).max()
    run = twin.simulate(eucentre, command=(ref.t[::2], ref.disp[::2]), drive="servo")
    table_error = np.abs(run.q[:, 3] - servo_run.q[::2, 3]).max()
    assert 0 < stroke_error < 1e-4 * np.abs(ref.disp).max()  # it is an interpolation, and a close one
    assert table_error <= 3 * stroke_error


def test_a_moving_command_is_clamped_at_rest_and_the_clamp_decays():
    """A sine already moving at t = 0: the spline starts at rest, and its acceleration's departure
    from the sine's decays by 2 - sqrt(3) a sample (the spline's equations) into the command."""
    dt, w = 0.01, 2 * np.pi * 2.0
    t = np.arange(60) * dt
    command = command_reference(t, 0.01 * np.sin(w * t))
    assert command.vel[0] == 0.0 and abs(command.vel[-1]) < 1e-14 * w * 0.01  # integrate's round-off
    departure = np.abs(command.acc + w * w * 0.01 * np.sin(w * t))
    ratios = departure[1:6] / departure[:5]
    np.testing.assert_allclose(ratios, 2 - np.sqrt(3), rtol=0.05)  # until the sampled sine's own error shows
    assert departure[8:-8].max() < 1e-2 * w * w * 0.01  # inside: the spline's O(dt^2) error, (w dt)^2 / 12 = 1.3e-3


def test_scale_and_t_end_apply_to_a_command(eucentre):
    t = np.arange(101) * 0.01
    stroke = 1e-3 * np.sin(2 * np.pi * t) ** 2
    run = twin.simulate(eucentre, command=(t, stroke), drive="stroke", scale=2.0, t_end=1.5)
    assert run.t[-1] == pytest.approx(1.5) and run.record_name == "command x2" and run.scale == 1.0
    np.testing.assert_allclose(run.reference_stroke[:101], 2 * stroke, rtol=0, atol=1e-18)
    assert np.all(run.reference_stroke[101:] == 2 * stroke[-1])  # the drive holds the last stroke


def test_bad_commands_are_refused(eucentre):
    t = np.arange(5) * 0.01
    with pytest.raises(RecordError, match=r"sample 2 \(stroke\): nan is not a finite number \[m\]"):
        command_reference(t, [0, 1e-3, np.nan, 0, 0])
    with pytest.raises(RecordError, match=r"even steps: sample 3 at 0\.05 s follows 0\.02 s"):
        command_reference([0, 0.01, 0.02, 0.05, 0.06, 0.07], np.zeros(6))
    with pytest.raises(ValueError, match="not both"):
        twin.simulate(eucentre, twin.el_centro(), command=(t, np.zeros(5)))
    with pytest.raises(ValueError, match=r"no input"):
        twin.simulate(eucentre)
    with pytest.raises(ValueError, match=r"expected a pair"):
        twin.simulate(eucentre, command=np.zeros(5))


@pytest.fixture(scope="module")
def measured(servo_run):
    """The servo run's command and responses as a measurement file would give them (Q4 in mm)."""
    return twin.Measurements.from_result(servo_run, ["reference_stroke", "Q4", "table_acc_x"])


def test_comparison_of_a_run_with_itself_and_with_a_scaled_copy(servo_run, measured):
    same = compare_with_measurements(servo_run, measured)
    assert set(same.channels) == {"Q4", "table_acc_x"}
    assert all(c.nrmse < 1e-9 and abs(c.peak_error) < 1e-9 for c in same.channels.values())
    assert same.tracking_error_missed < 1e-6
    # a table that moved 10 % more than the twin, offset by 2 mm: NRMSE 0.1/1.1, peak error -0.1/1.1
    table = measured.channels["Q4"]
    bigger = twin.Measurements(measured.t + 3.0, {**measured.channels, "Q4": 1.1 * table + 2e-3}, measured.units)
    c = compare_with_measurements(servo_run, bigger, ["Q4"], skip=1.0).channels["Q4"]
    keep = measured.t >= 1.0
    centred = table[keep] - table[keep].mean()
    assert c.nrmse == pytest.approx(0.1 / 1.1, rel=1e-9)
    assert c.peak_error == pytest.approx(-0.1 / 1.1, rel=1e-9) and c.samples == keep.sum()
    assert c.peak_measured == pytest.approx(1.1 * np.abs(centred).max(), rel=1e-12)
    tracking = 1.1 * centred - (measured.channels["reference_stroke"][keep]
                                - measured.channels["reference_stroke"][keep].mean())
    missed = compare_with_measurements(servo_run, bigger, skip=1.0).tracking_error_missed
    assert missed == pytest.approx(0.1 * np.sqrt(np.mean(centred ** 2)) / np.sqrt(np.mean(tracking ** 2)), rel=1e-9)


def test_cli_simulate_command_compare(tmp_path, servo_run, measured, capsys):
    path = tmp_path / "test.csv"
    t, channels = measured.t, measured.channels
    path.write_text("time [s],reference_stroke [mm],Q4 [mm],table_acc_x [g]\n" + "".join(
        f"{a:.6f},{1e3 * b:.10g},{1e3 * c:.10g},{d / 9.80665:.10g}\n"
        for a, b, c, d in zip(t, channels["reference_stroke"], channels["Q4"], channels["table_acc_x"])))
    out = tmp_path / "o"
    # no --drive: a measured command drives the facility's servo loop (twin.drive.measured_data_drive)
    assert main(["simulate", "--command", str(path), "--compare", "--quiet", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "test.csv | drive servo" in printed and "tracking error missed" in printed
    report = json.loads((out / "comparison.json").read_text())
    # the file's 10 digits: 1e-10 of the stroke, which the feed-forward's second derivative of the
    # spline (6 / dt^2 per unit of stroke) lifts to 1e-7 of the table's acceleration (measured 7e-8)
    assert report["channels"]["Q4"]["nrmse"] < 1e-8 and report["channels"]["table_acc_x"]["nrmse"] < 1e-6
    assert sorted(p.name for p in out.iterdir()) == ["comparison.json", "response.csv", "summary.json"]


@pytest.mark.parametrize("text, message", [
    ("t [s],Q4 [mm]\n0,1\n0.01,2\n", r"bad\.csv: no column 'reference_stroke'"),
    ("t [s],reference_stroke [mm]\n0,1\n0.01,\n0.02,3\n", r"bad\.csv: row 2 \(line 3\), column 'reference_stroke': a gap"),
    ("t [s],reference_stroke [m/s]\n0,1\n0.01,2\n", r"bad\.csv: column 'reference_stroke' \(reference_stroke\) is in 'm/s'"),
    ("t [s],reference_stroke [mm]\n0,1\n0.01,2\n0.03,2\n0.04,2\n", r"bad\.csv: uneven sampling at row 3"),
])
def test_cli_refuses_bad_command_files(tmp_path, capsys, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    out = tmp_path / "o"
    assert main(["simulate", "--command", str(path), "--quiet", "--out", str(out)]) == 2
    assert re.search(message, capsys.readouterr().err)
    assert not out.exists()


def test_cli_compare_needs_a_command_and_measured_channels(tmp_path, capsys):
    assert main(["simulate", "--compare", "--quiet", "--out", str(tmp_path / "o")]) == 2
    assert "--compare needs --command FILE" in capsys.readouterr().err
    path = tmp_path / "only.csv"
    path.write_text("t [s],reference_stroke [mm]\n" + "".join(f"{0.01 * k:.2f},{np.sin(k / 5):.6f}\n" for k in range(50)))
    assert main(["simulate", "--command", str(path), "--compare", "--quiet", "--out", str(tmp_path / "o")]) == 2
    assert "only.csv: no channel the twin also has" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_cli_command_through_a_channel_map(tmp_path, measured, capsys):
    """A lab's file (its names, volts, gains and offsets) through --map runs as the twin's own CSV."""
    t, channels = measured.t.tolist(), {k: v.tolist() for k, v in measured.channels.items()}
    direct, lab = tmp_path / "direct.csv", tmp_path / "lab.csv"
    direct.write_text("t [s],reference_stroke [mm],Q4 [mm]\n" + "".join(
        f"{a!r},{1e3 * b!r},{1e3 * c!r}\n" for a, b, c in zip(t, channels["reference_stroke"], channels["Q4"])))
    # stored volts: stroke [mm] = 25 V_cmd - 1.5, Q4 [mm] = 20 V_lvdt + 0.5
    lab.write_text("Time [s],CMD [V],LVDT_1 [V]\n" + "".join(
        f"{a!r},{(1e3 * b + 1.5) / 25!r},{(1e3 * c - 0.5) / 20!r}\n"
        for a, b, c in zip(t, channels["reference_stroke"], channels["Q4"])))
    table = tmp_path / "map.toml"
    table.write_text('[channels.CMD]\nchannel = "reference_stroke"\nunit = "mm"\ngain = 25.0\noffset = -1.5\n\n'
                     '[channels.LVDT_1]\nchannel = "Q4"\nunit = "mm"\ngain = 20.0\noffset = 0.5\n')
    reports = []
    for path, extra in ((direct, []), (lab, ["--map", str(table)])):
        out = tmp_path / path.stem
        assert main(["simulate", "--command", str(path), *extra, "--drive", "servo", "--compare", "--quiet",
                     "--out", str(out)]) == 0, capsys.readouterr().err
        reports.append(json.loads((out / "comparison.json").read_text())["channels"]["Q4"])
    # the calibration's arithmetic in floats: a few ulps of the stroke
    assert reports[1]["nrmse"] == pytest.approx(reports[0]["nrmse"], rel=1e-6, abs=1e-12)
    assert reports[1]["peak_error"] == pytest.approx(reports[0]["peak_error"], rel=1e-6, abs=1e-12)
