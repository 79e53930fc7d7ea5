"""The linear design model of the EUCENTRE reaction mass on the soil, Eqs. (47)-(48).

Two degrees of freedom, Q1 [m] and Q3 [rad] of the reaction mass's centre of gravity, lumped
soil stiffness k_ij and damping c_ij (Section 3.3):

    m_I Q1''  + c11 Q1' + c13 Q3' + k11 Q1 + k13 Q3 = F_Q1(t)
    I_I Q3''  + c31 Q1' + c33 Q3' + k31 Q1 + k33 Q3 = M_Q3(t)                 (47)

solved two ways, as in the paper:

- `solve_time_domain`: Runge-Kutta (Dormand-Prince 5(4)) on the first-order form, Eq. (48),
  with constant coefficients (the paper's Table 1 "average" values), at rest at t = 0;
- `solve_frequency_domain`: ``X(f) = [K(f) + i w C(f) - w^2 M]^-1 F(f)`` by FFT with
  frequency-dependent coefficients (`table_1_impedance`), the excitation zero-padded so that
  the circular convolution of the transform is the linear one (no wrap-around).

Sign convention: the twin's (Q3 counter-clockwise, y up), where a horizontal spring below the
centre of gravity gives k13 = -k y > 0. Table 1 prints k13 and c13 negative (its model counts
the rotation the other way, ERRATA Section 3): `TABLE_1` keeps their magnitudes with the
twin's sign. Q2 is left out, as in the paper (it does not couple with Q1, Q3 for a soil
symmetric about the centre of gravity).

`reaction_mass_loads` derives F_Q1 and M_Q3 from a twin run: the loads that the table (with
its payload) puts on the reaction mass through the slide and the actuator.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from scipy import fft as sfft

from ..sensors import moment_about, point_kinematics
from ..kernels import integrate_on_grid

__all__ = [
    "SoilImpedance", "TABLE_1", "TABLE_1_SOURCE", "table_1_impedance", "DesignResponse",
    "DesignExcitation", "solve_time_domain", "solve_frequency_domain", "reaction_mass_loads",
    "design_excitation", "PAPER_PEAK_FORCE", "PAPER_PEAK_MOMENT",
]

PAPER_PEAK_FORCE = 980.2e3
"""Peak of the design-phase excitation F_Q1 [N] (paper, Section 3.3)."""

PAPER_PEAK_MOMENT = 5.301e6
"""Peak of the design-phase excitation M_Q3 [N m] (paper, Section 3.3)."""

TABLE_1_SOURCE = ("paper, Section 3.3, Table 1 (printed in kN, m, rad; SI in shared/seed/ERRATA.md "
                  "Section 3); k13 and c13 with the twin's sign (magnitudes of the printed values)")


@dataclass(frozen=True)
class SoilImpedance:
    """Lumped soil coefficients on (Q1, Q3) at the reaction mass's centre of gravity, Eq. (47).

    k11 [N/m], k13 [N/rad] (= k31 [N m/m]), k33 [N m/rad]; c11 [N s/m], c13 [N s/rad],
    c33 [N m s/rad]. Twin convention: Q3 counter-clockwise, so soil below the centre of
    gravity gives k13, c13 > 0.
    """

    k11: float
    k13: float
    k33: float
    c11: float
    c13: float
    c33: float

    @classmethod
    def of_facility(cls, facility) -> "SoilImpedance":
        """The (Q1, Q3) block of a facility's lumped spring and dashpot matrices at Q = 0."""
        k = facility.spring_sums.lumped_matrix()
        c = facility.dashpot_sums.lumped_matrix()
        return cls(*(float(v) for v in (k[0, 0], k[0, 2], k[2, 2], c[0, 0], c[0, 2], c[2, 2])))

    def stiffness(self) -> np.ndarray:
        """K (2 x 2) [N/m, N/rad; N m/m, N m/rad]."""
        return np.array([[self.k11, self.k13], [self.k13, self.k33]])

    def damping(self) -> np.ndarray:
        """C (2 x 2) [N s/m, N s/rad; N m s/m, N m s/rad]."""
        return np.array([[self.c11, self.c13], [self.c13, self.c33]])


TABLE_1 = MappingProxyType({
    "0 Hz": SoilImpedance(3.82e9, 5.95e9, 2.65e11, 7.25e8, 1.103e9, 3.95e10),
    "20 Hz": SoilImpedance(2.69e9, 2.63e9, 1.72e11, 7.41e7, 5.7e7, 2.91e9),
    "average": SoilImpedance(4.15e9, 4.31e9, 2.08e11, 9.87e7, 5.6e7, 2.72e9),
})
"""The paper's Table 1: the design model's impedances at 0 Hz and 20 Hz, and the "average"
values of the linearised model (`TABLE_1_SOURCE`)."""


