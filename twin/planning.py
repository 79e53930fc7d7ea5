"""Test planning: will a specimen and a record fit the facility, and how far can the record go?

`plan` runs the twin with the payload on the table and sets the predicted demands against the
facility's capacities (stroke, velocity, table acceleration, actuator force, overturning
moment: `Result.limit_checks`), adds what the neighbourhood feels (the reaction mass's peak
acceleration and velocity, reported without pass/fail: the model file states no limit; none on
a rigid foundation, whose floor does not move), and finds the largest record scale that stays
inside every limit. On a rigid foundation the overturning moment is the specimen's on the top
plate, which the platen's bearings carry into the floor (the floor's own capacity is not modelled).

The payload is a rigid block (`Payload`) that replaces the facility's ``specimen`` link in its
URDF; the rest of the facility (soil, actuator, sensors, limits) is kept.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .drive import DEFAULT_DRIVE
from .errors import renamed_keywords
from .facility import Facility
from .records import reference_motion
from .results import LimitCheck
from .sensors import point_kinematics
from .simulation import simulate
from .specimens import RigidBlock, facility_with_payload

__all__ = ["Payload", "Demand", "Plan", "SPECIMEN_LIMITS", "facility_with_payload", "plan", "actuator_force_scale"]

# Payload is twin.RigidBlock's earlier name (twin.specimens); facility_with_payload its with_specimen.
Payload = RigidBlock


def actuator_force_scale(facility: Facility, record, force, *, baseline="polynomial") -> float:
    """Scale of `record` at which the force drive's command peaks at `force` [N] (> 0).

    The force drive commands ``F = m_II a_ref`` and the reference (the scaled record after the
    correction `baseline`, see `twin.records.reference_motion`) is linear in the scale, so the
    scale is exact without a run.
    """
    if not (math.isfinite(force) and force > 0):
        raise ValueError(f"actuator_force_scale: force = {force!r} must be finite and > 0 [N]")
    reference = reference_motion(record, scale=1.0, baseline=baseline)
    return float(force / (facility.table_mass * np.abs(reference.acc).max()))


# A predicted peak: a `twin.LimitCheck`, its capacity None where the facility states no limit.
Demand = LimitCheck


@dataclass(frozen=True)
class Plan:
    """What `plan` found. demands: tuple of `Demand` at the requested `scale`; max_scale: the
    largest admissible scale [-] (None when not searched or no limit applies), governed by
    `governing`; runs: number of twin runs made; specimen: the flexible specimen planned, if any;
    foundation: the facility's ("soil" or "rigid")."""

    facility_name: str
    record_name: str
    drive: str
    scale: float
    payload: Payload | None
    demands: tuple
    max_scale: float | None
    governing: str | None
    runs: int
    specimen: object = None
    foundation: str = "soil"

    @property
    def passed(self) -> bool:
        """Every demand with a capacity is inside it."""
        return all(d.passed is not False for d in self.demands)

    def format(self) -> str:
        """Text table for the CLI (`twin check`)."""
        load = ("payload: the facility's own" if self.payload is None else
                f"payload {self.payload.mass:g} kg, centre of mass {self.payload.height:g} m above the "
                f"plate, footprint {self.payload.footprint[0]:g} x {self.payload.footprint[1]:g} m")
        if self.specimen is not None:
            load = f"specimen: {type(self.specimen).__name__} of {self.specimen.n_storeys} storey(s)"
        lines = [f"{self.facility_name} | {self.record_name} x{self.scale:g} | drive {self.drive} | {load}",
                 f"{'demand':<28}{'predicted':>12}{'capacity':>12}  {'unit':<6}{'margin':>8}  result"]
        for d in self.demands:
            factor, unit = (1e3, "mm/s") if d.unit == "m/s" and d.name.startswith("reaction") else (1.0, d.unit)
            cap = "-" if d.capacity is None else f"{d.capacity * factor:.4g}"
            margin = "-" if d.margin is None else f"{100 * d.margin:.1f}%"
            verdict = "no limit" if d.passed is None else ("pass" if d.passed else "FAIL")
            lines.append(f"{d.name:<28}{d.demand * factor:>12.4g}{cap:>12}  {unit:<6}{margin:>8}  {verdict}")
        if self.max_scale is not None:
            lines.append(f"largest admissible scale: {self.max_scale:.4g} (governed by {self.governing}; "
                         f"{self.runs} runs)")
        if self.foundation == "rigid":
            lines.append("rigid foundation: the overturning moment is the specimen's on the top plate, which the "
                         "platen's bearings carry into the floor (the floor's own capacity is not modelled)")
        lines.append("overall: " + ("pass" if self.passed else "FAIL"))
        return "\n".join(lines)


# The specimen's demands and their units, checked against `plan`'s ``specimen_limits``.
SPECIMEN_LIMITS = {"drift": "m", "floor_acceleration": "m/s^2"}


def _demands(result, specimen_limits=None) -> list:
    demands = list(result.limit_checks())
    if result.specimen_response is not None:
        limits = specimen_limits or {}
        s = result.specimen_response
        for i in range(s.drift.shape[1]):
            demands.append(LimitCheck(f"storey {i + 1} drift", float(np.abs(s.drift[:, i]).max()), limits.get("drift"), "m"))
            demands.append(LimitCheck(f"floor {i + 1} acceleration", float(np.abs(s.floor_acceleration[:, i]).max()),
                                      limits.get("floor_acceleration"), "m/s^2"))
    if result.facility.foundation == "rigid":  # the floor does not move: nothing to report on it
        return demands
    points = [(0.0, 0.0)] + [s.position for s in result.facility.sensors.values()]
    _, vel, acc = zip(*(point_kinematics(result.q, result.qd, result.qdd, p) for p in points))
    for kind, histories, unit in (("acceleration", acc, "m/s^2"), ("velocity", vel, "m/s")):
        for axis, label in ((0, "horizontal"), (1, "vertical")):
            peak = max(float(np.abs(h[:, axis]).max()) for h in histories)
            demands.append(LimitCheck(f"reaction mass {kind[:3]}. {label[:5]}.", peak, None, unit))
    return demands


