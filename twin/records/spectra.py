"""Response spectra of ground-motion records: the pseudo-acceleration of damped linear
oscillators driven by the record (SI: periods [s], acceleration [m/s^2]).
"""
from __future__ import annotations

import math

import numpy as np

from .processing import _history
from .readers import RecordError

__all__ = ["SPECTRUM_DAMPING", "response_spectrum"]


SPECTRUM_DAMPING = 0.05
"""Damping ratio of the response spectra [-] (`response_spectrum`'s, the plots', the tracking's)."""


def response_spectrum(acc, dt, periods, *, damping=SPECTRUM_DAMPING) -> np.ndarray:
    """Pseudo-acceleration response spectrum ``PSA(T) = w^2 max_t |u(t)|``, w = 2 pi / T.

    u is the relative displacement of a linear oscillator ``u'' + 2 z w u' + w^2 u = -a_g(t)``
    at rest before the record. The excitation is taken piecewise linear between samples (zero
    before t = 0, rising to acc[0] over the step before) and the oscillator is advanced by the
    exact solution over each step (Nigam & Jennings 1969): ``x_{k+1} = Phi x_k + B0 a_k +
    B1 a_{k+1}`` with ``Phi = exp(F dt)`` and B0, B1 from the integrals of Phi against the
    linear ramp. That recurrence is a second-order IIR filter of u, run by
    `scipy.signal.lfilter` (compiled loop over time, one call per period). The peak is taken
    over the record's duration.

    Parameters
    ----------
    acc : array_like, shape (n,)
        Ground acceleration [m/s^2].
    dt : float
        Sample interval [s].
    periods : array_like, shape (n_periods,)
        Oscillator periods [s], > 0.
    damping : float
        Fraction of critical damping z [-], in [0, 1) (default 0.05).

    Returns
    -------
    numpy.ndarray, shape (n_periods,)
        PSA [m/s^2].
    """
    from scipy import signal  # imported here: scipy.signal costs 0.5 s at import

    step, a = _history(acc, dt, "response_spectrum")
    T = np.atleast_1d(np.asarray(periods, dtype=float))
    if T.ndim != 1 or not np.all(np.isfinite(T) & (T > 0.0)):
        raise RecordError(f"response_spectrum: periods must be finite and > 0 [s], got {periods!r}")
    if not (math.isfinite(damping) and 0.0 <= damping < 1.0):
        raise RecordError(f"response_spectrum: damping={damping!r} must be in [0, 1)")
    b, den = _oscillator_filters(2.0 * np.pi / T, damping, step)
    peak = np.array([np.abs(signal.lfilter(b[i], den[i], a)).max() for i in range(T.size)])
    return (2.0 * np.pi / T) ** 2 * peak


def _oscillator_filters(w, z, h):
    """IIR coefficients (numerator, denominator), each (n_periods x 3), of the exact
    piecewise-linear recurrence of u for ground acceleration input (see `response_spectrum`)."""
    wd = w * np.sqrt(1.0 - z * z)
    e = np.exp(-z * w * h)
    cs, sn = np.cos(wd * h), np.sin(wd * h)
    # Phi = exp(F h), F = [[0, 1], [-w^2, -2 z w]]
    p11 = e * (cs + z * w / wd * sn)
    p12 = e * sn / wd
    p21 = -e * w * w / wd * sn
    p22 = e * (cs - z * w / wd * sn)
    # J0 g = F^-1 (Phi - I) g and J1 g = F^-1 (J0 g - h g), g = (0, -1), F^-1 = [[-2zw, -1], [w^2, 0]] / w^2
    def f_inv(v1, v2):
        return (-2.0 * z * w * v1 - v2) / w**2, v1

    j0 = f_inv(-p12, 1.0 - p22)
    j1 = f_inv(j0[0], j0[1] + h)
    b1 = (j1[0] / h, j1[1] / h)             # weight of a_{k+1}
    b0 = (j0[0] - b1[0], j0[1] - b1[1])     # weight of a_k
    numerator = np.column_stack([b1[0], b0[0] - p22 * b1[0] + p12 * b1[1],
                                 p12 * b0[1] - p22 * b0[0]])
    denominator = np.column_stack([np.ones_like(w), -(p11 + p22), p11 * p22 - p12 * p21])
    return numerator, denominator
