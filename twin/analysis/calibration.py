"""Calibration: least-squares identification of the soil (and other parameters) from data.

The paper (Section 4.2) tuned the distribution of springs and dashpots along the base by hand
to match peak velocities and accelerations at the reaction mass (its Tables 2-4) and called
for "least-squares identification"; `calibrate` does that with
``scipy.optimize.least_squares``, and says how well the data pin each parameter down.

Parameters are named values; a *variant* function ``variant(facility, values) -> Facility``
(module-level, so that it pickles for `twin.analysis.sweep`) turns them into a facility.
The default, `soil_variant`, knows `SOIL_PARAMETERS` (the soil's vocabulary, defined in
`twin.force_elements.soil_parameters`). Besides those, every run knows
`RUN_PARAMETERS`: ``scale`` (factor on the record) and initial offsets from the static
equilibrium ``initial_Q1`` .. ``initial_Q4`` [m, m, rad, m] and ``initial_Q1_dot`` ..
``initial_Q4_dot`` [m/s, m/s, rad/s, m/s] (the settlement rotation of the paper's Section 4).

Targets are a mapping: ``"B_acc_x.max": 0.229`` (a peak of a `twin.Result.channels` channel,
``.max`` or ``.min``, in its unit) or ``"B_acc_x": array`` (a history at the record's
samples). Residuals are divided by ``sigma`` (default: the peak's magnitude, or the
history's RMS, i.e. relative misfits).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from ..coordinates import COORDINATES
from ..force_elements.soil_parameters import SOIL_PARAMETER_RANGES, SOIL_PARAMETERS, soil_variant, vertical_elements
from ..drive import DEFAULT_DRIVE
from ..errors import renamed_keywords
from ..simulation import simulate

__all__ = [
    "PARAMETER_RANGES", "RUN_PARAMETERS", "SOIL_PARAMETERS", "SPECIMEN_PARAMETERS", "Calibration", "calibrate",
    "run_with", "soil_variant", "specimen_variant", "target_values", "vertical_elements",
]

SPECIMEN_PARAMETERS = {
    "specimen_stiffness": "factor on the specimen's stiffnesses (every storey's, or the pier's) [-]",
    "specimen_damping_ratio": "the specimen's damping ratio [-], in [0, 1)",
}
RUN_PARAMETERS = ("scale",) + tuple(f"initial_{c}" for c in COORDINATES) \
    + tuple(f"initial_{c}_dot" for c in COORDINATES)

# (lower, upper, typical magnitude) of the known parameters; typical sets the finite-difference
# step and the scaling of the problem where the starting value is 0
PARAMETER_RANGES = dict(SOIL_PARAMETER_RANGES, scale=(0.0, math.inf, 1.0), specimen_stiffness=(0.0, math.inf, 1.0),
                        specimen_damping_ratio=(0.0, 0.99, 0.02))
PARAMETER_RANGES.update({f"initial_{c}": (-math.inf, math.inf, 1e-4 if c == "Q3" else 1e-3) for c in COORDINATES})
PARAMETER_RANGES.update({f"initial_{c}_dot": (-math.inf, math.inf, 1e-3 if c == "Q3" else 1e-2) for c in COORDINATES})


def specimen_variant(facility, values: Mapping[str, float]):
    """``facility`` (with a flexible specimen, `twin.Facility.with_specimen`) with its
    specimen's stiffness scaled and its damping ratio set by ``values`` (`SPECIMEN_PARAMETERS`);
    any soil parameters go to `soil_variant`. The specimen's joints, masses and heights stay:
    only its joint elements change."""
    specimen = facility.structure
    own = {k: v for k, v in values.items() if k in SPECIMEN_PARAMETERS}
    rest = {k: v for k, v in values.items() if k not in SPECIMEN_PARAMETERS}
    if own and specimen is None:
        raise ValueError(f"specimen_variant: {sorted(own)} given, but {facility.name} has no flexible specimen")
    built = soil_variant(facility, rest) if rest else facility
    if not own:
        return built
    factor = own.get("specimen_stiffness", 1.0)
    if isinstance(factor, bool) or not isinstance(factor, (int, float, np.floating)) \
            or not (math.isfinite(factor) and factor > 0):
        raise ValueError(f"specimen_variant: specimen_stiffness = {factor!r} must be a finite number > 0")
    changes = {"damping_ratio": own.get("specimen_damping_ratio", specimen.damping_ratio)}
    if hasattr(specimen, "stiffnesses"):
        changes["stiffnesses"] = tuple(factor * k for k in specimen.stiffnesses)
    else:
        changes["stiffness"] = factor * specimen.stiffness
    new = dataclasses.replace(specimen, **changes)
    joints = set(specimen.joints)
    kept = [e for e in built.joint_elements if not set(getattr(e, "joints", (getattr(e, "joint", None),))) & joints]
    return built.modified(joint_elements=(*kept, *new.joint_elements(built.gravity)), structure=new,
                          note=f"twin.analysis.calibration.specimen_variant: {own}")


def run_with(facility, record, values: Mapping[str, float], *, variant: Callable = soil_variant,
             drive: str = DEFAULT_DRIVE, scale: float = 1.0, t_end=None, rtol: float = 1e-6):
    """Simulate ``variant(facility, values)`` under ``record``; `RUN_PARAMETERS` in ``values``
    set the record's scale (multiplying ``scale``) and the initial offsets. Returns the Result."""
    run = {k: float(v) for k, v in values.items() if k in RUN_PARAMETERS}
    rest = {k: float(v) for k, v in values.items() if k not in RUN_PARAMETERS}
    built = variant(facility, rest) if rest else facility
    extra = [0.0] * (built.model.nv - len(COORDINATES))  # a specimen's coordinates start at rest
    initial = {"q": [run.get(f"initial_{c}", 0.0) for c in COORDINATES] + extra,
               "qd": [run.get(f"initial_{c}_dot", 0.0) for c in COORDINATES] + extra}
    return simulate(built, record, drive=drive, scale=scale * run.get("scale", 1.0), rtol=rtol,
                    t_end=t_end, initial=initial)


