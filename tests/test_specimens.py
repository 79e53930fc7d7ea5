"""Shear frames on the table: fixed-base modes against their closed form, the floors' motion
against an independent modal (and Bouc-Wen) solution driven by the twin's own base motion, both
kernels to round-off, and the frame's inputs checked.

The independent route: in drift coordinates u (floor displacements x = L u relative to the top
plate, along the stroke axis), Newton along the axis for each floor gives

    M u'' + C u' + K u = -L^T diag(m) (a_b 1 - Q3'' h + g sin(Q3) 1)

with a_b the top plate's absolute acceleration along the axis (`SpecimenResponse.base_acceleration`),
Q3'' the reaction mass's rocking (a floor at height h above the plate feels -Q3'' h) and the
axis tilted by Q3 under gravity; the axis's centripetal term Q3'^2 x is below 1e-9 of it here.
The twin's own accelerations satisfy it to 4e-10 of the storey forces (the centripetal term
left out), and to round-off with it. Integrated exactly with the load linear between the
twin's samples (a first-order hold: SciPy's lsim), the replay's floors differ from the
twin's by the interpolation's O(dt^2) error, of the base motion's 11 Hz oil-column content
through the frame's 10 Hz third mode: 1.7e-4 of the peak at 2 ms samples, 4.3e-5 at 1 ms,
1.1e-5 at 0.5 ms (measured, with the stroke drive's exact reference between samples); the
comparison runs at 1 ms against 2e-4.
"""
import math
import re

import numpy as np
import pytest
from scipy.signal import StateSpace, lsim

import twin
from conftest import record_head
from twin.records import resample
from twin.analytic import rk4
from twin.force_elements import bouc_wen_rate

FRAME = twin.ShearFrame(masses=[20e3, 20e3, 15e3], stiffnesses=[3e7, 2.5e7, 2e7], damping_ratio=0.02)


@pytest.fixture(scope="module")
def record():
    return resample(record_head(4.0), 0.001)


def test_uniform_frame_has_the_closed_form_frequencies():
    # N equal storeys (m, k): omega_j = 2 sqrt(k/m) sin((2j - 1) pi / (2 (2N + 1)))
    m, k, n = 1e4, 2e7, 5
    frame = twin.ShearFrame(masses=[m] * n, stiffnesses=[k] * n, damping_ratio=0.05)
    omega, phi = frame.fixed_base_modes()
    expected = 2 * math.sqrt(k / m) * np.sin((2 * np.arange(1, n + 1) - 1) * math.pi / (2 * (2 * n + 1)))
    np.testing.assert_allclose(omega, expected, rtol=1e-12)
    M, C = frame.mass_matrix(), frame.damping_matrix()
    np.testing.assert_allclose(phi.T @ M @ phi, np.eye(n), atol=1e-12)
    np.testing.assert_allclose(phi.T @ C @ phi, np.diag(2 * 0.05 * expected), atol=1e-9 * expected.max())


def test_one_damping_ratio_per_mode_is_each_modes_own():
    # an isolated two-mass specimen (LNEC ST1D's, Henrique 2026): 5 % on the isolators' mode,
    # 0.7 % on the superstructure's; the damped eigenvalues of [[0, I], [-M^-1 K, -M^-1 C]] are
    # an independent route to each mode's ratio, -Re(lambda) / |lambda|
    frame = twin.ShearFrame(masses=[1790.0, 3950.0], stiffnesses=[37918.0, 427122.0], damping_ratio=[0.05, 0.007])
    M, K, C = frame.mass_matrix(), frame.stiffness_matrix(), frame.damping_matrix()
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag > 0]
    lam = lam[np.argsort(np.abs(lam))]
    np.testing.assert_allclose(-lam.real / np.abs(lam), [0.05, 0.007], rtol=1e-10)
    np.testing.assert_allclose(np.abs(lam), frame.fixed_base_modes()[0], rtol=1e-12)
    with pytest.raises(ValueError, match=r"damping_ratio = \[0.05\] must be one number or 2 \(one per mode\)"):
        twin.ShearFrame(masses=[1790.0, 3950.0], stiffnesses=[37918.0, 427122.0], damping_ratio=[0.05])
    with pytest.raises(ValueError, match=r"damping_ratio = \[0.05, 1.2\] must be numbers in \[0, 1\)"):
        twin.ShearFrame(masses=[1790.0, 3950.0], stiffnesses=[37918.0, 427122.0], damping_ratio=[0.05, 1.2])


def test_a_frame_file_with_one_damping_ratio_per_mode(tmp_path, eucentre):
    frame = twin.ShearFrame(masses=[1790.0, 3950.0], stiffnesses=[37918.0, 427122.0], damping_ratio=[0.05, 0.007])
    path = tmp_path / "isolated.toml"
    path.write_text('[specimen]\nkind = "shear_frame"\nmasses = { value = [1790.0, 3950.0], unit = "kg" }\n'
                    'stiffnesses = { value = [37918.0, 427122.0], unit = "N/m" }\n'
                    'damping_ratio = { value = [0.05, 0.007], unit = "-" }\n')
    assert twin.specimens.read_specimen(path) == frame
    written = twin.facility.write_facility(eucentre.with_specimen(frame), tmp_path / "carried.toml")
    assert twin.Facility.from_files(None, written).structure == frame


