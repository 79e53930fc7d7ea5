"""`simulate` and `Result`: energy balance, the drives, output grid, initial offsets, files.

Energies and dissipation are computed here by hand (tests/conftest.py, `TwoBody`) from the
histories; nothing reuses the twin's formulas.
"""
import json
import re

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import cumulative_simpson

import twin
from conftest import TwoBody
from twin import Record, simulate

# A small facility with modes below ~1 Hz: sampled at 200 Hz its dissipation power is
# smooth enough for Simpson's rule. Springs and dashpots at random-looking places and angles.
SPRINGS = [(-4.0, -1.5, np.pi / 2, 4e5), (4.0, -1.5, np.pi / 2, 3e5), (-3.0, -1.0, 0.0, 2e5),
           (2.0, -1.2, 0.3, 1.5e5)]
DAMPERS = [(-4.0, -1.5, np.pi / 2, 4e3), (3.0, -1.0, 0.1, 3e3)]
# large offsets from equilibrium (0.05 rad, 8 cm of stroke): the nonlinear terms matter
OFFSETS = {"q": [0.02, -0.01, 0.05, 0.08], "qd": [0.1, 0.0, -0.2, 0.3]}
DT = 0.005


def small_body(damped: bool) -> TwoBody:
    return TwoBody(m1=1e4, I1=8e4, m2=2e3, I2=1.5e3, table_offset=(1.0, 1.2), springs=SPRINGS,
                   dampers=DAMPERS if damped else [], k4=4e4, d4=4e2 if damped else 0.0)


def zeros(duration, dt=DT):
    return Record(dt, np.zeros(int(round(duration / dt)) + 1), name="zeros")


def energy_history(body, result):
    energy = np.array([body.energy(q, qd) for q, qd in zip(result.q, result.qd)])
    return energy, energy[0] - body.energy(result.equilibrium, np.zeros(4))


def integrator_steps(result):
    return result.stats["rhs_evaluations"] / 6  # dopri5: six evaluations per step (FSAL)


# --------------------------------------------------------------------------- energy

def test_energy_is_conserved_without_dissipation():
    body = small_body(damped=False)
    rtol = 1e-9
    result = simulate(body.facility(), zeros(20.0), drive="force", rtol=rtol, initial=OFFSETS)
    energy, dynamic = energy_history(body, result)
    # the motion really exchanges energy: most of it is kinetic at some time
    kinetic = np.array([body.energy(q, qd) - body.energy(q, np.zeros(4)) for q, qd in zip(result.q, result.qd)])
    assert kinetic.max() > 0.5 * dynamic
    # dopri5 keeps each step's local error below rtol (relative to the state); energy is not
    # conserved by the scheme, so at worst those errors add up step by step: bound
    # n_steps x rtol of the dynamic energy (~1e-5 here; measured 2e-9)
    bound = integrator_steps(result) * rtol
    assert np.abs(energy - energy[0]).max() <= bound * dynamic


def test_energy_lost_equals_the_dissipation_integral():
    body = small_body(damped=True)
    rtol = 1e-9
    result = simulate(body.facility(), zeros(20.0), drive="force", rtol=rtol, initial=OFFSETS)
    energy, dynamic = energy_history(body, result)
    power = np.array([body.dissipation(q, qd) for q, qd in zip(result.q, result.qd)])
    dissipated = cumulative_simpson(power, dx=DT, initial=0.0)
    # Simpson's error, estimated by Richardson from the grid of every other sample
    # (error(h) ~ (S_h - S_2h) / 15), x 3 for safety; plus the integrator's n_steps x rtol
    coarse = cumulative_simpson(power[::2], dx=2 * DT, initial=0.0)
    quadrature = 3 * np.abs(dissipated[::2] - coarse).max() / 15
    assert energy[0] - energy[-1] > 0.9 * dynamic  # the dashpots take most of it in 20 s
    residual = energy[0] - energy - dissipated
    assert np.abs(residual).max() <= quadrature + integrator_steps(result) * rtol * dynamic
    assert quadrature < 1e-5 * dynamic  # and that bound is tight


# --------------------------------------------------------------------------- grid, purity

