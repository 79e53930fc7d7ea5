"""The compiled kernel against the Python reference kernel; its fallback and its errors.

The two kernels share the physics term for term and the integrator's coefficients and
step-size control (scipy's dopri5 restarted at each sample, as `simulate` calls it), so they
must take the same steps and give the same history to round-off. The one arithmetic
difference: the Python kernel integrates the state divided by its per-component atol (scipy's
dopri5 takes one scalar atol), the compiled one the state itself with a vector atol; that is
one rounding (~1e-16 relative) per component and stage, which the dynamics carry over the
~10^4 steps of a run to ~1e-12 of the peak (measured: 5e-14..9e-13). Tolerance 1e-9 of the peak:
three orders of margin, and still three below the integration error at rtol 1e-6, so a step
sequence that differed anywhere (a controller slip) would show as ~1e-7 and fail.

The same holds with joints below the table and joint elements (a two-storey frame with linear
spring-dashpots and a Bouc-Wen storey): the compiled kernel builds that model from the URDF
text with Pinocchio's parser, with no change to its construction.
"""
import os
import sys
import types

import numpy as np
import pinocchio as pin
import pytest

import twin
from conftest import exact_integrals, joint, link, random_two_body, two_storey
from twin import kernels
from twin.dynamics import pinocchio_configuration, pinocchio_velocity

ROUND_OFF = 1e-9  # of the peak response, see the module docstring


@pytest.fixture(scope="module")
def compiled():
    module, reason = kernels.load()
    if module is None:
        if os.environ.get("CI"):  # CI installs with a compiler: the kernel must be there
            pytest.fail(f"compiled kernel missing in CI: {reason}")
        pytest.skip(reason)
    return module


@pytest.fixture
def no_compiled_cache():
    kernels.load.cache_clear()
    yield
    kernels.load.cache_clear()


def random_facility(rng):
    return random_two_body(rng, springs=int(rng.integers(3, 9)), dampers=int(rng.integers(2, 9))).facility()


def storey_facility(eucentre, *, hysteretic=True):
    """EUCENTRE with a two-storey frame on the table (8 t and 5 t, drifts along x) and a pier
    rocking on storey b (revolute about z): linear spring-dashpots on the drifts and the pier,
    and, with ``hysteretic``, a Bouc-Wen spring on the first storey and a damping matrix coupling
    the three."""
    urdf = two_storey().replace("</robot>", link("pier", 2000.0, com="0 1.5 0", inertia=(500.0, 500.0, 500.0))
                                + joint("rocking", "revolute", "storey_b", "pier", xyz="1 0.5 0", axis="0 0 1")
                                + "</robot>")
    elements = [twin.JointSpringDashpot("drift_a", 4e7, 2e5), twin.JointSpringDashpot("drift_b", 2.5e7, 1e5),
                twin.JointSpringDashpot("rocking", 3e7, 1e5, rest=0.0)]
    if hysteretic:
        elements.append(twin.HystereticSpring("drift_a", 3e7, twin.BoucWen(alpha=0.1, n=1.0, beta=300.0, gamma=200.0)))
        # a damping matrix coupling the two drifts and the pier
        elements.append(twin.JointDamping(("drift_a", "drift_b", "rocking"),
                                          [[3e5, -1e5, 0.0], [-1e5, 2e5, 2e4], [0.0, 2e4, 5e4]]))
    return eucentre.modified(urdf=urdf, joint_elements=elements, note="a two-storey frame and a pier")