def table_1_impedance(frequency):
    """K(f), C(f) of the design model between Table 1's 0 Hz and 20 Hz values.

    Table 1 prints only the two ends of the 0-20 Hz range (the rows between are elided), so
    each coefficient is interpolated linearly in f between them, the least a two-point table
    supports: no extremum is invented and every value stays between the printed ends. Above
    20 Hz (outside the facility's operating range, where the record has little energy) the
    20 Hz values are held. Note that Table 1's average k11 (4.15e9 N/m) lies above both ends,
    so the true curve has a hump the interpolation cannot know of.

    Parameters
    ----------
    frequency : array_like, shape (n_freq,)
        Frequencies [Hz], >= 0.

    Returns
    -------
    K, C : numpy.ndarray, each (n_freq x 2 x 2)
        Stiffness [N/m ...] and damping [N s/m ...] on (Q1, Q3), twin sign convention.
    """
    f = np.atleast_1d(np.asarray(frequency, dtype=float))
    w = np.clip(f / 20.0, 0.0, 1.0)[:, None, None]
    low, high = TABLE_1["0 Hz"], TABLE_1["20 Hz"]
    K = (1.0 - w) * low.stiffness() + w * high.stiffness()
    C = (1.0 - w) * low.damping() + w * high.damping()
    return K, C


@dataclass(frozen=True)
class DesignResponse:
    """Response of the design model (time on axis 0, columns Q1 [m], Q3 [rad]).

    t (n,) [s]; q, qd, qdd (n x 2) [m, rad; m/s, rad/s; m/s^2, rad/s^2]; method "RK" or
    "FFT"; wall_time [s] of the solve.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    method: str
    wall_time: float


@dataclass(frozen=True)
class DesignExcitation:
    """F_Q1 (n,) [N] and M_Q3 (n,) [N m] on the reaction mass at times t (n,) [s]; the factors
    [-] applied to the twin's loads to reach the stated peaks."""

    t: np.ndarray
    force: np.ndarray
    moment: np.ndarray
    force_scale: float
    moment_scale: float


def _loads(t, force, moment):
    t = np.asarray(t, dtype=float)
    loads = np.column_stack([np.asarray(force, dtype=float), np.asarray(moment, dtype=float)])
    if t.ndim != 1 or t.size < 2 or loads.shape != (t.size, 2):
        raise ValueError(f"design model: t, force, moment must be 1-D of one length >= 2, got "
                         f"{t.shape}, {np.shape(force)}, {np.shape(moment)}")
    dt = np.diff(t)
    if not np.allclose(dt, dt[0], rtol=1e-9, atol=0.0) or dt[0] <= 0:
        raise ValueError("design model: t must be uniformly spaced and increasing [s]")
    if not np.all(np.isfinite(loads)):
        raise ValueError("design model: force and moment must be finite")
    return t, float(dt[0]), loads


def _check_inertia(mass, inertia):
    for label, value in (("mass", mass), ("inertia", inertia)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"design model: {label} = {value!r} must be finite and > 0")
    return np.diag([float(mass), float(inertia)])


def solve_time_domain(t, force, moment, *, mass, inertia, soil, rtol=1e-8) -> DesignResponse:
    """Eq. (48) by Runge-Kutta (SciPy's Dormand-Prince 5(4)), at rest at t = 0.

    The loads are piecewise linear between samples and the integrator is stepped from sample
    to sample, so no step straddles a kink.

    Parameters
    ----------
    t : array_like, shape (n,)
        Uniform sample times [s].
    force, moment : array_like, shape (n,)
        F_Q1 [N] and M_Q3 [N m] on the reaction mass (twin convention, M counter-clockwise).
    mass : float
        m_I [kg].
    inertia : float
        I_I = I_xx,I + I_yy,I of the paper, the polar moment about z [kg m^2].
    soil : SoilImpedance
        Constant coefficients (e.g. ``TABLE_1["average"]``).
    rtol : float
        Relative tolerance [-]; the absolute tolerance is rtol x the static response to the
        peak loads.
    """
    t, dt, loads = _loads(t, force, moment)
    M = _check_inertia(mass, inertia)
    started = time.perf_counter()
    K, C = soil.stiffness(), soil.damping()
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ K, -Minv @ C]])
    slopes = np.diff(loads, axis=0) / dt
    scale = np.abs(np.linalg.solve(K, np.abs(loads).max(axis=0))) + 1e-300
    units = np.concatenate([scale, scale * np.sqrt(np.diag(K) / np.diag(M))])
    Au = A * units[None, :] / units[:, None]  # the state scaled by `units`, one scalar atol
    Bu = np.vstack([np.zeros((2, 2)), Minv]) / units[:, None]
    b0, b1 = loads[:-1] @ Bu.T, slopes @ Bu.T  # Bu (loads[k] + (time - t[k]) slopes[k]), per piece

    last = t.size - 2

    def rhs(time_, z):
        k = min(max(int((time_ - t[0]) / dt), 0), last)  # the loads' piece (continuous at the joins)
        return Au @ z + (b0[k] + (time_ - t[k]) * b1[k])

    states = integrate_on_grid(rhs, np.zeros(4), t, rtol=rtol, atol=rtol) * units
    qdd = states @ A[2:].T + loads @ Minv.T
    return DesignResponse(t, states[:, :2], states[:, 2:], qdd, "RK", time.perf_counter() - started)