def fingerprint(facility):
    model = facility.model
    arrays = [facility.springs.position, facility.springs.angle, facility.springs.coefficient,
              facility.dashpots.position, facility.dashpots.angle, facility.dashpots.coefficient,
              model.gravity.vector, model.lowerPositionLimit, model.upperPositionLimit]
    arrays += [np.r_[i.mass, i.lever, i.inertia.ravel()] for i in model.inertias]
    arrays += [p.homogeneous.ravel() for p in model.jointPlacements]
    return (tuple(a.tobytes() for a in arrays), facility.spring_sums, facility.dashpot_sums,
            facility.oil_column_stiffness, facility.oil_column_damping, facility.gravity,
            dict(facility.sensors), facility.limits, facility.payload, facility.urdf)


@pytest.fixture(scope="module")
def short_run(eucentre):
    return simulate(eucentre, twin.el_centro(), drive="force", t_end=1.5)


def test_output_at_the_record_samples(eucentre):
    record = Record(0.01, np.sin(np.arange(120) * 0.1), name="short")
    result = simulate(eucentre, record, drive="stroke")
    assert np.array_equal(result.t, record.t)
    assert result.q.shape == result.qd.shape == result.qdd.shape == (record.n, 4)
    # past the record the drive holds: the grid continues at dt
    longer = simulate(eucentre, record, drive="stroke", t_end=1.5)
    assert np.array_equal(longer.t, np.arange(151) * 0.01)
    np.testing.assert_array_equal(longer.q[:record.n], result.q)  # same steps up to the record's end
    shorter = simulate(eucentre, record, drive="stroke", t_end=0.5)
    assert np.array_equal(shorter.t, record.t[:51])


def test_a_run_never_mutates_the_facility(eucentre):
    before = fingerprint(eucentre)
    model = pin.Model(eucentre.model)
    simulate(eucentre, twin.el_centro(), drive="stroke", t_end=0.3, initial={"qd": [0, 0, 1e-4, 0]})
    twin.static_equilibrium(eucentre)
    eucentre.accelerations(np.ones(4) * 1e-3, np.ones(4))
    assert fingerprint(eucentre) == before
    assert eucentre.model == model


def test_initial_offsets_are_applied(eucentre):
    offset = np.array([0.0, 0.0, 1e-4, 0.0])
    result = simulate(eucentre, zeros(0.3, 0.01), drive="force", initial={"q": offset, "qd": [1e-3, 0, 0, 0]})
    # the state is scaled by powers of ten inside the kernel: equal to a few ulps
    np.testing.assert_allclose(result.q[0], result.equilibrium + offset, rtol=1e-15, atol=1e-20)
    np.testing.assert_allclose(result.qd[0], [1e-3, 0, 0, 0], rtol=1e-15, atol=1e-20)
    assert np.abs(result.q[-1] - result.q[0]).max() > 1e-6  # and it moves off
    at_rest = simulate(eucentre, zeros(0.3, 0.01), drive="force")
    # from the equilibrium with no drive nothing moves (the equilibrium is to 1e-12 of the weight)
    assert np.abs(at_rest.q - at_rest.equilibrium).max() < 1e-12


@pytest.mark.parametrize("kwargs, message", [
    (dict(drive="hydraulic"), r"drive = 'hydraulic': expected one of \('force', 'stroke', 'servo'\)"),
    (dict(rtol=0.0), r"rtol = 0.0: must be a number in \[1e-13, 1\)"),
    (dict(rtol=1.5), r"rtol = 1.5: must be a number in \[1e-13, 1\)"),
    (dict(rtol=1e-300), r"rtol = 1e-300: must be a number in \[1e-13, 1\) \(below, the integrator"),
    (dict(t_end=-1.0), r"t_end = -1.0: must be a finite number > 0"),
    (dict(t_end=1e-3), r"t_end = 0.001 s: shorter than the record's step dt = 0.01 s"),
    (dict(t_end=1e9), r"t_end = 1000000000.0 s: more than 3600 s past the record's end \(0.1 s\)"),
    (dict(t_end=float("nan")), r"t_end = nan: must be a finite number > 0"),
    (dict(initial={"dq": np.zeros(4)}), r"initial: unknown key 'dq'; expected 'q' and/or 'qd'"),
    (dict(initial={"q": [0, 0, 1e-4]}), r"initial\['q'\] = \[0, 0, 0.0001\]: expected 4 finite values"),
    (dict(scale=float("inf")), r"scale = inf: must be finite"),
    (dict(atol=-1.0), r"atol = .*: must be finite and > 0"),
])
def test_bad_arguments(eucentre, kwargs, message):
    with pytest.raises(ValueError, match=message):
        simulate(eucentre, zeros(0.1, 0.01), **kwargs)


