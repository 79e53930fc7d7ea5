"""The twin as an FMU (twin.fmu): built by `twin.build_fmu`, stepped by an independent FMI master
(FMPy) at 1 ms, against `twin.simulate` of the same input.

Without input derivatives the FMU follows its ``reference_acceleration`` one communication step
late (`twin.fmu.stepper`), so "the same input" for `twin.simulate` is `twin.fmu.followed_record`
of the values FMPy hands it: FMPy interpolates its input signal linearly to the communication
points, and the record route's acceleration is linear between those points too. With them
(FMPy's ``set_input_derivatives=True``) it follows the line through each point's value with its
slope, and "the same input" is the record itself (its samples fall on the communication points).
Without derivatives both routes integrate the same piecewise-linear reference with the same
Dormand-Prince steps between the same points (the FMU one communication step a call, the
servo's controller carried across calls): they differ by round-off only (1e-12 of a peak
measured). With them the FMU steps every 1 ms, `twin.simulate` between the record's samples:
they differ by their integrators' tolerance (1e-9 to 1e-8 of the peaks at rtol 1e-9, the
signal's hair of a shift, `HAIR`). The bar, 1e-6 of each output's peak, leaves room for that and
for the rounding of a time that falls on a sample in one route and a hair off it in the other; a
reading one step late, or with the slope before a sample, misses it by 1e-3 to 5e-2.
"""
import ctypes

import numpy as np
import pytest

import twin
from conftest import SHARED_RECORDS
from twin.force_elements import soil_variant
from twin.fmu import TwinStepper, build_fmu, default_outputs, followed_record
from twin.fmu.build import shim_library
from twin.records import el_centro, read_record
from twin.servo import event_grid
from twin.specimens import with_payload_mass

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")

STEP = 1e-3  # the communication step [s]
EXCERPT = (1.0, 3.0)  # of El Centro 1940 [s]: its strong motion starts here
# FMPy (0.3.22) sends at a communication point that is a sample of its signal the slope of the
# segment before it (and 0 at the first): the signal's times a hair early make it the slope after
# it, which the FMU follows over the step. The values then lead by the hair: u' HAIR, 1e-10 of
# the peak.
HAIR = 1e-9 * STEP  # [s]
derivatives = pytest.mark.skipif(shim_library() is None, reason="twin's FMU shim is not installed")


def window(record, start, end, name=""):
    """The samples of ``record`` from ``start`` to ``end`` [s], a Record from t = 0."""
    keep = (record.t >= start - 1e-9) & (record.t <= end + 1e-9)
    return twin.Record(record.dt, record.acc[keep], name=name)


@pytest.fixture(scope="module")
def excerpt():
    """(t, acc) of the excerpt at the record's samples, from t = 0 [s, m/s^2]."""
    record = window(el_centro(), *EXCERPT)
    return record.t, record.acc


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """drive -> (path, outputs) of an FMU of the EUCENTRE facility (with input derivatives where
    the shim is installed), built at first use."""
    built = {}
    facility = twin.Facility.eucentre()

    def fmu(drive):
        if drive not in built:
            outputs = default_outputs(facility) + ["actuator_force", "reference_stroke"]
            if drive == "servo":
                outputs += ["pressure_a", "valve_command"]
            path = build_fmu(facility, tmp_path_factory.mktemp("fmu") / f"{drive}.fmu", drive=drive, outputs=outputs,
                             input_derivatives=shim_library() is not None)
            built[drive] = path, outputs
        return built[drive]
    return fmu


def fmpy_run(path, t, values, stop, start_values=None, name="reference_acceleration", derivatives=False, rtol=None):
    t = np.asarray(t, dtype=float) - (HAIR if derivatives else 0.0)
    signal = np.array(list(zip(t, values)), dtype=[("time", float), (name, float)])
    return fmpy.simulate_fmu(str(path), start_time=0.0, stop_time=stop, step_size=STEP, output_interval=STEP,
                             input=signal, start_values=start_values or {}, set_input_derivatives=derivatives,
                             relative_tolerance=rtol)


