"""Linear analysis with a specimen on the table (issue 12): the state-space model against central
differences of the Python kernel's nonlinear right-hand side and of the specimen's output
kinematics, the coupled modes against an independent two-mass model, the notch a heavy storey
carves into the table's frequency response, and the linear model against the nonlinear twin in
time (a linear frame; a Bouc-Wen frame below yield, its residual second order)."""
import dataclasses
import math

import numpy as np
import pytest

import twin
from twin.force_elements import JointElements
from conftest import central_difference, column_error, lsim_of_stroke_drive
from twin.analysis.linearize import linearize
from twin.analysis.modes import format_modes, frequency_response, modes
from twin.drive import make_drive
from twin.kernels import PythonKernel, StateLayout
from twin.sensors import point_kinematics
from twin.specimens import specimen_response

# Two storeys, the lower yielding at ~5 mm: Bouc-Wen springs (internal states) and the modal
# damping matrix (a JointDamping) both present. n = 2 keeps the law differentiable at z = 0
# off rest too (n = 1 is refused there, see the last test).
LAW = twin.BoucWen(alpha=0.1, n=2, beta=2e4, gamma=2e4)
FRAME = twin.ShearFrame(masses=[20e3, 15e3], stiffnesses=[3e7, 2e7], damping_ratio=0.03, heights=[3.0, 6.5],
                        hysteresis=LAW)
FORCE_STEP = 1e3  # [N]: the right-hand side is linear in the command, any step is exact


@pytest.fixture(scope="module")
def frame_facility(eucentre):
    return eucentre.with_specimen(FRAME)


def kernel_at(facility, q_eq, force):
    """The Python kernel with a constant command ``force`` [N] (force drive)."""
    drive = make_drive(facility, twin.Record(dt=0.01, acc=np.zeros(3), name="zero"), "force", baseline=None)
    drive = dataclasses.replace(drive, command=np.full(drive.t.size, float(force)), after_end=float(force))
    return PythonKernel(facility, drive, q_eq)


def nonlinear(facility, q_op, z, force):
    """The kernel's z' and the outputs by the nonlinear route (`specimen_response`,
    `twin.sensors.point_kinematics`) at the state ``z`` about ``q_op`` under ``force``."""
    rate = kernel_at(facility, q_op, force).rhs(0.0, z)
    layout = StateLayout.of(facility)
    q, qd = q_op + z[layout.position], z[layout.velocity]
    qdd = rate[layout.velocity]
    response = specimen_response(facility, q[None], qd[None], qdd[None], z[layout.internal][None])
    a, b = facility.table_offset
    _, _, table = point_kinematics(q, qd, qdd, (a + q[3], b), (qd[3], 0.0), (qdd[3], 0.0))
    floors = np.column_stack([response.displacement[0], response.floor_acceleration[0]]).reshape(-1)  # per floor
    return rate, np.concatenate([z[layout.position], table[0], floors])


def output_rows(model, facility):
    names = [n for n, _ in twin.results.coordinates(facility)] + ["table_acc_x", "table_acc_y"]
    names += [f"floor_{i + 1}_{kind}" for i in range(FRAME.n_storeys) for kind in ("disp", "acc")]
    return [model.output_index(n) for n in names]


