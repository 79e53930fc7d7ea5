"""twin.estimation's payload mass and streamed measured force: the kernel's per-row inertia against
kernels built on `with_payload_mass`, the equilibria against `static_equilibrium`, the mass
recovered from synthetic campaigns (the stroke drive through the CLI; the servo drive with the
streamed, noisy measured force) and the streamed force against the history given up front."""
import dataclasses
import json

import numpy as np
import pytest

import twin
from twin.analysis.calibration import soil_variant
from twin.coordinates import TABLE_JOINT
from twin.drive import make_drive
from twin.estimation import Estimator, PayloadMap
from twin.kernels import CompiledKernel, PythonKernel, load
from twin.measurements import Measurements
from twin.records.processing import resample
from twin.specimens import with_payload_mass

needs_kernel = pytest.mark.skipif(load()[0] is None or not hasattr(load()[0].Kernel, "set_command"),
                                  reason="the compiled kernel with per-row inertias is needed")
CHANNELS = [f"{s}_acc_{a}" for s in "ABC" for a in "xy"] + ["Q4"]
# a non-uniform soil (a stiffness tilt) and a payload 30 % heavier than the facility file's
SOIL = {"horizontal_stiffness": 1.1, "vertical_stiffness": 0.9, "stiffness_tilt": 0.3}
HEAVIER = 1.3


def _noise(truth, names, relative):
    channels = truth.channels()
    return {n: relative * float(np.sqrt(np.mean(channels[n][0] ** 2))) for n in names}


