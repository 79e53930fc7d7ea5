"""The Python reference kernel: the right-hand side in Python over Pinocchio, integrated by
SciPy's compiled Dormand-Prince 5(4) (``scipy.integrate.ode('dopri5')``).

The readable reference the compiled kernel is tested against: the same state
(`twin.kernels.state`), the same physics term for term, the same integrator coefficients and
step-size control.
"""
from __future__ import annotations

from collections import deque

import math

import numpy as np
import pinocchio as pin

from ..dynamics import ROTATION_INDEX, SLIDE_INDEX, Dynamics, pinocchio_configuration, pinocchio_velocity
from ..servo.controller import controller_command, event_grid, flow_compensation, highpass_step, table_acceleration_x
from ..servo.hydraulics import servo_rates
from ..servo.reference import reference_at
from .state import DOPRI5_WEIGHTS, ENERGY_CHANNELS, HYDRAULIC_CHANNELS, KernelRun, StateLayout

__all__ = ["MAX_STEPS_PER_SAMPLE", "PythonKernel", "integrate_on_grid"]

# Steps allowed within one sample interval before the run is declared failed (scipy: nsteps).
MAX_STEPS_PER_SAMPLE = 100_000
# The hydraulic powers of the open-loop drives, which have no servo.
_NO_HYDRAULICS = (0.0,) * len(HYDRAULIC_CHANNELS)


