"""What an estimate found: `Estimate` (parameters, states, innovations, the model's consistency
with the data) and its assembly from the filter's states (`assemble`)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..drive import slide_force
from ..dynamics import SLIDE_INDEX, TABLE_JOINT
from ..measurements import Measurements
from ..results import Result
from .filter import Estimator
from .noise import ADEQUATE_NIS
from .smoother import StateHistory

__all__ = ["CONSISTENCY_LEVEL", "Consistency", "Estimate", "assemble"]

# the two-sided probability of the chi-square band the NIS is compared with
CONSISTENCY_LEVEL = 0.999


class Consistency(NamedTuple):
    """Whether the model explains the data, from the innovations: ``nis_per_dof`` (the mean NIS
    per degree of freedom), ``dof`` (their number), ``expected`` (the chi-square band of
    probability `CONSISTENCY_LEVEL` of a consistent filter's, per degree of freedom, as if the
    innovations were independent), ``bound`` (the largest value taken as consistent: the band's
    top or `ADEQUATE_NIS`, whichever is larger) and ``consistent`` (``nis_per_dof <= bound``).
    A NIS below the band is an over-stated noise, not a model the data refute."""

    nis_per_dof: float
    dof: int
    expected: tuple
    bound: float
    consistent: bool

    def message(self) -> str:
        low, high = self.expected
        return (f"the model does not explain the measurements: NIS per degree of freedom {self.nis_per_dof:.3g} "
                f"over {self.dof} degrees of freedom, expected {low:.3g}-{high:.3g} (chi-square, "
                f"{CONSISTENCY_LEVEL:.1%}) and at most {self.bound:.3g}; check the facility, the record, "
                "the measurements' times, units and noise")


@dataclass(frozen=True, eq=False)
class Estimate:
    """What `estimate` found.

    parameters, standard_errors : name -> value (the names of `twin.calibrate`); at the end of
    the file (the smoother's are those of its start, equal for random walks this slow).
    t : (n,) [s]; q, qd : (n x nv) estimated Q (absolute, from the unloaded reference, as
    `twin.Result.q`) and Q'; sigma_q, sigma_qd : their standard deviations; theta, sigma_theta :
    (n x p) the parameters' trajectories and standard deviations; innovations : channel -> (n,)
    normalised innovations (NaN where a sample was missing); nis : (n,) normalised innovation
    squared; nis_dof : (n,) its degrees of freedom; noise : the measurement noise used; facility :
    `soil_variant` of the nominal facility with the estimated parameters; result : a `twin.Result`
    of the estimated states; smoothed : whether the states are the smoother's; stats : timings.
    consistency, model_consistent : whether the innovations say the model explains the data.
    """

    names: tuple
    parameters: dict
    standard_errors: dict
    sigma_q: np.ndarray = field(repr=False)
    sigma_qd: np.ndarray = field(repr=False)
    theta: np.ndarray = field(repr=False)
    sigma_theta: np.ndarray = field(repr=False)
    innovations: dict = field(repr=False)
    nis: np.ndarray = field(repr=False)
    nis_dof: np.ndarray = field(repr=False)
    noise: dict = field(repr=False)
    process_noise: dict = field(repr=False)
    result: Result = field(repr=False)
    smoothed: bool = True
    stats: dict = field(default_factory=dict)

    @property
    def t(self) -> np.ndarray:
        """The measurements' times [s] (`result`'s)."""
        return self.result.t

    @property
    def q(self) -> np.ndarray:
        """The estimated Q (absolute, as `twin.Result.q`; `result`'s)."""
        return self.result.q

    @property
    def qd(self) -> np.ndarray:
        """The estimated Q' (`result`'s)."""
        return self.result.qd

    @property
    def facility(self):
        """`soil_variant` of the nominal facility with the estimated parameters (`result`'s)."""
        return self.result.facility

    @property
    def nis_mean(self) -> float:
        """Mean NIS per degree of freedom (1 for a consistent filter)."""
        ok = self.nis_dof > 0
        return float(self.nis[ok].sum() / self.nis_dof[ok].sum())

    @property
    def consistency(self) -> Consistency:
        """`Consistency` of the model with the data, from ``nis`` and ``nis_dof``."""
        # the chi-square quantiles from scipy.special as scipy.stats.chi2's ppf and isf compute
        # them (scipy.stats costs ~0.8 s at import)
        from scipy.special import chdtri, gammaincinv

        dof = int(self.nis_dof.sum())
        tail = 0.5 * (1.0 - CONSISTENCY_LEVEL)
        expected = (float(2.0 * gammaincinv(dof / 2, tail)) / dof, float(chdtri(dof, tail)) / dof)
        bound = max(expected[1], ADEQUATE_NIS)
        value = self.nis_mean
        return Consistency(value, dof, expected, bound, bool(value <= bound))

    @property
    def model_consistent(self) -> bool:
        """Whether the innovations say the model explains the data (`consistency`)."""
        return self.consistency.consistent

    def innovation_whiteness(self, lags: int = 5) -> dict:
        """channel -> (variance, autocorrelations at lags 1..lags) of its normalised innovations
        (1 and zeros when white with unit variance)."""
        out = {}
        for name, v in self.innovations.items():
            v = v[np.isfinite(v)]
            v0 = v - v.mean()
            var = float(v0 @ v0 / v0.size)
            out[name] = (float(np.mean(v * v)), [float(v0[:-k] @ v0[k:] / (v0.size * var)) for k in range(1, lags + 1)])
        return out

    def nees(self, truth: Result, *, coordinates=(0, 1, 2, 3)) -> float:
        """Mean normalised estimation error squared per degree of freedom of the coordinates
        ``coordinates`` (dynamic Q and Q' about the equilibria) against a ``truth`` run (1 for a
        consistent filter; diagonal: the states' own variances)."""
        idx = list(coordinates)
        dq_true = np.column_stack([np.interp(self.t, truth.t, (truth.q - truth.equilibrium)[:, i]) for i in idx])
        dqd_true = np.column_stack([np.interp(self.t, truth.t, truth.qd[:, i]) for i in idx])
        dq = (self.q - self.result.equilibrium)[:, idx]
        e = np.concatenate([(dq - dq_true) / self.sigma_q[:, idx], (self.qd[:, idx] - dqd_true) / self.sigma_qd[:, idx]], axis=1)
        return float(np.mean(e * e))

    def format(self) -> str:
        lines = [f"{'parameter':<24}{'estimate':>12}{'std error':>12}"]
        for n in self.names:
            lines.append(f"{n:<24}{self.parameters[n]:>12.5g}{self.standard_errors[n]:>12.3g}")
        lines.append(f"NIS per degree of freedom {self.nis_mean:.3f} ({int(self.nis_dof.sum())} dof); "
                     f"{'smoothed' if self.smoothed else 'filtered'} states; {self.stats.get('wall_time_s', 0):.2f} s")
        if not self.model_consistent:
            lines.append(self.consistency.message())
        for name, (var, acf) in self.innovation_whiteness(3).items():
            lines.append(f"  {name:<18} innovation variance {var:.3f}, autocorrelation {', '.join(f'{a:+.3f}' for a in acf)}")
        return "\n".join(lines)


def assemble(est: Estimator, data: Measurements, names, states: StateHistory, facility, record, smoothed: bool,
             noise, process) -> Estimate:
    """The `Estimate` of the filter ``est`` run over the channels ``names`` of ``data``, with the
    ``states`` at its samples (filtered or, ``smoothed``, the smoother's); ``facility``, ``record``:
    the nominal facility and the record; ``noise``, ``process``: the noise used."""
    nv, D = est.nv, est.D
    X = states.mean * D
    sd = np.sqrt(np.clip(np.einsum("kii->ki", states.cov), 0.0, None)) * D
    z, K, C, _, inertias = est._split(X)
    t = data.t
    qdd = np.empty((t.size, nv))
    for k in range(t.size):
        row = None if inertias is None else inertias[k:k + 1]
        qdd[k] = est._k.rhs_batch(float(t[k]), z[k:k + 1], K[k:k + 1], C[k:k + 1], row, TABLE_JOINT)[0, nv:2 * nv]
    theta = X[:, est._th]
    for j, i in enumerate(est.disturbed):
        qdd[:, i] += X[:, est._d][:, j]
    final = dict(zip(est.names, theta[-1].tolist()))
    errors = dict(zip(est.names, sd[-1, est._th].tolist()))
    if smoothed:
        final = dict(zip(est.names, theta[0].tolist()))
        errors = dict(zip(est.names, sd[0, est._th].tolist()))
    values, masses = est.parameter_values(np.array([[final[n] for n in est.names]]))
    equilibrium = est.q_eq + est.equilibrium_map.offsets(values, masses=masses)[0]
    # absolute Q: the dynamic part (the filter's deviation from each point's own equilibrium) on
    # the equilibrium of the estimated parameters, so that Result.channels' Q1..Q4 are the
    # filter's own dynamic estimates
    q = equilibrium + X[:, :nv]
    qd = z[:, nv:2 * nv]
    variant = est.facility_of(values[0], None if masses is None else masses[0])
    f = est.model  # the oil column is inside the command when the measured force is the input
    command = np.array([est.drive_input.command_at(tk) for tk in t.tolist()])
    force = slide_force(command, q[:, SLIDE_INDEX], qd[:, SLIDE_INDEX], f.oil_column_stiffness, f.oil_column_damping)
    result = Result.of_run(variant, record, est.drive_input, scale=1.0, t=t, q=q, qd=qd, qdd=qdd, actuator_force=force,
                           equilibrium=equilibrium, internal=np.zeros((t.size, 0)),
                           stats={"rtol": est.rtol, "kernel": "compiled", "estimated": True})
    innovations = {n: np.full(t.size, np.nan) for n in names}
    nis = np.full(t.size, np.nan)
    dof = np.zeros(t.size, dtype=int)
    for k, update in enumerate(est.records):
        for n, v in zip(update.channels, update.normalised):
            innovations[n][k] = v
        nis[k], dof[k] = update.nis, len(update.channels)
    return Estimate(names=est.names, parameters=final, standard_errors=errors, sigma_q=sd[:, :nv], sigma_qd=sd[:, nv:2 * nv], theta=theta, sigma_theta=sd[:, est._th],
                    innovations=innovations, nis=np.nan_to_num(nis), nis_dof=dof, noise=dict(noise),
                    process_noise=dict(process), result=result, smoothed=smoothed, stats={})
