"""The closed-loop servo-hydraulic drive (`twin.servo`, ``drive="servo"``).

- The compiled kernel against the Python one: single right-hand sides and powers on random
  states (spool inside and beyond +-1, pressures around and beyond supply and return, both
  signs of the held command), and whole runs, to round-off (the same terms in the same order:
  see tests/test_kernel.py for the budget).
- The physics against independent routes: the accelerometer against `point_kinematics`; the
  reference generator against finite differences and Simpson's rule; the event grid against
  exact rational times; the chambers' continuity against finite differences of a run's
  sampled pressures; `no_load_velocity` against a run with the valve held open; `max_force`
  at stall; `oil_column_stiffness` against the open-loop facility's oil-column mode.
- The energy audit: the mechanical balance and the hydraulic ledger close, each loss grows.
- Saturation: pressures stay between return and supply to within what the relief valves let
  through, and a demand beyond the valve's flow caps the stroke rate (the bar test).
- Errors: the facility file's [servo], `Servo` itself, a facility without one, the end cap.
"""
import dataclasses
import math
import os
import re
from fractions import Fraction

import numpy as np
import pytest

import twin
from conftest import record_head, servo_drive
from test_facility import model_copy
from twin import kernels
from twin.analysis.linearize import tuned_servo
from twin.analysis.modes import modes
from twin.facility import FacilityError
from twin.kernels.state import ENERGY_CHANNELS, StateLayout
from twin.sensors import point_kinematics
from twin.servo import Servo, ServoGains, event_grid, reference_at, servo_rates, table_acceleration_x

EPS = np.finfo(float).eps
# Whole runs of the two kernels: the same steps, one rounding apart per component and stage
# (the Python kernel integrates the state over its atol): tests/test_kernel.py's budget.
ROUND_OFF = 1e-9
# Single evaluations: the same terms in the same order, bit for bit (measured: 0 difference);
# a few ulps of each component's scale allow a compiler's contraction of a product and a sum.
SINGLE = 1e-13


@pytest.fixture(scope="module")
def compiled():
    module, reason = kernels.load()
    if module is None:
        if os.environ.get("CI"):
            pytest.fail(f"compiled kernel missing in CI: {reason}")
        pytest.skip(reason)
    return module


@pytest.fixture(scope="module")
def servo(eucentre):
    return eucentre.servo


def frictionless(facility, **changes):
    """``facility`` with a servo without seal friction and leakage (and ``changes``)."""
    servo = dataclasses.replace(facility.servo, viscous_friction=0.0, coulomb_friction=0.0, leakage=0.0, **changes)
    return facility.modified(servo=servo, note="servo without friction and leakage")


def finer(record, dt):
    """``record`` linearly interpolated onto the grid of ``dt`` [s] (the run's output)."""
    t = np.arange(round(record.t[-1] / dt) + 1) * dt
    return twin.Record(dt=dt, acc=np.interp(t, record.t, record.acc), name=f"{record.name} (dt {dt:.3g} s)")


def start_state(facility, drive):
    q_eq = twin.static_equilibrium(facility)
    layout = StateLayout.of(facility, "servo")
    z0 = layout.initial_state()
    z0[layout.servo] = drive.start(facility, q_eq)[1]
    return q_eq, layout, z0


# --------------------------------------------------------------------------- both kernels


def test_single_evaluations_match_python(compiled, eucentre, servo):
    drive = servo_drive(eucentre, twin.el_centro())
    q_eq = twin.static_equilibrium(eucentre)
    python, cpp = kernels.PythonKernel(eucentre, drive, q_eq), kernels.CompiledKernel(eucentre, drive, q_eq)
    rng = np.random.default_rng(2024)
    Ps, Pr = servo.supply_pressure, servo.return_pressure
    w_v, zeta_v = 2 * math.pi * servo.valve_frequency, servo.valve_damping
    rates, powers, cases = [], [], set()
    for _ in range(300):
        u = rng.uniform(-1.0, 1.0)  # the held command, saturated as the controller hands it on
        x = rng.uniform(-1.5, 1.5)
        pa, pb = rng.uniform(Pr - 2e6, Ps + 2e6, 2)
        z = np.concatenate([rng.normal(0, 1e-3, 3), rng.uniform(-0.4, 0.4, 1), rng.normal(0, 1e-2, 3),
                            rng.normal(0, 1.0, 1), [x, rng.normal(0, 50.0), pa, pb]])
        t = rng.uniform(0, 30)
        for kernel in (python, cpp):
            kernel.set_valve_command(u)
        expected = python.rhs(t, z)
        rates.append((cpp.rhs(t, z), expected))
        powers.append((cpp.powers(t, z), python.powers(t, z)))
        # the spool's second order on the held command, written out (so a kernel that ignored
        # set_valve_command, or held another value, fails here and not only against the other)
        assert expected[9] == pytest.approx(w_v ** 2 * (u - x) - 2 * zeta_v * w_v * z[9], rel=1e-12)
        cases |= {("spool beyond 1", abs(x) > 1), ("command", u > 0),
                  ("beyond supply", max(pa, pb) > Ps), ("below return", min(pa, pb) < Pr)}
    # every region of the valve and relief laws was visited, each way
    assert cases == {(name, flag) for name, _ in cases for flag in (True, False)}
    for pairs in (rates, powers):
        got, expected = (np.array(side) for side in zip(*pairs))
        scale = np.abs(expected).max(axis=0)
        assert np.all(np.abs(got - expected) <= SINGLE * scale), np.abs(got - expected).max(axis=0) / scale