class PythonKernel:
    """One facility, drive and equilibrium (work data, mutable: one kernel per run and thread).

    Parameters
    ----------
    facility : Facility
    drive : Drive or ServoDrive
        The command [N] at the record's samples and after its end; or the closed loop
        (`twin.servo`): the servo's states follow the joint elements', the controller runs at
        its ticks and the valve command is held between them.
    q_eq : (nv,)
        Static equilibrium Q [m, rad]: the state's position block is the deviation from it.
    """

    name = "python"

    def __init__(self, facility, drive, q_eq):
        self.servo = drive.kind == "servo"
        self.dynamics = Dynamics(facility, oil_column=not self.servo)
        self.elements = facility.resolved_elements
        self.layout = StateLayout.of(facility, drive.kind)
        self.q_eq = [float(v) for v in q_eq]
        self.drive = drive
        self._nv = self.layout.nv
        self._internal, self._servo = self.layout.internal, self.layout.servo  # slices of z, once
        self._has_elements = bool(self.elements)
        self.evaluations = 0
        self.stats = {}
        self._powers = deque(maxlen=6)  # the powers of the last evaluations: one step's stages 2..7
        self.held = 0.0  # the servo's valve command after hold and saturation [-]
        if self.servo:
            self._numbers = drive.servo.numbers()
            self._stroke_zero = drive.start(facility, q_eq)[0]
            self._rate = self._servo_rate

    def command_at(self, t: float) -> float:
        """F_cmd(t) [N] (`Drive.command_at`); the servo's held valve command [-]."""
        return self.held if self.servo else self.drive.command_at(t)

    def set_valve_command(self, command: float):
        """The servo's held valve command [-] for `rhs` and `powers`."""
        self.held = float(command)

    def _rate(self, t, z) -> list:
        """z' at (t [s], z) on plain floats (the hot path); the energy powers [W] of
        `ENERGY_CHANNELS` are kept for the step callback."""
        self.evaluations += 1
        nv = self._nv
        q = [a + b for a, b in zip(self.q_eq, z)]  # q_eq has nv values
        qd = z[nv:2 * nv]
        return self._mechanics(q, qd, z, self.drive.command_at(t), _NO_HYDRAULICS)

    def _servo_rate(self, t, z) -> list:
        """`_rate` with the servo: the piston's force from the chambers, the spool and pressure rates."""
        self.evaluations += 1
        nv = self._nv
        q = [a + b for a, b in zip(self.q_eq, z)]
        qd = z[nv:2 * nv]
        force, dx, dxd, dpa, dpb, hydraulic, _ = servo_rates(self._numbers, q[SLIDE_INDEX], qd[SLIDE_INDEX],
                                                          *z[self._servo], self.held)
        self._last_rate = self._mechanics(q, qd, z, force, hydraulic) + [dx, dxd, dpa, dpb]
        return self._last_rate

    def _mechanics(self, q, qd, z, force, hydraulic) -> list:
        """[qd, qdd, the elements' internal rates] under the actuator's ``force`` [N]; the energy
        powers kept, the hydraulic ones ``hydraulic``."""
        if self._has_elements:
            external, internal_rates, joint_power, hysteresis = self.elements.forces(q, qd, z[self._internal])
        else:
            external, internal_rates, joint_power, hysteresis = None, [], 0.0, 0.0
        dynamics = self.dynamics
        qdd = dynamics.accelerations(q, qd, force, external)
        self._powers.append((dynamics.last_slide_force * qd[SLIDE_INDEX], dynamics.last_soil_power, joint_power,
                             hysteresis, *hydraulic))
        return qd + qdd + internal_rates

    def rhs(self, t: float, z) -> np.ndarray:
        """z' at (t [s], z (size,)): one evaluation, for checks."""
        return np.array(self._rate(float(t), [float(v) for v in z]))

    def powers(self, t: float, z) -> np.ndarray:
        """The energy powers [W] (`ENERGY_CHANNELS`) at (t [s], z (size,)), for checks."""
        self.rhs(t, z)
        return np.array(self._powers[-1])

    def run(self, t_out, z0, rtol: float, atol, *, progress: bool = False):
        """Integrate from ``z0`` (size,) at ``t_out[0]`` through ``t_out`` (n_times,) [s]
        (``progress``: a progress bar).

        Returns a `KernelRun`. SciPy's dopri5 takes one
        scalar atol: the state is integrated divided component-wise by ``atol / min(atol)``,
        which gives the same error test as a vector atol. Its step callback adds each accepted
        step's powers with the fifth-order weights: the last six evaluations before it are
        that step's stages 2..7, stage 1 is the previous step's stage 7. With the servo the
        integration lands on `twin.servo.event_grid` (samples, ticks, delayed commands) and
        the controller acts at each tick (`_controller`).
        """
        units = np.asarray(atol, dtype=float) / np.min(atol)
        unit_list = units.tolist()
        rate = self._rate

        def scaled(t, y):
            return [r / u for r, u in zip(rate(t, [v * u for v, u in zip(y.tolist(), unit_list)]), unit_list)]

        b1, _, b3, b4, b5, b6 = DOPRI5_WEIGHTS
        energy = [0.0] * len(ENERGY_CHANNELS)
        step = {"t": float(t_out[0]), "accepted": 0}
        if self.servo:
            grid, output, tick, apply = event_grid(t_out, self.drive.servo.controller_rate, self.drive.servo.valve_delay)
            control = self._controller(grid, tick, apply, z0)
        else:
            grid, output, control = np.asarray(t_out, dtype=float), np.arange(t_out.size), None
        self.evaluations = 0
        self._rate(float(t_out[0]), np.asarray(z0, dtype=float).tolist())
        step["p1"] = self._powers[-1]  # the powers do not depend on the valve command the controller sets
        if control is not None:
            control(0, np.asarray(z0, dtype=float).tolist())

        def accepted(t, y):
            if t > step["t"]:
                step["accepted"] += 1
                _, p3, p4, p5, p6, p7 = self._powers
                h = t - step["t"]
                for c, (e1, e3, e4, e5, e6) in enumerate(zip(step["p1"], p3, p4, p5, p6)):
                    energy[c] += h * (b1 * e1 + b3 * e3 + b4 * e4 + b5 * e5 + b6 * e6)
                step["t"], step["p1"] = t, p7

        energies = np.zeros((t_out.size, len(ENERGY_CHANNELS)))
        commands = np.zeros(t_out.size)
        commands[0] = self.command_at(float(t_out[0])) if control is None else self._u

        half_stroke = self.drive.servo.half_stroke if self.servo else math.inf

        def sample(i, y):
            if control is not None and i > 0:
                control(i, (y * units).tolist())
            stroke = self.q_eq[SLIDE_INDEX] + y[SLIDE_INDEX] * unit_list[SLIDE_INDEX]
            if not abs(stroke) < half_stroke:
                raise RuntimeError(f"the piston reached its end cap at t = {grid[i]:.6f} s (stroke {stroke:.6f} m, "
                                   f"half-stroke {half_stroke:.6f} m)")
            if output[i] > 0:
                energies[output[i]] = energy
                commands[output[i]] = self.command_at(float(grid[i])) if control is None else self._u

        first_step = self.drive.controller_numbers().period if self.servo else 0.0
        states = integrate_on_grid(scaled, np.asarray(z0, dtype=float) / units, grid, rtol=rtol,
                                   atol=float(np.min(atol)), progress=progress, step_callback=accepted,
                                   sample_callback=sample, first_step=first_step) * units
        states = states[output >= 0]
        # SciPy's dopri5 evaluates f at each interval's start, then once for its first step's size
        # (unless first_step gives it: the servo's), then six times a step; the compiled kernel
        # reuses the last stage at a start (first same as last) unless the servo's valve command
        # changed there: count as it does, so that the same steps give the same statistics
        intervals = grid.size - 1
        scipy_evaluations = self.evaluations - 1  # the start's evaluation above is scipy's first one again
        attempts = (scipy_evaluations - (1 if first_step else 2) * intervals) // 6
        restarts = int(np.count_nonzero(apply[1:-1] >= 0)) if self.servo else 0
        counted = scipy_evaluations - (intervals - 1) + restarts
        nv = self.layout.nv
        qdd = np.array([self._rate(t, z)[nv:2 * nv] for t, z in zip(t_out.tolist(), states.tolist())])
        self.evaluations = counted
        self.stats = {"rhs_evaluations": counted, "steps": attempts, "rejected_steps": attempts - step["accepted"]}
        model, data = self.dynamics.model, self.dynamics.data
        mechanical = np.empty((t_out.size, 2))
        for i, (q, qd) in enumerate(zip(states[:, :nv] + self.q_eq, states[:, nv:2 * nv])):
            # kinematics once for both energies, as the compiled kernel does
            pin.forwardKinematics(model, data, pinocchio_configuration(q), pinocchio_velocity(q, qd))
            mechanical[i] = pin.computeKineticEnergy(model, data), pin.computePotentialEnergy(model, data)
        return KernelRun(states, qdd, commands, energies, mechanical,
                         np.array(self._peaks) if self.servo else None)

    def _controller(self, grid, tick, apply, z0):
        """The digital controller over ``grid``: ``control(g, z)`` at grid point ``g`` with the
        state ``z`` there runs tick ``tick[g]`` (reads the sensors, steps the pressure
        high-pass and the displacement error's integral, computes u) and hands the spool the
        command of tick ``apply[g]`` (held, saturated at +-`twin.Servo.command_limit`)."""
        drive = self.drive
        numbers = drive.controller_numbers()
        gains, alpha, span = numbers.gains, numbers.highpass_alpha, numbers.compensation_span
        period, limit = numbers.period, numbers.command_limit
        reference = reference_at(drive.reference, grid[tick >= 0]).tolist()
        commands = [0.0] * len(reference)
        nv = self._nv
        pa, pb = self.layout.servo_index("pressure_a"), self.layout.servo_index("pressure_b")
        px, py = drive.table_point
        stroke_zero = self._stroke_zero
        memory = {"filtered": 0.0, "previous": z0[pa] - z0[pb], "integral": 0.0}
        middle = drive.servo.mid_pressure
        self._peaks = [0.0, 0.0]
        self._u = 0.0

        def control(g, z):
            k = int(tick[g])
            if k >= 0:
                # the sensors read Q'' at (t_g, z): the last evaluation was there (at the start, the
                # run's first; after an interval, its last accepted step's final stage, as the
                # compiled kernel's first-same-as-last stage), and Q'' does not depend on the command
                qdd = self._last_rate[nv:2 * nv]
                th, w = self.q_eq[ROTATION_INDEX] + z[ROTATION_INDEX], z[nv + ROTATION_INDEX]
                stroke, stroke_rate = self.q_eq[SLIDE_INDEX] + z[SLIDE_INDEX], z[nv + SLIDE_INDEX]
                a = table_acceleration_x(math.cos(th), math.sin(th), px + stroke, py, qdd[0], w, qdd[ROTATION_INDEX],
                                         stroke_rate, qdd[SLIDE_INDEX])
                dp = z[pa] - z[pb]
                memory["filtered"] = highpass_step(alpha, memory["filtered"], dp, memory["previous"])
                memory["previous"] = dp
                d_r, v_r, a_r, j_r = reference[k]
                memory["integral"] += period * (d_r - (stroke - stroke_zero))
                u = controller_command(gains, d_r, v_r, a_r, j_r, stroke - stroke_zero, stroke_rate, a,
                                       memory["filtered"], memory["integral"])
                commands[k] = self._u = flow_compensation(u, dp, span)
                self._peaks[0] = max(self._peaks[0], abs(self._u))
                self._peaks[1] = max(self._peaks[1], abs(z[pa] - middle), abs(z[pb] - middle))
            j = int(apply[g])
            if j >= 0:
                self.held = min(limit, max(-limit, commands[j]))

        return control


