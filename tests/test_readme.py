"""The figures README.md quotes, read back from its text and recomputed through the public API.

Each figure is compared at the precision the README prints it (4.58 must round to 4.58), so a
change of the model or of the text that moves a figure fails here; so does a rewording that
loses a figure (the patterns quote the sentences). The runs are shared by module fixtures.

Left out, and why:
- timings (the speed table, the engines table, the sweep's wall time, the FFT's 3-10 ms, the RK's
  1 s, the soil's times for 4 to 400 springs): they depend on the machine and its load.
  `python bench/readme.py --check` reruns the speed table; here only its text is checked (it
  is one self-consistent measurement in the format bench/readme.py writes). The engines table
  needs MuJoCo and Drake (`bench/engines.py`);
- agreements at round-off or at a tolerance (rigid_body against Pinocchio 4e-12, the rotating
  rod's 1e-11, manufactured solutions down to 1e-12, kernels 5e-14 to 9e-13, linearisation
  2e-9, free decays 3e-6, Eq. (47) 1e-10, the single-frequency 1e-6, MuJoCo's 5.8e-7, the
  calibration's 0.7 sigma): platform-dependent measurements that tests/test_analytic.py,
  test_kernel.py, test_linearize.py, test_modes.py, test_design_model.py and
  test_calibration.py bound;
- numbers that are inputs, not results: g = 9.80665 m/s^2, the baseline's degree 6, the
  non-uniform soil's weights 1 + 0.5 x/11 m, the limits and capacities of models/eucentre.toml,
  the period bands, the viewer's 1000x, the 0.01 s of the record's samples.
"""
import math
from dataclasses import replace
import re
from pathlib import Path

import numpy as np
import pytest

import twin
from twin import tracking
from twin.analytic import TwoBodyParameters, design_model, integrate, paper, rigid_body, rk4, twin_inverse_dynamics
from twin.cli import main
from twin.dynamics import Dynamics
from twin.sensors import point_kinematics
from twin.simulation import DEFAULT_ATOL_SCALE

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
PROSE = " ".join(README.split())  # line breaks of the source do not matter


def quoted(pattern):
    """The groups of `pattern` in the README's prose (whitespace collapsed)."""
    match = re.search(pattern, PROSE)
    assert match, f"README.md no longer says {pattern!r}: update the test with the text"
    return match.groups()


def assert_printed(value, printed, what):
    """`value` rounds to `printed` (the README's text of it) at the README's precision."""
    decimals = len(printed.partition(".")[2])
    assert f"{value:.{decimals}f}" == printed, f"README.md: {what} {printed}, recomputed {value!r}"


def assert_range(values, low, high, what):
    """The smallest and largest of `values` round to the README's range `low`-`high`."""
    assert_printed(min(values), low, f"{what}, low end")
    assert_printed(max(values), high, f"{what}, high end")


@pytest.fixture(scope="module")
def record():
    return twin.el_centro()


@pytest.fixture(scope="module")
def stroke_run(eucentre, record):
    return twin.simulate(eucentre, record, drive="stroke")


@pytest.fixture(scope="module")
def force_run(eucentre, record):
    return twin.simulate(eucentre, record, drive="force")


@pytest.fixture(scope="module")
def rocking_run(record):
    return twin.simulate(twin.Facility.from_files(None, ROOT / "models" / "eucentre_rocking.toml"), record)


