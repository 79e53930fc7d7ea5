"""The servo controller's reference generator: the reference motion at any instant."""
from __future__ import annotations

import numpy as np

__all__ = ["reference_at"]


def reference_at(reference, times) -> np.ndarray:
    """The reference generator: ``(d_r [m], v_r [m/s], a_r [m/s^2], j_r [m/s^3])`` at ``times``
    (n,) [s] -> (n x 4), from a `twin.ReferenceMotion`: its acceleration linear between samples,
    ``a_r`` that interpolation, ``j_r`` its slope, ``v_r`` and ``d_r`` its exact integrals from
    rest (at the samples the reference's ``vel`` and ``disp``, `twin.records.integrate`'s;
    between them the interval's polynomials from there). At a sample, where the slope jumps,
    ``j_r`` is the mean of the two (a slope is the derivative at its interval's middle: a tick
    on every sample would otherwise always read it half a sample ahead, a phase lead of
    w dt / 2). After the last sample the table holds its last position (a, j, v = 0)."""
    t0, dt = float(reference.t[0]), float(reference.t[1] - reference.t[0])
    acc = np.asarray(reference.acc, dtype=float)
    slope = np.diff(acc) / dt
    vel, disp = np.asarray(reference.vel, dtype=float), np.asarray(reference.disp, dtype=float)
    times = np.asarray(times, dtype=float)
    last = acc.size - 1
    k = np.clip(np.floor((times - t0) / dt + 1e-9).astype(int), 0, last - 1)
    tau = times - (t0 + k * dt)
    a, j, v, d = acc[k], slope[k], vel[k], disp[k]
    on_sample = (np.abs(tau) <= 1e-9 * dt) & (k > 0)
    j = np.where(on_sample, 0.5 * (slope[np.maximum(k - 1, 0)] + slope[k]), j)
    out = np.column_stack([d + v * tau + a * tau ** 2 / 2 + j * tau ** 3 / 6,
                           v + a * tau + j * tau ** 2 / 2, a + j * tau, j])
    after = times > t0 + last * dt * (1 + 1e-12)
    end = np.array([disp[-1], vel[-1], acc[-1], 0.0])
    out[times >= t0 + last * dt - 1e-9 * dt] = end
    out[after] = (disp[-1], 0.0, 0.0, 0.0)
    return out
