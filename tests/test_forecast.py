"""The live twin's look-ahead (`twin.live.forecast`): forecasts against direct runs of the
estimated facility, the band against runs at the mean +- sigma, the alarm book on made-up
forecasts, and the worker process against the in-process route."""
import math

import numpy as np
import pytest

import twin
from twin.force_elements import soil_variant
from twin.live.forecast import (CLEAR_MARGIN, IDENTIFIED, REACHED, AlarmBook, Forecast, ForecastError, Forecaster,
                                LimitForecast, LookAhead, MASS_SIGMA_FLOOR, alarm_rule, checked_parameters)
from twin.specimens import with_payload_mass

SCALE = 15.5  # the short ramp's: +15 % of payload saturates a chamber, the nominal passes (0.96)
SOIL = {"horizontal_stiffness": 0.8, "stiffness_tilt": 0.3}


@pytest.fixture(scope="module")
def short_ramp():
    """A 5 Hz sine ramped as (t/3)^2 over 3 s at 200 Hz."""
    dt = 0.005
    t = np.arange(0.0, 3.0 + dt / 2, dt)
    return twin.Record(dt, np.sin(2 * np.pi * 5.0 * t) * (t / 3.0) ** 2, name="5 Hz ramp")


@pytest.fixture(scope="module")
def look(eucentre, short_ramp):
    return LookAhead(eucentre, short_ramp, scale=SCALE, budget=math.inf)


def direct(facility, record, mass, soil):
    """A run of the facility built by hand: the soil, then the payload's mass (as the estimator's)."""
    built = with_payload_mass(soil_variant(facility, soil) if soil else facility, mass)
    return twin.simulate(built, record, drive="servo", scale=SCALE)


def chamber_crossing(result):
    """The first sample time a chamber is within 0.1 % of supply or return, from the pressures."""
    servo = result.facility.servo
    reach = REACHED * 0.5 * (servo.supply_pressure - servo.return_pressure)
    middle = 0.5 * (servo.supply_pressure + servo.return_pressure)
    hits = np.flatnonzero((np.abs(result.servo.pressure_a - middle) >= reach)
                          | (np.abs(result.servo.pressure_b - middle) >= reach))
    return float(result.t[hits[0]]) if hits.size else None


@pytest.fixture(scope="module")
def truth(eucentre, short_ramp):
    mass = 1.3 * eucentre.payload.mass
    return mass, direct(eucentre, short_ramp, mass, SOIL)


def test_the_forecast_at_the_truth_is_a_direct_run_of_the_true_facility(look, truth):
    mass, result = truth
    forecast = look.forecast(1.0, {"payload_mass": mass, **SOIL})
    # the same run in the same order of operations: equal to round-off
    checks = result.limit_checks()
    assert [lf.name for lf in forecast.limits] == [c.name for c in checks]
    for lf, check in zip(forecast.limits, checks):
        assert lf.peak == pytest.approx(check.demand, rel=1e-12, abs=0.0)
        assert lf.capacity == check.capacity and lf.unit == check.unit
        assert lf.band == (lf.peak, lf.peak)  # no covariance, no band
    # the chamber saturates (the case this scale was chosen for), nothing else is reached
    crossing = chamber_crossing(result)
    assert crossing is not None and 2.0 < crossing < 3.0
    assert forecast.limit("chamber_pressure").exceedance_time == crossing
    assert forecast.limit("chamber_pressure").alarm and forecast.limit("chamber_pressure").basis == "mean"
    assert all(lf.exceedance_time is None and not lf.alarm for lf in forecast.limits if lf.name != "chamber_pressure")


def test_the_demand_histories_peak_at_the_limit_checks_demands(truth):
    _, result = truth
    histories = result.demand_histories()
    for check in result.limit_checks():
        peak = histories[check.name].max()
        if check.name in ("valve_command", "chamber_pressure"):
            # the check's peak is over every controller tick: a crest of the oil column's
            # 11 Hz falls up to (pi 11 / 200)^2 / 2 = 1.5 % between the 200 Hz samples
            assert peak <= check.demand <= peak * 1.015
        else:
            assert peak == check.demand


