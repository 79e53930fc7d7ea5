"""Lab files through a channel map (twin.lab_files, twin.channel_maps) and the HDF5 result file.

One synthetic test — a short twin run's channels under a lab's names, stored as a data-acquisition
system would store them (volts: stored = (value in unit - offset) / gain) — written by each
format's own writer (npTDMS, h5py, scipy.io.savemat, h5py in MATLAB v7.3's layout, a ControlDesk
struct in v5 and v7.3, a CSV at 17 digits). Read back through one map, every file must give the
run's SI arrays: stored float64 round trips exactly, so the only error is the calibration's
rounding, (gain * stored + offset) * factor, a few ulp of the peak: 1e-12 of the peak bounds it.
The estimator is a smooth function of its data: inputs that agree to ~1e-15 give parameters
that agree far inside 1e-9.
"""
import datetime

import h5py
import numpy as np
import pytest
import scipy.io
from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

import twin
from twin.channel_maps import ChannelMap, read_channel_map
from twin.cli import main
from twin.measurements import MeasurementError

# lab name -> (twin channel, unit, gain [unit/V], offset [unit]); the stored values are volts
LAB = {
    "ACC_RM_N_X": ("A_acc_x", "g", 0.25, 0.01),
    "ACC_RM_N_Y": ("A_acc_y", "g", 0.25, -0.02),
    "ACC_TB_X": ("B_acc_x", "m/s^2", 2.0, 0.0),
    "ACC_TB_Y": ("B_acc_y", "cm/s^2", 50.0, 3.0),
    "LVDT_1": ("Q4", "mm", 25.0, -1.5),
}
MAP = "\n".join(f'[channels.{lab}]\nchannel = "{c}"\nunit = "{u}"\ngain = {g!r}\noffset = {o!r}\n'
                for lab, (c, u, g, o) in LAB.items())
FORMATS = ("tdms", "hdf5", "mat5", "mat73", "controldesk5", "controldesk73", "csv")
# the short estimate: two soil factors, no tuning or smoother (each format runs it once)
ESTIMATE = dict(parameters=["horizontal_stiffness", "vertical_stiffness"], tune=False, smoother=False,
                noise={"A_acc_x": 0.01, "A_acc_y": 0.01, "B_acc_x": 0.01, "B_acc_y": 0.01, "Q4": 1e-5})


@pytest.fixture(scope="module")
def run():
    """0.8 s of El Centro's strong motion on a facility whose soil is off the nominal (the
    estimate moves to 1.2993 and 0.8007 from 1: it depends on the data)."""
    facility = twin.Facility.eucentre()
    full = twin.el_centro()
    record = twin.Record(dt=full.dt, acc=full.acc[200:280], name="El Centro, 2.0-2.8 s")
    truth = twin.force_elements.soil_variant(facility, {"horizontal_stiffness": 1.3, "vertical_stiffness": 0.8})
    result = twin.simulate(truth, record)
    channels = result.channels()
    si = {c: channels[c][0] for c, *_ in LAB.values()}
    stored = {lab: (si[c] / twin.units.unit(u).factor - o) / g for lab, (c, u, g, o) in LAB.items()}
    return facility, record, result, si, stored


@pytest.fixture(scope="module")
def files(run, tmp_path_factory):
    _, _, result, _, stored = run
    folder = tmp_path_factory.mktemp("lab")
    (folder / "map.toml").write_text(MAP)
    t = result.t
    paths = {name: folder / f"{name}{suffix}" for name, suffix in
             zip(FORMATS, (".tdms", ".h5", ".mat", ".mat", ".mat", ".mat", ".csv"))}
    write_tdms(paths["tdms"], t, stored)
    with h5py.File(paths["hdf5"], "w") as f:
        f.create_dataset("run_1/t", data=t).attrs["unit"] = "s"
        for lab, values in stored.items():
            f.create_dataset(f"run_1/{lab}", data=values).attrs["unit"] = "V"
    scipy.io.savemat(paths["mat5"], {"t": t, **stored})
    write_mat73(paths["mat73"], {"t": t, **stored})
    scipy.io.savemat(paths["controldesk5"], {"exp_01": controldesk(t, stored, struct_array=True)})
    write_mat73(paths["controldesk73"], {"exp_01": controldesk(t, stored)})
    header = ",".join(["t [s]"] + [f"{lab} [V]" for lab in stored])
    np.savetxt(paths["csv"], np.column_stack([t, *stored.values()]), delimiter=",", header=header, comments="",
               fmt="%.17g")
    return folder, paths