def off_ticks(facility, times, got, expected, name):
    """``got`` and ``expected`` without the communication points that are controller ticks, for
    ``valve_command``. There (every 0.125 s at 1024 Hz and 1 ms) the FMU has not run that tick
    yet: its jerk feed-forward reads the reference's slope after the point too, the next step's
    input. It shows the tick before's command, which no sample of the record route shows;
    compared elsewhere."""
    if name != "valve_command":
        return got, expected
    rate = facility.servo.controller_rate
    on_tick = np.abs(times * rate - np.round(times * rate)) < 1e-9
    eighths = {round(k / 8, 9) for k in range(int(times[-1] * 8 + 1e-9) + 1)}  # the ticks on the 1 ms grid
    assert np.count_nonzero(on_tick) == len(eighths & {round(float(x), 9) for x in times})
    return got[~on_tick], expected[~on_tick]


def assert_reproduces(facility, out, result, outputs, n, where, bar=1e-6):
    """The FMU's outputs at the communication points that are ``result``'s samples (all of them
    on the communication grid, or every k-th) equal its channels within ``bar`` of each peak."""
    times = np.arange(n + 1) * STEP
    assert np.allclose(out["time"], times, rtol=0, atol=1e-12)
    stride = int(round((result.t[1] - result.t[0]) / STEP))
    times, rows = times[::stride], slice(None, None, stride)
    channels = result.channels()
    errors = {}
    for name in outputs:
        got, expected = off_ticks(facility, times, out[name][rows], channels[name][0][: times.size], name)
        errors[name] = np.abs(got - expected).max() / np.abs(expected).max()
    assert max(errors.values()) < bar, (where, errors)


@pytest.mark.parametrize("drive", ["stroke", "servo"])
def test_fmpy_reproduces_simulate(drive, excerpt, fmus):
    facility = twin.Facility.eucentre()
    path, outputs = fmus(drive)
    t, acc = excerpt
    stop = float(t[-1])
    out = fmpy_run(path, t, acc, stop)
    n = int(round(stop / STEP))
    given = np.interp(np.arange(n) * STEP, t, acc)  # what FMPy set at each doStep
    result = twin.simulate(facility, followed_record(given, STEP), drive=drive, baseline=None)
    assert_reproduces(facility, out, result, outputs, n, drive)


# Strong-motion excerpts of two records whose samples fall on the 1 ms grid: El Centro 1940
# (dt 0.01 s, bundled) and Loma Prieta 1989 at Corralitos (dt 0.005 s, PGA 0.64 g at 2.6 s; one
# of the shared PEER files, tests/test_records.py, skipped when they are absent).
RECORDS = {"el_centro": (None, (1.0, 2.0)), "loma_prieta": ("RSN753_LOMAP_CLS000-hor1.AT2", (2.25, 2.75))}


@derivatives
@pytest.mark.parametrize("key", RECORDS)
@pytest.mark.parametrize("drive", ["stroke", "servo"])
def test_fmpy_with_derivatives_reproduces_simulate_of_the_record(drive, key, fmus):
    file, (start, end) = RECORDS[key]
    if file is not None and not (SHARED_RECORDS / file).is_file():
        pytest.skip(f"{SHARED_RECORDS / file} is absent")
    record = window(el_centro() if file is None else read_record(SHARED_RECORDS / file), start, end, key)
    facility = twin.Facility.eucentre()
    path, outputs = fmus(drive)
    assert fmpy.read_model_description(str(path)).coSimulation.canInterpolateInputs
    # both at rtol 1e-9 (the FMU takes the master's tolerance): at twin.simulate's default 1e-6 its
    # own integration error is 1e-6 to 5e-6 of the peaks on these excerpts (stroke drive), as far
    # from the FMU's as the bar; at 1e-9 they agree to 1e-9-1e-8 (measured 1.4e-8 at worst), within 1e-7
    out = fmpy_run(path, record.t, record.acc, record.duration, derivatives=True, rtol=1e-9)
    result = twin.simulate(facility, record, drive=drive, baseline=None, rtol=1e-9)
    assert_reproduces(facility, out, result, outputs, int(round(record.duration / STEP)), (drive, key), bar=1e-7)