def solve_frequency_domain(t, force, moment, *, mass, inertia, impedance=table_1_impedance,
                           pad_factor=1.0) -> DesignResponse:
    """Eq. (47) in the frequency domain, ``X = [K(f) + i w C(f) - w^2 M]^-1 F`` (the design model).

    The loads are zero-padded to at least ``(1 + pad_factor) n`` samples (SciPy's next fast
    length), so the response has decayed before the transform wraps it around: the result is
    the linear convolution with the impulse response, i.e. the response from rest, like
    `solve_time_domain`. Velocities and accelerations are ``i w X`` and ``-w^2 X`` transformed
    back (the Nyquist bin of a derivative is dropped).

    Parameters
    ----------
    t, force, moment, mass, inertia : as `solve_time_domain`.
    impedance : SoilImpedance or callable
        Constant coefficients, or ``f [Hz] (n_freq,) -> (K, C)`` each (n_freq x 2 x 2), default
        `table_1_impedance`.
    pad_factor : float
        Zero padding as a multiple of the record length [-], > 0.
    """
    t, dt, loads = _loads(t, force, moment)
    M = _check_inertia(mass, inertia)
    if not (np.isfinite(pad_factor) and pad_factor > 0):
        raise ValueError(f"design model: pad_factor = {pad_factor!r} must be finite and > 0")
    started = time.perf_counter()
    n = t.size
    n_fft = sfft.next_fast_len(int(np.ceil((1.0 + pad_factor) * n)), real=True)
    f = sfft.rfftfreq(n_fft, dt)
    w = 2.0 * np.pi * f
    if isinstance(impedance, SoilImpedance):
        K = np.broadcast_to(impedance.stiffness(), (f.size, 2, 2))
        C = np.broadcast_to(impedance.damping(), (f.size, 2, 2))
    else:
        K, C = impedance(f)
    Z = K + 1j * w[:, None, None] * C - (w**2)[:, None, None] * M
    X = np.linalg.solve(Z, sfft.rfft(loads, n=n_fft, axis=0)[:, :, None])[:, :, 0]
    iw = 1j * w[:, None]
    if n_fft % 2 == 0:
        iw[-1] = 0.0
    q = sfft.irfft(X, n=n_fft, axis=0)[:n]
    qd = sfft.irfft(iw * X, n=n_fft, axis=0)[:n]
    qdd = sfft.irfft(iw * iw * X, n=n_fft, axis=0)[:n]
    return DesignResponse(t, q, qd, qdd, "FFT", time.perf_counter() - started)


def reaction_mass_loads(result):
    """F_Q1 [N] and M_Q3 [N m] (each (n_times,)) that the table puts on the reaction mass.

    The table with its payload (system II, mass m_II, inertia I_II about its centre of
    gravity G) touches the reaction mass only through the slide and the actuator. Newton and
    Euler for system II, with r = R(Q3) (a + Q4, b) the arm from the reaction mass's centre of
    gravity O to G and a_II the absolute acceleration of G (Result.table_acceleration):

        F_RM->II = m_II (a_II - g),     M_O(RM->II) = I_II Q3'' + r x m_II (a_II - g)

    and the reaction on the reaction mass is minus both:

        F_Q1 = -m_II a_II,x
        M_Q3 = -[I_II Q3'' + r_x m_II (a_II,y + g) - r_y m_II a_II,x]   (counter-clockwise)

    The static part of M_Q3 (the table's weight at the equilibrium) is removed, as the design
    model is written about the static equilibrium; the change of the weight's lever with Q4 is
    kept. The result satisfies the reaction mass's own equations, m_I Q1'' = soil_x + F_Q1 and
    I_I Q3'' = soil_z + M_Q3 (a test checks it).
    """
    facility = result.facility
    m2, inertia2, g = facility.table_mass, facility.table_inertia, facility.gravity

    def moment(q, qdd, acc):
        slide = np.column_stack([q[:, 3], np.zeros(len(q))])
        arm = point_kinematics(q, q, qdd, slide + facility.table_offset)[0] - q[:, :2]
        return -moment_about(arm, m2, inertia2, acc, qdd[:, 2], g)

    acc = result.table_acceleration
    static = moment(result.equilibrium[None, :], np.zeros((1, 4)), np.zeros((1, 2)))[0]
    return -m2 * acc[:, 0], moment(result.q, result.qdd, acc) - static


def design_excitation(result, *, force_peak=PAPER_PEAK_FORCE, moment_peak=PAPER_PEAK_MOMENT):
    """`reaction_mass_loads` of a run, each scaled so that its peak |value| is the paper's.

    Parameters
    ----------
    result : Result
    force_peak : float
        Target peak |F_Q1| [N] (default the paper's 980.2 kN, Section 3.3).
    moment_peak : float
        Target peak |M_Q3| [N m] (default the paper's 5301 kN m).
    """
    force, moment = reaction_mass_loads(result)
    fs = force_peak / np.abs(force).max()
    ms = moment_peak / np.abs(moment).max()
    return DesignExcitation(result.t.copy(), fs * force, ms * moment, float(fs), float(ms))