def test_simulate_prints_the_readme_limit_table(tmp_path, capsys):
    block = re.search(r"prints the peak table and the limit checks:\n\n```\n(.*?)\n```", README, re.DOTALL)
    assert block, "README.md: the example output of `twin simulate` is gone"
    assert main(["simulate", "--quiet", "--out", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("limit "))
    assert "\n".join(lines[start:start + 6]) == block.group(1)


def test_static_equilibrium(eucentre):
    settlement, tilt = quoted(r"EUCENTRE: ([\d.]+) mm settlement, (\d+) µrad tilt towards the table")
    q = twin.static_equilibrium(eucentre)
    assert_printed(-1e3 * q[1], settlement, "settlement [mm]")
    assert_printed(-1e6 * q[2], tilt, "tilt [µrad]")
    # Q3 < 0 is clockwise: the side of the table (x > 0 in the reaction mass's frame) goes down
    assert q[2] < 0 < eucentre.table_offset[0]
    (rounded,) = quoted(r"because the ([\d.]+) mm static settlement enters")
    assert_printed(-1e3 * q[1], rounded, "settlement [mm]")


def test_soil_layout(eucentre):
    horizontal, vertical = quoted(r"a uniform distribution of (\d+) horizontal and (\d+) vertical springs "
                                  r"and dashpots")
    for elements in (eucentre.springs, eucentre.dashpots):
        angles = np.round(np.degrees(elements.angle))
        assert (str(np.sum(angles == 0)), str(np.sum(angles == 90))) == (horizontal, vertical)
    (depth,) = quoted(r"\|k13\|/k11 = ([\d.]+) m below the centre of gravity")
    lumped = design_model.SoilImpedance.of_facility(eucentre)
    assert_printed(abs(lumped.k13) / lumped.k11, depth, "|k13|/k11 [m]")
    heights = eucentre.springs.position[np.round(np.degrees(eucentre.springs.angle)) == 0, 1]
    assert_printed(-heights.max(), depth, "depth of the horizontal springs [m]")
    assert np.ptp(heights) == 0
    (height,) = quoted(r"because the twin's table sits ([\d.]+) m above the reaction mass's centre of gravity")
    assert_printed(eucentre.table_offset[1], height, "table above the centre of gravity [m]")


def test_modes_table(eucentre):
    rows = re.findall(r"^\| (\w[\w ]*?) +\| ([\d.]+) +\| ([\d.]+) % +\| ([\d/]+) +\|$", README, re.MULTILINE)
    found = twin.modes(eucentre)
    assert [row[0] for row in rows] == [m.name for m in found]  # sorted by frequency
    for (name, frequency, damping, shares), mode in zip(rows, found):
        assert_printed(mode.frequency, frequency, f"{name} f_n [Hz]")
        assert_printed(100 * mode.damping_ratio, damping, f"{name} damping [%]")
        assert "/".join(f"{100 * s:.0f}" for s in mode.energy_share) == shares, name


def test_oil_column_figures(eucentre, record):
    oil = next(m for m in twin.modes(eucentre) if m.name == "oil column")
    coupled, uncoupled = quoted(r"below the oil-column mode \(([\d.]+) Hz, `twin modes`; ([\d.]+) Hz uncoupled, "
                                r"√\(k4/m_II\)\)")
    assert_printed(oil.frequency, coupled, "oil-column mode [Hz]")
    assert_printed(math.sqrt(eucentre.oil_column_stiffness / eucentre.table_mass) / (2 * math.pi), uncoupled,
                   "uncoupled oil column [Hz]")
    (again,) = quoted(r"Without a controller, the ([\d.]+) Hz oil-column mode")
    assert_printed(oil.frequency, again, "oil-column mode [Hz]")
    mode, lowered, dt = quoted(r"at the ([\d.]+) Hz oil-column mode the acceleration is lowered by "
                               r"\(ω dt\)²/12, ([\d.]+) % at dt = ([\d.]+) s")
    assert_printed(oil.frequency, mode, "oil-column mode [Hz]")
    assert_printed(record.dt, dt, "record sample interval [s]")
    assert_printed(100 * (2 * math.pi * oil.frequency * record.dt) ** 2 / 12, lowered, "first-order hold [%]")


def test_force_drive_holds_the_table_on_the_oil_column(force_run, stroke_run):
    # The 87 mm is the stroke drive's peak stroke (the limit table's 0.086565 m)
    held, stroke = quoted(r"Q4 ≈ F/k4 \(([\d.]+) mm on El Centro, where the stroke drive strokes (\d+) mm\)")
    assert_printed(1e3 * force_run.peaks()["Q4"].abs, held, "force drive's peak Q4 [mm]")
    assert_printed(1e3 * stroke_run.peaks()["Q4"].abs, stroke, "stroke drive's peak Q4 [mm]")


def test_largest_admissible_scale(eucentre, record):
    payload, scale, governing = quoted(r"El Centro with the (\d+) t payload: ([\d.]+), governed by (\w+)\)")
    assert_printed(eucentre.specimen.mass / 1e3, payload, "the facility's own payload [t]")
    planned = twin.plan(eucentre, record)  # `twin check`: the facility's own specimen
    assert_printed(planned.max_scale, scale, "largest admissible scale")
    assert planned.governing == governing


def test_table_tracking(stroke_run, force_run):
    peak, nrmse, short = quoted(r"stroke drive on El Centro ([\d.]+) / ([\d.]+) / ([\d.]+) \(0\.02–0\.1 s\)")
    stroke = twin.table_tracking(stroke_run)
    assert [band[:2] for band in stroke.band_ratios[::3]] == [(0.02, 0.1), (1.0, 4.0)]
    assert_printed(stroke.peak_ratio, peak, "stroke drive's peak ratio")
    assert_printed(stroke.nrmse, nrmse, "stroke drive's normalised RMS error")
    assert_printed(stroke.band_ratios[0][2], short, "stroke drive's PSA ratio at 0.02-0.1 s")
    (force_long,) = quoted(r"the force drive loses the long periods \(([\d.]+) at 1–4 s")
    assert_printed(twin.table_tracking(force_run).band_ratios[-1][2], force_long, "force drive's PSA ratio at 1-4 s")


def test_table_tracking_long_periods(stroke_run):
    (long,) = quoted(r"\(0\.02–0\.1 s\) … ([\d.]+) \(1–4 s\)")
    assert_printed(twin.table_tracking(stroke_run).band_ratios[-1][2], long, "stroke drive's PSA ratio at 1-4 s")


def test_section_4_peaks(stroke_run, rocking_run):
    # notebooks/03: Table 2 from the uniform soil, Tables 3 and 4 from the non-uniform one
    close_low, close_high, large_low, large_high = quoted(
        r"Horizontal peaks at B come within (\d+)–(\d+) % of the measured ones; vertical ones are "
        r"([\d.]+)–([\d.]+) times too large")
    rows = [row for number in (3, 4) for row in tracking.paper_table(number, rocking_run).rows]
    horizontal = [100 * abs(row[-1] - 1) for row in rows if row[0] == "Horizontal"]
    vertical = [row[-1] for row in rows if row[0] == "Vertical"]
    assert_range(horizontal, close_low, close_high, "horizontal peaks at B against the measured [%]")
    assert_range(vertical, large_low, large_high, "vertical peaks at B over the measured")
    (horizontal_ab,) = quoted(r"Horizontal A/B is ([\d.]+) for any soil")
    for run in (stroke_run, rocking_run):
        for row in tracking.paper_table(2, run).rows[:2]:
            assert_printed(row[-2], horizontal_ab, f"horizontal A/B, {run.facility.name}")
    (vertical_ab,) = quoted(r"brings the vertical A/B to ([\d.]+),")
    peak = {p: np.abs(rocking_run.sensors[p].acceleration[:, 1]).max() for p in "AB"}
    assert_printed(peak["A"] / peak["B"], vertical_ab, "vertical A/B, non-uniform soil")


def test_design_model(eucentre, stroke_run):
    force_kn, moment_knm = quoted(r"scaled to the paper's ([\d.]+) kN and (\d+) kN m")
    excitation = design_model.design_excitation(stroke_run)
    assert_printed(np.abs(excitation.force).max() / 1e3, force_kn, "design force [kN]")
    assert_printed(np.abs(excitation.moment).max() / 1e3, moment_knm, "design moment [kN m]")
    args = dict(mass=eucentre.reaction_mass_mass, inertia=eucentre.reaction_mass_inertia)
    average = design_model.TABLE_1["average"]
    loads = (excitation.t, excitation.force, excitation.moment)
    rk = design_model.solve_time_domain(*loads, soil=average, **args)
    fft_constant = design_model.solve_frequency_domain(*loads, impedance=average, **args)
    fft = design_model.solve_frequency_domain(*loads, **args)
    peak = np.abs(rk.q).max(axis=0)
    (agree,) = quoted(r"With the same constant impedances the two solvers agree to (\d+) %")
    assert_printed(100 * np.abs(np.abs(fft_constant.q).max(axis=0) / peak - 1).max(), agree,
                   "constant impedances, FFT against RK [%]")
    q1, q3 = quoted(r"the FFT response is ([\d.]+) \(Q1\) and ([\d.]+) \(Q3\) of the RK one")
    ratio = np.abs(fft.q).max(axis=0) / peak
    assert_printed(ratio[0], q1, "FFT / RK, Q1")
    assert_printed(ratio[1], q3, "FFT / RK, Q3")
    centroid_text, times = quoted(r"the interpolated damping at the loads' ([\d.]+) Hz centroid is ([\d.]+) times "
                                  r"the average c11")
    spectrum = np.abs(np.fft.rfft(excitation.force)) ** 2
    frequencies = np.fft.rfftfreq(excitation.t.size, excitation.t[1] - excitation.t[0])
    centroid = (frequencies * spectrum).sum() / spectrum.sum()
    assert_printed(centroid, centroid_text, "energy centroid of the force [Hz]")
    damping = design_model.table_1_impedance([centroid])[1][0, 0, 0]
    assert_printed(damping / average.c11, times, "c11 at the centroid / average c11")


def centred_table(facility):
    """`facility` with the table's centre of gravity at the reaction mass's (the paper's Eq. (8))."""
    def rows(elements):
        return np.column_stack([elements.position, elements.angle, elements.coefficient])

    return twin.Facility.from_parameters(
        facility.reaction_mass_mass, facility.reaction_mass_inertia, facility.table_mass, facility.table_inertia,
        (0.0, 0.0), rows(facility.springs), rows(facility.dashpots), facility.oil_column_stiffness,
        facility.oil_column_damping, facility.gravity,
        sensors={name: s.position for name, s in facility.sensors.items()}, name="table centred")


def eq16_departures(facility, t, q0, qd0, command, *, rtol, atol, origin):
    """Peak |paper - rigid_body| / peak response: per Q (4,) and per sensor acceleration {name: (2,)}."""
    params = TwoBodyParameters.from_facility(facility)
    models = (lambda time, q, qd: rigid_body.accelerations(params, q, qd, command(time)),
              lambda time, q, qd: paper.accelerations(params, q, qd, np.array([0.0, 0.0, 0.0, command(time)])))
    (q_r, qd_r, qdd_r), (q_p, qd_p, qdd_p) = (integrate(acc, t, q0, qd0, rtol=rtol, atol=atol)
                                              for acc in models)
    coordinates = np.abs(q_p - q_r).max(axis=0) / np.abs(q_r - origin).max(axis=0)
    sensors = {}
    for name, sensor in facility.sensors.items():
        reference = point_kinematics(q_r, qd_r, qdd_r, sensor.position)[2]
        other = point_kinematics(q_p, qd_p, qdd_p, sensor.position)[2]
        sensors[name] = np.abs(other - reference).max(axis=0) / np.abs(reference).max(axis=0)
    return coordinates, sensors


def test_eq16_on_eucentre(eucentre, record):
    # notebooks/01: the table centred, El Centro through the stroke drive, rtol 1e-7
    rotation, vertical = quoted(r"the paper's Eq. \(16\) changes the peak rotation by ([\d.]+) % and the "
                                r"vertical sensor accelerations by up to (\d+) %")
    centred = centred_table(eucentre)
    drive = twin.make_drive(centred, record, "stroke")
    q_eq = twin.static_equilibrium(centred)
    coordinates, sensors = eq16_departures(centred, record.t, q_eq, np.zeros(4),
                                           lambda time: float(drive.command_at(time)),
                                           rtol=1e-7, atol=1e-7 * DEFAULT_ATOL_SCALE, origin=q_eq)
    assert_printed(100 * coordinates[2], rotation, "Eq. (16)'s change of the peak Q3 [%]")
    assert_printed(100 * max(s[1] for s in sensors.values()), vertical,
                   "Eq. (16)'s largest change of a vertical sensor acceleration [%]")


def test_eq16_at_large_rotation():
    # notebooks/01: a soft facility in free vibration from Q3(0) = 0.8 rad, no gravity
    low, high = quoted(r"with rotations of order 1 rad the difference reaches (\d+)–(\d+) % of the response")
    springs = [(x, -0.5, 0.0, 5e3) for x in (-1, 1)] + [(x, -0.5, np.pi / 2, 5e3) for x in (-1.5, 1.5)]
    dashpots = [(x, y, angle, 100.0) for x, y, angle, _ in springs]
    soft = twin.Facility.from_parameters(1000.0, 1000.0, 250.0, 50.0, (0.0, 0.0), springs, dashpots, 2e4, 200.0,
                                         0.0, sensors={"A": (1.5, 0.5), "B": (-1.5, 0.5)}, name="soft")
    coordinates, sensors = eq16_departures(soft, np.linspace(0.0, 10.0, 1001), np.array([0.1, 0.05, 0.8, 0.3]),
                                           np.array([0.0, 0.0, 0.5, 0.0]), lambda time: 0.0,
                                           rtol=1e-10, atol=1e-10, origin=np.zeros(4))
    assert_range(100 * np.concatenate([coordinates, *sensors.values()]), low, high,
                 "Eq. (16)'s departure at large rotation [%]")


def test_rk4_order(eucentre):
    # notebooks/01: the manufactured solution Eq. (45) imposed on the twin, fixed-step RK4
    (slope_text,) = quoted(r"RK4's fourth order \(slope ([\d.]+)\)")
    amplitudes, omega = np.array([2e-3, 1e-3, 0.2, 0.25]), 2 * np.pi
    dynamics = Dynamics(eucentre)

    def rhs(time, y):
        imposed = [v[0] for v in paper.imposed_motion(time, amplitudes, omega)]
        loads = twin_inverse_dynamics(eucentre, *imposed)
        return np.r_[y[4:], dynamics.accelerations(list(y[:4]), list(y[4:]), 0.0, list(loads))]

    steps, errors = [], []
    for n in (100, 200, 400, 800, 1600):
        t = np.linspace(0.0, 1.0, n + 1)
        y = rk4(rhs, t, np.r_[amplitudes, np.zeros(4)])
        steps.append(t[1])
        errors.append((np.abs(y[:, :4] - paper.imposed_motion(t, amplitudes, omega)[0]) / amplitudes).max())
    assert_printed(np.polyfit(np.log(steps), np.log(errors), 1)[0], slope_text, "RK4's log-log slope")


def test_html_export(eucentre, stroke_run, tmp_path):
    from twin.viz import frame_indices  # meshcat: only here

    short, whole = quoted(r"([\d.]+) MB for 15 s of El Centro, ([\d.]+) MB for the whole record")
    fps, frames = quoted(r"frames decimated to at most (\d+) per second and (\d+) in all")
    first = twin.simulate(eucentre, twin.el_centro(), t_end=15.0)
    for run, size, label in ((first, short, "15 s"), (stroke_run, whole, "whole record")):
        path = run.to_html(tmp_path / "run.html")
        assert_printed(path.stat().st_size / 1e6, size, f"animation of the {label} [MB]")
    assert frame_indices(first.t).size == 15 * int(fps) + 1
    assert frame_indices(stroke_run.t).size == int(frames)


def test_engines_record_length(record):
    (duration,) = quoted(r"on the whole El Centro record \(([\d.]+) s, stroke drive")
    assert_printed(record.duration, duration, "El Centro's duration [s]")


def speed_table_tool(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "bench"))
    import readme

    return readme


