"""Time-domain runs: `simulate` integrates the twin over a record and returns one `Result`.

Two kernels, one interface and one code path (`twin.kernels`): ``kernel="compiled"`` (default)
runs the right-hand side and a Dormand-Prince 5(4) integrator in C++, the whole history in one
call; ``kernel="python"`` is the readable reference, the right-hand side in Python over
Pinocchio, integrated by SciPy's compiled dopri5. Both step from one record sample to the next
so that no step straddles a kink of the piecewise-linear drive (the servo drive: from one event
of `twin.servo.event_grid` to the next, the controller acting at its ticks), with the same coefficients and
step-size control, and agree to round-off (tests/test_kernel.py). The state
(`twin.kernels.state`) holds the deviation from the static equilibrium, so ``rtol`` applies to
the dynamic motion, not to the settlement, plus the internal states of the joint elements and
the integrated powers of the energy audit.
"""
from __future__ import annotations

import math
import time
import warnings
from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from . import kernels
from .drive import DEFAULT_DRIVE, make_drive
from .coordinates import held_coordinates
from .dynamics import SLIDE_INDEX, static_equilibrium
from .force_elements import slide_force
from .servo.tuning import tuned_servo
from .records import Record, ReferenceMotion, command_reference
from .results import Result
from .servo.history import ServoHistory
from .servo.hydraulics import ServoState, piston_force

__all__ = ["DEFAULT_ATOL_SCALE", "MAX_FREE_DECAY", "MIN_RTOL", "result_of_run", "simulate"]

# Default absolute tolerances per unit of rtol of a four-coordinate facility (dQ1..dQ4, Q1'..Q4'),
# as `twin.kernels.StateLayout.default_atol_scale` gives them for any facility.
DEFAULT_ATOL_SCALE = kernels.StateLayout(4).default_atol_scale()
# The tightest relative tolerance accepted [-]: 1e-13, some 450 x the double's epsilon (scipy's
# solve_ivp raises anything below 100 x to that), below which the integrator's error estimate is
# rounding; a tighter one ends in "step size too small" or costs ~5x a decade for nothing.
MIN_RTOL = 1e-13
# The longest run past the record's end accepted [s]: an hour of free decay, a thousand times the
# soil's slowest periods (1e9 s asked for 745 GiB of output times).
MAX_FREE_DECAY = 3600.0


