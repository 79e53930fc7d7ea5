"""The command line: a thin layer over the public API (``twin simulate | check | modes | frf | view |
estimate | compensate | identify | live | replay | fmu``).

Exit codes: 0 done (every limit holds), 1 a limit is exceeded, 2 bad input, 3 the run failed
(the integrator gave up, the servo's piston reached an end cap, or the viewer's server did not
start), 4 an internal error (a bug in twin: a one-line message, the traceback with ``--debug``).
``twin live`` ends with 0 at the record's end, 5 after ``--idle-timeout``, 6 on Ctrl-C or SIGTERM
(`twin.live.EXIT_CODES`), its outputs complete every time.
"""
from __future__ import annotations

import argparse
import inspect
import math
import os
import sys
import traceback
from pathlib import Path

import numpy as np

from . import __version__
from .analysis.comparison import compare_with_measurements
from .analysis.compensation import compensate
from .analysis.frequency_response import format_frequency_response, frequency_response
from .analysis.identification import identify
from .analysis.measured_frf import format_measured_frf, frf_errors, measured_frf_of, per_reference_stroke
from .analysis.modes import format_modes, modes
from .channel_maps import read_channel_map
from .channels import channels as channel_registry, name_list
from .drive import DEFAULT_DRIVE, DRIVES, measured_data_drive
from .energy import audit_text
from .estimation import estimate
from .facility import Facility, FacilityError, bundled_facilities, facility_file_writers
from .files import write_together
from .measurements import read_measurements
from .planning import Payload, plan
from .records import DEFAULT_RECORD_NOTE, RecordError, command_reference, el_centro, read_record
from .results import RESPONSE_FORMATS, Result, format_limit_table
from .simulation import MIN_RTOL, simulate
from .specimens import read_specimen

__all__ = ["build_parser", "default_of", "format_peak_table", "load_facility", "load_record", "main"]

# How both kernels (twin.simulation.integrate_on_grid, src/twin_kernel.cpp) report an
# integrator that gave up, and a servo run whose piston reached an end cap (the stroke passed
# the servo's half_stroke); any other RuntimeError is a bug.
INTEGRATION_FAILED = "integration failed"
END_CAP = "the piston reached its end cap"
# The most frequencies `twin frf --points` takes (a few seconds of linear algebra; more is a typo,
# 1e11 asked for 745 GiB).
MAX_FRF_POINTS = 100_000
# `twin frf`'s default response (the model's; --measured's is Q4 per reference_stroke).
DEFAULT_FRF_OUTPUT = "table_acceleration"
# The default payload geometry of `twin check --mass` [m].
DEFAULT_PAYLOAD_HEIGHT = 1.2
DEFAULT_PAYLOAD_FOOTPRINT = (2.4, 2.4)


def default_of(function, name: str):
    """The default of ``function``'s parameter ``name``: the one statement of a default the
    options restate."""
    return inspect.signature(function).parameters[name].default


def load_facility(spec: str) -> Facility:
    """A bundled facility by name (``eucentre``, ``eucentre_rocking``, ...; an unknown name is an
    error listing them) or the path of a facility ``.toml`` file (any path that exists or has a
    folder in it is read as a file)."""
    if Path(spec).suffix == ".toml" or Path(spec).exists() or len(Path(spec).parts) > 1:
        return Facility.from_files(None, spec)
    return Facility.bundled(spec)


def load_record(path):
    """The bundled El Centro 1940 record when ``path`` is None, else the file at ``path``."""
    return el_centro() if path is None else read_record(path)


def _simulate(args) -> int:
    _check_folder(args.out, "--out")
    if args.skip is not None and not args.compare:
        raise ValueError(f"--skip {args.skip:g} needs --compare (the seconds the comparison leaves out)")
    facility = _with_specimen(load_facility(args.facility), args.specimen)
    if args.drive is None:
        args.drive = DEFAULT_DRIVE if args.command_file is None else measured_data_drive(facility)
    measured = None
    if args.command_file is not None:
        if args.record is not None:
            raise ValueError("--command and --record: give one input, the measured command or the record")
        measured = read_measurements(args.command_file, map=args.map)
        t, stroke = measured.command()
        record = command_reference(t, args.scale * stroke, name=Path(args.command_file).name
                                   + ("" if args.scale == 1.0 else f" x{args.scale:g}"))
        scale = 1.0
    else:
        if args.compare:
            raise ValueError("--compare needs --command FILE (the measured responses beside the command)")
        if args.map is not None:
            raise ValueError(f"--map {args.map} needs --command FILE (the measured file the map reads)")
        record = load_record(args.record)
        if args.record is None:
            print(f"record: {DEFAULT_RECORD_NOTE}")
        scale = args.scale
    result = simulate(facility, record, drive=args.drive, scale=scale, rtol=args.rtol, t_end=args.t_end,
                      kernel=args.kernel, baseline=_BASELINES[args.baseline], progress=not args.quiet)
    out = Path(args.out)
    extra = {}
    if args.compare:
        import json

        skip = default_of(compare_with_measurements, "skip") if args.skip is None else args.skip
        comparison = compare_with_measurements(result, measured, skip=skip)
        extra["comparison.json"] = lambda f: json.dump(comparison.summary(), f, indent=2, allow_nan=False)
    written = result.save(out, format=args.format, record=None if measured is not None else record,
                          settings={"baseline": args.baseline, "t_end": args.t_end, "record_file": args.record,
                                    "command_file": args.command_file}, extra=extra)
    if args.plots:
        from .viz.plots import save_run_plots  # lazy: matplotlib

        for path in save_run_plots(result, out / "plots"):
            print(f"wrote {path}")
    if args.html:
        from .viz import export_html  # lazy: meshcat and pinocchio.visualize

        print(f"wrote {export_html(result.facility, result, out / 'animation.html')}")
    stats = result.stats
    print(f"{facility.name} | {record.name}{'' if measured else f' x{args.scale:g}'} | drive {args.drive} | "
          f"{result.t[-1]:.2f} s simulated in {stats['wall_time_s']:.2f} s")
    print(format_peak_table(result))
    if result.specimen_response is not None:
        print()
        print(result.specimen_response.format())
    print()
    print(format_limit_table(result.limit_checks()))
    print()
    print(audit_text(result.energy))
    if args.compare:
        print()
        print(comparison.format())
    print(f"\nwrote {', '.join(str(p) for p in written[:-1])} and {written[-1]}")
    return 0 if all(c.passed for c in result.limit_checks()) else 1