def test_speed_table_is_one_measurement_in_bench_readme_format(monkeypatch):
    # bench/readme.py reads the table and writes it back unchanged; each row's derived columns
    # follow from its wall time (within that figure's rounding to 1 ms) and evaluations
    readme = speed_table_tool(monkeypatch)
    cells = readme.parse_table(README)
    assert readme.rewrite(README, cells) == README
    (t_end,) = quoted(r"`python bench/realtime.py` \(one core, (\d+) s of El Centro")
    walls = {}
    for drive, kernel, wall, real_time, evaluations, per_evaluation, speedup in cells:
        wall = float(wall.removesuffix(" s"))
        low, high = wall - 5e-4, wall + 5e-4
        count = int(evaluations.replace(" ", ""))
        assert float(t_end) / high - 0.5 <= float(real_time.removesuffix("×")) <= float(t_end) / low + 0.5
        digits = len(per_evaluation.partition(".")[2])
        assert 1e6 * low / count - 0.5 * 10 ** -digits <= float(per_evaluation) \
            <= 1e6 * high / count + 0.5 * 10 ** -digits
        walls[drive, kernel] = (low, high)
        if kernel == "compiled":
            (p_low, p_high), value = walls[drive, "python"], float(speedup.removesuffix("×"))
            assert p_low / high - 0.05 <= value <= p_high / low + 0.05


