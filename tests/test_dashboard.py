"""twin.live.dashboard: /status and /history as strict JSON over HTTP, and what headless Chromium
draws of a session fed by a short servo run (the run's channels as the stream, a noisy copy as
the twin's estimate), read back from the drawn SVG against the run's own arrays."""
import json
import math
import re
import threading
import urllib.error
import urllib.request
from html.parser import HTMLParser

import numpy as np
import pytest

import twin
from twin.live.dashboard import PLOT_BUCKETS, FacilityView, decimate_history, serve, strict_json

from conftest import meshcat_replay
from browser import needs_chromium

SCALE = 5.0  # El Centro x 5 on EUCENTRE (servo, 200 Hz): the valve command reaches 0.86 of saturation, the rest < 0.82
BAND = 0.2  # the stand-in forecast's band: peak x (1 -+ 20 %), so only the valve command's reaches capacity
CHANNELS = ("Q4", "A_acc_x", "actuator_force", "pressure_a")
GAP = 37  # a sample whose measured A_acc_x is a gap (NaN -> null)


def reject_constant(name):
    raise AssertionError(f"not strict JSON: {name}")


def strict_loads(text):
    return json.loads(text, parse_constant=reject_constant)


class RunSession:
    """A session-like source over a finished run: each `status` call takes ``step`` more of the
    run's samples as received, so a page polling it sees the run arrive batch by batch."""

    def __init__(self, run, *, step, view=None):
        rng = np.random.default_rng(19)
        channels = run.channels()
        self.t = run.t
        self.measured = {name: channels[name][0].copy() for name in CHANNELS}
        self.measured["A_acc_x"][GAP] = np.nan
        self.units = {name: channels[name][1] for name in CHANNELS}
        self.estimated = {name: v + 0.02 * np.nanstd(v) * rng.standard_normal(v.size)
                          for name, v in self.measured.items()}
        nominal = run.facility.payload.mass  # a payload mass identified towards +30 %, its sigma shrinking
        settle = 1.0 - np.exp(-self.t / 0.8)
        self.parameters = {"payload_mass": (nominal * (1.0 + 0.3 * settle), 0.3 * nominal * (1.05 - settle), "kg"),
                           "horizontal_stiffness": (1.0 - 0.1 * settle, 0.2 * (1.02 - settle), "1")}
        self.margins = {c.name: {"peak": c.demand, "capacity": c.capacity, "unit": c.unit,
                                 "band": [(1 - BAND) * c.demand, (1 + BAND) * c.demand]} for c in run.limit_checks()}
        self.peak_time = float(run.t[np.argmax(np.abs(channels["valve_command"][0]))])  # the predicted time
        self.raised_at = {}
        self.step, self.received, self.since_asked = step, 0, []
        self.view, self.q, self.qd = view, run.q, run.qd
        if view is not None:
            self.viewer_url = view.url
        self._lock = threading.Lock()

    def status(self):
        with self._lock:
            self.received = min(self.received + self.step, self.t.size)
            n = self.received
        if self.view is not None:
            self.view.show(self.q[n - 1], self.qd[n - 1])
        alarms = [{"limit": name, "raised_at": self.raised_at.setdefault(name, float(self.t[n - 1])),
                   "predicted_time": self.peak_time, "predicted_peak": m["peak"], "capacity": m["capacity"],
                   "band": m["band"]} for name, m in self.margins.items() if m["band"][1] >= m["capacity"]]
        return {"t": float(self.t[n - 1]), "lag": {"median": 0.004, "p99": math.nan, "max": math.inf},
                "parameters": {k: v[n - 1] for k, (v, _, _) in self.parameters.items()},
                "standard_errors": {k: s[n - 1] for k, (_, s, _) in self.parameters.items()},
                "margins": self.margins, "alarms": alarms,
                "counts": {"accepted": n, "skipped": {"wrong width": 0}, "gaps": 1, "reconnections": 0}}

    def history(self, since):
        with self._lock:
            self.since_asked.append(since)
            n = self.received
        keep = slice(0 if since is None else int(np.searchsorted(self.t[:n], since, side="right")), n)
        return {"t": self.t[keep],
                "channels": {name: {"measured": self.measured[name][keep], "estimated": self.estimated[name][keep],
                                    "unit": self.units[name]} for name in CHANNELS},
                "parameters": {name: {"value": v[keep], "sigma": s[keep], "unit": u}
                               for name, (v, s, u) in self.parameters.items()}}