def _check(args) -> int:
    payload = _payload(args)
    if payload is not None and args.specimen is not None:
        raise ValueError("--mass and --specimen: plan a rigid payload or a specimen file, not both")
    limits = {name: value for name, value in (("drift", args.drift_limit),
                                              ("floor_acceleration", args.floor_acceleration_limit)) if value is not None}
    if limits and args.specimen is None:
        raise ValueError("--drift-limit and --floor-acceleration-limit need --specimen")
    facility = _with_specimen(load_facility(args.facility), args.specimen)
    record = load_record(args.record)
    if args.record is None:
        print(f"record: {DEFAULT_RECORD_NOTE}")
    planned = plan(facility, record, payload=payload, scale=args.scale, drive=args.drive, specimen_limits=limits,
                   find_max_scale=not args.no_search)
    print(planned.format())
    return 0 if planned.passed else 1


def _payload(args):
    """The `Payload` of ``--mass/--height/--footprint``, or None (the facility's own specimen)."""
    if args.mass is not None:
        try:
            return Payload(args.mass, DEFAULT_PAYLOAD_HEIGHT if args.height is None else args.height,
                           DEFAULT_PAYLOAD_FOOTPRINT if args.footprint is None else tuple(args.footprint))
        except FacilityError as err:
            raise ValueError(f"--mass/--height/--footprint: {err}") from None
    given = [option for option, value in (("--height", args.height), ("--footprint", args.footprint))
             if value is not None]
    if given:
        raise ValueError(f"{' and '.join(given)} given without --mass: a payload needs its mass [kg] "
                         "(without --mass the facility's own specimen is planned)")
    return None


def _modes(args) -> int:
    facility = _with_specimen(load_facility(args.facility), args.specimen)
    about = ("the servo drive's digital closed loop about the start of a run" if args.drive == "servo"
             else "the static equilibrium")
    print(format_modes(modes(facility, drive=args.drive), title=f"{facility.name}: modes of {about}"))
    return 0


def _fmu(args) -> int:
    import importlib.util

    from .fmu import build_fmu

    _check_folder(Path(args.path).parent, "OUT.fmu")
    if importlib.util.find_spec("pythonfmu") is None:
        print("twin: error: twin fmu needs pythonfmu: pip install 'twin[fmu]'", file=sys.stderr)
        return 2
    facility = _with_specimen(load_facility(args.facility), args.specimen)
    outputs = None if args.outputs is None else name_list(args.outputs)
    path = build_fmu(facility, args.path, drive=args.drive, outputs=outputs)
    print(f"wrote {path}: {facility.name}, drive {args.drive}")
    return 0


def _frf(args) -> int:
    if args.plots:
        _check_folder(args.out, "--out")
    facility = _with_specimen(load_facility(args.facility), args.specimen)
    if args.drive is None:
        args.drive = DEFAULT_DRIVE if args.measured is None else measured_data_drive(facility)
    if not 0 < args.f_min < args.f_max or args.points < 2:
        raise ValueError(f"--f-min {args.f_min:g} --f-max {args.f_max:g} --points {args.points}: "
                         "need 0 < f-min < f-max [Hz] and at least 2 points")
    if args.measured is not None:
        if args.output is not None:
            raise ValueError(f"--output {args.output} with --measured: the measured FRF is Q4 per reference_stroke "
                             "(give one of the two)")
        return _frf_measured(args, facility)
    if args.map is not None:
        raise ValueError(f"--map {args.map} needs --measured FILE (the measured file the map reads)")
    f = np.geomspace(args.f_min, args.f_max, args.points)
    response = frequency_response(facility, f, [args.output or DEFAULT_FRF_OUTPUT], drive=args.drive)
    title = f"{facility.name}: {response.outputs[0]} per reference acceleration, drive {args.drive}"
    print(format_frequency_response(response, title=title))
    if args.plots:
        from .viz.plots import bode_figure, save_figure  # lazy: matplotlib

        found = modes(facility, drive=args.drive)
        marks = [m.frequency for m in found if args.f_min <= m.frequency <= args.f_max]
        fig = bode_figure({f"{response.outputs[0]} per reference acceleration, drive {args.drive}": response},
                          mode_frequencies=marks, title=facility.name)
        print(f"wrote {save_figure(fig, Path(args.out) / f'frf_{args.drive}_{response.outputs[0]}.png')}")
    return 0


def _frf_measured(args, facility) -> int:
    """``twin frf --measured FILE``: Q4 per reference_stroke measured (H1) against the twin's."""
    measured = measured_frf_of(read_measurements(args.measured, map=args.map), band=(args.f_min, args.f_max))
    model = per_reference_stroke(facility, measured.frequency, drive=args.drive)
    errors = frf_errors(measured, model)
    print(format_measured_frf(measured, model, title=f"{facility.name}: Q4 per reference_stroke [m/m], measured "
                                                     f"({Path(args.measured).name}) and the twin's, drive {args.drive}"))
    print(f"twin against measured over {args.f_min:g}-{args.f_max:g} Hz ({errors['lines']} lines): magnitude "
          f"{100 * errors['magnitude']:.1f} %, phase {errors['phase_deg']:.1f} deg (mean absolute)")
    if args.plots:
        from types import SimpleNamespace

        from .viz.plots import identified_frf_figure, save_figure  # lazy: matplotlib

        twin_frf = SimpleNamespace(frequency=measured.frequency, response=model,  # a model has no coherence
                                   coherence=np.full(measured.frequency.shape, np.nan))
        fig = identified_frf_figure({"measured (H1)": measured, f"twin, drive {args.drive}": twin_frf},
                                    band=measured.band, title=f"{facility.name}: Q4 per reference_stroke")
        print(f"wrote {save_figure(fig, Path(args.out) / f'frf_measured_{args.drive}.png')}")
    return 0