def assert_same_history(a, b):
    peak = np.abs(b.q - b.equilibrium).max(axis=0)
    np.testing.assert_array_less(np.abs(a.internal - b.internal).max(axis=0, initial=0.0),
                                 ROUND_OFF * np.abs(b.internal).max(axis=0, initial=1.0))
    for channel in ("actuator_work", "soil_dashpots", "joint_dashpots", "hysteresis"):
        np.testing.assert_allclose(getattr(a.energy, channel), getattr(b.energy, channel), rtol=0,
                                   atol=ROUND_OFF * b.energy.scale)
    np.testing.assert_array_less(np.abs(a.q - b.q).max(axis=0), ROUND_OFF * peak)
    np.testing.assert_array_less(np.abs(a.qd - b.qd).max(axis=0), ROUND_OFF * np.abs(b.qd).max(axis=0))
    np.testing.assert_array_less(np.abs(a.qdd - b.qdd).max(axis=0), ROUND_OFF * np.abs(b.qdd).max(axis=0))
    np.testing.assert_allclose(a.actuator_force, b.actuator_force, rtol=0,
                               atol=ROUND_OFF * np.abs(b.actuator_force).max())
    # the same steps, counted alike (the Python kernel discounts SciPy's re-evaluation at each
    # sample's start, which the compiled one saves by reusing the last stage)
    for figure in ("rhs_evaluations", "steps", "rejected_steps"):
        assert a.stats[figure] == b.stats[figure], figure


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("drive", ["stroke", "force"])
def test_compiled_matches_python_on_random_facilities(compiled, seed, drive):
    rng = np.random.default_rng(seed)
    facility = random_facility(rng)
    record = twin.el_centro()
    initial = {"q": rng.normal(0, 1e-4, 4), "qd": rng.normal(0, 1e-3, 4)}
    scale = rng.uniform(0.5, 2)
    runs = [twin.simulate(facility, record, drive=drive, scale=scale, t_end=3.0,
                          initial=initial, kernel=kernel) for kernel in ("compiled", "python")]
    assert runs[0].stats["kernel"] == "compiled" and runs[1].stats["kernel"] == "python"
    assert_same_history(*runs)


@pytest.mark.parametrize("drive", ["stroke", "force"])
def test_compiled_matches_python_on_eucentre_el_centro(compiled, drive):
    facility, record = twin.Facility.eucentre(), twin.el_centro()
    # the whole record, then 1 s more where the drive holds: the free decay too
    runs = [twin.simulate(facility, record, drive=drive, t_end=record.duration + 1.0, kernel=k)
            for k in ("compiled", "python")]
    assert_same_history(*runs)


@pytest.mark.parametrize("drive", ["stroke", "force"])
def test_compiled_matches_python_with_joints_below_the_table(compiled, eucentre, drive):
    facility = storey_facility(eucentre)
    assert (facility.model.nv, twin.kernels.StateLayout.of(facility).n_internal) == (7, 1)
    runs = [twin.simulate(facility, twin.el_centro(), drive=drive, t_end=4.0, kernel=k)
            for k in ("compiled", "python")]
    assert runs[0].q.shape == (runs[0].t.size, 7)
    assert np.abs(runs[1].internal).max() > 1e-4  # the Bouc-Wen storey does move
    assert_same_history(*runs)