@derivatives
def test_derivatives_on_some_steps_only(fmus, tmp_path):
    # FMPy's own FMI calls, a master that gives the slope on a ramp's steps and none on the hold
    # after it: the FMU takes slope 0 there (the value held), which is the hold's own, so the run
    # is `twin.simulate`'s of the ramp-and-hold. Kept slopes, or a reading one step late, would
    # overshoot the hold.
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import (FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2Integer,
                           fmi2Real, fmi2ValueReference)
    from fmpy.logging import addLoggerProxy

    facility = twin.Facility.eucentre()
    path, outputs = fmus("stroke")
    description = fmpy.read_model_description(str(path))
    reference = {v.name: v.valueReference for v in description.modelVariables}
    u_vr, q4_vr = reference["reference_acceleration"], reference["Q4"]
    folder = fmpy.extract(str(path), unzipdir=str(tmp_path / "unzipped"))
    n, ramp, peak = 60, 30, 2.0  # steps, of them on the ramp, its end's acceleration [m/s^2]
    acc = peak * np.minimum(np.arange(n + 1), ramp) / ramp

    logged = []  # the FMU's messages to this master: (status, text)
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, category, text: logged.append((status, text)))
    callbacks.allocateMemory, callbacks.freeMemory = defaultCallbacks.allocateMemory, defaultCallbacks.freeMemory
    addLoggerProxy(ctypes.byref(callbacks))

    def instance(name):
        fmu = FMU2Slave(guid=description.guid, unzipDirectory=folder,
                        modelIdentifier=description.coSimulation.modelIdentifier, instanceName=name)
        fmu.instantiate(callbacks=callbacks, loggingOn=True)
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        return fmu

    def set_slope(fmu, slope):
        fmu.fmi2SetRealInputDerivatives(fmu.component, (fmi2ValueReference * 1)(u_vr), 1, (fmi2Integer * 1)(1),
                                        (fmi2Real * 1)(slope))

    fmu = instance("some slopes")
    q4 = [fmu.getReal([q4_vr])[0]]
    for k in range(n):
        fmu.setReal([u_vr], [acc[k]])
        if k < ramp:
            set_slope(fmu, (acc[k + 1] - acc[k]) / STEP)
        fmu.doStep(k * STEP, STEP)
        q4.append(fmu.getReal([q4_vr])[0])
    fmu.terminate()
    fmu.freeInstance()
    expected = twin.simulate(facility, twin.Record(STEP, acc), baseline=None).channels()["Q4"][0]
    assert np.abs(np.array(q4) - expected).max() < 1e-6 * np.abs(expected).max()

    # the first step without a slope: the run reads its input one step late, a slope later fails
    # the step (fmi2Discard: the slave raises nothing into pythonfmu's binary, twin.fmu.slave), and
    # every step after it
    fmu = instance("late slope")
    fmu.setReal([u_vr], [0.0])
    fmu.doStep(0.0, STEP)
    set_slope(fmu, 1.0)
    for t in (STEP, STEP):
        with pytest.raises(FMICallException, match="fmi2DoStep failed with status 2"):
            fmu.doStep(t, STEP)
    errors = [text.decode() for status, text in logged if status == 3]  # fmi2Error
    assert len(errors) == 2 and all("one step late since its first step came without one" in e for e in errors), errors
    fmu.freeInstance()


