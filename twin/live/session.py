"""A live session: the twin beside one test, fed sample by sample, its outputs written as they go.

`LiveSession` takes a stream's header (`header`) and its samples (`feed`, or `feed_line` for a
text line of the protocol, `twin.live.protocol`), accepts the samples whose time follows the
last one, and updates the estimator (`twin.estimation.Estimator`, from the nominal facility)
with each as it arrives. Each channel's measurement noise is given (``noise``) or estimated
(`twin.estimation.measurement_noise`, as `twin.estimate` does) from the first ``noise_window``
seconds of data, whose samples wait for it (their lag includes the wait), then again from all the
data so far at each second of data for the first `NOISE_SPAN` seconds. At least once per second of data the
estimate goes to the forecaster (`twin.live.forecast`, a worker process) and each forecast to
the alarm book, whose events are the alarms.

Outputs in ``out`` (each line flushed when written, so a crash loses nothing received):
``received.csv`` (every accepted sample, SI, a measurement CSV's header, each value with the
digits that read back to it exactly), ``estimates.csv`` (t, Q1..Q4 about the equilibrium and
their standard deviations, the parameters and theirs, per estimated sample), ``alarms.jsonl``
(one JSON object per alarm raised or cleared), ``session.json`` (counts, lag figures, noise,
parameters and standard errors, the end reason; rewritten atomically each second and at the
end) and, at the end, ``facility.toml``: the facility with the final estimate
(`twin.facility.write_facility`), which ``--facility`` reads.
"""
from __future__ import annotations

import bisect
import json
import math
import threading
import time
from pathlib import Path

import numpy as np

from ..channels import channels as channel_registry, name_list
from ..drive import DRIVES, measured_data_drive
from ..estimation import ESTIMATED_PARAMETERS, INPUTS, Estimator, measurement_noise
from ..estimation.filter import record_span
from ..facility import write_facility
from ..files import write_atomic
from ..measurements import Measurements
from .forecast import AlarmBook, Forecaster, estimated_facility
from .protocol import SKIP_REASONS, SkippedLine, parse_header

__all__ = ["DEFAULT_PARAMETERS", "default_parameters", "END_REASONS", "FORECAST_BUDGET", "FORECAST_INTERVAL", "FORECAST_NICENESS",
           "MIN_NOISE_SAMPLES", "NOISE_SPAN", "NOISE_WINDOW", "PAUSE", "LiveSession"]

# the parameters a session estimates unless told: the soil factors of twin.calibrate with both
# tilts, and the payload's mass. Without the tilts the mass absorbs a non-uniform soil (bench:
# EUCENTRE, the 5 Hz ramp, +30 % payload, stiffness tilt 0.3: the mass came back at 0.46 of the
# truth at 16 s; with them at 0.994, within 1 % from 11 s, for 0.15 ms more per update)
DEFAULT_PARAMETERS = ("horizontal_stiffness", "vertical_stiffness", "horizontal_damping", "vertical_damping",
                      "stiffness_tilt", "damping_tilt", "payload_mass")


def default_parameters(facility) -> tuple:
    """The `DEFAULT_PARAMETERS` ``facility`` has: the soil's on a reaction mass on soil (none on a
    rigid foundation), ``payload_mass`` with a rigid payload that weighs something."""
    has_payload = facility.payload is not None and facility.payload.mass > 0
    return tuple(n for n in DEFAULT_PARAMETERS
                 if (has_payload if n == "payload_mass" else facility.foundation != "rigid"))
