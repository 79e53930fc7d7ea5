"""One reference motion: the exact integrals of the piecewise-linear reference acceleration.

Every route the twin has to the reference stroke (`twin.reference_motion`, the stroke drive's
command, `Result.reference_stroke` of the stroke, force and servo drives, the servo
controller's reference generator at its ticks) is checked against integrals computed without
twin code: the antiderivatives of scipy's degree-1 interpolating B-spline of the acceleration
(exact polynomials, evaluated anywhere), and on a short record Cauchy's formula for the double
integral, ``d(T) = int_0^T (T - s) a(s) ds``, in exact rational arithmetic. The baseline
correction's end-at-rest conditions are checked on the same integrals.

Tolerance: 1e-12 of each channel's peak, the bar's. The integrals are cumulative sums over a
few thousand samples, so round-off reaches n eps ~ 1e-13 of the peak (measured below 2e-13);
the trapezoid of the trapezoid, which these replace, is off by dt^2 (a - a_0) / 12, 2.7e-4 of
El Centro's peak stroke.
"""
from fractions import Fraction

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline

import twin
from conftest import record_head
from twin.drive import make_drive
from twin.records import baseline_correct, integrate, resample
from twin.servo import reference_at

TOL = 1e-12  # of the peak


def exact_integrals(t, acc, times):
    """(d, v, a) at ``times`` [s] of the acceleration ``acc`` linear between the samples ``t``,
    from rest at t[0]: scipy's linear spline and its antiderivatives."""
    spline = make_interp_spline(t, acc, k=1)
    return spline.antiderivative(2)(times), spline.antiderivative(1)(times), spline(times)


def assert_close(got, expected, what):
    peak = np.abs(expected).max()
    error = np.abs(np.asarray(got) - expected).max()
    assert error <= TOL * peak, f"{what}: off by {error:.3g}, {error / peak:.3g} of the peak {peak:.3g}"


def records():
    """Short records at dt = 0.01 s (El Centro's first 3 s), 0.005 s and 1/1024 s (resampled)."""
    head = record_head(3.0)
    return {"0.01": head, "0.005": resample(head, 0.005), "1/1024": resample(head, 1 / 1024)}


RECORDS = records()


@pytest.mark.parametrize("baseline", ["polynomial", None])
@pytest.mark.parametrize("record", [twin.el_centro(), *RECORDS.values()], ids=["el_centro", *RECORDS])
def test_reference_motion_is_the_exact_integral(record, baseline):
    ref = twin.reference_motion(record, baseline=baseline)
    d, v, a = exact_integrals(ref.t, ref.acc, ref.t)
    assert_close(ref.disp, d, "disp")
    assert_close(ref.vel, v, "vel")


def test_integrate_against_cauchys_formula_in_rationals(rng):
    # d(T) = sum over intervals of int (T - s) a(s) ds, a linear on each: per interval
    # (T - t_i) h (a_i + a_(i+1)) / 2 - h^2 (a_i + 2 a_(i+1)) / 6, summed exactly
    n, h = 40, Fraction(1, 100)
    acc = [Fraction(x).limit_denominator(10**6) for x in rng.normal(0.0, 2.0, n)]
    vel, disp = integrate([float(x) for x in acc], float(h))
    for m in range(n):
        T = m * h
        d = sum((T - i * h) * h * (acc[i] + acc[i + 1]) / 2 - h * h * (acc[i] + 2 * acc[i + 1]) / 6
                for i in range(m))
        v = sum(h * (acc[i] + acc[i + 1]) / 2 for i in range(m))
        assert abs(disp[m] - float(d)) <= 1e-15 * max(1.0, abs(float(d))) + 1e-16
        assert abs(vel[m] - float(v)) <= 1e-15 * max(1.0, abs(float(v))) + 1e-16


@pytest.mark.parametrize("record", [twin.el_centro(), *RECORDS.values()], ids=["el_centro", *RECORDS])
def test_baseline_correction_ends_at_rest_on_the_exact_integral(record):
    corrected = baseline_correct(record.acc, record.dt)
    d, v, _ = exact_integrals(record.t, corrected, record.t)
    # both end conditions, on the independent integral and on `integrate`'s, to round-off
    assert abs(d[-1]) <= TOL * np.abs(d).max()
    assert abs(v[-1]) <= TOL * np.abs(v).max()
    vel, disp = integrate(corrected, record.dt)
    assert abs(disp[-1]) <= TOL * np.abs(disp).max()
    assert abs(vel[-1]) <= TOL * np.abs(vel).max()