def base_load(frame, result, rocking=True):
    """``L^T diag(m) (a_b 1 - Q3'' h + g sin(Q3) 1)`` at the samples (n_times x n_storeys) [N]."""
    s, n = result.specimen_response, frame.n_storeys
    along = (s.base_acceleration[:, None] - rocking * result.qdd[:, 2:3] * np.asarray(frame.heights)
             + result.facility.gravity * np.sin(result.q[:, 2:3]))
    return along @ (np.tril(np.ones((n, n))).T @ np.diag(frame.masses)).T


def independent_drifts(frame, result, rocking=True):
    """The linear frame's drifts by the module docstring's route: the load linear between the
    samples, integrated exactly (SciPy's lsim: the matrix exponential with a first-order hold)."""
    n = frame.n_storeys
    M_inv = np.linalg.inv(frame.mass_matrix())
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-M_inv @ frame.stiffness_matrix(), -M_inv @ frame.damping_matrix()]])
    B = np.vstack([np.zeros((n, n)), -M_inv])
    system = StateSpace(A, B, np.hstack([np.eye(n), np.zeros((n, n))]), np.zeros((n, n)))
    x0 = np.concatenate([result.specimen_response.drift[0], np.zeros(n)])
    return lsim(system, base_load(frame, result, rocking), result.t, X0=x0)[1]


def bouc_wen_drift(frame, result, law, substeps=4):
    """A one-storey Bouc-Wen frame's drift: m u'' + c u' + alpha k u + (1 - alpha) k z = -load,
    z' of `bouc_wen_rate`, by classical RK4 (`twin.analytic.rk4`) at a quarter of the sample
    interval, the load linear between samples."""
    (m,), (k,) = frame.masses, frame.stiffnesses
    c = frame.damping_matrix()[0, 0]
    load = base_load(frame, result)[:, 0]
    t = result.t
    fine = np.linspace(t[0], t[-1], substeps * (t.size - 1) + 1)

    def rhs(time, y):
        u, ud, z = y
        force = np.interp(time, t, load)
        return np.array([ud, (-force - c * ud - law.alpha * k * u - (1 - law.alpha) * k * z) / m,
                         bouc_wen_rate(law.A, law.n, law.beta, law.gamma, ud, z)])

    y = rk4(rhs, fine, np.array([result.specimen_response.drift[0, 0], 0.0, result.internal[0, 0]]))
    return y[::substeps, 0]


def test_floors_satisfy_the_equations_of_the_frame_on_its_base(eucentre):
    result = twin.simulate(eucentre.with_specimen(FRAME), resample(record_head(4.0), 0.002))
    s, n = result.specimen_response, FRAME.n_storeys
    u, ud, udd = (h[:, 4:4 + n] for h in (result.q, result.qd, result.qdd))
    L = np.tril(np.ones((n, n)))
    x = u @ L.T
    along = (s.base_acceleration[:, None] - result.qdd[:, 2:3] * np.asarray(FRAME.heights)
             + eucentre.gravity * np.sin(result.q[:, 2:3]) - result.qd[:, 2:3] ** 2 * x)
    residual = udd @ FRAME.mass_matrix().T + ud @ FRAME.damping_matrix().T + u @ FRAME.stiffness_matrix().T \
        + along @ (L.T @ np.diag(FRAME.masses)).T
    np.testing.assert_array_less(np.abs(residual).max(axis=0), 1e-12 * np.abs(u @ FRAME.stiffness_matrix()).max(axis=0))


def test_floors_follow_the_modal_solution_driven_by_the_base(eucentre, record):
    result = twin.simulate(eucentre.with_specimen(FRAME), record)
    s = result.specimen_response
    displacement = np.cumsum(independent_drifts(FRAME, result), axis=1)
    peak = np.abs(displacement).max(axis=0)
    np.testing.assert_array_less(np.abs(s.displacement - displacement).max(axis=0), 2e-4 * peak)
    # the rocking term matters: the replay without -Q3'' h misses the bar (by 4.3e-2 of the peak)
    without = np.cumsum(independent_drifts(FRAME, result, rocking=False), axis=1)
    assert (np.abs(s.displacement - without).max(axis=0) > 2e-3 * peak).all()


def test_bouc_wen_storey_follows_its_ode(eucentre, record):
    law = twin.BoucWen(alpha=0.05, n=1.0, beta=80.0, gamma=20.0)  # yields at 1 cm
    frame = twin.ShearFrame(masses=[40e3], stiffnesses=[2e7], damping_ratio=0.02, heights=[3.0], hysteresis=law)
    result = twin.simulate(eucentre.with_specimen(frame), record, scale=2.0)
    drift = bouc_wen_drift(frame, result, law)
    peak = np.abs(drift).max()
    assert peak > 0.01  # it yields
    assert np.abs(result.specimen_response.drift[:, 0] - drift).max() < 3e-4 * peak  # measured 7.2e-5
    assert result.energy.hysteresis[-1] > 0 and result.energy.closes


