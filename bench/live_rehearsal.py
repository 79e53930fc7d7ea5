"""Issue 19's Bar rehearsed end to end, as an independent client would: every piece a subprocess.

    python bench/live_rehearsal.py [--case alarm|benign|sigterm|all] [--record FILE.AT2]
                                   [--payload 1.3] [--facility eucentre] [--block 4000] [--no-browser]

The truth: the facility (EUCENTRE unless ``--facility``; a ``--block`` kg rigid payload mounted
where it has none) with a payload ``--payload`` x heavier than the facility file says and, on
soil, a non-uniform soil (`SOIL`), written with `twin.facility.write_facility` and run by
``twin simulate --drive servo`` on the record x scale (the 5 Hz sine ramped as (t/12)^2 over 16 s
of bench/live_forecast.py, or ``--record``), the scale chosen so that the NOMINAL facility passes
every limit of ``twin check`` by 5 % ("alarm") or the truth stays below 85 % of every capacity
("benign"). Eight channels of its response.csv (three on a table without the sensors A, B, C),
1 % noise, are streamed by ``twin replay`` at real-time pace with a fault schedule (a malformed
line, a 2 s pause, a dropped-and-restored connection) to ``twin live --facility NOMINAL --drive
servo --listen --http --out``, while headless Chromium loads the dashboard and a thread polls
``GET /status``. "sigterm": the same stream, the session sent SIGTERM halfway. Prints each Bar
line with its measured number and the machine's load (`os.getloadavg`).
"""
import argparse
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np

import twin
from twin.cli import load_facility
from twin.facility import write_facility
from twin.force_elements import soil_variant
from twin.live.forecast import REACHED
from twin.live.replay import sample_lines
from twin.specimens import with_payload_mass

sys.path.insert(0, str(Path(__file__).resolve().parent))
from live_forecast import ramp, ratios  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CHANNELS = ["A_acc_x", "A_acc_y", "B_acc_x", "B_acc_y", "C_acc_x", "C_acc_y", "Q4", "actuator_force"]
TABLE_CHANNELS = ["Q4", "table_acc_x", "actuator_force"]  # a facility without the sensors A, B, C
SOIL = {"horizontal_stiffness": 0.8, "vertical_stiffness": 1.15, "vertical_damping": 1.3, "stiffness_tilt": 0.3,
        "damping_tilt": -0.2}
NOISE, SEED = 0.01, 7
NOMINAL_MARGIN, BENIGN = 0.05, 0.85
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--no-first-run", "--disable-quic", "--disable-sync",
                  "--window-size=1200,900"]


def first_reach(facility, record, scale):
    """limit -> (the first time [s] its demand reaches REACHED x capacity or None, peak / capacity)."""
    result = twin.simulate(facility, record, drive="servo", scale=scale)
    histories = result.demand_histories()
    out = {}
    for c in result.limit_checks():
        hits = np.flatnonzero(histories[c.name] >= REACHED * c.capacity)
        out[c.name] = (float(result.t[hits[0]]) if hits.size else None, c.demand / c.capacity)
    return out


def largest(facility, record, scale):
    """The largest demand / capacity of a servo run (inf: the run failed, e.g. the piston at its end cap)."""
    try:
        return max(ratios(facility, record, scale).values())
    except RuntimeError:
        return math.inf


def scale_for(facility, record, target, low, high):
    """The scale (bisection, the bracket's lower end) at which the largest demand / capacity is ``target``."""
    for _ in range(12):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if largest(facility, record, middle) < target else (low, middle)
    return low


def cli(*args):
    return [sys.executable, "-m", "twin", *map(str, args)]


def dashboard_drawn(url, budget_ms=4000):
    """The dashboard's DOM after ``budget_ms`` of virtual time in headless Chromium: the number of
    drawn SVG paths/polylines with points."""
    profile = tempfile.mkdtemp(prefix="twin-rehearsal-chromium-")
    try:
        out = subprocess.run([str(CHROMIUM), *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
                              f"--virtual-time-budget={budget_ms}", "--dump-dom", url],
                             capture_output=True, text=True, timeout=60).stdout
    except subprocess.TimeoutExpired:
        return None
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    return len(re.findall(r'<(?:path|polyline)[^>]*(?:\sd="M[^"]{20,}|points="[^"]{20,})', out))