# the data [s] each channel's noise is first estimated from (when not given): short, since its
# samples wait for it; fourth differences need >= 14 samples (`MIN_NOISE_SAMPLES`). The estimate is
# then renewed from all the data so far each second of data, up to `NOISE_SPAN` [s] of it (a
# stationary noise: longer would only cost time)
NOISE_WINDOW = 0.1
MIN_NOISE_SAMPLES = 16
NOISE_SPAN = 30.0
# the data time [s] between two forecasts asked for
FORECAST_INTERVAL = 1.0
# added to the forecast worker's niceness (0: none). Measured (bench/live_rehearsal.py, Northridge
# x 18, the truth's chamber pressures saturating at 4.41 s, load 3-6): at 5 the estimator decimated
# less (15 % against 29 %) but the forecasts came 1.3 s of data after their request and the alarm
# at 4.77 s, too late; at 0, at 2.27 s
FORECAST_NICENESS = 0
# the wall time [s] a forecast may spend on its band's runs after its run at the mean
# (`twin.live.forecast.LookAhead`'s budget): the rest are run while the worker waits
FORECAST_BUDGET = 0.3
# no line for this long [s] within one connection is a pause (counted)
PAUSE = 1.0
# why a session ended: the record's end reached (a sample at or past it), no data for the idle
# timeout, a signal (Ctrl-C, SIGTERM), the caller's close, an error (bad input, a failure)
END_REASONS = ("record_end", "idle_timeout", "signal", "closed", "error")
# the wall time [s] between two rewrites of session.json
_SUMMARY_EVERY = 1.0
# the skipped lines kept (with their reason and number) in session.json
_SKIPPED_KEPT = 100
_UNITS = {"payload_mass": "kg"}  # a parameter's unit (the soil's factors and tilts: 1)
_VIEW_EVERY = 0.1  # [s] of data between two states given to the viewer


