"""A rigid foundation (issue 20): one actuator on a platen over a strong floor, no reaction-mass
degrees of freedom (``foundation = "rigid"``, the platen's ``[table.mass]`` instead of a URDF).

The state keeps its layout; the planar joint is locked and Q1..Q3 are held at 0. Checked here:

- the mechanics against closed forms: the bare platen on its oil column is one mass on a spring,
  ``f = sqrt(k4 / m) / 2 pi``, ``zeta = d4 / (2 sqrt(k4 m))``, in its free vibration and its
  single mode; a 2-storey shear frame on it is a frame on a mass on a spring (the eigenvalues
  of ``K`` and ``M`` in absolute floor coordinates); the servo's digital P loop against its
  transfer functions (valve, load pressure, piston, ``1 / (m s^2)``, zero-order hold);
- both kernels equal on each drive, the held coordinates exactly 0 in both;
- the file reads and runs under ``twin simulate``, ``check``, ``modes`` and ``frf`` (in-process),
  a specimen mounts on its generated top plate, the writer writes it back;
- bad combinations refused, naming file and field: a rigid foundation with soil springs or
  sensors (refused, not ignored: a silent ignore would hide that the file describes another
  facility), ``[table.mass]`` on soil or beside a URDF, an unknown foundation, offsets of the
  held coordinates, soil parameters to estimate;
- the estimator's payload mass on the free chain: its rows against kernels built with the payload,
  the mass recovered from a servo run.
"""
import math
import re

import numpy as np
import pytest
from numpy.polynomial import Polynomial
from pathlib import Path

import twin
from twin import kernels
from twin.channels import channels as channel_registry
from twin.cli import main
from twin.coordinates import TABLE_JOINT
from twin.estimation import Estimator
from twin.facility import FacilityError, write_facility
from twin.force_elements import soil_variant

DATA = Path(__file__).parent / "data"
RIGID_TABLE = DATA / "rigid_table.toml"
ROUND_OFF = 1e-9  # whole runs of the two kernels (tests/test_servo.py's budget)
BURST = twin.Record(dt=0.005, acc=(lambda t: 2.0 * np.sin(2 * math.pi * 4.0 * t) * np.sin(math.pi * t / 0.4) ** 2)(
    np.arange(0.0, 0.4, 0.005)), name="4 Hz burst")


@pytest.fixture(scope="module")
def table():
    return twin.Facility.from_files(None, RIGID_TABLE)


def frame(damping_ratio=0.0):
    return twin.ShearFrame(masses=[400.0, 300.0], stiffnesses=[2.0e6, 1.5e6], damping_ratio=damping_ratio,
                           heights=[1.0, 2.0])


# --------------------------------------------------------------------------- closed forms


def test_the_bare_platen_is_one_mass_on_its_oil_column(table):
    """Its only mode (no zero modes of the locked joint) and a free decay from an offset of Q4
    against ``x(t) = X e^(-zeta w t) (cos w_d t + zeta / sqrt(1 - zeta^2) sin w_d t)``: the
    integrator's error at rtol 1e-9 is ~1e-8 of the amplitude (bar 1e-6); the mode's by
    round-off (bar 1e-12)."""
    m, k, d = 1500.0, table.oil_column_stiffness, table.oil_column_damping
    w, zeta = math.sqrt(k / m), d / (2.0 * math.sqrt(k * m))
    found = twin.modes(table, drive="stroke")
    assert [mode.name for mode in found] == ["oil column"] and found[0].coordinates == ("Q4",)
    assert found[0].frequency == pytest.approx(w / (2 * math.pi), rel=1e-12)
    assert found[0].damping_ratio == pytest.approx(zeta, rel=1e-12)
    still = twin.Record(dt=0.001, acc=np.zeros(301), name="at rest")
    offset = 1e-3
    run = twin.simulate(table, still, drive="force", rtol=1e-9, initial={"q": [0.0, 0.0, 0.0, offset]})
    wd = w * math.sqrt(1 - zeta * zeta)
    t = run.t
    expected = offset * np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta * zeta) * np.sin(wd * t))
    assert np.abs(run.q[:, 3] - expected).max() <= 1e-6 * offset
    assert np.all(run.q[:, :3] == 0.0) and np.all(run.qd[:, :3] == 0.0) and np.all(run.qdd[:, :3] == 0.0)
    assert run.energy.closes