def test_parameters_apply_at_initialisation(excerpt, tmp_path):
    # One FMU run twice in one process (pythonfmu's loader runs its script again: see
    # twin.fmu.slave.hold_namespace), with its parameters' start values and with others; pythonfmu's
    # binaries as they are (no shim).
    facility = twin.Facility.eucentre()
    path = build_fmu(facility, tmp_path / "soil.fmu", outputs=["Q1", "table_acc_x"], input_derivatives=False)
    assert not fmpy.read_model_description(str(path)).coSimulation.canInterpolateInputs
    t, acc = excerpt
    stop = 0.2
    n = int(round(stop / STEP))
    record = followed_record(np.interp(np.arange(n) * STEP, t, acc), STEP)
    factors = {"horizontal_stiffness": 1.5, "payload_mass": 0.5 * facility.payload.mass}
    varied = with_payload_mass(soil_variant(facility, {"horizontal_stiffness": 1.5}), factors["payload_mass"])
    for start_values, model in (({}, facility), (factors, varied)):
        out = fmpy_run(path, t, acc, stop, start_values=start_values)
        result = twin.simulate(model, record, baseline=None)
        for name in ("Q1", "table_acc_x"):
            expected = result.channels()[name][0]
            assert np.abs(out[name] - expected).max() < 1e-6 * np.abs(expected).max(), (start_values, name)


def test_force_drive_holds_its_input(tmp_path):
    # A constant command: the zero-order hold of the FMU's force drive and the record route's
    # piecewise-linear F_cmd = m_II a_ref are the same force.
    facility = twin.Facility.eucentre()
    force = 2e5  # [N]
    path = build_fmu(facility, tmp_path / "force.fmu", drive="force", outputs=["Q4", "table_acc_x"])
    out = fmpy_run(path, [0.0, 1.0], [force, force], 0.15, name="actuator_force")
    record = twin.Record(STEP, np.full(151, force / facility.table_mass))
    result = twin.simulate(facility, record, drive="force", baseline=None)
    for name in ("Q4", "table_acc_x"):
        expected = result.channels()[name][0]
        # from t = 0+ on (at t = 0 the FMU shows the state before the first step's force)
        assert np.abs(out[name][1:] - expected[1:]).max() < 1e-9 * np.abs(expected).max(), name


def test_refusals(tmp_path, capsys):
    facility = twin.Facility.eucentre()
    with pytest.raises(ValueError, match="no channel 'Q9'"):
        build_fmu(facility, tmp_path / "a.fmu", outputs=["Q1", "Q9"])
    with pytest.raises(ValueError, match="'actuator_force' is the force drive's input"):
        build_fmu(facility, tmp_path / "b.fmu", drive="force", outputs=["Q1", "actuator_force"])
    with pytest.raises(ValueError, match="must stay"):
        stepper = TwinStepper(facility, "stroke", ["Q1"])
        stepper.advance(0.0, STEP)
        stepper.advance(0.0, 2 * STEP)
    with pytest.raises(ValueError, match="one step late since its first step came without one"):
        stepper.advance(0.0, STEP, slope=1.0)
    with pytest.raises(ValueError, match="takes no derivative"):
        TwinStepper(facility, "force", ["Q1"]).advance(0.0, STEP, slope=1.0)
    with pytest.raises(ValueError, match="takes no derivative"):
        build_fmu(facility, tmp_path / "d.fmu", drive="force", input_derivatives=True)
    from twin.cli import main

    assert main(["fmu", "--outputs", "Q1,nope", str(tmp_path / "c.fmu")]) == 2
    assert "no channel 'nope'" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_event_grid_in_pieces_is_the_runs():
    # The servo's events of a run, found piece by piece as the FMU steps (ticks numbered from
    # t = 0, those at a piece's end left to the next piece), are the whole run's.
    t = np.arange(101) * STEP  # 0.1 s: no tick and no command lands on its end
    rate, delay = 1024.0, 3.3e-4
    whole = event_grid(t, rate, delay)
    pieces = [event_grid(t[i:i + 2], rate, delay, origin=0.0, last=False) for i in range(t.size - 1)]
    joined = [np.concatenate([p[k][:-1] for p in pieces] + [pieces[-1][k][-1:]]) for k in range(4)]
    assert np.allclose(joined[0], whole[0], rtol=0, atol=1e-15)
    for k in (2, 3):  # tick and apply numbers
        assert np.array_equal(joined[k], whole[k])
