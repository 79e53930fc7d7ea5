"""The engine against independent mechanics: accelerations, Eq. (41), the soil's closed form,
static settlement, point kinematics.

The reference model (tests/conftest.py, `TwoBody`) writes the rigid-body Lagrange equations
out by hand with numpy; nothing here reuses the twin's formulas.
"""
import numpy as np
import pytest

import twin
from conftest import TwoBody, random_elements, random_two_body, rotation
from twin.dynamics import Dynamics
from twin.force_elements import ElementSet, LinearSoil, element_forces, soil_wrench


def random_state(rng):
    """Q1, Q2, Q4 up to +-1 m, Q3 up to +-1 rad; rates up to +-2 /s."""
    return rng.uniform(-1, 1, 4), rng.uniform(-2, 2, 4)


# --------------------------------------------------------------------------- accelerations

@pytest.mark.parametrize("seed", range(40))
def test_accelerations_match_hand_written_rigid_body_equations(seed):
    rng = np.random.default_rng(seed)
    body = random_two_body(rng)
    facility = body.facility()
    for _ in range(3):
        q, qd = random_state(rng)
        force = rng.uniform(-10, 10) * body.m2
        expected, scale = body.accelerations(q, qd, force)
        got = facility.accelerations(q, qd, force)
        # Two algorithms (ABA vs. solving M Q'' = f) agree to round-off in the force terms
        # propagated through M^-1: |M^-1| sum|terms| eps ~ 1e-16 of `scale`; 1e-10 leaves room
        # for the mass matrix's conditioning (masses over 3 decades).
        np.testing.assert_array_less(np.abs(got - expected), 1e-10 * scale)


def test_accelerations_scale_is_not_vacuous():
    # the per-component scale used above is of the size of Q'' itself (measured: at most ~12
    # times max |Q''| over 200 seeds), so 1e-10 of it is a real bound
    for seed in range(40):
        rng = np.random.default_rng(seed)
        body = random_two_body(rng)
        q, qd = random_state(rng)
        expected, scale = body.accelerations(q, qd, 3.0 * body.m2)
        assert np.all(scale < 100 * np.abs(expected).max())


def test_dynamics_work_data_matches_facility_accelerations(rng):
    body = random_two_body(rng)
    facility = body.facility()
    dyn = Dynamics(facility)
    for _ in range(5):  # reusing the work buffers must not leak state between calls
        q, qd = random_state(rng)
        expected, scale = body.accelerations(q, qd, 0.5 * body.m2)
        got = np.array(dyn.accelerations(list(q), list(qd), 0.5 * body.m2))
        np.testing.assert_array_less(np.abs(got - expected), 1e-10 * scale)


def test_external_generalised_forces_add_to_the_soil_and_actuator(rng):
    body = random_two_body(rng)
    facility = body.facility()
    q, qd = random_state(rng)
    external = rng.uniform(-1, 1, 4) * np.array([body.m1, body.m1, body.I1, body.m2]) * 5
    M = body.mass_matrix(q)
    base, scale = body.accelerations(q, qd, 0.0)
    expected = base + np.linalg.solve(M, external)
    got = facility.accelerations(q, qd, 0.0, external=external)
    # same round-off argument as above, plus the external term's own share
    np.testing.assert_array_less(np.abs(got - expected),
                                 1e-10 * (scale + np.abs(np.linalg.inv(M)) @ np.abs(external)))


# --------------------------------------------------------------------------- Eq. (41)

def free_two_body(rng, table_offset):
    """No springs, dashpots, oil column or gravity: only the actuator's internal force pair."""
    m1, m2 = 10 ** rng.uniform(4, 6), 10 ** rng.uniform(3, 5)
    return TwoBody(m1=m1, I1=m1 * rng.uniform(1, 50), m2=m2, I2=m2 * rng.uniform(0.5, 5),
                   table_offset=table_offset, springs=[], dampers=[], gravity=0.0)


@pytest.mark.parametrize("table_offset", [(0.0, 0.0), (3.7, 0.0)])
def test_eq41_reaction_mass_recoils_by_the_mass_ratio(rng, table_offset):
    # Eq. (41): Q1'' = -m_II / (m_I + m_II) Q4'' at rest, Q3 = 0. It holds exactly for a table
    # whose CG is level with the reaction mass's (b = 0, any a): then M13 = M34 = 0.
    body = free_two_body(rng, table_offset)
    qdd = body.facility().accelerations(np.zeros(4), np.zeros(4), 2.0e5)
    assert qdd[3] > 0
    ratio = body.m2 / (body.m1 + body.m2)
    # round-off of a 4 x 4 ABA: a few eps of |Q4''|
    assert abs(qdd[0] + ratio * qdd[3]) <= 1e-13 * abs(qdd[3])
    assert abs(qdd[1]) <= 1e-13 * abs(qdd[3])
    assert abs(qdd[2]) * max(1.0, abs(table_offset[0])) <= 1e-13 * abs(qdd[3])