@needs_kernel
def test_batch_rows_with_their_payload_are_kernels_built_with_that_payload():
    f, record = twin.Facility.eucentre(), twin.el_centro()
    drive, q_eq = make_drive(f, record, "stroke"), twin.static_equilibrium(f)
    kernel = CompiledKernel(f, drive, q_eq)._kernel
    masses = f.payload.mass * np.array([0.6, 1.0, 1.35])
    inertias = PayloadMap(f).inertias(masses)
    z = np.random.default_rng(1).normal(size=(3, kernel.size)) * 1e-3
    K, C = (np.tile(dataclasses.astuple(sums), (3, 1)) for sums in (f.spring_sums, f.dashpot_sums))
    atol = 1e-6 * CompiledKernel(f, drive, q_eq).layout.default_atol_scale()
    rates = kernel.rhs_batch(1.0, z, K, C, inertias, TABLE_JOINT)
    moved, _ = kernel.propagate_batch(1.0, 1.02, z, K, C, 1e-6, atol, 10_000, inertias, TABLE_JOINT)
    for row, mass in enumerate(masses):
        g = with_payload_mass(f, float(mass))
        compiled, python = CompiledKernel(g, drive, q_eq), PythonKernel(g, drive, q_eq)
        scale = np.abs(rates[row]).max()
        np.testing.assert_allclose(rates[row], compiled.rhs(1.0, z[row]), rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(rates[row], python.rhs(1.0, z[row]), rtol=0, atol=1e-12 * scale)
        run = compiled.run(np.array([1.0, 1.02]), z[row], 1e-6, atol)
        np.testing.assert_allclose(moved[row], run.states[-1], rtol=0, atol=1e-13 * np.abs(moved[row]).max())
    # the rows' inertias do not stay (the kernel's own model is put back); the nominal mass's row
    # is the model's own body, the heavier one's is not
    plain = kernel.rhs_batch(1.0, z, K, C)
    np.testing.assert_array_equal(plain, CompiledKernel(f, drive, q_eq)._kernel.rhs_batch(1.0, z, K, C))
    np.testing.assert_allclose(rates[1], plain[1], rtol=0, atol=1e-13 * np.abs(plain[1]).max())
    assert np.abs(rates[2] - plain[2]).max() > 1e-3 * np.abs(plain[2]).max()


@needs_kernel
@pytest.mark.parametrize("input", ["drive", "actuator_force"])
def test_equilibria_with_the_payload_mass(input):
    """Each point's equilibrium under its own payload's weight: `static_equilibrium` of
    with_payload_mass(soil_variant(...)) with the drive; with the measured force as input (the
    slide held at the nominal Q4_eq), Q1..Q3 at rest in the force-driven model."""
    f, record = twin.Facility.eucentre(), twin.el_centro()
    q_eq = twin.static_equilibrium(f)
    t = np.arange(100) * 0.01
    force = (t, np.full(t.size, -f.oil_column_stiffness * q_eq[3])) if input == "actuator_force" else None
    e = Estimator(f, ["vertical_stiffness", "stiffness_tilt", "payload_mass"], record=record, input=input, force=force)
    soil = {"vertical_stiffness": 0.8, "stiffness_tilt": 0.4}
    for mass in f.payload.mass * np.array([0.6, 1.3]):
        values, masses = e.parameter_values(np.array([[0.8, 0.4, mass]]))
        offsets = e.equilibrium_map.offsets(values, masses=masses)
        if input == "drive":
            exact = twin.static_equilibrium(with_payload_mass(soil_variant(f, soil), float(mass))) - q_eq
            np.testing.assert_allclose(offsets[0], exact, rtol=0, atol=1e-10)
            continue
        assert offsets[0, 3] == 0.0
        K, C = e.soil.sums(values)
        z = np.zeros((2, e.layout.size))
        z[0, :e.nv] = offsets[0]
        qdd = e._k.rhs_batch(0.5, z, np.vstack([K, K]), np.vstack([C, C]), e.payload.inertias([mass, mass]),
                             TABLE_JOINT)[:, e.nv:2 * e.nv]
        assert np.abs(qdd[0, :3]).max() < 1e-6 * np.abs(qdd[1, :3]).max(), qdd


@needs_kernel
def test_cli_estimate_recovers_a_heavier_payload_on_a_tilted_soil(tmp_path):
    from twin.cli import main

    f, record = twin.Facility.eucentre(), twin.el_centro()
    truth_mass = HEAVIER * f.payload.mass
    truth = twin.simulate(with_payload_mass(soil_variant(f, SOIL), truth_mass), record, drive="stroke", t_end=1.5)
    m = Measurements.from_result(truth, CHANNELS, relative_noise=0.02, seed=3)
    code = main(["estimate", str(m.to_csv(tmp_path / "measured.csv")), "--drive", "stroke", "--no-smoother",
                 "--parameters", ",".join([*SOIL, "payload_mass"]), "--out", str(tmp_path / "out")])
    assert code == 0
    summary = json.loads((tmp_path / "out" / "estimate.json").read_text())
    mass, sigma = summary["parameters"]["payload_mass"], summary["standard_errors"]["payload_mass"]
    # measured: 78 033 +- 33 kg over 2 s (truth 78 000)
    assert abs(mass - truth_mass) < 3 * sigma and abs(mass / truth_mass - 1) < 0.02, (mass, sigma)
    assert summary["model_consistent"]


@needs_kernel
def test_servo_facility_with_the_streamed_noisy_force_recovers_the_payload():
    """The servo drive, its hydraulics inside the measured force; the force streamed with the
    samples at 200 Hz with 2 % noise. Its noise enters each update (the accelerations see it);
    without that the soil factors went negative within 0.5 s (NIS per dof 3-155)."""
    f = twin.Facility.eucentre()
    record = resample(twin.el_centro(), 0.005)
    truth_mass = HEAVIER * f.payload.mass
    truth = twin.simulate(with_payload_mass(soil_variant(f, SOIL), truth_mass), record, drive="servo", t_end=2.0)
    m = Measurements.from_result(truth, CHANNELS, relative_noise=0.01, seed=3)
    force = Measurements.from_result(truth, ["actuator_force"], relative_noise=0.02, seed=4)
    noise = {**_noise(truth, CHANNELS, 0.01), **_noise(truth, ["actuator_force"], 0.02)}
    e = Estimator(f, [*SOIL, "payload_mass"], drive="servo", record=record, noise=noise, input="actuator_force")
    assert e.streamed
    e.keep_history = False
    e.run(Measurements(m.t, {**m.channels, **force.channels}, {**m.units, **force.units}), CHANNELS)
    mass, sigma = e.parameters["payload_mass"], e.standard_errors["payload_mass"]
    # measured: 77 840 +- 580 kg at 2.5 s, NIS per dof 0.97
    assert abs(mass - truth_mass) < 3 * sigma and abs(mass / truth_mass - 1) < 0.03, (mass, sigma)
    nis = np.array([r.nis for r in e.records[100:]]) / len(CHANNELS)
    assert 0.8 < nis.mean() < 1.2, nis.mean()
    for name, value in SOIL.items():
        assert abs(e.parameters[name] - value) < 0.05, (name, e.parameters[name])


@needs_kernel
def test_the_streamed_force_is_the_history_given_up_front_linearly():
    f, record = twin.Facility.eucentre(), twin.el_centro()
    truth = twin.simulate(soil_variant(f, SOIL), record, drive="stroke", t_end=0.6)
    names = [*CHANNELS, "actuator_force"]
    m = Measurements.from_result(truth, names, relative_noise=0.01, seed=3)
    noise = _noise(truth, names, 0.01)
    parameters = ["horizontal_stiffness", "vertical_stiffness", "payload_mass"]
    given = Estimator(f, parameters, drive="stroke", record=record, noise=noise, input="actuator_force",
                      force=(m.t, m.channels["actuator_force"]), force_upsampling=1)
    given.run(m, CHANNELS)
    streamed = Estimator(f, parameters, drive="stroke", record=record, noise=noise, input="actuator_force")
    columns = np.column_stack([m.channels[n] for n in names])
    for k in range(m.t.size):  # sample by sample, the force with the other channels
        streamed.update(float(m.t[k]), dict(zip(names, columns[k])))
    # the same numbers but the times' round-off (t0 + k dt against the samples' t), grown through
    # 60 nonlinear updates by an amount the data decide (measured over the noise seeds 1-6:
    # 9e-10 to 3.6e-8 of the mean, 3e-10 to 4.1e-8 of the covariance); a force history off by
    # its 1 % noise would move them by ~1e-2
    np.testing.assert_allclose(streamed.mean, given.mean, rtol=0, atol=1e-7 * np.abs(given.mean).max())
    np.testing.assert_allclose(streamed.cov, given.cov, rtol=0, atol=1e-7 * np.abs(given.cov).max())
    assert streamed.force_gaps == 0
    # a gap holds the last force (counted); no force at all is refused, naming the channel
    streamed.update(float(m.t[-1]) + 0.01, {"A_acc_x": 0.0, "actuator_force": float("nan")})
    assert streamed.force_gaps == 1 and streamed._k.command_at(float(m.t[-1]) + 0.005) == pytest.approx(columns[-1, -1])
    fresh = Estimator(f, parameters, drive="stroke", record=record, noise=noise, input="actuator_force")
    with pytest.raises(ValueError, match="no measured actuator_force yet"):
        fresh.update(0.01, {"A_acc_x": 0.0})


@needs_kernel
def test_a_decimated_samples_force_still_drives_the_model():
    """Every other sample's measurements left out (the live session's decimation), its force taken
    (`take_force`): the filter is the one given the whole force history up front and updated at the
    same samples; without the forces taken, the line skips the samples and the filter differs."""
    f, record = twin.Facility.eucentre(), twin.el_centro()
    truth = twin.simulate(soil_variant(f, SOIL), record, drive="stroke", t_end=0.3)
    names = [*CHANNELS, "actuator_force"]
    m = Measurements.from_result(truth, names, relative_noise=0.01, seed=4)
    noise = _noise(truth, CHANNELS, 0.01)  # the force taken as exact: the history given up front has no noise model
    parameters = ["horizontal_stiffness", "payload_mass"]
    given = Estimator(f, parameters, drive="stroke", record=record, noise=noise, input="actuator_force",
                      force=(m.t, m.channels["actuator_force"]), force_upsampling=1)
    taken = Estimator(f, parameters, drive="stroke", record=record, noise=noise, input="actuator_force")
    skipped = Estimator(f, parameters, drive="stroke", record=record, noise=noise, input="actuator_force")
    columns = np.column_stack([m.channels[n] for n in names])
    for k in range(m.t.size):
        t, values = float(m.t[k]), dict(zip(names, columns[k]))
        if k % 2:
            taken.take_force(t, values["actuator_force"])
            continue
        given.update(t, {n: values[n] for n in CHANNELS})
        taken.update(t, values)
        skipped.update(t, values)
    # the same numbers but the times' round-off (t0 + k dt against the samples' t), grown through 15
    # nonlinear updates of a barely excited filter (measured: 1.3e-7 of the parameters)
    scale = np.abs(given.mean).max()
    np.testing.assert_allclose(taken.mean, given.mean, rtol=0, atol=1e-6 * scale)
    off = np.abs(skipped.mean - given.mean).max()
    assert off > 1e-3 * scale, off
    with pytest.raises(ValueError, match="take_force: only with input = 'actuator_force' streamed"):
        given.take_force(1.0, 0.0)


@needs_kernel
def test_the_payload_mass_prior_and_the_refusals():
    f, record = twin.Facility.eucentre(), twin.el_centro()
    e = Estimator(f, ["payload_mass"], record=record)
    assert e.parameters == {"payload_mass": f.payload.mass}
    assert e.standard_errors["payload_mass"] == pytest.approx(0.3 * f.payload.mass, rel=1e-12)
    with pytest.raises(ValueError, match="drive = 'servo' needs input = 'actuator_force'.*not supported"):
        Estimator(f, ["horizontal_stiffness"], drive="servo", record=record)
    framed = f.with_specimen(twin.ShearFrame(masses=[20e3], stiffnesses=[3e7], damping_ratio=0.02))
    with pytest.raises(ValueError, match="no rigid payload.*'payload_mass' cannot be estimated"):
        Estimator(framed, ["payload_mass"], record=record)