def write_tdms(path, t, stored, start=0.0):
    """LabVIEW's layout: a group per sensor kind, the waveform's time in its properties."""
    groups = {"Accelerometers": [k for k in stored if k.startswith("ACC")], "Displacements": ["LVDT_1"]}
    objects = [RootObject({"name": "synthetic test"})]
    for group, labs in groups.items():
        objects.append(GroupObject(group))
        objects += [ChannelObject(group, lab, stored[lab], properties={
            "unit_string": "V", "wf_increment": float(t[1] - t[0]), "wf_start_offset": start}) for lab in labs]
    with TdmsWriter(path) as writer:
        writer.write_segment(objects)


def controldesk(t, stored, struct_array=False):
    """A dSPACE ControlDesk run: X the time, Y the signals, every Name ``In1`` (the port), the
    signal known by its Path (one Path ending in the Name, as some exports write it)."""
    entries = [{"Name": "In1", "Type": "Value", "Raster": "Periodic Task 1", "Unit": "V", "Data": values,
                "Path": f"Model Root/Sensors/{lab}" + ("/In1" if lab == "LVDT_1" else "")}
               for lab, values in stored.items()]
    x = {"Name": "Time", "Type": "Time", "Raster": "Periodic Task 1", "Unit": "s", "Data": t}
    if not struct_array:
        return {"X": x, "Y": entries}
    y = np.zeros((1, len(entries)), dtype=[(k, object) for k in entries[0]])  # a 1 x K struct array
    for k, entry in enumerate(entries):
        for key, value in entry.items():
            y[0, k][key] = value
    return {"X": x, "Y": y}


def write_mat73(path, variables):
    """MATLAB v7.3's layout, written here with h5py: a 512-byte userblock with MATLAB's header,
    arrays transposed (a 1 x n row stored as (n, 1)) with a MATLAB_class, char as uint16, a
    struct a group, a 1 x K struct array a group of (K, 1) object references into #refs#."""
    with h5py.File(path, "w", userblock_size=512) as f:
        for name, value in variables.items():
            _mat73_value(f, f, name, value)
    stamp = datetime.datetime(2026, 1, 5, 10, 0).strftime("%a %b %d %H:%M:%S %Y")
    header = f"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: {stamp} HDF5 schema 1.00 .".encode()
    block = bytearray(512)
    block[:116] = header.ljust(116)
    block[124:128] = b"\x00\x02IM"
    with open(path, "r+b") as f:
        f.write(bytes(block))


def _mat73_value(f, group, name, value):
    if isinstance(value, dict):
        sub = group.create_group(name)
        sub.attrs["MATLAB_class"] = np.bytes_("struct")
        for key, item in value.items():
            _mat73_value(f, sub, key, item)
    elif isinstance(value, list):  # a struct array
        sub = group.create_group(name)
        sub.attrs["MATLAB_class"] = np.bytes_("struct")
        refs = f.require_group("#refs#")
        for key in value[0]:
            targets = []
            for item in value:
                label = f"r{len(refs)}"
                _mat73_value(f, refs, label, item[key])
                targets.append(refs[label].ref)
            sub.create_dataset(key, data=np.array(targets, dtype=h5py.ref_dtype).reshape(-1, 1))
    elif isinstance(value, str):
        ds = group.create_dataset(name, data=np.array([[ord(c)] for c in value], dtype=np.uint16))
        ds.attrs.update({"MATLAB_class": np.bytes_("char"), "MATLAB_int_decode": np.int32(2)})
    else:
        group.create_dataset(name, data=np.asarray(value, dtype=float).reshape(-1, 1)).attrs["MATLAB_class"] = \
            np.bytes_("double")