@pytest.mark.parametrize("seed", range(10))
def test_internal_actuator_force_moves_neither_the_centre_of_mass_nor_the_angular_momentum(seed):
    # With no external force, the system CG does not accelerate and the angular momentum about
    # the world origin is constant, in any state: the actuator and oil column are internal pairs.
    rng = np.random.default_rng(100 + seed)
    body = free_two_body(rng, tuple(rng.uniform(-4, 4, 2)))
    body.k4, body.d4 = 1e7, 1e5
    facility = body.facility()
    q, qd = random_state(rng)
    qdd = facility.accelerations(q, qd, rng.uniform(-1, 1) * 1e6)
    a_table = body.table_acceleration(q, qd, qdd)
    a_cg = body.m1 * qdd[:2] + body.m2 * a_table
    # the two momenta rates cancel: compare with their size, to round-off (1e-12)
    assert np.abs(a_cg).max() <= 1e-12 * (body.m1 * np.abs(qdd[:2]).max() + body.m2 * np.abs(a_table).max())
    r_table = body.table_position(q)

    def cross(r, a):
        return r[0] * a[1] - r[1] * a[0]

    torques = np.array([body.m1 * cross(q[:2], qdd[:2]), body.m2 * cross(r_table, a_table),
                        (body.I1 + body.I2) * qdd[2]])
    assert abs(torques.sum()) <= 1e-12 * np.abs(torques).sum()


# --------------------------------------------------------------------------- the soil

def random_soil(rng):
    springs = ElementSet.from_rows(random_elements(rng, 7, (6, 9)), "spring")
    dashpots = ElementSet.from_rows(random_elements(rng, 5, (4, 7)), "dashpot")
    return springs, dashpots


def wrench_scale(elements, q, qd, rates):
    """Size of the per-element terms of each wrench component (force, force, moment)."""
    n = elements.direction
    p = elements.position
    R = rotation(q[2])
    moved = p @ (R - np.eye(2)).T  # (R - I) p per element
    if rates:
        levers = np.abs((p @ R.T) @ np.array([[0.0, 1.0], [-1.0, 0.0]]) * n).sum(axis=1)
        size = elements.coefficient * (np.abs(n @ qd[:2]) + abs(qd[2]) * levers)
    else:
        size = elements.coefficient * (np.abs(n @ q[:2]) + np.abs((moved * n).sum(axis=1)))
    arm = np.hypot(*(p @ R.T).T)
    return np.array([size.sum(), size.sum(), (size * arm).sum()])


@pytest.mark.parametrize("seed", range(10))
def test_closed_form_soil_wrench_equals_per_element_sum(seed):
    rng = np.random.default_rng(200 + seed)
    springs, dashpots = random_soil(rng)
    K, C = LinearSoil.of(springs), LinearSoil.of(dashpots)
    for _ in range(5):
        q, qd = random_state(rng)
        closed = np.array(soil_wrench(K, C, *q[:2], np.cos(q[2]), np.sin(q[2]), *qd[:3]))
        _, _, per_element = element_forces(springs, dashpots, q, qd)
        scale = wrench_scale(springs, q, qd, False) + wrench_scale(dashpots, q, qd, True)
        # the two routes sum the same terms in a different order: round-off, a few eps of the
        # terms' size per element (12 elements); 1e-12 is generous and still catches any slip
        np.testing.assert_array_less(np.abs(closed - per_element[0]), 1e-12 * scale)


def test_element_forces_match_hand_written_gradient(rng):
    # the per-element route itself against the reference's -k u grad(u) (generalised = wrench)
    springs_rows, dashpot_rows = random_elements(rng, 6, (6, 9)), random_elements(rng, 4, (4, 7))
    body = TwoBody(1.0, 1.0, 1.0, 1.0, (0.0, 0.0), springs_rows, dashpot_rows, gravity=0.0)
    springs, dashpots = (ElementSet.from_rows(r) for r in (springs_rows, dashpot_rows))
    q, qd = random_state(rng)
    _, _, wrench = element_forces(springs, dashpots, q, qd)
    terms = body.force_terms(q, qd, 0.0)[2:-3]  # the soil rows only
    expected = terms.sum(axis=0)[:3]
    np.testing.assert_array_less(np.abs(wrench[0] - expected), 1e-12 * np.abs(terms).sum(axis=0)[:3])