@pytest.mark.parametrize("at_rest", [True, False])
def test_state_space_matches_central_differences_of_the_kernel(frame_facility, at_rest):
    """A, B against the Python kernel's rhs (force drive, the command entering as F), C, D
    against the specimen's and the table's nonlinear kinematics, at the static equilibrium and
    at a state far from it (every rate non-zero, a command acting). Steps ~1e-3 of each
    component's scale: truncation O(h^2) ~ 1e-8 relative and round-off eps |f| / h ~ 1e-11; off
    rest the Bouc-Wen |z|^2 term adds u' beta h_z = 0.2 x 2e4 x 1e-8 = 4e-5 on a column of
    (1 - alpha) k / m ~ 1.2e3, 3e-8 (h_z = 1e-8 m). Measured 2e-10 at rest, 2.3e-8 off it
    (tolerance 1e-7); a missing term (the Bouc-Wen z coupling or rate, the damping matrix, the
    tilting stroke axis of a floor's acceleration) fails by >= 1e-3."""
    facility = frame_facility
    layout = StateLayout.of(facility)
    nv = layout.nv
    q_eq = twin.static_equilibrium(facility)
    if at_rest:
        q_op, qd_op, force = q_eq, np.zeros(nv), 0.0
    else:
        q_op = q_eq + np.array([2e-3, -5e-3, 0.02, 0.15, 4e-3, -2e-3])
        qd_op, force = np.array([0.05, -0.03, 0.1, 0.8, 0.2, -0.1]), 3e5
    model = linearize(facility, drive="force", q=q_op, qd=qd_op, actuator_force=force)
    assert model.A.shape == (layout.size, layout.size) and model.mass_matrix.shape == (nv, nv)
    assert model.state_names == ("Q1", "Q2", "Q3", "Q4", "storey_1", "storey_2", "Q1_dot", "Q2_dot", "Q3_dot",
                                 "Q4_dot", "storey_1_dot", "storey_2_dot", "storey_1_z", "storey_2_z")
    # the internal states at the operating point: the settled ones, as linearize takes them
    z_op = JointElements(facility.model, facility.joint_elements).settled(list(q_op))
    x0 = np.concatenate([np.zeros(nv), qd_op, z_op, [force]])
    steps = np.concatenate([[1e-6, 1e-6, 1e-7, 1e-5, 1e-6, 1e-6], [1e-5, 1e-5, 1e-6, 1e-4, 1e-5, 1e-5],
                            [1e-8, 1e-8], [FORCE_STEP]])
    rhs = central_difference(lambda x: nonlinear(facility, q_op, x[:-1], x[-1])[0], x0, steps)
    outputs = central_difference(lambda x: nonlinear(facility, q_op, x[:-1], x[-1])[1], x0, steps)
    assert column_error(np.hstack([model.A, model.B]), rhs).max() < 1e-7
    rows = output_rows(model, facility)
    assert column_error(np.hstack([model.C[rows], model.D[rows]]), outputs).max() < 1e-7
    # at rest the Bouc-Wen rows are z' = (A - |z|^n gamma) u' for the settled z ~ A u: ~A
    if at_rest:
        for j, joint in enumerate(FRAME.joints):
            row = model.A[2 * nv + j]
            assert row[model.state_names.index(f"{joint}_dot")] == pytest.approx(LAW.A, rel=1e-6)
            assert np.count_nonzero(row) == 1


def test_coupled_modes_of_a_storey_on_the_oil_column(eucentre):
    """A one-storey frame on EUCENTRE with the soil made 1e6 x stiffer (the reaction mass's
    modes at ~7 kHz): the two low modes are those of the table m_t on the oil column (k4, d4)
    carrying the storey (m, k, c = 2 zeta sqrt(k m)), in (Q4, drift u)

        [[m_t + m, m], [m, m]] x'' + diag(d4, c) x' + diag(k4, k) x = 0.

    The reaction mass's compliance shifts them by ~ (m_t / m_I) (f / f_soil)^2 ~ 1e-7 and the
    eigensolver resolves them to eps ||A|| / |lambda| ~ 1e-8 relative. Measured 8.3e-8 (and
    8.3e-6 with the soil 1e4 x stiffer: the coupling, as 1 / stiffness); tolerance 1e-6.
    """
    m, k, zeta = 30e3, 30e3 * (2 * math.pi * 5.0) ** 2, 0.02
    frame = twin.ShearFrame(masses=[m], stiffnesses=[k], damping_ratio=zeta, heights=[2.5])
    stiff = eucentre.modified(
        springs=dataclasses.replace(eucentre.springs, coefficient=eucentre.springs.coefficient * 1e6),
        note="soil 1e6 x stiffer: a fixed reaction mass")
    facility = stiff.with_specimen(frame)
    found = modes(facility)
    low = sorted((md for md in found if md.frequency < 100.0), key=lambda md: md.frequency)
    m_t, k4, d4 = facility.table_mass, facility.oil_column_stiffness, facility.oil_column_damping
    M = np.array([[m_t + m, m], [m, m]])
    C = np.diag([d4, 2 * zeta * math.sqrt(k * m)])
    K = np.diag([k4, k])
    minv = np.linalg.inv(M)
    small = np.linalg.eigvals(np.block([[np.zeros((2, 2)), np.eye(2)], [-minv @ K, -minv @ C]]))
    expected = np.sort_complex(small[small.imag > 0])
    got = np.sort_complex(np.array([md.eigenvalue for md in low]))
    assert len(low) == 2
    np.testing.assert_allclose(got, expected, rtol=1e-6)
    # the storey's mode is named after it, the table's stays the oil column's
    assert [md.name for md in low] == ["storey_1", "oil column"]
    assert low[0].coordinates[4] == "storey_1" and low[0].dominant == 4
    assert "storey_1 [m]" in format_modes(found)