def test_bench_readme_reports_drift(monkeypatch):
    readme = speed_table_tool(monkeypatch)
    cells = readme.parse_table(README)
    row = {tuple(r[:2]): r for r in cells}
    factor = float(row["force", "python"][3].rstrip("×"))
    evaluations = row["stroke", "compiled"][4]
    slow = f"{factor / 2.05:.0f}×"  # just over 2x slower than the README says
    slower = [(*r[:3], slow, *r[4:]) if r[:2] == ("force", "python") else r for r in cells]
    recounted = [(*r[:4], "1", *r[5:]) if r[:2] == ("stroke", "compiled") else r for r in cells]
    assert readme.drift(cells, cells, 2.0) == []
    assert readme.drift(cells, slower, 2.0) == [
        f"force / python: real-time factor {factor:.0f}× in the README, measured {slow} (more than 2x apart)"]
    assert readme.drift(cells, slower, 2.1) == []
    assert readme.drift(cells, recounted, 2.0) == [
        f"stroke / compiled: rhs evaluations {evaluations} in the README, measured 1"]
    with pytest.raises(ValueError, match="no speed table between the markers"):
        readme.parse_table(README.replace(readme.END, ""))


# --------------------------------------------------------------------------- the servo drive

@pytest.fixture(scope="module")
def servo_run(eucentre, record):
    return twin.simulate(eucentre, record, drive="servo")