def _worst(demands):
    """(largest demand/capacity, its name) over the demands with a capacity."""
    limited = [(d.demand / d.capacity, d.name) for d in demands if d.capacity is not None and d.capacity > 0]
    return max(limited) if limited else (None, None)


def plan(facility: Facility, record, *, payload: Payload | None = None, specimen=None,
         specimen_limits=None, scale: float = 1.0, drive: str = DEFAULT_DRIVE, find_max_scale: bool = True,
         tol: float = 1e-3, rtol: float = 1e-6, max_iterations: int = 8, **deprecated) -> Plan:
    """Predicted demands of `record` x `scale` on `facility` (with `payload`) and the largest
    admissible scale.

    The largest scale solves ``max_j demand_j(s) / capacity_j = 1`` by the secant method on
    twin runs, starting with the proportional guess ``s / ratio``. The drive commands are exactly
    linear in s (the reference motion is), and the response is linear to O(Q3) ~ 1e-5
    relative, so the first guess is nearly exact and each further run only confirms it; the
    answer is the largest scale run whose every demand is inside its capacity, within
    `tol` [-] of the limit (aim: ratio 1 - tol / 2).

    Parameters
    ----------
    facility : Facility
    record : Record
    payload : Payload, optional
        Replaces the facility's specimen; None keeps the facility's own.
    specimen : ShearFrame or Cantilever, optional
        A flexible specimen in place of the payload (`twin.Facility.with_specimen`); its peak
        drifts and floor accelerations are demands too.
    specimen_limits : mapping, optional
        Their capacities: "drift" [m] (a pier's: the top's sway), "floor_acceleration" [m/s^2].
    scale : float
        Factor on the record's acceleration for the reported demands [-], > 0.
    drive : "stroke", "force" or "servo"
        See `twin.simulate`; with "servo" the facility's ``[servo]`` (its gains, when not given,
        tuned for the payload's table mass) and two more demands: the valve command and the
        chamber pressures (`Result.limit_checks`).
    find_max_scale : bool
        Search the largest admissible scale (a few more runs).
    tol : float
        Relative closeness of the governing demand to its capacity at the answer [-].
    rtol : float
        Integrator tolerance of each run [-].
    max_iterations : int
        Runs allowed in the search, the first included (``max_runs=``, ``tolerance=``: deprecated
        names of these two).
    """
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"plan: scale = {scale!r} must be finite and > 0")
    renamed = renamed_keywords("plan", deprecated, {"max_runs": "max_iterations", "tolerance": "tol"})
    tol, max_iterations = renamed.get("tol", tol), renamed.get("max_iterations", max_iterations)
    if not (0 < tol < 0.5):
        raise ValueError(f"plan: tol = {tol!r} must be in (0, 0.5)")
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, int) or max_iterations < 1:
        raise ValueError(f"plan: max_iterations = {max_iterations!r} must be an integer >= 1")
    if isinstance(specimen, RigidBlock):  # a rigid block is a payload
        payload, specimen = (specimen, None) if payload is None else (payload, specimen)
    if payload is not None and specimen is not None:
        raise ValueError("plan: give a payload or a specimen, not both")
    if (payload is not None or specimen is not None) and facility.structure is not None:
        raise ValueError(f"plan: {facility.name} already carries a {type(facility.structure).__name__}; "
                         "plan a payload or specimen on the facility without one")
    if specimen_limits and specimen is None and facility.structure is None:
        raise ValueError("plan: specimen_limits need a specimen (specimen=, or a facility carrying one)")
    unknown = sorted(set(specimen_limits or {}) - set(SPECIMEN_LIMITS))
    if unknown:
        raise ValueError(f"plan: specimen_limits {unknown}: expected some of {sorted(SPECIMEN_LIMITS)}")
    for name, value in (specimen_limits or {}).items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
            raise ValueError(f"plan: specimen_limits[{name!r}] = {value!r} must be finite and > 0 "
                             f"[{SPECIMEN_LIMITS[name]}]")
    variant = facility if payload is None else facility_with_payload(facility, payload)
    variant = variant if specimen is None else variant.with_specimen(specimen)

    def run(s):
        return _demands(simulate(variant, record, drive=drive, scale=s, rtol=rtol), specimen_limits)

    demands = run(scale)
    runs = 1
    ratio, governing = _worst(demands)
    max_scale = None
    if find_max_scale and ratio is not None:
        target = 1.0 - 0.5 * tol
        history = [(scale, ratio, governing)]
        best = (scale, governing) if ratio <= 1.0 else None
        s_new = scale * target / ratio
        while runs < max_iterations:
            r_new, g_new = _worst(run(s_new))
            runs += 1
            history.append((s_new, r_new, g_new))
            if r_new <= 1.0 and (best is None or s_new > best[0]):
                best = (s_new, g_new)
            if abs(r_new - target) <= 0.5 * tol:
                break
            (s0, r0, _), (s1, r1, _) = history[-2], history[-1]
            s_new = s1 + (target - r1) * (s1 - s0) / (r1 - r0) if r1 != r0 else s1 * target / r1
        if best is not None:
            max_scale, governing = best
    return Plan(variant.name, record.name, drive, float(scale), payload, tuple(demands),
                None if max_scale is None else float(max_scale),
                governing if max_scale is not None else None, runs, variant.structure, variant.foundation)
