"""The servo drive's digital closed loop, linearised: the plant (`twin.analysis.linearize.servo_plant`)
sampled with the controller's zero-order hold and valve delay, the controller
(`twin.servo.controller_command` with its pressure high-pass) around it.

At tick ``k`` (``t_k = k T``, ``T = 1 / controller_rate``) the controller reads the plant's
state ``x_k``: stroke ``d`` (dQ4), rate ``v`` (Q4'), the table's absolute acceleration ``a``
(the ``table_acc_x`` output, no feedthrough: the command reaches Q'' only through the spool)
and the differential pressure ``p = p_A - p_B``. The backward-Euler high-pass
``y_k = alpha (y_(k-1) + p_k - p_(k-1))`` (`twin.servo.highpass_step`) is carried by one state,
``h_k = y_k - p_k``: ``y_k = alpha (h_(k-1) + p_k)``, ``h_k = alpha h_(k-1) + (alpha - 1) p_k``.
The command ``u_k`` (`twin.servo.controller_command`, then `twin.servo.flow_compensation`, a
gain at null: `_compensation_gain`; unsaturated) reaches the spool
``tau = valve_delay = n T + e`` later (``0 <= e < T``) and is held to the next one's arrival,
so over ``[t_k, t_(k+1))`` the spool sees ``u_(k-n-1)`` for ``e`` and ``u_(k-n)`` after it:

    x_(k+1) = Phi x_k + Gamma_0 u_(k-n) + Gamma_1 u_(k-n-1),
    Phi = e^(A T),  Gamma_0 = int_0^(T-e) e^(A s) ds B,  Gamma_1 = e^(A (T-e)) int_0^e e^(A s) ds B

(the split of the zero-order hold's integral; ``Gamma_1 = 0`` when e = 0), the past commands
``u_(k-1) .. u_(k-L)`` (``L = n``, or ``n + 1`` when e > 0) kept as delay states. The closed loop's
state is ``(x_k, h_(k-1), u_(k-1), .., u_(k-L))``, its input the reference generator's
``r_k = (d_r [m], v_r [m/s], a_r [m/s^2], j_r [m/s^3])`` at the tick (`twin.servo.reference_at`),
its outputs the plant's at the tick and the command ``valve_command`` [-].
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, matrix_balance

from ..dynamics import SLIDE_INDEX
from ..servo import flow_compensation, highpass_alpha
from .linearize import LinearModel, servo_plant

__all__ = ["DiscreteLinearModel", "REFERENCE_INPUTS", "reference_vector", "sampled_plant", "servo_closed_loop"]

# The closed loop's inputs: the reference generator's signals and their units.
REFERENCE_INPUTS = (("d_r", "m"), ("v_r", "m/s"), ("a_r", "m/s^2"), ("j_r", "m/s^3"))


@dataclass(frozen=True)
class DiscreteLinearModel:
    """``x_(k+1) = A x_k + B r_k``, ``y_k = C x_k + D r_k`` at the ticks ``t_k = k dt`` [s].

    Inputs `REFERENCE_INPUTS`; states, inputs and outputs named (``state_names`` with
    ``state_units``, ``output_names`` with ``output_units``), the plant's outputs as
    `LinearModel`'s (deviations from the start of a run) and ``valve_command`` [-]. ``plant``:
    the continuous `LinearModel` that was sampled (its ``mass_matrix``, ``operating_point``).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float
    input_names: tuple
    input_units: tuple
    output_names: tuple
    output_units: tuple
    state_names: tuple
    state_units: tuple
    plant: LinearModel
    drive: str = "servo"

    @property
    def nv(self) -> int:
        """Number of coordinates Q."""
        return self.plant.nv

    @property
    def mass_matrix(self) -> np.ndarray:
        return self.plant.mass_matrix

    @property
    def coordinate_names(self) -> tuple:
        return self.plant.coordinate_names

    def output_index(self, name: str) -> int:
        """Row of output ``name`` in C and D; a clear error for an unknown one."""
        try:
            return self.output_names.index(name)
        except ValueError:
            raise ValueError(f"output {name!r}: not an output of this model; expected one of "
                             f"{list(self.output_names)}") from None

    def transfer(self, frequency, outputs) -> np.ndarray:
        """``C (z I - A)^-1 B + D`` at ``z = exp(i w dt)``, ``frequency`` (n_f,) [Hz]: (n_f x
        len(outputs) x 4) complex, output unit per reference input unit. Solved on the balanced
        realisation (`_state_scale`): unbalanced, the pressures' pascals beside the spool's
        unit opening cost up to 1e-6 of a small response (measured against 40 digits)."""
        rows = [self.output_index(n) for n in outputs]
        scale = _state_scale(self.A)
        A = self.A * scale[None, :] / scale[:, None]
        B, C, D = self.B / scale[:, None], self.C[rows] * scale[None, :], self.D[rows]
        n = A.shape[0]
        out = np.empty((len(frequency), len(rows), B.shape[1]), dtype=complex)
        for i, f in enumerate(frequency):
            z = np.exp(2j * math.pi * f * self.dt)
            out[i] = C @ np.linalg.solve(z * np.eye(n) - A, B) + D
        return out