@pytest.mark.parametrize("name", FORMATS)
def test_every_format_reads_to_the_runs_si_arrays(run, files, name):
    _, _, result, si, _ = run
    folder, paths = files
    m = twin.read_measurements(paths[name], map=folder / "map.toml")
    np.testing.assert_allclose(m.t, result.t, rtol=0, atol=1e-12 * result.t[-1])
    assert set(m.channels) == set(si)
    for channel, values in si.items():
        np.testing.assert_allclose(m.channels[channel], values, rtol=0, atol=1e-12 * np.abs(values).max())
        assert m.units[channel] == twin.channels.channels(run[0])[channel].unit


@pytest.fixture(scope="module")
def reference_estimate(run):
    facility, record, result, si, _ = run
    measured = twin.Measurements(result.t, si, {c: "m/s^2" if c != "Q4" else "m" for c in si})
    return twin.estimate(facility, record, measured, **ESTIMATE).parameters


@pytest.mark.parametrize("name", FORMATS)
def test_every_format_gives_the_same_estimate(run, files, reference_estimate, name):
    facility, record, *_ = run
    folder, paths = files
    found = twin.estimate(facility, record, twin.read_measurements(paths[name], map=folder / "map.toml"), **ESTIMATE)
    for parameter, value in reference_estimate.items():
        assert abs(value - 1) > 0.1  # the data moved it
        assert found.parameters[parameter] == pytest.approx(value, rel=1e-9)


def _map(**changes):
    """The test's map as a dict, with lab channel -> changed entry (None: dropped)."""
    channels = {lab: {"channel": c, "unit": u, "gain": g, "offset": o} for lab, (c, u, g, o) in LAB.items()}
    for lab, entry in changes.items():
        if entry is None:
            channels.pop(lab)
        else:
            channels[lab] = {**channels.get(lab, {}), **entry}
    return {"channels": channels}


def test_refusals_name_the_channel(run, files, tmp_path):
    _, paths = files
    t = run[2].t
    with pytest.raises(MeasurementError, match=r"channel 'ACC_RM_S_X' \(C_acc_x\): the HDF5 file has no such signal"):
        twin.read_measurements(paths["hdf5"], map=_map(ACC_RM_S_X={"channel": "C_acc_x", "unit": "g"}))
    with pytest.raises(MeasurementError, match=r"channel 'LVDT_1' \(Q4\) is in 'g' \(acceleration\); the twin "
                                               r"channel is a length"):
        twin.read_measurements(paths["tdms"], map=_map(LVDT_1={"unit": "g"}))
    with pytest.raises(MeasurementError, match=r"channel 'ACC_TB_X' \(B_acc_x\): unknown unit 'furlong'"):
        twin.read_measurements(paths["csv"], map=_map(ACC_TB_X={"unit": "furlong"}))
    # a time base that does not match: another length, or a waveform the signal does not have
    slow = tmp_path / "slow.h5"
    with h5py.File(slow, "w") as f:
        f["t"], f["t_slow"] = t, t[::2]
        f["LVDT_1"] = run[4]["LVDT_1"]
        f["LVDT_slow"] = run[4]["LVDT_1"][::2]
    only = {"channels": {"LVDT_1": {"channel": "Q4", "unit": "mm", "time": "t_slow"}},
            "time": {"t_slow": {"unit": "s"}}}
    with pytest.raises(MeasurementError, match=r"channel 'LVDT_1' \(Q4\) has 80 samples, its time base 't_slow' 40: "
                                               r"the time base does not match"):
        twin.read_measurements(slow, map=only)
    with pytest.raises(MeasurementError, match=r"channel 'LVDT_1' \(Q4\): time = 'waveform', but the signal has "
                                               r"no waveform"):
        twin.read_measurements(slow, map={"channels": {"LVDT_1": {"channel": "Q4", "unit": "mm",
                                                                  "time": "waveform"}}})
    with pytest.raises(MeasurementError, match=r"channel 'LVDT_1' \(Q4\): .*time base 't_fast': the HDF5 file has "
                                               "no such"):
        twin.read_measurements(slow, map={"channels": {"LVDT_1": {"channel": "Q4", "unit": "mm", "time": "t_fast"}}})
    two_rates = {"channels": {"LVDT_1": {"channel": "Q4", "unit": "mm", "time": "t"},
                              "LVDT_slow": {"channel": "Q4_dot", "unit": "mm/s", "time": "t_slow"}},
                 "time": {"t": {}, "t_slow": {}}}
    with pytest.raises(MeasurementError, match=r"time bases 't' \(of 'LVDT_1'\) at 100 Hz and 't_slow' \(of "
                                               r"'LVDT_slow'\) at 50 Hz have different rates"):
        twin.read_measurements(slow, map=two_rates)
    with pytest.raises(MeasurementError, match=r"\[channels.LVDT_1\]: unknown key\(s\) \['scale'\]"):
        twin.read_measurements(slow, map=_map(LVDT_1={"scale": 2.0}))
    by_path = _map(**{"ACC_TB_Y": None, "Model Root/Sensors/ACC_TB_Y": dict(zip(("channel", "unit", "gain", "offset"),
                                                                           LAB["ACC_TB_Y"]))})
    m = twin.read_measurements(paths["controldesk73"], map=by_path)  # a signal by its whole Path too
    np.testing.assert_allclose(m.channels["B_acc_y"], run[3]["B_acc_y"], rtol=0,
                               atol=1e-12 * np.abs(run[3]["B_acc_y"]).max())
    with pytest.raises(MeasurementError, match=r"channel 'In1' \(C_acc_x\) is ambiguous .*'ACC_RM_N_X', 'ACC_RM_N_Y'"):
        twin.read_measurements(paths["controldesk5"], map=_map(In1={"channel": "C_acc_x", "unit": "g"}))