def closed_form_stroke(servo, m, f):
    """Stroke per reference stroke of the digital P loop on a platen of mass ``m`` [kg] on a rigid
    floor, ``K_d P_d(z) / (1 + K_d P_d(z))`` at ``z = e^(i w T)``.

    Plant from the held command u to the stroke (deviations, Laplace variable s): first-order
    valve ``X = U / (1 + tau_v s)``; load pressure ``(V_t s / (4 beta) + C_l) p_L = K_q X - A s Q4``
    (two chambers of V_0 at mid-stroke, V_t = 2 V_0); piston ``F = A p_L - c_f s Q4``; the
    platen ``m s^2 Q4 = F`` (the floor takes the reaction). So ``P = N / (s R)``, ``N = K_q A``,
    ``R = (1 + tau_v s) ((m s + c_f) (V_t s / (4 beta) + C_l) + A^2)``. Zero-order hold:
    ``P_d(z) = (1 - 1/z) Z{P(s) / s}`` by residues: at each root p of R, ``N / (p^2 R'(p))
    z / (z - e^(pT))``; at the double pole 0, ``g'(0) z / (z - 1) + g(0) T z / (z - 1)^2``, g = N / R.
    """
    s = Polynomial([0.0, 1.0])
    A, K = servo.piston_area, servo.flow_gain
    V_t, beta, C_l, c_f = 2.0 * servo.mid_volume, servo.bulk_modulus, servo.leakage, servo.viscous_friction
    N = Polynomial([K * A])
    R = (1.0 + servo.valve_time_constant * s) * ((m * s + c_f) * (V_t / (4 * beta) * s + C_l) + A * A)
    T = 1.0 / servo.controller_rate
    w0 = 100.0  # roots of R(w0 sigma), scaled to order 1
    poles = w0 * Polynomial(R.coef * w0 ** np.arange(R.degree() + 1)).roots()
    z = np.exp(2j * math.pi * np.asarray(f) * T)
    g0 = N(0.0) / R(0.0)
    g1 = -N(0.0) * R.deriv()(0.0) / R(0.0) ** 2
    plant = g1 + g0 * T / (z - 1.0)
    for p in poles:
        plant = plant + N(p) / (p * p * R.deriv()(p)) * (z - 1.0) / (z - np.exp(p * T))
    law = servo.gains.displacement
    return law * plant / (1.0 + law * plant)


def test_the_p_loop_matches_its_closed_form(table):
    """The twin's digital loop (`servo_plant` on the free coordinates, sampled, `closed_loop`)
    against the transfer functions above: two routes to one linear loop, so round-off: measured
    <= 3e-13 relative where |H| > 1e-3 (0.1-500 Hz), 5e-16 of the peak beyond; bar as
    tests/test_servo_variants.py's, 1e-9 relative plus 1e-13 of the peak (a free 1 kg reaction
    mass in place of the floor is off by 0.17 of the peak)."""
    f = np.geomspace(0.1, 500.0, 40)
    ours = twin.frequency_response(table, f, drive="servo", output="Q4").of("Q4") * (2j * math.pi * f) ** 2
    theirs = closed_form_stroke(table.servo, table.table_mass, f)
    assert abs(abs(theirs[0]) - 1.0) < 5e-2
    assert np.all(np.abs(ours - theirs) <= 1e-9 * np.abs(theirs) + 1e-13 * np.abs(theirs).max())
    loop = twin.linearize(table, drive="servo")
    assert not any(name.startswith(("Q1", "Q2", "Q3")) for name in loop.state_names)


def test_a_frame_on_the_platen_has_the_modes_of_a_frame_on_a_mass_on_a_spring(table):
    """Stroke drive (the piston follows the stroke: the oil column is a spring to ground),
    undamped: ``det(K - w^2 M) = 0`` in absolute floor coordinates, M = diag(m, m_1, m_2),
    K = [[k4 + k1, -k1, 0], [-k1, k1 + k2, -k2], [0, -k2, k2]]; round-off (bar 1e-9)."""
    bare = table.modified(oil_column_damping=0.0, note="undamped")
    loaded = bare.with_specimen(frame())
    found = twin.modes(loaded, drive="stroke")
    (m1, m2), (k1, k2), k4 = frame().masses, frame().stiffnesses, bare.oil_column_stiffness
    M = np.diag([bare.table_mass, m1, m2])
    K = np.array([[k4 + k1, -k1, 0.0], [-k1, k1 + k2, -k2], [0.0, -k2, k2]])
    from scipy.linalg import eigh

    expected = np.sqrt(eigh(K, M, eigvals_only=True)) / (2 * math.pi)
    np.testing.assert_allclose([mode.frequency for mode in found], expected, rtol=1e-9)
    assert found[0].coordinates == ("Q4", "storey_1", "storey_2")