def _view(args) -> int:
    if args.html is not None:
        if not args.html.strip():
            raise ValueError(f"--html {args.html!r}: an empty path; give the HTML file's path")
        _check_folder(Path(args.html).parent, "--html")
        if Path(args.html).is_dir():
            raise ValueError(f"--html {args.html}: is a folder; give the HTML file's path")
    from . import viz  # lazy: meshcat and pinocchio.visualize

    facility = _with_specimen(load_facility(args.facility), args.specimen)
    result = None
    if args.record is not None or args.animate:
        result = simulate(facility, load_record(args.record), drive=args.drive, scale=args.scale,
                          t_end=args.t_end, progress=False)
    drawing = {name: value for name, value in (("exaggeration", args.exaggeration),
                                               ("drift_exaggeration", args.drift_exaggeration)) if value is not None}
    if args.html:
        written = viz.export_html(facility, result, args.html, **drawing)
        print(f"wrote {written}")
        return 0
    try:
        viz.run_viewer(facility, result, duration=args.duration, **drawing)
    except viz.ServerError as err:  # the environment, not twin: a failed run, not a bug
        print(f"twin: viewer failed: {err}", file=sys.stderr)
        return 3
    return 0


def _estimate(args) -> int:
    import json

    _check_folder(args.out, "--out")
    if (args.measurements is None) == (args.measurements_option is None):
        raise ValueError("twin estimate: give the measurement file once, as the argument or as --measurements FILE")
    args.measurements = args.measurements or args.measurements_option
    names = name_list(args.parameters)
    if not names or len(set(names)) < len(names):
        raise ValueError(f"--parameters {args.parameters!r}: expected distinct comma-separated names "
                         f"(default {','.join(default_of(estimate, 'parameters'))})")
    facility = _with_specimen(load_facility(args.facility), args.specimen)
    record = load_record(args.record)
    measurements = read_measurements(args.measurements, map=args.map)
    try:
        found = estimate(facility, record, measurements, parameters=names, drive=args.drive, scale=args.scale,
                         smoother=not args.no_smoother, input=args.input)
    except ValueError as err:
        message = str(err)
        if "measurements span" not in message:
            raise
        raise ValueError(f"{args.measurements}: {message}") from None  # the file whose times miss the record
    out = Path(args.out)
    summary = {"parameters": found.parameters, "standard_errors": found.standard_errors,
               "nis_per_dof": found.nis_mean, "model_consistent": found.model_consistent,
               "consistency": found.consistency._asdict(), "noise": found.noise, "stats": found.stats}
    writers = {out / "response.csv": found.result._write_csv, out / "summary.json": found.result._write_json,
               out / "estimate.json": lambda f: json.dump(summary, f, indent=2, allow_nan=False, default=str),
               **facility_file_writers(found.facility, out / "facility.toml")}
    if args.plots:
        from .viz import plots  # lazy: matplotlib

        writers.update({out / "plots" / f"{name}.png": plots.png_writer(fig)
                        for name, fig in plots.estimate_figures(found, measurements).items()})
    print(found.format())
    for path in write_together(writers):  # all the files or none
        print(f"wrote {path}")
    return 0


def _live(args) -> int:
    import signal
    import threading

    from .live import EXIT_CODES, FileSource, LiveSession, TcpSource, parse_address, run

    if (args.listen is None) == (args.follow is None):
        raise ValueError("twin live: give one of --listen HOST:PORT or --follow FILE.csv")
    _check_folder(args.out, "--out")
    facility = _with_specimen(load_facility(args.facility), args.specimen)
    record = load_record(args.record)
    noise = _channel_values(args.noise, "--noise")
    channel_map = None if args.map is None else read_channel_map(args.map)
    http = parse_address(args.http, "--http") if args.http else None
    source = TcpSource(*parse_address(args.listen, "--listen")) if args.listen else FileSource(args.follow)

    def log(text):
        print(f"twin live: {text}", file=sys.stderr, flush=True)

    viewer = None
    if http is not None:
        from .live.dashboard import FacilityView, serve  # lazy: the HTTP server, its page, meshcat

        try:
            viewer = FacilityView(facility)
        except Exception as err:  # the page works without the 3-D view
            log(f"no meshcat view of the facility: {err}")
    try:
        session = LiveSession(facility, record, scale=args.scale, drive=args.drive, parameters=args.parameters,
                              input=args.input, out=args.out, forecast=not args.no_forecast, noise=noise,
                              viewer=viewer, log=log, channel_map=channel_map)
    except BaseException:
        if viewer is not None:
            viewer.close()
        raise
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    dashboard, reason = None, "error"
    try:
        if http is not None:
            dashboard = serve(session, *http)
            print(f"twin live: dashboard at {dashboard.url}", flush=True)
        where = f"{source.address[0]}:{source.address[1]}" if args.listen else args.follow
        if args.follow and not os.path.exists(args.follow):
            where += " (not there yet: waiting for it to appear)"
        print(f"twin live: {'listening on' if args.listen else 'following'} {where}", flush=True)
        reason = run(session, source, idle_timeout=args.idle_timeout, stop=stop, log=log)
    finally:
        summary = session.close(reason)
        if dashboard is not None:
            dashboard.close()
        if viewer is not None:
            viewer.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    counts, lag = summary["counts"], summary["lag"]
    print(f"ended: {reason}; {counts['accepted']} samples accepted, {counts['estimated']} estimated, "
          f"{counts['decimated']} decimated, {sum(counts['skipped'].values())} lines skipped, {counts['gaps']} gaps, "
          f"{counts['reconnections']} reconnections, {counts['pauses']} pauses")
    if lag["samples"]:
        print(f"lag: median {lag['median'] * 1e3:.1f} ms, p99 {lag['p99'] * 1e3:.1f} ms, max {lag['max'] * 1e3:.1f} ms")
    for name, value in summary["parameters"].items():
        print(f"{name:<24}{value:>12.5g} +- {summary['standard_errors'][name]:.3g}")
    print(f"wrote {args.out}")
    return EXIT_CODES[reason]


