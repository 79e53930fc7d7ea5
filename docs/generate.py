"""The figures the documentation quotes, computed through the public API.

    python docs/generate.py            rewrite docs/generated/figures.json

Each group below returns its figures as the text the pages print (``{{ fig.NAME }}`` in a page,
filled in by docs/hooks.py), so a figure is rounded once, here. tests/test_docs.py recomputes
every group and compares it with the file digit for digit: a change of the model that moves a
printed figure fails there until this script is rerun and the prose around it reread.

Not here: timings (bench/ measures them; the speed table is docs/generated/speed.md, written by
``python bench/readme.py``), and agreements at round-off or at a tolerance, which the tests of
each module bound (tests/test_kernel.py, test_linearize.py, test_modes.py, ...).
"""
from __future__ import annotations

import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "generated" / "figures.json"


def _f(value, decimals):
    return f"{value:.{decimals}f}"


class Runs:
    """The runs several groups share, each made once. ``compensation``: a callable returning
    `twin.compensate` of El Centro on EUCENTRE with the servo drive and the defaults, when the
    caller already holds that run (the tests' session fixture); else it is made here."""

    def __init__(self, compensation=None):
        import twin

        self.twin = twin
        self.eucentre = twin.Facility.eucentre()
        self.record = twin.el_centro()
        self._runs = {}
        self._compensation = compensation

    def run(self, drive):
        if drive not in self._runs:
            self._runs[drive] = self.twin.simulate(self.eucentre, self.record, drive=drive)
        return self._runs[drive]

    def rocking(self):
        if "rocking" not in self._runs:
            facility = self.twin.Facility.from_files(None, ROOT / "models" / "eucentre_rocking.toml")
            self._runs["rocking"] = self.twin.simulate(facility, self.record)
        return self._runs["rocking"]

    def compensation(self):
        if "compensation" not in self._runs:
            self._runs["compensation"] = (self._compensation() if self._compensation else
                                          self.twin.compensate(self.eucentre, self.record, drive="servo"))
        return self._runs["compensation"]


def simulate_output(runs):
    """`twin simulate`'s limit table (the default run) and the static equilibrium."""
    from twin.results import format_limit_table

    stroke = runs.run("stroke")
    q = runs.twin.static_equilibrium(runs.eucentre)
    return {"limit_table": format_limit_table(stroke.limit_checks()),
            "settlement_mm": _f(-1e3 * q[1], 2), "tilt_urad": _f(-1e6 * q[2], 0),
            "record_duration_s": _f(runs.record.duration, 1),
            "stroke_peak_mm": _f(1e3 * stroke.peaks()["Q4"].abs, 0),
            "force_drive_q4_mm": _f(1e3 * runs.run("force").peaks()["Q4"].abs, 1),
            "payload_t": _f(runs.eucentre.payload.mass / 1e3, 0)}


def soil(runs):
    """The default soil's layout and the table's offset."""
    from twin.analytic import design_model

    facility = runs.eucentre
    angles = np.round(np.degrees(facility.springs.angle))
    lumped = design_model.SoilImpedance.of_facility(facility)
    return {"soil_horizontal": str(int(np.sum(angles == 0))), "soil_vertical": str(int(np.sum(angles == 90))),
            "soil_depth_m": _f(abs(lumped.k13) / lumped.k11, 2),
            "table_height_m": _f(facility.table_offset[1], 1)}


def modes(runs):
    """`twin modes` for EUCENTRE (open loop and servo) and the oil column."""
    twin, facility = runs.twin, runs.eucentre
    found = twin.modes(facility)
    rows = ["| mode | f_n [Hz] | damping | energy share Q1/Q2/Q3/Q4 [%] |", "|---|---|---|---|"]
    rows += [f"| {m.name} | {m.frequency:.3f} | {100 * m.damping_ratio:.1f} % | "
             + "/".join(f"{100 * s:.0f}" for s in m.energy_share) + " |" for m in found]
    oil = next(m for m in found if m.name == "oil column")
    closed = {m.name: m for m in twin.modes(facility, drive="servo")}
    f = np.geomspace(1.0, 10.0, 200)
    servo = twin.frequency_response(facility, f, drive="servo", output="table_acceleration").magnitude[:, 0]
    stroke = twin.frequency_response(facility, f, drive="stroke", output="table_acceleration").magnitude[:, 0]
    return {"modes_table": "\n".join(rows), "oil_hz": _f(oil.frequency, 1), "oil_hz_3": _f(oil.frequency, 2),
            "oil_damping_pct": _f(100 * oil.damping_ratio, 1),
            "oil_uncoupled_hz": _f(math.sqrt(facility.oil_column_stiffness / facility.table_mass) / (2 * math.pi), 1),
            "servo_oil_hz": _f(closed["oil column"].frequency, 2),
            "servo_oil_damping_pct": _f(100 * closed["oil column"].damping_ratio, 1),
            "servo_valve_hz": _f(closed["valve"].frequency, 1),
            "servo_frf_range": f"{servo.min():.2f}–{servo.max():.2f}",
            "stroke_frf_range": f"{stroke.min():.2f}–{stroke.max():.2f}"}