@pytest.fixture(scope="module")
def kernel_runs(eucentre):
    """4 s of El Centro on both kernels, straight from their `run`: every state, the spool's
    rate included."""
    record = record_head(4.0)
    drive = servo_drive(eucentre, record)
    q_eq, layout, z0 = start_state(eucentre, drive)
    atol = 1e-6 * layout.default_atol_scale()
    runs = {}
    for kind in (kernels.CompiledKernel, kernels.PythonKernel):
        kernel = kind(eucentre, drive, q_eq)
        runs[kind.name] = kernel.run(record.t, z0, 1e-6, atol), dict(kernel.stats)
    return runs


def test_whole_runs_match_python(compiled, kernel_runs):
    (a, a_stats), (b, b_stats) = kernel_runs["compiled"], kernel_runs["python"]
    # every state (offsets, rates, spool, spool rate, pressures) against its excursion over the run
    excursion = np.abs(b.states - b.states[0]).max(axis=0)
    assert np.all(excursion[:12] > 0)
    np.testing.assert_array_less(np.abs(a.states - b.states).max(axis=0), ROUND_OFF * excursion)
    np.testing.assert_array_less(np.abs(a.qdd - b.qdd).max(axis=0), ROUND_OFF * np.abs(b.qdd).max(axis=0))
    np.testing.assert_allclose(a.command, b.command, rtol=0, atol=ROUND_OFF * np.abs(b.command).max())
    for c, channel in enumerate(ENERGY_CHANNELS):
        np.testing.assert_allclose(a.energy[:, c], b.energy[:, c], rtol=0,
                                   atol=ROUND_OFF * np.abs(b.energy[:, c]).max(), err_msg=channel)
    np.testing.assert_allclose(a.mechanical - a.mechanical[0], b.mechanical - b.mechanical[0], rtol=0,
                               atol=ROUND_OFF * np.abs(b.mechanical - b.mechanical[0]).max())
    assert a_stats == b_stats  # the same steps, counted alike
    assert b_stats["rejected_steps"] > 0  # the step control was exercised


# --------------------------------------------------------------------------- sensors, reference, grid


def test_table_acceleration_matches_point_kinematics(rng):
    """The controller's accelerometer: a point riding the slide, (px + Q4, py) in the reaction
    mass's frame, moving at (Q4', 0) and (Q4'', 0) there."""
    n = 50
    q = np.column_stack([rng.normal(0, 1e-3, (n, 2)), rng.normal(0, 0.3, n), rng.normal(0, 0.2, n)])
    qd, qdd = rng.normal(0, 1.0, (n, 4)), rng.normal(0, 10.0, (n, 4))
    px, py = rng.uniform(-3, 3, 2)
    zero = np.zeros(n)
    point = np.column_stack([px + q[:, 3], np.full(n, py)])
    expected = point_kinematics(q, qd, qdd, point, np.column_stack([qd[:, 3], zero]),
                                np.column_stack([qdd[:, 3], zero]))[2][:, 0]
    got = table_acceleration_x(np.cos(q[:, 2]), np.sin(q[:, 2]), px + q[:, 3], py, qdd[:, 0], qd[:, 2],
                               qdd[:, 2], qd[:, 3], qdd[:, 3])
    # five terms of order |qdd| + |qd|^2 |p|: a few ulps of their sum
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-13 * (np.abs(qdd).max() + 10 * np.abs(qd).max() ** 2))