# --------------------------------------------------------------------------- both kernels


def test_single_evaluations_hold_the_foundation_and_agree(table):
    """Whatever the state holds on Q1..Q3 (and their rates), both kernels give them zero
    acceleration and the platen Newton's law, ``m Q4'' = F_cmd - k4 Q4 - d4 Q4'`` (force drive)."""
    if kernels.load()[0] is None:
        pytest.skip(kernels.load()[1])
    drive = twin.make_drive(table, BURST, "force")
    q_eq = twin.static_equilibrium(table)
    pair = [kernels.PythonKernel(table, drive, q_eq), kernels.CompiledKernel(table, drive, q_eq)]
    rng = np.random.default_rng(20)
    m, k, d = table.table_mass, table.oil_column_stiffness, table.oil_column_damping
    for _ in range(10):
        z = rng.normal(0.0, 1e-2, 8)
        t = rng.uniform(0.0, 0.4)
        rates = [kernel.rhs(t, z) for kernel in pair]
        assert np.all(rates[0][4:7] == 0.0) and np.all(rates[1][4:7] == 0.0)
        force = drive.command_at(t) - k * (q_eq[3] + z[3]) - d * z[7]
        assert rates[0][7] == pytest.approx(force / m, rel=1e-12)
        np.testing.assert_allclose(rates[1], rates[0], rtol=1e-13, atol=1e-13 * np.abs(rates[0]).max())
        # RNEA (inverse dynamics) undoes ABA: no further force is needed for these accelerations
        q, qd = q_eq + z[:4], z[4:]
        residual = twin.dynamics.inverse_dynamics(table, q, qd, table.accelerations(q, qd, 500.0), 500.0)
        assert np.abs(residual).max() <= 1e-12 * (500.0 + k * abs(q[3]) + d * abs(qd[3]))  # round-off of the forces


@pytest.fixture(scope="module")
def runs(table):
    if kernels.load()[0] is None:
        pytest.skip(kernels.load()[1])
    loaded = table.with_specimen(frame(0.02))
    return {(name, drive): {kind: twin.simulate(facility, BURST, drive=drive, kernel=kind, rtol=1e-8)
                            for kind in ("compiled", "python")}
            for name, facility in (("bare", table), ("frame", loaded)) for drive in ("force", "stroke", "servo")}


@pytest.mark.parametrize("case", [(n, d) for n in ("bare", "frame") for d in ("force", "stroke", "servo")])
def test_compiled_and_python_runs_agree(runs, case):
    a, b = runs[case]["compiled"], runs[case]["python"]
    assert np.all(a.q[:, :3] == 0.0) and np.all(b.q[:, :3] == 0.0)
    excursion = np.abs(b.q - b.q[0]).max(axis=0)
    assert excursion[3] > 1e-6  # the platen moves
    for x, y in ((a.q, b.q), (a.qd, b.qd)):
        assert np.all(np.abs(x - y).max(axis=0) <= ROUND_OFF * np.abs(y - y[0]).max(axis=0) + 1e-18)
    assert a.stats["rhs_evaluations"] == b.stats["rhs_evaluations"]
    assert a.energy.closes and b.energy.closes


# --------------------------------------------------------------------------- the file and the CLI


def test_the_file_reads_with_a_generated_platen(table):
    assert table.foundation == "rigid" and table.table_mass == 1500.0
    assert table.reaction_mass_mass == math.inf and table.total_mass == 1500.0
    assert table.servo.control_law == "displacement" and table.servo.gains.displacement == pytest.approx(200.0)
    assert table.free_model.nv == 1 and table.sources["urdf"] == "generated from [table.mass]"
    # the generated slide's limits are the file's
    assert float(table.model.upperPositionLimit[table.model.idx_qs[TABLE_JOINT]]) == table.limits.stroke
    described = channel_registry(table)
    assert "relative to the rigid floor" in described["Q4"].description
    assert "held at 0" in described["Q3"].description


def test_the_writer_writes_it_back(tmp_path, table):
    loaded = table.with_specimen(frame(0.02))
    path = write_facility(loaded, tmp_path / "written.toml")
    assert 'foundation = "rigid"' in path.read_text()
    back = twin.Facility.from_files(None, path)
    assert back.foundation == "rigid" and back.structure == loaded.structure
    assert [m.frequency for m in twin.modes(back)] == pytest.approx([m.frequency for m in twin.modes(loaded)],
                                                                    rel=1e-12)