def session(folder, facility_file, record_file, scale, response, channels, *, faults, sigterm_at=None,
            browser=True):
    """One `twin live` session fed by `twin replay`; what the Bar looks at."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = folder / "live"
    live = subprocess.Popen(cli("live", "--facility", facility_file, "--record", record_file, "--scale", scale,
                                "--drive", "servo", "--listen", "127.0.0.1:0", "--http", "127.0.0.1:0", "--out", out,
                                "--idle-timeout", 10), stdout=subprocess.PIPE, stderr=open(folder / "live.log", "w"),
                            text=True, env=env)
    url = port = None
    while port is None:
        line = live.stdout.readline()
        if not line:
            raise RuntimeError(f"twin live ended: see {folder / 'live.log'}")
        if "dashboard at" in line:
            url = line.split("dashboard at", 1)[1].strip()
        if "listening on" in line:
            port = int(line.rsplit(":", 1)[1])
    load = [os.getloadavg()[0]]
    statuses, drawn = [], []
    done = threading.Event()

    def poll():
        while not done.wait(0.5):
            try:
                with urllib.request.urlopen(url.rstrip("/") + "/status", timeout=2) as r:
                    statuses.append((time.perf_counter(), json.loads(r.read())))
            except OSError:
                pass

    def look():
        time.sleep(6.0)
        drawn.append(dashboard_drawn(url))

    threads = [threading.Thread(target=poll, daemon=True)] + ([threading.Thread(target=look, daemon=True)]
                                                               if browser and CHROMIUM.exists() else [])
    for thread in threads:
        thread.start()
    started = time.perf_counter()
    replay = subprocess.Popen(cli("replay", response, "--to", f"127.0.0.1:{port}", "--channels", ",".join(channels),
                                  "--noise", NOISE, "--seed", SEED, "--faults", faults), env=env,
                              stdout=subprocess.DEVNULL, stderr=open(folder / "replay.log", "w"))
    if sigterm_at is not None:
        time.sleep(sigterm_at)
        live.send_signal(signal.SIGTERM)
    code = live.wait(timeout=600)
    wall = time.perf_counter() - started
    replay.kill() if sigterm_at is not None else replay.wait(timeout=60)
    done.set()
    for thread in threads:
        thread.join(timeout=90)
    load.append(os.getloadavg()[0])
    return {"code": code, "out": out, "statuses": statuses, "drawn": drawn, "load": load, "wall": wall}


def sent_rows(response, channels):
    """What `twin replay` sent (its reading, noise and digits): the sample lines' numbers."""
    measurements = twin.read_measurements(response, channels=channels).with_noise(NOISE, SEED)
    _, lines = sample_lines(measurements)
    return [line.strip() for _, line in lines]