def _replay(args) -> int:
    from .live import parse_address, parse_faults, replay

    to = parse_address(args.to, "--to")
    channels = name_list(args.channels) if args.channels else None
    sent = replay(args.file, to, channels=channels, noise=args.noise, seed=args.seed, speed=args.speed,
                  faults=parse_faults(args.faults), t_end=args.t_end)
    faults = ", ".join(f"{n} {k}" for k, n in sent["faults"].items() if n)
    print(f"sent {sent['samples']} samples over {sent['connections']} connection(s) in {sent['wall_time']:.2f} s"
          + (f"; faults: {faults}" if faults else ""))
    return 0


def _channel_values(text, option) -> dict | None:
    """``"A_acc_x=0.01,Q4=1e-4"`` as {channel: value}; None for None."""
    if text is None:
        return None
    out = {}
    for item in text.split(","):
        name, sep, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not name.strip() or not math.isfinite(out.get(name.strip(), math.nan)) or out[name.strip()] <= 0:
            raise ValueError(f"{option} item {item!r}: expected CHANNEL=VALUE with VALUE > 0 in SI units "
                             "(e.g. A_acc_x=0.01,Q4=1e-4)")
    return out


def _compensate(args) -> int:
    from .records import at2_text, csv_text

    _check_folder(args.out, "--out")
    facility = _with_specimen(load_facility(args.facility), args.specimen)
    record = load_record(args.record)
    if args.record is None:
        print(f"record: {DEFAULT_RECORD_NOTE}")
    if args.scale != 1.0:
        record = record.scaled(args.scale)
    comp = compensate(facility, record, drive=args.drive, max_iterations=args.max_iterations, tol=args.tol,
                      gain=args.gain, identification=args.identification)
    out = Path(args.out)
    texts = {out / "drive.AT2": at2_text(comp.drive_signal), out / "drive.csv": csv_text(comp.drive_signal),
             out / "history.csv": comp.history_csv()}
    writers = {path: (lambda f, text=text: f.write(text)) for path, text in texts.items()}
    if not args.no_plots:
        from .viz import plots  # lazy: matplotlib

        first, final = comp.uncompensated, comp.final
        figures = {
            "tracking": plots.compensation_tracking_figure(comp, title=f"{facility.name}: {record.name}"),
            "spectra": plots.psa_figure(first.periods, {"uncompensated": first.achieved_spectrum,
                                                        f"compensated, iteration {comp.best}": final.achieved_spectrum,
                                                        "target": first.reference_spectrum},
                                        damping=first.damping, title="table acceleration: response spectra"),
            "history": plots.compensation_history_figure({args.drive: comp}, tol=args.tol),
            "frf": plots.identified_frf_figure({comp.frf.method: comp.frf}, band=comp.band),
        }
        writers.update({out / "plots" / f"{name}.png": plots.png_writer(fig) for name, fig in figures.items()})
    written = write_together(writers)  # all the files or none
    print(f"{facility.name} | {record.name} | drive {args.drive}")
    print(comp.format())
    print()
    for path in written:
        print(f"wrote {path}")
    return 0 if comp.converged else 1


def _identify(args) -> int:
    import json

    _check_folder(args.out, "--out")
    names = name_list(args.parameters)
    if not names or len(set(names)) < len(names):
        raise ValueError(f"--parameters {args.parameters!r}: expected distinct comma-separated names, e.g. "
                         "displacement_gain,valve_time_constant,Q4:gain")
    band = _pair(args.band, "--band")
    outputs = None if args.outputs is None else name_list(args.outputs)
    facility = _with_specimen(load_facility(args.facility), args.specimen)
    measurements = read_measurements(args.measurements, map=args.map)
    found = identify(facility, measurements, names, band=band, outputs=outputs, check=not args.no_check)
    out = Path(args.out)
    writers = {**facility_file_writers(found.facility, out / "identified.toml"),
               out / "identification.json": lambda f: json.dump(found.summary(), f, indent=2, allow_nan=False)}
    if args.plots:
        from types import SimpleNamespace

        from .viz import plots  # lazy: matplotlib

        for channel, measured in found.frf.items():
            no_coherence = np.full(measured.frequency.shape, np.nan)  # a model has none
            curves = {"measured (H1)": measured,
                      **{f"{which} twin": SimpleNamespace(frequency=measured.frequency, response=response[channel],
                                                          coherence=no_coherence)
                         for which, response in (("nominal", found.nominal_response),
                                                 ("identified", found.identified_response))}}
            fig = plots.identified_frf_figure(curves, band=found.band,
                                              title=f"{facility.name}: {channel} per reference_stroke")
            writers[out / f"frf_{channel}.png"] = plots.png_writer(fig)
    print(found.format())
    for path in write_together(writers):  # all the files or none
        print(f"wrote {path}")
    return 0


def _pair(text: str, option: str) -> tuple:
    """``"low,high"`` as two floats 0 < low < high, or a ValueError naming ``option``."""
    try:
        low, high = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"{option} {text!r}: expected two comma-separated numbers, e.g. 1,10") from None
    if not (math.isfinite(low) and math.isfinite(high) and 0 < low < high):
        raise ValueError(f"{option} {text!r}: need 0 < low < high [Hz]")
    return low, high