def test_a_heavy_storey_notches_the_tables_frequency_response(eucentre):
    """The 100 t, 4 Hz, 1 %-damped storey of issue 12: |table_acc_x / reference acceleration|
    (stroke drive) has its minimum within 5 % of 4 Hz, at least 2x deeper than with the rigid
    payload there (the simulated white-noise test in test_specimens.py measured 4.03 Hz, 8.6x).
    At the storey's fixed-base frequency its base's apparent mass m (1 + 2 i zeta) / (2 i zeta)
    ~ 50 m swamps the table's: the table nearly stops, to O(zeta^2) of 4 Hz from the storey
    alone, the rest of the facility moving it by less than its 1 % half-power band; 1 % here.
    Measured: 3.996 Hz, 6.9x deeper (the simulated FRF's 4.03 Hz sits on a 0.12 Hz grid)."""
    mass = 1e5
    frame = twin.ShearFrame(masses=[mass], stiffnesses=[mass * (2 * math.pi * 4.0) ** 2], damping_ratio=0.01,
                            heights=[2.0])
    f = np.linspace(2.0, 6.0, 4001)

    def magnitude(facility):
        h = frequency_response(linearize(facility, drive="stroke"), f, ["table_acc_x"])["table_acc_x"]
        return np.abs(h / (2j * math.pi * f) ** 2)  # per unit reference acceleration

    flexible, rigid = magnitude(eucentre.with_specimen(frame)), magnitude(eucentre)
    notch = int(np.argmin(flexible))
    assert f[notch] == pytest.approx(4.0, rel=0.01)
    assert rigid[notch] > 2 * flexible[notch]


def test_an_eucentre_without_specimen_keeps_its_names(eucentre):
    model = linearize(eucentre)
    assert model.state_names == ("Q1", "Q2", "Q3", "Q4", "Q1_dot", "Q2_dot", "Q3_dot", "Q4_dot")
    assert model.coordinate_names == ("Q1", "Q2", "Q3", "Q4") and model.A.shape == (8, 8)
    assert {md.name for md in modes(model)} == {"sliding", "vertical", "rocking", "oil column"}
    assert "floor_1_acc" not in model.output_names


def test_bouc_wen_variables_add_zero_modes_named_after_them(frame_facility):
    """z' = A u' integrates: each Bouc-Wen variable adds a zero eigenvalue, a shift of z held in
    balance by the storeys' alpha-part, the coordinates then at -(1 - alpha) / alpha z."""
    found = modes(frame_facility)
    zero = [md for md in found if md.frequency == 0.0]
    assert sorted(md.name for md in zero) == ["storey_1_z", "storey_2_z"]
    elastic = [md.name for md in found if md.frequency > 0.0]
    assert "storey_1" in elastic and "storey_2" in elastic and "oil column" in elastic