def test_a_trigger_offset_is_aligned_or_refused(run, tmp_path):
    """A channel whose waveform starts 5 samples after the others' time base: shifted onto it and
    every channel cut to the shared samples; half a sample: refused (nothing is interpolated)."""
    _, _, result, si, stored = run
    dt = result.t[1] - result.t[0]
    path = tmp_path / "late.h5"
    for start, fine in ((5 * dt, True), (5.5 * dt, False)):
        with h5py.File(path, "w") as f:
            f["t"] = result.t
            f["LVDT_1"] = stored["LVDT_1"]
            late = f.create_dataset("ACC_TB_X", data=stored["ACC_TB_X"][5:])
            late.attrs.update({"wf_increment": dt, "wf_start_offset": start})
        the_map = _map(**{lab: None for lab in LAB if lab not in ("LVDT_1", "ACC_TB_X")})
        the_map["channels"]["LVDT_1"]["time"] = "t"
        the_map["channels"]["ACC_TB_X"]["time"] = "waveform"
        the_map["time"] = {"t": {"unit": "s"}}
        if not fine:
            with pytest.raises(MeasurementError, match=r"time base 't' \(of 'LVDT_1'\) starts 0\.055 s \(5\.5000 "
                                                       r"samples\) before 'ACC_TB_X \(waveform\)' \(of 'ACC_TB_X'\): "
                                                       "not a whole number"):
                twin.read_measurements(path, map=the_map)
            continue
        m = twin.read_measurements(path, map=the_map)
        np.testing.assert_allclose(m.t, result.t[5:], rtol=0, atol=1e-12 * result.t[-1])
        np.testing.assert_allclose(m.channels["Q4"], si["Q4"][5:], rtol=0, atol=1e-12 * np.abs(si["Q4"]).max())
        np.testing.assert_allclose(m.channels["B_acc_x"], si["B_acc_x"][5:], rtol=0,
                                   atol=1e-12 * np.abs(si["B_acc_x"]).max())
        assert any("'t' starts 5 sample(s) earlier" in note for note in m.notes)


def test_map_file_errors_name_the_file_and_field(tmp_path):
    path = tmp_path / "map.toml"
    path.write_text('[channels.LVDT_1]\nchannel = "Q9"\nunit = "mm"\n')
    with pytest.raises(MeasurementError, match=r"map\.toml: \[channels\.LVDT_1\]: channel = 'Q9' is no channel"):
        read_channel_map(path)
    path.write_text('[channels.LVDT_1]\nchannel = "Q4"\ngain = "2"\n')
    with pytest.raises(MeasurementError, match=r"\[channels\.LVDT_1\]: gain = '2': expected a finite number"):
        read_channel_map(path)
    path.write_text('[channels.LVDT_1\n')
    with pytest.raises(MeasurementError, match=r"map\.toml: malformed TOML"):
        read_channel_map(path)
    assert isinstance(ChannelMap.from_dict(_map()).channels["LVDT_1"].gain, float)