# --------------------------------------------------------------------------- drives

def test_stroke_drive_follows_a_slow_stroke(eucentre):
    # reference stroke D (1 - cos wt) / 2 at 0.5 Hz, far below the 10.9 Hz oil-column mode
    dt, w, D = 0.005, 2 * np.pi * 0.5, 0.1
    t = np.arange(0.0, 8.0 + dt / 2, dt)
    result = simulate(eucentre, Record(dt, D * w * w / 2 * np.cos(w * t), name="slow"), drive="stroke")
    m2, k4, d4 = eucentre.table_mass, eucentre.oil_column_stiffness, eucentre.oil_column_damping
    r, r_dd = result.reference_stroke, result.reference_acceleration
    error = r - (result.q[:, 3] - result.equilibrium[3])
    # the oil column: m2 (r'' - e'') = k4 e + d4 e' (reaction mass ~ still at 0.5 Hz: its soil
    # mode is ~7 Hz). Quasi-static e = m2 r'' / k4, plus the transient of the jump of r'' at
    # t = 0, at most as large again: |e| <= 2 m2 max|r''| / k4 (= 0.23 mm; the stroke is 6 cm)
    assert np.abs(error).max() <= 2 * m2 * np.abs(r_dd).max() / k4
    # once the transient has died (exp(-zeta wn t) ~ 1e-6 at t = 4 s), e = m2 r'' / k4 within
    # the transfer function's correction |m2 w^2 - i w d4| / k4 plus the command's linear
    # interpolation between samples, dt^2 |r''| / 8 on r, i.e. dt^2 wn^2 / 8 of m2 r'' / k4
    quasi_static = m2 * r_dd / k4
    steady = result.t > 4.0
    wn2 = k4 / m2
    tolerance = abs(complex(m2 * w * w, -w * d4)) / k4 + dt**2 * wn2 / 8
    assert np.abs(error - quasi_static)[steady].max() <= tolerance * np.abs(quasi_static).max()


def table_newton_residual(facility, result):
    """Newton along the slide for table + specimen: m2 a . slide = F - m2 g sin Q3."""
    th = result.q[:, 2]
    along = (result.table_acceleration * np.column_stack([np.cos(th), np.sin(th)])).sum(axis=1)
    rhs = result.actuator_force - facility.table_mass * facility.gravity * np.sin(th)
    return np.abs(facility.table_mass * along - rhs).max() / np.abs(rhs).max()


@pytest.mark.parametrize("drive, t_end", [("stroke", None), ("force", 10.0)])
def test_both_drives_run_on_eucentre_with_el_centro(eucentre, drive, t_end):
    record = twin.el_centro()
    result = simulate(eucentre, record, drive=drive, t_end=t_end)
    assert result.drive == drive and np.all(np.isfinite(result.q))
    assert np.array_equal(result.t, record.t if t_end is None else record.t[:1001])
    # table acceleration, actuator force and Q3 are consistent (round-off)
    assert table_newton_residual(eucentre, result) < 1e-12
    # both drives put the table in series with the oil column: its error e (stroke) or its
    # stroke Q4 (force) is the response of the oil-column oscillator to m2 r''(t), bounded by
    # the L1 norm of its impulse response: |.| <= m2 max|r''| / (zeta k4)
    m2, k4, d4 = eucentre.table_mass, eucentre.oil_column_stiffness, eucentre.oil_column_damping
    zeta = d4 / (2 * np.sqrt(k4 * m2))
    bound = m2 * np.abs(result.reference_acceleration).max() / (zeta * k4)
    stroke = result.q[:, 3] - result.equilibrium[3]
    response = result.reference_stroke - stroke if drive == "stroke" else stroke
    assert np.abs(response).max() <= bound
    assert all(check.passed for check in result.limit_checks())
    assert [c.name for c in result.limit_checks()] == ["stroke", "velocity", "acceleration",
                                                        "actuator_force", "overturning_moment"]


