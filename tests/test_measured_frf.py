"""The measured FRF (`twin.analysis.measured_frf`) against a linear system known in closed form,
and ``twin frf --measured``.

The system: a second-order low-pass H(s) = w_n^2 / (s^2 + 2 zeta w_n s + w_n^2), 5 Hz, zeta 0.3,
driven by white noise held over each sample, ``scipy.signal.lsim`` with ``interp=False``: its
samples are exactly those of the zero-order-hold equivalent (`scipy.signal.cont2discrete`,
"zoh"), whose response at z = exp(i w dt) is the truth H1 estimates. Output noise of half the
response's RMS brings the coherence down to 0.1-0.99 across the band. Tolerance: Bendat &
Piersol's normalised random error of |H1|, eps = sqrt(1 - g^2) / (|g| sqrt(2 n_d)), per line;
the errors over eps, z = (|H1| - |H|) / (|H| eps), have unit RMS for the estimator as stated
(the phase error in radians over eps too), about 3 % above it for 50 % overlapped Hann windows
(Welch 1967), measured 1.08 and 1.06 on average over 12 seeds; asserted within 0.8-1.35 and a
mean within 0.5 (a bias of a tenth of eps would already show). The leakage bias at the
resonance, (B_e / B_r)^2 / 3 = (0.29 Hz / 3 Hz)^2 / 3 = 0.3 %, is below a tenth of eps there.
H2 (G_yy / G_yx) would be biased by 1 / g^2, a conjugated cross-spectrum flips the phase.
"""
import re

import numpy as np
import pytest
from scipy import signal

import twin
from twin.analysis.measured_frf import measured_frf, measured_frf_of, per_reference_stroke, welch_segment
from twin.cli import main

DT, N = 0.005, 40_000
WN, ZETA = 2 * np.pi * 5.0, 0.3


@pytest.fixture(scope="module")
def white_noise_test():
    system = signal.lti([WN ** 2], [1.0, 2 * ZETA * WN, WN ** 2])
    rng = np.random.default_rng(3)
    t = np.arange(N) * DT
    x = rng.standard_normal(N)
    _, y, _ = signal.lsim(system, x, t, interp=False)
    num, den, _ = signal.cont2discrete((system.num, system.den), DT, method="zoh")
    return t, x, y, y + 0.5 * np.std(y) * rng.standard_normal(N), (num.ravel(), den)


def truth(frequency, zoh):
    return signal.freqz(*zoh, worN=frequency, fs=1 / DT)[1]


def test_h1_within_its_random_error(white_noise_test):
    t, x, _, noisy, zoh = white_noise_test
    frf = measured_frf(t, x, noisy, band=(1.0, 20.0))
    h = truth(frf.frequency, zoh)
    assert frf.segment_samples == 1024 and frf.averages == 77 and frf.window == "hann" and frf.overlap == 0.5
    assert frf.frequency[0] >= 1.0 and frf.frequency[-1] <= 20.0 and frf.resolution == pytest.approx(1 / 5.12)
    assert 0.05 < frf.coherence.min() < 0.5 < 0.95 < frf.coherence.max()  # the band spans good and poor lines
    z = (np.abs(frf.response) - np.abs(h)) / (np.abs(h) * frf.random_error)
    z_phase = np.angle(frf.response / h) / frf.random_error
    for errors in (z, z_phase):
        assert 0.8 < np.sqrt(np.mean(errors ** 2)) < 1.35
        assert abs(errors.mean()) < 0.5


def test_without_noise_the_response_itself(white_noise_test):
    t, x, clean, _, zoh = white_noise_test
    frf = measured_frf(t, x, clean, band=(1.0, 20.0))
    h = truth(frf.frequency, zoh)
    # only leakage is left (coherence 0.994 at the resonance), so eps is small and still holds
    assert np.abs(frf.response / h - 1).max() < 0.03
    assert np.median(np.abs(frf.response / h - 1)) < 2 * np.median(frf.random_error)


def test_segment_rule():
    samples, note = welch_segment(0.005, 40_000, 1.0)  # 4 lines below 1 Hz: 4 / (1 Hz dt) = 800 -> 1024
    assert samples == 1024 and "4 lines below" in note
    samples, note = welch_segment(0.005, 4000, 0.5)  # 20 s: the 8 averages win over 1600 -> 2048
    assert samples == 512 and (4000 - 512) // 256 + 1 >= 8 and "not 4" in note
    with pytest.raises(ValueError, match=r"band = \(1\.0, 150\.0\) Hz: need 0 < f_low < f_high <= 100 Hz"):
        measured_frf(np.arange(100) * 0.005, np.ones(100), np.ones(100), band=(1.0, 150.0))


def test_the_twins_own_run_measured_is_its_linear_response(eucentre):
    """H1 of a 20 um noise command run on the twin's servo loop against the linear loop's response
    per reference stroke (`per_reference_stroke`): one model, two routes (integration,
    linearisation about rest). At 20 um the seals' friction and the orifice law stay in their
    linear range (at 2 mm the run's H1 departs by 3 % from the response at rest, measured: the
    amplitude dependence a linear fit cannot follow). Tolerance: the random error eps (8 averages,
    median 0.3 %) and the spline's reference against the continuous one, at 200 Hz well under
    1 % below 10 Hz: the median error within 2 eps, the largest within 2 %."""
    rng = np.random.default_rng(5)
    dt, n = 0.005, 2400
    noise = signal.sosfiltfilt(signal.butter(4, 12.0, fs=1 / dt, output="sos"), rng.standard_normal(n))
    stroke = 2e-5 * noise / noise.std() * signal.windows.tukey(n, 0.1)
    run = twin.simulate(eucentre, command=(np.arange(n) * dt, stroke), drive="servo")
    frf = measured_frf_of(twin.Measurements.from_result(run, ["reference_stroke", "Q4"]), band=(1.0, 10.0))
    error = np.abs(frf.response / per_reference_stroke(eucentre, frf.frequency, drive="servo") - 1)
    assert frf.averages == 8 and frf.coherence.min() > 0.99
    assert np.median(error) < 2 * np.median(frf.random_error) and error.max() < 0.02


def test_cli_frf_measured(tmp_path, capsys, eucentre):
    dt, n = 0.005, 2400
    t = np.arange(n) * dt
    rng = np.random.default_rng(6)
    stroke = 1e-3 * rng.standard_normal(n)
    table = np.convolve(stroke, [0.5, 0.5], mode="same")  # any response: the command's own moving mean
    path = tmp_path / "wn.csv"
    path.write_text("t [s],reference_stroke [mm],Q4 [mm]\n" + "".join(
        f"{a:.4f},{1e3 * b:.8g},{1e3 * c:.8g}\n" for a, b, c in zip(t, stroke, table)))
    assert main(["frf", "--measured", str(path), "--f-min", "1", "--f-max", "10"]) == 0
    printed = capsys.readouterr().out
    assert "the twin's, drive servo" in printed  # a measured FRF: the servo loop's, without --drive
    assert "Q4 per reference_stroke" in printed and "|H twin|" in printed and "mean absolute" in printed
    first = next(line for line in printed.splitlines() if re.match(r"\s+1\.\d+\s", line))
    f = float(first.split()[0])
    assert float(first.split()[1]) == pytest.approx(abs(np.cos(np.pi * f * dt)), rel=0.05)  # |H| of the mean
    path.write_text("t [s],reference_stroke [mm]\n0,1\n0.005,2\n")
    assert main(["frf", "--measured", str(path)]) == 2
    assert "wn.csv: no column 'Q4'" in capsys.readouterr().err
