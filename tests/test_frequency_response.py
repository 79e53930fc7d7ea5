"""A facility's frequency response per unit of reference acceleration (`twin.frequency_response`)
against the nonlinear twin's: an H1 estimate (Welch, cross over auto spectrum) from a white-noise
run, for each drive.

The linear model is exact to O(Q3) ~ 1e-5 for these small motions; the estimate's error is the
spectral estimate's (120 s of noise, 2048-sample segments: ~2-3 % where the coherence passes
0.98) plus the first-order hold of the sampled reference acceleration, (w dt)^2 / 12 < 0.6 %
below 20 Hz at 2 ms (0.2 % below 12 Hz). Measured: 2.5 % (stroke) and 2.5 % (force) in magnitude, 3.8 % and 3.0 %
complex; the bar is 5 %.
"""
import numpy as np
import pytest
from scipy import signal

import twin
from conftest import h1_estimate

DT = 0.002


@pytest.fixture(scope="module")
def white_noise():
    rng = np.random.default_rng(2)
    sos = signal.butter(4, [0.5, 30], btype="band", fs=1 / DT, output="sos")
    noise = signal.sosfiltfilt(sos, rng.normal(0, 1, int(120 / DT)))
    return twin.Record(dt=DT, acc=0.5 * noise / noise.std(), name="white noise 0.5-30 Hz")


@pytest.mark.parametrize("drive", ["stroke", "force"])
def test_frequency_response_matches_the_nonlinear_twins_h1(eucentre, white_noise, drive):
    run = twin.simulate(eucentre, white_noise, drive=drive, baseline=None)
    f, h1 = h1_estimate(run.reference_acceleration, run.table_acceleration[:, 0], DT)
    assert f.size > 50
    H = twin.frequency_response(eucentre, f, drive=drive, output="table_acceleration").of("table_acceleration")
    np.testing.assert_array_less(np.abs(h1 - H) / np.abs(H), 0.05)


def test_frequency_response_of_a_facility_by_drive(eucentre):
    f = np.array([2.0, 5.0, 11.0])
    force = twin.frequency_response(eucentre, f, drive="force")
    model = twin.linearize(eucentre, drive="force")
    per_newton = twin.frequency_response(model, f)
    # per reference acceleration: the force drive's F = m_II a_ref
    np.testing.assert_allclose(force["table_acc_x"], eucentre.table_mass * per_newton["table_acc_x"], rtol=1e-12)
    assert force.units[force.outputs.index("table_acc_x")] == "m/s^2/(m/s^2)"
    stroke = twin.frequency_response(eucentre, f, drive="stroke", output="stroke")["stroke"]
    # far below the oil column's mode the table follows the stroke: Q4 / a_ref -> 1 / (i w)^2
    low = twin.frequency_response(eucentre, [0.5], drive="stroke", output="stroke").of("Q4")
    # (the departure is ~(f / f_oil)^2: 0.2 % at 0.5 Hz, measured 2.1e-3; 3 % at 2 Hz)
    assert low[0] * (2j * np.pi * 0.5) ** 2 == pytest.approx(1.0, rel=5e-3)
    assert stroke[0] * (2j * np.pi * 2.0) ** 2 == pytest.approx(1.0, rel=5e-2)
    with pytest.raises(ValueError, match=r"needs frequency > 0"):
        twin.frequency_response(eucentre, [0.0, 1.0], drive="stroke")
    with pytest.raises(ValueError, match=r"output= is for a facility"):
        twin.frequency_response(model, f, output="table_acceleration")
    with pytest.raises(ValueError, match=r"dt= and stroke_rate_rms= are for a facility"):
        twin.frequency_response(model, f, dt=0.01)


@pytest.mark.parametrize("options", [dict(drive="stroke"), dict(drive="force"), dict(drive="servo"),
                                     dict(drive="stroke", dt=0.01)])
def test_frequency_response_is_one_type_whatever_its_arguments(eucentre, options):
    """``output=`` and ``outputs=`` give a `FrequencyResponse` alike; ``.of``, ``[name]`` (an
    alias too) and ``outputs=``'s column are the same numbers; magnitude and phase from numpy's."""
    f = np.array([2.0, 5.0, 11.0])
    one = twin.frequency_response(eucentre, f, output="table_acceleration", **options)
    assert type(one) is twin.FrequencyResponse and one.outputs == ("table_acc_x",) and one.response.shape == (3, 1)
    np.testing.assert_array_equal(one.of("table_acceleration"), one["table_acc_x"])
    np.testing.assert_array_equal(one.magnitude, np.abs(one.response))
    np.testing.assert_array_equal(one.phase_deg, np.angle(one.response, deg=True))
    assert one.units == ("m/s^2/(m/s^2)",)
    if "dt" not in options:
        many = twin.frequency_response(eucentre, f, outputs=["table_acceleration", "stroke"], **options)
        assert type(many) is twin.FrequencyResponse
        np.testing.assert_allclose(many.of("table_acc_x"), one.of("table_acc_x"), rtol=1e-12)
    with pytest.raises(KeyError, match="output 'Q2': not computed"):
        one.of("Q2")