def test_servo_actuator_figures(eucentre):
    servo = eucentre.servo
    k_oil, ratio = quoted(r"`4 β A² / V_t` at mid-stroke is ([\d.e]+) N/m for EUCENTRE's `\[servo\]` .*?, ([\d.]+) of the "
                          r"open-loop drives' k4")
    assert f"{servo.oil_column_stiffness:.2e}".replace("e+0", "e") == k_oil
    assert_printed(servo.oil_column_stiffness / eucentre.oil_column_stiffness, ratio, "oil column over k4")
    velocity, force = quoted(r"`no_load_velocity` \(([\d.]+) m/s: .*?`max_force` \(([\d.]+) MN\)")
    assert_printed(servo.no_load_velocity, velocity, "no-load velocity [m/s]")
    assert_printed(servo.max_force / 1e6, force, "stall force [MN]")


def test_servo_modes_and_frequency_response(eucentre):
    open_f, open_z, closed_f, closed_z, valve = quoted(
        r"the oil column moves from ([\d.]+) Hz at ([\d.]+) % \(stroke drive\) to ([\d.]+) Hz at ([\d.]+) % \(two "
        r"real poles\); the valve pair sits at ([\d.]+) Hz")
    stroke = next(m for m in twin.modes(eucentre, drive="stroke") if m.name == "oil column")
    closed = {m.name: m for m in twin.modes(eucentre, drive="servo")}
    assert_printed(stroke.frequency, open_f, "open-loop oil column [Hz]")
    assert_printed(100 * stroke.damping_ratio, open_z, "open-loop oil column damping [%]")
    assert_printed(closed["oil column"].frequency, closed_f, "closed-loop oil column [Hz]")
    assert_printed(100 * closed["oil column"].damping_ratio, closed_z, "closed-loop oil column damping [%]")
    assert_printed(closed["valve"].frequency, valve, "valve pair [Hz]")
    low, high, stroke_low, stroke_high = quoted(r"in 1–10 Hz its magnitude stays within ([\d.]+)–([\d.]+) \(the stroke "
                                                r"drive's ([\d.]+)–([\d.]+)\)")
    f = np.geomspace(1.0, 10.0, 200)
    servo = np.abs(twin.frequency_response(eucentre, f, drive="servo", output="table_acceleration"))
    open_loop = np.abs(twin.frequency_response(eucentre, f, drive="stroke", output="table_acceleration"))
    assert_range(servo, low, high, "servo |H| over 1-10 Hz")
    assert_range(open_loop, stroke_low, stroke_high, "stroke drive |H| over 1-10 Hz")