def target_values(result, targets: Mapping) -> dict:
    """The model's counterpart of each target (float for ``"ch.max"``/``"ch.min"``, array for a
    history); a clear error for an unknown channel or a history of the wrong length."""
    channels = result.channels()
    out = {}
    for key, target in targets.items():
        channel, _, which = key.rpartition(".") if key.endswith((".max", ".min")) else (key, "", "")
        if channel not in channels:
            raise ValueError(f"target {key!r}: no channel {channel!r}; channels are {sorted(channels)}")
        values = channels[channel][0]
        if which:
            out[key] = float(values.max() if which == "max" else values.min())
        else:
            if np.shape(target) != values.shape:
                raise ValueError(f"target {key!r}: history has shape {np.shape(target)}, the run's "
                                 f"channel has {values.shape} (one value per record sample)")
            out[key] = values
    return out


@dataclass(frozen=True)
class Calibration:
    """A least-squares fit and what it is worth.

    names, values, initial : the parameters; standard_errors : name -> standard error, in the
    parameter's unit (inf: not identifiable), as `twin.Estimate`'s;
    correlation (n x n); condition_number of the column-normalised Jacobian; rank (numerical,
    of that Jacobian); identifiable : False if any parameter was flagged; flags : what was
    found (rank deficiency, no influence, fewer data than parameters, a standard error larger
    than the value); residuals : weighted,
    one per datum; rms : RMS of the weighted residuals; targets : name -> (measured, fitted)
    for a peak, (RMS of the target, RMS of the misfit) for a history; n_simulations;
    message : the optimiser's; facility : the fitted `variant` facility.
    """

    names: tuple
    values: np.ndarray
    standard_errors: dict
    initial: np.ndarray
    correlation: np.ndarray
    condition_number: float
    rank: int
    identifiable: bool
    flags: tuple
    residuals: np.ndarray
    rms: float
    targets: Mapping
    n_simulations: int
    message: str
    facility: object

    def as_dict(self) -> dict:
        """name -> fitted value."""
        return dict(zip(self.names, self.values.tolist()))

    def format(self) -> str:
        """A text report: parameters with standard errors, target misfits, conditioning, flags."""
        lines = [f"{'parameter':<24}{'initial':>12}{'fitted':>14}{'std error':>14}"]
        for name, p0, p in zip(self.names, self.initial, self.values):
            e = self.standard_errors[name]
            err = f"{e:>14.4g}" if math.isfinite(e) else f"{'unidentified':>14}"
            lines.append(f"{name:<24}{p0:>12.4g}{p:>14.6g}{err}")
        lines.append(f"{'target':<24}{'measured':>12}{'fitted':>14}{'ratio':>14}")
        for key, (measured, fitted) in self.targets.items():
            ratio = fitted / measured if measured else math.nan
            label = key if "." in key else f"{key} (RMS, misfit)"
            lines.append(f"{label:<24}{measured:>12.4g}{fitted:>14.4g}{ratio:>14.3f}")
        lines.append(f"RMS weighted residual {self.rms:.4g}; condition number {self.condition_number:.3g}; "
                     f"rank {self.rank} of {len(self.names)}; {self.n_simulations} simulations")
        lines += [f"FLAG: {flag}" for flag in self.flags]
        return "\n".join(lines)