@pytest.mark.parametrize("baseline", [None, "polynomial"])
def test_reference_generator(rng, baseline):
    record = twin.Record(dt=0.01, acc=rng.normal(0, 2.0, 301), name="noise")
    ref = twin.reference_motion(record, baseline=baseline)
    dt = record.dt
    at_samples = reference_at(ref, ref.t)
    d, v, a, j = at_samples.T
    # v_r is the reference's trapezoid velocity, a_r its acceleration, j_r at a sample the mean of
    # the slopes on either side (the forward one at the first sample)
    np.testing.assert_allclose(v, ref.vel, rtol=0, atol=1e-12 * np.abs(ref.vel).max())
    np.testing.assert_allclose(a, ref.acc, rtol=0, atol=0)
    slopes = np.diff(ref.acc) / dt
    np.testing.assert_allclose(j[0], slopes[0], rtol=1e-12)
    np.testing.assert_allclose(j[1:-1], 0.5 * (slopes[:-1] + slopes[1:]), rtol=1e-12, atol=1e-12 * np.abs(slopes).max())
    assert d[0] == v[0] == 0.0
    # d_r is the integral of v_r: Simpson's rule is exact on each interval (v_r quadratic there)
    middle = reference_at(ref, ref.t[:-1] + dt / 2)[:, 1]
    simpson = np.concatenate([[0.0], np.cumsum(dt / 6 * (v[:-1] + 4 * middle + v[1:]))])
    np.testing.assert_allclose(d, simpson, rtol=0, atol=1e-12 * np.abs(d).max())
    # inside the intervals: central differences. d_r is cubic there, so (d(t+h) - d(t-h)) / 2h
    # = v_r + h^2 j_r / 6 exactly, plus the rounding of d over h; v_r is quadratic, its central
    # difference is a_r up to rounding; a_r is linear with slope j_r
    # (the rounding: of each value, and of the time within the interval, an ulp of t_end times
    # the derivative, ten of each over 2h)
    t = ref.t[:-1] + rng.uniform(0.1, 0.9, ref.t.size - 1) * dt
    h = 1e-3 * dt
    plus, here, minus = (reference_at(ref, t + s) for s in (h, 0.0, -h))
    t_end = ref.t[-1]

    def rounding(value, rate):
        return 10 * EPS * (np.abs(value).max() + t_end * np.abs(rate).max()) / h

    np.testing.assert_array_less(np.abs((plus[:, 0] - minus[:, 0]) / (2 * h) - here[:, 1]),
                                 h * h * np.abs(here[:, 3]) / 6 + rounding(d, v))
    np.testing.assert_array_less(np.abs((plus[:, 1] - minus[:, 1]) / (2 * h) - here[:, 2]), rounding(v, a))
    np.testing.assert_array_less(np.abs((plus[:, 2] - minus[:, 2]) / (2 * h) - here[:, 3]), rounding(a, j))
    np.testing.assert_allclose(here[:, 2], np.interp(t, ref.t, ref.acc), rtol=0, atol=1e-12 * np.abs(a).max())
    # after the last sample the table holds its last position
    after = reference_at(ref, [ref.t[-1] + 0.5, ref.t[-1] + 100.0])
    assert np.array_equal(after, [[d[-1], 0.0, 0.0, 0.0]] * 2)


@pytest.mark.parametrize("delay", [Fraction(0), Fraction(3, 10_000), Fraction(25, 10_000)])
def test_event_grid(delay):
    """Every output sample, controller tick and delayed command once, with its index, against
    the exact (rational) times; 0.3 ms and 2.5 ms are not multiples of the 1/1024 s period."""
    n, dt, rate = 101, Fraction(1, 50), 1024
    t_out = np.arange(n) * float(dt)
    grid, output, tick, apply = event_grid(t_out, float(rate), float(delay))
    period = 1.0 / rate
    end = (n - 1) * dt
    samples = {i * dt: i for i in range(n)}
    ticks = {Fraction(k, rate): k for k in range(int(end * rate) + 1)}
    applies = {Fraction(k, rate) + delay: k for k in ticks.values() if Fraction(k, rate) + delay <= end}
    assert len(ticks) == 2049 and len(applies) == len(ticks) - (0 if delay == 0 else math.ceil(delay * rate))
    assert grid.size == len(set(samples) | set(ticks) | set(applies))
    assert np.all(np.diff(grid) > 1e-9 * period)
    for times, column in ((samples, output), (ticks, tick), (applies, apply)):
        assert np.count_nonzero(column >= 0) == len(times)
        for time, index in times.items():
            (where,) = np.nonzero(column == index)
            assert where.size == 1 and abs(grid[where[0]] - float(time)) <= 1e-9 * period
    # an output sample's time is the sample's own, bit for bit; no point without a reason
    np.testing.assert_array_equal(grid[output >= 0], t_out)
    assert np.all((output >= 0) | (tick >= 0) | (apply >= 0))
    if delay == 0:
        np.testing.assert_array_equal(apply, tick)


# --------------------------------------------------------------------------- chambers and valve


