"""Drive-signal iteration (`twin.compensate`), each check by a route of its own:

- the per-frequency error law ``E_{k+1} = (1 - alpha H / H_model) E_k`` on the linear stroke drive,
  with a model whose phase error is injected on purpose, against the prediction from the linear
  model's FRF alone: the measured ratio of the error's band energies per iteration;
- the noise identification (the twin's time-domain runs, H1) against the linear model's FRF as the
  sampled drive sees it (first-order hold and its aliases), for the force and stroke drives;
- the replay: the drive is its own reference motion, and `twin.simulate` of it with the default
  processing, without processing, and after a round trip through a PEER file, gives the run
  whose error the history reports;
- the bar's behaviour on the servo (error never growing by more than 10 %, NRMSE <= 0.05, peak
  ratio in [0.97, 1.03]) on El Centro and a synthetic high-frequency record;
- the stroke check and bad arguments, each named in its error.
"""
import math

import numpy as np
import pytest

import twin
from conftest import exact_integrals
from twin.analysis.compensation import (CompensationError, IdentifiedFRF, band_limited_noise, compensate,
                                        identify_frf)
from twin.records import baseline_correct, resample, write_at2


@pytest.fixture(scope="module")
def eucentre():
    return twin.Facility.eucentre()


@pytest.fixture(scope="module")
def excerpt():
    """The first 20 s of El Centro (its strong motion)."""
    record = twin.el_centro()
    return twin.Record(record.dt, record.acc[:2001], name="El Centro 1940, first 20 s")


def band_energy_ratio(before, after, dt, lo, hi):
    f = np.fft.rfftfreq(before.size, dt)
    inside = (f >= lo) & (f < hi)
    e0, e1 = np.fft.rfft(before)[inside], np.fft.rfft(after)[inside]
    return math.sqrt(np.sum(np.abs(e1) ** 2) / np.sum(np.abs(e0) ** 2))


@pytest.mark.parametrize("phase, converges", [(50.0, True), (130.0, False)])
def test_error_law_per_frequency_against_the_linear_frf(eucentre, excerpt, phase, converges):
    # 2 ms: the stroke drive's sampled response is the linear model's to 1 % (tests/test_frequency_response)
    record = resample(excerpt, 0.002)
    gain = 0.5
    model = identify_frf(eucentre, record.dt, drive="stroke", identification="linear", resolution=0.05)
    wrong = model.perturbed(phase=phase)
    comp = compensate(eucentre, record, drive="stroke", identification=wrong, gain=gain, max_iterations=3, tol=0.0,
                      band=(0.2, 30.0), regularisation=0.0, min_coherence=0.0)
    # prediction from the FRFs alone: H / H_model = H_lin / (H_lin e^(i phase)) = e^(-i phase)
    predicted = abs(1 - gain * np.exp(-1j * math.radians(phase)))
    assert (predicted < 1) == converges
    errors = [comp.target - t.achieved for t in comp.trackings]
    for k in (1, 2):  # the corrections (iteration 0 -> 1 also applies the law, from the record)
        for lo, hi in ((0.5, 2.0), (2.0, 5.0), (5.0, 12.0)):
            measured = band_energy_ratio(errors[k], errors[k + 1], record.dt, lo, hi)
            assert measured == pytest.approx(predicted, abs=0.04), (k, lo, hi)
    ratios = comp.history[1:] / comp.history[:-1]
    assert np.all(ratios < 1) if converges else np.all(ratios > 1)


@pytest.mark.parametrize("drive", ["force", "stroke"])
def test_noise_identification_matches_the_sampled_linear_model(eucentre, drive):
    dt = 0.01
    noise = identify_frf(eucentre, dt, drive=drive, identification="noise", band=(0.5, 45.0), level=0.3,
                         duration=120.0, resolution=0.1)
    linear = identify_frf(eucentre, dt, drive=drive, identification="linear", resolution=0.1)
    f = noise.frequency
    use = (f >= 1.0) & (f <= 40.0) & (noise.coherence > 0.98)
    assert use.sum() > 300
    h_lin, _ = linear.at(f[use])
    sampled = np.abs(noise.response[use] - h_lin) / np.abs(h_lin)
    assert sampled.max() < 0.05 and np.median(sampled) < 0.01
    # the continuous response alone (no hold, no aliases) misses by far more at 10 ms
    raw = twin.frequency_response(eucentre, f[use], drive=drive, output="table_acceleration")["table_acceleration"]
    continuous = np.abs(noise.response[use] - raw) / np.abs(raw)
    assert np.median(continuous) > 2 * np.median(sampled) and continuous.max() > 0.07