def test_servo_tracking(eucentre, record, stroke_run, servo_run):
    row = quoted(r"\| El Centro 1940 \(bundled\) +\| ([\d.]+) / ([\d.]+) +\| ([\d.]+) / ([\d.]+) +\|")
    stroke, servo = twin.table_tracking(stroke_run), twin.table_tracking(servo_run)
    for value, printed in zip((stroke.peak_ratio, stroke.nrmse, servo.peak_ratio, servo.nrmse), row):
        assert_printed(value, printed, "El Centro tracking, stroke drive and servo")
    peak, nrmse, peak_with, nrmse_with = quoted(r"Without the jerk feed-forward El Centro's peak ratio is ([\d.]+) and "
                                                r"its NRMSE ([\d.]+) \(([\d.]+) and ([\d.]+) with\)")
    gains = twin.default_tuning(eucentre)
    plain = eucentre.modified(servo=eucentre.servo.with_gains(replace(gains, jerk_feedforward=0.0)), note="no jerk")
    without = twin.table_tracking(twin.simulate(plain, record, drive="servo"))
    assert_printed(without.peak_ratio, peak, "peak ratio without jerk feed-forward")
    assert_printed(without.nrmse, nrmse, "NRMSE without jerk feed-forward")
    assert_printed(servo.peak_ratio, peak_with, "servo peak ratio")
    assert_printed(servo.nrmse, nrmse_with, "servo NRMSE")
    (duration,) = quoted(r"The compiled servo run takes [\d.]+ s for El Centro's ([\d.]+) s")
    assert_printed(record.t[-1], duration, "El Centro's duration [s]")


