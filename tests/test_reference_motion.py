"""One reference motion: the exact integrals of the piecewise-linear reference acceleration.

Every route the twin has to the reference stroke (`twin.reference_motion`, the stroke drive's
command, `Result.reference_stroke` of the stroke, force and servo drives, the servo
controller's reference generator at its ticks) is checked against integrals computed without
twin code and without its round-off: Cauchy's formula for the double integral,
``d(t) = int_0^t (t - s) a(s) ds = t v(t) - int_0^t s a(s) ds``, with ``a`` linear between the
samples, in 50-digit decimal arithmetic (the samples, dt and the times are floats, which
convert exactly), rounded to a float once at the end. The baseline correction's end-at-rest
conditions are checked on the same integrals.

Tolerance: 1e-12 of each channel's peak, the bar's. The twin's integrals are cumulative sums
over a few thousand samples: their round-off grows like sqrt(n) eps, n eps ~ 1e-12 at worst
(measured at most 1.3e-13 here, 4e-14 on the shared records); the trapezoid of the trapezoid,
which they replace, is off by dt^2 (a - a_0) / 12, 2.7e-4 of El Centro's peak stroke.
"""
import functools

import numpy as np
import pytest

import twin
from conftest import exact_integrals, record_head
from twin.drive import make_drive
from twin.records import baseline_correct, integrate, integrate_transfer, resample
from twin.servo import reference_at

TOL = 1e-12  # of the peak
EPS = np.finfo(float).eps


def assert_close(got, expected, what):
    peak = np.abs(expected).max()
    error = np.abs(np.asarray(got) - expected).max()
    assert error <= TOL * peak, f"{what}: off by {error:.3g}, {error / peak:.3g} of the peak {peak:.3g}"


RESAMPLED = {"0.01": None, "0.005": 0.005, "1/1024": 1 / 1024}  # name -> dt [s] (None: as recorded)
NAMES = tuple(RESAMPLED)
# one worker makes the resampled records once for the whole module
pytestmark = pytest.mark.xdist_group("reference_motion")


@functools.cache
def record_named(name):
    """El Centro whole ("el_centro"), or its first 3 s at dt = 0.01 s, resampled to 0.005 s and
    1/1024 s (made on first use: the resampling takes ~1 s, not spent at collection)."""
    if name == "el_centro":
        return twin.el_centro()
    head = record_head(3.0)
    return head if RESAMPLED[name] is None else resample(head, RESAMPLED[name])


@pytest.mark.parametrize("baseline", ["polynomial", None])
@pytest.mark.parametrize("name", ["el_centro", *NAMES])
def test_reference_motion_is_the_exact_integral(name, baseline):
    record = record_named(name)
    ref = twin.reference_motion(record, baseline=baseline)
    d, v, _ = exact_integrals(ref.dt, ref.acc, ref.t)
    assert_close(ref.disp, d, "disp")
    assert_close(ref.vel, v, "vel")


@pytest.mark.parametrize("name", ["el_centro", *NAMES])
def test_baseline_correction_ends_at_rest_on_the_exact_integral(name):
    record = record_named(name)
    corrected = baseline_correct(record.acc, record.dt)
    d, v, _ = exact_integrals(record.dt, corrected, record.t)
    # Both end conditions to round-off. The fit cancels the uncorrected record's integrals,
    # sums over n samples, so what is left is n eps of their scale (measured 0.1 to 0.25 n eps,
    # 5e-13 of the peak stroke at 1/1024 s); 10 n eps leaves room. The trapezoid's correction
    # ended the exact integral 1e-6 (El Centro) to 3e-4 (its first 3 s) of the peak off rest.
    raw_vel, raw_disp = integrate(record.acc, record.dt)
    round_off = 10 * record.n * EPS
    assert abs(d[-1]) <= round_off * max(np.abs(raw_disp).max(), np.abs(d).max())
    assert abs(v[-1]) <= round_off * max(np.abs(raw_vel).max(), np.abs(v).max())
    # and `integrate`'s integral of the corrected record is the exact one there
    vel, disp = integrate(corrected, record.dt)
    assert abs(disp[-1] - d[-1]) <= TOL * np.abs(d).max()
    assert abs(vel[-1] - v[-1]) <= TOL * np.abs(v).max()


@pytest.mark.parametrize("kind", ["stroke", "force", "servo"])
def test_result_reference_stroke_is_the_exact_integral(eucentre, kind):
    record = record_named("0.01")
    result = twin.simulate(eucentre, record, drive=kind)
    d, _, _ = exact_integrals(record.dt, result.reference_acceleration, result.t)
    assert_close(result.reference_stroke, d, f"{kind} run's reference_stroke")
    assert_close(result.reference_stroke, twin.reference_motion(record).disp, "against reference_motion")