@pytest.fixture(scope="module")
def run():
    # 3 s of El Centro resampled to 200 Hz, the stream's rate: 601 samples, more than a plot draws
    head = twin.el_centro()
    t = np.arange(0.0, 3.0 + 1e-9, 0.005)
    record = twin.Record(dt=0.005, acc=np.interp(t, np.arange(head.acc.size) * head.dt, head.acc),
                         name="El Centro, 3 s at 200 Hz", source=head.source)
    return twin.simulate(twin.Facility.eucentre(), record, drive="servo", scale=SCALE)


def get(url):
    """(HTTP status, body text) of a GET."""
    try:
        with urllib.request.urlopen(url, timeout=10) as answer:
            return answer.status, answer.read().decode()
    except urllib.error.HTTPError as err:
        return err.code, err.read().decode()


def test_strict_json_sends_non_finite_floats_as_null():
    text = strict_json({"a": math.nan, "b": [math.inf, 1.5, -math.inf], "c": np.array([1.0, np.nan]),
                        "d": np.float64(2.25), "e": (np.int64(3), None), 4: "four"})
    assert strict_loads(text) == {"a": None, "b": [None, 1.5, None], "c": [1.0, None], "d": 2.25,
                                  "e": [3, None], "4": "four"}


def test_status_answers_with_the_issues_fields(run):
    session = RunSession(run, step=100)
    session.viewer_url = "http://127.0.0.1:1/static/"
    with serve(session) as server:
        assert re.fullmatch(r"http://127\.0\.0\.1:\d+/", server.url)
        code, text = get(server.url + "status")
        status = strict_loads(text)
        assert code == 200
        assert {"t", "lag", "parameters", "standard_errors", "margins", "alarms", "counts"} <= set(status)
        assert status["t"] == run.t[99] and status["counts"]["accepted"] == 100
        assert status["lag"] == {"median": 0.004, "p99": None, "max": None}  # NaN, inf: null
        assert status["viewer"] == "http://127.0.0.1:1/static/"  # the session's viewer_url
        checks = {c.name: c for c in run.limit_checks()}
        assert set(status["margins"]) == set(checks)
        for name, margin in status["margins"].items():
            assert margin["peak"] == checks[name].demand and margin["capacity"] == checks[name].capacity
        assert [a["limit"] for a in status["alarms"]] == [
            n for n, c in checks.items() if (1 + BAND) * c.demand >= c.capacity] == ["valve_command"]
        assert get(server.url + "nowhere")[0] == 404
    with pytest.raises(urllib.error.URLError):  # closed: the port is free
        urllib.request.urlopen(server.url + "status", timeout=2)


def test_history_comes_in_increments_that_add_up_to_the_stream(run):
    session = RunSession(run, step=250)
    with serve(session) as server:
        batches, since = [], None
        for _ in range(4):  # 250, 250, 101, then nothing new
            get(server.url + "status")  # the session receives the next step
            code, text = get(server.url + "history" + ("" if since is None else f"?since={since!r}"))
            assert code == 200
            batch = strict_loads(text)
            batches.append(batch)
            since = batch["t"][-1] if batch["t"] else since
        assert [len(b["t"]) for b in batches] == [250, 250, 101, 0]
        assert session.since_asked[0] is None and session.since_asked[1] == run.t[249]
        t = np.concatenate([b["t"] for b in batches])
        np.testing.assert_array_equal(t, run.t)  # JSON's shortest round-trip digits: exact
        for name in CHANNELS:
            measured = [v for b in batches for v in b["channels"][name]["measured"]]
            np.testing.assert_array_equal(np.array(measured, dtype=float), session.measured[name])
        assert batches[0]["channels"]["A_acc_x"]["measured"][GAP] is None
        sigma = np.concatenate([b["parameters"]["payload_mass"]["sigma"] for b in batches])
        np.testing.assert_array_equal(sigma, session.parameters["payload_mass"][1])

        code, text = get(server.url + "history?max_points=50")
        thinned = strict_loads(text)
        assert code == 200 and len(thinned["t"]) == 50 and thinned["t"][-1] == run.t[-1]
        assert np.ptp(np.diff(thinned["t"])) <= 0.005 + 1e-12  # evenly strided, to one sample
        assert thinned["channels"]["Q4"]["unit"] == "m"

        code, text = get(server.url + "history?since=soon")
        assert code == 400 and "since='soon': not a number" in strict_loads(text)["error"]
        assert "max_points=1: expected >= 2" in strict_loads(get(server.url + "history?max_points=1")[1])["error"]


