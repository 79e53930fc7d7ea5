"""Calibration and sensitivity: recovery of known parameters from synthetic noisy data,
unidentifiable parameter sets flagged, the soil variants' sums, the twin's linearity."""
import math

import numpy as np
import pytest

from conftest import record_head
from twin.analysis.calibration import calibrate, run_with, soil_variant, target_values
from twin.analysis.sensitivity import sensitivity
from twin.records import Record


@pytest.fixture(scope="module")
def short_record():
    """The first 3 s of El Centro (the strong motion starts at ~1.5 s)."""
    return record_head(3)


def test_soil_variant_scales_and_tilts_the_soil_sums(eucentre):
    nominal = eucentre.spring_sums
    variant = soil_variant(eucentre, {"horizontal_stiffness": 1.5, "vertical_stiffness": 0.5,
                                      "oil_column_damping": 2.0})
    assert math.isclose(variant.spring_sums.nxx, 1.5 * nominal.nxx, rel_tol=1e-12)  # k11
    assert math.isclose(variant.spring_sums.nyy, 0.5 * nominal.nyy, rel_tol=1e-12)  # k22
    assert variant.oil_column_damping == 2.0 * eucentre.oil_column_damping
    assert variant.dashpot_sums == eucentre.dashpot_sums
    # vertical springs (n = (0, 1)): sum k_i x_i = ney; EUCENTRE's bed is uniform and symmetric,
    # so a tilt t keeps the total and gives sum k_i x_i = t sum k_i x_i^2 / max|x|
    tilt = 0.4
    tilted = soil_variant(eucentre, {"stiffness_tilt": tilt})
    vertical = np.abs(np.sin(eucentre.springs.angle)) > 0.5
    k, x = eucentre.springs.coefficient[vertical], eucentre.springs.position[vertical, 0]
    assert abs(nominal.ney) < 1e-6 * k.sum()
    assert math.isclose(tilted.spring_sums.nyy, nominal.nyy, rel_tol=1e-12)
    assert math.isclose(tilted.spring_sums.ney, tilt * (k * x * x).sum() / np.abs(x).max(), rel_tol=1e-12)
    with pytest.raises(ValueError, match="stiffness_tilt = 1.5 must be in"):
        soil_variant(eucentre, {"stiffness_tilt": 1.5})
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['soil_friction'\]"):
        soil_variant(eucentre, {"soil_friction": 1.0})


def test_calibration_recovers_known_parameters_from_noisy_histories(eucentre, short_record):
    """Synthetic measurements: the twin with known soil plus 5 % (of RMS) Gaussian noise on
    four accelerometer histories, fixed seed. The fit must land within 3 standard errors of
    the truth, with standard errors that say something (< 2 % of the value), and the weighted
    residuals must have the noise's variance (m = 1204 data: s is within ~4 % of 1)."""
    truth = {"horizontal_stiffness": 1.3, "vertical_damping": 0.7, "stiffness_tilt": 0.3}
    channels = run_with(eucentre, short_record, truth, rtol=1e-8).channels()
    rng = np.random.default_rng(1)
    targets, sigma = {}, {}
    for name in ("A_acc_x", "A_acc_y", "B_acc_x", "B_acc_y"):
        clean = channels[name][0]
        sigma[name] = 0.05 * np.sqrt(np.mean(clean ** 2))
        targets[name] = clean + rng.normal(0.0, sigma[name], clean.shape)
    fit = calibrate(eucentre, short_record, targets,
                    {"horizontal_stiffness": 1.0, "vertical_damping": 1.0, "stiffness_tilt": 0.0}, sigma=sigma)
    assert fit.identifiable and fit.rank == 3 and fit.condition_number < 100
    assert list(fit.standard_errors) == list(fit.names)
    for name, value in zip(fit.names, fit.values):
        error = fit.standard_errors[name]
        assert abs(value - truth[name]) < 3 * error, (name, value, error)
        assert error < 0.02 * abs(truth[name])
    assert abs(fit.rms - 1.0) < 0.1
    assert fit.as_dict().keys() == truth.keys()
    assert math.isclose(fit.facility.spring_sums.nxx, fit.values[0] * eucentre.spring_sums.nxx, rel_tol=1e-12)
    assert "horizontal_stiffness" in fit.format()