def reference_vector(frequency) -> np.ndarray:
    """``(d_r, v_r, a_r, j_r)`` per unit of a sinusoidal reference acceleration ``e^(i w t)``
    at ``frequency`` (n_f,) [Hz] > 0: ``(1 / (i w)^2, 1 / (i w), 1, i w)`` (n_f x 4)."""
    s = 2j * math.pi * np.asarray(frequency, dtype=float)
    return np.column_stack([1 / (s * s), 1 / s, np.ones_like(s), s])


def sampled_plant(plant: LinearModel, dt: float, delay: float = 0.0):
    """``(Phi, Gamma_0, Gamma_1, n)`` of ``plant`` (input: the held command) sampled every ``dt``
    [s] with the command arriving ``delay = n dt + e`` [s] after its tick (module docstring):
    each from the exponential of the augmented matrix ``[[A, B], [0, 0]]``; the states are
    scaled to a common size first (a diagonal similarity: pressures in Pa beside a spool of
    order 1) and back after."""
    n_whole = int(math.floor(delay / dt + 1e-9))
    fraction = max(delay - n_whole * dt, 0.0)
    if fraction <= 1e-9 * dt:
        fraction = 0.0
    n, m = plant.B.shape
    scale = _state_scale(plant.A)
    A = plant.A * scale[None, :] / scale[:, None]
    B = plant.B / scale[:, None]

    def hold(span):
        block = np.zeros((n + m, n + m))
        block[:n, :n], block[:n, n:] = A * span, B * span
        e = expm(block)
        return e[:n, :n], e[:n, n:]

    late, gamma_late = hold(dt - fraction)  # e^(A (T-e)), int_0^(T-e) e^(A s) ds B
    phi = late @ hold(fraction)[0] if fraction else late
    gamma_early = late @ hold(fraction)[1] if fraction else np.zeros((n, m))
    back = np.diag(scale)
    inverse = np.diag(1.0 / scale)
    return back @ phi @ inverse, back @ gamma_late, back @ gamma_early, n_whole


def _state_scale(A) -> np.ndarray:
    """Per-state scale factors balancing ``A``'s rows and columns (scipy's ``matrix_balance``,
    permutation off): powers of two, so the similarity is exact in floating point."""
    _, (scale, _) = matrix_balance(A, permute=False, separate=True)
    return scale


def _compensation_gain(servo, plant) -> float:
    """d u / d u_law of `twin.servo.flow_compensation` at null under the start's holding
    difference: its two branches' mean (as the lands' gains in `servo_plant`), 1 + O((dp /
    span)^2); 1 with the compensation off."""
    if not servo.flow_compensation:
        return 1.0
    span = servo.supply_pressure - servo.return_pressure
    holding = plant.servo_start[2] - plant.servo_start[3]
    return 0.5 * (flow_compensation(1.0, holding, span) - flow_compensation(-1.0, holding, span))


