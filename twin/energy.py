"""The energy audit of a run: where the work the actuator and gravity do goes.

With T the kinetic energy, V the strain energy of the soil's springs (Eq. (21)) and of the
joint springs, W_g = -(V_g(t) - V_g(0)) the work of gravity, W_a = int F Q4' dt the actuator's work on
the table (F the force along the slide, oil column included, `twin.drive.slide_force`) and D the
energy the dashpots dissipate and the Bouc-Wen springs' z-part absorbs (int c u'^2 dt,
int (1 - alpha) k z u' dt), the balance

    (T + V)(t) - (T + V)(0) = W_g(t) + W_a(t) - D(t)

holds exactly for the equations of motion. The kernels integrate the powers of W_a and D along
their accepted steps with the fifth-order weights (`twin.kernels.state`), T and V_g come from
Pinocchio at the samples, V in closed form; the
residual of the balance is therefore the integrator's error, and a run whose residual exceeds
``ENERGY_TOLERANCE`` x rtol of the largest energy flow (plus the round-off of the absolute
energies the differences are taken of, ``ROUND_OFF`` x their size) says so.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .force_elements import soil_potential
from .kernels.state import ENERGY_CHANNELS, HYDRAULIC_CHANNELS

__all__ = ["ENERGY_TOLERANCE", "EnergyAudit", "HYDRAULIC_ROUND_OFF", "NO_AUDIT", "audit_text", "energy_audit"]

# Residual allowed, per unit of rtol, of the largest energy term: the global error of a run
# accumulates over its ~10^4 steps (measured on EUCENTRE, El Centro, rtol 1e-4..1e-8: 0.4-0.8 x
# rtol with the stroke drive, 3.6-8.6 x rtol with the force drive); ten times the worst is the margin.
ENERGY_TOLERANCE = 100.0
# Round-off floor per unit of the largest absolute energy (gravity's potential of a table 3 m
# up is ~1e6 J, so its differences carry ~1e-10 J of rounding): a hundred ulps.
ROUND_OFF = 100 * np.finfo(float).eps
# The hydraulic ledger's powers balance term by term, so its residual is the sum's rounding over
# the run's ~10^5 steps: measured 1e-14 of the supply's work on El Centro; 1e-9 leaves five decades.
HYDRAULIC_ROUND_OFF = 1e-9
# What a Result that is not an integration (an estimate's states) says in place of its audit.
NO_AUDIT = "no energy audit (not an integration)"


@dataclass(frozen=True, eq=False)
class EnergyAudit:
    """Energy histories of a run [J] (n_times,), each from the run's start.

    kinetic, strain : T(t) - T(0) and V(t) - V(0) (soil and joint springs); gravity_work,
    actuator_work : work done on the facility; soil_dashpots, joint_dashpots : energy the
    dashpots dissipated; hysteresis : energy the Bouc-Wen springs' z-part absorbed (dissipated in
    their loops, or held in z and given back on unloading); residual : the balance's left minus right side; scale : the
    largest magnitude of any term over the run; tolerance : the residual allowed [J].
    """

    kinetic: np.ndarray
    strain: np.ndarray
    gravity_work: np.ndarray
    actuator_work: np.ndarray
    soil_dashpots: np.ndarray
    joint_dashpots: np.ndarray
    hysteresis: np.ndarray
    residual: np.ndarray
    scale: float
    tolerance: float
    hydraulic_supply: np.ndarray
    valve_throttling: np.ndarray
    leakage: np.ndarray
    oil_compression: np.ndarray
    seal_friction: np.ndarray
    hydraulic_residual: np.ndarray

    @property
    def max_residual(self) -> float:
        """max |residual| over the run [J]."""
        return float(np.abs(self.residual).max())

    @property
    def hydraulic(self) -> bool:
        """Whether the run has a hydraulic ledger (the servo drive)."""
        return bool(np.any(self.hydraulic_supply != 0.0))

    @property
    def max_hydraulic_residual(self) -> float:
        """max |hydraulic_residual| over the run [J]."""
        return float(np.abs(self.hydraulic_residual).max())

    @property
    def hydraulic_tolerance(self) -> float:
        """The hydraulic residual allowed [J]: `HYDRAULIC_ROUND_OFF` of the largest supply work."""
        return HYDRAULIC_ROUND_OFF * float(np.abs(self.hydraulic_supply).max())

    @property
    def closes(self) -> bool:
        """Whether the balance (and the hydraulic ledger) closes to the tolerance."""
        return bool(self.max_residual <= self.tolerance and self.max_hydraulic_residual <= self.hydraulic_tolerance)

    def summary(self) -> dict:
        """The final values [J], the largest residual, its share of the scale, and the verdict."""
        terms = ("kinetic", "strain", "gravity_work", "actuator_work", "soil_dashpots",
                 "joint_dashpots", "hysteresis")
        if self.hydraulic:
            terms += ("hydraulic_supply", "valve_throttling", "leakage", "oil_compression", "seal_friction")
        hydraulic = {"max_hydraulic_residual_J": self.max_hydraulic_residual} if self.hydraulic else {}
        return {**{f"{name}_J": float(getattr(self, name)[-1]) for name in terms},
                "max_residual_J": self.max_residual,
                "relative_residual": self.max_residual / self.scale if self.scale > 0 else 0.0,
                "tolerance_J": float(self.tolerance), **hydraulic, "closes": self.closes}

    def format(self) -> str:
        """The audit in two lines (three with the hydraulic ledger): where the work went [J], and
        whether the balance closes."""
        relative = self.max_residual / self.scale if self.scale > 0 else 0.0
        verdict = "closes" if self.closes else "DOES NOT CLOSE (tighten rtol)"
        ledger = ""
        if self.hydraulic:
            ledger = (f"hydraulic [J]: supply {self.hydraulic_supply[-1]:.5g}, throttling {self.valve_throttling[-1]:.5g}, "
                      f"leakage {self.leakage[-1]:.3g}, oil compression {self.oil_compression[-1]:.3g}, "
                      f"seal friction {self.seal_friction[-1]:.3g}; residual {self.max_hydraulic_residual:.3g}\n")
        return (f"energy [J]: actuator {self.actuator_work[-1]:.5g}, gravity {self.gravity_work[-1]:.3g}, "
                f"soil dashpots {self.soil_dashpots[-1]:.5g}, joint dashpots {self.joint_dashpots[-1]:.3g}, "
                f"hysteresis {self.hysteresis[-1]:.3g}, kinetic {self.kinetic[-1]:.3g}, strain {self.strain[-1]:.3g}\n"
                + ledger +
                f"energy balance: residual {self.max_residual:.3g} J, {relative:.2g} of the largest flow: {verdict}")


def audit_text(audit: EnergyAudit | None) -> str:
    """`EnergyAudit.format`, or `NO_AUDIT` for a Result without one (``energy`` None)."""
    return NO_AUDIT if audit is None else audit.format()


def energy_audit(facility, q, energy, mechanical, rtol: float) -> EnergyAudit:
    """The audit of a run from its coordinates ``q`` (n_times x nv), the kernels' integrated
    powers ``energy`` (n_times x 9, `ENERGY_CHANNELS`), and ``mechanical`` (n_times x 2: kinetic
    and gravity's potential energy [J])."""
    work = dict(zip(ENERGY_CHANNELS, np.asarray(energy, dtype=float).T))
    strain = soil_potential(facility.spring_sums, q) + facility.resolved_elements.potential(q)
    absolute = float(np.abs(mechanical).max() + np.abs(strain).max())
    kinetic = mechanical[:, 0] - mechanical[0, 0]
    strain = strain - strain[0]
    gravity_work = -(mechanical[:, 1] - mechanical[0, 1])
    dissipated = work["soil_dashpots"] + work["joint_dashpots"] + work["hysteresis"]
    residual = kinetic + strain - gravity_work - work["actuator_work"] + dissipated
    terms = (kinetic, strain, gravity_work, work["actuator_work"], work["soil_dashpots"], work["joint_dashpots"],
             work["hysteresis"])
    scale = float(max(np.abs(term).max() for term in terms))
    hydraulic = {name: work[name] for name in HYDRAULIC_CHANNELS}
    hydraulic_residual = np.zeros_like(kinetic)
    if np.any(hydraulic["hydraulic_supply"] != 0.0):  # the servo drive's ledger
        hydraulic_residual = (hydraulic["hydraulic_supply"] - hydraulic["valve_throttling"] - hydraulic["leakage"]
                              - hydraulic["oil_compression"] - hydraulic["seal_friction"] - work["actuator_work"])
    return EnergyAudit(kinetic=kinetic, strain=strain, gravity_work=gravity_work,
                       actuator_work=work["actuator_work"], soil_dashpots=work["soil_dashpots"],
                       joint_dashpots=work["joint_dashpots"], hysteresis=work["hysteresis"],
                       residual=residual, scale=scale,
                       tolerance=ENERGY_TOLERANCE * rtol * scale + ROUND_OFF * absolute,
                       hydraulic_residual=hydraulic_residual, **hydraulic)
