"""Tests of twin.tracking: fidelity figures against closed forms, a physical run that must
track, and the paper's Tables 2-4 as data and as regenerated tables."""
import dataclasses

import numpy as np
import pytest

import twin
from twin.records import Record
from twin.tracking import paper_peaks, paper_table, table_tracking, tracking_of, virtual_sensor_table

DT = 0.01
T = np.arange(0.0, 40.0, DT)
SIGNAL = np.sin(2 * np.pi * 1.0 * T) * np.sin(np.pi * T / T[-1])  # a 1 Hz burst, smooth ends


def test_identical_histories_track_perfectly():
    tr = tracking_of(SIGNAL, SIGNAL, DT)
    assert tr.peak_ratio == 1.0 and tr.nrmse == 0.0
    assert all(ratio == pytest.approx(1.0, rel=1e-12) for _, _, ratio in tr.band_ratios)


def test_a_scaled_history_gives_the_scale_everywhere():
    # peak, RMS and the linear oscillator's spectrum all scale with the amplitude
    tr = tracking_of(1.1 * SIGNAL, SIGNAL, DT)
    assert tr.peak_ratio == pytest.approx(1.1, rel=1e-12)
    assert tr.nrmse == pytest.approx(0.1, rel=1e-12)
    assert all(ratio == pytest.approx(1.1, rel=1e-12) for _, _, ratio in tr.band_ratios)


def test_a_delay_gives_the_closed_form_error():
    # sin(w (t - tau)) - sin(w t) has amplitude 2 sin(w tau / 2): the nrmse of a pure sine
    # over whole periods, exact up to the sampled mean of sin^2 (round-off over 40 periods)
    tau, w = 0.03, 2 * np.pi
    tr = tracking_of(np.sin(w * (T - tau)), np.sin(w * T), DT)
    assert tr.nrmse == pytest.approx(2 * np.sin(w * tau / 2), rel=1e-6)
    assert tr.peak_ratio == pytest.approx(1.0, abs=2e-3)  # samples miss the crest by < 1 - cos(w dt / 2)


def test_bands_must_hold_periods():
    with pytest.raises(ValueError, match="band"):
        tracking_of(SIGNAL, SIGNAL, DT, bands=((5.0, 6.0),))


@pytest.mark.parametrize("dt", [0.01, 0.002])
def test_a_slow_stroke_drive_tracks_its_reference(dt):
    # A 0.5 Hz sine, far below the oil-column mode (wn^2 = k4 / m_II, 10.9 Hz): the table's gain
    # is the mode's quasi-static 1 / (1 - (f/fn)^2) (+0.2 %) at any sampling, since the drive's
    # command k4 r + d4 r' follows the exact reference between samples (a chord of r between
    # them would sit below the curve by dt^2 r'' / 12 on average, which the stiff oil column
    # would turn into a gain 1 - (wn dt)^2 / 12, -3.9 % at dt = 0.01 s). The reaction mass's
    # motion adds < 1e-3 at 0.5 Hz; the baseline correction the same to both.
    facility = twin.Facility.eucentre()
    t = np.arange(0.0, 12.0, dt)
    record = Record(dt, 2.0 * np.sin(2 * np.pi * 0.5 * t) * np.sin(np.pi * t / t[-1]) ** 2, name="slow sine")
    result = twin.simulate(facility, record, drive="stroke")
    tr = table_tracking(result, periods=np.geomspace(0.5, 4.0, 12), bands=((0.5, 4.0),))
    wn = np.sqrt(facility.oil_column_stiffness / facility.table_mass)
    gain = 1 / (1 - (2 * np.pi * 0.5 / wn) ** 2)
    assert tr.peak_ratio == pytest.approx(gain, abs=1.5e-3)
    assert tr.band_ratios[0][2] == pytest.approx(gain, abs=1.5e-3)
    assert tr.nrmse < abs(1 - gain) + 2e-3  # the error is that gain, in phase


def test_paper_peaks_are_the_printed_values_in_si():
    peaks = paper_peaks()
    assert "Section 4.2" in peaks["source"]
    assert peaks["table_3"]["horizontal"]["experimental_B"] == pytest.approx((3.939e-3, -4.343e-3))
    assert peaks["table_2"]["vertical"]["numerical_A"] == (0.065, -0.061)
    # the paper's printed ratios are its own peaks divided, to about its two decimals (Table 3
    # vertical truncates: 2.109 / 1.495 = 1.411 is printed 1.40) - except one misprint, kept as
    # printed in the data file: Table 4 vertical negative, -0.122 / -0.131 = 0.93, printed 0.89
    for name in ("table_2", "table_3", "table_4"):
        for component in ("horizontal", "vertical"):
            row = peaks[name][component]
            recomputed = np.divide(row["numerical_B"], row["experimental_B"])
            printed = np.array(row["ratio_B_exp"])
            if (name, component) == ("table_4", "vertical"):
                assert printed[1] == 0.89 and recomputed[1] == pytest.approx(0.931, abs=1e-3)
                printed, recomputed = printed[:1], recomputed[:1]
            np.testing.assert_allclose(printed, recomputed, atol=0.011)


def test_regenerated_table_uses_the_runs_sensors():
    record = Record(twin.el_centro().dt, twin.el_centro().acc[:600], name="El Centro, first 6 s")
    result = twin.simulate(twin.Facility.eucentre(), record, drive="stroke")
    table = paper_table(2, result)
    b = result.sensors["B"].acceleration
    horizontal_positive = table.rows[0]
    assert horizontal_positive[:2] == ("Horizontal", "Positive")
    assert horizontal_positive[2] == b[:, 0].max()
    assert horizontal_positive[5] == pytest.approx(result.sensors["A"].acceleration[:, 0].max() / b[:, 0].max())
    assert "regenerated" in table.format() and "+0.229" in table.format()
    text = virtual_sensor_table(result)
    assert len(text.splitlines()) == 6 and "geophone" not in text  # A, B, C acc; B, D vel
    velocity_b = result.sensors["B"].velocity[:, 1].min() * 1e3
    assert f"{velocity_b:+.3f}" in text
    with pytest.raises(ValueError, match="no sensor 'B'"):
        paper_table(3, dataclasses.replace(result, sensors={}))
    with pytest.raises(ValueError, match="2, 3, 4"):
        paper_table(5)