def integrate_on_grid(rhs, y0, t_out, *, rtol, atol, method="dopri5", progress=False,
                      step_callback=None, sample_callback=None, first_step=0.0) -> np.ndarray:
    """Integrate ``y' = rhs(t, y)`` with SciPy's ``ode(method)`` stepped from one grid time
    ``t_out`` [s] to the next (no step straddles a kink of an input piecewise linear on the
    grid); the states (n_times x n_state). A failed step is a RuntimeError saying where.
    ``step_callback(t, y)`` is called after each accepted step (and at each interval's start),
    ``sample_callback(i, y)`` at each grid time ``t_out[i]`` with the state there (y is the
    integrated one, from i = 0). ``first_step`` [s]: every interval's first step (0: the
    integrator's own guess)."""
    from scipy.integrate import ode  # imported here: scipy.integrate costs 0.5 s at import

    solver = ode(rhs).set_integrator(method, rtol=rtol, atol=atol, nsteps=MAX_STEPS_PER_SAMPLE, first_step=first_step)
    if step_callback is not None:
        solver.set_solout(step_callback)
    solver.set_initial_value(y0, t_out[0])
    states = np.empty((t_out.size, np.size(y0)))
    states[0] = y0
    if sample_callback is not None:
        sample_callback(0, states[0])
    bar = _progress_bar(t_out.size, progress)
    chunk = max(1, t_out.size // 200)
    for i in range(1, t_out.size):
        states[i] = solver.integrate(t_out[i])
        if not solver.successful():
            raise RuntimeError(f"integration failed at t = {solver.t:.6g} s ({method} status "
                               f"{solver.get_return_code()})")
        if sample_callback is not None:
            sample_callback(i, states[i])
        if bar is not None and i % chunk == 0:
            bar.update(chunk)
    if bar is not None:
        bar.close()
    return states


def _progress_bar(total, enabled):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total - 1, unit="sample", desc="simulate", leave=False)