def test_stroke_drive_commands_the_exact_stroke_at_the_samples(eucentre):
    record = record_named("0.01")
    drive = make_drive(eucentre, record, "stroke")
    d, v, _ = exact_integrals(record.dt, drive.reference.acc, drive.t)
    expected = eucentre.oil_column_stiffness * d + eucentre.oil_column_damping * v
    assert_close(drive.command, expected, "F_cmd at the samples")
    assert_close([drive.command_at(t) for t in drive.t], expected, "command_at at the samples")


@pytest.mark.parametrize("name", NAMES)
def test_servo_reference_generator_is_the_exact_integral(eucentre, name):
    # at the ticks of a 1024 Hz controller, between samples for dt = 0.01 and 0.005 s, on them
    # for 1/1024 s; and at mid-intervals
    ref = twin.reference_motion(record_named(name))
    rate = eucentre.servo.controller_rate
    ticks = np.arange(int(np.floor(ref.t[-1] * rate + 1e-9)) + 1) / rate
    for times in (ticks, ref.t[:-1] + ref.dt / 2, ref.t):
        got = reference_at(ref, times)
        for column, expected, what in zip(got.T, exact_integrals(ref.dt, ref.acc, times), ("d_r", "v_r", "a_r")):
            assert_close(column, expected, f"{what} at dt = {name}")


@pytest.mark.parametrize("name", NAMES)
def test_servo_run_gives_its_controller_the_exact_reference(eucentre, name, monkeypatch):
    # what the kernel receives: the reference generator's values at the event grid's ticks
    from twin.kernels import compiled, python

    seen = []

    def spy(reference, times):
        out = reference_at(reference, times)
        seen.append((np.array(times), out))
        return out

    for kernel in (compiled, python):  # the Python kernel runs where the compiled one is missing
        monkeypatch.setattr(kernel, "reference_at", spy)
    record = record_named(name)
    result = twin.simulate(eucentre, record, drive="servo")
    times, told = seen[-1]  # the run's (a tuning of the servo before it may run the kernel too)
    rate = eucentre.servo.controller_rate
    np.testing.assert_allclose(times * rate, np.round(times * rate), rtol=0, atol=1e-6)  # ticks k / rate
    ref = twin.reference_motion(record)
    d, v, a = exact_integrals(ref.dt, ref.acc, times)
    assert_close(told[:, 0], d, "the controller's d_r")
    assert_close(told[:, 1], v, "the controller's v_r")
    assert_close(told[:, 2], a, "the controller's a_r")
    # and what the result reports at the samples the controller was told there too
    index = times / record.dt
    on_sample = np.abs(index - np.round(index)) < 1e-6
    assert on_sample.sum() >= 13  # every 0.25 s at least (1/1024 s and 1/100 s meet there)
    at = np.round(index[on_sample]).astype(int)
    assert_close(result.reference_stroke[at], told[on_sample, 0], "reference_stroke against the controller's d_r")


def test_the_independent_route_is_exact_on_a_ramp():
    # the route itself against a closed form: a = c t is linear, so equal to its interpolant,
    # with d = c t^3 / 6 and v = c t^2 / 2, at the samples and between them
    dt, c = 0.01, 0.7
    times = np.linspace(0.0, 1.0, 37)
    d, v, a = exact_integrals(dt, c * np.arange(101) * dt, times)
    np.testing.assert_allclose(d, c * times**3 / 6, rtol=1e-15, atol=1e-18)
    np.testing.assert_allclose(v, c * times**2 / 2, rtol=1e-15, atol=1e-18)
    np.testing.assert_allclose(a, c * times, rtol=1e-15, atol=1e-18)


@pytest.mark.parametrize("frequency", [0.3, 4.0, 21.0, 49.0])
def test_integrate_transfer_is_the_steady_state_of_integrate(frequency):
    # integrate of a sampled e^(i w t) from rest: the steady state H e^(i w t) plus the start's
    # transient, a constant in v and a constant and a ramp in d; what is left after removing
    # those by least squares is the round-off of the sums, 10 n eps of t_end times the size of
    # the increments per unit time (|a| for v; |v| + dt |a| for d)
    dt = 0.01
    t = np.arange(400) * dt
    signal = np.exp(2j * np.pi * frequency * t)
    vel, disp = (re + 1j * im for re, im in zip(integrate(signal.real, dt), integrate(signal.imag, dt)))
    rate, stroke = integrate_transfer(frequency, dt)
    for got, increments, steady, transient in ((vel, 1.0, rate * signal, [np.ones_like(t)]),
                                               (disp, np.abs(vel).max() + dt, stroke * signal, [np.ones_like(t), t])):
        rest = got - steady
        basis = np.column_stack(transient).astype(complex)
        left = rest - basis @ np.linalg.lstsq(basis, rest, rcond=None)[0]
        assert np.abs(left).max() <= 10 * t.size * EPS * t[-1] * increments