def format_peak_table(result) -> str:
    """Positive and negative peaks of the main channels, one line each."""
    peaks = result.peaks()
    names = ["Q1", "Q2", "Q3", "Q4", "Q4_dot", "table_acc_x", "actuator_force", "overturning_moment"]
    names += [name for name, c in channel_registry(result.facility).items() if c.source[0] == "sensor"]
    lines = [f"{'channel':<20}{'max':>14}{'min':>14}  unit"]
    for name in names:
        p = peaks[name]
        lines.append(f"{name:<20}{p.max:>14.5g}{p.min:>14.5g}  {p.unit}")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="twin", description="Digital twin of a shaking-table facility.")
    parser.add_argument("--version", action="version", version=f"twin {__version__}")
    debug_help = "on an internal error, print the full traceback"
    parser.add_argument("--debug", action="store_true", help=debug_help)
    # also accepted after the command; SUPPRESS keeps the global value when it is not given there
    after_command = argparse.ArgumentParser(add_help=False)
    after_command.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=debug_help)
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("simulate", parents=[after_command],
                                  help="run a record on a facility; write response.csv and summary.json")
    _facility_and_record(run, None, f"default {DEFAULT_DRIVE}; with --command the facility's servo loop where it "
                                    "has a [servo] (the measured command is what its controller received)")
    run.add_argument("--t-end", type=POSITIVE, default=None, help="end of the run [s] (default: the record's)")
    run.add_argument("--rtol", type=_number(MIN_RTOL, 1.0, include_low=True), default=default_of(simulate, "rtol"),
                     help=f"integrator relative tolerance, at least {MIN_RTOL:.3g} (default "
                          f"{default_of(simulate, 'rtol'):g})")
    run.add_argument("--specimen", default=None, metavar="FILE.toml",
                     help="a specimen file ([specimen]: a shear frame or a pier) on the top plate in place of the payload")
    run.add_argument("--baseline", choices=tuple(_BASELINES),
                     default=next(k for k, v in _BASELINES.items() if v == default_of(simulate, "baseline")),
                     help="'polynomial': baseline-correct the record so the table starts and ends at rest "
                          "(default); 'none': drive with the record exactly as given (a --command is always "
                          "followed as given)")
    run.add_argument("--command", dest="command_file", default=None, metavar="FILE",
                     help="drive with a measured command in place of --record: a measurement CSV with 't' and "
                          "'reference_stroke' columns (units in the header, e.g. 'reference_stroke [mm]'), run at "
                          "its own samples (--scale multiplies the stroke)")
    run.add_argument("--compare", action="store_true",
                     help="with --command: compare the run with the file's other columns that are twin channels "
                          "(NRMSE, peak error; Q4 also the tracking error missed); prints them and writes "
                          "OUT/comparison.json")
    _map_option(run)
    run.add_argument("--skip", type=_number(include_low=True), default=None,
                     help="with --compare: seconds left out at the start (default "
                          f"{default_of(compare_with_measurements, 'skip'):g})")
    run.add_argument("--out", default="twin-results", help="output folder")
    run.add_argument("--kernel", choices=("compiled", "python"), default=default_of(simulate, "kernel"),
                     help="compiled C++ kernel (default) or the Python reference kernel")
    run.add_argument("--format", choices=RESPONSE_FORMATS, default=default_of(Result.save, "format"),
                     help="the response file: response.csv (default) or response.h5 (HDF5: channels with their "
                          "units, the facility file, URDF, record and settings; twin.read_result reads it)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--plots", action="store_true", help="also write PNG plots to OUT/plots")
    run.add_argument("--html", action="store_true", help="also write the animation OUT/animation.html")
    run.set_defaults(func=_simulate)

    check = commands.add_parser("check", parents=[after_command],
                                  help="plan a test: predicted demands against the facility's limits")
    _facility_and_record(check)
    check.add_argument("--mass", type=POSITIVE, default=None,
                       help="specimen mass [kg] (default: the facility's own specimen)")
    check.add_argument("--height", type=POSITIVE, default=None,
                       help="with --mass: specimen centre of mass above the plate [m] "
                            f"(default {DEFAULT_PAYLOAD_HEIGHT:g})")
    check.add_argument("--footprint", type=POSITIVE, nargs=2, default=None, metavar=("X", "Z"),
                       help="with --mass: specimen footprint along and across the stroke [m] "
                            "(default {:g} {:g})".format(*DEFAULT_PAYLOAD_FOOTPRINT))
    check.add_argument("--no-search", action="store_true", help="skip the search for the largest admissible scale")
    _specimen_option(check)
    check.add_argument("--drift-limit", type=POSITIVE, default=None, metavar="M",
                       help="the specimen's admissible storey drift [m]")
    check.add_argument("--floor-acceleration-limit", type=POSITIVE, default=None, metavar="A",
                       help="the specimen's admissible floor acceleration [m/s^2]")
    check.set_defaults(func=_check)

    modal = commands.add_parser("modes", parents=[after_command],
                                  help="natural frequencies, damping ratios and mode shapes")
    _facility_argument(modal)
    modal.add_argument("--specimen", default=None, metavar="FILE.toml",
                       help="a specimen file ([specimen]) on the top plate: the coupled modes")
    modal.add_argument("--drive", choices=DRIVES, default=DEFAULT_DRIVE,
                       help=f"'force' or 'stroke' (the same modes: the open-loop facility; default "
                            f"{DEFAULT_DRIVE}), "
                            "'servo' (the closed loop: valve, chambers, digital controller)")
    modal.set_defaults(func=_modes)

    frf = commands.add_parser("frf", parents=[after_command],
                              help="frequency response per reference acceleration of the linearised drive")
    _facility_argument(frf)
    _specimen_option(frf)
    frf.add_argument("--drive", choices=DRIVES, default=None,
                     help=f"the drive (default {DEFAULT_DRIVE}; with --measured the facility's servo loop where it "
                          "has a [servo])")
    frf.add_argument("--output", default=None,
                     help="the response: table_acceleration (default), stroke, or a channel name "
                          "(Q1, B_acc_x, valve_command ...)")
    frf.add_argument("--f-min", type=POSITIVE, default=0.5, help="lowest frequency [Hz] (default 0.5)")
    frf.add_argument("--f-max", type=POSITIVE, default=30.0, help="highest frequency [Hz] (default 30)")
    frf.add_argument("--points", type=_number(2, MAX_FRF_POINTS, include_low=True, include_high=True, integer=True),
                     default=200, help=f"log-spaced frequencies, at most {MAX_FRF_POINTS} (default 200)")
    frf.add_argument("--measured", default=None, metavar="FILE",
                     help="a test's measurement CSV with 't', 'reference_stroke' and 'Q4' columns: its H1 (Q4 per "
                          "reference_stroke, Welch) over --f-min..--f-max with coherence, beside the twin's")
    _map_option(frf)
    frf.add_argument("--plots", action="store_true", help="also write a Bode plot PNG to OUT")
    frf.add_argument("--out", default="twin-results", help="output folder of --plots")
    frf.set_defaults(func=_frf)

    fmu = commands.add_parser("fmu", parents=[after_command],
                              help="write an FMI 2.0 co-simulation FMU of the twin (pythonfmu; runs in the host's Python)")
    _facility_argument(fmu)
    _specimen_option(fmu)
    fmu.add_argument("--drive", choices=DRIVES, default=DEFAULT_DRIVE,
                     help=f"the drive (default {DEFAULT_DRIVE}); its input: reference_acceleration [m/s^2] (stroke, "
                          "servo) or actuator_force [N] (force)")
    fmu.add_argument("--outputs", default=None, metavar="A,B,...",
                     help="comma-separated channel names (default: Q1..Q4, table_acc_x and the sensors' channels)")
    fmu.add_argument("path", metavar="OUT.fmu", help="the FMU file to write")
    fmu.set_defaults(func=_fmu)

    view = commands.add_parser("view", parents=[after_command],
                                  help="the facility in meshcat: live on 127.0.0.1, or --html FILE")
    _facility_and_record(view)
    view.add_argument("--animate", action="store_true", help="run the bundled record and animate it")
    view.add_argument("--t-end", type=POSITIVE, default=None, help="end of the run [s]")
    view.add_argument("--html", default=None, help="write one offline HTML file instead of serving")
    view.add_argument("--exaggeration", type=POSITIVE, default=None,
                      help="factor on the reaction mass's motion (the table strokes at true scale; "
                           "default the viewer's)")
    view.add_argument("--duration", type=POSITIVE, default=None, help="serve this long [s] (default: until Ctrl-C)")
    _specimen_option(view)
    view.add_argument("--drift-exaggeration", type=POSITIVE, default=None,
                      help="factor on a specimen's drifts in the drawing [-] (default the viewer's)")
    view.set_defaults(func=_view)

    est = commands.add_parser("estimate", parents=[after_command],
                              help="estimate the soil and the states from measured channels (Kalman filter + smoother)")
    est.add_argument("measurements", nargs="?", default=None,
                     help="CSV of measured channels ('t [s]', 'A_acc_x [m/s^2]', 'Q4 [mm]', ...), or a lab's TDMS, "
                          "HDF5, MATLAB .mat (v5, v7.3, dSPACE ControlDesk) or CSV read through --map")
    est.add_argument("--measurements", dest="measurements_option", default=None, metavar="FILE",
                     help="the same file as an option (as twin identify takes it)")
    _map_option(est)
    _facility_and_record(est)
    _specimen_option(est)
    est.add_argument("--parameters", default=",".join(default_of(estimate, "parameters")),
                     help="comma-separated parameters: the soil's (twin.analysis.calibration.soil_variant's names) "
                          "and payload_mass [kg], the rigid payload's mass (twin.specimens.with_payload_mass)")
    est.add_argument("--no-smoother", action="store_true", help="filtered states only (no RTS smoother)")
    est.add_argument("--input", choices=("drive", "actuator_force"), default=default_of(estimate, "input"),
                     help="what drives the model: the record's --drive (default) or the measured actuator_force "
                          "channel (the model then without its oil column; the channel is not also a measurement; "
                          "needed with --drive servo: the servo's hydraulics are inside the measured force)")
    est.add_argument("--out", default="twin-estimate",
                     help="output folder: response.csv, summary.json, estimate.json and the estimated facility's "
                          "file facility.toml (with facility.urdf; --facility OUT/facility.toml reads it)")
    est.add_argument("--plots", action="store_true", help="also write PNG plots to OUT/plots")
    est.set_defaults(func=_estimate)

    from .live import DEFAULT_PARAMETERS, EXIT_CODES, FAULT_KINDS

    codes = ", ".join(f"{code} {reason.replace('_', ' ')}" for reason, code in EXIT_CODES.items())
    live = commands.add_parser(
        "live", parents=[after_command], help="the twin beside a running test, fed by its data stream",
        description="Keep the twin's estimate current from a data stream (TCP text lines: a measurement CSV's "
                    "header, then one sample a line) and forecast the rest of the test; the outputs in --out are "
                    f"written as they go. Exit codes: {codes} (Ctrl-C or SIGTERM), 2 bad input; the outputs "
                    "complete every time.")
    _facility_and_record(live, None, "default: the test's drive, servo when the facility has a [servo], else "
                                     "stroke")
    _specimen_option(live)
    live.add_argument("--parameters", default=None,
                      help="comma-separated parameters to estimate (soil factors of twin.calibrate; payload_mass [kg]; "
                           f"default: those of {','.join(DEFAULT_PARAMETERS)} the facility has)")
    live.add_argument("--input", choices=("drive", "actuator_force"), default=None,
                      help="what drives the estimator's model: the record's --drive or the streamed actuator_force "
                           "channel (default: the channel with --drive servo when the stream has it, else the drive)")
    live.add_argument("--listen", default=None, metavar="HOST:PORT",
                      help="listen for the stream's TCP connections there (port 0: a free one, printed)")
    live.add_argument("--follow", default=None, metavar="FILE.csv",
                      help="instead of --listen: a measurement CSV another program is still appending to")
    _map_option(live)
    live.add_argument("--http", default=None, metavar="HOST:PORT",
                      help="also serve the dashboard there (GET / the page, /status, /history)")
    live.add_argument("--out", default="twin-live",
                      help="output folder: received.csv, estimates.csv, alarms.jsonl, session.json, facility.toml")
    live.add_argument("--idle-timeout", type=POSITIVE, default=None, metavar="S",
                      help="end after S seconds without a line (counted from the first; default: wait)")
    live.add_argument("--noise", default=None, metavar="CH=SIGMA,...",
                      help="measurement noise (standard deviation, SI) of channels; others are estimated from the data")
    live.add_argument("--no-forecast", action="store_true", help="no forecasts and alarms (the estimate only)")
    live.set_defaults(func=_live)

    send = commands.add_parser("replay", parents=[after_command],
                               help="stream a measurement CSV (or a run's response.csv) to a twin live session",
                               description="The data stream's other side: the file's samples sent over TCP as "
                                           "twin live reads them, at the data's pace (or --speed times faster).")
    send.add_argument("file", help="measurement CSV or response.csv ('t [s]', 'A_acc_x [m/s^2]', ...)")
    send.add_argument("--to", required=True, metavar="HOST:PORT", help="where twin live --listen listens")
    send.add_argument("--channels", default=None, metavar="A,B,...", help="the columns to send (default all)")
    send.add_argument("--noise", type=_number(include_low=True), default=0.0,
                      help="Gaussian noise, a share of each channel's RMS [-] (default 0)")
    send.add_argument("--seed", type=int, default=None, help="the noise's seed")
    send.add_argument("--speed", type=POSITIVE, default=1.0, help="times real time (default 1)")
    send.add_argument("--t-end", type=POSITIVE, default=None, help="last data time sent [s]")
    send.add_argument("--faults", default=None, metavar="KIND@T[:S],...",
                      help=f"faults to inject, KIND one of {', '.join(FAULT_KINDS)}: malformed@T a line that is no "
                           "sample before the sample at data time T, pause@T:S no line for S seconds, drop@T:S the "
                           "connection closed and reopened S seconds later (header again)")
    send.set_defaults(func=_replay)

    iterate = commands.add_parser("compensate", parents=[after_command],
                                  help="drive-signal iteration: the drive that makes the table reproduce the record")
    _facility_argument(iterate)
    iterate.add_argument("--record", default=None, help="PEER .AT2 or two-column file (default: El Centro 1940)")
    iterate.add_argument("--scale", type=POSITIVE, default=default_of(simulate, "scale"),
                         help="factor on the record's acceleration")
    iterate.add_argument("--drive", choices=DRIVES, default=default_of(compensate, "drive"),
                         help=f"the drive (default {default_of(compensate, 'drive')})")
    _specimen_option(iterate)
    budget = default_of(compensate, "max_iterations")
    iterate.add_argument("--max-iterations", type=_number(1, include_low=True, integer=True), default=budget,
                         action=_GivenOption, help=f"compensated runs at most (default {budget})")
    iterate.add_argument("--iterations", type=_number(1, include_low=True, integer=True), dest="max_iterations", action=_DeprecatedOption,
                         help="deprecated name of --max-iterations")
    iterate.add_argument("--tol", type=_number(include_low=True), default=default_of(compensate, "tol"),
                         help=f"stop at this normalised RMS error (default {default_of(compensate, 'tol'):g})")
    iterate.add_argument("--gain", type=POSITIVE, default=default_of(compensate, "gain"),
                         help=f"alpha of the update (default {default_of(compensate, 'gain'):g})")
    iterate.add_argument("--identification", choices=("noise", "linear"), default=default_of(compensate, "identification"),
                         help="the FRF from a low-level noise run of the twin (default) or from its linear model")
    iterate.add_argument("--out", default="twin-compensation",
                         help="output folder: drive.AT2, drive.csv, history.csv, plots/")
    iterate.add_argument("--no-plots", action="store_true", help="do not write the PNG plots")
    iterate.set_defaults(func=_compensate)

    ident = commands.add_parser("identify", parents=[after_command],
                                help="identify servo-loop parameters from a test's measured command and responses")
    _facility_argument(ident)
    _specimen_option(ident)
    ident.add_argument("--measurements", required=True, metavar="FILE",
                       help="the test's CSV: 't', 'reference_stroke' (the command), 'Q4' and optionally "
                            "'table_acc_x', 'actuator_force', 'pressure_a', 'pressure_b' (units in the header), or a "
                            "lab's file read through --map")
    _map_option(ident)
    ident.add_argument("--parameters", required=True,
                       help="comma-separated names as the facility file spells them (displacement_gain, "
                            "valve_time_constant, flow_gain, bulk_modulus, leakage, valve_delay, ...), payload_mass, "
                            "and '<channel>:gain' (a sensor's calibration factor, e.g. Q4:gain; not written into "
                            "the facility)")
    band = default_of(identify, "band")
    ident.add_argument("--band", default=f"{band[0]:g},{band[1]:g}", metavar="LOW,HIGH",
                       help=f"the band fitted [Hz] (default {band[0]:g},{band[1]:g})")
    ident.add_argument("--outputs", default=None, metavar="A,B",
                       help="the responses fitted (default every one of Q4, table_acc_x, actuator_force, "
                            "pressure_a, pressure_b in the file)")
    ident.add_argument("--no-check", action="store_true",
                       help="skip the time-domain check (runs of the nominal and identified twin under the command)")
    ident.add_argument("--out", default="twin-identify",
                       help="output folder: identified.toml (with identified.urdf; the next --facility), "
                            "identification.json")
    ident.add_argument("--plots", action="store_true",
                       help="also write OUT/frf_<channel>.png: measured, nominal and identified FRFs")
    ident.set_defaults(func=_identify)
    return parser