def test_cli_estimate_takes_a_map_and_refuses_with_exit_2(files, tmp_path, capsys):
    folder, paths = files
    bad = tmp_path / "bad.toml"
    bad.write_text(MAP.replace('unit = "mm"', 'unit = "kN"'))
    code = main(["estimate", str(paths["tdms"]), "--map", str(bad), "--out", str(tmp_path / "out")])
    assert code == 2
    assert "channel 'LVDT_1' (Q4) is in 'kN' (force)" in capsys.readouterr().err
    assert not (tmp_path / "out" / "estimate.json").exists()


def test_hdf5_result_reads_back_bit_for_bit(run, tmp_path):
    _, record, result, *_ = run
    path = result.to_hdf5(tmp_path / "run.h5", record=record, settings={"baseline": "polynomial"})
    back = twin.read_result(path)
    assert list(back.channels()) == list(result.channels())
    for name, (values, unit) in result.channels().items():
        got, got_unit = back.channels()[name]
        assert got_unit == unit and got.dtype == values.dtype and np.array_equal(got, values), name
    for name in ("t", "q", "qd", "qdd", "equilibrium", "internal", "actuator_force"):
        assert np.array_equal(getattr(back, name), getattr(result, name))
    assert back.summary() == result.summary()
    # the file is a measurement file too: its channels/<name> in their units, its t
    measured = twin.read_measurements(path)
    assert np.array_equal(measured.t, result.t)
    for name, (values, _) in result.channels().items():
        assert np.array_equal(measured.channels[name], values), name
    with h5py.File(path, "r") as f:
        assert f["channels/Q4"].attrs["unit"] == "m" and f.attrs["twin_version"] == twin.__version__
        assert f["provenance/urdf"][()].decode() == result.facility.urdf
        assert np.array_equal(f["provenance/record/acc"][()], record.acc)
        assert '"kernel": "compiled"' in f["provenance"].attrs["settings"]


def test_cli_simulate_format_hdf5(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["simulate", "--t-end", "0.3", "--quiet", "--format", "hdf5", "--out", str(out)]) in (0, 1)
    assert f"wrote {out / 'response.h5'} and {out / 'summary.json'}" in capsys.readouterr().out
    back = twin.read_result(out / "response.h5")
    assert back.t[-1] == pytest.approx(0.3) and not (out / "response.csv").exists()
    with pytest.raises(ValueError, match="not a twin result file"):
        with h5py.File(tmp_path / "other.h5", "w") as f:
            f["x"] = [1.0]
        twin.read_result(tmp_path / "other.h5")


def test_controldesk_rasters_by_xindex_are_aligned(run, tmp_path):
    """Two rasters (X(1), X(2), both called Time), the second triggered 3 samples later: each Y on
    the X its XIndex names, aligned on the shared samples; rasters of two rates refused."""
    _, _, result, si, stored = run
    t = result.t
    entries = [{"Name": "In1", "Path": "Model Root/ACC_TB_X", "Unit": "V", "Data": stored["ACC_TB_X"], "XIndex": 1.0},
               {"Name": "In1", "Path": "Model Root/LVDT_1", "Unit": "V", "Data": stored["LVDT_1"][3:], "XIndex": 2.0}]
    bases = [{"Name": "Time", "Unit": "s", "Data": t}, {"Name": "Time", "Unit": "s", "Data": t[3:]}]  # both "Time"
    path = tmp_path / "rasters.mat"
    write_mat73(path, {"exp_02": {"X": bases, "Y": entries}})
    m = twin.read_measurements(path, map=_map(**{lab: None for lab in LAB if lab not in ("LVDT_1", "ACC_TB_X")}))
    np.testing.assert_array_equal(m.t, t[3:])
    for channel in ("Q4", "B_acc_x"):
        np.testing.assert_allclose(m.channels[channel], si[channel][3:], rtol=0,
                                   atol=1e-12 * np.abs(si[channel]).max())
    bases[1]["Data"] = t[3::2]
    entries[1]["Data"] = stored["LVDT_1"][3::2]
    write_mat73(path, {"exp_02": {"X": bases, "Y": entries}})
    with pytest.raises(MeasurementError, match=r"'X\(1\)' \(of 'ACC_TB_X'\) at 100 Hz and 'X\(2\)' \(of 'LVDT_1'\) "
                                               "at 50 Hz have different rates"):
        twin.read_measurements(path, map=_map(**{lab: None for lab in LAB if lab not in ("LVDT_1", "ACC_TB_X")}))


