"""The twin advanced one communication step at a time, its input known only up to now: what an
FMU of it does (`twin.fmu.build_fmu`), usable without one.

The input at each communication point ``t_i = i h`` (h the fixed communication step) is

- ``reference_acceleration`` [m/s^2] (the stroke and servo drives): the table's reference
  motion. The drives follow an acceleration linear between samples and its exact integrals
  (`twin.records.integrate`: the record route's), and over [t_i, t_i + h] that needs the
  acceleration over the whole step. It is read in one of two ways, chosen by the first step
  for the whole run:

  * **with its slope** (a master that sets input derivatives, FMI's
    ``fmi2SetRealInputDerivatives``, the value u_i and the slope s_i at t_i): the acceleration
    over the step is the line u_i + s_i (t - t_i), no lag. A record whose samples fall on the
    communication points, its slopes those after each point, is followed exactly: the outputs
    at its samples are `twin.simulate`'s of the record, to the integrators' tolerance.
    Where u_i differs from the last step's line at t_i (a slope that was not the input's), the
    acceleration jumps there; its velocity and stroke stay continuous. A later step without a
    slope takes slope 0 (the value held over the step, FMI's reading of an input without
    derivatives).
  * **one step late** (no slope at the first step): causally the FMU has the input at t_i only,
    so the reference acceleration it follows at t_(i+1) is the input given at t_i, at t = 0 it
    is 0 (at rest), linear between; the reference velocity and stroke are its exact integrals
    from rest, step by step. Its outputs at t_i are thus those of `twin.simulate` of the input
    delayed by one step, `followed_record`, to round-off. A master that knows the reference
    ahead (a record played back) removes the lag by giving the input at t_(i+1) at t_i. A slope
    in a later step is refused (the run cannot change its reading).

- ``actuator_force`` [N] (the force drive): the command F_cmd, held over the step (zero-order
  hold: a digital controller's output, and FMI's reading of an input; no lag beyond the
  master's). The oil column acts in parallel, as in `twin.drive`'s force drive.

The compiled kernel steps the run (`twin.kernels.CompiledKernel.run_piece`): the same integrator
from one communication point to the next as `twin.simulate` from one record sample to the next;
the servo's controller keeps its memory and the commands on their way to the spool from step
to step, its ticks on the run's own grid from t = 0.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..channels import channels as channel_registry
from ..drive import DRIVES, make_drive, stroke_pieces
from ..dynamics import static_equilibrium
from ..kernels import CompiledKernel, KernelRun, StateLayout, load
from ..records import Record, ReferenceMotion, integrate
from ..servo.tuning import tuned_servo
from ..simulation import result_of_run

__all__ = ["INPUTS", "TwinStepper", "default_outputs", "followed_record"]

INPUTS = {"stroke": ("reference_acceleration", "m/s^2", "table's reference acceleration (linear over the step with "
                     "its derivative, else followed one step late)"),
          "servo": ("reference_acceleration", "m/s^2", "table's reference acceleration (linear over the step with "
                    "its derivative, else followed one step late)"),
          "force": ("actuator_force", "N", "actuator's command force F_cmd, + on the table, held over the step")}
"""drive -> (name, unit, description) of the FMU's input."""


def default_outputs(facility) -> list:
    """The channels an FMU of ``facility`` outputs unless told: Q1..Q4, the table's acceleration
    ``table_acc_x`` and every channel of the sensors."""
    registry = channel_registry(facility)
    return ["Q1", "Q2", "Q3", "Q4", "table_acc_x", *(n for n, c in registry.items() if c.source[0] == "sensor")]


def followed_record(acceleration, step_size: float, *, name: str = "followed") -> Record:
    """The record an FMU of the twin follows when its ``reference_acceleration`` is
    ``acceleration`` (n,) [m/s^2] at the communication points ``i step_size`` [s]: those values
    one step late, 0 at t = 0 ((n + 1,) samples); `twin.simulate` of it with ``baseline=None``
    gives the FMU's outputs at the communication points."""
    values = np.asarray(acceleration, dtype=float)
    return Record(step_size, np.concatenate([[0.0], values]), name=name)