def test_replay_reproduces_the_final_fidelity(eucentre, excerpt, tmp_path):
    comp = compensate(eucentre, excerpt, drive="servo", max_iterations=3, tol=0.0)
    assert comp.best == len(comp.history) - 1
    drive = comp.drive_signal
    np.testing.assert_allclose(baseline_correct(drive.acc, drive.dt), drive.acc, rtol=0, atol=1e-12 * drive.pga)
    target = twin.reference_motion(excerpt).acc
    np.testing.assert_array_equal(comp.target, target)
    # the final run's reference stroke is the exact double integral of its reference acceleration
    stroke, _, _ = exact_integrals(drive.dt, comp.result.reference_acceleration, comp.result.t)
    np.testing.assert_allclose(comp.result.reference_stroke, stroke, rtol=0, atol=1e-12 * np.abs(stroke).max())
    write_at2(drive, tmp_path / "drive.AT2")
    from_file = twin.read_record(tmp_path / "drive.AT2")
    for replay in (twin.simulate(eucentre, drive, drive="servo"),
                   twin.simulate(eucentre, drive, drive="servo", baseline=None),
                   twin.simulate(eucentre, from_file, drive="servo")):
        achieved = replay.table_acceleration[:, 0]
        nrmse = np.sqrt(np.mean((achieved - target) ** 2)) / np.sqrt(np.mean(target ** 2))
        assert nrmse == pytest.approx(comp.history[-1], rel=1e-6)
        np.testing.assert_allclose(achieved, comp.result.table_acceleration[:, 0], rtol=0,
                                   atol=1e-6 * np.abs(target).max())


def synthetic_high_frequency():
    noise = band_limited_noise(0.002, 12.0, (5.0, 40.0), 1.0, seed=3)
    envelope = np.minimum(1.0, noise.t / 2.0) * np.minimum(1.0, (12.0 - noise.t) / 3.0)
    acc = noise.acc * envelope
    return twin.Record(0.002, acc * 4.0 / np.abs(acc).max(), name="synthetic 5-40 Hz")


@pytest.mark.parametrize("which", [pytest.param("el_centro", marks=pytest.mark.xdist_group("el_centro_compensation")),
                                   "synthetic"])
def test_servo_meets_the_bar(eucentre, which, request):
    if which == "el_centro":
        record, comp = twin.el_centro(), request.getfixturevalue("el_centro_compensation")
    else:
        record = synthetic_high_frequency()
        comp = twin.compensate(eucentre, record, drive="servo")
    h = comp.history
    assert np.all(h[1:] <= 1.10 * h[:-1])
    assert h[comp.best] <= 0.05 and h[comp.best] < 0.25 * h[0]
    result = comp.result
    target = twin.reference_motion(record).acc
    peak = np.abs(result.table_acceleration[:, 0]).max() / np.abs(target).max()
    assert 0.97 <= peak <= 1.03
    assert len(comp.trackings) == len(h) and len(comp.drive_signals) == len(h)


def test_stroke_beyond_the_limit_is_a_clear_error(eucentre, excerpt):
    needed = np.abs(twin.reference_motion(excerpt.scaled(8.0)).disp).max()
    assert needed > eucentre.limits.stroke
    with pytest.raises(CompensationError, match=r"stroke of .* beyond the facility's stroke limit 0\.5 m"):
        compensate(eucentre, excerpt.scaled(8.0), drive="servo", max_iterations=1)


def test_the_drives_stroke_is_checked_too(eucentre, excerpt):
    # a model that asks for 20 times the motion at low frequencies: a corrected drive (iteration 1
    # or 2, as the first run's low-frequency error decides), not the target, overshoots
    model = identify_frf(eucentre, excerpt.dt, drive="stroke", identification="linear")
    weak = IdentifiedFRF(model.frequency, np.where(model.frequency < 1.0, 0.05, 1.0) * model.response,
                         model.coherence)
    with pytest.raises(CompensationError, match="the drive of iteration [12] needs a stroke"):
        compensate(eucentre, excerpt.scaled(4.0), drive="stroke", identification=weak, gain=1.0,
                   regularisation=0.0, max_iterations=2, tol=0.0)