def test_the_band_holds_direct_runs_at_the_mean_plus_minus_sigma(eucentre, short_ramp, look):
    nominal = eucentre.payload.mass
    mass, sigma = 1.03 * nominal, 0.043 * nominal  # off the grid's nodes (2.5 % apart)
    forecast = look.forecast(1.0, {"payload_mass": mass, **SOIL}, np.diag([sigma ** 2, 0.01, 0.01]))
    assert forecast.mass_sigma == pytest.approx(sigma) and forecast.identified == (sigma <= IDENTIFIED * mass)
    runs = [direct(eucentre, short_ramp, m, SOIL).limit_checks() for m in (mass - sigma, mass + sigma)]
    for i, lf in enumerate(forecast.limits):
        low, high = lf.band
        assert low <= lf.peak <= high
        # the band reaches 2 sigma, the runs 1: a demand monotonic in the mass lies inside it
        # whatever its slope; the slack is the grid's interpolation error (a demand's second
        # difference over 2.5 % of mass ~1e-4 of its capacity) and the soil's share, which the
        # band takes from the nominal soil (~1e-3 of the demand per 0.1 of a factor)
        slack = 2e-3 * lf.capacity
        for checks in runs:
            assert low - slack <= checks[i].demand <= high + slack, lf.name
    # the mass moves the force (+-8.6 % of mass: +-3 % of force, a band ~6 % wide), hardly the stroke
    force, stroke = forecast.limit("actuator_force"), forecast.limit("stroke")
    assert (force.band[1] - force.band[0]) / force.peak > 0.05
    assert 10 * (stroke.band[1] - stroke.band[0]) / stroke.peak < 0.03


def test_the_soil_share_of_the_band_holds_direct_runs_at_the_mean_plus_minus_sigma(eucentre, short_ramp, look):
    sigma = 0.15
    forecast = look.forecast(1.0, {"horizontal_stiffness": 1.0}, [[sigma ** 2]])
    assert forecast.band_parameters == ("horizontal_stiffness",) and forecast.mass_sigma is None
    runs = [twin.simulate(soil_variant(eucentre, {"horizontal_stiffness": 1.0 + s}), short_ramp, drive="servo",
                          scale=SCALE).limit_checks() for s in (-sigma, sigma)]
    for i, lf in enumerate(forecast.limits):
        low, high = lf.band
        # linear in the factor, 2 sigma wide: holds the 1-sigma runs unless the demand's
        # curvature over +-0.15 were a third of its slope; slack for the demands the soil does
        # not move (a forward difference's round-off, the integrator's ~1e-6)
        slack = 1e-6 * lf.capacity
        for checks in runs:
            assert low - slack <= checks[i].demand <= high + slack, lf.name
    assert any(lf.band[1] - lf.band[0] > 1e-3 * lf.peak for lf in forecast.limits)


def test_the_band_edge_reaches_first_and_alarms_only_when_identified(eucentre, look):
    nominal = eucentre.payload.mass
    # the nominal passes (chamber 0.96 of capacity), +5 % too (0.98); +15 % within 2 sigma reaches it
    unidentified = look.forecast(1.0, {"payload_mass": nominal}, [[(0.15 * nominal) ** 2]])
    identified = look.forecast(1.0, {"payload_mass": 1.05 * nominal}, [[(0.05 * nominal) ** 2]])
    for forecast in (unidentified, identified):
        chamber = forecast.limit("chamber_pressure")
        assert chamber.exceedance_time is None and chamber.band[1] >= REACHED * chamber.capacity
        assert chamber.band_exceedance_time is not None
    assert not unidentified.identified and not unidentified.limit("chamber_pressure").alarm
    assert identified.identified and identified.limit("chamber_pressure").basis == "upper edge"
    # a sigma below the floor: the band of the floor's (the estimator's sigma is too small under model error)
    mass = 1.05 * nominal
    tiny, floor = (look.forecast(1.0, {"payload_mass": mass}, [[(share * mass) ** 2]])
                   for share in (1e-3, MASS_SIGMA_FLOOR))
    assert tiny.mass_sigma == pytest.approx(1e-3 * mass)
    assert [lf.band for lf in tiny.limits] == [lf.band for lf in floor.limits]


def limit_forecast(peak, upper, identified, capacity=10.0, time=12.0):
    basis = alarm_rule(peak, upper, capacity, identified)
    return LimitForecast("chamber_pressure", "Pa", capacity, peak, (peak - 1.0, upper),
                         time if peak >= REACHED * capacity else None,
                         time - 1.0 if upper >= REACHED * capacity else None, basis is not None, basis)


def made_up(t, peak, upper, identified=True):
    return Forecast(t=t, limits=(limit_forecast(peak, upper, identified),), parameters={}, mass_sigma=None,
                    identified=identified)