_BASELINES = {"polynomial": "polynomial", "none": None}


class _DeprecatedOption(argparse.Action):
    """An old option name: stored under the new one's ``dest``, with a warning naming the new one."""

    def __call__(self, parser, namespace, values, option_string=None):
        _one_name(parser, namespace, self.dest, option_string)
        print(f"twin: {option_string} is deprecated; use --{self.dest.replace('_', '-')}", file=sys.stderr)
        setattr(namespace, self.dest, values)


class _GivenOption(argparse.Action):
    """A stored option whose deprecated name (`_DeprecatedOption`) is refused beside it."""

    def __call__(self, parser, namespace, values, option_string=None):
        _one_name(parser, namespace, self.dest, option_string)
        setattr(namespace, self.dest, values)


def _one_name(parser, namespace, dest, option):
    """Refuse ``option`` when another name of ``dest``'s option came before it (which was meant?)."""
    first = vars(namespace).setdefault("_given", {}).setdefault(dest, option)
    if first != option:
        new = "--" + dest.replace("_", "-")
        parser.error(f"{first} and {option}: give one ({first if option == new else option} is the deprecated name "
                     f"of {new})")


def _check_folder(folder, option):
    """Refuse ``option``'s ``folder`` (made when missing) before anything runs: empty (an unset
    variable, not the current folder), a file, below a file, or not writable."""
    if not str(folder).strip():
        raise ValueError(f"{option} {str(folder)!r}: an empty path; give the folder (. for the current one)")
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"{option} {folder}: is a file, not a folder")
    existing = folder
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise ValueError(f"{option} {folder}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {folder}: {existing} is not writable")