def calibrate(facility, record, targets: Mapping, parameters: Mapping, *, sigma: Mapping | None = None,
              variant: Callable = soil_variant, drive: str = DEFAULT_DRIVE, scale: float = 1.0, t_end=None,
              rtol: float = 1e-8, diff_step: float = 1e-4, jacobian_step: float = 1e-3,
              rank_tolerance: float = 1e-6, max_iterations: int = 200, **deprecated) -> Calibration:
    """Fit ``parameters`` so that runs of ``variant(facility, ...)`` under ``record`` match ``targets``.

    Parameters
    ----------
    facility : Facility
        The nominal facility the variant starts from.
    record : Record
        The input ground motion (short records keep each run ~0.1 s).
    targets : mapping
        ``"channel.max"`` / ``"channel.min"`` -> peak value, or ``"channel"`` -> history
        (n_times,), in the channel's unit (see `twin.Result.channels`).
    parameters : mapping
        name -> starting value, or name -> (start, lower, upper). Known names (`SOIL_PARAMETERS`,
        `RUN_PARAMETERS`) have default bounds; others are unbounded.
    sigma : mapping, optional
        Standard deviation of each target's measurement (float; or an array for a history), in
        the target's unit. Default: |peak|, or the history's RMS (relative misfits).
    variant : callable
        ``variant(facility, values) -> Facility`` for the non-run parameters.
    drive, scale, t_end, rtol : as `twin.simulate` (rtol tight: the Jacobian is differenced).
    diff_step : float
        Relative forward-difference step of the optimiser [-].
    jacobian_step : float
        Relative central-difference step of the final Jacobian (standard errors) [-].
    rank_tolerance : float
        Singular values of the column-normalised Jacobian below this fraction of the largest
        count as zero (a combination of parameters the data cannot see) [-].
    max_iterations : int
        Budget of the optimiser: its residual evaluations, each a run (``max_simulations=``:
        deprecated name).

    Returns
    -------
    Calibration. Standard errors from ``cov = s^2 (J^T J)^-1`` with ``s^2`` the weighted residual
    variance ``|r|^2 / (m - n)``; inf for flagged parameters.
    """
    from scipy.optimize import least_squares  # imported here: costs 0.4 s at import

    max_iterations = renamed_keywords("calibrate", deprecated, {"max_simulations": "max_iterations"}).get(
        "max_iterations", max_iterations)
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, int) or max_iterations < 1:
        raise ValueError(f"calibrate: max_iterations = {max_iterations!r} must be an integer >= 1")

    if not targets:
        raise ValueError("calibrate: targets is empty")
    if not parameters:
        raise ValueError("calibrate: parameters is empty")
    names = tuple(parameters)
    start, lower, upper, typical = (np.array(v, dtype=float) for v in zip(*(_range(n, parameters[n]) for n in names)))
    measured = {k: np.asarray(v, dtype=float) for k, v in targets.items()}
    weights = _sigmas(measured, sigma)
    counter = [0]

    def run(x):
        counter[0] += 1
        values = dict(zip(names, (x * typical).tolist()))
        return target_values(run_with(facility, record, values, variant=variant, drive=drive, scale=scale,
                                      t_end=t_end, rtol=rtol), measured)

    def residuals(x):
        model = run(x)
        return np.concatenate([np.atleast_1d((model[k] - measured[k]) / weights[k]) for k in measured])

    fit = least_squares(residuals, start / typical, bounds=(lower / typical, upper / typical),
                        method="trf", diff_step=diff_step, x_scale="jac", max_nfev=max_iterations)
    x = fit.x
    J = _central_jacobian(residuals, x, jacobian_step, lower / typical, upper / typical)
    r = residuals(x)
    m, n = J.shape
    s2 = float(r @ r) / (m - n) if m > n else math.nan
    flags, rank, condition, unidentified = _identifiability(J, names, rank_tolerance)
    if m <= n:
        flags.append(f"{m} data for {n} parameters: no residual variance, no standard errors")
    cov_x = s2 * np.linalg.pinv(J.T @ J)
    errors = np.sqrt(np.clip(np.diag(cov_x), 0.0, None)) * typical
    errors[list(unidentified)] = math.inf
    if m <= n:
        errors[:] = math.inf
    for j, name in enumerate(names):
        if j not in unidentified and m > n and errors[j] > max(abs(x[j]), 1.0) * typical[j]:
            flags.append(f"{name}: poorly determined (standard error {errors[j]:.3g} exceeds its value "
                         f"{x[j] * typical[j]:.3g} or typical size {typical[j]:.3g})")
    d = np.sqrt(np.clip(np.diag(cov_x), 1e-300, None))
    correlation = cov_x / np.outer(d, d)
    values = x * typical
    fitted = run(x)
    summary = {k: ((float(measured[k]), fitted[k]) if measured[k].ndim == 0 else
                   (_rms(measured[k]), _rms(fitted[k] - measured[k]))) for k in measured}
    rest = {k: v for k, v in zip(names, values.tolist()) if k not in RUN_PARAMETERS}
    return Calibration(
        names=names, values=values, standard_errors=dict(zip(names, errors.tolist())), initial=start, correlation=correlation,
        condition_number=condition, rank=rank, identifiable=not flags, flags=tuple(flags),
        residuals=r, rms=math.sqrt(float(r @ r) / m), targets=summary, n_simulations=counter[0],
        message=str(fit.message), facility=variant(facility, rest) if rest else facility)