def simulate(facility, record: Record | None = None, drive: str = DEFAULT_DRIVE, scale: float = 1.0,
             rtol: float = 1e-6, atol=None, t_end: float | None = None, initial=None, *, kernel: str = "compiled",
             baseline: str | None = "polynomial", progress: bool = False, command=None) -> Result:
    """Run ``facility`` under ``record`` (or a measured ``command``) from its static equilibrium.

    Parameters
    ----------
    facility : Facility
    record : Record or ReferenceMotion
        Ground acceleration the table must reproduce [m/s^2]; or a `twin.ReferenceMotion`
        followed as it is (e.g. `twin.records.command_reference`'s, ``scale`` 1); or None with
        ``command``.
    drive : "stroke", "force" or "servo"
        See `twin.drive`; "servo": the closed loop of `twin.servo` (the facility's ``[servo]``);
        default `twin.drive.DEFAULT_DRIVE`.
    scale : float
        Factor on the record's acceleration (or the command's stroke) [-].
    rtol : float
        Relative tolerance of the Dormand-Prince integrator [-], in [`MIN_RTOL`, 1).
    atol : float or (2 nv + n_internal,) array, optional
        Absolute tolerance on (dQ [m, rad], Q' [m/s, rad/s], internal states [m, rad]); default
        ``rtol`` x (1e-6, 1e-6, 1e-7, then 1e-4 for Q4 and each further joint; x 100 for the
        rates; 1e-4 per internal state), `twin.kernels.state`.
    t_end : float, optional
        End of the run [s], default the record's duration; past the record the drive holds
        (see `Drive`), so a longer run shows the free decay (at most `MAX_FREE_DECAY` of it).
    initial : mapping, optional
        ``{"q": (nv,), "qd": (nv,)}``: offsets from the static equilibrium at t = 0 [m, rad, m/s,
        rad/s], e.g. an initial rotation of the reaction mass from settlement.
    kernel : "compiled" or "python"
        The compiled kernel (default; when it is not installed, a warning and the Python
        kernel) or the Python reference kernel; same histories to round-off.
    baseline : "polynomial" or None
        How the record becomes the reference motion (`twin.records.reference_motion`):
        baseline-corrected so that the table starts and ends at rest (default), or exactly as
        given (records already processed, test signals with a mean stroke). Both drives use it.
    progress : bool
        Show a progress bar (Python kernel; a compiled run is over in a fraction of a second).
    command : (t, stroke), optional
        In place of ``record``: the reference stroke as the controller received it, ``t`` (n,)
        [s] evenly spaced (the acquisition's rate; the run's times are ``t - t[0]``) and
        ``stroke`` (n,) [m], the table's centre 0; every drive follows the cubic spline through
        it at rest at both ends (`twin.records.command_reference`), so
        ``Result.reference_stroke`` is the command at its samples. The run starts at rest at the
        centre: a command that does not start at 0 is a step at t = 0.

    Returns
    -------
    Result, with the histories at the record's (the command's) samples.
    """
    if isinstance(rtol, (bool, np.bool_)) or not isinstance(rtol, (int, float, np.floating)) \
            or not (math.isfinite(rtol) and MIN_RTOL <= rtol < 1):
        raise ValueError(f"rtol = {rtol!r}: must be a number in [{MIN_RTOL!r}, 1) (below, the integrator's "
                         "error estimate is rounding)")
    rtol = float(rtol)
    if kernel not in kernels.KERNELS:
        raise ValueError(f"kernel = {kernel!r}: expected one of {tuple(kernels.KERNELS)}")
    if command is not None:
        if record is not None:
            raise ValueError("simulate: give a record or command=(t, stroke), not both")
        record = _command_reference(command, scale)
        scale = 1.0
    elif record is None:
        raise ValueError("simulate: no input; give a record (ground acceleration) or command=(t, stroke)")
    the_drive = make_drive(facility, record, drive, scale=scale, baseline=baseline)
    if the_drive.kind == "servo":
        the_drive = replace(the_drive, servo=tuned_servo(facility, the_drive.servo))
    nv = facility.model.nv
    layout = kernels.StateLayout.of(facility, drive)
    if atol is None:
        atol = rtol * layout.default_atol_scale()
    else:
        try:
            atol = np.asarray(atol, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"atol = {atol!r}: must be numbers") from None
        try:
            atol = np.broadcast_to(atol, (layout.size,)).copy()
        except ValueError:
            raise ValueError(f"atol: expected one value or {layout.size} (dQ, Q', internal states), "
                             f"got shape {np.shape(atol)}") from None
    if not np.all(np.isfinite(atol) & (atol > 0)):
        raise ValueError(f"atol = {atol.tolist()}: must be finite and > 0")
    if kernel == "compiled" and kernels.load()[0] is None:
        warnings.warn(f"twin: {kernels.load()[1]}; running on the Python kernel (slower, same "
                      "results)", RuntimeWarning, stacklevel=2)
        kernel = "python"
    t_out = _output_times(record, t_end)
    z0 = layout.initial_state(*_initial_offsets(initial, nv, held_coordinates(facility)))

    started = time.perf_counter()
    q_eq = static_equilibrium(facility)
    z0[layout.internal] = facility.resolved_elements.settled(q_eq)
    if layout.n_servo:
        z0[layout.servo] = the_drive.start(facility, q_eq)[1]
    the_kernel = kernels.make_kernel(kernel, facility, the_drive, q_eq)
    run = the_kernel.run(t_out, z0, rtol, atol, progress=progress)
    wall_time = time.perf_counter() - started

    result = result_of_run(facility, record, the_drive, layout, q_eq, t_out, run, scale=scale,
                           stats=dict(the_kernel.stats, wall_time_s=wall_time, rtol=rtol, atol=atol.tolist(),
                                      kernel=kernel, integrator=_INTEGRATORS[kernel]))
    if not result.energy.closes:
        audit = result.energy
        warnings.warn(f"twin: the energy balance of this run does not close to the integrator's "
                      f"tolerance: residual {audit.max_residual:.3g} J against {audit.tolerance:.3g} J "
                      f"allowed ({audit.max_residual / audit.scale:.2g} of the largest energy flow, "
                      f"rtol {rtol:g}); tighten rtol", RuntimeWarning, stacklevel=2)
    return result


