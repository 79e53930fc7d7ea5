"""Linearisation: the analytic Jacobian (Pinocchio's ABA derivatives + soil + oil column)
against finite differences of the full nonlinear right-hand side, and the time-domain
linear model against the nonlinear twin."""
import numpy as np
import pytest

import twin
from conftest import central_difference, column_error, lsim_of_stroke_drive
from twin.analysis.linearize import linearize
from twin.drive import make_drive
from twin.dynamics import Dynamics
from twin.dynamics.linear import acceleration_jacobian, mechanical_linearization
from twin.records import Record
from twin.sensors import point_kinematics

# A state far from equilibrium, every rate non-zero, so that every term of the chain rule
# (rotation of the soil force, body-frame velocity, Coriolis w x v) is exercised.
Q = np.array([2e-3, -5e-3, 0.02, 0.15])
QD = np.array([0.05, -0.03, 0.1, 0.8])
FORCE = 3e5
# Central-difference steps per state component, ~1e-3 of its scale: truncation error
# O(h^2 f''') ~ 1e-10 relative and round-off eps |f| / h ~ 1e-12 here (measured: <= 3e-10).
# A missing term of the chain rule (e.g. w J dv/dQ3, ~w c / m relative) is >= 1e-3.
STEPS = np.array([1e-6, 1e-6, 1e-7, 1e-5, 1e-5, 1e-5, 1e-6, 1e-4])
TOLERANCE = 1e-7


def test_acceleration_jacobian_matches_finite_differences_of_the_rhs(eucentre):
    dyn = Dynamics(eucentre)
    jac = acceleration_jacobian(eucentre, Q, QD, FORCE)
    assert np.allclose(jac.qdd, dyn.accelerations(list(Q), list(QD), FORCE), rtol=1e-13, atol=1e-13)
    x0 = np.concatenate([Q, QD, [FORCE]])
    numeric = central_difference(lambda x: dyn.accelerations(list(x[:4]), list(x[4:8]), x[8]), x0, np.append(STEPS, 1.0))
    analytic = np.hstack([jac.d_dq, jac.d_dqd, jac.d_dforce[:, None]])
    assert column_error(analytic, numeric).max() < TOLERANCE


def naive_outputs(facility, x, u, drive):
    """The outputs by the nonlinear route: Facility.accelerations and twin.sensors."""
    q, qd = x[:4], x[4:]
    force = u[0] if drive == "force" else facility.oil_column_stiffness * u[0] + facility.oil_column_damping * u[1]
    qdd = facility.accelerations(q, qd, force)
    out = dict(zip(("Q1", "Q2", "Q3", "Q4"), q))
    for name, sensor in facility.sensors.items():
        _, v, a = point_kinematics(q, qd, qdd, sensor.position)
        out.update({f"{name}_vel_x": v[0, 0], f"{name}_vel_y": v[0, 1], f"{name}_acc_x": a[0, 0],
                    f"{name}_acc_y": a[0, 1]})
    a_, b_ = facility.table_offset
    _, _, a = point_kinematics(q, qd, qdd, (a_ + q[3], b_), (qd[3], 0.0), (qdd[3], 0.0))
    out.update(table_acc_x=a[0, 0], table_acc_y=a[0, 1])
    return out, np.concatenate([qd, qdd])


@pytest.mark.parametrize("drive", ["force", "stroke"])
@pytest.mark.parametrize("at_equilibrium", [True, False])
def test_state_space_matches_finite_differences(eucentre, drive, at_equilibrium):
    if at_equilibrium:
        model = linearize(eucentre, drive=drive)
        x0, force = model.operating_point, 0.0
    else:
        model = linearize(eucentre, drive=drive, q=Q, qd=QD, actuator_force=FORCE)
        x0, force = np.concatenate([Q, QD]), FORCE
    # the operating input: a command force FORCE is u = F, or r = F / k4 with r' = 0
    u0 = np.array([force]) if drive == "force" else np.array([force / eucentre.oil_column_stiffness, 0.0])
    u_steps = np.array([1.0]) if drive == "force" else np.array([1e-9, 1e-6])
    z0 = np.concatenate([x0, u0])

    def rhs(z):
        return naive_outputs(eucentre, z[:8], z[8:], drive)[1]

    def outputs(z):
        named = naive_outputs(eucentre, z[:8], z[8:], drive)[0]
        return np.array([named[name] for name in model.output_names])

    steps = np.concatenate([STEPS, u_steps])
    AB = np.hstack([model.A, model.B])
    CD = np.hstack([model.C, model.D])
    assert column_error(AB, central_difference(rhs, z0, steps)).max() < TOLERANCE
    assert column_error(CD, central_difference(outputs, z0, steps)).max() < TOLERANCE
    assert len(model.output_names) == CD.shape[0] == len(naive_outputs(eucentre, z0[:8], z0[8:], drive)[0])