def continuity_error(facility, dt):
    """Each chamber's continuity, p' = beta / V (Q - (+-) A Q4' - (+-) C_l (p_A - p_B)), against
    central differences of the pressures of a run sampled every ``dt`` [s]: the largest
    difference, its bound h^2 max|p'''| / 6 (p''' from third differences), both away from
    the spool's zero crossings, and the largest |p'| [Pa/s]."""
    servo = facility.servo
    result = twin.simulate(facility, finer(record_head(3.0), dt), drive="servo", scale=2.0)
    history, h = result.servo, dt
    # inside the range: the relief and anti-cavitation valves pass nothing
    assert servo.return_pressure < min(history.pressure_a.min(), history.pressure_b.min())
    assert max(history.pressure_a.max(), history.pressure_b.max()) < servo.supply_pressure
    # where the spool changes sign the flow gain switches land (dQ_A/dx from K phi(P_s - p_A)
    # to K phi(p_A - P_r)): p'' jumps there, as a critically centred valve's does, and a
    # difference across it errs by O(h). Windows that hold a crossing are left out (34 of 12 289).
    sign = np.sign(history.valve_opening)
    windows = np.lib.stride_tricks.sliding_window_view(sign, 5)
    central = np.all(windows == windows[:, :1], axis=1)  # sample i + 2 and two neighbours each side
    third_windows = np.lib.stride_tricks.sliding_window_view(sign, 4)
    smooth = np.all(third_windows == third_windows[:, :1], axis=1)
    assert 0 < np.count_nonzero(~central) < 1e-2 * sign.size
    error = bound = largest = 0.0
    for p, flow, s in ((history.pressure_a, history.flow_a, 1.0), (history.pressure_b, history.flow_b, -1.0)):
        volume = servo.mid_volume + s * servo.piston_area * result.q[:, 3]
        model = servo.bulk_modulus / volume * (flow - s * servo.piston_area * result.qd[:, 3]
                                               - s * servo.leakage * history.pressure_difference)
        difference = (p[2:] - p[:-2]) / (2 * h)
        error = max(error, np.abs(difference - model[1:-1])[1:-1][central].max())
        bound = max(bound, h * h * np.abs(np.diff(p, 3)[smooth]).max() / h ** 3 / 6)
        largest = max(largest, np.abs(model).max())
    return error, bound, largest


def test_chamber_continuity_from_a_run(eucentre):
    """The chambers' continuity from a run's histories, output every 1/4096 s, then 1/8192 s."""
    coarse, fine = (continuity_error(eucentre, dt) for dt in (1 / 4096, 1 / 8192))
    error, bound, largest = coarse
    # the central difference's error is h^2 p''' / 6: at most 1.5 times the bound estimated
    # from third differences (their own O(h); measured 1.05 of it); the integrator's error on p
    # (atol 1e-3 Pa) over 2h adds ~1 Pa/s. Measured 2.5e-4 of the largest p': an error of 1e-3
    # in beta, V or a flow would exceed it
    assert error < 1.5 * bound + 1e-3 * 4096 < 1e-3 * largest
    # and it is the difference's error: it falls as h^2 (measured 3.8 x for h / 2)
    assert fine[0] < coarse[0] / 3


def test_no_load_velocity_with_the_valve_held_open(eucentre):
    """A frictionless, leak-free actuator with the valve held fully open (a pure velocity
    feed-forward of a step demand far beyond +-1), starting near one end cap: the table
    accelerates, the load pressure falls as the stroke rate approaches no_load_velocity."""
    facility = frictionless(eucentre, gains=ServoGains(velocity_feedforward=1e3))
    servo = facility.servo
    acc = np.zeros(521)
    acc[:11] = 10.0  # v_r = 0.1 m/s from 10 ms on: u = 100
    record = twin.Record(dt=0.001, acc=acc, name="velocity step")
    start = np.array([0.0, 0.0, 0.0, -0.45])
    result = twin.simulate(facility, record, drive="servo", baseline=None, initial={"q": start})
    # held open: the spool (50 Hz, damping 0.7) has settled on its stop, e^(-zeta w_v 0.1 s) ~ 1e-10
    np.testing.assert_allclose(result.servo.valve_opening[100:], 1.0, rtol=0, atol=1e-6)
    rate = result.qd[-1, 3]
    load = result.servo.pressure_difference[-1] / (servo.supply_pressure - servo.return_pressure)
    # the table's inertia is the only load (m v' = A dP); after 5 time constants
    # m v_nl / (A (P_s - P_r)) = 0.106 s it is 6e-5 of the span (measured) ...
    assert 0 < load < 1e-4
    # ... and the stroke rate is the orifice law's at that load, sqrt(1 - dP / span) v_nl, less
    # the laminar transition's (1 + (p_t / dp)^2)^(-1/4) = 1 - 2.3e-5 at dp = span / 2 and the
    # oil compressed as dP still falls: 5e-5 together
    assert rate / servo.no_load_velocity == pytest.approx(math.sqrt(1 - load), abs=5e-5)
    assert rate / servo.no_load_velocity == pytest.approx(1.0, abs=1e-4)
    # both chambers stay symmetric about mid-pressure: supply -> A and B -> return see equal drops
    middle = result.servo.pressure_a[-1] + result.servo.pressure_b[-1] - servo.supply_pressure - servo.return_pressure
    assert abs(middle) < 1e-4 * servo.supply_pressure