def test_single_evaluations_and_command_match_python(compiled):
    """One right-hand side and the drive command, compiled against Python, at random points."""
    rng = np.random.default_rng(7)
    facility = random_facility(rng)
    drive = twin.make_drive(facility, twin.el_centro(), "stroke")
    q_eq = twin.static_equilibrium(facility)
    reference = kernels.PythonKernel(facility, drive, q_eq)
    closed_form = kernels.CompiledKernel(facility, drive, q_eq)
    per_element = kernels.CompiledKernel(facility, drive, q_eq, per_element=True)
    times = (-1e17, -1.0, 0.0, 0.004, 17.333, drive.t[-1], drive.t[-1] + 0.5, 1e17, float("nan"))
    for t in times:
        assert closed_form.command_at(t) == reference.command_at(t) or np.isnan(t)  # same bits
    finite = np.array(times[:-1])
    # and an independent route says the same, to round-off: k4 d_r + d4 v_r with d_r and v_r the
    # exact integrals of the reference acceleration from rest (50-digit decimals, test_reference_motion)
    inside = finite[(finite >= drive.t[0]) & (finite <= drive.t[-1])]
    disp, vel, _ = exact_integrals(drive.t[1] - drive.t[0], drive.reference.acc, inside)
    expected = facility.oil_column_stiffness * disp + facility.oil_column_damping * vel
    np.testing.assert_allclose([drive.command_at(t) for t in inside], expected, rtol=0,
                               atol=1e-12 * np.abs(drive.command).max())
    for _ in range(20):
        t = rng.uniform(0, drive.t[-1])
        z = np.concatenate([rng.normal(0, 1e-3, 3), rng.normal(0, 0.1, 1), rng.normal(0, 1e-2, 4)])
        expected = reference.rhs(t, z)
        scale = np.abs(expected).max()
        # same terms in the same order: equal to a few ulps of the largest term
        np.testing.assert_allclose(closed_form.rhs(t, z), expected, rtol=0, atol=1e-13 * scale)
        powers = reference.powers(t, z)
        np.testing.assert_allclose(closed_form.powers(t, z), powers, rtol=0, atol=1e-13 * np.abs(powers).max())
        np.testing.assert_allclose(per_element.powers(t, z), powers, rtol=0, atol=1e-9 * np.abs(powers).max())
        # the per-element sums add the same forces in another order: round-off of the sum of
        # |k u| over the elements, far below 1e-9 of the response
        np.testing.assert_allclose(per_element.rhs(t, z), expected, rtol=0, atol=1e-9 * scale)


def test_single_evaluations_with_joint_elements_match_python(compiled, eucentre):
    facility = storey_facility(eucentre)
    drive = twin.make_drive(facility, twin.el_centro(), "force")
    q_eq = twin.static_equilibrium(facility)
    reference, compiled_kernel = (kind(facility, drive, q_eq) for kind in (kernels.PythonKernel, kernels.CompiledKernel))
    rng = np.random.default_rng(11)
    for _ in range(20):
        z = np.concatenate([rng.normal(0, 1e-3, 7), rng.normal(0, 1e-2, 7), rng.normal(0, 3e-3, 1)])
        t = rng.uniform(0, 10)
        expected = reference.rhs(t, z)
        # same terms in the same order, the joint elements' forces, rates and powers included
        np.testing.assert_allclose(compiled_kernel.rhs(t, z), expected, rtol=0,
                                   atol=1e-13 * np.abs(expected).max())
        powers = reference.powers(t, z)
        np.testing.assert_allclose(compiled_kernel.powers(t, z), powers, rtol=0, atol=1e-13 * np.abs(powers).max())


def test_joint_accelerations_satisfy_the_mass_matrix_equations(eucentre):
    """ABA against the other route: M(q) qdd + h(q, v) = tau (CRBA and RNEA with zero
    acceleration), with the soil as the reaction mass's external force, on the frame and pier."""
    facility = storey_facility(eucentre, hysteretic=False)
    model, data = facility.model, facility.model.createData()
    rng = np.random.default_rng(3)
    for _ in range(10):
        q, qd = rng.normal(0, 0.05, 7), rng.normal(0, 0.3, 7)
        external = rng.normal(0, 1e4, 7)
        qdd = facility.accelerations(q, qd, 2e5, external=external)
        # the same state in Pinocchio's coordinates; the planar joint's acceleration in its body frame
        c, s = np.cos(q[2]), np.sin(q[2])
        v = pinocchio_velocity(q, qd)
        a = np.r_[c * qdd[0] + s * qdd[1] + qd[2] * v[1], -s * qdd[0] + c * qdd[1] - qd[2] * v[0], qdd[2:]]
        P = pinocchio_configuration(q)
        M = pin.crba(model, data, P)
        M = np.triu(M) + np.triu(M, 1).T  # Pinocchio fills the upper triangle
        h = pin.rnea(model, data, P, v, np.zeros(7))  # Coriolis, centrifugal and gravity
        # the generalised forces ABA was given: the soil and the external force on the planar
        # joint in its body frame, the slide force, the joints' external forces
        fx, fy, mz = twin.force_elements.soil_wrench(facility.spring_sums, facility.dashpot_sums,
                                                     q[0], q[1], c, s, qd[0], qd[1], qd[2])
        tau = np.r_[twin.dynamics.to_body(c, s, fx + external[0], fy + external[1]), mz + external[2],
                    external[3:]]
        tau[3] += twin.drive.slide_force(2e5, q[3], qd[3], facility.oil_column_stiffness,
                                         facility.oil_column_damping)
        np.testing.assert_allclose(M @ a + h, tau, rtol=0, atol=1e-9 * np.abs(tau).max())
        # and Pinocchio's RNEA route of twin.dynamics.inverse_dynamics gives `external` back
        forces = twin.dynamics.inverse_dynamics(facility, q, qd, qdd, 2e5)
        np.testing.assert_allclose(forces, external, rtol=0, atol=1e-9 * np.abs(tau).max())