def test_lumped_matrix_is_the_jacobian_of_the_soil_wrench_at_rest(rng):
    springs, dashpots = random_soil(rng)
    K, C = LinearSoil.of(springs), LinearSoil.of(dashpots)
    h = 1e-5

    def wrench(q3, qd3):
        return np.array(soil_wrench(K, C, q3[0], q3[1], np.cos(q3[2]), np.sin(q3[2]), *qd3))

    stiffness, damping = np.empty((3, 3)), np.empty((3, 3))
    for j in range(3):
        step = np.zeros(3)
        step[j] = h
        stiffness[:, j] = -(wrench(step, np.zeros(3)) - wrench(-step, np.zeros(3))) / (2 * h)
        damping[:, j] = -(wrench(np.zeros(3), step) - wrench(np.zeros(3), -step)) / (2 * h)
    # central differences: truncation h^2/6 |f'''| ~ 2e-11 of K p^2 (p <= 7 m); cos is even, so
    # the (cos Q3 - 1) terms cancel exactly and round-off stays ~ eps/h ~ 1e-11; tolerance 1e-8
    np.testing.assert_allclose(stiffness, K.lumped_matrix(), rtol=0, atol=1e-8 * np.abs(K.lumped_matrix()).max())
    np.testing.assert_allclose(damping, C.lumped_matrix(), rtol=0, atol=1e-8 * np.abs(C.lumped_matrix()).max())


# --------------------------------------------------------------------------- statics

def test_static_settlement_of_a_uniform_vertical_bed(rng):
    # symmetric vertical springs (pairs at +-x, equal k), table centred (a = 0), horizontal
    # springs at y = 0: the settlement is purely vertical, Q2 = -(m_I + m_II) g / sum k_v
    xs = rng.uniform(1, 10, 5)
    k_v = 10 ** rng.uniform(7, 9, 5)
    y_v = rng.uniform(-3, -1)
    springs = [(s * x, y_v, np.pi / 2, k) for x, k in zip(xs, k_v) for s in (1, -1)]
    springs += [(x, 0.0, 0.0, 3e8) for x in (-4.0, 4.0)]
    facility = twin.Facility.from_parameters(2e6, 1e8, 1.2e5, 4e5, (0.0, 2.5), springs, (),
                                             5.9e8, 8.6e5, 9.81)
    q = twin.static_equilibrium(facility)
    expected = -(2e6 + 1.2e5) * 9.81 / (2 * k_v.sum())
    # Newton stops at a residual <= 1e-12 of the weight: Q2 to 1e-12 relative; test 1e-10
    assert q[1] == pytest.approx(expected, rel=1e-10)
    np.testing.assert_array_less(np.abs(q[[0, 3]]), 1e-10 * abs(expected))
    assert abs(q[2]) * 10.0 <= 1e-10 * abs(expected)  # a rotation moves the bed's ends by 10 Q3


def test_eucentre_equilibrium_balances_the_weights():
    facility = twin.Facility.eucentre()
    q = twin.static_equilibrium(facility)
    weight = facility.total_mass * facility.gravity
    # the twin's own residual: Newton's stopping test is 1e-12 of the weight
    assert np.abs(Dynamics(facility).static_forces(q)).max() <= 1e-11 * weight
    # independently: the soil (per-element route) carries both weights, and the oil column the
    # table's weight component along the tilted slide
    _, _, wrench = element_forces(facility.springs, facility.dashpots, q, np.zeros(4))
    fx, fy, mz = wrench[0]
    a, b = facility.table_offset
    lever = rotation(q[2]) @ np.array([a + q[3], b])
    table_weight = facility.table_mass * facility.gravity
    assert abs(fx) <= 1e-10 * weight
    assert fy == pytest.approx(weight, rel=1e-10)
    assert abs(mz - lever[0] * table_weight) <= 1e-10 * weight * 1.0  # [N m], weight x 1 m
    k4 = facility.oil_column_stiffness
    assert abs(k4 * q[3] + table_weight * np.sin(q[2])) <= 1e-10 * table_weight
    assert q[1] < 0 and abs(q[2]) > 0  # it does settle, and the eccentric table tilts it


# --------------------------------------------------------------------------- point kinematics

def analytic_motion(t):
    """A smooth Q(t) with large rotation, and its exact rates."""
    w = np.array([1.3, 2.1, 0.7, 3.0])
    amp = np.array([0.2, -0.1, 0.8, 0.3])
    phase = np.array([0.1, 0.5, 0.2, 0.9])
    arg = np.outer(t, w) + phase
    return amp * np.sin(arg), amp * w * np.cos(arg), -amp * w * w * np.sin(arg)


