"""The compiled kernel: the right-hand side and its integrator in one C++ call.

The extension module ``twin_kernel`` (src/twin_kernel.cpp, built at ``pip install .``) builds
its ``pinocchio::Model`` from the facility's URDF text with Pinocchio's own parser (the very
model the Python side has, joints and all) and holds the physics of `PythonKernel` term for
term (the list is in `twin.kernels`), with an adaptive Dormand-Prince 5(4) integrator with
Hairer's error norm and step-size control (as SciPy's dopri5: scalar rtol, per-component atol)
stepping from one record sample to the next (the servo: from one event of its grid to the next).
The whole history comes back in one call.

The module is a top-level one (installed beside ``pinocchio`` in site-packages), so a source
checkout's ``twin/`` finds it too. When it is absent (no compiler at install time) or was
built against another Pinocchio, `load` says why and `twin.simulate` falls back to the Python
kernel with a warning.
"""
from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from ..drive import linear_pieces
from ..servo.controller import event_grid
from ..servo.reference import reference_at
from ..facility.urdf import locked_foundation_urdf
from .python import MAX_STEPS_PER_SAMPLE
from .state import KernelRun, StateLayout

__all__ = ["CompiledKernel", "load"]


@functools.lru_cache(maxsize=None)
def load():
    """``(module, None)`` when the compiled kernel can run here, else ``(None, reason)``."""
    try:
        import pinocchio  # loads libpinocchio_default.so before the kernel that links it

        import twin_kernel
    except ImportError as err:
        return None, (f"the compiled kernel twin_kernel cannot be imported ({err}); it is built "
                      "at `pip install .` when a C++ compiler (g++) is there")
    if twin_kernel.pinocchio_version != pinocchio.__version__:
        return None, (f"twin_kernel was built against Pinocchio {twin_kernel.pinocchio_version}, "
                      f"this environment has {pinocchio.__version__}; reinstall twin")
    if not hasattr(twin_kernel, "n_energy"):
        return None, "twin_kernel is from an older twin (no general state); reinstall twin"
    return twin_kernel, None