def test_specimen_response_is_consistent(eucentre, record):
    result = twin.simulate(eucentre.with_specimen(FRAME), record)
    s = result.specimen_response
    # the top floor's balance: m_N a_N = storey force N (to round-off of the gravity and rocking terms)
    m_top = FRAME.masses[-1]
    inertia = m_top * s.floor_acceleration[:, -1]
    tilt = m_top * eucentre.gravity * np.sin(result.q[:, 2])
    np.testing.assert_allclose(-s.storey_force[:, -1], inertia + tilt, rtol=0, atol=1e-6 * np.abs(inertia).max())
    # and the whole frame's: the base shear (storey 1's elements) carries every floor's inertia
    load = (np.asarray(FRAME.masses) * (s.floor_acceleration + eucentre.gravity * np.sin(result.q[:, 2:3]))).sum(axis=1)
    np.testing.assert_allclose(-s.base_shear, load, rtol=0, atol=1e-6 * np.abs(load).max())
    # the payload's place: the rigid block is gone, the frame's 55 t are on the table
    assert result.facility.payload is None and result.facility.total_mass == pytest.approx(2178e3 + 65e3 + 55e3)


def test_both_kernels_agree_with_a_hysteretic_frame(eucentre, record):
    frame = twin.ShearFrame(masses=[20e3, 15e3], stiffnesses=[3e7, 2e7], damping_ratio=0.03,
                            hysteresis=twin.BoucWen(alpha=0.1, n=2.0, beta=5e3, gamma=5e3))
    facility = eucentre.with_specimen(frame)
    a, b = (twin.simulate(facility, record_head(2.0), kernel=k) for k in ("compiled", "python"))
    peak = np.abs(b.q - b.equilibrium).max(axis=0)
    np.testing.assert_array_less(np.abs(a.q - b.q).max(axis=0), 1e-9 * peak)
    np.testing.assert_allclose(a.specimen_response.storey_force, b.specimen_response.storey_force, rtol=0,
                               atol=1e-9 * np.abs(b.specimen_response.storey_force).max())


@pytest.mark.parametrize("kwargs, message", [
    (dict(masses=[1e3, 1e3], stiffnesses=[1e6], damping_ratio=0.02), r"2 masses and 1 stiffnesses"),
    (dict(masses=[1e3, -1.0], stiffnesses=[1e6, 1e6], damping_ratio=0.02), r"masses = \[1000.0, -1.0\] must be finite numbers > 0"),
    (dict(masses=[1e3], stiffnesses=[1e6], damping_ratio=1.5), r"damping_ratio = 1.5 must be a number in \[0, 1\)"),
    (dict(masses=[1e3, 1e3], stiffnesses=[1e6, 1e6], damping_ratio=0.0, heights=[3.0, 2.0]), r"must be 2 increasing heights"),
    (dict(masses=[1e3], stiffnesses=[1e6], damping_ratio=0.0, hysteresis="steel"), r"hysteresis = 'steel' must be a BoucWen"),
    (dict(masses="heavy", stiffnesses=[1e6], damping_ratio=0.0), r"masses = 'heavy' must be a sequence of numbers"),
    (dict(masses=[1e3, 1e-300], stiffnesses=[1e6, 1e6], damping_ratio=0.0),
     r"masses and stiffnesses give a fixed-base mode at 1\.\d+e\+152 Hz, above 10000 Hz"),
])
def test_bad_frames_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        twin.ShearFrame(**kwargs)


def test_with_specimen_needs_a_top_plate(eucentre):
    bare = twin.Facility.from_parameters(2e6, 1e8, 1e5, 3e5, springs=[(0, -1, 0.0, 1e9), (0, -1, 1.5708, 1e9),
                                                                    (5, -1, 1.5708, 1e9)],
                                         oil_column_stiffness=5e8)
    with pytest.raises(twin.FacilityError, match=r"with_specimen needs the URDF's 'specimen' link fixed to 'table'"):
        bare.with_specimen(FRAME)
    clashing = eucentre.modified(urdf=eucentre.urdf.replace("</robot>", '<link name="floor_1"><inertial><mass value="1"/>'
                                 '<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>'
                                 '<joint name="extra" type="fixed"><parent link="table"/><child link="floor_1"/></joint>'
                                 '</robot>'), note="a link named floor_1")
    with pytest.raises(twin.FacilityError, match=r"with_specimen: the URDF already has \['floor_1'\]"):
        clashing.with_specimen(FRAME)