def check(name, run, response, channels, truth_mass, reach, nominal_mass):
    out = run["out"]
    saved = json.loads((out / "session.json").read_text())
    counts, lag = saved["counts"], saved["lag"]
    received = (out / "received.csv").read_text().splitlines()[1:]
    sent = sent_rows(response, channels)
    equal = received == sent[:len(received)]
    events = [json.loads(x) for x in (out / "alarms.jsonl").read_text().splitlines()] \
        if (out / "alarms.jsonl").exists() else []
    raised = [e for e in events if e.get("event", "raised") == "raised"]
    mass = saved["parameters"].get("payload_mass")
    sigma = saved["standard_errors"].get("payload_mass")
    fields = {"t", "lag", "parameters", "standard_errors", "margins", "alarms", "counts"}
    with_fields = sum(fields <= set(s) for _, s in run["statuses"])
    lags = [s["lag"] for _, s in run["statuses"] if s.get("lag") is not None]
    print(f"--- {name}: exit {run['code']} ({saved['end_reason']}), wall {run['wall']:.1f} s, load average "
          f"{run['load'][0]:.1f} -> {run['load'][1]:.1f}")
    print(f"pace: lag median {lag['median'] * 1e3:.1f} ms, p99 {lag['p99'] * 1e3:.1f} ms, max {lag['max'] * 1e3:.1f} ms;"
          f" {counts['accepted']} accepted, {counts['estimated']} estimated, {counts['decimated']} decimated; "
          f"/status lag first/last half: {np.mean(lags[:len(lags) // 2]) * 1e3:.0f}/"
          f"{np.mean(lags[len(lags) // 2:]) * 1e3:.0f} ms" if lags else "")
    print(f"received.csv: {len(received)} rows of {len(sent)} sent, equal to the printed digits: {equal}")
    if mass is not None:
        print(f"estimate: payload_mass {mass:.1f} kg +- {sigma:.1f} = {mass / truth_mass:.4f} x truth "
              f"({truth_mass / nominal_mass:.3f} x nominal), soil {json.dumps({k: round(v, 3) for k, v in saved['parameters'].items() if k != 'payload_mass'})}")
    first = {}
    for e in raised:
        first.setdefault(e["limit"], e)
    print("alarms raised: " + (", ".join(f"{k} at {e['raised_at']:.2f} s (predicted {e['predicted_time']}, "
                                           f"basis {e.get('basis')})" for k, e in first.items()) or "none"))
    reached = {k: v for k, v in reach.items() if v[0] is not None}
    print("truth reaches: " + (", ".join(f"{k} at {v[0]:.3f} s" for k, v in sorted(reached.items(), key=lambda x: x[1][0]))
                               or f"nothing (largest {max(v[1] for v in reach.values()):.3f} of capacity)"))
    if reached:
        limit, (t_star, _) = min(reached.items(), key=lambda x: x[1][0])
        lead = f"{t_star - first[limit]['raised_at']:.2f} s" if limit in first else "no alarm on it"
        print(f"alarm lead on {limit}, the first the truth reaches: t* - raised_at = {lead} (bar >= 2)")
    print(f"faults: skipped {counts['skipped']}, pauses {counts['pauses']}, reconnections {counts['reconnections']}, "
          f"gaps {counts['gaps']}")
    print(f"view: {len(run['statuses'])} GET /status, {with_fields} with every field; dashboard paths drawn "
          f"{run['drawn']}; forecasts {saved['forecasts']}; files "
          f"{sorted(p.name for p in out.iterdir())}")
    timing = saved.get("forecast_timing") or {}
    if timing.get("age_max") is not None:
        print(f"forecasts: age median {timing['age_median']:.2f} s, largest {timing['age_max']:.2f} s of data, "
              f"{timing['late']} later than their {timing['interval']:g} s interval, {timing['replaced']} replaced")
    notes = [n for n in saved["notes"] if "forecast" in n or "behind" in n]
    if notes:
        print("notes:", notes)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", default="all", choices=("alarm", "benign", "sigterm", "all"))
    parser.add_argument("--record", default=None, help="a PEER .AT2 (default: the 5 Hz ramp)")
    parser.add_argument("--payload", type=float, default=1.3, help="the truth's payload / the nominal's")
    parser.add_argument("--no-browser", action="store_true")
    parser.add_argument("--facility", default="eucentre", help="a bundled facility's name or a facility file")
    parser.add_argument("--block", type=float, default=4000.0,
                        help="the nominal payload [kg], a 0.5 m high rigid block, for a facility without one")
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="twin-live-rehearsal-"))
    nominal = load_facility(args.facility)
    if nominal.payload is None or nominal.payload.mass == 0:
        nominal = nominal.with_specimen(twin.RigidBlock(mass=args.block, height=0.5))
    write_facility(nominal, folder / "nominal.toml")
    soil = nominal if nominal.foundation == "rigid" else soil_variant(nominal, SOIL)
    truth = with_payload_mass(soil, args.payload * nominal.payload.mass)
    write_facility(truth, folder / "truth.toml")
    channels = CHANNELS if {"A", "B", "C"} <= set(nominal.sensors) else TABLE_CHANNELS
    if args.record:
        from twin.records.processing import resample
        record = resample(twin.read_record(args.record), 0.005)
    else:
        record = ramp()
    twin.records.write_at2(record, folder / "record.AT2")
    record = twin.read_record(folder / "record.AT2")  # as twin live and twin simulate read it
    cases = ["alarm", "benign", "sigterm"] if args.case == "all" else [args.case]
    alarm_scale = scale_for(nominal, record, 1.0 - NOMINAL_MARGIN, 1.0, 30.0)
    print(f"{record.name}: {record.duration:.1f} s; nominal passes by 5 % at scale {alarm_scale:.4f} "
          f"(largest {largest(nominal, record, alarm_scale):.4f}); truth {folder / 'truth.toml'}")
    for case in cases:
        scale = alarm_scale if case != "benign" else scale_for(truth, record, BENIGN, 1.0, alarm_scale)
        reach = first_reach(truth, record, scale)
        run_dir = folder / case
        run_dir.mkdir()
        subprocess.run(cli("simulate", "--facility", folder / "truth.toml", "--record", folder / "record.AT2",
                           "--scale", repr(scale), "--drive", "servo", "--out", run_dir / "run", "--quiet"),
                       env=dict(os.environ, PYTHONPATH=str(ROOT)), stdout=subprocess.DEVNULL)  # exit 1: a limit fails
        response = run_dir / "run" / "response.csv"
        d = record.duration
        faults = f"malformed@{0.3 * d:.2f},pause@{0.4 * d:.2f}:2,drop@{0.55 * d:.2f}:1"
        run = session(run_dir, folder / "nominal.toml", folder / "record.AT2", repr(scale), response, channels,
                      faults=faults, sigterm_at=0.5 * d if case == "sigterm" else None, browser=not args.no_browser)
        check(f"{case} (scale {scale:.4f})", run, response, channels, truth.payload.mass, reach, nominal.payload.mass)


if __name__ == "__main__":
    main()