def test_no_load_velocity_and_max_force_closed_forms(servo):
    # the figures of the file's numbers, by hand
    span = servo.supply_pressure - servo.return_pressure
    assert servo.no_load_velocity == pytest.approx(0.1123 * math.sqrt(span / 2 / 3.5e6) / 0.105, rel=1e-14)
    assert servo.max_force == pytest.approx(0.105 * (21.0e6 - 0.3e6), rel=1e-14)
    # stall: the valve fully open, the piston still, A at supply and B at return: no flow moves
    # either pressure (leak-free) and the force is max_force; 1 kPa short of them, oil flows in
    # (out) and pushes them back: the stall is where the pressures settle
    leak_free = dataclasses.replace(servo, leakage=0.0)
    n = leak_free.numbers()
    force, _, _, pa_rate, pb_rate, _, flows = servo_rates(n, 0.0, 0.0, 1.0, 0.0, servo.supply_pressure,
                                                          servo.return_pressure, 1.0)
    assert force == servo.max_force and pa_rate == pb_rate == 0.0 and flows == (0.0, 0.0)
    _, _, _, pa_rate, pb_rate, _, _ = servo_rates(n, 0.0, 0.0, 1.0, 0.0, servo.supply_pressure - 1e3,
                                                  servo.return_pressure + 1e3, 1.0)
    assert pa_rate > 0 > pb_rate
    # no load: at mid-pressure the chambers hold still at no_load_velocity, up to the laminar
    # transition's (1 + (p_t / dp)^2)^(-1/4) on the flow
    middle, half = servo.pressure_range()
    _, _, _, pa_rate, pb_rate, _, (qa, qb) = servo_rates(n, 0.0, servo.no_load_velocity, 1.0, 0.0, middle, middle, 1.0)
    transition = (1 + (servo.transition_pressure / half) ** 2) ** -0.25
    assert qa == pytest.approx(servo.no_load_flow * transition, rel=1e-14) and qb == pytest.approx(-qa, rel=1e-14)
    assert pa_rate == pytest.approx(servo.bulk_modulus / servo.mid_volume * servo.no_load_flow * (transition - 1),
                                    rel=1e-9)


def test_oil_column_stiffness_against_the_oil_column_mode(eucentre):
    """The chambers with the valve shut are a spring 4 beta A^2 / V_t: the servo kernel's
    linearisation (central differences of its right-hand side, valve shut and still) has the
    oil-column mode of the open-loop facility whose k4 is that stiffness (and d4 = 0)."""
    facility = frictionless(eucentre)
    servo = facility.servo
    drive = servo_drive(facility, twin.el_centro())
    q_eq, layout, z0 = start_state(facility, drive)
    kernel = kernels.PythonKernel(facility, drive, q_eq)
    kernel.set_valve_command(0.0)
    steps = np.r_[np.full(3, 1e-7), 1e-5, np.full(3, 1e-6), 1e-4, 1e-4, 1e-2, 1e2, 1e2]
    identity = np.eye(layout.size)
    jacobian = np.column_stack([(kernel.rhs(0.0, z0 + h * e) - kernel.rhs(0.0, z0 - h * e)) / (2 * h)
                                for h, e in zip(steps, identity)])
    frequencies = np.sort(np.abs(np.linalg.eigvals(jacobian)))[::2] / (2 * np.pi)  # one per pair
    open_loop = eucentre.modified(oil_column_stiffness=servo.oil_column_stiffness, oil_column_damping=0.0,
                                  note="the servo's oil column")
    expected = next(m.frequency for m in modes(open_loop) if m.name == "oil column")
    # central differences are exact for the linear terms; the volumes' 1/V over a step of 1e-5 m
    # and the orifice law's curvature add (A h / V_0)^2 ~ 3e-10: 1e-7 leaves room for rounding
    assert np.min(np.abs(frequencies / expected - 1)) < 1e-7
    # the spring itself: the force's rate per unit stroke rate, A (dp_A' - dp_B') / dQ4'
    e = 1e-3 * identity[layout.velocity][3]
    d = (kernel.rhs(0.0, z0 + e) - kernel.rhs(0.0, z0 - e)) / 2e-3
    stiffness = -servo.piston_area * (d[layout.servo][2] - d[layout.servo][3])
    # at Q4_eq = 4e-8 m, not mid-stroke: (A Q4 / V_0)^2 ~ 5e-15 away from the closed form
    assert stiffness == pytest.approx(servo.oil_column_stiffness, rel=1e-12)


# --------------------------------------------------------------------------- energy


@pytest.fixture(scope="module")
def el_centro_servo(eucentre):
    return twin.simulate(eucentre, record_head(8.0), drive="servo")


