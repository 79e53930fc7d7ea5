"""The twin as a Functional Mock-up Unit (FMI 2.0 co-simulation): `build_fmu` packs it, with
pythonfmu, into an ``.fmu`` any FMI master can step; `TwinStepper` is what the FMU runs, a run
advanced one communication step at a time (usable without one)."""

from .build import FMU_PARAMETERS, build_fmu, fmu_facility
from .stepper import INPUTS, TwinStepper, default_outputs, followed_record

__all__ = ["FMU_PARAMETERS", "INPUTS", "TwinStepper", "build_fmu", "default_outputs", "fmu_facility",
           "followed_record"]
