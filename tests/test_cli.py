"""`twin simulate` end to end: files, printed tables, exit codes, clear errors."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twin.cli import main
from twin.records import el_centro


def limit_lines(printed):
    lines = printed.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("limit "))
    return lines[start + 1:start + 6]


def test_simulate_end_to_end(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", "--t-end", "4", "--out", str(out), "--quiet"])
    printed = capsys.readouterr().out
    assert code == 0  # 4 s of El Centro at scale 1 stays inside every EUCENTRE limit
    header = (out / "response.csv").read_text().splitlines()[0]
    assert header.startswith("t [s],Q1 [m],")
    data = np.loadtxt(out / "response.csv", delimiter=",", skiprows=1)
    assert data.shape[0] == 401 and np.allclose(data[:, 0], np.arange(401) * 0.01)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["drive"] == "stroke" and summary["duration_s"] == pytest.approx(4.0)
    assert {c["name"] for c in summary["limits"]} == {
        "stroke", "velocity", "acceleration", "actuator_force", "overturning_moment"}
    # the printed limit table says pass/fail for each limit, the peak table each channel
    for name in ("stroke", "velocity", "actuator_force", "overturning_moment"):
        line = next(line for line in limit_lines(printed) if line.startswith(name + " "))
        assert line.endswith("pass")
    assert summary["peaks"]["Q4"]["min"] == pytest.approx(data[:, header.split(",").index("Q4 [m]")].min())
    assert "El Centro 1940" in printed  # says which record stands in for Coalinga


def test_limit_failure_sets_exit_code(tmp_path, capsys):
    # at 8x El Centro the stroke exceeds the 0.5 m limit: the run completes and says FAIL
    code = main(["simulate", "--t-end", "8", "--scale", "8", "--out", str(tmp_path), "--quiet"])
    printed = capsys.readouterr().out
    assert code == 1
    assert any(line.startswith("stroke") and line.endswith("FAIL") for line in limit_lines(printed))


def test_force_drive_and_record_file(tmp_path, capsys):
    record_file = tmp_path / "short.txt"
    rec = el_centro()
    np.savetxt(record_file, np.column_stack([rec.t[:300], rec.acc[:300]]))
    code = main(["simulate", "--drive", "force", "--record", str(record_file), "--out", str(tmp_path / "o"),
                 "--quiet", "--kernel", "python"])
    assert code == 0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["drive"] == "force" and summary["stats"]["kernel"] == "python"


def test_baseline_none_drives_with_the_record_as_given(tmp_path, capsys):
    record_file = tmp_path / "ramp.txt"
    t = np.arange(201) * 0.01
    np.savetxt(record_file, np.column_stack([t, np.full(t.size, 0.05)]))  # a mean stroke of 0.1 m at 2 s
    code = main(["simulate", "--record", str(record_file), "--baseline", "none", "--out", str(tmp_path / "o"), "--quiet"])
    assert code == 0
    assert "energy balance: residual" in capsys.readouterr().out
    header, *rows = (tmp_path / "o" / "response.csv").read_text().splitlines()
    column = header.split(",").index("reference_stroke [m]")
    assert float(rows[-1].split(",")[column]) == pytest.approx(0.5 * 0.05 * 2.0 ** 2, rel=1e-9)
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["energy"]["closes"] is True


@pytest.mark.parametrize("args, message", [
    (["--record", "missing.AT2"], "missing.AT2"),
    (["--facility", "nowhere.toml"], "nowhere.toml"),
    (["--scale", "nan"], "scale"),
])
def test_bad_input_is_a_clear_error_and_writes_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "out"
    code = main(["simulate", "--out", str(out), "--quiet", *args])
    assert code == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_malformed_facility_file(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [unclosed\n")
    assert main(["simulate", "--facility", str(bad), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "malformed TOML" in err


def test_console_script_installed(tmp_path):
    # the entry point the README uses, in a subprocess as a user would run it, away from the
    # checkout so that the installed package (with its bundled models) is the one imported
    twin_command = Path(sys.executable).with_name("twin")
    command = [str(twin_command)] if twin_command.exists() else [sys.executable, "-m", "twin"]
    run = subprocess.run(command + ["simulate", "--t-end", "1", "--quiet", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "summary.json").exists()


def short_record_file(tmp_path, n=400):
    path = tmp_path / "short.txt"
    rec = el_centro()
    np.savetxt(path, np.column_stack([rec.t[:n], rec.acc[:n]]))
    return path


def predicted(printed, name):
    return float(next(line for line in printed.splitlines() if line.startswith(name)).split()[1])


def test_check_answers_for_a_payload(tmp_path, capsys):
    record = short_record_file(tmp_path)
    assert main(["check", "--record", str(record), "--no-search"]) == 0
    own = capsys.readouterr().out
    assert "overall: pass" in own and "payload: the facility's own" in own
    # a 400 t payload 3 m up on the same record: the overturning moment grows with m h
    assert main(["check", "--record", str(record), "--no-search", "--mass", "4e5", "--height", "3"]) in (0, 1)
    heavy = capsys.readouterr().out
    assert predicted(heavy, "overturning_moment") > 5 * predicted(own, "overturning_moment")


def test_check_reports_the_largest_admissible_scale(tmp_path, capsys):
    assert main(["check", "--record", str(short_record_file(tmp_path))]) == 0
    line = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("largest admissible scale"))
    assert float(line.split(":")[1].split()[0]) > 1.0


def test_check_bad_payload_is_a_clear_error(tmp_path, capsys):
    assert main(["check", "--record", str(short_record_file(tmp_path)), "--mass", "-5"]) == 2
    assert "mass" in capsys.readouterr().err


def test_view_writes_an_offline_animation(tmp_path, capsys):
    out = tmp_path / "nested" / "facility.html"
    assert main(["view", "--animate", "--t-end", "2", "--html", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    text = out.read_text()
    assert "reaction-mass motion x1000" in text  # the exaggeration is said on the page


def test_simulate_plots_and_animation(tmp_path, capsys):
    assert main(["simulate", "--t-end", "2", "--quiet", "--plots", "--html", "--out", str(tmp_path)]) == 0
    pngs = sorted(p.name for p in (tmp_path / "plots").glob("*.png"))
    assert pngs == ["actuator.png", "coordinates.png", "sensors.png", "spectra.png", "table_motion.png"]
    assert (tmp_path / "animation.html").stat().st_size > 100_000


def test_failed_run_exits_3_and_writes_nothing(tmp_path, capsys, monkeypatch):
    # an integrator that gives up (e.g. too many steps) is its own exit code; no files appear
    import twin.kernels
    import twin.simulation

    def give_up(*args, **kwargs):
        raise RuntimeError("integration failed at t = 1.23 s (dopri5 status -2)")

    monkeypatch.setattr(twin.kernels.PythonKernel, "run", give_up)  # the Python kernel's integrator
    monkeypatch.setattr(twin.kernels.CompiledKernel, "run", give_up)  # the compiled kernel's
    out = tmp_path / "out"
    assert main(["simulate", "--t-end", "2", "--quiet", "--out", str(out)]) == 3
    assert "run failed: integration failed at t = 1.23 s" in capsys.readouterr().err
    assert not out.exists()


def test_summary_failure_leaves_no_csv(tmp_path, monkeypatch):
    # response.csv and summary.json are written together: a summary that cannot be written
    # (NaN is not JSON) leaves neither file, and no temporary behind
    import twin.results

    monkeypatch.setattr(twin.results.Result, "summary", lambda self: {"peak": float("nan")})
    assert main(["simulate", "--t-end", "1", "--quiet", "--out", str(tmp_path)]) == 2
    assert list(tmp_path.iterdir()) == []


def test_version(capsys):
    # the installed distribution's version (an independent route from twin.__version__)
    from importlib.metadata import version

    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out == f"twin {version('twin')}\n" == "twin 0.1.0\n"


@pytest.mark.parametrize("args, given", [
    (["--height", "3"], "--height"),
    (["--footprint", "1", "2"], "--footprint"),
    (["--height", "3", "--footprint", "1", "2"], "--height and --footprint"),
])
def test_payload_geometry_without_mass_is_an_error(capsys, args, given):
    assert main(["check", *args]) == 2
    printed = capsys.readouterr()
    assert printed.err == (f"twin: error: {given} given without --mass: a payload needs its mass [kg] "
                           "(without --mass the facility's own specimen is planned)\n")
    assert printed.out == ""  # refused before any run


def test_mass_alone_takes_the_default_payload_geometry(tmp_path, capsys):
    record = str(short_record_file(tmp_path, n=200))
    assert main(["check", "--record", record, "--no-search", "--mass", "6e4"]) == 0
    default = capsys.readouterr().out
    assert main(["check", "--record", record, "--no-search", "--mass", "6e4", "--height", "1.2",
                 "--footprint", "2.4", "2.4"]) == 0
    assert capsys.readouterr().out == default
    assert main(["check", "--record", record, "--no-search", "--mass", "6e4", "--height", "3"]) == 0
    assert capsys.readouterr().out != default


def break_modes(monkeypatch, error):
    import twin.cli

    def broken(*args, **kwargs):
        raise error

    monkeypatch.setattr(twin.cli, "modes", broken)


BUG_MESSAGE = ("twin: internal error ({}): this is a bug in twin, please report it with the command "
               "line{}\n")


@pytest.mark.parametrize("error, shown", [
    (KeyError("Q9"), "KeyError: 'Q9'"),
    # a RuntimeError that is not the integrator giving up is a bug too, not exit 3
    (RuntimeError("eigenvalues not sorted\nsecond line"), "RuntimeError: eigenvalues not sorted"),
])
def test_internal_error_exits_4_without_traceback(capsys, monkeypatch, error, shown):
    break_modes(monkeypatch, error)
    assert main(["modes"]) == 4
    assert capsys.readouterr().err == BUG_MESSAGE.format(shown, "; rerun with --debug for the traceback")


@pytest.mark.parametrize("argv", [["--debug", "modes"], ["modes", "--debug"]])
def test_debug_prints_the_traceback(capsys, monkeypatch, argv):
    break_modes(monkeypatch, KeyError("Q9"))
    assert main(argv) == 4
    err = capsys.readouterr().err
    assert err.startswith("Traceback (most recent call last):\n") and "in broken\n" in err
    assert err.endswith("KeyError: 'Q9'\n" + BUG_MESSAGE.format("KeyError: 'Q9'", ""))


def test_internal_error_inside_a_run_exits_4(tmp_path, capsys, monkeypatch):
    # deep in the API (the limit checks after the integration), not in the CLI
    import twin.results

    def broken(self):
        raise KeyError("stroke")

    monkeypatch.setattr(twin.results.Result, "limit_checks", broken)
    assert main(["simulate", "--t-end", "1", "--quiet", "--out", str(tmp_path / "o")]) == 4
    assert capsys.readouterr().err == BUG_MESSAGE.format("KeyError: 'stroke'",
                                                         "; rerun with --debug for the traceback")


def test_viewer_server_failure_exits_3(capsys, monkeypatch):
    # the meshcat server not starting is the environment failing, not bad input and not a bug
    from twin import viz

    def no_server(*args, **kwargs):
        raise viz.ServerError("meshcat server did not start within 20 s (port in use)")

    monkeypatch.setattr(viz, "run_viewer", no_server)
    assert main(["view", "--duration", "1"]) == 3
    assert capsys.readouterr().err == ("twin: viewer failed: meshcat server did not start within 20 s "
                                       "(port in use)\n")


# --------------------------------------------------------------------------- the servo drive


def limit_table(printed):
    """The printed limit table's lines by limit name."""
    lines = printed.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("limit "))
    end = next(i for i in range(start, len(lines)) if not lines[i].strip())
    return {line.split()[0]: line for line in lines[start + 1:end]}