def record_file(tmp_path, n=300):
    path = tmp_path / "short.txt"
    rec = twin.el_centro()
    np.savetxt(path, np.column_stack([rec.t[:n], rec.acc[:n]]))
    return str(path)


def specimen_file(tmp_path):
    path = tmp_path / "frame.toml"
    path.write_text('[specimen]\nkind = "shear_frame"\nsource = "test"\nmasses = { value = [400.0, 300.0], unit = "kg" }\n'
                    'stiffnesses = { value = [2.0e6, 1.5e6], unit = "N/m" }\ndamping_ratio = { value = 0.02, unit = "-" }\n'
                    'heights = { value = [1.0, 2.0], unit = "m" }\n')
    return str(path)


def test_the_cli_runs_it(tmp_path, capsys):
    facility, record = ["--facility", str(RIGID_TABLE)], ["--record", record_file(tmp_path)]
    assert main(["simulate", *facility, *record, "--drive", "servo", "--specimen", specimen_file(tmp_path),
                 "--out", str(tmp_path / "o"), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "floor" in printed and re.search(r"^Q1\s+0\s+0\s+m", printed, re.M)
    assert main(["check", *facility, *record, "--drive", "servo", "--no-search"]) == 0
    printed = capsys.readouterr().out
    assert "reaction mass" not in printed  # the floor does not move
    assert "the overturning moment is the specimen's on the top plate" in printed
    assert main(["check", *facility, *record, "--drive", "stroke", "--no-search", "--mass", "500"]) == 0
    assert main(["modes", *facility, "--specimen", specimen_file(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "oil column" in printed and "storey_2" in printed and "sliding" not in printed
    assert main(["frf", *facility, "--drive", "servo", "--points", "4"]) == 0


# --------------------------------------------------------------------------- refusals

SPRINGS = '[[soil.springs]]\nsource = "t"\nx = [0.0]\ny = [0.0]\nangle_deg = [0.0]\nk = [1.0e9]\n'
FILE_ERRORS = {
    "soil springs": ([(r'(foundation = "rigid")', r'\1\n\n' + SPRINGS.replace("\n", r"\n"))],
                     r"foundation = 'rigid' with 1 soil spring\(s\): a rigid foundation has no reaction mass that "
                     r"moves"),
    "sensors": ([(r'(foundation = "rigid")', r'\1\n\n[sensors.B]\nx = 1.0\ny = 0.0\n')],
                r"foundation = 'rigid' with sensors \['B'\]"),
    "a platen on soil": ([(r'foundation = "rigid"\n', "")],
                         r"field 'table.mass' needs foundation = \"rigid\""),
    "a platen and a URDF": ([(r'(foundation = "rigid")', r'\1\nurdf = "x.urdf"')],
                            r"fields 'urdf' and 'table.mass' are both given"),
    "an unknown foundation": ([(r'foundation = "rigid"', 'foundation = "floating"')],
                              r"field 'foundation' = 'floating': expected one of 'soil', 'rigid'"),
    "a platen in grams": ([(r'(\[table.mass\]\nvalue = 1500.0\nunit = )"kg"', r'\1"g"')],
                          r"field 'table.mass.unit' = 'g': expected 'kg'"),
}


@pytest.mark.parametrize("case", FILE_ERRORS)
def test_bad_combinations_are_refused_naming_file_and_field(tmp_path, case):
    edits, message = FILE_ERRORS[case]
    text = RIGID_TABLE.read_text()
    for old, new in edits:
        assert len(re.findall(old, text)) == 1, old
        text = re.sub(old, new, text)
    path = tmp_path / "edited.toml"
    path.write_text(text)
    with pytest.raises(FacilityError, match=re.escape(str(path)) + ": " + message):
        twin.Facility.from_files(None, path)


def test_runs_and_estimates_that_would_move_the_floor_are_refused(table):
    with pytest.raises(ValueError, match=r"Q1..Q3 are held at 0 by the rigid foundation"):
        twin.simulate(table, BURST, drive="force", initial={"qd": [0.0, 0.0, 1e-3, 0.0]})
    with pytest.raises(ValueError, match=r"parameter\(s\) \['horizontal_stiffness'\] are the soil's, but rigid_table "
                                         r"stands on a rigid foundation"):
        soil_variant(table, {"horizontal_stiffness": 2.0, "oil_column_stiffness": 0.9})
    with pytest.raises(ValueError, match=r"Estimator: parameter\(s\) \['vertical_damping'\] are the soil's"):
        Estimator(table, ["vertical_damping"], drive="stroke", record=BURST)
    assert soil_variant(table, {"oil_column_stiffness": 0.9}).oil_column_stiffness == pytest.approx(
        0.9 * table.oil_column_stiffness)
    with pytest.raises(FacilityError, match=r"from_parameters: foundation = 'rigid' with \{'reaction_mass_mass': 100000.0\}"):
        twin.Facility.from_parameters(1e5, table_mass=1500.0, foundation="rigid")
    made = twin.Facility.from_parameters(table_mass=1500.0, foundation="rigid",
                                         oil_column_stiffness=table.oil_column_stiffness)
    assert made.foundation == "rigid" and made.free_model.nv == 1
    assert twin.modes(made)[0].frequency == pytest.approx(twin.modes(table)[0].frequency, rel=1e-3)  # d4 = 0 there


def test_batch_rows_with_their_payload_are_kernels_built_with_that_payload_on_a_rigid_foundation():
    """The estimator's per-row payload inertia reaches the free chain's table (joint 1 of the
    chain above the locked planar joint): each row's rates are those of kernels built on
    `with_payload_mass` (a second model: the URDF and both chains rebuilt), to round-off."""
    from twin.drive import make_drive
    from twin.estimation import PayloadMap
    from twin.specimens import with_payload_mass

    table = twin.Facility.from_files(None, RIGID_TABLE).with_specimen(twin.RigidBlock(mass=500.0, height=0.5))
    drive, q_eq = make_drive(table, BURST, "stroke"), twin.static_equilibrium(table)
    kernel = kernels.CompiledKernel(table, drive, q_eq)._kernel
    masses = np.array([300.0, 500.0, 650.0])
    z = np.zeros((3, kernel.size))
    z[:, [3, 7]] = np.random.default_rng(2).normal(size=(3, 2)) * [1e-3, 1e-2]  # Q4, Q4'
    sums = np.zeros((3, 10))
    rates = kernel.rhs_batch(0.1, z, sums, sums, PayloadMap(table).inertias(masses), TABLE_JOINT)
    for row, mass in enumerate(masses):
        heavier = with_payload_mass(table, float(mass))
        for built in (kernels.CompiledKernel(heavier, drive, q_eq), kernels.PythonKernel(heavier, drive, q_eq)):
            np.testing.assert_allclose(rates[row], built.rhs(0.1, z[row]), rtol=0, atol=1e-12 * np.abs(rates[row]).max())
    assert abs(rates[2, 7] / rates[0, 7] - 1) > 0.05  # the payload moves the table's acceleration
    np.testing.assert_array_equal(kernel.rhs_batch(0.1, z, sums, sums), kernels.CompiledKernel(table, drive, q_eq)
                                  ._kernel.rhs_batch(0.1, z, sums, sums))  # the model's own inertia put back


def test_the_payload_mass_is_recovered_on_a_rigid_foundation():
    """The servo drive, the measured force streamed with 1 % noise: the table's motion per newton
    tells its mass (platen 1500 kg + a block 30 % heavier than the file's 500 kg). Measured over
    seeds 5-7: 647-650 kg, standard error 2.2 kg, NIS per degree of freedom 0.8-1.0."""
    from twin.specimens import with_payload_mass

    table = twin.Facility.from_files(None, RIGID_TABLE).with_specimen(twin.RigidBlock(mass=500.0, height=0.5))
    record = twin.Record(dt=0.005, acc=BURST.acc[np.arange(160) % BURST.acc.size], name="4 Hz bursts")
    truth = twin.simulate(with_payload_mass(table, 650.0), record, drive="servo")
    names = ["Q4", "table_acc_x", "actuator_force"]
    m = twin.Measurements.from_result(truth, names, relative_noise=0.01, seed=5)
    noise = {n: 0.01 * float(np.sqrt(np.mean(truth.channels()[n][0] ** 2))) for n in names}
    e = Estimator(table, ["payload_mass"], drive="servo", record=record, input="actuator_force", noise=noise)
    e.run(m, ["Q4", "table_acc_x"])
    mass, sigma = e.parameters["payload_mass"], e.standard_errors["payload_mass"]
    assert abs(mass - 650.0) < 3 * sigma and abs(mass / 650.0 - 1) < 0.03, (mass, sigma)
