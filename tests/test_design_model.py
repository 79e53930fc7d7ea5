"""Tests of twin.analytic.design_model: the 2-DOF linear design model, Eqs. (47)-(48).

Routes compared: the closed-form steady state of a harmonic load, the Runge-Kutta solution, the
FFT solution, and the twin's own reaction-mass equations for the derived loads.
"""
import numpy as np
import pytest

import twin
from twin.analytic import design_model as dm
from twin.force_elements import soil_wrench

MASS, INERTIA = 2.178e6, 1.07448e8  # EUCENTRE reaction mass [kg], [kg m^2]


def harmonic(dt, frequency, duration=12.0):
    t = np.arange(0.0, duration, dt)
    w = 2 * np.pi * frequency
    return t, w, 1e6 * np.sin(w * t), 3e6 * np.sin(w * t + 0.5)


def steady_state(t, w, K, C):
    """Closed form: X = [K + i w C - w^2 M]^-1 (F0, M0 e^{0.5 i}), response Im(X e^{i w t})."""
    Z = K + 1j * w * C - w**2 * np.diag([MASS, INERTIA])
    X = np.linalg.solve(Z, np.array([1e6, 3e6 * np.exp(0.5j)]))
    return np.imag(np.exp(1j * w * t)[:, None] * X[None, :])


def relative_error(a, b):
    return np.abs(a - b).max(axis=0) / np.abs(b).max(axis=0)


