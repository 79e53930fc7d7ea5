"""Modes and frequency responses of the linearised twin; free-decay identification.

A mode is a complex-conjugate eigenvalue pair ``lambda = -zeta w_n +/- i w_n sqrt(1 - zeta^2)``
of ``A`` (`twin.analysis.linearize`): ``w_n = |lambda|``, ``zeta = -Re lambda / |lambda|``.
An overdamped motion shows up as real eigenvalues, each listed on its own with ``zeta = 1``
and ``frequency = |lambda| / 2 pi`` (the inverse time constant); a free coordinate (no
stiffness) as a zero eigenvalue (below 1e-6 of the largest: a period a million times the
shortest), ``frequency = 0``.

A mode is named by the coordinate that holds the largest share of its kinetic energy, with
the diagonal of the mass matrix, ``e_i = M_ii |phi_i|^2 / sum_j M_jj |phi_j|^2``:
Q1 "sliding", Q2 "vertical", Q3 "rocking", Q4 "oil column", and a further joint's coordinate
(a specimen's) by its name, e.g. "storey_1". A Bouc-Wen variable z adds a zero eigenvalue
(``z' = A u'`` integrates: a shift of z with the coordinates it holds in balance); that mode is
named by the variable, e.g. "storey_1_z" (no energy share if no coordinate feels z, alpha = 1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg
import scipy.optimize

from ..drive import DEFAULT_DRIVE
from ..dynamics import SLIDE_INDEX
from ..records import integrate_transfer
from .linearize import LinearModel, LinearSystem, linearize, reference_vector

__all__ = ["FrequencyResponse", "HOLD_ALIASES", "Mode", "OUTPUT_ALIASES", "format_frequency_response", "format_modes", "free_decay", "frequency_response", "modes", "sampled_frequency_response"]

MOTION_NAMES = ("sliding", "vertical", "rocking", "oil column")
# A `LinearModel`'s input unit by its drive ("valve": `servo_plant`'s valve command).
INPUT_UNITS = {"force": "N", "stroke": "m", "valve": "1"}


@dataclass(frozen=True)
class Mode:
    """One mode of the linearised facility.

    name : dominant motion (`MOTION_NAMES`, or a further coordinate's name; a numeral appended
    when two modes share one); frequency : undamped natural frequency f_n = |lambda| / 2 pi [Hz];
    damped_frequency : Im lambda / 2 pi [Hz]; damping_ratio : -Re lambda / |lambda| [-];
    eigenvalue : lambda [1/s]; shape : (nv,) complex amplitudes of Q [m, m, rad, m, ...],
    the dominant one scaled to 1; energy_share : (nv,) kinetic-energy shares of Q (sum 1);
    coordinates, units : names and units of Q (`LinearModel.state_names`).
    """

    name: str
    frequency: float
    damped_frequency: float
    damping_ratio: float
    eigenvalue: complex
    shape: np.ndarray
    energy_share: np.ndarray
    coordinates: tuple = ("Q1", "Q2", "Q3", "Q4")
    units: tuple = ("m", "m", "rad", "m")

    @property
    def dominant(self) -> int:
        """Index (0..nv-1) of the coordinate of Q with the largest energy share."""
        return int(np.argmax(self.energy_share))


def modes(system, *, drive: str = DEFAULT_DRIVE) -> list:
    """The modes of a `Facility` (linearised about its static equilibrium), a `LinearModel` or a
    `DiscreteLinearModel`, sorted by frequency. ``drive`` only matters for a Facility (A does
    not depend on it among "force" and "stroke"; "servo" is the digital closed loop).

    A discrete model's eigenvalues z map to ``lambda = ln(z) / dt`` (a pole at z = 0, a pure
    delay of the loop with no continuous counterpart, is not listed). With the servo's states
    (the valve's, the chambers', the controller's) a mode is named by its participation factors
    ``|l_i r_i| / sum_j |l_j r_j|`` (left and right eigenvectors, independent of the states'
    units), summed per group: a coordinate and its rate (`MOTION_NAMES`), the chambers' pressures
    with Q4 ("oil column": they are its spring), the spool ("valve"), the high-pass and the
    delayed commands ("controller"); the energy shares stay the coordinates' kinetic ones.
    """
    model = system if isinstance(system, LinearSystem) else linearize(system, drive=drive)
    eigenvalues, left, vectors = scipy.linalg.eig(model.A, left=True)
    if model.discrete:
        keep = np.abs(eigenvalues) > 1e-12
        eigenvalues, left, vectors = np.log(eigenvalues[keep]) / model.dt, left[:, keep], vectors[:, keep]
    scale = max(np.abs(eigenvalues).max(), 1e-300)
    mass_diagonal = np.abs(np.diag(model.mass_matrix))
    nv = model.nv
    coordinates = model.coordinate_names
    units = model.state_units[:nv]
    servo = "valve_opening" in model.state_names
    if not servo:
        vectors = _internal_basis(eigenvalues, vectors, nv, scale)
    found, shifts = [], []
    for k, lam in enumerate(eigenvalues):
        if lam.imag < -1e-9 * scale:
            continue  # the conjugate of a listed mode
        phi = vectors[:nv, k]
        energy = mass_diagonal * np.abs(phi) ** 2
        magnitude = abs(lam)
        rigid = magnitude <= 1e-6 * scale
        internal = np.abs(vectors[2 * nv:, k])
        if energy.sum() > 0.0:  # eigenvectors of A are (phi, lambda phi, internal)
            share = energy / energy.sum()
            dominant = int(np.argmax(share))
            name = MOTION_NAMES[dominant] if dominant < len(MOTION_NAMES) else coordinates[dominant]
            shape = phi / phi[dominant]
        else:  # phi = 0: an internal state no coordinate feels (lambda = 0)
            share, shape = np.zeros(nv), np.zeros(nv, dtype=complex)
        if servo:
            totals = _participation(model.state_names, coordinates, left[:, k], vectors[:, k])
            name = max(totals, key=totals.get)
            if rigid:
                shifts.append((len(found), k))
        elif rigid and internal.size and internal.max() > 1e-6 * np.abs(vectors[:, k]).max():
            name = model.state_names[2 * nv + int(np.argmax(internal))]  # a shift of a Bouc-Wen z
        found.append(Mode(
            name=name,
            frequency=0.0 if rigid else magnitude / (2 * math.pi),
            damped_frequency=max(lam.imag, 0.0) / (2 * math.pi),
            damping_ratio=math.nan if rigid else -lam.real / magnitude,
            eigenvalue=complex(lam), shape=shape, energy_share=share, coordinates=coordinates, units=units))
    if shifts:
        _name_shifts(found, shifts, model.state_names, left, vectors)
    found.sort(key=lambda m: (m.frequency, m.damping_ratio))
    return _unique_names(found)


def _name_shifts(found, shifts, names, left, right):
    """Name the servo loop's rigid modes that shift a Bouc-Wen variable after it: their zero
    eigenvalues span one space, in which each variable goes to the mode where its participation
    factor ``|l_i r_i|`` (a share, independent of the states' units) is largest, by an
    assignment so that each name is given once. ``shifts``: (index in ``found``, eigenvector
    column)."""
    rows = [i for i, state in enumerate(names) if state.endswith("_z")]
    if not rows:
        return
    columns = [k for _, k in shifts]
    product = np.abs(left[:, columns].conj() * right[:, columns])
    share = product[rows] / product.sum(axis=0)
    for r, c in zip(*scipy.optimize.linear_sum_assignment(-share)):
        if share[r, c] > 1e-3:
            index = shifts[c][0]
            found[index] = replace(found[index], name=names[rows[r]])


def _participation(names, coordinates, left, right) -> dict:
    """Group -> participation factor ``|l_i r_i|`` summed over its states (`modes` with the
    servo): a coordinate with its rate, but Q4 ("stroke") apart from Q4' whose spring the
    load pressure ``p_A - p_B`` is ("oil column"), the mean pressure ``(p_A + p_B) / 2``, the
    spool ("valve"), the high-pass and delayed commands ("controller"), a Bouc-Wen variable by
    its name. The pressures enter in the basis (load, mean): ``r' = T r``, ``l' = T^-T l``."""
    product = left.conj() * right
    a, b = names.index("pressure_a"), names.index("pressure_b")
    la, lb, ra, rb = left[a].conj(), left[b].conj(), right[a], right[b]
    totals = {"oil column": abs(0.5 * (la - lb) * (ra - rb)), "mean pressure": abs(0.5 * (la + lb) * (ra + rb))}
    for i, state in enumerate(names):
        coordinate = state[:-4] if state.endswith("_dot") else state
        if i in (a, b):
            continue
        if coordinate in coordinates:
            j = coordinates.index(coordinate)
            group = ("oil column" if state.endswith("_dot") else "stroke") if j == SLIDE_INDEX else (
                MOTION_NAMES[j] if j < len(MOTION_NAMES) else coordinate)
        elif state.startswith("valve_opening"):
            group = "valve"
        elif state == "pressure_highpass" or state.startswith("valve_command"):
            group = "controller"
        else:  # a Bouc-Wen variable
            group = state
        totals[group] = totals.get(group, 0.0) + abs(product[i])
    return totals


def _internal_basis(eigenvalues, vectors, nv, scale):
    """``vectors`` with the zero eigenvalues the Bouc-Wen variables add re-based so that each
    holds one variable alone (internal part e_j): their eigenspace is degenerate, any basis of
    it is one, and this one names each mode after its variable."""
    n_internal = vectors.shape[0] - 2 * nv
    if n_internal == 0:
        return vectors
    zero = np.flatnonzero(np.abs(eigenvalues) <= 1e-6 * scale)
    internal = vectors[2 * nv:, zero]
    held = zero[np.abs(internal).max(axis=0) > 1e-6 * np.abs(vectors[:, zero]).max(axis=0)]
    block = vectors[2 * nv:, held]
    if held.size != n_internal or np.linalg.cond(block) > 1e8:
        return vectors
    vectors = vectors.copy()
    vectors[:, held] = vectors[:, held] @ np.linalg.inv(block)
    return vectors


def _unique_names(found) -> list:
    counts, out = {}, []
    for mode in found:
        counts[mode.name] = counts.get(mode.name, 0) + 1
        n = counts[mode.name]
        out.append(mode if n == 1 else replace(mode, name=f"{mode.name} {n}"))
    return out


def format_modes(found, *, title: str | None = None) -> str:
    """The modal table as aligned text (the ``twin modes`` command)."""
    lines = [title] if title else []
    names, units = (found[0].coordinates, found[0].units) if found else (Mode.coordinates, Mode.units)
    shapes = ", ".join(f"{n} [{u}]" if i + 1 == len(names) or units[i + 1] != u else n
                       for i, (n, u) in enumerate(zip(names, units)))  # a unit after each run of it
    shares = "/".join(names)
    lines.append(f"{'mode':<14}{'f_n [Hz]':>10}{'f_d [Hz]':>10}{'zeta [%]':>10}   "
                 f"energy share {shares} [%]   shape {shapes} (dominant = 1)")
    for m in found:
        share = "/".join(f"{100 * e:.0f}" for e in m.energy_share)
        shape = ", ".join(_complex_text(v) for v in m.shape)
        zeta = "-" if math.isnan(m.damping_ratio) else f"{100 * m.damping_ratio:.1f}"
        lines.append(f"{m.name:<14}{m.frequency:>10.3f}{m.damped_frequency:>10.3f}{zeta:>10}   "
                     f"{share:<30} {shape}")
    return "\n".join(lines)


def _complex_text(v: complex) -> str:
    if abs(v.imag) <= 1e-3 * abs(v):
        return f"{v.real:+.3g}"
    return f"{abs(v):.3g}@{math.degrees(math.atan2(v.imag, v.real)):+.0f}deg"


@dataclass(frozen=True)
class FrequencyResponse:
    """Complex frequency response from the physical input to outputs: what `frequency_response`
    returns whatever its arguments.

    frequency : (n_frequencies,) [Hz]; response : (n_frequencies x n_outputs) complex, output
    unit per input unit (input ``F`` [N] for the force drive, stroke ``r`` [m] for the stroke
    drive, ``a_ref`` [m/s^2] for a facility's); input_name; outputs, units : names and units of
    the columns. ``of(name)`` or ``[name]`` (an output or its alias, e.g. "table_acceleration"):
    that column (n_frequencies,).
    """

    frequency: np.ndarray
    response: np.ndarray
    input_name: str
    outputs: tuple
    units: tuple

    def of(self, output: str) -> np.ndarray:
        """Response column of ``output`` (n_frequencies,) complex; `OUTPUT_ALIASES` accepted."""
        name = OUTPUT_ALIASES.get(output, output)
        if name not in self.outputs:
            raise KeyError(f"output {output!r}: not computed; have {list(self.outputs)}")
        return self.response[:, self.outputs.index(name)]

    __getitem__ = of

    @property
    def magnitude(self) -> np.ndarray:
        """``|response|`` (n_frequencies x n_outputs), in ``units``."""
        return np.abs(self.response)

    @property
    def phase_deg(self) -> np.ndarray:
        """Phase of ``response`` (n_frequencies x n_outputs) [deg], in (-180, 180]."""
        return np.degrees(np.angle(self.response))


# Output names of a facility's frequency response beside `Result.channels`' ("table_acc_x", ...).
OUTPUT_ALIASES = {"table_acceleration": "table_acc_x", "stroke": "Q4"}


def frequency_response(system, frequency, outputs=None, *, drive: str = DEFAULT_DRIVE, output: str | None = None,
                       stroke_rate_rms: float = 0.0, dt: float | None = None) -> FrequencyResponse:
    """The frequency response of a `LinearModel`, or of a `Facility` about its equilibrium.

    A `LinearModel`: ``H(i w) = C (i w I - A)^-1 B + D`` at ``frequency`` [Hz] for ``outputs``
    (default all) per unit of its input (the force [N], or the stroke [m]: for the stroke drive
    the two input columns (r, r') combine as ``H_r + i w H_r'``): a `FrequencyResponse`.

    A `Facility`: linearised with ``drive``, the response per unit of the reference
    acceleration [m/s^2] the drive is given (``F = m_II a_ref`` for the force drive, ``r'' =
    a_ref`` for the stroke drive, so ``frequency`` > 0 there): a `FrequencyResponse`, or with
    ``output`` (a channel name, "table_acceleration" or "stroke") a `FrequencyResponse` of that
    one output (``.of(output)``: its complex column).

    ``drive="servo"`` (or a `DiscreteLinearModel`): the digital closed loop at
    ``z = exp(i w dt)``, its reference generator driven by ``a_r = e^(i w t)`` (``v_r = a_r / (i w)``,
    ``d_r = a_r / (i w)^2``, ``j_r = i w a_r``, `twin.analysis.linearize.reference_vector`),
    the outputs sampled at the controller's ticks; 0 < ``frequency`` < half the controller's rate;
    ``stroke_rate_rms`` [m/s]: the level at which the seals' Coulomb friction is linearised
    (`twin.servo.friction_slope`; 0, the default: at rest, for motions slower than its
    smoothing velocity).

    ``dt`` [s] (a facility and ``output``): the response from the reference's samples at that
    interval to the output's samples, as an H1 estimate from such a record measures it — the
    drives interpolate the samples linearly, which weighs the response by sinc^2(f dt) and folds
    its aliases back (`sampled_frequency_response`; 3 % at 20 Hz for dt = 5 ms, 13 % for 10 ms).
    None (the default): the continuous reference's response.
    """
    if isinstance(outputs, str):
        outputs = [outputs]
    if outputs is not None:
        try:
            outputs = [OUTPUT_ALIASES.get(name, name) for name in outputs]
        except TypeError:
            raise ValueError(f"frequency_response: outputs = {outputs!r} must be output names") from None
        if not outputs:
            raise ValueError("frequency_response: outputs = []: name at least one output")
    if isinstance(system, LinearSystem):
        if output is not None:
            raise ValueError("frequency_response: output= is for a facility; give a LinearModel's outputs=")
        if dt is not None or stroke_rate_rms != 0.0:
            raise ValueError("frequency_response: dt= and stroke_rate_rms= are for a facility; a linear model is "
                             "already sampled and linearised")
        if system.discrete:
            return _closed_loop_response(system, frequency, outputs)
        return _model_response(system, frequency, outputs)
    if output is not None and outputs is not None:
        raise ValueError("frequency_response: give output= (one response) or outputs= (a FrequencyResponse), not both")
    if dt is not None:
        if output is None or stroke_rate_rms != 0.0:
            raise ValueError("frequency_response: dt= takes a facility with one output= (and the seals at rest)")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"frequency_response: dt = {dt!r} must be a sample interval > 0 [s]")
        f = _frequencies(frequency)
        if np.any(f <= 0) or np.any(f >= 0.5 / dt):
            raise ValueError(f"frequency_response: with dt = {dt!r} s the frequencies must lie in (0, {0.5 / dt:g}) Hz")
        name = OUTPUT_ALIASES.get(output, output)
        unit = _per_reference_unit(linearize(system, drive=drive), name)
        return FrequencyResponse(f, sampled_frequency_response(system, f, dt, drive=drive, output=output)[:, None],
                                 "a_ref", (name,), (unit,))
    names = [OUTPUT_ALIASES.get(output, output)] if output is not None else outputs
    model = linearize(system, drive=drive, stroke_rate_rms=stroke_rate_rms)
    if drive == "servo":
        return _closed_loop_response(model, frequency, names)
    response = _model_response(model, frequency, names)
    w = 2j * math.pi * response.frequency
    if drive == "force":
        per_acceleration = system.table_mass * np.ones_like(w)
    else:
        if np.any(response.frequency <= 0):
            raise ValueError("frequency_response: the stroke drive's response per reference acceleration "
                             "needs frequency > 0 [Hz] (a static acceleration strokes without bound)")
        per_acceleration = 1.0 / (w * w)
    return FrequencyResponse(response.frequency, response.response * per_acceleration[:, None], "a_ref",
                             response.outputs, tuple(_per_reference_unit(model, n) for n in response.outputs))


def _per_reference_unit(model, output: str) -> str:
    """The unit of ``output``'s response per reference acceleration, e.g. "m/(m/s^2)"."""
    return f"{model.output_units[model.output_index(output)]}/(m/s^2)"


def _model_response(model: LinearModel, frequency, outputs=None) -> FrequencyResponse:
    """`frequency_response` of a `LinearModel`."""
    f = _frequencies(frequency)
    names = list(model.output_names) if outputs is None else list(outputs)
    rows = [model.output_index(n) for n in names]
    C, D = model.C[rows], model.D[rows]
    n = model.A.shape[0]
    response = np.empty((f.size, len(rows)), dtype=complex)
    for i, fi in enumerate(f):
        s = 2j * math.pi * fi
        H = C @ np.linalg.solve(s * np.eye(n) - model.A, model.B) + D
        response[i] = H[:, 0] if H.shape[1] == 1 else H[:, 0] + s * H[:, 1]
    units = tuple(f"{model.output_units[r]}/{INPUT_UNITS[model.drive]}" for r in rows)
    return FrequencyResponse(f, response, model.input_names[0], tuple(names), units)


def format_frequency_response(response: FrequencyResponse, *, title: str | None = None) -> str:
    """A frequency response as aligned text, one line per frequency: magnitude and phase [deg]
    of each output (the ``twin frf`` command)."""
    lines = [title] if title else []
    header = "".join(f"{'|' + n + '| [' + u + ']':>34}{'phase [deg]':>13}" for n, u in zip(response.outputs, response.units))
    lines.append(f"{'f [Hz]':>10}{header}")
    for i, f in enumerate(response.frequency):
        values = "".join(f"{abs(h):>34.5g}{math.degrees(np.angle(h)):>13.2f}" for h in response.response[i])
        lines.append(f"{f:>10.4g}{values}")
    return "\n".join(lines)


def _closed_loop_response(model, frequency, outputs=None) -> FrequencyResponse:
    """`frequency_response` of a `DiscreteLinearModel` per unit of the reference acceleration."""
    f = _frequencies(frequency)
    nyquist = 0.5 / model.dt
    if np.any(f <= 0) or np.any(f >= nyquist):
        raise ValueError(f"frequency_response: the servo drive's response needs 0 < frequency < {nyquist:g} Hz "
                         "(half the controller's rate; a static acceleration strokes without bound)")
    names = list(model.output_names) if outputs is None else list(outputs)
    response = np.einsum("fok,fk->fo", model.transfer(f, names), reference_vector(f))
    return FrequencyResponse(f, response, "a_ref", tuple(names), tuple(_per_reference_unit(model, n) for n in names))


def _frequencies(frequency) -> np.ndarray:
    """``frequency`` as a 1-D array of finite values >= 0 [Hz], or a ValueError."""
    try:
        f = np.atleast_1d(np.asarray(frequency, dtype=float))
    except (TypeError, ValueError):
        raise ValueError(f"frequency = {frequency!r}: expected numbers [Hz]") from None
    if f.ndim != 1 or f.size == 0 or not np.all(np.isfinite(f)) or np.any(f < 0):
        raise ValueError(f"frequency: expected finite values >= 0 [Hz], got {np.asarray(frequency)!r}")
    return f


def free_decay(t, x, *, floor: float = 1e-3):
    """Natural frequency [Hz] and damping ratio [-] of a single-mode free decay (log decrement).

    Successive extrema of ``x(t) = X e^{-zeta w_n t} cos(w_d t + phi)`` (about 0) are exactly
    half a damped period apart and shrink by ``e^{-delta/2}`` per half cycle, with the
    logarithmic decrement ``delta = 2 pi zeta / sqrt(1 - zeta^2)``. The extrema are located by
    parabolic interpolation; those below ``floor`` x the first are not used (noise).

    Parameters
    ----------
    t : (n_times,) [s], uniformly or not uniformly spaced
    x : (n_times,) deviation from the rest position, any unit
    floor : relative amplitude below which extrema are ignored [-]

    Returns
    -------
    (frequency [Hz], damping_ratio [-])
    """
    t, x = np.asarray(t, dtype=float), np.asarray(x, dtype=float)
    if t.shape != x.shape or t.ndim != 1:
        raise ValueError(f"free_decay: t and x must be 1-D of equal length, got {t.shape} and {x.shape}")
    interior = np.flatnonzero((np.abs(x[1:-1]) >= np.abs(x[:-2])) & (np.abs(x[1:-1]) > np.abs(x[2:]))) + 1
    times, amplitudes = [], []
    for i in interior:
        (t0, t1, t2), (y0, y1, y2) = t[i - 1:i + 2], np.abs(x[i - 1:i + 2])
        # vertex of the parabola through the three samples
        d1, d2 = (y1 - y0) / (t1 - t0), (y2 - y1) / (t2 - t1)
        curvature = (d2 - d1) / (t2 - t0)
        tv = 0.5 * (t0 + t1) - d1 / (2 * curvature) if curvature != 0 else t1
        times.append(tv)
        amplitudes.append(y1 + d1 * (tv - t1) + curvature * (tv - t0) * (tv - t1))
    amplitudes = np.array(amplitudes)
    keep = amplitudes >= floor * (amplitudes[0] if amplitudes.size else 0.0)
    times, amplitudes = np.array(times)[keep], amplitudes[keep]
    if amplitudes.size < 3:
        raise ValueError(f"free_decay: found {amplitudes.size} extrema above {floor:g} x the first; "
                         "need at least 3 (a longer record, a finer sampling or a lower floor)")
    half_periods = np.arange(amplitudes.size)
    slope, _ = np.polyfit(times, half_periods, 1)  # half cycles per second
    damped = slope / 2.0
    decay_per_half, _ = np.polyfit(half_periods, np.log(amplitudes), 1)
    delta = -2.0 * decay_per_half
    zeta = delta / math.sqrt(4 * math.pi ** 2 + delta ** 2)
    return damped / math.sqrt(1 - zeta ** 2), zeta


HOLD_ALIASES = 12
"""Aliases each side of the frequency summed by `sampled_frequency_response` (the hold's sinc^2 has
fallen below 1e-3 of its peak by the 12th)."""


def sampled_frequency_response(facility, frequency, dt: float, *, drive: str = DEFAULT_DRIVE,
                               output: str = "table_acceleration", aliases: int = HOLD_ALIASES):
    """The linear model's response from the drive's reference-acceleration samples to the
    samples of ``output`` (a channel name, "table_acceleration" or "stroke") at ``frequency``
    [Hz] < 1 / (2 dt), sample interval ``dt`` [s]: what an H1 estimate from a record sampled
    at dt measures (`frequency_response` with ``dt=``).

    The drives make a continuous input of the samples by linear interpolation (a first-order
    hold, spectrum ``dt sinc^2(f dt)``), the plant ``H_c`` filters it and the output is sampled,
    which folds every alias ``f_m = f + m / dt`` back onto f:
    ``H_d(f) = sum_m H_c(f_m) sinc^2(f_m dt)`` (the sampled-data equivalent of a hold; e.g.
    Franklin, Powell & Workman, Digital Control of Dynamic Systems, ch. 4). ``H_c`` is per unit
    of the interpolated input: for the force drive the force ``m_II a`` (so sum_m sinc^2 = 1 makes
    a mass-like plant's response flat, where sinc^2 alone would droop); for the stroke drive the
    two inputs the drive interpolates, the stroke ``r`` and its rate ``r'``, whose samples are the
    exact integrals of the interpolated acceleration, ``I_r`` and ``I_r'`` per acceleration sample
    (`twin.records.integrate_transfer`; periodic in f, the same for every alias):
    ``H_d = sum_m (H_r(f_m) I_r + H_r'(f_m) I_r') sinc^2(f_m dt)``. For the servo drive, whose
    reference generator integrates the interpolated acceleration exactly between the samples
    too, ``H_c`` is `frequency_response`'s per reference acceleration (the
    digital loop, `twin.analysis.linearize.servo_closed_loop`), summed over the aliases below the
    controller's Nyquist frequency.
    """
    f = np.asarray(frequency, dtype=float)
    m = np.arange(-aliases, aliases + 1)
    fm = f[:, None] + m[None, :] / dt  # (n_f, n_aliases)
    hold = np.sinc(fm * dt) ** 2
    name = OUTPUT_ALIASES.get(output, output)
    if drive == "servo":
        # the digital loop's response is defined below its controller's Nyquist frequency; the hold's
        # sinc^2 has fallen to ~(dt rate / 2 pi)^-2 beyond it, and those aliases are left out
        nyquist = 0.5 * facility.servo.controller_rate
        valid = (np.abs(fm) > 0) & (np.abs(fm) < nyquist * (1 - 1e-9))
        values = frequency_response(facility, np.abs(fm[valid]), drive="servo", output=name).of(name)
        hc = np.zeros(fm.shape, dtype=complex)
        hc[valid] = np.where(fm[valid] < 0, np.conj(values), values)
        return np.sum(hc * hold, axis=1)
    model = linearize(facility, drive=drive)
    row = model.output_index(name)
    n = model.A.shape[0]
    eye = np.eye(n)
    columns = np.empty(fm.shape + (model.B.shape[1],), dtype=complex)
    for j in range(fm.shape[1]):
        s = 2j * np.pi * fm[:, j]
        x = np.linalg.solve(s[:, None, None] * eye - model.A, np.broadcast_to(model.B, (s.size,) + model.B.shape))
        columns[:, j] = model.C[row] @ x + model.D[row]
    if drive == "force":
        return facility.table_mass * np.sum(columns[:, :, 0] * hold, axis=1)
    rate, stroke = integrate_transfer(f, dt)
    per_input = columns[:, :, 0] * stroke[:, None] + columns[:, :, 1] * rate[:, None]
    return np.sum(per_input * hold, axis=1)