def test_result_table_and_specimen_channels_by_hand(eucentre, short_run):
    result = short_run
    # the run's accelerations are the engine's at the stored states and commands
    command = result.actuator_force + eucentre.oil_column_stiffness * result.q[:, 3] \
        + eucentre.oil_column_damping * result.qd[:, 3]
    i = len(result.t) // 2
    np.testing.assert_allclose(result.qdd[i], eucentre.accelerations(result.q[i], result.qd[i], command[i]),
                               rtol=1e-12, atol=1e-12 * np.abs(result.qdd[i]).max())

    def acceleration_of(offset):
        """World acceleration of a point of the table at `offset` (RM frame, Q4 = 0), by hand."""
        point = TwoBody(1.0, 1.0, 1.0, 1.0, tuple(offset), [], [])
        return np.array([point.table_acceleration(*s) for s in zip(result.q, result.qd, result.qdd)])

    table = acceleration_of(eucentre.table_offset)
    np.testing.assert_allclose(result.table_acceleration, table, rtol=0, atol=1e-12 * np.abs(table).max())
    # overturning moment, by a second route: Pinocchio's RNEA on the URDF with the specimen's
    # fixed joint turned into a revolute joint about z at the plate point, held at 0: its joint
    # torque is the moment the table exerts on the specimen about that point
    urdf = re.sub(r'(<joint name="payload") type="fixed">(.*?)</joint>',
                  r'\1 type="revolute">\2<axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" '
                  r'effort="1e9"/></joint>', eucentre.urdf, flags=re.S)
    model = pin.buildModelFromXML(urdf)
    assert model.nv == 5 and model.joints[3].shortname() == "JointModelRZ"
    model.gravity = pin.Motion(np.array([0.0, -eucentre.gravity, 0, 0, 0, 0]))
    data = model.createData()
    moment = []
    for (x, y, th, z), (xd, yd, w, zd), (xdd, ydd, wd, zdd) in zip(result.q, result.qd, result.qdd):
        c, s = np.cos(th), np.sin(th)
        v_body = (c * xd + s * yd, -s * xd + c * yd)
        a_body = (c * xdd + s * ydd + w * v_body[1], -s * xdd + c * ydd - w * v_body[0])
        tau = pin.rnea(model, data, np.array([x, y, c, s, z, 0.0]), np.array([*v_body, w, zd, 0.0]),
                       np.array([*a_body, wd, zdd, 0.0]))
        moment.append(tau[4])
    np.testing.assert_allclose(result.overturning_moment, moment, rtol=0, atol=1e-9 * np.abs(moment).max())


# --------------------------------------------------------------------------- files

def test_csv_has_units_and_one_row_per_sample(short_run, tmp_path):
    path = short_run.to_csv(tmp_path / "run.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert header[:3] == ["t [s]", "Q1 [m]", "Q1_dot [m/s]"]
    assert "Q3 [rad]" in header and "actuator_force [N]" in header and "A_acc_x [m/s^2]" in header
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    assert table.shape == (short_run.t.size, len(header))
    # written with 10 significant digits
    np.testing.assert_allclose(table[:, header.index("Q4 [m]")], short_run.q[:, 3] - short_run.equilibrium[3],
                               rtol=1e-9, atol=1e-300)


def test_failed_csv_write_leaves_no_file(short_run, tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savetxt", broken)
    with pytest.raises(OSError, match="disk full"):
        short_run.to_csv(tmp_path / "run.csv")
    assert list(tmp_path.iterdir()) == []  # neither the file nor its temporary


def test_json_round_trips(short_run, tmp_path):
    loaded = json.loads(short_run.to_json(tmp_path / "run.json").read_text())
    assert loaded == json.loads(json.dumps(short_run.summary()))
    assert loaded["drive"] == "force" and loaded["duration_s"] == short_run.t[-1]
    assert loaded["equilibrium"]["Q2"] == short_run.equilibrium[1]
    assert loaded["peaks"]["Q4"]["max"] == short_run.peaks()["Q4"].max
    assert len(loaded["limits"]) == 5 and loaded["peaks"]["Q3"]["unit"] == "rad"