def planning(runs):
    """`twin check` on the default run: the largest admissible scale."""
    planned = runs.twin.plan(runs.eucentre, runs.record)
    return {"max_scale": _f(planned.max_scale, 2), "max_scale_governing": planned.governing}


def tracking(runs):
    """Table tracking of the open-loop drives and the servo; Section 4's peaks."""
    from twin import tracking as paper_tracking

    twin = runs.twin
    stroke, force, servo = (twin.table_tracking(runs.run(d)) for d in ("stroke", "force", "servo"))
    gains = twin.default_tuning(runs.eucentre)
    plain = runs.eucentre.modified(servo=runs.eucentre.servo.with_gains(replace(gains, jerk_feedforward=0.0)),
                                   note="no jerk feed-forward")
    without = twin.table_tracking(twin.simulate(plain, runs.record, drive="servo"))
    rocking = runs.rocking()
    rows = [row for number in (3, 4) for row in paper_tracking.paper_table(number, rocking).rows]
    horizontal = [100 * abs(row[-1] - 1) for row in rows if row[0] == "Horizontal"]
    vertical = [row[-1] for row in rows if row[0] == "Vertical"]
    peak = {p: np.abs(rocking.sensors[p].acceleration[:, 1]).max() for p in "AB"}
    return {"stroke_peak_ratio": _f(stroke.peak_ratio, 3), "stroke_nrmse": _f(stroke.nrmse, 3),
            "stroke_psa_short": _f(stroke.band_ratios[0][2], 2), "stroke_psa_long": _f(stroke.band_ratios[-1][2], 2),
            "force_psa_long": _f(force.band_ratios[-1][2], 3),
            "servo_peak_ratio": _f(servo.peak_ratio, 3), "servo_nrmse": _f(servo.nrmse, 3),
            "nojerk_peak_ratio": _f(without.peak_ratio, 3), "nojerk_nrmse": _f(without.nrmse, 3),
            "section4_horizontal": f"{min(horizontal):.0f}–{max(horizontal):.0f}",
            "section4_vertical": f"{min(vertical):.1f}–{max(vertical):.1f}",
            "section4_ab_horizontal": _f(paper_tracking.paper_table(2, rocking).rows[0][-2], 2),
            "section4_ab_vertical": _f(peak["A"] / peak["B"], 2)}


def servo_numbers(runs):
    """The servo's derived numbers and the saturated tapered sine of notebooks/06."""
    twin, servo = runs.twin, runs.eucentre.servo
    dt, w = 0.002, 1.5 * servo.no_load_velocity / 0.3
    t = np.arange(0.0, 14.0, dt)
    ramp = np.clip(np.minimum(t / 3.0, (t[-1] - t) / 3.0), 0.0, 1.0)
    stroke = 0.3 * ramp ** 2 * (3 - 2 * ramp) * np.sin(w * t)
    sine = twin.Record(dt=dt, acc=np.gradient(np.gradient(stroke, dt), dt), name="tapered sine")
    achieved = np.abs(twin.simulate(runs.eucentre, sine, drive="servo", baseline=None).qd[:, 3]).max()
    return {"servo_oil_stiffness": f"{servo.oil_column_stiffness:.2e}".replace("e+0", "e"),
            "servo_oil_ratio": _f(servo.oil_column_stiffness / runs.eucentre.oil_column_stiffness, 2),
            "no_load_velocity": _f(servo.no_load_velocity, 3), "max_force_mn": _f(servo.max_force / 1e6, 3),
            "saturated_rate": _f(achieved, 3), "saturated_share": _f(achieved / servo.no_load_velocity, 2)}


def design(runs):
    """The design model (Eqs. (47)-(48)) under the table's load of the default run."""
    from twin.analytic import design_model

    facility = runs.eucentre
    excitation = design_model.design_excitation(runs.run("stroke"))
    args = dict(mass=facility.reaction_mass_mass, inertia=facility.reaction_mass_inertia)
    average = design_model.TABLE_1["average"]
    loads = (excitation.t, excitation.force, excitation.moment)
    peak = np.abs(design_model.solve_time_domain(*loads, soil=average, **args).q).max(axis=0)
    constant = np.abs(design_model.solve_frequency_domain(*loads, impedance=average, **args).q).max(axis=0)
    ratio = np.abs(design_model.solve_frequency_domain(*loads, **args).q).max(axis=0) / peak
    spectrum = np.abs(np.fft.rfft(excitation.force)) ** 2
    frequencies = np.fft.rfftfreq(excitation.t.size, excitation.t[1] - excitation.t[0])
    centroid = (frequencies * spectrum).sum() / spectrum.sum()
    damping = design_model.table_1_impedance([centroid])[1][0, 0, 0]
    return {"design_force_kn": _f(np.abs(excitation.force).max() / 1e3, 1),
            "design_moment_knm": _f(np.abs(excitation.moment).max() / 1e3, 0),
            "design_constant_pct": _f(100 * np.abs(constant / peak - 1).max(), 0),
            "design_fft_q1": _f(ratio[0], 2), "design_fft_q3": _f(ratio[1], 2),
            "design_centroid_hz": _f(centroid, 1), "design_c11_ratio": _f(damping / average.c11, 1)}