def test_servo_drive_on_el_centro(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", "--drive", "servo", "--t-end", "4", "--out", str(out), "--quiet", "--plots"])
    printed = capsys.readouterr().out
    assert code == 0  # 4 s of El Centro at scale 1: every limit holds, the valve's and chambers' too
    table = limit_table(printed)
    assert set(table) == {"stroke", "velocity", "acceleration", "actuator_force", "overturning_moment",
                          "valve_command", "chamber_pressure"}
    assert all(line.endswith("pass") for line in table.values())
    assert "| drive servo |" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["drive"] == "servo"
    assert {c["name"] for c in summary["limits"]} >= {"valve_command", "chamber_pressure"}
    header = (out / "response.csv").read_text().splitlines()[0].split(",")
    for column in ("valve_command [1]", "valve_opening [1]", "pressure_a [Pa]", "pressure_b [Pa]",
                   "flow_a [m^3/s]", "flow_b [m^3/s]"):
        assert column in header
    assert sorted(p.name for p in (out / "plots").glob("*.png")) == [
        "actuator.png", "coordinates.png", "sensors.png", "servo.png", "spectra.png", "table_motion.png"]


def test_servo_end_cap_exits_3_and_writes_nothing(tmp_path, capsys):
    # a reference whose mean stroke (0.71 m) passes the 0.5 m end caps: the run fails, no files
    record_file = tmp_path / "mean_stroke.txt"
    t = np.arange(151) * 0.01
    np.savetxt(record_file, np.column_stack([t, np.where(t < 0.6, 2.0, -2.0) * (t < 1.2)]))
    out = tmp_path / "out"
    code = main(["simulate", "--drive", "servo", "--record", str(record_file), "--baseline", "none",
                 "--out", str(out), "--quiet"])
    assert code == 3
    assert "run failed: the piston reached its end cap at t = 0.73" in capsys.readouterr().err
    assert not out.exists()


def test_check_with_the_servo_drive(tmp_path, capsys):
    assert main(["check", "--record", str(short_record_file(tmp_path)), "--no-search", "--drive", "servo"]) == 0
    printed = capsys.readouterr().out
    assert "| drive servo |" in printed and "overall: pass" in printed
    for name in ("valve_command", "chamber_pressure"):
        assert next(line for line in printed.splitlines() if line.startswith(name + " ")).endswith("pass")


def test_the_options_defaults_are_the_librarys(capsys):
    """Each option that restates a library default equals the function's own (read here from the
    signatures independently of the CLI); the old --iterations still works, with a warning."""
    import inspect

    import twin
    from twin.cli import build_parser
    from twin.drive import DEFAULT_DRIVE

    def default(function, name):
        return inspect.signature(function).parameters[name].default

    parser = build_parser()
    run = parser.parse_args(["simulate"])
    assert (run.scale, run.rtol, run.kernel) == (default(twin.simulate, "scale"), default(twin.simulate, "rtol"),
                                                 default(twin.simulate, "kernel"))
    # --drive unset: DEFAULT_DRIVE for a record (the summary's drive, test_simulate_end_to_end
    # above), twin.drive.measured_data_drive for --command and frf --measured (tests/test_commands.py,
    # tests/test_measured_frf.py)
    assert run.drive is None and default(twin.simulate, "drive") == DEFAULT_DRIVE
    assert {"polynomial": "polynomial", "none": None}[run.baseline] == default(twin.simulate, "baseline")
    assert parser.parse_args(["check"]).drive == default(twin.plan, "drive") == DEFAULT_DRIVE
    assert parser.parse_args(["modes"]).drive == default(twin.modes, "drive") == default(twin.linearize, "drive")
    assert parser.parse_args(["frf"]).drive is None and default(twin.frequency_response, "drive") == DEFAULT_DRIVE
    est = parser.parse_args(["estimate", "m.csv"])
    assert est.drive == default(twin.estimate, "drive") and est.input == default(twin.estimate, "input")
    assert tuple(est.parameters.split(",")) == default(twin.estimate, "parameters")
    comp = parser.parse_args(["compensate"])
    assert (comp.drive, comp.tol, comp.gain, comp.identification) == tuple(
        default(twin.compensate, n) for n in ("drive", "tol", "gain", "identification"))
    assert comp.max_iterations == default(twin.compensate, "max_iterations")
    view = parser.parse_args(["view"])
    assert view.exaggeration is None and view.drift_exaggeration is None  # the viewer's own defaults
    assert parser.parse_args(["compensate", "--max-iterations", "3"]).max_iterations == 3
    assert parser.parse_args(["compensate", "--iterations", "4"]).max_iterations == 4
    assert "--iterations is deprecated; use --max-iterations" in capsys.readouterr().err