def test_linear_model_reproduces_the_nonlinear_twin_in_time(eucentre):
    """The stroke-driven twin under a small sine and the linear model under the same (r, r')
    (scipy lsim of the model driven by a_r): the responses differ by the neglected nonlinearity,
    O(amplitude) ~ 1e-5 relative at 0.1 mm of reaction-mass motion, plus the integrator's rtol
    1e-9."""
    t = np.arange(0.0, 2.0, 0.002)
    record = Record(dt=0.002, acc=np.sin(2 * np.pi * 3.0 * t), name="sine 3 Hz", source="test")
    result = twin.simulate(eucentre, record, drive="stroke", rtol=1e-9)
    model = linearize(eucentre, drive="stroke")
    y = lsim_of_stroke_drive(model, make_drive(eucentre, record, "stroke").reference)
    channels = result.channels()
    for name in ("table_acc_x", "B_acc_x", "A_acc_y", "Q3"):
        linear = y[:, model.output_index(name)]
        assert np.abs(linear - channels[name][0]).max() < 1e-4 * np.abs(linear).max()


def test_bad_arguments_are_named(eucentre):
    with pytest.raises(ValueError, match=r"q: expected 4 values \(one per Q1, Q2, Q3, Q4\), got shape \(2,\)"):
        linearize(eucentre, q=[0.0, 0.0])
    with pytest.raises(ValueError, match="output 'Z_acc_x'"):
        linearize(eucentre).output_index("Z_acc_x")
    with pytest.raises(ValueError, match=r"drive = 'hydraulic': expected one of \('force', 'stroke', 'servo'\)"):
        linearize(eucentre, drive="hydraulic")
    # the model's own linearisation knows no servo: the dispatcher does
    with pytest.raises(ValueError, match=r"drive = 'servo': expected one of \('force', 'stroke'\)"):
        mechanical_linearization(eucentre, drive="servo")


def test_joints_below_the_table_from_a_hand_written_urdf(eucentre):
    """Two drifts of a URDF written by hand (no joint elements: free joints): the Jacobian on
    nv = 6 against central differences of Facility.accelerations, as above; the states named
    by the URDF's joints; the free drifts are zero modes."""
    from conftest import two_storey

    frame = eucentre.modified(urdf=two_storey(), note="a frame")
    q, qd = np.append(Q, [3e-3, -1e-3]), np.append(QD, [0.2, -0.4])
    jac = acceleration_jacobian(frame, q, qd, FORCE)
    x0 = np.concatenate([q, qd, [FORCE]])
    # the free drifts' columns are small (their rates enter only by Coriolis terms, ~1e-3 of
    # the others): larger steps keep round-off, eps |f| / h, below 1e-8 of them (measured <= 9e-9)
    steps = np.concatenate([STEPS[:4], [1e-4, 1e-4], STEPS[4:], [1e-2, 1e-2], [1.0]])
    numeric = central_difference(lambda x: frame.accelerations(x[:6], x[6:12], x[12]), x0, steps)
    analytic = np.hstack([jac.d_dq, jac.d_dqd, jac.d_dforce[:, None]])
    assert column_error(analytic, numeric).max() < TOLERANCE
    model = linearize(frame)
    assert model.state_names[4:6] == ("drift_a", "drift_b") and model.state_names[-1] == "drift_b_dot"
    assert model.output_names[4:6] == ("drift_a", "drift_b")
    assert sum(m.frequency == 0.0 for m in twin.modes(model)) >= 2


def test_linearize_returns_one_declared_type(eucentre):
    """Every drive's model is a `twin.LinearSystem` with its fields; ``dt`` 0 for the continuous
    models and the controller's period for the servo loop; ``output_index`` names a bad output."""
    import inspect

    assert inspect.signature(twin.linearize).return_annotation in (twin.LinearSystem, "LinearSystem")
    for drive in ("force", "stroke", "servo"):
        model = twin.linearize(eucentre, drive=drive)
        assert isinstance(model, twin.LinearSystem) and model.drive == drive
        n = model.A.shape[0]
        assert model.B.shape[0] == n and model.C.shape == (len(model.output_names), n)
        assert model.D.shape == (len(model.output_names), len(model.input_names))
        assert len(model.output_units) == len(model.output_names) and len(model.state_names) == n
        assert model.dt == (1.0 / eucentre.servo.controller_rate if drive == "servo" else 0.0)
        assert model.discrete == (drive == "servo")
        assert model.output_names[model.output_index("table_acc_x")] == "table_acc_x"
        with pytest.raises(ValueError, match="output 'nonsense': not an output"):
            model.output_index("nonsense")