def test_bad_operating_points_are_named(frame_facility):
    with pytest.raises(ValueError, match=r"q: expected 6 values \(one per Q1, Q2, Q3, Q4, storey_1, storey_2\), "
                                         r"got shape \(4,\)"):
        linearize(frame_facility, q=np.zeros(4))
    with pytest.raises(ValueError, match=r"actuator_force = nan"):
        linearize(frame_facility, actuator_force=math.nan)
    kinked = twin.Facility.eucentre().with_specimen(dataclasses.replace(
        FRAME, hysteresis=twin.BoucWen(alpha=0.1, n=1, beta=100.0, gamma=100.0)))
    qd = np.zeros(6)
    qd[4] = 0.1
    q = twin.static_equilibrium(kinked)
    q[4] = 0.0  # an undrifted first storey: z = 0, where n = 1 kinks
    with pytest.raises(ValueError, match=r"HystereticSpring\('storey_1'\) with n = 1 has no derivative at z = 0 "
                                         r"while its rate qd\[4\] = 0.1"):
        linearize(kinked, q=q, qd=qd)
    assert linearize(kinked).A.shape == (14, 14)  # at rest it is differentiable


def linear_and_nonlinear(facility, scale, names, rtol):
    """The stroke-driven twin under a 3 Hz sine (scaled by ``scale``) and the linear model under
    the same (r, r') (scipy lsim of the model driven by a_r): the largest difference of each
    output over its peak."""
    t = np.arange(0.0, 2.0, 0.002)
    record = twin.Record(dt=0.002, acc=np.sin(2 * np.pi * 3.0 * t), name="sine 3 Hz", source="test")
    result = twin.simulate(facility, record, drive="stroke", rtol=rtol, scale=scale)
    model = linearize(facility, drive="stroke")
    y = lsim_of_stroke_drive(model, make_drive(facility, record, "stroke", scale=scale).reference)
    channels = result.channels()
    floors_at_rest = np.cumsum(result.equilibrium[4:])  # the channels' floor displacements are absolute
    errors = {}
    for name in names:
        linear = y[:, model.output_index(name)]
        offset = floors_at_rest[int(name.split("_")[1]) - 1] if name.endswith("_disp") else 0.0
        errors[name] = np.abs(linear - (channels[name][0] - offset)).max() / np.abs(linear).max()
    return errors


def test_linear_model_reproduces_the_twin_with_a_frame_in_time(eucentre):
    """A linear two-storey frame under a stroke sine (storey drifts ~4 mm): the linear model's
    table, floor and reaction-mass outputs against the nonlinear twin's channels differ by the
    neglected nonlinearity, O(amplitude) ~ 1e-5 of the reaction mass's 0.1 mm, plus rtol 1e-9;
    measured <= 1.8e-5, tolerance 1e-4."""
    frame = dataclasses.replace(FRAME, hysteresis=None)
    names = ("table_acc_x", "B_acc_x", "Q3", "storey_1", "floor_1_acc", "floor_2_acc", "floor_2_disp")
    errors = linear_and_nonlinear(eucentre.with_specimen(frame), 1.0, names, 1e-9)
    assert max(errors.values()) < 1e-4, errors


def test_the_bouc_wen_linearisation_is_right_to_first_order(frame_facility):
    """The Bouc-Wen frame well below yield (drifts 43 and 4.3 um against 5 mm): what the linear
    model leaves out is the |z|^2 term, a residual of relative size ~ (u / u_y)^2, so it drops
    100x when the amplitude drops 10x (measured 98-100x, 1.5e-7..4.7e-7 at the smaller); a
    wrong first-order term (z' = A u', the -(1 - alpha) k z coupling) would leave a residual
    independent of the amplitude."""
    names = ("table_acc_x", "storey_1", "floor_2_acc")
    larger = linear_and_nonlinear(frame_facility, 0.01, names, 1e-10)
    smaller = linear_and_nonlinear(frame_facility, 0.001, names, 1e-10)
    for name in names:
        assert 80 < larger[name] / smaller[name] < 120, (name, larger[name], smaller[name])
        assert smaller[name] < 1e-6, name
