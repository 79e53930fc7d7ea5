"""Joint elements: the linear spring-dashpot and the Bouc-Wen spring on a joint coordinate, against
closed forms and against each other; their inputs checked."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import twin
from conftest import joint, link, record_head, two_storey, with_extra
from twin.force_elements import BoucWen, HystereticSpring, JointDamping, JointSpringDashpot, bouc_wen_rate


def test_bouc_wen_variable_under_monotonic_loading_matches_its_closed_form():
    # u' = 1, n = 1, z >= 0: z' = A - (beta + gamma) z, so z = A (1 - exp(-(beta + gamma) u)) / (beta + gamma)
    A, beta, gamma = 1.0, 300.0, 200.0
    u = np.linspace(0, 0.02, 50)
    sol = solve_ivp(lambda t, z: [bouc_wen_rate(A, 1.0, beta, gamma, 1.0, z[0])], (0, u[-1]), [0.0],
                    t_eval=u, rtol=1e-11, atol=1e-14)
    closed = A * (1 - np.exp(-(beta + gamma) * u)) / (beta + gamma)
    np.testing.assert_allclose(sol.y[0], closed, rtol=0, atol=1e-10 * closed.max())
    # unloading (u' < 0 while z > 0): z' = u' (A - (gamma - beta) z), a stiffer branch
    assert bouc_wen_rate(A, 1.0, beta, gamma, -1.0, 1e-3) == pytest.approx(-(A - (gamma - beta) * 1e-3))


def test_bouc_wen_without_hysteresis_is_the_linear_spring(eucentre):
    """beta = gamma = 0, A = 1: z = u from the settled start on (z starts at the settlement, see
    `twin.static_equilibrium`), so alpha k u + (1 - alpha) k z is k u for any alpha."""
    urdf = two_storey()
    k = 4e7
    linear = eucentre.modified(urdf=urdf, note="linear storeys", joint_elements=[
        JointSpringDashpot("drift_a", k, 1e5), JointSpringDashpot("drift_b", k, 1e5)])
    bouc_wen = eucentre.modified(urdf=urdf, note="Bouc-Wen storey a", joint_elements=[
        JointSpringDashpot("drift_a", 0.0, 1e5), HystereticSpring("drift_a", k, BoucWen(alpha=0.3, n=1.0, beta=0.0, gamma=0.0)),
        JointSpringDashpot("drift_b", k, 1e5)])
    record = record_head(5.0)
    a, b = (twin.simulate(f, record, drive="force", rtol=1e-9) for f in (linear, bouc_wen))
    peak = np.abs(a.q - a.equilibrium).max(axis=0)
    # two integrations of the same motion at rtol 1e-9 (different state sizes, different steps)
    np.testing.assert_allclose(a.equilibrium, b.equilibrium, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_less(np.abs(a.q - b.q).max(axis=0), 1e-6 * peak)
    np.testing.assert_allclose(b.internal[:, 0], b.q[:, 4], rtol=0, atol=1e-6 * peak[4])


def test_spring_on_a_storey_gives_the_two_mass_frequency(eucentre):
    """One storey (mass m, spring k) on the table, which the oil column k4 holds: the free
    vibration's frequency is the lower one of the two-mass chain, the eigenvalue of
    K = diag(k4, k) against M = [[m_II + m, m], [m, m]] in (Q4, drift). The reaction mass on
    its far stiffer soil moves it by less than 0.3 %."""
    m, k = 8000.0, 8e6  # 5 Hz, below the facility's modes (6.7-11 Hz)
    facility = eucentre.modified(urdf=with_extra(link("storey", m), joint("drift", "prismatic", "table", "storey",
                                                                              xyz="0 3.5 0")),
                                 joint_elements=[JointSpringDashpot("drift", k)], note="one storey")
    record = twin.Record(dt=0.001, acc=np.zeros(4001), name="rest")
    result = twin.simulate(facility, record, drive="force", initial={"q": [0, 0, 0, 0, 0.01]}, rtol=1e-9)
    u = result.q[:, 4] - result.equilibrium[4]
    down = np.flatnonzero((u[:-1] > 0) & (u[1:] <= 0))
    crossings = result.t[down] + 0.001 * u[down] / (u[down] - u[down + 1])  # interpolated between samples
    frequency = 1 / np.diff(crossings).mean()
    M = np.array([[eucentre.table_mass + m, m], [m, m]])
    K = np.diag([eucentre.oil_column_stiffness, k])
    expected = np.sqrt(np.linalg.eigvals(np.linalg.solve(M, K)).real.min()) / (2 * math.pi)
    assert frequency == pytest.approx(expected, rel=3e-3)


@pytest.mark.parametrize("element, message", [
    (lambda: JointSpringDashpot("drift_a", -1.0), r"JointSpringDashpot\('drift_a'\): stiffness = -1.0 must be in \[0.0, inf\]"),
    (lambda: JointSpringDashpot("drift_a", float("nan")), r"stiffness = nan must be a finite number"),
    (lambda: JointSpringDashpot(3, 1.0), r"JointSpringDashpot: joint = 3 must be a joint's name"),
    (lambda: BoucWen(alpha=1.5, n=1, beta=1, gamma=1), r"^BoucWen: alpha = 1.5 must be in \[0.0, 1.0\]"),
    (lambda: BoucWen(alpha=0.1, n=0.5, beta=1, gamma=1), r"n = 0.5 must be in \[1.0, inf\]"),
    (lambda: BoucWen(alpha=0.1, n=1, beta="x", gamma=1), r"beta = 'x' must be a finite number"),
    (lambda: HystereticSpring("drift_a", -2.0, BoucWen(0.1, 1, 1, 1)), r"HystereticSpring\('drift_a'\): stiffness = -2.0"),
    (lambda: HystereticSpring("drift_a", 1e7, "BoucWen"), r"law = 'BoucWen' must be a BoucWen"),
    (lambda: JointDamping(("a", "b"), [[1.0, 2.0], [0.0, 1.0]]), r"JointDamping\('a', 'b'\): matrix must be symmetric"),
    (lambda: JointDamping(("a", "b"), [[1.0, 2.0], [2.0, 1.0]]), r"symmetric and positive semi-definite"),
    (lambda: JointDamping(("a",), [[1.0, 2.0]]), r"matrix must be 1 x 1 finite numbers, got shape \(1, 2\)"),
])
def test_bad_elements_are_refused(element, message):
    with pytest.raises(ValueError, match=message):
        element()


def test_elements_on_unknown_or_planar_joints_are_refused(eucentre):
    with pytest.raises(twin.FacilityError, match=r"joint_elements\[0\]: joint 'drift_z' is not a joint of the model; "
                                                 r"expected one of \['slide'\]"):
        eucentre.modified(joint_elements=[JointSpringDashpot("drift_z", 1.0)], note="x")
    with pytest.raises(twin.FacilityError, match=r"joint 'soil' has 3 coordinates; a joint element needs a "
                                                 r"one-coordinate"):
        eucentre.modified(joint_elements=[JointSpringDashpot("soil", 1.0)], note="x")
    with pytest.raises(twin.FacilityError, match=r"joint_elements\[0\] = 'spring': expected a JointSpringDashpot, a JointDamping or a HystereticSpring"):
        eucentre.modified(joint_elements=["spring"], note="x")