def test_fallback_warns_and_runs_python(no_compiled_cache, monkeypatch):
    monkeypatch.setitem(sys.modules, "twin_kernel", None)  # import twin_kernel -> ImportError
    assert kernels.load()[0] is None
    with pytest.warns(RuntimeWarning, match="twin_kernel cannot be imported.*Python kernel"):
        result = twin.simulate(twin.Facility.eucentre(), twin.el_centro(), t_end=0.5)
    assert result.stats["kernel"] == "python"
    with pytest.raises(RuntimeError, match="compiled kernel unavailable"):
        kernels.CompiledKernel(twin.Facility.eucentre(), None, np.zeros(4))


def test_fallback_on_pinocchio_mismatch(no_compiled_cache, monkeypatch):
    monkeypatch.setitem(sys.modules, "twin_kernel", types.SimpleNamespace(pinocchio_version="0.0.1"))
    module, reason = kernels.load()
    assert module is None and "built against Pinocchio 0.0.1" in reason


def test_bad_kernel_name():
    with pytest.raises(ValueError, match="kernel = 'fortran': expected one of"):
        twin.simulate(twin.Facility.eucentre(), twin.el_centro(), kernel="fortran")


def test_compiled_errors_name_the_argument(compiled):
    facility = twin.Facility.eucentre()
    drive = twin.make_drive(facility, twin.el_centro(), "force")
    kernel = kernels.CompiledKernel(facility, drive, twin.static_equilibrium(facility))
    t = drive.t[:50]
    atol = 1e-6 * kernel.layout.default_atol_scale()
    n = kernel.layout.size
    assert n == 8
    with pytest.raises(ValueError, match=r"atol\[3\] = -1.*must be finite and > 0"):
        kernel.run(t, np.zeros(n), 1e-6, np.where(np.arange(n) == 3, -1.0, atol))
    with pytest.raises(ValueError, match="atol: expected 8 values, got 3"):
        kernel.run(t, np.zeros(n), 1e-6, atol[:3])
    with pytest.raises(ValueError, match=r"t_out\[2\].*times must increase"):
        kernel.run(np.array([0.0, 0.01, 0.01]), np.zeros(n), 1e-6, atol)
    with pytest.raises(ValueError, match="y0: expected 8 values"):
        kernel.run(t, np.zeros(4), 1e-6, atol)
    with pytest.raises(RuntimeError, match="integration failed at t = .*more than 1 steps"):
        kernel._kernel.run(t, np.zeros(n), 1e-10, atol * 1e-4, 1)
    with pytest.raises(ValueError, match="drive: command needs >= 2 samples"):
        short = types.SimpleNamespace(kind="stroke", t=drive.t, command=drive.command[:1], pieces=drive.pieces[:0],
                                      after_end=0.0)
        kernels.CompiledKernel(facility, short, np.zeros(4))