def compensation(runs):
    """`twin.compensate` on El Centro with the servo drive (the defaults)."""
    comp = runs.compensation()
    return {"compensation_history": " → ".join(f"{e:.4f}" for e in comp.history),
            "compensation_peak_ratio": _f(comp.peak_ratios[-1], 4)}


def second_table(runs):
    """The second bundled facility, the LNEC ST1D (docs/guides/second_table.md): its servo loop's
    modes and its table displacement per reference stroke, bare and with its two-storey frame."""
    from twin.facility import bundled_model
    from twin.specimens import read_specimen

    twin = runs.twin
    bare = twin.Facility.bundled("lnec_st1d")
    frame = read_specimen(bundled_model("specimens/lnec_two_storey.toml"))
    loaded = bare.with_specimen(frame)
    figures = {}
    for key, facility in (("bare", bare), ("frame", loaded)):
        found = [m for m in twin.modes(facility, drive="servo") if m.frequency > 0 and m.name != "controller"]
        rows = ["| mode | f_n [Hz] | damping |", "|---|---|---|"]
        rows += [f"| {m.name} | {m.frequency:.2f} | {100 * m.damping_ratio:.1f} % |" for m in found]
        figures[f"st1d_modes_{key}"] = "\n".join(rows)
        named = {m.name: m for m in found}
        figures[f"st1d_oil_hz_{key}"] = _f(named["oil column"].frequency, 2)
        figures[f"st1d_oil_damping_pct_{key}"] = _f(100 * named["oil column"].damping_ratio, 1)
    servo = bare.servo
    figures["st1d_oil_open_hz"] = _f(math.sqrt(servo.oil_column_stiffness / bare.table_mass) / (2 * math.pi), 1)
    payload = bare.table_mass + sum(frame.masses)
    figures["st1d_rigid_payload_oil_hz"] = _f(math.sqrt(servo.oil_column_stiffness / payload) / (2 * math.pi), 1)
    figures["st1d_loop_rad_s"] = _f(servo.gains.displacement * servo.flow_gain / servo.piston_area, 1)
    figures["st1d_valve_corner_hz"] = _f(1.0 / (2 * math.pi * servo.valve_time_constant), 2)

    def stroke_per_stroke(facility, f):
        s = 2j * math.pi * np.asarray(f)
        return twin.frequency_response(facility, f, drive="servo", output="stroke").of("stroke") * s * s

    f = [0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 7.0, 10.0, 15.0, 20.0, 25.0, 30.0]
    h_bare, h_frame = stroke_per_stroke(bare, f), stroke_per_stroke(loaded, f)
    rows = ["| f [Hz] | bare: gain Q4/r | phase [deg] | with the frame: gain Q4/r | phase [deg] |",
            "|---|---|---|---|---|"]
    rows += [f"| {x:g} | {abs(a):.3f} | {np.degrees(np.angle(a)):.1f} | {abs(b):.3f} | {np.degrees(np.angle(b)):.1f} |"
             for x, a, b in zip(f, h_bare, h_frame)]
    figures["st1d_frf_table"] = "\n".join(rows)
    dense = np.geomspace(0.5, 30.0, 3000)
    bare_dense, frame_dense = np.abs(stroke_per_stroke(bare, dense)), np.abs(stroke_per_stroke(loaded, dense))
    figures["st1d_bandwidth_hz"] = _f(dense[np.argmax(bare_dense < 1 / math.sqrt(2))], 2)
    phase = np.degrees(np.unwrap(np.angle(stroke_per_stroke(bare, dense))))
    figures["st1d_phase90_hz"] = _f(dense[np.argmax(phase < -90.0)], 2)
    inner = np.arange(1, dense.size - 1)
    dips = inner[(frame_dense[inner] < frame_dense[inner - 1]) & (frame_dense[inner] < frame_dense[inner + 1])]
    first, second = dips[0], dips[1]
    figures["st1d_notch_1_hz"], figures["st1d_notch_1"] = _f(dense[first], 2), _f(frame_dense[first], 2)
    figures["st1d_notch_2_hz"], figures["st1d_notch_2"] = _f(dense[second], 2), _f(frame_dense[second], 2)
    peak = np.argmax(frame_dense[:first])
    figures["st1d_frame_peak_hz"], figures["st1d_frame_peak"] = _f(dense[peak], 2), _f(frame_dense[peak], 2)
    return figures


GROUPS = (simulate_output, soil, modes, planning, tracking, servo_numbers, design, compensation,
          second_table)


def compute(groups=GROUPS, runs=None) -> dict:
    """Every figure of `groups`, by name, as printed."""
    runs = runs or Runs()
    figures = {}
    for group in groups:
        figures.update(group(runs))
    return figures


def main() -> int:
    FIGURES.parent.mkdir(parents=True, exist_ok=True)
    FIGURES.write_text(json.dumps(compute(), indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    print(f"wrote {FIGURES}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
