"""The states at every sample from the filter's history: as filtered, or smoothed back over it
(Rauch-Tung-Striebel, the sigma-point form)."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .filter import Estimator

__all__ = ["StateHistory", "filtered_states", "rts_smooth"]


class StateHistory(NamedTuple):
    """The filter's state at each sample (scaled coordinates, `Estimator.D`): ``mean`` (n_samples
    x n), ``cov`` (n_samples x n x n)."""

    mean: np.ndarray
    cov: np.ndarray


def filtered_states(est: Estimator) -> StateHistory:
    """The filtered states: each `Step`'s at its sample, the filter's last at the last one."""
    return StateHistory(np.array([h.mean for h in est.history] + [est.mean]),
                        np.array([h.cov for h in est.history] + [est.cov]))


def rts_smooth(est: Estimator) -> StateHistory:
    """Rauch-Tung-Striebel backwards over the filter's history (the sigma-point form: the gain
    from the prediction's cross-covariance)."""
    n = len(est.history)
    X = np.empty((n + 1, est.n))
    P = np.empty((n + 1, est.n, est.n))
    X[n], P[n] = est.mean, est.cov
    for i in range(n - 1, -1, -1):
        step = est.history[i]
        G = np.linalg.solve(step.predicted_cov, step.cross.T).T
        X[i] = step.mean + G @ (X[i + 1] - step.predicted_mean)
        Pi = step.cov + G @ (P[i + 1] - step.predicted_cov) @ G.T
        P[i] = 0.5 * (Pi + Pi.T)
    return StateHistory(X, P)