def test_energy_audit_of_a_servo_run(el_centro_servo):
    result = el_centro_servo
    audit = result.energy
    # the mechanical balance: the piston's work on the table (its force times Q4') against
    # T + V, gravity and the soil. Its residual is the integration error: measured 8e-11 of the
    # largest flow at rtol 1e-6 (the pressures' tight atol keeps the steps short); 100 x that.
    assert audit.closes
    assert audit.max_residual < 1e-8 * audit.scale
    # the hydraulic ledger: supply = throttling + leakage + compression + friction + the
    # piston's work, an identity of the powers at each stage, so the integrated channels differ
    # by the quadrature's rounding only: an ulp of the largest channel per step, at most
    largest = max(np.abs(getattr(audit, name)).max() for name in ENERGY_CHANNELS[4:])
    assert np.abs(audit.hydraulic_residual).max() < 10 * EPS * result.stats["steps"] * largest
    assert audit.hydraulic_supply[-1] > audit.actuator_work[-1] > 0
    # losses never return: each power is >= 0 at every stage; the fifth-order weights include
    # a negative one, so a sample's increment may dip by rounding only
    for name in ("valve_throttling", "leakage", "seal_friction"):
        loss = getattr(audit, name)
        assert loss[-1] > 0, name
        assert np.all(np.diff(loss) >= -1e-12 * loss[-1]), name
    # throttling takes most of the supply, as a valve-controlled actuator does
    assert audit.valve_throttling[-1] > 0.5 * audit.hydraulic_supply[-1]


# --------------------------------------------------------------------------- saturation


def tapered_sine(servo, *, stroke=0.3, rate_factor=1.5, cycles=5, dt=0.001):
    """A Tukey-tapered sine record (one cycle of cosine taper at each end) whose exact
    integrals from rest peak at ``stroke`` [m] and ``rate_factor`` x `no_load_velocity`; its
    acceleration is d'' of d(t) = D w(t) sin(omega t), sampled."""
    omega = rate_factor * servo.no_load_velocity / stroke
    period = 2 * np.pi / omega
    duration, taper = cycles * period, period
    t = np.arange(int(duration / dt) + 1) * dt
    tau = np.minimum(t, duration - t)
    sign = np.where(t < duration / 2, 1.0, -1.0)
    k = np.pi / taper
    inside = tau < taper
    w = np.where(inside, 0.5 * (1 - np.cos(k * tau)), 1.0)
    w1 = np.where(inside, 0.5 * k * np.sin(k * tau), 0.0) * sign
    w2 = np.where(inside, 0.5 * k * k * np.cos(k * tau), 0.0)
    s, c = np.sin(omega * t), np.cos(omega * t)
    acc = stroke * (w2 * s + 2 * omega * w1 * c - omega ** 2 * w * s)
    return twin.Record(dt=dt, acc=acc, name=f"tapered sine {omega / (2 * np.pi):.4g} Hz")


@pytest.fixture(scope="module")
def bar_test(eucentre):
    record = tapered_sine(eucentre.servo)
    return record, twin.simulate(eucentre, record, drive="servo", baseline=None, t_end=record.t[-1] + 1.0)


def test_saturation_caps_the_stroke_rate(eucentre, bar_test):
    """THE BAR TEST: a reference stroke rate of 1.5 x no_load_velocity at 0.3 m of stroke."""
    servo = eucentre.servo
    record, result = bar_test
    demanded = 1.5 * servo.no_load_velocity
    # the reference is what was asked for: the trapezoid integrals of a sampled sine miss its
    # peaks by (omega dt)^2 / 12 ~ 1e-5 and the samples its crests by (omega dt / 2)^2 / 2 ~ 1e-5
    ref = twin.reference_motion(record, baseline=None)
    assert np.abs(ref.vel).max() == pytest.approx(demanded, rel=1e-4)
    assert np.abs(ref.disp).max() == pytest.approx(0.3, rel=1e-4)
    achieved = np.abs(result.qd[:, 3]).max()
    # the valve passes at most its no-load flow, a little more when the load helps (the table
    # braking); measured 0.984 v_nl, 0.656 of the demand
    assert achieved < 1.1 * servo.no_load_velocity
    assert achieved < 0.85 * demanded
    assert np.abs(result.servo.command).max() > 1 and np.abs(result.servo.valve_opening).max() >= 1.0 - 1e-6
    checks = {c.name: c for c in result.limit_checks()}
    assert not checks["valve_command"].passed and not checks["velocity"].passed
    assert not all(c.passed for c in checks.values())


def hard_runs(name, eucentre):
    if name == "el_centro_x8":  # the first 5 s at 8 x, output every ms
        return twin.simulate(eucentre, finer(record_head(5.0), 1e-3), drive="servo", scale=8.0)
    record = tapered_sine(eucentre.servo)
    return twin.simulate(eucentre, record, drive="servo", baseline=None)


