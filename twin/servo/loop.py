"""The servo drive's digital closed loop, linearised: the plant (`servo_plant`) sampled with the
controller's zero-order hold and valve delay (`sampled_plant`), the controller
(`twin.servo.controller.controller_command` with its pressure high-pass) around it
(`closed_loop`, a `DiscreteLinearModel`; `twin.servo.tuning.servo_closed_loop` with the
gains tuned when the servo gives none).

At tick ``k`` (``t_k = k T``, ``T = 1 / controller_rate``) the controller reads the plant's
state ``x_k``: stroke ``d`` (dQ4), rate ``v`` (Q4'), the table's absolute acceleration ``a``
(the ``table_acc_x`` output, no feedthrough: the command reaches Q'' only through the spool)
and the differential pressure ``p = p_A - p_B``. The backward-Euler high-pass
``y_k = alpha (y_(k-1) + p_k - p_(k-1))`` (`twin.servo.controller.highpass_step`) is carried by
one state, ``h_k = y_k - p_k``: ``y_k = alpha (h_(k-1) + p_k)``, ``h_k = alpha h_(k-1) + (alpha -
1) p_k``. The command ``u_k`` (`twin.servo.controller.controller_command`, then
`twin.servo.controller.flow_compensation`, a gain at null: `_compensation_gain`; unsaturated;
with an integral gain the error's sum ``I_k = I_(k-1) + T (d_r - d)_k`` is one more state)
reaches the spool ``tau = valve_delay = n T + e`` later (``0 <= e < T``) and is held to the next
one's arrival, so over ``[t_k, t_(k+1))`` the spool sees ``u_(k-n-1)`` for ``e`` and ``u_(k-n)``
after it:

    x_(k+1) = Phi x_k + Gamma_0 u_(k-n) + Gamma_1 u_(k-n-1),
    Phi = e^(A T),  Gamma_0 = int_0^(T-e) e^(A s) ds B,  Gamma_1 = e^(A (T-e)) int_0^e e^(A s) ds B

(the split of the zero-order hold's integral; ``Gamma_1 = 0`` when e = 0), the past commands
``u_(k-1) .. u_(k-L)`` (``L = n``, or ``n + 1`` when e > 0) kept as delay states. The closed loop's
state is ``(x_k, h_(k-1), u_(k-1), .., u_(k-L)[, I_(k-1)])``, its input the reference generator's
``r_k = (d_r [m], v_r [m/s], a_r [m/s^2], j_r [m/s^3])`` at the tick
(`twin.servo.reference.reference_at`), its outputs the plant's at the tick and the command
``valve_command`` [-].

The plant's mechanical rows are `twin.dynamics.linear`'s (`mechanical_linearization` without
the oil column).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..channels import channels as channel_registry
from ..coordinates import free_coordinates
from ..dynamics import SLIDE_INDEX
from ..dynamics.equilibrium import static_equilibrium
from ..dynamics.linear import (LinearModel, LinearSystem, _mechanical_rows, _outputs, acceleration_jacobian,
                               moving_states, state_names, transfer_matrix)
from .controller import flow_compensation, highpass_alpha
from .drive import servo_start
from .hydraulics import ServoState, friction_slope, orifice

__all__ = ["DiscreteLinearModel", "REFERENCE_INPUTS", "SERVO_OUTPUTS", "closed_loop", "reference_vector",
           "sampled_plant", "servo_plant"]

# The servo plant's outputs beside the mechanical ones (`servo_plant`; their units the channels').
SERVO_OUTPUTS = ("valve_opening", "pressure_a", "pressure_b", "actuator_force", "flow_a", "flow_b")
_CHAMBER_PRESSURE_UNITS = ("Pa", "Pa")  # the servo state's p_a, p_b (the spool's depend on the valve)


def servo_plant(facility, servo=None, *, stroke_rate_rms: float = 0.0) -> LinearModel:
    """The servo drive's continuous plant about the start of a run (`twin.servo.drive.servo_start`:
    static equilibrium at rest, spool closed, chambers at mid-pressure +- half the holding
    difference), input the held valve command ``u`` [-] (``drive = "valve"``).

    State: the mechanical one (`twin.linearize`'s, without the oil column k4, d4: the chambers are
    the servo's) followed by `twin.kernels.state.ServoState` (spool x, x' [`twin.Servo.command_unit`,
    per s], p_A, p_B [Pa]; a first-order valve's x' left out, as it stays 0), every one the
    deviation from the start (on a rigid foundation without the held Q1..Q3,
    `twin.dynamics.linear`). Outputs: `twin.linearize`'s, then the spool opening, both
    pressures, the piston's force on the table (``actuator_force`` [N]) and the valve's flows
    into the chambers (``flow_a``, ``flow_b`` [m^3/s]), as `twin.Result.channels`.

    The linearised actuator (`twin.servo.hydraulics.servo_rates`):

    - spool ``x'' = w_v^2 (u - x) - 2 zeta_v w_v x'``, or a first-order valve's ``x' = (u - x) / tau_v``;
    - a linear valve's flow gains ``+-K_q`` (flow_gain); the orifice law's
      flow gain of each chamber at x = 0: the critically centred valve's two lands meet there
      with one-sided gains ``K_v phi(P_s - p_A)`` (x > 0) and ``K_v phi(p_A - P_r)`` (x < 0),
      equal only at symmetric pressures; the model takes their mean, the gain a zero-mean
      opening sees (the first harmonic of a small oscillation about null, and what a central
      difference gives); at the holding pressures they differ by ~ holding / (P_s - P_r);
    - pressure-flow coefficient: the lands pass Q = K_v x phi(dp), so dQ/dp = 0 at x = 0
      (phi's laminar transition p_t only shapes phi itself); leakage ``C_l``; the relief and
      anti-cavitation valves are shut (start pressures strictly between P_r and P_s, else a
      ValueError);
    - chambers ``p_A' = beta / V_A (Q_A - A Q4' - C_l (p_A - p_B))``, ``V_A = V_0 + A Q4``,
      with the volume's derivative (the holding difference leaks: ``dp_A'/dQ4 = beta A C_l
      (p_A - p_B) / V_A^2``), B mirrored;
    - piston force ``A (p_A - p_B) - c_eq Q4'``, ``c_eq`` = `twin.servo.hydraulics.friction_slope`: the
      seals' tanh at rest (``c_v + F_c / v_f``), or its statistical linearisation at a stroke
      rate of standard deviation ``stroke_rate_rms`` [m/s].

    ``servo``: a `twin.Servo` (default the facility's).
    """
    servo = facility.servo if servo is None else servo
    if servo is None:
        raise ValueError(f"linearize: drive = 'servo': {facility.name} has no [servo] section")
    nv = facility.model.nv
    q, qd = static_equilibrium(facility), np.zeros(nv)
    start = servo_start(facility, servo, q)[1]
    pa, pb = start.pressure_a, start.pressure_b
    n = servo.numbers()
    Ps, Pr, area, Kv, Cl, pt2 = (n.supply_pressure, n.return_pressure, n.piston_area, n.valve_coefficient,
                                 n.leakage, n.transition_pressure2)
    for name, p in (("p_A", pa), ("p_B", pb)):
        if not Pr < p < Ps:
            raise ValueError(f"linearize: drive = 'servo': the start's {name} = {p:.6g} Pa lies outside the "
                             f"return and supply pressures ({Pr:g}, {Ps:g}) Pa (the holding force exceeds the stall force)")
    jac = acceleration_jacobian(facility, q, qd, area * (pa - pb), oil_column=False)
    n_servo = len(ServoState._fields)
    A = _mechanical_rows(facility, jac, q, qd, n_servo)
    size = A.shape[0]  # the kernels' state (`twin.kernels.state.StateLayout`): the servo's states last
    x, xd, ia, ib = ServoState(*range(size - n_servo, size))
    force = np.zeros(size)  # d(piston force)/d(state)
    force[nv + SLIDE_INDEX] = -friction_slope(servo, stroke_rate_rms)
    force[ia], force[ib] = area, -area
    A[nv:2 * nv] += np.outer(jac.d_dforce, force)
    wv, zv, tv = n.valve_omega, n.valve_damping, n.valve_time_constant
    B = np.zeros((size, 1))
    if servo.valve_order == 1:
        A[x, x], B[x, 0] = -1.0 / tv, 1.0 / tv
    else:
        A[x, xd] = 1.0
        A[xd, x], A[xd, xd] = -wv * wv, -2.0 * zv * wv
        B[xd, 0] = wv * wv
    stroke, leak = float(q[SLIDE_INDEX]), Cl * (pa - pb)
    if servo.flow_gain is not None:
        gain_a, gain_b = n.flow_gain, -n.flow_gain
    else:
        gain_a = 0.5 * Kv * (orifice(Ps - pa, pt2) + orifice(pa - Pr, pt2))
        gain_b = -0.5 * Kv * (orifice(pb - Pr, pt2) + orifice(Ps - pb, pt2))
    for row, volume, side, gain in ((ia, n.mid_volume + area * stroke, 1.0, gain_a),
                                    (ib, n.mid_volume - area * stroke, -1.0, gain_b)):
        c = n.bulk_modulus / volume  # p' = c (Q + side (-A Q4' - leak)), d(1/V)/dQ4 = -side A / V^2
        A[row, SLIDE_INDEX] = c * area / volume * leak
        A[row, nv + SLIDE_INDEX] = -side * c * area
        A[row, x] = c * gain
        A[row, ia], A[row, ib] = -side * c * Cl, side * c * Cl
    names, units, C, D = _outputs(facility, q, qd, jac.qdd, A, np.zeros((nv, 1)))
    unit = np.eye(size)
    servo_rows = {"valve_opening": unit[x], "pressure_a": unit[ia], "pressure_b": unit[ib], "actuator_force": force,
                  "flow_a": gain_a * unit[x], "flow_b": gain_b * unit[x]}
    C = np.vstack([C, *(servo_rows[name] for name in SERVO_OUTPUTS)])
    x_names, x_units = state_names(facility)
    state_list = (*x_names, *ServoState._fields)
    spool_units = (servo.command_unit, f"{servo.command_unit}/s" if servo.command_unit != "1" else "1/s")
    unit_list = (*x_units, *spool_units, *_CHAMBER_PRESSURE_UNITS)
    keep = [i for i in moving_states(facility, size) if not (servo.valve_order == 1 and i == xd)]
    free = free_coordinates(facility)
    known = channel_registry(facility, servo=True)
    return LinearModel(A=A[np.ix_(keep, keep)], B=B[keep], C=C[:, keep],
                       D=np.vstack([D, np.zeros((len(SERVO_OUTPUTS), 1))]), drive="valve",
                       input_names=("u",), output_names=(*names, *SERVO_OUTPUTS),
                       output_units=(*units, *(servo.command_unit if name == "valve_opening" else known[name].unit
                                               for name in SERVO_OUTPUTS)),
                       operating_point=np.concatenate([q[free], qd[free]]),
                       mass_matrix=jac.mass_matrix[np.ix_(free, free)], state_names=tuple(state_list[i] for i in keep),
                       state_units=tuple(unit_list[i] for i in keep), servo_start=start)


# The closed loop's inputs: the reference generator's signals and their units.
REFERENCE_INPUTS = (("d_r", "m"), ("v_r", "m/s"), ("a_r", "m/s^2"), ("j_r", "m/s^3"))


@dataclass(frozen=True)
class DiscreteLinearModel(LinearSystem):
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

    def transfer(self, frequency, outputs) -> np.ndarray:
        """``C (z I - A)^-1 B + D`` at ``z = exp(i w dt)``, ``frequency`` (n_f,) [Hz]: (n_f x
        len(outputs) x 4) complex, output unit per reference input unit. Solved on the balanced
        realisation (`_state_scale`): unbalanced, the pressures' pascals beside the spool's
        unit opening cost up to 1e-6 of a small response (measured against 40 digits)."""
        rows = [self.output_index(n) for n in outputs]
        scale = _state_scale(self.A)
        A = self.A * scale[None, :] / scale[:, None]
        B, C, D = self.B / scale[:, None], self.C[rows] * scale[None, :], self.D[rows]
        return transfer_matrix(A, B, C, D, np.exp(2j * math.pi * np.asarray(frequency, dtype=float) * self.dt))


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

    from scipy.linalg import expm  # imported here: scipy.linalg costs 0.3 s at import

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
    from scipy.linalg import matrix_balance

    _, (scale, _) = matrix_balance(A, permute=False, separate=True)
    return scale


def _compensation_gain(servo, plant) -> float:
    """d u / d u_law of `twin.servo.controller.flow_compensation` at null under the start's holding
    difference: its two branches' mean (as the lands' gains in `servo_plant`), 1 + O((dp /
    span)^2); 1 with the compensation off."""
    if not servo.flow_compensation:
        return 1.0
    span = servo.pressure_span
    holding = plant.servo_start.pressure_a - plant.servo_start.pressure_b
    return 0.5 * (flow_compensation(1.0, holding, span) - flow_compensation(-1.0, holding, span))


def closed_loop(facility, servo, *, stroke_rate_rms: float = 0.0) -> DiscreteLinearModel:
    """The linearised digital closed loop of ``facility``'s servo drive (module docstring):
    `servo_plant` sampled at the controller's rate with its valve delay, the controller with the
    gains of ``servo`` (a `twin.Servo` with gains; `twin.servo.tuning.servo_closed_loop` tunes
    one without); the seals' friction linearised at ``stroke_rate_rms`` [m/s] (`servo_plant`)."""
    if servo.gains is None:
        raise ValueError("closed_loop: the servo has no gains; twin.servo.servo_closed_loop tunes it "
                         "(twin.default_tuning)")
    plant = servo_plant(facility, servo, stroke_rate_rms=stroke_rate_rms)
    dt = 1.0 / servo.controller_rate
    phi, gamma0, gamma1, n_whole = sampled_plant(plant, dt, servo.valve_delay)
    n_delay = n_whole + (1 if np.any(gamma1) else 0)
    nx = plant.A.shape[0]
    Kd, Kv, Ka, Kvf, Kaf, Kjf, Kdp, Ki = servo.gains.as_tuple()
    alpha = highpass_alpha(servo)
    gain = _compensation_gain(servo, plant)
    stroke, rate = (np.eye(nx)[plant.state_names.index(name)] for name in ("Q4", "Q4_dot"))
    acceleration = plant.C[plant.output_index("table_acc_x")]
    pressure = plant.C[plant.output_index("pressure_a")] - plant.C[plant.output_index("pressure_b")]
    n_integral = 1 if Ki else 0
    n = nx + 1 + n_delay + n_integral
    h = nx  # the high-pass's state; the past commands u_(k-1) .. follow it, then I_(k-1)
    # u_k = F X_k + K r_k, with I_k = I_(k-1) + T (d_r - d_k)
    F = np.zeros(n)
    F[:nx] = -gain * ((Kd + Ki * dt) * stroke + Kv * rate + Ka * acceleration + Kdp * alpha * pressure)
    F[h] = -gain * Kdp * alpha
    K = gain * np.array([Kd + Ki * dt, Kv + Kvf, Ka + Kaf, Kjf])
    # X_(k+1) = A_o X_k + B_o u_k + E r_k
    A_open = np.zeros((n, n))
    B_open = np.zeros(n)
    E = np.zeros((n, len(REFERENCE_INPUTS)))
    if n_integral:
        F[n - 1] = gain * Ki
        A_open[n - 1, :nx], A_open[n - 1, n - 1], E[n - 1, 0] = -dt * stroke, 1.0, dt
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
        A_open[nx + 2:nx + 1 + n_delay, nx + 1:nx + n_delay] = np.eye(n_delay - 1)
    C = np.zeros((plant.C.shape[0] + 1, n))
    C[:-1, :nx] = plant.C
    C[-1] = F
    D = np.zeros((C.shape[0], len(REFERENCE_INPUTS)))
    D[-1] = K
    lags = tuple(f"valve_command_{j}" for j in range(1, n_delay + 1))
    return DiscreteLinearModel(
        A=A_open + np.outer(B_open, F), B=np.outer(B_open, K) + E, C=C, D=D, dt=dt,
        input_names=tuple(name for name, _ in REFERENCE_INPUTS), input_units=tuple(u for _, u in REFERENCE_INPUTS),
        output_names=(*plant.output_names, "valve_command"),
        output_units=(*plant.output_units, servo.command_unit),
        state_names=(*plant.state_names, "pressure_highpass", *lags, *("displacement_integral",) * n_integral),
        state_units=(*plant.state_units, "Pa", *(servo.command_unit,) * n_delay, *("m s",) * n_integral), plant=plant)