class LiveSession:
    """The twin beside one test (see the module's docstring).

    Parameters
    ----------
    facility : Facility, the nominal model; record : Record, the test's record (the drive's input).
    scale : factor on the record's acceleration [-].
    drive : "stroke", "force" or "servo" (the test's drive; the forecasts run it), or None (default):
        "servo" when the facility has a ``[servo]``, else "stroke". The estimator runs
        the open-loop drives; with "servo" the streamed ``actuator_force`` drives it when it is a
        channel, else the stroke drive does (the servo loop's aim, an approximation said in the notes).
    parameters : names (comma-separated or a sequence) of `twin.estimation.ESTIMATED_PARAMETERS`,
        or a mapping name -> start (or (start, prior sigma)); None (default): `default_parameters`.
    input : "drive", "actuator_force" (the streamed ``actuator_force`` channel drives the model, as
        `twin.estimate`'s) or None (default): "actuator_force" with the servo drive when the stream
        has that channel, else "drive"; decided at the first header.
    out : folder of the outputs (None: none written).
    forecast : ask `twin.live.forecast.Forecaster` for forecasts (when it is there); ``forecaster``
        and ``alarm_book``: objects to use instead (``submit(t, mean, cov)``, ``poll()``;
        ``update(forecast, t) -> events``).
    noise : channel -> standard deviation (SI); missing channels estimated over ``noise_window`` [s].
    process_noise, disturbance, rtol : as `twin.estimation.Estimator`.
    pause : no line for this long [s] within a connection counts as a pause.
    viewer : an object with ``show(q, qd)`` and ``url`` (`twin.live.dashboard.FacilityView`): shown
        the estimate (the nominal equilibrium plus the estimated dynamic Q, and Q') every
        `_VIEW_EVERY` seconds of data; its ``url`` is ``viewer_url``, which the dashboard embeds.
    log : a function taking one line of text (skipped lines, notes); None: silent.
    channel_map : a `twin.channel_maps.ChannelMap`: each header's columns are the lab's, those it
        names taken as their twin channels and calibrated by it (gain, offset, unit), the others
        left out.
    """

    def __init__(self, facility, record, *, scale: float = 1.0, drive: str | None = None,
                 parameters=None, input: str | None = None, out=None, forecast: bool = True, noise=None,
                 noise_window: float = NOISE_WINDOW, process_noise=None, disturbance=None, rtol: float = 1e-6,
                 pause: float = PAUSE, forecaster=None, alarm_book=None, viewer=None, log=None, channel_map=None):
        import scipy.linalg  # noqa: F401  the estimator's first update would import it (0.3 s) inside a lag

        if drive is None:
            drive = measured_data_drive(facility)
        if drive not in DRIVES:
            raise ValueError(f"LiveSession: drive = {drive!r}: expected one of {DRIVES}")
        if input is not None and input not in INPUTS:
            raise ValueError(f"LiveSession: input = {input!r}: expected one of {INPUTS} or None")
        if parameters is None:
            parameters = default_parameters(facility)
        if isinstance(parameters, str):
            parameters = name_list(parameters)
        spec = dict(parameters) if hasattr(parameters, "items") else {n: None for n in parameters}
        unknown = [n for n in spec if n not in ESTIMATED_PARAMETERS]
        if unknown:
            raise ValueError(f"LiveSession: parameters {list(spec)}: expected some of {list(ESTIMATED_PARAMETERS)}")
        if not noise_window > 0:
            raise ValueError(f"LiveSession: noise_window = {noise_window!r} s, expected > 0")
        self.facility, self.record, self.scale, self.drive, self.input = facility, record, float(scale), drive, input
        self.parameter_spec = spec
        self.parameter_names = tuple(spec)
        self.estimator_drive = None  # decided with the input, at the first header
        self.noise_given = {k: float(v) for k, v in dict(noise or {}).items()}
        known = channel_registry(facility, servo=facility.servo is not None)
        unknown = [k for k in self.noise_given if k not in known]
        if unknown:
            raise ValueError(f"LiveSession: noise for {unknown}: no channel of {facility.name} is called so "
                             f"(its channels: {', '.join(known)})")
        self.noise_window = float(noise_window)
        self.pause = float(pause)
        self.channel_map = channel_map
        self._estimator_options = dict(process_noise=process_noise, disturbance=disturbance, rtol=rtol, scale=scale)
        self.notes = []
        self.log = log
        self.record_start, self.record_end = record_span(record)
        self._lock = threading.RLock()
        self.counts = {"accepted": 0, "estimated": 0, "decimated": 0, "skipped": dict.fromkeys(SKIP_REASONS, 0),
                       "gaps": 0, "reconnections": 0, "pauses": 0, "time_jumps": 0, "before_record": 0}
        self.skipped_lines = []
        self.channels = None  # the first header's channels: received.csv's columns
        self.units = {}
        self._stream = None   # the current connection's header
        self._order = None    # the current header's value index of each session channel (None: not sent)
        self._header_failed = False
        self._line = 0
        self._headers = 0
        self.t = None         # the last accepted sample's time
        self._last_arrival = None
        self._dt = None
        self.estimator = None
        self.usable = ()
        self.noise = {}
        self._waiting = []    # samples waiting for the noise window
        self._noise_rows = []  # (t, row) of the samples the noise is estimated from
        self._noise_at = None
        self.lags = []
        self.lag = None
        self.t_estimated = None
        self._history = {"t": [], "measured": {}, "estimated": {}, "value": {n: [] for n in spec},
                         "sigma": {n: [] for n in spec}}
        self.parameters, self.standard_errors = {}, {}
        self.margins, self.alarms, self.events = {}, {}, 0
        self._forecast_at = -math.inf
        self.forecasts = 0
        self.forecast_ages = []  # [s] of data from each forecast's request to its arrival
        self.replaced = 0  # requests replaced by a newer one before the worker took them
        self.forecaster, self.alarm_book = forecaster, alarm_book
        self.viewer, self.viewer_url = viewer, getattr(viewer, "url", None)
        self._shown_at = -math.inf
        if forecaster is None and forecast:
            self._start_forecaster()
        self.ended = None     # the end reason once a sample at or past the record's end came
        self.closed = None    # the summary once closed
        self.started = time.time()
        self._summary_at = -math.inf
        self.out = None if out is None else Path(out)
        self._files = {}
        if self.out is not None:
            self.out.mkdir(parents=True, exist_ok=True)
            self._files["alarms"] = open(self.out / "alarms.jsonl", "w", encoding="utf-8")
            self._open_estimates()
            self._write_summary()

    # --- the stream -----------------------------------------------------------------------------
    def header(self, names, *, source: str | None = None) -> tuple:
        """Take a stream's header (a line or its cells, units in brackets): the first fixes the
        channels of received.csv; each later one is a new connection (a reconnection, counted) whose
        channels are matched by name (one the first lacks is dropped, one it lacks is a gap).
        Returns the channels; a bad header raises `twin.live.protocol.SkippedLine` (counted)."""
        with self._lock:
            self._headers += 1
            if self._headers > 1:
                self.counts["reconnections"] += 1
            self._line, self._last_arrival = 1, None
            try:
                stream = parse_header(names, source or f"connection {self._headers}", self.channel_map)
            except SkippedLine as err:
                self._stream, self._header_failed = None, True
                self._skip(err)
                raise
            self._stream, self._header_failed = stream, False
            if self.channels is None:
                self._first_header(stream)
            dropped = [c for c in stream.channels if c not in self.channels]
            if dropped:
                self._note(f"{stream.source}: channel(s) {dropped} are not in the first header; dropped")
            self._order = [stream.channels.index(c) if c in stream.channels else None for c in self.channels]
            return stream.channels

    def feed_line(self, text: str, *, arrival: float | None = None, line: int | None = None,
                  estimate: bool = True) -> bool:
        """One line of the stream: the header when none was given yet, else a sample (`feed`).
        Returns whether a sample was accepted; a line that is not one is counted and logged, not
        raised. ``line``: its number in its connection (default: the next)."""
        arrival = time.perf_counter() if arrival is None else arrival
        with self._lock:
            self._line = self._line + 1 if line is None else int(line)
            if self._stream is None and not self._header_failed and self._headers == 0:
                try:
                    self.header(text)
                except SkippedLine:
                    pass
                return False
            if self._stream is None:
                self._skip(SkippedLine("bad_header", self._line, f"line {self._line}: after a header the twin "
                                                                 "could not read"))
                return False
            try:
                sample = self._stream.parse(text, self._line)
            except SkippedLine as err:
                self._skip(err)
                return False
            return self._accept(sample.t, sample.values, arrival, estimate)

    def feed(self, t: float, values, *, arrival: float | None = None, estimate: bool = True) -> bool:
        """One sample: time ``t`` [s] and ``values`` (SI, in the last header's order, NaN a gap).
        ``arrival``: when it arrived (`time.perf_counter`; default now), the start of its lag.
        ``estimate`` False: recorded, not estimated (decimated, counted). Returns whether it was
        accepted (its time follows the last sample's and it has the header's width)."""
        arrival = time.perf_counter() if arrival is None else arrival
        with self._lock:
            if self._stream is None:
                raise ValueError("LiveSession.feed: no header yet (header(['t [s]', 'A_acc_x [m/s^2]', ...]))")
            values = list(values)
            if len(values) != len(self._stream.channels):
                self._skip(SkippedLine("wrong_width", self._line, f"{len(values)} values, the header "
                                                                  f"{len(self._stream.channels)} channels"))
                return False
            return self._accept(float(t), [float(v) for v in values], arrival, estimate)

    def _accept(self, t, values, arrival, estimate) -> bool:
        where = f"{self._stream.source}, line {self._line}"
        if not math.isfinite(t):
            self._skip(SkippedLine("time_missing", self._line, f"{where}: time is missing"))
            return False
        if self.t is not None and not t > self.t:
            self._skip(SkippedLine("time_not_increasing", self._line,
                                   f"{where}: t = {t!r} s does not follow {self.t!r} s"))
            return False
        row = [values[i] if i is not None else math.nan for i in self._order]
        self.counts["accepted"] += 1
        self.counts["gaps"] += sum(1 for v in row if math.isnan(v))
        if self._last_arrival is not None and arrival - self._last_arrival >= self.pause:
            self.counts["pauses"] += 1
        self._last_arrival = arrival
        if self.t is not None:
            step = t - self.t
            if self._dt is None:
                self._dt = step
            elif step > 1.5 * self._dt:
                self.counts["time_jumps"] += 1
        self.t = t
        self._write("received", ",".join(map(repr, [t] + row)) + "\n")
        if t >= self.record_end - 1e-9 * max(1.0, abs(self.record_end)):
            self.ended = "record_end"
        if t < self.record_start:
            self.counts["before_record"] += 1
        else:
            if self._noise_rows is not None:
                self._noise_rows.append((t, row))
            if self.estimator is None:
                self._waiting.append((t, row, arrival, estimate))
                if self._window_complete():
                    self._start_estimator()
            else:
                if self._noise_rows is not None and t - self._noise_at >= 1.0 - 1e-9:
                    self._renew_noise(t)
                self._estimate(t, row, arrival, estimate)
        self._poll_forecast()
        if time.perf_counter() - self._summary_at >= _SUMMARY_EVERY:
            self._write_summary()
        return True

    # --- the estimator --------------------------------------------------------------------------
    def _window_complete(self) -> bool:
        if all(c in self.noise_given for c in self.channels):
            return True
        return (len(self._waiting) >= MIN_NOISE_SAMPLES
                and self._waiting[-1][0] - self._waiting[0][0] >= self.noise_window - 1e-9)

    def _measured_noise(self) -> dict:
        """`measurement_noise` of each channel whose noise is not given, from the samples kept for it
        (a channel with too few samples without gaps left out)."""
        rows = self._noise_rows
        t = np.array([r[0] for r in rows])
        columns = np.array([r[1] for r in rows]).reshape(len(rows), -1)
        noise = {}
        for c in self.channels:
            if c in self.noise_given:
                continue
            try:
                values = columns[:, self.channels.index(c)]
                noise.update(measurement_noise(Measurements(t, {c: values}, {c: self.units[c]})))
            except ValueError:
                pass
        return noise

    def _renew_noise(self, t):
        """The estimator's noise of the estimated channels from all the data kept (`NOISE_SPAN`)."""
        self._noise_at = t
        renewed = {c: v for c, v in self._measured_noise().items() if c in self.usable}
        self.noise.update(renewed)
        self.estimator.noise.update(renewed)
        if t - self._noise_rows[0][0] >= NOISE_SPAN:
            self._noise_rows = None

    def _start_estimator(self):
        """The noise of each channel (given, or from the samples waiting), the estimator from the
        first of them, then the samples waiting, in order."""
        waiting, self._waiting = self._waiting, []
        noise = dict(self.noise_given)
        if len(noise) < len(self.channels):
            noise.update(self._measured_noise())
            missing = [c for c in self.channels if c not in noise]
            if missing:
                self._note(f"channel(s) {missing}: too few samples without gaps in the first {self.noise_window:g} s "
                           "to estimate the noise; not estimated")
        else:
            self._noise_rows = None
        self._noise_at = waiting[0][0]
        if self.input == "actuator_force" and "actuator_force" not in noise:
            raise ValueError("LiveSession: input = 'actuator_force' needs the stream's channel 'actuator_force' "
                             "with its noise")
        self.noise = noise
        est = Estimator(self.facility, self.parameter_spec, drive=self.estimator_drive, record=self.record,
                        noise=noise, t0=max(waiting[0][0], self.record_start), input=self.input,
                        **self._estimator_options)
        est.keep_history = False
        usable, unused = [], []
        for c in self.channels:
            if c not in noise or (self.input == "actuator_force" and c == "actuator_force"):
                continue
            try:
                est.channel_plan([c])
                usable.append(c)
            except ValueError:
                unused.append(c)
        if unused:
            self._note(f"channel(s) {unused} recorded, not estimated: the filter does not predict them")
        self.estimator, self.usable = est, tuple(usable)
        self._index = [self.channels.index(c) for c in usable]
        if self.input == "actuator_force":
            self._index_force = self.channels.index("actuator_force")
        with self._lock:
            for c in usable:
                self._history["measured"][c] = []
                self._history["estimated"][c] = []
        for t, row, arrival, estimate in waiting:
            self._estimate(t, row, arrival, estimate)

    def _estimate(self, t, row, arrival, estimate):
        if not estimate:
            self.counts["decimated"] += 1
            if self.input == "actuator_force":  # the model's input keeps every sample (a gap in it biases the mass)
                self.estimator.take_force(t, row[self._index_force])
            return
        est = self.estimator
        values = {c: row[i] for c, i in zip(self.usable, self._index)}
        if self.input == "actuator_force":
            values["actuator_force"] = row[self._index_force]
        est.update(t, values)
        update = est.records.pop()
        est.records.clear()
        predicted = dict.fromkeys(self.usable, math.nan)
        for c, nu in zip(update.channels, update.innovation.tolist()):
            predicted[c] = values[c] - nu
        theta = est._th
        sigma = np.sqrt(np.clip(np.diag(est.cov), 0.0, None)) * est.D
        mean = est.mean * est.D
        self.parameters = dict(zip(est.names, mean[theta].tolist()))
        self.standard_errors = dict(zip(est.names, sigma[theta].tolist()))
        q = mean[:4].tolist() + sigma[:4].tolist()
        self._write("estimates", ",".join(map(repr, [t] + q + [x for n in est.names for x in
                                                                (self.parameters[n], self.standard_errors[n])]))
                    + "\n")
        self.counts["estimated"] += 1
        self.t_estimated = t
        h = self._history
        h["t"].append(t)
        for c in self.usable:
            h["measured"][c].append(values[c])
            h["estimated"][c].append(predicted[c])
        for n in est.names:
            h["value"][n].append(self.parameters[n])
            h["sigma"][n].append(self.standard_errors[n])
        if self.forecaster is not None and t - self._forecast_at >= FORECAST_INTERVAL - 1e-9:
            self._forecast_at = t
            D = est.D[theta]
            try:
                self.forecaster.submit(t, dict(self.parameters), est.cov[theta, theta] * np.outer(D, D))
            except Exception as err:  # a forecast is advice: the estimate goes on without it
                self._forecasts_failed(err)
        if self.viewer is not None and t - self._shown_at >= _VIEW_EVERY - 1e-9:
            self._shown_at = t
            nv = est.nv
            self.viewer.show(est.q_eq + mean[:nv], mean[nv:2 * nv])
        self.lag = time.perf_counter() - arrival
        self.lags.append(self.lag)

    # --- forecasts and alarms -------------------------------------------------------------------
    def _start_forecaster(self):
        self.forecaster = Forecaster(self.facility, self.record, scale=self.scale, drive=self.drive,
                                     parameters=self.parameter_names, niceness=FORECAST_NICENESS,
                                     budget=FORECAST_BUDGET)
        self.alarm_book = AlarmBook()

    def _poll_forecast(self):
        if self.forecaster is None:
            return
        try:
            forecast = self.forecaster.poll()
        except Exception as err:
            self._forecasts_failed(err)
            return
        if forecast is None:
            return
        self.forecasts += 1
        age = self.t - forecast.t
        self.forecast_ages.append(age)
        if age > FORECAST_INTERVAL + 1e-9 and sum(a > FORECAST_INTERVAL + 1e-9 for a in self.forecast_ages) == 1:
            self._note(f"the forecast from t = {forecast.t:.3f} s came {age:.2f} s of data later, more than its "
                       f"interval ({FORECAST_INTERVAL:g} s): the forecasts fall behind (a request still waiting "
                       "is replaced by the newest estimate); see forecast_timing in session.json")
        self.margins = {limit.name: {"peak": limit.peak, "capacity": limit.capacity, "band": list(limit.band),
                                     "unit": limit.unit, "exceedance_time": limit.exceedance_time,
                                     "alarm": limit.alarm} for limit in forecast.limits}
        if self.alarm_book is None:
            return
        for event in self.alarm_book.update(forecast, self.t):
            self.events += 1
            if event.get("event") == "cleared":
                self.alarms.pop(event["limit"], None)
            else:
                self.alarms[event["limit"]] = event
            self._write("alarms", json.dumps(event, default=_json_value) + "\n")
            if self.log is not None:
                self.log(f"alarm {event.get('event', 'raised')}: {event['limit']} at t = {self.t:.3f} s, predicted "
                         f"at {event.get('predicted_time')} s")

    def _forecasts_failed(self, err):
        self._note(f"forecasts stopped at t = {self.t} s: {type(err).__name__}: {err}")
        forecaster, self.forecaster = self.forecaster, None
        if hasattr(forecaster, "close"):
            try:
                forecaster.close()
            except Exception:
                pass

    # --- what it says ---------------------------------------------------------------------------
    def status(self) -> dict:
        """``t`` (data time of the last sample estimated [s]), ``lag`` (its lag [s]), ``parameters``
        and ``standard_errors`` (name -> value), ``margins`` (limit -> the latest forecast's
        ``peak``, ``capacity``, ``band``, ``unit``, ``exceedance_time``, ``alarm``), ``alarms`` (the
        active ones, as in alarms.jsonl) and ``counts``."""
        with self._lock:
            counts = dict(self.counts, skipped=dict(self.counts["skipped"]))
            return {"t": self.t_estimated, "lag": self.lag, "parameters": dict(self.parameters),
                    "standard_errors": dict(self.standard_errors), "margins": dict(self.margins),
                    "alarms": list(self.alarms.values()), "counts": counts}

    def history(self, since: float | None = None) -> dict:
        """The estimated samples after data time ``since`` [s] (None: all) as arrays of one length n:
        ``t`` [s]; ``channels``: name -> {``measured``, ``estimated`` (the twin's prediction of the
        sample before it came; NaN at a gap), ``unit``}; ``parameters``: name -> {``value``,
        ``sigma``, ``unit``}."""
        with self._lock:
            h = self._history
            k = 0 if since is None else bisect.bisect_right(h["t"], float(since))
            return {"t": np.array(h["t"][k:]),
                    "channels": {c: {"measured": np.array(h["measured"][c][k:]),
                                     "estimated": np.array(h["estimated"][c][k:]), "unit": self.units[c]}
                                 for c in h["measured"]},
                    "parameters": {n: {"value": np.array(h["value"][n][k:]), "sigma": np.array(h["sigma"][n][k:]),
                                       "unit": _UNITS.get(n, "1")} for n in self.parameter_names}}

    def lag_figures(self) -> dict:
        """The lag [s] from a sample's arrival to the estimate that includes it: ``median``, ``p99``,
        ``max`` over the ``samples`` estimated (None before any)."""
        lags = np.array(self.lags)
        if not lags.size:
            return {"median": None, "p99": None, "max": None, "samples": 0}
        return {"median": float(np.median(lags)), "p99": float(np.percentile(lags, 99)), "max": float(lags.max()),
                "samples": int(lags.size)}

    def summary(self, reason: str | None = None) -> dict:
        """What session.json holds."""
        with self._lock:
            decimated = self.counts["decimated"]
            return {"facility": self.facility.name, "record": getattr(self.record, "name", ""),
                    "scale": self.scale, "drive": self.drive, "estimator_drive": self.estimator_drive,
                    "input": self.input, "running": reason is None, "end_reason": reason,
                    "channels": list(self.channels or ()), "estimated_channels": list(self.usable),
                    "t_first": self._history["t"][0] if self._history["t"] else None, "t_last": self.t,
                    "record_end": self.record_end,
                    "counts": dict(self.counts, skipped=dict(self.counts["skipped"])),
                    "lag": self.lag_figures(),
                    "decimation": (f"{decimated} samples recorded but not estimated: the estimator fell behind the "
                                   "stream" if decimated else "none: every accepted sample was estimated"),
                    "noise": dict(self.noise), "noise_given": sorted(self.noise_given),
                    "noise_window": self.noise_window,
                    "parameters": dict(self.parameters), "standard_errors": dict(self.standard_errors),
                    "forecasts": self.forecasts, "forecast_timing": self._forecast_timing(),
                    "alarm_events": self.events, "alarms": list(self.alarms.values()),
                    "margins": dict(self.margins), "skipped_lines": list(self.skipped_lines),
                    "notes": list(self.notes), "wall_time": time.time() - self.started}

    def _forecast_timing(self) -> dict:
        """How far behind the data the forecasts came: ``interval`` (between two requests [s] of
        data), ``age_median`` and ``age_max`` (from a forecast's request to its arrival [s] of data),
        ``late`` (forecasts that came more than an interval after their request), ``replaced``
        (requests replaced by a newer one before the worker took them)."""
        ages = np.array(self.forecast_ages)
        replaced = getattr(self.forecaster, "replaced", self.replaced)
        self.replaced = replaced if isinstance(replaced, int) else self.replaced
        return {"interval": FORECAST_INTERVAL, "age_median": float(np.median(ages)) if ages.size else None,
                "age_max": float(ages.max()) if ages.size else None,
                "late": int(np.sum(ages > FORECAST_INTERVAL + 1e-9)), "replaced": self.replaced}

    def close(self, reason: str = "closed") -> dict:
        """End the session (once): the samples still waiting for the noise window estimated when
        they can be, the forecaster stopped, every output complete; returns the summary."""
        if reason not in END_REASONS:
            raise ValueError(f"LiveSession.close: reason = {reason!r}: expected one of {END_REASONS}")
        with self._lock:
            if self.closed is not None:
                return self.closed
            if self._waiting and len(self._waiting) >= MIN_NOISE_SAMPLES:
                self._start_estimator()
            elif self._waiting:
                self._note(f"{len(self._waiting)} samples too few to estimate the noise from: not estimated")
                self._waiting = []
            if self.forecaster is not None and hasattr(self.forecaster, "close"):
                self.forecaster.close()
            self._write_facility()
            summary = self.summary(reason)
            if self.out is not None:
                write_atomic(self.out / "session.json", lambda f: json.dump(summary, f, indent=2, default=_json_value))
            for f in self._files.values():
                f.close()
            self._files = {}
            self.closed = summary
            return summary

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # --- files ----------------------------------------------------------------------------------
    def _first_header(self, stream):
        self.channels = stream.channels
        self.units = dict(stream.units)
        if self.input is None:
            self.input = "actuator_force" if self.drive == "servo" and "actuator_force" in self.channels else "drive"
        self.estimator_drive = "stroke" if self.drive == "servo" and self.input == "drive" else self.drive
        if self.estimator_drive != self.drive:
            self._note("the estimator runs the stroke drive (the servo loop's aim): stream actuator_force to drive "
                       "it by the measured force")
        if self.input == "actuator_force" and "actuator_force" not in self.channels:
            raise ValueError("LiveSession: input = 'actuator_force' but the stream has no channel 'actuator_force' "
                             f"(it has {list(self.channels)})")
        if self.out is None:
            return
        known = channel_registry(self.facility, servo=self.facility.servo is not None)
        unknown = [c for c in self.channels if c not in known]
        if unknown:
            self._note(f"channel(s) {unknown} are no channel of {self.facility.name}: recorded only")
        received = open(self.out / "received.csv", "w", encoding="utf-8")
        received.write(",".join(["t [s]"] + [f"{c} [{self.units[c]}]" for c in self.channels]) + "\n")
        received.flush()
        self._files["received"] = received

    def _open_estimates(self):
        """estimates.csv with its header (t, Q1..Q4, their standard deviations, each parameter and its)."""
        known = channel_registry(self.facility)
        q_units = [known[f"Q{i}"].unit for i in range(1, 5)]
        columns = ["t [s]"] + [f"Q{i} [{u}]" for i, u in enumerate(q_units, 1)] + \
                  [f"Q{i}_std [{u}]" for i, u in enumerate(q_units, 1)]
        for n in self.parameter_names:
            columns += [f"{n} [{_UNITS.get(n, '1')}]", f"{n}_std [{_UNITS.get(n, '1')}]"]
        estimates = open(self.out / "estimates.csv", "w", encoding="utf-8")
        estimates.write(",".join(columns) + "\n")
        estimates.flush()
        self._files["estimates"] = estimates

    def _write(self, name, text):
        f = self._files.get(name)
        if f is not None:
            f.write(text)
            f.flush()

    def _write_summary(self):
        self._summary_at = time.perf_counter()
        if self.out is not None:
            summary = self.summary()
            write_atomic(self.out / "session.json", lambda f: json.dump(summary, f, indent=2, default=_json_value))

    def _write_facility(self):
        if self.out is None:
            return
        write_facility(estimated_facility(self.facility, self.parameters), self.out / "facility.toml")

    def _skip(self, err: SkippedLine):
        self.counts["skipped"][err.reason] += 1
        if len(self.skipped_lines) < _SKIPPED_KEPT:
            self.skipped_lines.append({"line": err.line, "reason": err.reason, "message": str(err)})
        if self.log is not None:
            self.log(f"skipped ({err.reason}): {err}")

    def _note(self, text):
        self.notes.append(text)
        if self.log is not None:
            self.log(text)


def _json_value(value):
    """A numpy number or array in JSON terms."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return str(value)
