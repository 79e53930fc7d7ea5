"""The estimator's noise: each measured channel's, from the data (`measurement_noise`), and the
model error's, as disturbance states tuned on the innovations (`tune_disturbance`)."""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..channels import channels as channel_registry
from ..measurements import Measurements
from .force_input import FORCE_UPSAMPLING
from .filter import Estimator

__all__ = ["ADEQUATE_NIS", "Tuning", "measurement_noise", "tune_disturbance"]

# a mean NIS per degree of freedom up to which the model is taken to explain the data: a
# sigma-point filter on the twin with noise estimated from the data (4th differences read 1.0-1.33
# x the true noise on El Centro at 100 Hz, `measurement_noise`) and serially correlated
# innovations is not held to the chi-square band of independent samples (+-5 % at 10^4 dof)
ADEQUATE_NIS = 1.3


class Tuning(NamedTuple):
    """What `tune_disturbance` chose: the ``disturbance`` (coordinate -> intensity, or None) and
    its ``figures`` (the NIS per degree of freedom tried, the level chosen, the base intensities)."""

    disturbance: dict | None
    figures: dict


def measurement_noise(measurements: Measurements, order: int = 4) -> dict:
    """Each channel's white-noise standard deviation, estimated from its ``order``-th differences
    (a white noise's have variance C(2 order, order) sigma^2, a signal sampled well above its
    content hardly any), robustly (median absolute deviation), gaps skipped."""
    out = {}
    scale = math.sqrt(math.comb(2 * order, order))
    for name, v in measurements.channels.items():
        d = np.diff(v, order)
        d = d[np.isfinite(d)]
        if d.size < 10:
            where = f"{measurements.source}: " if measurements.source else ""
            raise ValueError(f"measurement_noise: {where}channel {name!r} has too few samples without gaps "
                             f"({d.size} differences of order {order} without a gap, of the 10 its noise needs)")
        sigma = 1.4826 * float(np.median(np.abs(d - np.median(d)))) / scale
        out[name] = max(sigma, 1e-12 * max(float(np.nanmax(np.abs(v))), 1e-300))
    return out



def tune_disturbance(facility, record, data: Measurements, parameters, *, drive, noise, process_noise,
                     rtol, scale, window: float = 5.0, adequate: float = ADEQUATE_NIS, levels=(3.0, 10.0, 30.0, 100.0),
                     rematch=(), input: str = "drive", force=None, force_upsampling: int = FORCE_UPSAMPLING) -> Tuning:
    """Model error, seen in the innovations: over the first ``window`` seconds the filter runs
    without disturbance states; if the mean NIS per degree of freedom stays below ``adequate``
    the model is taken as adequate (None). Otherwise disturbance states (`Estimator`) go on Q1..Q3
    with intensities ``level`` x (the accelerometers' noise, over the sensors' arm for Q3) per
    sqrt(s), the level searched among ``levels`` for a NIS per degree of freedom closest to 1
    (in log). ``rematch``: channels whose noise (in ``noise``, updated in place) is re-estimated
    from the innovations first; ``input``, ``force``: as `Estimator`. Returns a `Tuning` (on a
    rigid foundation, whose Q1..Q3 are held, none without a run)."""
    if facility.foundation == "rigid":  # Q1..Q3 are held: no reaction mass for the model error to move
        return Tuning(None, {"nis_per_dof": {}, "chosen": None, "base": {}})
    names = list(data.names)
    keep = data.t <= data.t[0] + window + 1e-9
    short = Measurements(data.t[keep], {n: v[keep] for n, v in data.channels.items()}, data.units)
    acc = [noise[n] for n in names if "_acc_" in n] or [1e-3]
    known = channel_registry(facility)  # the sensors' accelerometers: table_acc_x is no sensor's
    arms = [float(np.hypot(*facility.sensors[known[n].source[1]].position)) for n in names
            if n in known and known[n].source[:1] == ("sensor",) and known[n].source[2] == "acceleration"]
    arm = max(arms or [1.0])
    base = {"Q1": float(np.median(acc)), "Q2": float(np.median(acc)), "Q3": float(np.median(acc)) / arm}

    def run(disturbance):
        est = Estimator(facility, parameters, drive=drive, record=record, noise=noise, process_noise=process_noise,
                        disturbance=disturbance, rtol=rtol, scale=scale, t0=float(short.t[0]), input=input,
                        force=force, force_upsampling=force_upsampling)
        est.keep_history = False
        est.run(short, names)
        return est

    def ratio(disturbance):
        est = run(disturbance)
        nis = np.array([r.nis for r in est.records])
        dof = np.array([len(r.channels) for r in est.records])
        return float(np.nansum(nis) / max(dof.sum(), 1))

    figures = {}
    if rematch:
        # covariance matching (Mehra): a channel's innovation variance is its predicted part plus
        # its noise; the difference-based first guess includes what of the signal is left at the
        # highest frequencies, the innovations do not
        est = run(None)
        matched = {}
        for name in rematch:
            rows = [(r.innovation[r.channels.index(name)], r.predicted_variance[r.channels.index(name)])
                    for r in est.records if name in r.channels]
            nu, predicted = np.array(rows).T
            matched[name] = math.sqrt(max(float(np.mean(nu * nu) - np.mean(predicted)), 0.01 * noise[name] ** 2))
        figures["noise matched"] = {k: matched[k] / noise[k] for k in matched}
        noise.update(matched)
    figures["none"] = ratio(None)
    if figures["none"] <= adequate:
        return Tuning(None, {"nis_per_dof": figures, "chosen": None, "base": base})
    # a short search: the middle level, then the side it points to
    order = sorted(levels)
    i = len(order) // 2
    tried = {}
    while 0 <= i < len(order) and order[i] not in tried:
        tried[order[i]] = ratio({k: order[i] * v for k, v in base.items()})
        i += 1 if tried[order[i]] > 1.0 else -1
    chosen = min(tried, key=lambda level: abs(math.log(tried[level])))
    figures.update({f"level {k:g}": v for k, v in tried.items()})
    return Tuning({k: chosen * v for k, v in base.items()}, {"nis_per_dof": figures, "chosen": chosen, "base": base})