def _range(name, spec):
    lower, upper, typical = PARAMETER_RANGES.get(name, (-math.inf, math.inf, 1.0))
    if isinstance(spec, (tuple, list)):
        if len(spec) != 3:
            raise ValueError(f"parameters[{name!r}] = {spec!r}: expected a start value or (start, lower, upper)")
        start, lower, upper = (float(v) for v in spec)
    else:
        start = float(spec)
    if not (math.isfinite(start) and lower <= start <= upper):
        raise ValueError(f"parameters[{name!r}]: start {start!r} must be finite and within [{lower}, {upper}]")
    return start, lower, upper, max(abs(start), typical)


def _sigmas(measured, sigma):
    out = {}
    for key, value in measured.items():
        given = None if sigma is None else sigma.get(key)
        s = np.asarray(given, dtype=float) if given is not None else \
            np.asarray(abs(float(value)) if value.ndim == 0 else _rms(value))
        if not (np.all(np.isfinite(s)) and np.all(s > 0)):
            raise ValueError(f"sigma for target {key!r} = {s.tolist()!r}: must be finite and > 0 "
                             "(a zero target needs an explicit sigma)")
        out[key] = s
    return out


def _rms(v) -> float:
    return float(np.sqrt(np.mean(np.square(v))))


def _central_jacobian(fun, x, step, lower, upper):
    """Central differences (one-sided at a bound), step ``step`` x max(1, |x|)."""
    columns = []
    for j in range(x.size):
        h = step * max(1.0, abs(x[j]))
        hi, lo = min(x[j] + h, upper[j]), max(x[j] - h, lower[j])
        xp, xm = x.copy(), x.copy()
        xp[j], xm[j] = hi, lo
        columns.append((fun(xp) - fun(xm)) / (hi - lo))
    return np.column_stack(columns)


def _identifiability(J, names, tolerance):
    """Flags, numerical rank, condition number and the indices of unidentified parameters."""
    norms = np.linalg.norm(J, axis=0)
    flags, unidentified = [], set()
    dead = norms <= 1e-12 * max(norms.max(), 1e-300)
    for j in np.flatnonzero(dead):
        flags.append(f"{names[j]}: no influence on the targets (its Jacobian column is zero)")
        unidentified.add(int(j))
    live = np.flatnonzero(~dead)
    if live.size == 0:
        return flags, 0, math.inf, unidentified
    _, singular, vt = np.linalg.svd(J[:, live] / norms[live], full_matrices=True)
    singular = np.concatenate([singular, np.zeros(live.size - singular.size)])
    condition = math.inf if dead.any() or singular[-1] == 0 else float(singular[0] / singular[-1])
    rank = int(np.sum(singular > tolerance * singular[0]))
    for k in range(rank, live.size):
        involved = [int(live[i]) for i in np.flatnonzero(np.abs(vt[k]) > 0.1)]
        combo = " + ".join(f"{vt[k, i]:+.2f} {names[live[i]]}" for i in np.flatnonzero(np.abs(vt[k]) > 0.1))
        flags.append(f"rank-deficient: the targets do not see the combination {combo} "
                     f"(singular value {singular[k] / singular[0]:.2g} of the largest)")
        unidentified.update(involved)
    return flags, rank, condition, unidentified