def test_servo_saturation(eucentre):
    rate, share = quoted(r"the achieved stroke rate stays at ([\d.]+) m/s \(([\d.]+) of the no-load velocity\)")
    servo = eucentre.servo
    dt, w = 0.002, 1.5 * servo.no_load_velocity / 0.3  # the notebook's tapered sine (notebooks/06)
    t = np.arange(0.0, 14.0, dt)
    ramp = np.clip(np.minimum(t / 3.0, (t[-1] - t) / 3.0), 0.0, 1.0)
    stroke = 0.3 * ramp ** 2 * (3 - 2 * ramp) * np.sin(w * t)
    sine = twin.Record(dt=dt, acc=np.gradient(np.gradient(stroke, dt), dt), name="tapered sine")
    run = twin.simulate(eucentre, sine, drive="servo", baseline=None)
    achieved = np.abs(run.qd[:, 3]).max()
    assert_printed(achieved, rate, "saturated stroke rate [m/s]")
    assert_printed(achieved / servo.no_load_velocity, share, "saturated stroke rate over the no-load velocity")
    failed = {c.name for c in run.limit_checks() if not c.passed}
    assert {"valve_command", "velocity", "chamber_pressure"} <= failed


def test_compensation_on_el_centro(el_centro_compensation):
    first, second, third, peak = quoted(r"\| El Centro 1940 \(bundled\) +\| ([\d.]+) → ([\d.]+) → ([\d.]+) +\| "
                                        r"([\d.]+) +\|")
    comp = el_centro_compensation
    assert len(comp.history) == 3
    for value, printed in zip(comp.history, (first, second, third)):
        assert_printed(value, printed, "El Centro's compensation history")
    assert_printed(comp.peak_ratios[-1], peak, "El Centro's compensated peak ratio")