class TwinStepper:
    """A run of ``facility`` under ``drive`` advanced step by step by `advance` (work data,
    mutable: one per run).

    Parameters
    ----------
    facility : Facility
        The facility as the run sees it (parameters applied).
    drive : "stroke", "servo" or "force"
    outputs : sequence of str
        Channel names (`twin.channels.channels` of the facility and drive) whose values
        `values` gives after each step.
    rtol : float
        The integrator's relative tolerance [-] (`twin.simulate`'s default); atol its default.
    """

    def __init__(self, facility, drive: str, outputs, *, rtol: float = 1e-6):
        if drive not in DRIVES:
            raise ValueError(f"drive = {drive!r}: expected one of {DRIVES}")
        module, reason = load()
        if module is None:
            raise RuntimeError(f"the FMU needs the compiled kernel: {reason}")
        registry = channel_registry(facility, servo=drive == "servo")
        unknown = [name for name in outputs if name not in registry]
        if unknown:
            raise ValueError(f"outputs: no channel {', '.join(map(repr, unknown))} in a {drive} run of {facility.name}; "
                             f"known: {', '.join(registry)}")
        self.facility, self.kind, self.rtol = facility, drive, float(rtol)
        self.outputs = list(outputs)
        self.q_eq = static_equilibrium(facility)
        self.layout = StateLayout.of(facility, drive)
        self.atol = self.rtol * self.layout.default_atol_scale()
        at_rest = ReferenceMotion(t=np.array([0.0, 1.0]), acc=np.zeros(2), vel=np.zeros(2), disp=np.zeros(2),
                                  name="at rest", baseline=None)
        the_drive = make_drive(facility, at_rest, drive)
        if drive == "servo":
            the_drive = replace(the_drive, servo=tuned_servo(facility, the_drive.servo))
        self.drive = the_drive
        self.kernel = CompiledKernel(facility, the_drive, self.q_eq)
        z = self.layout.initial_state()
        z[self.layout.internal] = facility.resolved_elements.settled(self.q_eq)
        if self.layout.n_servo:
            z[self.layout.servo] = the_drive.start(facility, self.q_eq)[1]
        self.z = z
        self.steps = 0
        self.step_size = None
        self.interpolating = None  # the run's reading of its input, set by the first step (`advance`)
        # the reference followed at the last three communication points: (i, acc, vel, disp) each
        self._points = [(0, 0.0, 0.0, 0.0)]
        qdd = self.kernel.rhs(0.0, z)[self.layout.velocity]
        start = KernelRun(z[None, :], qdd[None, :], np.zeros(1), None, None, np.zeros(2))
        self.values = self._values(start, np.zeros(1), self._window())

    @property
    def time(self) -> float:
        """The current communication point [s]."""
        return 0.0 if self.step_size is None else self.steps * self.step_size

    def advance(self, value: float, step_size: float, slope: float | None = None) -> dict:
        """One communication step of ``step_size`` [s] (the same every step) from the current
        point, with the input ``value`` there (`INPUTS`' unit) and, for ``reference_acceleration``,
        its ``slope`` [m/s^3] there if known (None: not given; the first step decides the run's
        reading, `twin.fmu.stepper`); the outputs' values at the step's end (name -> float, also
        `values`)."""
        value = float(value)
        name = INPUTS[self.kind][0]
        if not math.isfinite(value):
            raise ValueError(f"{name} = {value!r} at t = {self.time:g} s: must be finite")
        if slope is not None:
            slope = float(slope)
            if self.kind == "force":
                raise ValueError(f"{name}: the force drive holds its input over the step; it takes no derivative")
            if not math.isfinite(slope):
                raise ValueError(f"the derivative of {name} = {slope!r} at t = {self.time:g} s: must be finite")
        if self.step_size is None:
            if not (math.isfinite(step_size) and step_size > 0):
                raise ValueError(f"step_size = {step_size!r}: must be finite and > 0 [s]")
            self.step_size = float(step_size)
            self.interpolating = slope is not None
        elif abs(step_size - self.step_size) > 1e-9 * self.step_size:
            raise ValueError(f"step_size = {step_size!r} s at t = {self.time:g} s: the communication step must stay "
                             f"{self.step_size!r} s (the reference is sampled evenly)")
        elif slope is not None and not self.interpolating:
            raise ValueError(f"the derivative of {name} at t = {self.time:g} s: the run follows its input one step late "
                             "since its first step came without one (give derivatives from the first step on, or never)")
        h = self.step_size
        t0, t1 = self.steps * h, (self.steps + 1) * h
        if self.kind == "force":
            self._follow(value / self.facility.table_mass, value / self.facility.table_mass)
            run = self.kernel.run_piece(t0, t1, self.z, self.rtol, self.atol, command=(value, value))
        else:
            if self.interpolating:
                self._follow(value, value + (slope or 0.0) * h)
            else:
                self._follow(None, value)
            window = self._window()
            if self.kind == "stroke":
                k4, d4 = self.facility.oil_column_stiffness, self.facility.oil_column_damping
                command = k4 * window.disp[-2:] + d4 * window.vel[-2:]  # `make_drive`'s stroke command
                run = self.kernel.run_piece(t0, t1, self.z, self.rtol, self.atol, command=command,
                                            pieces=stroke_pieces(k4, d4, window)[-1:])
            else:
                run = self.kernel.run_piece(t0, t1, self.z, self.rtol, self.atol, reference=window,
                                            resume=self.steps > 0)
        self.z = run.states[-1].copy()
        self.steps += 1
        self.values = self._values(run, np.array([t0, t1]), self._window())
        return self.values

    def _follow(self, start, end):
        """The reference's next point: the acceleration linear over the step from ``start``
        [m/s^2] at the current point (None: the point's own, the last step's end) to ``end`` at
        the step's end, integrated exactly from the current point."""
        i, a0, v0, d0 = self._points[-1]
        if start is not None:
            a0 = start
            self._points[-1] = (i, a0, v0, d0)
        vel, disp = integrate(np.array([a0, end]), self.step_size)
        self._points = [*self._points, (i + 1, end, v0 + vel[1], d0 + (self.step_size * v0 + disp[1]))][-3:]

    def _window(self) -> ReferenceMotion:
        """The reference at the last three communication points (fewer at the start): the samples
        the servo's reference generator reads over a step, and the stroke drive's command."""
        i, acc, vel, disp = (np.array(column) for column in zip(*self._points))
        return ReferenceMotion(t=i * (self.step_size or 1.0), acc=acc, vel=vel, disp=disp, name="fmu input",
                               baseline=None)

    def _values(self, run, t_out, window) -> dict:
        """The outputs at the end of ``run`` (their `twin.Result` channels there)."""
        end = KernelRun(run.states[-1:], run.qdd[-1:], run.command[-1:], None, None, run.peaks)
        result = result_of_run(self.facility, window, replace(self.drive, reference=window), self.layout, self.q_eq,
                               t_out[-1:], end, scale=1.0, stats={}, audit=False)
        channels = result.channels()
        return {name: float(channels[name][0][-1]) for name in self.outputs}