def test_a_heavy_specimen_notches_the_tables_frequency_response(eucentre):
    """A 100 t, 4 Hz, 1 %-damped storey (the control-structure interaction of issue 12): the
    table's FRF from white noise (stroke drive, the noise as given) has its notch within 5 % of
    4 Hz, at least twice deeper than with the rigid payload (measured 8.6x at 4.03 Hz)."""
    from scipy import signal

    rng = np.random.default_rng(1)
    dt = 0.002
    noise = signal.sosfiltfilt(signal.butter(4, [0.5, 25], btype="band", fs=1 / dt, output="sos"),
                               rng.normal(0, 1, int(40 / dt)))
    record = twin.Record(dt=dt, acc=0.5 * noise / noise.std(), name="white noise")
    mass = 100e3
    frame = twin.ShearFrame(masses=[mass], stiffnesses=[mass * (2 * math.pi * 4.0) ** 2], damping_ratio=0.01,
                            heights=[2.0])

    def frf(facility):
        result = twin.simulate(facility, record, baseline=None)
        f, cross = signal.csd(result.reference_acceleration, result.table_acceleration[:, 0], fs=1 / dt, nperseg=4096)
        return f, np.abs(cross / signal.welch(result.reference_acceleration, fs=1 / dt, nperseg=4096)[1])

    f, flexible = frf(eucentre.with_specimen(frame))
    _, rigid = frf(eucentre)
    band = (f > 2) & (f < 6)
    notch = np.argmin(flexible[band])
    assert f[band][notch] == pytest.approx(4.0, rel=0.05)
    assert rigid[band][notch] > 2 * flexible[band][notch]


def test_a_specimen_file_on_the_command_line(tmp_path, capsys):
    from twin.cli import main
    from twin.facility import bundled_model

    path = str(bundled_model("specimens/three_storey_frame.toml"))
    frame = twin.specimens.read_specimen(path)
    assert frame.n_storeys == 3 and frame.hysteresis[0].beta == 25.0
    code = main(["simulate", "--specimen", path, "--t-end", "4", "--quiet", "--out", str(tmp_path / "o")])
    assert code == 0
    out = capsys.readouterr().out
    assert "floor     displacement [m]" in out and "base shear" in out
    header = (tmp_path / "o" / "response.csv").read_text().splitlines()[0]
    assert "floor_3_disp [m]" in header and "base_shear [N]" in header and "storey_1_z [m]" in header


def test_the_flexible_specimen_loads_the_overturning_limit(eucentre, record):
    result = twin.simulate(eucentre.with_specimen(FRAME), record)
    check = next(c for c in result.limit_checks() if c.name == "overturning_moment")
    assert check.demand > 0
    # about the plate, in the table's frame: each floor's inertia force along the axis times its
    # height, its weight times its sway (P-Delta), its rotational inertia; to the small-tilt terms
    s = result.specimen_response
    c, sn = np.cos(result.q[:, 2:3]), np.sin(result.q[:, 2:3])
    g, h, m = eucentre.gravity, np.asarray(FRAME.heights), np.asarray(FRAME.masses)
    along = s.floor_acceleration + g * sn
    rotational = sum(m_i * twin.specimens.FLOOR_GYRATION ** 2 for m_i in FRAME.masses)
    expected = (m * (g * c * s.displacement - h * along)).sum(axis=1) + rotational * result.qdd[:, 2]
    np.testing.assert_allclose(s.overturning_moment, expected, rtol=0, atol=1e-3 * check.demand)


def test_a_pier_file(tmp_path):
    path = tmp_path / "pier.toml"
    path.write_text('[specimen]\nkind = "cantilever"\nmass = { value = 3e4, unit = "kg" }\n'
                    'height = { value = 6.0, unit = "m" }\nstiffness = { value = 2.5e8, unit = "N m/rad" }\n'
                    'damping_ratio = { value = 0.03, unit = "-" }\n[specimen.hysteresis]\n'
                    'alpha = { value = 0.1, unit = "-" }\nn = { value = 1.0, unit = "-" }\n'
                    'beta = { value = 200.0, unit = "1/rad^n" }\ngamma = { value = 200.0, unit = "1/rad^n" }\n')
    pier = twin.specimens.read_specimen(path)
    assert pier == twin.Cantilever(mass=3e4, height=6.0, stiffness=2.5e8, damping_ratio=0.03,
                                   hysteresis=twin.BoucWen(alpha=0.1, n=1.0, beta=200.0, gamma=200.0))
    path.write_text(path.read_text().replace('"1/rad^n"', '"1/m^n"', 1))
    with pytest.raises(twin.FacilityError, match=r"field 'specimen.hysteresis.beta.unit' = '1/m\^n': expected '1/rad\^n'"):
        twin.specimens.read_specimen(path)


@pytest.mark.parametrize("text, message", [
    ('[specimen]\nkind = "tower"\n', r"field 'specimen.kind' = 'tower': expected one of \['cantilever', 'shear_frame'\]"),
    ('[specimen]\nkind = "shear_frame"\nmasses = { value = [1e3], unit = "t" }\n', r"field 'specimen.masses.unit' = 't': expected 'kg'"),
    ('[specimen]\nkind = "shear_frame"\nmasses = { value = [1e3], unit = "kg" }\n', r"missing field 'specimen.stiffnesses'"),
    ('[specimen]\nkind = "shear_frame"\nmass = 1\n', r"unknown field\(s\) specimen.mass"),
    ('[specimen]\nkind = "shear_frame"\nmasses = { value = [1e3], unit = "kg" }\nstiffnesses = { value = [-1.0], unit = "N/m" }\n'
     'damping_ratio = { value = 0.02, unit = "-" }\n', r"stiffnesses = \[-1.0\] must be finite numbers > 0"),
    ('[frame]\n', r"no \[specimen\] table"),
])
def test_bad_specimen_files_are_refused(tmp_path, text, message):
    path = tmp_path / "specimen.toml"
    path.write_text(text)
    with pytest.raises(twin.FacilityError, match=rf"^{re.escape(str(path))}: .*{message}"):
        twin.specimens.read_specimen(path)