@pytest.mark.parametrize("options, message", [
    ({"max_iterations": 0}, "max_iterations"), ({"gain": 2.5}, "gain"), ({"gain": 0.0}, "gain"),
    ({"regularisation": -1.0}, "regularisation"), ({"band": (10.0, 5.0)}, "band"),
    ({"band": (0.0, 1000.0)}, "band"), ({"band": "wide"}, "band"), ({"drive": "hydraulic"}, "drive"),
    ({"identification": "magic"}, "identification"), ({"min_coherence": 1.5}, "min_coherence"),
    ({"start": "zero"}, "start"), ({"tol": -0.1}, "tol"), ({"noise_level": 0.0}, "noise_level"),
])
def test_bad_arguments_name_the_argument(eucentre, excerpt, options, message):
    with pytest.raises(ValueError, match=f"compensate: {message}"):
        compensate(eucentre, excerpt, **options)


def test_bad_record_and_facility_are_type_errors(eucentre, excerpt):
    with pytest.raises(TypeError, match="record must be a twin.Record"):
        compensate(eucentre, excerpt.acc)
    with pytest.raises(TypeError, match="facility must be a twin.Facility"):
        compensate("eucentre", excerpt)


def test_linear_identification_of_the_servo(eucentre, excerpt):
    # the digital loop's linear model, sampled as the drive sees it, against the twin's noise H1
    linear = identify_frf(eucentre, excerpt.dt, drive="servo", identification="linear")
    noise = identify_frf(eucentre, excerpt.dt, drive="servo", identification="noise", band=(0.2, 45.0), level=0.05,
                         duration=120.0, resolution=0.1)
    use = (noise.frequency >= 0.5) & (noise.frequency <= 40.0) & (noise.coherence > 0.98)
    h_lin, _ = linear.at(noise.frequency[use])
    relative = np.abs(noise.response[use] - h_lin) / np.abs(h_lin)
    # measured 5.8 % at most (near the 10-15 Hz peak: the seal friction and the orifice law make the loop
    # level-dependent, 2.5 % between 0.05 and 0.5 m/s^2 rms there), median 1 %
    assert use.sum() > 300 and relative.max() < 0.08 and np.median(relative) < 0.02
    comp = compensate(eucentre, excerpt, drive="servo", identification="linear", max_iterations=4)
    assert comp.history[comp.best] <= 0.01 and np.all(comp.history[1:] < comp.history[:-1])


def test_yielding_specimen_is_identified_at_low_level_and_says_so(eucentre, excerpt):
    frame = twin.specimens.read_specimen(twin.facility.bundled_model("specimens/three_storey_frame.toml"))
    # the default 120 s of identification noise (measured: error 0.35 -> 0.061, the same as with 240 s)
    comp = compensate(eucentre.with_specimen(frame), excerpt, drive="servo", max_iterations=2, tol=0.0)
    assert "low level" in comp.note and "Bouc-Wen" in comp.note
    assert comp.frf.level == pytest.approx(0.1 * np.sqrt(np.mean(comp.target ** 2)))
    assert comp.history[-1] < 0.5 * comp.history[0]


def test_cli_writes_the_drive_history_and_plots(eucentre, excerpt, tmp_path, capsys):
    from twin.cli import main

    write_at2(excerpt, tmp_path / "record.AT2")
    out = tmp_path / "out"
    code = main(["compensate", "--record", str(tmp_path / "record.AT2"), "--max-iterations", "3", "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == 0 and "<- drive" in printed
    drive = twin.read_record(out / "drive.AT2")
    history = np.loadtxt(out / "history.csv", delimiter=",", skiprows=1)
    assert history.shape[1] == 3 and history[0, 1] > 0.05 and history[-1, 1] <= 0.01
    replay = twin.simulate(eucentre, drive)  # the CLI's default drive is the library's
    target = twin.reference_motion(excerpt).acc
    achieved = replay.table_acceleration[:, 0]
    nrmse = np.sqrt(np.mean((achieved - target) ** 2)) / np.sqrt(np.mean(target ** 2))
    assert nrmse == pytest.approx(history[-1, 1], rel=1e-6)
    assert np.array_equal(twin.read_record(out / "drive.csv").acc, drive.acc)
    assert {p.name for p in (out / "plots").iterdir()} == {"tracking.png", "spectra.png", "history.png", "frf.png"}


def test_cli_bad_input_exits_2(tmp_path, capsys):
    from twin.cli import main

    assert main(["compensate", "--scale", "8", "--out", str(tmp_path / "o"), "--no-plots"]) == 2
    assert "stroke limit" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_the_old_budget_name_still_works_with_a_warning(eucentre, excerpt):
    with pytest.warns(DeprecationWarning, match="use max_iterations="), pytest.raises(ValueError, match="max_iterations"):
        compensate(eucentre, excerpt, iterations=0)