def result_of_run(facility, record, drive, layout, q_eq, t_out, run, *, scale, stats, audit=True) -> Result:
    """The `Result` of a kernel's `twin.kernels.KernelRun` ``run`` at ``t_out`` (n_times,) [s]: the
    states about the static equilibrium ``q_eq`` (nv,) [m, rad] laid out as ``layout``, the
    actuator's force, the servo's channels; ``audit`` False: no energy audit (a run's piece,
    `twin.fmu`'s steps)."""
    q = run.states[:, layout.position] + q_eq
    qd = run.states[:, layout.velocity]
    servo = None
    if layout.n_servo:
        states = run.states[:, layout.servo]
        chambers = ServoState(*states.T)
        actuator_force = piston_force(drive.servo, qd[:, SLIDE_INDEX], chambers.pressure_a, chambers.pressure_b)
        servo = ServoHistory.of_run(drive.servo, q[:, SLIDE_INDEX], qd[:, SLIDE_INDEX], states, run.command,
                                    run.peaks)
    else:
        actuator_force = slide_force(run.command, q[:, SLIDE_INDEX], qd[:, SLIDE_INDEX],
                                     facility.oil_column_stiffness, facility.oil_column_damping)
    return Result.of_run(
        facility, record, drive, scale=scale, t=t_out, q=q, qd=qd, qdd=run.qdd, actuator_force=actuator_force,
        equilibrium=q_eq, internal=run.states[:, layout.internal], energy=run.energy if audit else None,
        mechanical=run.mechanical if audit else None, servo=servo, stats=stats)


_INTEGRATORS = {"compiled": "dopri5 in C++, kernel compiled (twin_kernel)",
                "python": "scipy dopri5, kernel python"}


def _command_reference(command, scale) -> ReferenceMotion:
    """The `ReferenceMotion` of ``command`` = (t [s], stroke [m]) scaled by ``scale`` [-]."""
    try:
        t, stroke = command
    except (TypeError, ValueError):
        raise ValueError(f"command = {command!r}: expected a pair (t [s], stroke [m])") from None
    if isinstance(scale, bool) or not isinstance(scale, (int, float, np.floating)) or not math.isfinite(scale):
        raise ValueError(f"scale = {scale!r}: must be a finite number")
    name = "command" if scale == 1.0 else f"command x{scale:g}"
    return command_reference(t, float(scale) * np.asarray(stroke, dtype=float), name=name)


def _output_times(record, t_end) -> np.ndarray:
    if t_end is None:
        return record.t.copy()
    if isinstance(t_end, bool) or not isinstance(t_end, (int, float, np.floating)) \
            or not (math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end = {t_end!r}: must be a finite number > 0 [s]")
    if t_end < record.dt:
        raise ValueError(f"t_end = {t_end!r} s: shorter than the record's step dt = {record.dt:g} s (a run needs two "
                         "samples)")
    end = (record.n - 1) * record.dt  # a Record's duration, a command's too
    if t_end > end + MAX_FREE_DECAY:
        raise ValueError(f"t_end = {t_end!r} s: more than {MAX_FREE_DECAY:g} s past the record's end ({end:g} s); "
                         "the free decay is over long before")
    n = int(math.floor(t_end / record.dt + 1e-9)) + 1
    return np.arange(n) * record.dt


def _initial_offsets(initial, nv, held=()):
    """``(dq, qd)`` (nv,) each, or None, from ``initial``; zero on the ``held`` coordinates (a rigid
    foundation's Q1..Q3)."""
    offsets = {"q": None, "qd": None}
    if initial is not None and not isinstance(initial, Mapping):
        raise ValueError(f"initial = {initial!r}: expected a mapping {{'q': ({nv},), 'qd': ({nv},)}}")
    for key, value in (initial or {}).items():
        if key not in offsets:
            raise ValueError(f"initial: unknown key {key!r}; expected 'q' and/or 'qd'")
        v = np.asarray(value, dtype=float)
        if v.shape != (nv,) or not np.all(np.isfinite(v)):
            raise ValueError(f"initial[{key!r}] = {value!r}: expected {nv} finite values")
        if np.any(v[list(held)] != 0):
            raise ValueError(f"initial[{key!r}] = {value!r}: Q1..Q3 are held at 0 by the rigid foundation; "
                             "their offsets and rates must be 0")
        offsets[key] = v
    return offsets["q"], offsets["qd"]