@pytest.mark.parametrize("kind", ["stroke", "force", "servo"])
def test_result_reference_stroke_is_the_exact_integral(eucentre, kind):
    record = RECORDS["0.01"]
    result = twin.simulate(eucentre, record, drive=kind)
    d, _, _ = exact_integrals(result.t, result.reference_acceleration, result.t)
    assert_close(result.reference_stroke, d, f"{kind} run's reference_stroke")
    assert_close(result.reference_stroke, twin.reference_motion(record).disp, "against reference_motion")


def test_stroke_drive_commands_the_exact_stroke_at_the_samples(eucentre):
    record = RECORDS["0.01"]
    drive = make_drive(eucentre, record, "stroke")
    d, v, _ = exact_integrals(drive.t, drive.reference.acc, drive.t)
    expected = eucentre.oil_column_stiffness * d + eucentre.oil_column_damping * v
    assert_close(drive.command, expected, "F_cmd at the samples")
    assert_close([drive.command_at(t) for t in drive.t], expected, "command_at at the samples")


@pytest.mark.parametrize("name", list(RECORDS))
def test_servo_reference_generator_is_the_exact_integral(eucentre, name):
    # at the ticks of a 1024 Hz controller, between samples for dt = 0.01 and 0.005 s, on them
    # for 1/1024 s; and at mid-intervals
    ref = twin.reference_motion(RECORDS[name])
    rate = eucentre.servo.controller_rate
    ticks = np.arange(int(np.floor(ref.t[-1] * rate + 1e-9)) + 1) / rate
    for times in (ticks, ref.t[:-1] + ref.dt / 2, ref.t):
        got = reference_at(ref, times)
        for column, expected, what in zip(got.T, exact_integrals(ref.t, ref.acc, times), ("d_r", "v_r", "a_r")):
            assert_close(column, expected, f"{what} at dt = {name}")


@pytest.mark.parametrize("name", list(RECORDS))
def test_servo_run_gives_its_controller_the_exact_reference(eucentre, name, monkeypatch):
    # what the kernel receives: the reference generator's values at the event grid's ticks
    from twin.kernels import compiled

    seen = []

    def spy(reference, times):
        out = reference_at(reference, times)
        seen.append((np.array(times), out))
        return out

    monkeypatch.setattr(compiled, "reference_at", spy)
    record = RECORDS[name]
    result = twin.simulate(eucentre, record, drive="servo")
    times, told = seen[-1]  # the run's (a tuning of the servo before it may run the kernel too)
    rate = eucentre.servo.controller_rate
    np.testing.assert_allclose(times * rate, np.round(times * rate), rtol=0, atol=1e-6)  # ticks k / rate
    ref = twin.reference_motion(record)
    d, v, a = exact_integrals(ref.t, ref.acc, times)
    assert_close(told[:, 0], d, "the controller's d_r")
    assert_close(told[:, 1], v, "the controller's v_r")
    assert_close(told[:, 2], a, "the controller's a_r")
    # and what the result reports at the samples the controller was told there too
    on_sample = np.isin(np.round(times / record.dt, 6), np.arange(record.n))
    told_there = told[on_sample, 0]
    at = np.round(times[on_sample] / record.dt).astype(int)
    assert_close(result.reference_stroke[at], told_there, "reference_stroke against the controller's d_r")


def test_the_independent_route_is_exact_on_a_ramp():
    # the route itself: a = c t (linear, so its own interpolant) integrates to c t^3 / 6
    t = np.arange(101) * 0.01
    d, v, a = exact_integrals(t, 0.7 * t, t)
    np.testing.assert_allclose(d, 0.7 * t**3 / 6, rtol=1e-13, atol=1e-17)
    np.testing.assert_allclose(v, 0.7 * t**2 / 2, rtol=1e-13, atol=1e-17)