def five_point_derivative(f, h):
    """Fourth-order central first derivative on the interior points (axis 0)."""
    return (f[:-4] - 8 * f[1:-3] + 8 * f[3:-1] - f[4:]) / (12 * h)


def five_point_second_derivative(f, h):
    return (-f[:-4] + 16 * f[1:-3] - 30 * f[2:-2] + 16 * f[3:-1] - f[4:]) / (12 * h * h)


@pytest.mark.parametrize("moving", [False, True])
def test_point_kinematics_are_derivatives_of_the_position(moving):
    from twin.sensors import point_kinematics

    h = 1e-3
    t = np.arange(0.0, 3.0, h)
    q, qd, qdd = analytic_motion(t)
    p0 = np.array([-11.5, 2.0])
    if moving:  # a point of the table: p = p0 + (Q4, 0)
        zeros = np.zeros_like(t)
        p, pd, pdd = (p0 + np.column_stack([q[:, 3], zeros]), np.column_stack([qd[:, 3], zeros]),
                      np.column_stack([qdd[:, 3], zeros]))
    else:
        p, pd, pdd = p0, 0.0, 0.0
    position, velocity, acceleration = point_kinematics(q, qd, qdd, p, pd, pdd)
    pb = np.broadcast_to(p, (t.size, 2))
    c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
    expected = q[:, :2] + np.column_stack([c * pb[:, 0] - s * pb[:, 1], s * pb[:, 0] + c * pb[:, 1]])
    np.testing.assert_allclose(position, expected, rtol=0, atol=1e-14 * np.abs(expected).max())
    # five-point stencils: truncation h^4 w^5 |p| / 30 ~ 1e-10 of the velocity (w <= 3 /s,
    # |p| ~ 12 m), round-off eps |r| / h ~ 3e-12 (first) and eps |r| / h^2 ~ 3e-9 (second)
    v_fd = five_point_derivative(position, h)
    a_fd = five_point_second_derivative(position, h)
    np.testing.assert_allclose(velocity[2:-2], v_fd, rtol=0, atol=1e-8 * np.abs(velocity).max())
    np.testing.assert_allclose(acceleration[2:-2], a_fd, rtol=0, atol=1e-7 * np.abs(acceleration).max())


def test_point_kinematics_of_several_points_at_once_are_derivatives_of_their_positions():
    """The estimator's form: Q histories (n x 1 x 4) with fixed points (3 x 2) broadcast to n x 3 x 2;
    each point's velocity and acceleration against the stencils of its position (tolerances as above)."""
    from twin.sensors import point_kinematics

    h = 1e-3
    q, qd, qdd = analytic_motion(np.arange(0.0, 3.0, h))
    points = np.array([[-11.5, 2.0], [3.0, -1.5], [0.0, 0.0]])
    position, velocity, acceleration = point_kinematics(q[:, None], qd[:, None], qdd[:, None], points)
    assert position.shape == velocity.shape == acceleration.shape == (q.shape[0], 3, 2)
    for i in range(3):
        v_fd = five_point_derivative(position[:, i], h)
        a_fd = five_point_second_derivative(position[:, i], h)
        np.testing.assert_allclose(velocity[2:-2, i], v_fd, rtol=0, atol=1e-8 * np.abs(velocity).max())
        np.testing.assert_allclose(acceleration[2:-2, i], a_fd, rtol=0, atol=1e-7 * np.abs(acceleration).max())


def test_soil_potential_closed_form_matches_the_elements(rng):
    """Eq. (21) over the ten sums against the sum over the elements of k u^2 / 2 (Eq. (22))."""
    from conftest import random_two_body
    from twin.force_elements import elongation, soil_potential

    facility = random_two_body(rng, springs=7).facility()
    q = np.column_stack([rng.normal(0, 1e-2, (50, 2)), rng.uniform(-1, 1, 50), rng.normal(0, 0.1, 50)])
    per_element = 0.5 * (facility.springs.coefficient * elongation(facility.springs, q) ** 2).sum(axis=1)
    np.testing.assert_allclose(soil_potential(facility.spring_sums, q), per_element, rtol=1e-10,
                               atol=1e-12 * per_element.max())


def test_equilibrium_not_reached_is_a_facility_error(eucentre):
    # the model's equilibrium (twin.dynamics) raises the facility's error, from twin.errors
    with pytest.raises(twin.FacilityError, match=r": no static equilibrium found \(residual .* N after 1 "
                                                 r"Newton steps\)"):
        twin.static_equilibrium(eucentre, max_iterations=1)
    with pytest.raises(ValueError, match="max_iterations = 0 must be an integer >= 1"):
        twin.static_equilibrium(eucentre, max_iterations=0)