def servo_closed_loop(facility, servo=None, *, stroke_rate_rms: float = 0.0) -> DiscreteLinearModel:
    """The linearised digital closed loop of ``facility``'s servo drive (module docstring):
    `servo_plant` sampled at the controller's rate with its valve delay, the controller with
    ``servo``'s gains (default the facility's `twin.Servo`, `twin.servo.default_tuning`'s when it
    gives none); the seals' friction linearised at ``stroke_rate_rms`` [m/s] (`servo_plant`)."""
    servo = facility.servo if servo is None else servo
    if servo is None:
        raise ValueError(f"linearize: drive = 'servo': {facility.name} has no [servo] section")
    servo = servo.tuned(facility)
    plant = servo_plant(facility, servo, stroke_rate_rms=stroke_rate_rms)
    dt = 1.0 / servo.controller_rate
    phi, gamma0, gamma1, n_whole = sampled_plant(plant, dt, servo.valve_delay)
    n_delay = n_whole + (1 if np.any(gamma1) else 0)
    nx, nv = plant.A.shape[0], plant.nv
    Kd, Kv, Ka, Kvf, Kaf, Kjf, Kdp = servo.gains.as_tuple()
    alpha = highpass_alpha(servo)
    gain = _compensation_gain(servo, plant)
    stroke, rate = np.eye(nx)[SLIDE_INDEX], np.eye(nx)[nv + SLIDE_INDEX]
    acceleration = plant.C[plant.output_index("table_acc_x")]
    pressure = plant.C[plant.output_index("pressure_a")] - plant.C[plant.output_index("pressure_b")]
    n = nx + 1 + n_delay
    h, delays = nx, slice(nx + 1, n)  # the high-pass's state, the past commands u_(k-1) ..
    # u_k = F X_k + K r_k
    F = np.zeros(n)
    F[:nx] = -gain * (Kd * stroke + Kv * rate + Ka * acceleration + Kdp * alpha * pressure)
    F[h] = -gain * Kdp * alpha
    K = gain * np.array([Kd, Kv + Kvf, Ka + Kaf, Kjf])
    # X_(k+1) = A_o X_k + B_o u_k
    A_open = np.zeros((n, n))
    B_open = np.zeros(n)
    A_open[:nx, :nx] = phi
    A_open[h, :nx] = (alpha - 1.0) * pressure
    A_open[h, h] = alpha
    for lag, gamma in ((n_whole, gamma0[:, 0]), (n_whole + 1, gamma1[:, 0])):
        if lag == 0:
            B_open[:nx] += gamma
        elif lag <= n_delay:
            A_open[:nx, nx + lag] += gamma
    if n_delay:
        B_open[nx + 1] = 1.0
        A_open[nx + 2:n, nx + 1:n - 1] = np.eye(n_delay - 1)
    C = np.zeros((plant.C.shape[0] + 1, n))
    C[:-1, :nx] = plant.C
    C[-1] = F
    D = np.zeros((C.shape[0], 4))
    D[-1] = K
    lags = tuple(f"valve_command_{j}" for j in range(1, n_delay + 1))
    return DiscreteLinearModel(
        A=A_open + np.outer(B_open, F), B=np.outer(B_open, K), C=C, D=D, dt=dt,
        input_names=tuple(name for name, _ in REFERENCE_INPUTS), input_units=tuple(u for _, u in REFERENCE_INPUTS),
        output_names=(*plant.output_names, "valve_command"), output_units=(*plant.output_units, "1"),
        state_names=(*plant.state_names, "pressure_highpass", *lags),
        state_units=(*plant.state_units, "Pa", *("1",) * n_delay), plant=plant)