PIER = twin.Cantilever(mass=30e3, height=6.0, stiffness=2.5e8, damping_ratio=0.03)


def test_pier_satisfies_its_moment_balance_about_the_moving_base(eucentre):
    """The pier as a rigid body pivoting at the plate point P: the base's moment M (counter-
    clockwise on the pier: k theta + c theta', theta leaning it clockwise) and gravity balance
    I phi'' + m rho x a_T (phi = Q3 - theta its absolute angle, rho = T - P), with P's and the
    top T's world accelerations from Pinocchio's frame kinematics (not from twin.specimens), and
    gravity's P-Delta rho x (0, -m g) in it."""
    import pinocchio as pin
    from twin.dynamics import pinocchio_configuration, pinocchio_velocity, to_body

    facility = eucentre.with_specimen(PIER)
    result = twin.simulate(facility, resample(record_head(4.0), 0.002))
    model, data = facility.model, facility.model.createData()
    m, h, g = PIER.mass, PIER.height, eucentre.gravity
    pier = model.getJointId("rocking")
    top = pin.SE3(np.eye(3), np.array([0.0, h, 0.0]))  # the top mass in the pier joint's frame
    residuals, scale = [], 0.0
    for i in range(0, result.t.size, 20):
        q, qd, qdd = result.q[i], result.qd[i], result.qdd[i]
        c, s = np.cos(q[2]), np.sin(q[2])
        v = pinocchio_velocity(q, qd)
        bx, by = to_body(c, s, qdd[0], qdd[1])
        a = np.r_[bx + qd[2] * v[1], by - qd[2] * v[0], qdd[2:]]
        pin.forwardKinematics(model, data, pinocchio_configuration(q), v, a)
        frame_P = data.oMi[pier]
        placement_T = frame_P * top
        # the pier's spatial velocity and acceleration in the world frame, at a point: classical
        # acceleration = spatial linear + alpha x r + omega x (velocity at r)
        spatial_v, spatial_a = frame_P.act(data.v[pier]), frame_P.act(data.a[pier])

        def classical(point):
            velocity = spatial_v.linear + np.cross(spatial_v.angular, point)
            return spatial_a.linear + np.cross(spatial_a.angular, point) + np.cross(spatial_v.angular, velocity)

        a_T, a_P = classical(placement_T.translation), classical(frame_P.translation)
        rho = (placement_T.translation - frame_P.translation)[:2]
        phi_dd = qdd[2] - qdd[4]
        moment = PIER.stiffness * q[4] + PIER.base_damping(g) * qd[4]
        gravity = rho[0] * (-m * g)
        inertial = PIER.top_inertia * phi_dd + m * (rho[0] * a_T[1] - rho[1] * a_T[0])
        residuals.append(moment + gravity - inertial)
        scale = max(scale, abs(moment), abs(m * h * a_P[0]))
    assert np.abs(residuals).max() < 1e-8 * scale
    assert np.abs(result.q[:, 4]).max() > 1e-4  # it does rock
    # the specimen's top acceleration along the stroke is Pinocchio's too (last sample)
    e = np.array([np.cos(result.q[i, 2]), np.sin(result.q[i, 2])])
    assert result.specimen_response.floor_acceleration[i, 0] == pytest.approx(a_T[:2] @ e, rel=1e-9, abs=1e-12)
    assert result.energy.closes


def test_pier_frequency_is_its_p_delta_softened_closed_form(eucentre):
    """Free rocking of a light pier (2 t on the 125 t table): omega^2 = (k - m g h) / (I + m h^2)
    to the table's and reaction mass's participation (< 0.5 %)."""
    pier = twin.Cantilever(mass=2e3, height=5.0, stiffness=3e6, damping_ratio=0.0)
    facility = eucentre.with_specimen(pier)
    record = twin.Record(dt=0.001, acc=np.zeros(3001), name="rest")
    result = twin.simulate(facility, record, drive="force", initial={"q": [0, 0, 0, 0, 0.01]}, rtol=1e-9)
    th = result.q[:, 4] - result.equilibrium[4]
    down = np.flatnonzero((th[:-1] > 0) & (th[1:] <= 0))
    crossings = result.t[down] + 0.001 * th[down] / (th[down] - th[down + 1])
    frequency = 1 / np.diff(crossings).mean()
    J = pier.top_inertia + pier.mass * pier.height ** 2
    expected = math.sqrt((pier.stiffness - pier.mass * eucentre.gravity * pier.height) / J) / (2 * math.pi)
    assert frequency == pytest.approx(expected, rel=5e-3)
    # and without the P-Delta it would be measurably stiffer
    assert math.sqrt(pier.stiffness / J) / (2 * math.pi) > 1.01 * frequency  # m g h / k = 3.3 %: 1.7 % in f