def test_hdf5_result_write_is_atomic(run, tmp_path, monkeypatch):
    path = tmp_path / "run.h5"
    path.write_bytes(b"the previous file")

    def fail(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(h5py.Group, "create_group", fail)  # fails half-way, after t is written
    with pytest.raises(RuntimeError, match="disk full"):
        run[2].to_hdf5(path)
    assert path.read_bytes() == b"the previous file" and list(tmp_path.iterdir()) == [path]


def test_the_maps_run_picks_one_test_of_several(run, tmp_path):
    _, _, result, si, stored = run
    path = tmp_path / "two_tests.h5"
    with h5py.File(path, "w") as f:
        for name, factor in (("test_1", 2.0), ("test_2", 1.0)):
            f[f"{name}/t"] = result.t
            for lab, values in stored.items():
                f[f"{name}/{lab}"] = factor * values
    with pytest.raises(MeasurementError, match=r"'ACC_RM_N_X' \(A_acc_x\) is ambiguous .*\['test_1/ACC_RM_N_X', "
                                               r"'test_2/ACC_RM_N_X'\]; name one of those or the map's run"):
        twin.read_measurements(path, map=_map())
    m = twin.read_measurements(path, map={**_map(), "run": "test_2"})
    np.testing.assert_allclose(m.channels["Q4"], si["Q4"], rtol=0, atol=1e-12 * np.abs(si["Q4"]).max())
    with pytest.raises(MeasurementError, match=r"no group 'test_3' \(the map's run\); it has \['test_1', 'test_2'\]"):
        twin.read_measurements(path, map={**_map(), "run": "test_3"})


def test_an_hdf5_table_reads_by_its_fields(run, tmp_path):
    _, _, result, si, stored = run
    table = np.zeros(result.t.size, dtype=[("t", float), ("LVDT_1", float)])
    table["t"], table["LVDT_1"] = result.t, stored["LVDT_1"]
    path = tmp_path / "table.h5"
    with h5py.File(path, "w") as f:
        f["daq/table"] = table
    m = twin.read_measurements(path, map=_map(**{lab: None for lab in LAB if lab != "LVDT_1"}))
    assert np.array_equal(m.t, result.t)
    np.testing.assert_allclose(m.channels["Q4"], si["Q4"], rtol=0, atol=1e-12 * np.abs(si["Q4"]).max())
    assert any("no unit stated, read as s" in note for note in m.notes)


def test_a_sampling_stated_as_a_number(run, tmp_path):
    """No time signal: an HDF5 group's rate attribute fs [Hz], a .mat file's scalar dt [s]."""
    _, _, result, si, stored = run
    dt = float(result.t[1] - result.t[0])
    h5 = tmp_path / "rate.h5"
    with h5py.File(h5, "w") as f:
        f.create_group("daq").attrs["fs"] = 1 / dt
        f["daq/LVDT_1"] = stored["LVDT_1"]
    mat = tmp_path / "step.mat"
    scipy.io.savemat(mat, {"dt": dt, "LVDT_1": stored["LVDT_1"]})
    for path in (h5, mat):
        m = twin.read_measurements(path, map=_map(**{lab: None for lab in LAB if lab != "LVDT_1"}))
        np.testing.assert_allclose(m.t, result.t, rtol=0, atol=1e-12 * result.t[-1])
        np.testing.assert_allclose(m.channels["Q4"], si["Q4"], rtol=0, atol=1e-12 * np.abs(si["Q4"]).max())


def test_a_hosts_jittered_time_stamps_are_kept_and_said(run, tmp_path):
    """A ControlDesk host-service raster stamps evenly clocked samples with a jitter (0.15 % of a
    step on the LNEC ST1D's recordings): read as stamped, every value the stored one's, the
    jitter in the notes; a measured FRF and a command run take the mean step's grid; a step 2 %
    off (more than `CLOCK_JITTER`) is refused."""
    from twin.analysis.measured_frf import measured_frf
    from twin.lab_files import CLOCK_JITTER

    _, _, result, si, stored = run
    dt = result.t[1] - result.t[0]
    jittered = result.t + dt * 1.5e-3 * np.sin(np.arange(result.t.size))  # +-0.15 % of a step
    path = tmp_path / "jittered.mat"
    scipy.io.savemat(path, {"exp_01": controldesk(jittered, stored, struct_array=True)})
    m = twin.read_measurements(path, map=_map())
    np.testing.assert_array_equal(m.t, jittered)
    for channel in ("Q4", "A_acc_x"):
        np.testing.assert_allclose(m.channels[channel], si[channel], rtol=0, atol=1e-12 * np.abs(si[channel]).max())
    assert any("depart from an even grid" in note and "of a step" in note for note in m.notes), m.notes
    even = measured_frf(result.t, si["A_acc_x"], si["Q4"], band=(10.0, 40.0), segment=0.2)
    stamped = measured_frf(m.t, m.channels["A_acc_x"], m.channels["Q4"], band=(10.0, 40.0), segment=0.2)
    n = min(stamped.frequency.size, even.frequency.size)  # the mean step is not quite dt: a line may leave the band
    np.testing.assert_allclose(stamped.frequency[:n], even.frequency[:n], rtol=1e-3)
    np.testing.assert_allclose(stamped.response[:n], even.response[:n], rtol=1e-9)  # the same samples, one grid
    # a clock that changes its rate halfway: each step within 1 % of the mean, the stamps ~9 % of a step off its grid
    drifting = np.cumsum(np.r_[0.0, np.where(np.arange(result.t.size - 1) < result.t.size // 2, 1.0, 1.009) * dt])
    scipy.io.savemat(path, {"exp_01": controldesk(drifting, stored, struct_array=True)})
    with pytest.raises(MeasurementError, match=r"time base 'Time' is not evenly spaced: sample \d+ at .* off the even "
                                               r"grid of its mean step"):
        twin.read_measurements(path, map=_map())
    assert 2e-2 > CLOCK_JITTER
    jittered[40] += 2e-2 * dt
    scipy.io.savemat(path, {"exp_01": controldesk(jittered, stored, struct_array=True)})
    with pytest.raises(MeasurementError, match=r"jittered\.mat through channel map: time base 'Time' is not evenly spaced"):
        twin.read_measurements(path, map=_map())


def test_a_csv_through_a_map_takes_a_hosts_jitter_the_twins_own_csv_does_not(run, tmp_path):
    """A lab's CSV read through a channel map is a lab file: its stamps may depart from their
    even grid by `CLOCK_JITTER` of a step (0.4 % here, read as stamped, said in the notes). The
    twin's own CSV (no map) keeps its 0.1 % step rule and names the row."""
    _, _, result, si, stored = run
    dt = result.t[1] - result.t[0]
    jittered = result.t + dt * 4e-3 * np.sin(np.arange(result.t.size))
    path = tmp_path / "jittered.csv"
    header = ",".join(["t [s]"] + [f"{lab} [V]" for lab in stored])
    np.savetxt(path, np.column_stack([jittered, *stored.values()]), delimiter=",", header=header, comments="",
               fmt="%.17g")
    m = twin.read_measurements(path, map=_map())
    np.testing.assert_array_equal(m.t, jittered)
    np.testing.assert_allclose(m.channels["Q4"], si["Q4"], rtol=0, atol=1e-12 * np.abs(si["Q4"]).max())
    assert any("depart from an even grid" in note for note in m.notes), m.notes
    own = tmp_path / "own.csv"
    np.savetxt(own, np.column_stack([jittered, si["Q4"]]), delimiter=",", header="t [s],Q4 [m]", comments="",
               fmt="%.17g")
    with pytest.raises(MeasurementError, match=r"own\.csv: uneven sampling at row 2 \(line 3\)"):
        twin.read_measurements(own)
