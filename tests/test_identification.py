"""Identification (`twin.identify`, ``twin identify``) on manufactured data: the small P-controlled
table (tests/data/small_table.toml) with its displacement gain 40 % up and its valve's time
constant 35 % down as the truth, run by the twin under a 5 s white-noise command (1 mm RMS,
500 Hz), 1 % noise (of each channel's RMS) on Q4 and table_acc_x, its Q4 sensor reading 1.05
times the truth; identified from the unaltered file.

Tolerances. The fit's model is the linear loop about rest, the truth a nonlinear run (chambers
that follow the stroke, the command's spline between samples): at 1 mm these depart from the
linear loop by far less than the noise. Over 10 seeds of this test the parameters' errors were
at most 0.03 %, 0.13 % and 0.05 %, their standard errors 0.02-0.06 %, the errors over the
standard errors of RMS 0.5-1.06 and none beyond 1.9: 3 standard errors is the bar's, 2 % the
issue's. The time-domain check: the noise alone leaves an NRMSE of 1 % (its RMS is 1 % of the
channel's); the identified twin within 2.5 % (measured 1.0 %), the nominal one 10 times as far
(measured 30 %). Noise only on the responses: the command is the controller's own signal (noise
on it would bias H1 low).
"""
import json

import numpy as np
import pytest

import twin
from twin.analysis.comparison import compare_with_measurements
from twin.analysis.identification import IdentificationWarning, identified_facility
from twin.cli import main

from conftest import SMALL_TABLE

DT, SECONDS = 0.002, 5.0
TRUTH = {"displacement_gain": 1.4 * 200.0, "valve_time_constant": 0.65 * 0.005}  # V/m, s: 2 V/cm and 5 ms nominal
SENSOR = 1.05  # what the Q4 sensor reads per true metre
PARAMETERS = ["displacement_gain", "valve_time_constant", "Q4:gain"]


@pytest.fixture(scope="module")
def truth(small_table):
    return identified_facility(small_table, TRUTH)


def white_noise_run(facility, seed, seconds=SECONDS):
    n = int(round(seconds / DT))
    stroke = 1e-3 * np.random.default_rng(seed).standard_normal(n)
    return twin.simulate(facility, command=(np.arange(n) * DT, stroke), drive="servo")


@pytest.fixture(scope="module")
def run(truth):
    return white_noise_run(truth, 1)


def measured(run, relative_noise, *, sensor=SENSOR, seed=2):
    """The run's command (exact: what the controller received) and its responses with noise."""
    m = twin.Measurements.from_result(run, ["Q4", "table_acc_x"], relative_noise=relative_noise, seed=seed)
    return twin.Measurements(m.t, {"reference_stroke": run.reference_stroke, **m.channels,
                                   "Q4": sensor * m.channels["Q4"]},
                             {"reference_stroke": "m", **m.units}, "synthetic test")


@pytest.fixture(scope="module")
def identified(small_table, run):
    return twin.identify(small_table, measured(run, 0.01), parameters=PARAMETERS, band=(1.0, 20.0))


def test_the_altered_parameters_and_the_sensors_gain_are_recovered(identified, small_table):
    truth = {**TRUTH, "Q4:gain": SENSOR}
    for name, value in truth.items():
        found, sigma = identified.parameters[name], identified.standard_errors[name]
        assert abs(found / value - 1) < 0.02, name
        assert abs(found - value) < 3 * sigma, (name, found, value, sigma)
        assert 0 < sigma < 0.01 * value  # the data know them well: a large sigma would make the bar empty
    servo = identified.facility.servo.values()
    assert servo["displacement_gain"] == identified.parameters["displacement_gain"]
    assert servo["valve_time_constant"] == identified.parameters["valve_time_constant"]
    assert {k: v for k, v in servo.items() if k not in TRUTH} == \
        {k: v for k, v in small_table.servo.values().items() if k not in TRUTH}  # nothing else, no sensor gain
    assert set(identified.correlations["Q4:gain"]) == {"displacement_gain", "valve_time_constant"}
    assert identified.warnings == () and identified.units["displacement_gain"] == "V/m"


def test_the_identified_twin_follows_the_test(identified):
    for channel in ("Q4", "table_acc_x"):
        nominal, found = (identified.frf_errors[channel][k]["magnitude"] for k in ("nominal", "identified"))
        assert found < 0.2 * nominal
        check = {k: identified.check[k].channels[channel].nrmse for k in ("nominal", "identified")}
        assert check["identified"] < 0.025 and check["nominal"] > 10 * check["identified"], channel
    assert identified.check["identified"].tracking_error_missed < 0.2 * identified.check["nominal"].tracking_error_missed
    summary = json.loads(json.dumps(identified.summary(), allow_nan=False))
    assert summary["welch"]["Q4"]["segment_samples"] == 512 and summary["parameters"]["Q4:gain"]["unit"] == "1"


