"""Frequency responses of the linearised twin: of a linear model at ``s = i w`` (or, for the
servo's digital loop, at ``z = e^(i w T)``), of a facility per unit of the reference
acceleration its drive is given, and as a record sampled at ``dt`` sees it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..drive import DEFAULT_DRIVE
from ..dynamics.linear import LinearModel, LinearSystem, transfer_matrix
from ..servo.loop import reference_vector
from .linearize import linearize

__all__ = ["FrequencyResponse", "HOLD_ALIASES", "INPUT_UNITS", "OUTPUT_ALIASES", "format_frequency_response",
           "frequency_response", "sampled_frequency_response"]

# A `LinearModel`'s input unit by its drive ("valve": `servo_plant`'s valve command).
INPUT_UNITS = {"force": "N", "stroke": "m", "valve": "1"}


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
    s = 2j * math.pi * f
    H = transfer_matrix(model.A, model.B, model.C[rows], model.D[rows], s)
    response = H[:, :, 0] if H.shape[2] == 1 else H[:, :, 0] + s[:, None] * H[:, :, 1]  # stroke: (r, r')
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
    Franklin, Powell & Workman, Digital Control of Dynamic Systems, ch. 4). ``H_c`` is
    `frequency_response`'s per reference acceleration, the interpolated input of every drive:
    the force drive's ``m_II a`` is linear between samples, the stroke drive's ``k4 r + d4 r'``
    and the servo's reference generator follow its exact integrals between them too. For the
    servo (the digital loop, `twin.analysis.linearize.servo_closed_loop`) the aliases are summed
    below the controller's Nyquist frequency.
    """
    f = np.asarray(frequency, dtype=float)
    m = np.arange(-aliases, aliases + 1)
    fm = f[:, None] + m[None, :] / dt  # (n_f, n_aliases)
    hold = np.sinc(fm * dt) ** 2
    name = OUTPUT_ALIASES.get(output, output)
    # the servo's digital loop is defined below its controller's Nyquist frequency; the hold's
    # sinc^2 has fallen to ~(dt rate / 2 pi)^-2 beyond it, and those aliases are left out
    nyquist = 0.5 * facility.servo.controller_rate if drive == "servo" else math.inf
    valid = (np.abs(fm) > 0) & (np.abs(fm) < nyquist * (1 - 1e-9))
    values = frequency_response(facility, np.abs(fm[valid]), drive=drive, output=name).of(name)
    hc = np.zeros(fm.shape, dtype=complex)
    hc[valid] = np.where(fm[valid] < 0, np.conj(values), values)
    return np.sum(hc * hold, axis=1)