def test_a_pier_that_cannot_stand_is_refused(eucentre):
    with pytest.raises(twin.FacilityError, match=r"Cantilever: stiffness = 1000.0 N m/rad does not hold the pier up"):
        eucentre.with_specimen(twin.Cantilever(mass=30e3, height=6.0, stiffness=1e3, damping_ratio=0.02))
    with pytest.raises(ValueError, match=r"Cantilever: height = -1.0 must be a finite number > 0"):
        twin.Cantilever(mass=30e3, height=-1.0, stiffness=1e8, damping_ratio=0.02)
    # sqrt(k / (m h^2 + m)) = sqrt(1e300 / 37) rad/s
    with pytest.raises(ValueError, match=r"Cantilever: mass, height and stiffness give a fixed-base mode at "
                                         r"2\.6\d+e\+148 Hz, above 10000 Hz"):
        twin.Cantilever(mass=1.0, height=6.0, stiffness=1e300, damping_ratio=0.02)


def test_plan_checks_the_specimens_drifts_and_floor_accelerations(eucentre):
    record = record_head(6.0)
    planned = twin.plan(eucentre, record, specimen=FRAME, specimen_limits={"drift": 0.004},
                        find_max_scale=True)
    drifts = [d for d in planned.demands if d.name.endswith("drift")]
    floors = [d for d in planned.demands if d.name.endswith("acceleration") and d.name.startswith("floor")]
    assert len(drifts) == len(floors) == 3 and all(d.capacity == 0.004 for d in drifts)
    assert all(d.capacity is None for d in floors)
    # a linear frame: the largest scale puts the governing drift on its limit
    worst = max(drifts, key=lambda d: d.demand)
    assert planned.governing == worst.name
    at_limit = twin.simulate(eucentre.with_specimen(FRAME), record, scale=planned.max_scale)
    assert np.abs(at_limit.specimen_response.drift).max() == pytest.approx(0.004, rel=2e-3)
    with pytest.raises(ValueError, match=r"specimen_limits\['drift'\] = -1 must be finite and > 0 \[m\]"):
        twin.plan(eucentre, record, specimen=FRAME, specimen_limits={"drift": -1})
    with pytest.raises(ValueError, match=r"specimen_limits \['sway'\]: expected some of"):
        twin.plan(eucentre, record, specimen=FRAME, specimen_limits={"sway": 1.0})


def test_sweeps_and_calibration_vary_the_specimen(eucentre):
    from twin.analysis.calibration import run_with, specimen_variant

    facility = eucentre.with_specimen(FRAME)
    stiffer = specimen_variant(facility, {"specimen_stiffness": 4.0, "specimen_damping_ratio": 0.05})
    omega = stiffer.structure.fixed_base_modes()[0]
    np.testing.assert_allclose(omega, 2.0 * FRAME.fixed_base_modes()[0], rtol=1e-12)  # sqrt(4)
    assert len(stiffer.joint_elements) == len(facility.joint_elements)  # replaced, not added
    assert stiffer.structure.damping_ratio == 0.05 and stiffer.urdf == facility.urdf
    record = record_head(3.0)
    softer, harder = (run_with(facility, record, {"specimen_stiffness": f, "initial_Q1": 0.0}, variant=specimen_variant)
                      for f in (0.5, 2.0))
    assert np.abs(softer.specimen_response.drift).max() > np.abs(harder.specimen_response.drift).max()
    with pytest.raises(ValueError, match=r"specimen_variant: \['specimen_stiffness'\] given, but .* has no flexible specimen"):
        specimen_variant(eucentre, {"specimen_stiffness": 2.0})


def test_a_yielding_frame_settles_like_the_linear_one():
    """On the rocking soil (a real tilt), a Bouc-Wen frame settles on its elastic branch: the
    linear frame's equilibrium, z = u at the start, even with alpha = 0."""
    rocking = twin.Facility.bundled("eucentre_rocking")
    law = twin.BoucWen(alpha=0.0, n=1.0, beta=25.0, gamma=25.0)
    yielding = twin.ShearFrame(masses=FRAME.masses, stiffnesses=FRAME.stiffnesses, damping_ratio=0.02,
                               heights=FRAME.heights, hysteresis=law)
    linear_eq = twin.static_equilibrium(rocking.with_specimen(FRAME))
    yielding_eq = twin.static_equilibrium(rocking.with_specimen(yielding))
    np.testing.assert_allclose(yielding_eq, linear_eq, rtol=1e-9, atol=1e-15)
    assert abs(linear_eq[4]) > 1e-7  # the tilt does load the storeys
    run = twin.simulate(rocking.with_specimen(yielding), record_head(0.5))
    np.testing.assert_allclose(run.internal[0], yielding_eq[4:7], rtol=0, atol=1e-15)