def test_the_alarm_book_raises_once_and_clears_past_its_margin():
    book = AlarmBook()
    assert book.update(made_up(1.0, 8.0, 9.0)) == []
    assert book.update(made_up(2.0, 8.0, 10.5, identified=False)) == []  # the edge alone, mass unknown
    raised = book.update(made_up(3.0, 9.0, 10.5), t=3.4)
    assert raised == [{"event": "raised", "limit": "chamber_pressure", "raised_at": 3.4, "predicted_time": 11.0,
                       "predicted_peak": 10.5, "capacity": 10.0, "unit": "Pa", "band": [8.0, 10.5],
                       "basis": "upper edge", "lead": pytest.approx(7.6)}]
    assert book.update(made_up(4.0, 10.2, 10.6)) == []  # still alarmed, now by the mean
    assert book.active["chamber_pressure"]["raised_at"] == 3.4
    active = book.active["chamber_pressure"]
    assert active["predicted_time"] == 12.0 and active["basis"] == "mean"
    # below the capacity but within the clearing margin: kept
    inside = 10.0 * (REACHED - 0.5 * CLEAR_MARGIN)
    assert book.update(made_up(5.0, inside - 0.1, inside)) == []
    cleared = book.update(made_up(6.0, 9.0, 9.5))
    assert [(e["event"], e["raised_at"], e["cleared_at"], e["predicted_time"]) for e in cleared] == \
           [("cleared", 3.4, 6.0, None)]
    assert book.active == {}
    assert book.update(made_up(7.0, 10.0, 10.5))[0]["raised_at"] == 7.0  # raised anew


def test_the_worker_answers_as_the_look_ahead_and_replaces_a_waiting_request(eucentre, short_ramp):
    # the stroke drive: the worker's protocol does not depend on the drive, and spares the
    # worker the servo's tuning
    nominal = eucentre.payload.mass
    requests = [(t, {"payload_mass": (1.0 + 0.1 * t) * nominal, "stiffness_tilt": 0.1 * t}, [[1e6, 0.0], [0.0, 0.01]])
                for t in (1.0, 2.0, 3.0)]
    got = []
    with Forecaster(eucentre, short_ramp, scale=SCALE, drive="stroke", budget=math.inf) as forecaster:
        for request in requests:
            forecaster.submit(*request)
        assert forecaster.replaced == 1  # the second waited and was replaced by the third
        while len(got) < 2:
            forecast = forecaster.poll()
            if forecast is not None:
                got.append(forecast)
        assert forecaster.poll() is None and not forecaster.busy
        forecaster.submit(4.0, {"payload_mass": nominal}, [[1.0, 0.0]])  # a covariance of the wrong shape
        with pytest.raises(ForecastError, match=r"forecast at t = 4 s: ValueError: forecast: cov has shape \(1, 2\)"):
            while forecaster.poll() is None:
                pass
    assert [f.t for f in got] == [1.0, 3.0]
    here = LookAhead(eucentre, short_ramp, scale=SCALE, drive="stroke", budget=math.inf)
    assert [lf.name for lf in got[0].limits] == [name for name, _, _ in here.checks]  # no servo limits
    for forecast, (t, mean, cov) in zip(got, (requests[0], requests[2])):
        ours = here.forecast(t, mean, cov)
        assert forecast.parameters == ours.parameters and forecast.mass_sigma == ours.mass_sigma == 1e3
        for theirs, mine in zip(forecast.limits, ours.limits):
            assert theirs.peak == mine.peak and theirs.exceedance_time == mine.exceedance_time
            # the band interpolates between the nodes each process has computed: the same
            # nodes once both have those of this band (budget unlimited)
            assert theirs.band == pytest.approx(mine.band, rel=1e-12)


def test_bad_parameters_and_covariances_are_refused_with_their_names(eucentre, look):
    with pytest.raises(ValueError, match=r"unknown \['payload'\]; expected 'payload_mass' or some of"):
        checked_parameters(eucentre, ["payload", "horizontal_stiffness"])
    with pytest.raises(ValueError, match=r"cov has shape \(1, 1\); expected finite \(2 x 2\) for the parameters "
                                         r"\['payload_mass', 'stiffness_tilt'\]"):
        look.forecast(1.0, {"payload_mass": 6e4, "stiffness_tilt": 0.0}, [[1.0]])