class CompiledKernel:
    """One facility, drive and equilibrium handed to ``twin_kernel.Kernel`` (work data, mutable:
    one kernel per thread, as `simulate` makes one per run). Same interface as `PythonKernel`.

    Parameters
    ----------
    facility : Facility
        Its URDF text is parsed again in C++; gravity, soil, oil column and joint elements are
        passed as numbers, and its foundation (a rigid one locks the planar joint in C++ too).
    drive : Drive
        The command [N] at the record's samples and after its end.
    q_eq : (nv,)
        Static equilibrium Q [m, rad]: the state's position block is the deviation from it.
    per_element : bool
        Sum the soil element by element instead of the closed form (same forces; the route
        nonlinear soil elements will take).
    """

    name = "compiled"

    def __init__(self, facility, drive, q_eq, *, per_element: bool = False):
        module, reason = load()
        if module is None:
            raise RuntimeError(f"compiled kernel unavailable: {reason}")
        springs, dashpots = facility.springs, facility.dashpots
        joint_springs, joint_damping, hysteretic = facility.resolved_elements.arrays()
        self.layout = StateLayout.of(facility, drive.kind)
        self.drive = drive
        self.servo = drive.kind == "servo"
        if self.servo:
            servo, controller = drive.servo.numbers(), drive.controller_numbers()
            stroke_zero, half_stroke = drive.start(facility, q_eq)[0], drive.servo.half_stroke
            oil_column = (0.0, 0.0)  # the chambers are the oil column
            t0, dt, command, pieces, after_end = 0.0, 1.0, np.zeros(2), np.zeros((1, 4)), 0.0
        else:
            servo, controller, stroke_zero, half_stroke = (), (), 0.0, 0.0
            oil_column = (facility.oil_column_stiffness, facility.oil_column_damping)
            t0, dt, command, after_end = float(drive.t[0]), float(drive.t[1] - drive.t[0]), drive.command, drive.after_end
            pieces = drive.pieces
        self._kernel = module.Kernel(
            urdf=facility.urdf, gravity=_c(facility.model.gravity.vector),
            spring_sums=_sums(facility.spring_sums), dashpot_sums=_sums(facility.dashpot_sums),
            spring_position=_c(springs.position).reshape(-1, 2), spring_angle=_c(springs.angle),
            spring_coefficient=_c(springs.coefficient),
            dashpot_position=_c(dashpots.position).reshape(-1, 2), dashpot_angle=_c(dashpots.angle),
            dashpot_coefficient=_c(dashpots.coefficient),
            oil_column_stiffness=oil_column[0], oil_column_damping=oil_column[1],
            joint_springs=_c(joint_springs), joint_damping=_c(joint_damping), hysteretic=_c(hysteretic),
            q_eq=_c(q_eq), t0=t0, dt=dt, command=_c(command), pieces=_c(pieces), after_end=float(after_end),
            per_element=per_element,
            servo=_c(servo), controller=_c(controller), stroke_zero=float(stroke_zero),
            table_point=_c(drive.table_point if self.servo else (0.0, 0.0)), half_stroke=float(half_stroke),
            free_urdf=locked_foundation_urdf(facility.urdf) if facility.foundation == "rigid" else "")
        if self._kernel.size != self.layout.size:
            raise RuntimeError(f"twin_kernel's state has {self._kernel.size} components, "
                               f"twin.kernels.state {self.layout.size}: reinstall twin")

    def run(self, t_out, z0, rtol: float, atol, *, progress: bool = False):
        """Integrate from ``z0`` (size,) at ``t_out[0]`` through ``t_out`` (n_times,) [s].

        Returns a `KernelRun`, as `PythonKernel.run`; ``progress`` is accepted for
        `PythonKernel`'s interface (a compiled run is over in a fraction of a second).
        """
        if not self.servo:
            return KernelRun(*self._kernel.run(_c(t_out), _c(z0), float(rtol), _c(atol), MAX_STEPS_PER_SAMPLE))
        servo = self.drive.servo
        grid, output, tick, apply = event_grid(t_out, servo.controller_rate, servo.valve_delay)
        reference = reference_at(self.drive.reference, grid[tick >= 0])
        return KernelRun(*self._kernel.run_servo(_c(grid), _c(output), _c(tick), _c(apply), _c(reference), _c(z0),
                                                 float(rtol), _c(atol), MAX_STEPS_PER_SAMPLE))  # six arrays: peaks last

    def run_piece(self, t0: float, t1: float, z0, rtol: float, atol, *, command=None, pieces=None, reference=None,
                  resume: bool = False):
        """One piece of a run that goes on piece by piece (`twin.fmu`'s communication steps), from
        t0 to t1 [s], from ``z0`` (size,) at t0; a `KernelRun` at (t0, t1).

        The open-loop drives: ``command`` = F_cmd [N] at t0 and t1, ``pieces`` (1, 4) its cubic
        between (`twin.drive.Drive.pieces`; None: linear); they replace the kernel's command
        table. The servo: the controller's ticks numbered from t = 0, those in [t0, t1) acting in
        this piece (one at t1 belongs to the next), their reference generator `reference_at` of
        ``reference`` (a `twin.ReferenceMotion` whose samples span them); ``resume``: the
        controller's memory and the commands still on their way to the spool are the last
        piece's (False: a fresh start, as `run`'s).
        """
        t_out = np.array([t0, t1], dtype=float)
        if not self.servo:
            command = _c(command)
            pieces = linear_pieces(command, float(t1 - t0)) if pieces is None else pieces
            self._kernel.set_command(float(t0), float(t1 - t0), command, _c(pieces), float(command[-1]))
            return KernelRun(*self._kernel.run(t_out, _c(z0), float(rtol), _c(atol), MAX_STEPS_PER_SAMPLE))
        servo = self.drive.servo
        grid, output, tick, apply = event_grid(t_out, servo.controller_rate, servo.valve_delay, origin=0.0, last=False)
        ticked = tick >= 0
        period = 1.0 / servo.controller_rate
        first_tick = int(tick[ticked][0]) if ticked.any() else math.ceil(t0 / period - 1e-9)
        rows = reference_at(reference, grid[ticked]) if ticked.any() else np.zeros((0, 4))
        return KernelRun(*self._kernel.run_servo(_c(grid), _c(output), _c(tick), _c(apply), _c(rows), _c(z0),
                                                 float(rtol), _c(atol), MAX_STEPS_PER_SAMPLE, resume=bool(resume),
                                                 first_tick=first_tick))

    def rhs(self, t: float, z) -> np.ndarray:
        """z' at (t [s], z (size,)): one evaluation, for checks."""
        return self._kernel.rhs(float(t), _c(z))

    def powers(self, t: float, z) -> np.ndarray:
        """The energy powers [W] (`ENERGY_CHANNELS`) at (t [s], z (size,)), for checks."""
        return self._kernel.powers(float(t), _c(z))

    def command_at(self, t: float) -> float:
        """F_cmd(t) [N], the C++ mirror of `Drive.command_at`."""
        return self._kernel.command_at(float(t))

    def set_valve_command(self, command: float):
        """The servo's held valve command [-] for `rhs` and `powers` (`PythonKernel.held`)."""
        self._kernel.set_valve_command(float(command))

    @property
    def stats(self) -> dict:
        """Right-hand-side evaluations, accepted + rejected steps and rejected steps of the last run."""
        k = self._kernel
        return {"rhs_evaluations": k.evaluations, "steps": k.steps, "rejected_steps": k.rejected}


def _c(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)


def _sums(soil) -> np.ndarray:
    """The ten LinearSoil sums, in its field order (the C++ struct's)."""
    return np.array(dataclasses.astuple(soil))