@pytest.mark.parametrize("frequency", [0.7, 3.0, 9.0])
def test_rk_and_fft_agree_with_the_steady_state(frequency):
    soil = dm.TABLE_1["average"]
    dt = 0.002
    t, w, force, moment = harmonic(dt, frequency)
    exact = steady_state(t, w, soil.stiffness(), soil.damping())
    rk = dm.solve_time_domain(t, force, moment, mass=MASS, inertia=INERTIA, soil=soil, rtol=1e-10)
    fft = dm.solve_frequency_domain(t, force, moment, mass=MASS, inertia=INERTIA, impedance=soil)
    middle = slice(t.size // 3, 2 * t.size // 3)  # transient decayed (modes damped ~ 25-50 %)
    # RK integrates the piecewise-linear interpolant of the sampled sine, whose gain at w is
    # sinc^2(w dt / 2) (1e-3 at 9 Hz); the rest (the interpolant's images, far above the soil
    # modes, and rtol) measured < 3e-7.
    gain = np.sinc(w * dt / (2 * np.pi)) ** 2
    assert np.all(relative_error(rk.q[middle], gain * exact[middle]) < 1e-6)
    # The zero-padded FFT is the exact response to the trigonometric interpolant: the sine
    # itself. Left over: the start-up transient's tail and round-off, measured < 1e-9.
    assert np.all(relative_error(fft.q[middle], exact[middle]) < 1e-8)
    # and both start from rest (no wrap-around of the padded transform)
    assert np.abs(fft.q[0]).max() < 1e-3 * np.abs(exact).max()


def test_fft_with_frequency_dependent_impedance_uses_k_and_c_at_the_load_frequency():
    dt, frequency = 0.005, 6.0
    t, w, force, moment = harmonic(dt, frequency)
    K, C = dm.table_1_impedance([frequency])
    exact = steady_state(t, w, K[0], C[0])
    fft = dm.solve_frequency_domain(t, force, moment, mass=MASS, inertia=INERTIA)
    middle = slice(t.size // 3, 2 * t.size // 3)
    # K(f), C(f) vary smoothly (linearly) with f, so the sine's leakage onto neighbouring bins
    # sees nearly K(f0): agreement to 1e-4
    assert relative_error(fft.q[middle], exact[middle]) == pytest.approx(0, abs=1e-4)


def test_table_1_interpolation_ends_and_signs():
    K, C = dm.table_1_impedance([0.0, 10.0, 20.0, 40.0])
    np.testing.assert_allclose(K[0], dm.TABLE_1["0 Hz"].stiffness())
    np.testing.assert_allclose(C[2], dm.TABLE_1["20 Hz"].damping())
    np.testing.assert_allclose(K[3], K[2])  # held above 20 Hz
    np.testing.assert_allclose(K[1], 0.5 * (K[0] + K[2]))
    # twin convention: soil below the centre of gravity couples Q1, Q3 positively
    assert all(s.k13 > 0 and s.c13 > 0 for s in dm.TABLE_1.values())
    # |k13| / k11 of the averages is the depth of the horizontal soil's action (ERRATA: 1.04 m)
    assert dm.TABLE_1["average"].k13 / dm.TABLE_1["average"].k11 == pytest.approx(1.0386, rel=1e-4)


@pytest.fixture(scope="module")
def short_run():
    record = twin.el_centro()
    return twin.simulate(twin.Facility.eucentre(), record, drive="stroke", t_end=6.0)


def test_reaction_mass_loads_satisfy_the_reaction_masss_own_equations(short_run):
    # Independent route: Newton-Euler of the reaction mass alone, with the soil wrench of the
    # twin's closed form: m_I Q1'' = soil_x + F_Q1 and I_I Q3'' = soil_z + M_Q3 (+ the static
    # moment that F_Q1, M_Q3 leave out). Same histories, so round-off only.
    result, facility = short_run, short_run.facility
    force, moment = dm.reaction_mass_loads(result)
    q, qd, qdd = result.q, result.qd, result.qdd
    soil = np.array([soil_wrench(facility.spring_sums, facility.dashpot_sums, q[i, 0], q[i, 1],
                                 np.cos(q[i, 2]), np.sin(q[i, 2]), *qd[i, :3]) for i in range(q.shape[0])])
    newton = facility.reaction_mass_mass * qdd[:, 0] - soil[:, 0]
    euler = facility.reaction_mass_inertia * qdd[:, 2] - soil[:, 2]
    np.testing.assert_allclose(force, newton, atol=1e-9 * np.abs(force).max())
    # at rest the soil's moment balances the table's weight: that is the static part removed
    static = euler[0] - moment[0]
    np.testing.assert_allclose(moment, euler - static, atol=1e-9 * np.abs(moment).max())
    assert abs(static + facility.table_mass * facility.gravity * facility.table_offset[0]) \
        < 1e-3 * abs(static)  # the weight m_II g at lever a (Q3, Q4 at equilibrium are tiny)


def test_design_model_with_the_facilitys_soil_is_the_twins_linearisation(short_run):
    # The twin's reaction mass under these same loads, Q2 decoupled (symmetric soil), small
    # rotation: the design model with the twin's own lumped soil must give its Q1, Q3. The
    # residual is the loads' sampling (piecewise-linear at 0.01 s against the twin's
    # continuous loads, the 10.9 Hz oil-column content): 1.3 % of the peak at dt = 0.01 s,
    # 0.07 % when the run is made at dt = 0.002 s (measured), with the shape kept.
    result, facility = short_run, short_run.facility
    force, moment = dm.reaction_mass_loads(result)
    rk = dm.solve_time_domain(result.t, force, moment, mass=facility.reaction_mass_mass,
                              inertia=facility.reaction_mass_inertia,
                              soil=dm.SoilImpedance.of_facility(facility))
    dq = (result.q - result.equilibrium)[:, [0, 2]]
    assert np.all(relative_error(rk.q, dq) < 0.02)
    correlation = [np.corrcoef(rk.q[:, i], dq[:, i])[0, 1] for i in range(2)]
    assert min(correlation) > 0.9999


def test_design_excitation_reaches_the_papers_peaks(short_run):
    ex = dm.design_excitation(short_run)
    assert np.abs(ex.force).max() == pytest.approx(dm.PAPER_PEAK_FORCE, rel=1e-12)
    assert np.abs(ex.moment).max() == pytest.approx(dm.PAPER_PEAK_MOMENT, rel=1e-12)


def test_bad_input_is_named():
    t = np.arange(0.0, 1.0, 0.01)
    with pytest.raises(ValueError, match="uniformly spaced"):
        dm.solve_frequency_domain(t**2, t, t, mass=MASS, inertia=INERTIA)
    with pytest.raises(ValueError, match="mass"):
        dm.solve_time_domain(t, t, t, mass=-1.0, inertia=INERTIA, soil=dm.TABLE_1["average"])