def test_bad_histories_sessions_and_ports_are_named():
    t = np.arange(3.0)
    history = {"t": t, "channels": {"Q4": {"measured": t, "estimated": t[:2], "unit": "m"}}, "parameters": {}}
    with pytest.raises(ValueError, match="channels 'Q4' estimated has 2 values, t has 3"):
        decimate_history(history, 10)
    with pytest.raises(ValueError, match=r"no 'parameters'"):
        decimate_history({"t": [], "channels": {}}, 10)

    class Broken:
        def status(self):
            return {}

        def history(self, since):
            return history

    with serve(Broken()) as server:
        code, text = get(server.url + "history")
        assert code == 500 and "channels 'Q4' estimated has 2 values" in strict_loads(text)["error"]
        assert get(server.url + "status") == (200, "{}")  # the server goes on after a failure
        with pytest.raises(OSError, match=rf"dashboard: cannot listen on 127\.0\.0\.1:{server.port} "):
            serve(Broken(), port=server.port)
    with pytest.raises(TypeError, match=r"the session \(object\) has no status\(\) method"):
        serve(object())


def scene_transforms(meshcat):
    """Scene path -> the 4 x 4 transform (column-major, 16 floats) a browser connecting to the
    meshcat server now is sent (its replay of the scene tree, as test_viz reads it)."""
    commands = meshcat_replay(meshcat.web_url, quiet=0.5)
    return {c["path"]: c["matrix"] for c in commands if c["type"] == "set_transform"}


# --- in headless Chromium ---------------------------------------------------------------------

class Drawing(HTMLParser):
    """What a dumped dashboard holds: each plot's attributes and paths (class -> d), the margin
    rows, the alarm items, the iframe's and the body's attributes."""

    def __init__(self, html):
        super().__init__()
        self.plots, self.margins, self.alarms, self.iframe, self.body = {}, {}, [], {}, {}
        self._plot = self._margin = self._alarm = None
        self.feed(html)

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "svg" and a.get("class") == "plot":
            self._plot = a["id"]
            self.plots[self._plot] = {"attrs": a, "paths": {}}
        elif tag == "path" and self._plot:
            self.plots[self._plot]["paths"][a["class"]] = a.get("d", "")
        elif tag == "g" and "margin" in a.get("class", "").split():
            self._margin = a["data-limit"]
            self.margins[self._margin] = {"class": a["class"], "ratio": a["data-ratio"]}
        elif tag == "rect" and self._margin and a.get("class") == "bar":
            self.margins[self._margin]["width"] = float(a["width"])
        elif tag == "li" and a.get("class") == "alarm":
            self.alarms.append(a["data-limit"])
        elif tag == "iframe":
            self.iframe = a
        elif tag == "body":
            self.body = a

    def handle_endtag(self, tag):
        if tag == "svg":
            self._plot = None
        elif tag == "g":
            self._margin = None


def drawn_points(plot, css_class):
    """(t, value) of a drawn path, read back through the plot's axes (its data-* attributes)."""
    a = {k[5:]: float(v) for k, v in plot["attrs"].items() if k.startswith("data-")}
    xy = np.array([tuple(map(float, p.split(","))) for p in re.findall(r"[ML]([-\d.]+,[-\d.]+)",
                                                                        plot["paths"][css_class])])
    t = a["t0"] + (xy[:, 0] - a["left"]) / a["width"] * (a["t1"] - a["t0"])
    v = a["y0"] + (a["top"] + a["height"] - xy[:, 1]) / a["height"] * (a["y1"] - a["y0"])
    return t, v, a