def test_parameters_the_data_cannot_separate_are_refused(small_table, run):
    data = measured(run, 0.01)
    with pytest.raises(ValueError, match=r"displacement_gain and flow_gain cannot be fitted together: .* only as "
                                         r"their product"):
        twin.identify(small_table, data, ["displacement_gain", "flow_gain"], band=(1.0, 20.0))
    # beta / V: the chambers' stiffness is all the loop sees of the bulk modulus and the dead volume
    with pytest.raises(ValueError, match=r"bulk_modulus and dead_volume cannot be told apart .* correlation is "
                                         r"1\.0000"):
        twin.identify(small_table, data, ["bulk_modulus", "dead_volume"], band=(1.0, 20.0), outputs=["Q4"],
                      check=False)
    with pytest.raises(ValueError, match=r"small_table's \[servo\] has no 'valve_frequency' \(another valve"):
        twin.identify(small_table, data, ["valve_frequency"])
    with pytest.raises(ValueError, match=r"'B_acc_x:gain': 'B_acc_x' is not a fitted response"):
        twin.identify(small_table, data, ["B_acc_x:gain"])
    with pytest.raises(ValueError, match=r"no column 'Q4'"):
        twin.identify(small_table, data.select(["reference_stroke"]), ["displacement_gain"])


def test_low_coherence_is_warned_about(small_table, run):
    noisy = measured(run, 1.0, sensor=1.0)  # noise as strong as Q4 itself: coherence 0.2-0.6 above 5 Hz
    with pytest.warns(IdentificationWarning, match=r"low coherence of Q4 per reference_stroke at \d+ of \d+ lines"):
        found = twin.identify(small_table, noisy, PARAMETERS[:2], band=(1.0, 25.0), outputs=["Q4"], check=False)
    assert len(found.warnings) == 1 and "lowest 0." in found.warnings[0]
    for name, value in TRUTH.items():  # weaker data: wider standard errors, which still hold the truth
        assert 3 * 0.003 * value < found.standard_errors[name] and abs(found.parameters[name] - value) < \
            3 * found.standard_errors[name], name


def test_cli_identify_and_the_next_test(tmp_path, capsys, small_table, truth, run):
    data = tmp_path / "white_noise.csv"
    m = measured(run, 0.01)
    data.write_text("t [s],reference_stroke [mm],Q4 [mm],table_acc_x [m/s^2]\n" + "".join(
        f"{t:.4f},{1e3 * r:.10g},{1e3 * q:.10g},{a:.10g}\n"
        for t, r, q, a in zip(m.t, m.channels["reference_stroke"], m.channels["Q4"], m.channels["table_acc_x"])))
    out = tmp_path / "identified"
    assert main(["identify", "--facility", str(SMALL_TABLE), "--measurements", str(data), "--parameters",
                 ",".join(PARAMETERS), "--band", "1,20", "--no-check", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "displacement_gain" in printed and "time domain" not in printed
    report = json.loads((out / "identification.json").read_text())
    found = twin.Facility.from_files(None, out / "identified.toml")
    assert found.servo.values()["displacement_gain"] == report["parameters"]["displacement_gain"]["identified"]
    assert abs(report["parameters"]["Q4:gain"]["identified"] / SENSOR - 1) < 0.02
    assert set(report) >= {"parameters", "correlations", "welch", "frf_errors"} and report["time_domain_check"] is None
    # the next test (another command, 3 s): the identified file predicts it, the nominal one does not
    test = twin.Measurements.from_result(white_noise_run(truth, 7, 3.0), ["reference_stroke", "Q4"])
    errors = {which: compare_with_measurements(twin.simulate(f, command=test.command(), drive="servo"), test,
                                               ["Q4"]).channels["Q4"].nrmse
              for which, f in (("nominal", small_table), ("identified", found))}
    assert errors["identified"] < 0.01 and errors["nominal"] > 0.2
    # a specimen on the platen (--specimen, as every command that runs a facility takes it; the
    # small table has no top plate, the ST1D has) is carried into the identified file
    frame = tmp_path / "frame.toml"
    frame.write_text('[specimen]\nkind = "shear_frame"\nmasses = { value = [300.0], unit = "kg" }\n'
                     'stiffnesses = { value = [3e6], unit = "N/m" }\ndamping_ratio = { value = [0.02], unit = "-" }\n')
    assert main(["identify", "--facility", "lnec_st1d", "--specimen", str(frame), "--measurements", str(data),
                 "--parameters", "displacement_gain", "--outputs", "Q4", "--band", "1,5", "--no-check",
                 "--out", str(tmp_path / "with_frame")]) == 0
    carried = twin.Facility.from_files(None, tmp_path / "with_frame" / "identified.toml")
    assert carried.structure == twin.specimens.read_specimen(frame)
    assert main(["identify", "--facility", str(SMALL_TABLE), "--measurements", str(data), "--parameters",
                 "displacement_gain,flow_gain", "--out", str(tmp_path / "refused")]) == 2
    assert "only as their product" in capsys.readouterr().err and not (tmp_path / "refused").exists()