def _number(low=0.0, high=math.inf, *, include_low=False, include_high=False, integer=False):
    """An option's type: a finite number (``integer``: a whole one) in (low, high), low included
    with ``include_low``, high with ``include_high``; argparse names the option with the message."""
    kind = "a whole number" if integer else "a finite number"
    bounds = f"{'>=' if include_low else '>'} {low:g}" + (
        "" if high == math.inf else f" and {'<=' if include_high else '<'} {high:g}")

    def convert(text):
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {kind}") from None
        if not (math.isfinite(value) and (value >= low if include_low else value > low)
                and (value <= high if include_high else value < high)):
            raise argparse.ArgumentTypeError(f"{text!r}: expected {kind} {bounds}")
        return value

    convert.__name__ = "integer" if integer else "number"
    return convert


POSITIVE = _number()


def _with_specimen(facility, path):
    """``facility`` with the specimen of the file at ``path`` (None: as it is)."""
    if path is None:
        return facility
    try:
        return facility.with_specimen(read_specimen(path))
    except FacilityError as err:
        message = str(err)
        raise FacilityError(message if message.startswith(str(path)) else f"{path}: {message}") from None


def _specimen_option(command):
    """``--specimen``: a specimen file on the top plate, for every command that runs a facility."""
    command.add_argument("--specimen", default=None, metavar="FILE.toml",
                         help="a specimen file ([specimen]) on the top plate in place of the payload")