def product_variant(facility, values):
    """Two parameters that enter only as a product (a * b on k11), one (d) that enters nowhere."""
    return soil_variant(facility, {"horizontal_stiffness": values["a"] * values["b"],
                                   "vertical_stiffness": values["c"]})


def test_unidentifiable_parameters_are_flagged_not_fitted(eucentre, short_record):
    record = Record(dt=short_record.dt, acc=short_record.acc[:151], name="El Centro 0-1.5 s", source="")
    result = run_with(eucentre, record, {}, drive="force", rtol=1e-8)
    targets = {name: result.channels()[name][0] for name in ("B_acc_x", "B_acc_y")}
    fit = calibrate(eucentre, record, targets,
                    {"a": (1.1, 0.2, 5.0), "b": (0.9, 0.2, 5.0), "c": (1.05, 0.2, 5.0), "d": 1.0},
                    variant=product_variant, drive="force", max_iterations=25)
    assert not fit.identifiable and fit.rank == 2 and fit.condition_number == math.inf
    errors = fit.standard_errors
    assert errors["a"] == errors["b"] == errors["d"] == math.inf
    assert math.isfinite(errors["c"]) and abs(fit.as_dict()["c"] - 1.0) < 1e-4
    assert any("d: no influence" in flag for flag in fit.flags)
    assert any("rank-deficient" in flag and " a" in flag and " b" in flag for flag in fit.flags)
    assert "unidentified" in fit.format()


def test_targets_and_parameters_are_checked(eucentre, short_record):
    result = run_with(eucentre, short_record, {}, drive="force")
    with pytest.raises(ValueError, match="no channel 'Z_acc_x'"):
        target_values(result, {"Z_acc_x.max": 1.0})
    with pytest.raises(ValueError, match="history has shape"):
        target_values(result, {"B_acc_x": np.zeros(3)})
    with pytest.raises(ValueError, match="start -1.0 must be finite and within"):
        calibrate(eucentre, short_record, {"B_acc_x.max": 0.2}, {"vertical_stiffness": -1.0})
    with pytest.raises(ValueError, match="a zero target needs an explicit sigma"):
        calibrate(eucentre, short_record, {"B_acc_x.max": 0.0}, {"vertical_stiffness": 1.0})


def test_peak_sensitivity_to_scale_is_one_and_initial_offsets_are_derivatives(eucentre, short_record):
    """The twin is linear to ~1e-5 at millimetre motion, so every peak is proportional to the
    record's scale: d ln(peak) / d ln(scale) = 1 (tolerance 1e-3 covers the nonlinearity and the
    integrator's rtol 1e-8 over a 1e-3 step). An initial rotation has p = 0: its log sensitivity
    is undefined (NaN) and the derivative is reported instead."""
    s = sensitivity(eucentre, short_record, {"scale": 1.0, "initial_Q3": 0.0})
    assert np.allclose(s.normalised[:, 0], 1.0, atol=1e-3)
    assert np.all(np.isnan(s.normalised[:, 1])) and np.all(np.isfinite(s.derivative[:, 1]))
    assert np.allclose(s.derivative[:, 0], s.peaks, rtol=1e-3)
    assert "*" in s.format() and "B_acc_x" in s.format()


def test_the_old_budget_keyword_warns_and_names_the_new_one(eucentre, short_record):
    with pytest.warns(DeprecationWarning, match="max_simulations= is deprecated; use max_iterations="):
        with pytest.raises(ValueError, match="targets is empty"):
            calibrate(eucentre, short_record, {}, {"scale": 1.0}, max_simulations=3)
    with pytest.raises(ValueError, match="max_iterations = 0 must be an integer >= 1"):
        calibrate(eucentre, short_record, {"Q1.max": 1.0}, {"scale": 1.0}, max_iterations=0)
    with pytest.raises(TypeError, match="unexpected keyword argument 'max_simulation'"):
        calibrate(eucentre, short_record, {}, {}, max_simulation=3)
