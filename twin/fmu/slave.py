"""The FMU's model: a pythonfmu ``Fmi2Slave`` over `twin.fmu.TwinStepper`.

pythonfmu's binary imports the script `twin.fmu.build_fmu` packed, which imports `TwinSlave`
from here: the FMU runs the twin installed in the host's Python. Its settings and facility are
read from the FMU's resources (`twin.fmu.build.MODEL_FOLDER`); the parameters are applied when
the master leaves initialisation mode; each ``doStep`` is one `TwinStepper.advance`.

Input derivatives: the FMU's binary (src/fmu_shim.c, in front of pythonfmu's) answers
``fmi2SetRealInputDerivatives`` (order 1) for the input with value reference ``vr`` by
``fmi2SetReal`` at ``vr + DERIVATIVE_OFFSET``, a reference no variable of the FMU has (pythonfmu
numbers them from 0): the slave takes it as the input's slope for the next ``doStep`` only.

No exception leaves the slave: pythonfmu's binary (0.7) releases the slave's objects when a call
raises and again when the master frees the instance, which corrupts the host's interpreter (a
segmentation fault later, in its garbage collector). An error is logged to the master
(``logStatusError``) and every ``doStep`` from then on is refused (``fmi2Discard``).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

from ..channels import channels as channel_registry
from ..facility import Facility
from .build import FMU_PARAMETERS, MODEL_FOLDER, fmu_facility
from .stepper import INPUTS, TwinStepper

__all__ = ["DERIVATIVE_OFFSET", "TwinSlave", "hold_namespace"]

DERIVATIVE_OFFSET = 1 << 30
"""The value reference of an input's first derivative is the input's plus this (src/fmu_shim.c's
TWIN_DERIVATIVE_OFFSET): above any of pythonfmu's references, below 2^31, as pythonfmu's binary
hands references to Python as C ints."""

_HELD = []


def hold_namespace(namespace: dict):
    """Keep a reference to the FMU script's namespace: pythonfmu's loader (0.7) runs the script in
    its module's namespace at each instantiation and then releases a reference to that namespace
    it does not own, which frees it the second time a process loads the FMU (or builds another)
    and crashes the interpreter; the script calls this each time it runs, so the count stays
    right."""
    _HELD.append(namespace)


class TwinSlave(Fmi2Slave):
    """The twin of the facility in the FMU's resources as an FMI 2.0 co-simulation slave."""

    author = "twin"
    description = "A digital twin of a uniaxial shaking table (twin), run by the host's Python"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        folder = Path(self.resources) / MODEL_FOLDER
        settings = json.loads((folder / "settings.json").read_text(encoding="utf-8"))
        self.modelName = settings["model_name"]
        self._drive, self._outputs, self._rtol = settings["drive"], settings["outputs"], settings["rtol"]
        self._facility = Facility.from_files(None, folder / "facility.toml")
        self._stepper = None
        self._input = 0.0
        self._slope = None  # the input's derivative for the next doStep, when the master set one
        self._start = 0.0
        self._error = None  # what went wrong, once something did (`_refuse`)
        name, unit, text = INPUTS[self._drive]
        variable = Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                        start=0.0, description=f"[{unit}] {text}", getter=lambda: self._input, setter=self._set_input)
        self.register_variable(variable)
        self._input_reference = variable.value_reference
        self._parameters = {}
        for key, (start, text) in FMU_PARAMETERS.items():
            if key == "payload_mass":
                if settings["payload_mass"] is None:
                    continue
                start = settings["payload_mass"]
            self._parameters[key] = float(start)
            self.register_variable(Real(key, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                                        start=float(start), description=text,
                                        getter=lambda k=key: self._parameters[k],
                                        setter=lambda v, k=key: self._set_parameter(k, v)))
        registry = channel_registry(self._facility, servo=self._drive == "servo")
        self._values = dict.fromkeys(self._outputs, 0.0)
        for key in self._outputs:
            channel = registry[key]
            self.register_variable(Real(key, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                        description=f"[{channel.unit}] {channel.description}",
                                        getter=lambda k=key: self._values[k]))

    def _set_input(self, value):
        self._input = float(value)

    def set_real(self, vrs, values):
        """pythonfmu's, and the input's derivative at ``DERIVATIVE_OFFSET`` + its reference."""
        try:
            plain = [i for i, vr in enumerate(vrs) if vr < DERIVATIVE_OFFSET]
            for vr, value in zip(vrs, values):
                if vr >= DERIVATIVE_OFFSET:
                    if vr - DERIVATIVE_OFFSET != self._input_reference:
                        raise ValueError(f"fmi2SetRealInputDerivatives: value reference {vr - DERIVATIVE_OFFSET} is "
                                         f"not the FMU's input ({self._input_reference})")
                    self._slope = float(value)
            if plain:
                super().set_real([vrs[i] for i in plain], [values[i] for i in plain])
        except Exception as err:  # noqa: BLE001 (no exception may reach pythonfmu's binary)
            self._refuse("setReal", err)

    def _set_parameter(self, key, value):
        if self._stepper is not None:
            raise ValueError(f"{key}: a parameter is fixed once the FMU is initialised")
        self._parameters[key] = float(value)

    def setup_experiment(self, start_time: float, stop_time, tolerance):
        self._start = float(start_time)  # the twin's t = 0: it starts at rest there
        if tolerance is not None and 0 < tolerance < 1:
            self._rtol = float(tolerance)  # the master's relative tolerance, else the FMU's own

    def exit_initialization_mode(self):
        try:
            facility = fmu_facility(self._facility, self._parameters)
            self._stepper = TwinStepper(facility, self._drive, self._outputs, rtol=self._rtol)
            self._values = self._stepper.values
        except Exception as err:  # noqa: BLE001 (no exception may reach pythonfmu's binary)
            self._refuse("exitInitializationMode", err)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._error is not None:
            self.log(f"doStep at t = {current_time!r} s refused: {self._error}", status=Fmi2Status.error)
            return False
        try:
            stepper = self._stepper
            if not math.isclose(current_time - self._start, stepper.time, rel_tol=1e-9, abs_tol=1e-12):
                raise ValueError(f"doStep at t = {current_time!r} s: the twin is at {self._start + stepper.time!r} s "
                                 "(steps go on from the last one's end)")
            slope, self._slope = self._slope, None
            self._values = stepper.advance(self._input, step_size, slope)
            return True
        except Exception as err:  # noqa: BLE001 (no exception may reach pythonfmu's binary)
            return self._refuse("doStep", err)

    def _refuse(self, where: str, err: Exception) -> bool:
        """Log ``err`` (raised in ``where``) to the master and refuse every step from now on."""
        self._error = f"{where}: {type(err).__name__}: {err}"
        self.log(self._error, status=Fmi2Status.error)
        return False