@needs_chromium
@pytest.mark.xdist_group("chromium")  # one browser for the session's pages (conftest.py)
def test_browser_draws_the_stream_the_estimate_the_bands_and_the_alarm(run, chromium):
    from twin import viz

    # the facility in meshcat for the iframe, moved to the received state at each status
    with viz.MeshcatServer() as meshcat:
        view = FacilityView(run.facility, server=meshcat)
        with serve(RunSession(run, step=200, view=view)) as server:
            session = server.session
            # the page polls every 0.5 s: 601 samples arrive in 4 polls, the rest find nothing new
            page = Drawing(chromium.dump_dom(server.url, budget_ms=3500))
            asked = list(session.since_asked)
        view.close()  # draws the last state shown
        with urllib.request.urlopen(meshcat.web_url, timeout=10) as answer:
            viewer_page, viewer_headers = answer.read().decode(), dict(answer.headers)
        drawn = scene_transforms(meshcat)
    # the table where the scene puts it for the run's last state (not the equilibrium it started at)
    table = "/meshcat/twin/facility/visuals/table_0"
    position, at_rest = (view.scene.poses(q[None])[table.removeprefix("/meshcat/")][0][0]
                         for q in (run.q[-1], view.scene.equilibrium))
    np.testing.assert_allclose(np.array(drawn[table]).reshape(4, 4).T[:3, 3], position, atol=1e-9)
    assert np.linalg.norm(position - at_rest) > 0.05  # [m]: 9.5 cm, mostly the reaction mass x 1000
    assert int(page.body["data-polls"]) >= 5 and int(page.body["data-samples"]) == run.t.size
    assert asked[0] is None and asked[1:4] == [run.t[199], run.t[399], run.t[599]]  # incremental
    assert set(asked[4:]) == {run.t[-1]}
    assert page.iframe["src"] == meshcat.web_url
    assert "MeshCat" in viewer_page and "X-Frame-Options" not in viewer_headers  # a page may frame it
    assert "frame-ancestors" not in viewer_headers.get("Content-Security-Policy", "")

    dt = run.t[1] - run.t[0]
    for name in CHANNELS:
        plot = page.plots[f"channel-{name}"]
        for css_class, source in (("measured", session.measured), ("estimated", session.estimated)):
            t, v, axes = drawn_points(plot, css_class)
            k = np.round((t - run.t[0]) / dt).astype(int)
            # a coordinate is written to 0.01 px: 0.005 px of 212 px in t (3 s: 7e-5 s, far below
            # half a sample) and of 88 px in the value (6e-5 of the axis' range)
            np.testing.assert_allclose(t, run.t[k], atol=1e-4)
            np.testing.assert_allclose(v, source[name][k], rtol=0, atol=1e-4 * (axes["y1"] - axes["y0"]))
            y = source[name]
            # decimated: per bucket its first sample and both lines' extremes (6 samples a bucket here)
            assert 2 * PLOT_BUCKETS < k.size <= 5 * PLOT_BUCKETS + 1 < run.t.size
            assert {0, y.size - 1, np.nanargmax(y), np.nanargmin(y)} <= set(k)  # extremes kept
            if name == "A_acc_x" and css_class == "measured":
                assert GAP not in k and plot["paths"][css_class].count("M") == 2  # the gap breaks the line
    for name, (value, sigma, _) in session.parameters.items():
        plot = page.plots[f"parameter-{name}"]
        t, v, axes = drawn_points(plot, "value")
        k = np.round((t - run.t[0]) / dt).astype(int)
        tol = 1e-4 * (axes["y1"] - axes["y0"])
        np.testing.assert_allclose(v, value[k], rtol=0, atol=tol)
        # the band's outline: value + 2 sigma forward in time, value - 2 sigma back
        t, v, _ = drawn_points(plot, "band")
        k = np.round((t - run.t[0]) / dt).astype(int)
        half = k.size // 2
        np.testing.assert_allclose(v[:half], value[k[:half]] + 2 * sigma[k[:half]], rtol=0, atol=tol)
        np.testing.assert_allclose(v[half:], value[k[half:]] - 2 * sigma[k[half:]], rtol=0, atol=tol)
        assert np.all(np.diff(k[:half]) > 0) and np.all(np.diff(k[half:]) < 0)

    checks = {c.name: c for c in run.limit_checks()}
    assert set(page.margins) == set(checks)
    widths = {name: m["width"] for name, m in page.margins.items()}
    ratios = {name: c.demand / c.capacity for name, c in checks.items()}
    # bars proportional to peak / capacity (one scale for all): the width per unit ratio agrees
    per_unit = np.array([widths[n] / ratios[n] for n in checks])
    np.testing.assert_allclose(per_unit, per_unit[0], rtol=1e-3)
    alarmed = [n for n, c in checks.items() if (1 + BAND) * c.demand >= c.capacity]
    assert page.alarms == alarmed == ["valve_command"]
    assert {n for n, m in page.margins.items() if "alarm" in m["class"].split()} == set(alarmed)