def _map_option(command):
    """``--map``: the channel map of every command that reads measurements."""
    command.add_argument("--map", default=None, metavar="MAP.toml",
                         help="channel map: per lab channel its twin channel, unit, gain, offset and time base "
                              "(twin.channel_maps)")


def _facility_argument(command):
    command.add_argument("--facility", default="eucentre",
                         help=f"a bundled facility ({', '.join(bundled_facilities())}) or a facility TOML file")


def _facility_and_record(command, drive_default: str | None = DEFAULT_DRIVE,
                         default_note: str = f"default {DEFAULT_DRIVE}"):
    _facility_argument(command)
    command.add_argument("--record", default=None, help="PEER .AT2 or two-column file (default: El Centro 1940)")
    command.add_argument("--drive", choices=DRIVES, default=drive_default,
                         help="'stroke': the piston follows the reference stroke through the oil column; "
                              "'force': the table's mass times the reference acceleration; "
                              "'servo': the closed servo-hydraulic loop of the facility's [servo] (valve, "
                              f"chambers, controller); {default_note}")
    command.add_argument("--scale", type=POSITIVE, default=default_of(simulate, "scale"),
                         help="factor on the record's acceleration")


def main(argv=None) -> int:
    """Run the ``twin`` command on `argv` (default: ``sys.argv[1:]``); the exit code (a bad
    option too: argparse's message names it; ``--help`` and ``--version`` exit)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exit_:
        if exit_.code in (0, None):
            raise
        return 2
    try:
        return args.func(args)
    except (FacilityError, RecordError, ValueError, OSError) as err:
        print(f"twin: error: {err}", file=sys.stderr)
        return 2
    except Exception as err:
        if isinstance(err, RuntimeError) and str(err).startswith((INTEGRATION_FAILED, END_CAP)):
            print(f"twin: run failed: {err}", file=sys.stderr)  # nothing was written
            return 3
        if args.debug:
            traceback.print_exc()
        hint = "" if args.debug else "; rerun with --debug for the traceback"
        message = str(err).splitlines()[0] if str(err) else ""
        print(f"twin: internal error ({type(err).__name__}: {message}): this is a bug in twin, "
              f"please report it with the command line{hint}", file=sys.stderr)
        return 4


if __name__ == "__main__":
    sys.exit(main())