@pytest.mark.parametrize("make, message", [
    (lambda: twin.ShearFrame(masses=[1e3] * 3, stiffnesses=[1e6] * 3, damping_ratio=0.0, heights="369"),
     r"heights = '369' must be a sequence of numbers"),
    (lambda: twin.ShearFrame(masses=[True], stiffnesses=[1e6], damping_ratio=0.0), r"masses = \[True\] must be a sequence"),
    (lambda: twin.ShearFrame(masses={1e4: 1}, stiffnesses=[1e6], damping_ratio=0.0), r"masses = \{10000.0: 1\} must be"),
    (lambda: twin.ShearFrame(masses=[1e3], stiffnesses=[1e6], damping_ratio=0.0, hysteresis=5), r"hysteresis = 5 must be a BoucWen"),
    (lambda: twin.Cantilever(mass="3e4", height=6.0, stiffness=1e8, damping_ratio=0.02), r"mass = '3e4' must be a finite number > 0"),
    (lambda: twin.Cantilever(mass=True, height=6.0, stiffness=1e8, damping_ratio=0.02), r"mass = True must be"),
    (lambda: twin.JointDamping("storey_1", [[1.0]]), r"joints = 'storey_1' must be distinct joint names"),
    (lambda: twin.JointDamping(("a", "a"), np.eye(2)), r"must be distinct joint names"),
    (lambda: twin.JointDamping(("a",), [[float("nan")]]), r"matrix = \[\[nan\]\] must be finite"),
    (lambda: twin.JointDamping(("a",), "x"), r"matrix = 'x' must be numbers"),
    (lambda: twin.BoucWen(alpha=0.1, n=1, beta=-100, gamma=-100), r"beta \+ gamma = -200 < 0 with A = 1.0"),
    (lambda: twin.RigidBlock(6e4, 1.2, 2.0), r"RigidBlock footprint = 2.0 must be 2 numbers"),
])
def test_odd_specimen_inputs_are_refused(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_odd_facility_and_run_inputs_are_refused(eucentre):
    with pytest.raises(twin.FacilityError, match=r"joint_elements = 5 must be a list or tuple"):
        eucentre.modified(joint_elements=5, note="x")
    with pytest.raises(twin.FacilityError, match=r"structure = 'junk' must be a twin.ShearFrame"):
        eucentre.modified(structure="junk", note="x")
    with pytest.raises(twin.FacilityError, match=r"structure ShearFrame's joints \['storey_1', 'storey_2', 'storey_3'\] "
                                                 r"are not in the URDF"):
        eucentre.modified(structure=FRAME, note="x")
    with pytest.raises(twin.FacilityError, match=r"already carries a ShearFrame"):
        eucentre.with_specimen(FRAME).with_specimen(FRAME)
    record = record_head(0.2)
    framed = eucentre.with_specimen(FRAME)
    with pytest.raises(ValueError, match=r"initial = \[0, 0\]: expected a mapping"):
        twin.simulate(framed, record, initial=[0, 0])
    with pytest.raises(ValueError, match=r"initial\['q'\] = \[0, 0, 0, 0\]: expected 7 finite values"):
        twin.simulate(framed, record, initial={"q": [0, 0, 0, 0]})
    with pytest.raises(ValueError, match=r"t_end = '2': must be a finite number > 0 \[s\]"):
        twin.simulate(framed, record, t_end="2")
    with pytest.raises(ValueError, match=r"atol = \['a'\]: must be numbers"):
        twin.simulate(framed, record, atol=["a"])
    assert twin.simulate(framed, record, rtol=np.float32(1e-6)).stats["rtol"] == pytest.approx(1e-6)
    with pytest.raises(twin.FacilityError, match=r"field 'specimen.kind' = \['shear_frame'\]: expected one of"):
        twin.specimens.specimen_from_table({"kind": ["shear_frame"]}, "file.toml")


def test_the_rigid_block_is_recovered_as_the_storey_stiffens(eucentre):
    """One storey of mass m at height h, stiffer and stiffer, against the rigid payload of the
    same mass, centre of mass and inertia: the table's and the reaction mass's motion (Q1..Q4)
    converge as 1/k (the storey's static flexibility), ten times closer for a ten times stiffer
    storey."""
    import xml.etree.ElementTree as ET

    m, h = 60e3, 1.2
    root = ET.fromstring(eucentre.urdf)
    inertial = next(link for link in root.findall("link") if link.get("name") == "specimen").find("inertial")
    inertial.find("origin").set("xyz", f"0 {h!r} 0")
    inertial.find("mass").set("value", repr(m))
    inertial.find("inertia").attrib.update(ixx=repr(m), iyy=repr(m), izz=repr(m), ixy="0", ixz="0", iyz="0")
    rigid = eucentre.modified(urdf=ET.tostring(root, encoding="unicode"), note="the storey as a rigid block")
    record = record_head(2.0)
    reference = twin.simulate(rigid, record, rtol=1e-9)
    errors = []
    for k in (1e10, 1e11):
        frame = twin.ShearFrame(masses=[m], stiffnesses=[k], damping_ratio=0.02, heights=[h])
        run = twin.simulate(eucentre.with_specimen(frame), record, rtol=1e-9)
        dq = run.q[:, :4] - run.equilibrium[:4]
        dq_ref = reference.q - reference.equilibrium
        errors.append((np.abs(dq - dq_ref).max(axis=0) / np.abs(dq_ref).max(axis=0)).max())
    # measured 1.8e-2 and 1.76e-3 of the peaks (worst of Q1..Q4): 1/k
    assert errors[1] < 0.15 * errors[0] and errors[1] < 5e-3


def test_a_pier_is_linearised_drawn_and_planned(eucentre, tmp_path):
    from twin.cli import main

    facility = eucentre.with_specimen(PIER)
    found = twin.modes(facility)
    rocking = max(found, key=lambda m: m.energy_share[4])  # the mode the pier's rotation dominates
    J = PIER.top_inertia + PIER.mass * PIER.height ** 2
    f_fixed = math.sqrt((PIER.stiffness - PIER.mass * eucentre.gravity * PIER.height) / J) / (2 * math.pi)
    assert rocking.frequency == pytest.approx(f_fixed, rel=0.02)  # the table and soil move it: -0.83 % measured
    path = tmp_path / "pier.toml"
    path.write_text('[specimen]\nkind = "cantilever"\nmass = { value = 3e4, unit = "kg" }\n'
                    'height = { value = 6.0, unit = "m" }\nstiffness = { value = 2.5e8, unit = "N m/rad" }\n'
                    'damping_ratio = { value = 0.03, unit = "-" }\n')
    assert main(["view", "--specimen", str(path), "--html", str(tmp_path / "pier.html")]) == 0
    assert main(["modes", "--specimen", str(path)]) == 0
    result = twin.simulate(facility, record_head(3.0))
    assert result.specimen_response.displacement.shape == (result.t.size, 1)  # the pier's top, one column
    weak = tmp_path / "weak.toml"
    weak.write_text(path.read_text().replace("2.5e8", "1e3"))
    assert main(["simulate", "--specimen", str(weak), "--t-end", "0.5", "--quiet", "--out", str(tmp_path / "o")]) == 2


def test_settled_bouc_wen_variable_is_on_the_elastic_slope(eucentre):
    law = twin.BoucWen(alpha=0.1, n=1.0, beta=25.0, gamma=25.0, A=2.0)
    frame = twin.ShearFrame(masses=[2e4], stiffnesses=[1e7], damping_ratio=0.02, hysteresis=law)
    rocking = twin.Facility.bundled("eucentre_rocking").with_specimen(frame)
    q = twin.static_equilibrium(rocking)
    elements = twin.force_elements.JointElements(rocking.model, rocking.joint_elements)
    assert elements.settled(list(q)) == pytest.approx([2.0 * q[4]], rel=1e-12)
    # it holds with its initial stiffness k (alpha + (1 - alpha) A) = 1.9 k
    linear = twin.Facility.bundled("eucentre_rocking").with_specimen(
        twin.ShearFrame(masses=[2e4], stiffnesses=[1.9e7], damping_ratio=0.02))
    assert q[4] == pytest.approx(twin.static_equilibrium(linear)[4], rel=1e-9)


def test_plan_takes_a_rigid_block_as_a_payload_and_refuses_mixtures(eucentre):
    record = record_head(2.0)
    block = twin.RigidBlock(60e3, 1.2)
    as_specimen = twin.plan(eucentre, record, specimen=block, find_max_scale=False)
    as_payload = twin.plan(eucentre, record, payload=block, find_max_scale=False)
    assert as_specimen.payload == block and "payload 60000 kg" in as_specimen.format()
    assert [d.demand for d in as_specimen.demands] == [d.demand for d in as_payload.demands]
    with pytest.raises(ValueError, match=r"already carries a ShearFrame"):
        twin.plan(eucentre.with_specimen(FRAME), record, payload=block)
    with pytest.raises(ValueError, match=r"specimen_limits need a specimen"):
        twin.plan(eucentre, record, specimen_limits={"drift": 0.01})


def test_frequency_response_outputs_are_checked(eucentre):
    f = [2.0, 5.0]
    one = twin.frequency_response(eucentre, f, "stroke", drive="stroke")
    assert one.outputs == ("Q4",)
    with pytest.raises(ValueError, match=r"give output= \(one response\) or outputs="):
        twin.frequency_response(eucentre, f, ["Q4"], output="table_acceleration")
    with pytest.raises(ValueError, match=r"outputs = 3 must be output names"):
        twin.frequency_response(eucentre, f, 3)
    with pytest.raises(ValueError, match=r"frequency = 'abc': expected numbers"):
        twin.frequency_response(eucentre, "abc")
    with pytest.raises(ValueError, match=r"outputs = \[\]"):
        twin.frequency_response(eucentre, f, [])


def test_with_payload_mass_scales_the_payload_and_nothing_else(eucentre):
    from twin.specimens import with_payload_mass

    payload = eucentre.payload
    heavier = with_payload_mass(eucentre, 1.3 * payload.mass)
    # Pinocchio aggregates the fixed payload into the table body: the body gains exactly the added mass
    assert heavier.table_mass - eucentre.table_mass == pytest.approx(0.3 * payload.mass, rel=1e-12)
    assert heavier.payload.mass == pytest.approx(1.3 * payload.mass, rel=1e-15)
    assert heavier.payload.centre_of_mass == pytest.approx(payload.centre_of_mass, abs=1e-12)
    assert heavier.payload.inertia == pytest.approx(1.3 * payload.inertia, rel=1e-12)
    assert heavier.reaction_mass_mass == eucentre.reaction_mass_mass
    with pytest.raises(twin.FacilityError, match="payload mass = -1"):
        with_payload_mass(eucentre, -1.0)