@pytest.mark.parametrize("name", ["el_centro_x8", "tapered_sine"])
def test_pressures_stay_physical_when_the_valve_saturates(eucentre, name):
    servo = eucentre.servo
    result = hard_runs(name, eucentre)
    history = result.servo
    assert np.abs(history.command).max() > 1  # the valve saturates
    lowest = min(history.pressure_a.min(), history.pressure_b.min())
    highest = max(history.pressure_a.max(), history.pressure_b.max())
    # beyond supply (below return) the relief (anti-cavitation) valve passes G per Pa: a chamber
    # the piston squeezes (draws) at A |Q4'| with the lands passing nothing settles A |Q4'| / G
    # beyond, in V / (beta G) = 0.3 ms; the lands only help
    delta = servo.piston_area * np.abs(result.qd[:, 3]).max() / servo.relief_conductance
    assert servo.return_pressure - delta <= lowest and highest <= servo.supply_pressure + delta
    # oil holds no tension: a chamber's absolute pressure is never negative
    assert lowest > 0.0, (f"chamber pressure {lowest / 1e6:.3g} MPa absolute (return {servo.return_pressure / 1e6:g} "
                          f"MPa, A |Q4'|max / G = {delta / 1e6:.3g} MPa)")


# --------------------------------------------------------------------------- errors

SERVO_FILE_ERRORS = {
    "missing required field": (r"\[servo.piston_area\].*?\n\n", "",
                               r"\[servo\]: missing field\(s\) 'servo.piston_area'"),
    "wrong unit": (r'(\[servo.bulk_modulus\]\nvalue = 1.2e9\nunit = )"Pa"', r'\g<1>"GPa"',
                   r"field 'servo.bulk_modulus.unit' = 'GPa': expected 'Pa'"),
    "negative": (r"(\[servo.leakage\]\nvalue = )1.0e-11", r"\g<1>-1.0e-11",
                 r"field 'servo.leakage.value' = -1e-11 is negative"),
    "flow_compensation not 0/1": (r"(\[servo.flow_compensation\]\nvalue = )1", r"\g<1>0.5",
                                  r"\[servo\]: servo: flow_compensation = 0.5 must be 1 \(on\) or 0 \(off\)"),
    "zero valve frequency": (r"(\[servo.valve_frequency\]\nvalue = )50.0", r"\g<1>0.0",
                             r"\[servo\]: servo: valve_frequency = 0.0 must be > 0 \[Hz\]"),
    "return above supply": (r"(\[servo.return_pressure\]\nvalue = )0.3e6", r"\g<1>30e6",
                            r"\[servo\]: servo: supply_pressure = 21000000.0 Pa must exceed "
                            r"return_pressure = 30000000.0 Pa"),
    "misspelt field": (r"\[servo.valve_damping\]", "[servo.valve_dampng]", r"unknown field\(s\) 'servo.valve_dampng'"),
    "value not a number": (r"(\[servo.valve_delay\]\nvalue = )0.0", r'\g<1>"none"',
                           r"field 'servo.valve_delay.value' = 'none' must be a finite number"),
    "controller at 10 MHz": (r"(\[servo.controller_rate\]\nvalue = )1024.0", r"\g<1>1.0e7",
                             r"\[servo\]: servo: controller_rate = 10000000.0 Hz lies outside the accepted range "
                             r"\(0, 100000\] Hz"),
    "valve past Nyquist": (r"(\[servo.valve_frequency\]\nvalue = )50.0", r"\g<1>5000.0",
                           r"\[servo\]: servo: valve_frequency = 5000.0 Hz lies outside the accepted range \(0, 512\] Hz"),
    "delay of many periods": (r"(\[servo.valve_delay\]\nvalue = )0.0", r"\g<1>2.0",
                              r"\[servo\]: servo: valve_delay = 2.0 s lies outside the accepted range "
                              r"\[0, 0.0976562\] s"),
}


@pytest.mark.parametrize("case", SERVO_FILE_ERRORS)
def test_servo_file_errors_name_file_field_and_value(tmp_path, case):
    old, new, message = SERVO_FILE_ERRORS[case]
    _, toml_path = model_copy(tmp_path, toml_edits=[(old, new)])
    with pytest.raises(FacilityError, match=re.escape(str(toml_path)) + ": " + message):
        twin.Facility.from_files(None, toml_path)


SERVO_VALUE_ERRORS = {
    "negative": (dict(dead_volume=-1.0), r"dead_volume = -1.0 must be a finite number >= 0 \[m\^3\]"),
    "not finite": (dict(bulk_modulus=math.inf), r"bulk_modulus = inf must be a finite number >= 0 \[Pa\]"),
    "nan": (dict(leakage=math.nan), r"leakage = nan must be a finite number >= 0"),
    "a bool": (dict(valve_delay=True), r"valve_delay = True must be a finite number >= 0 \[s\]"),
    "a string": (dict(rated_flow="0.1"), r"rated_flow = '0.1' must be a finite number >= 0 \[m\^3/s\]"),
    "zero area": (dict(piston_area=0.0), r"piston_area = 0.0 must be > 0 \[m\^2\]"),
    "zero controller rate": (dict(controller_rate=0), r"controller_rate = 0 must be > 0 \[Hz\]"),
    "flow compensation": (dict(flow_compensation=2.0), r"flow_compensation = 2.0 must be 1 \(on\) or 0 \(off\)"),
    "supply equals return": (dict(return_pressure=21.0e6), r"supply_pressure = 21000000.0 Pa must exceed"),
    "gains of another type": (dict(gains=(1.0, 2.0)), r"gains = \(1.0, 2.0\) must be a ServoGains or None"),
    "valve time constant in ms": (dict(valve_time_constant=24.6, valve_frequency=None, valve_damping=None),
                                  r"valve_time_constant = 24.6 s lies outside the accepted range \(0, 1\] s"),
}


@pytest.mark.parametrize("value", [math.nan, math.inf, "abc", True])
def test_a_gain_must_be_a_finite_number(value):
    with pytest.raises(ValueError, match=r"ServoGains: displacement = .* must be a finite number"):
        ServoGains(displacement=value)


def test_a_file_gives_all_gains_or_none(tmp_path):
    gain = '\n[servo.pressure_gain]\nvalue = 1e-8\nunit = "1/Pa"\nsource = "estimate: one gain alone"\n'
    _, toml_path = model_copy(tmp_path, toml_edits=[(r"(\[servo.supply_pressure\])", gain + r"\n\1")])
    with pytest.raises(FacilityError, match=re.escape(str(toml_path)) + r": \[servo\]: gains \['pressure_gain'\] are "
                       r"given but not \['displacement_gain', .*'jerk_feedforward'\]: give all seven gains or none"):
        twin.Facility.from_files(None, toml_path)


@pytest.mark.parametrize("case", SERVO_VALUE_ERRORS)
def test_servo_validation(servo, case):
    changes, message = SERVO_VALUE_ERRORS[case]
    values = {f.name: getattr(servo, f.name) for f in dataclasses.fields(Servo)}
    with pytest.raises(ValueError, match="servo: " + message):
        Servo(**{**values, **changes})


def test_given_gains_are_kept(eucentre, servo):
    gains = ServoGains(displacement=-1.0, pressure=-1e-9)  # signed: only finite is asked of a gain
    assert tuned_servo(eucentre, servo.with_gains(gains)).gains == gains
    assert servo.gains is None and tuned_servo(eucentre).gains == twin.default_tuning(eucentre)


def test_a_facility_without_servo_says_so(eucentre):
    bare = eucentre.modified(servo=None, note="no servo")
    with pytest.raises(ValueError, match=r"drive = 'servo': .* has no \[servo\] section"):
        twin.simulate(bare, record_head(1.0), drive="servo")
    with pytest.raises(ValueError, match=r"default_tuning: .* has no \[servo\]; pass a twin.Servo"):
        twin.default_tuning(bare)
    # the open-loop drives do not need it
    assert twin.simulate(bare, record_head(1.0), drive="stroke").servo is None


def mean_stroke_record():
    """+2 m/s^2 for 0.6 s, -2 for 0.6 s: a reference stroke of 0.71 m, past the 0.5 m end caps."""
    t = np.arange(151) * 0.01
    acc = np.where(t < 0.6, 2.0, -2.0) * (t < 1.2)
    return twin.Record(dt=0.01, acc=acc, name="mean stroke")


@pytest.mark.parametrize("kernel", ["compiled", "python"])
def test_the_piston_stops_at_its_end_cap(eucentre, kernel, compiled):
    record = mean_stroke_record()
    assert twin.reference_motion(record, baseline=None).disp.max() > eucentre.servo.half_stroke
    with pytest.raises(RuntimeError, match=r"the piston reached its end cap at t = 0\.7\d+ s \(stroke 0\.50\d+ m, half-stroke 0\.500000 m\)"):
        twin.simulate(eucentre, record, drive="servo", baseline=None, kernel=kernel)


def test_servo_figure(el_centro_servo, eucentre):
    from twin.viz.plots import servo_figure

    result = el_centro_servo
    fig = servo_figure(result)
    valve, pressure, flow = fig.axes
    lines = {line.get_label(): line.get_ydata() for ax in fig.axes for line in ax.get_lines()}
    np.testing.assert_array_equal(lines["command"], result.servo.command)
    np.testing.assert_array_equal(lines["spool opening"], result.servo.valve_opening)
    np.testing.assert_allclose(lines["chamber A"], 1e-6 * result.servo.pressure_a)
    np.testing.assert_allclose(lines["supply"], 1e-6 * eucentre.servo.supply_pressure)
    np.testing.assert_allclose(lines["return"], 1e-6 * eucentre.servo.return_pressure)
    np.testing.assert_allclose(lines["into B"], 1e3 * result.servo.flow_b)
    stroke_run = twin.simulate(eucentre, record_head(1.0))
    with pytest.raises(ValueError, match="servo_figure: the run of .* has no servo history"):
        servo_figure(stroke_run)
