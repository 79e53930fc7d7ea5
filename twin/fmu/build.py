"""`build_fmu`: the twin packed as an FMI 2.0 co-simulation FMU by pythonfmu.

The FMU holds a short script that imports `twin.fmu.slave.TwinSlave`, the facility as a facility
file (`twin.facility.write_facility`: TOML and URDF) and the FMU's settings (drive, outputs,
tolerance) in its resources. pythonfmu's binary runs the script in a Python interpreter of the
host: the process that loads the FMU must have Python with twin (and its compiled kernel)
installed, the FMU carries no interpreter (the docs' guide, docs/guides/fmu.md).

With input derivatives (the stroke and servo drives, where twin's FMU shim is installed: 64-bit
Linux with a C compiler at install time) the FMU's linux64 binary is the shim
(src/fmu_shim.c), which forwards every FMI call to pythonfmu's binary beside it
(`PYTHONFMU_EXPORT`) and adds ``fmi2SetRealInputDerivatives``; the model description says
``canInterpolateInputs="true"``, and the FMU has no win64 binary (pythonfmu's has no input
derivatives).
"""
from __future__ import annotations

import json
import os
import re
import sys
import tempfile
import warnings
import zipfile
from pathlib import Path

from ..drive import DEFAULT_DRIVE, DRIVES
from ..facility import write_facility
from ..force_elements import SOIL_PARAMETERS, soil_variant
from ..specimens import with_payload_mass
from .stepper import INPUTS, TwinStepper, default_outputs

__all__ = ["FMU_PARAMETERS", "MODEL_FOLDER", "PYTHONFMU_EXPORT", "SHIM", "build_fmu", "fmu_facility", "shim_library"]

MODEL_FOLDER = "twin_fmu_model"
"""The folder of the FMU's resources that holds its facility file and settings (``settings.json``)."""

SHIM = "libtwin_fmu_shim.so"
"""twin's FMU shim (src/fmu_shim.c), installed in this folder by the package's CMake build."""

PYTHONFMU_EXPORT = "libpythonfmu-export.so"
"""pythonfmu's binary's name in an FMU with the shim, beside it (src/fmu_shim.c's PYTHONFMU_EXPORT)."""

FMU_PARAMETERS = {name: (0.0 if name.endswith("_tilt") else 1.0, f"soil: {text}")
                  for name, text in SOIL_PARAMETERS.items()}
FMU_PARAMETERS["payload_mass"] = (None, "the rigid payload's mass [kg] (`twin.specimens.with_payload_mass`); "
                                        "its start value the facility's")
"""name -> (start value, description) of the FMU's parameters, applied at its initialisation: the
soil factors of `twin.force_elements.soil_variant` and the payload mass (facilities with a rigid
payload only)."""

_SCRIPT = '''"""An FMU of the twin, written by twin.build_fmu: the model is twin.fmu.slave.TwinSlave, which
reads its facility and settings from the folder {folder} beside this file. The Python
interpreter that runs it (the host's) must have twin installed."""
from twin.fmu.slave import TwinSlave, hold_namespace  # noqa: F401  (pythonfmu finds the class here)

hold_namespace(globals())
'''


def fmu_facility(facility, parameters):
    """``facility`` with the FMU's ``parameters`` (name -> value, `FMU_PARAMETERS`) applied: the soil
    factors that differ from 1 (a tilt from 0) by `soil_variant`, a payload mass that differs
    from the facility's by `with_payload_mass`."""
    unknown = sorted(set(parameters) - set(FMU_PARAMETERS))
    if unknown:
        raise ValueError(f"FMU parameters: unknown {unknown}; expected some of {sorted(FMU_PARAMETERS)}")
    soil = {name: float(value) for name, value in parameters.items()
            if name in SOIL_PARAMETERS and float(value) != FMU_PARAMETERS[name][0]}
    if soil:
        facility = soil_variant(facility, soil)
    mass = parameters.get("payload_mass")
    if mass is not None and (facility.payload is None or float(mass) != facility.payload.mass):
        facility = with_payload_mass(facility, float(mass))
    return facility


def shim_library() -> Path | None:
    """The installed FMU shim (`SHIM`), or None where it was not built. It is looked up beside this
    module, then in each ``twin/fmu`` folder on ``sys.path`` (a source tree put ahead of the
    installed package has no compiled files)."""
    folders = [Path(__file__).parent, *(Path(entry or ".") / "twin" / "fmu" for entry in sys.path)]
    return next((folder / SHIM for folder in folders if (folder / SHIM).is_file()), None)


def _with_shim(built: Path, fmu: Path, model_name: str, shim: Path):
    """Write ``fmu``: the FMU ``built`` with the shim as its linux64 binary and pythonfmu's beside it
    as `PYTHONFMU_EXPORT`, without its win64 binary."""
    ours = f"binaries/linux64/{model_name}.so"
    with zipfile.ZipFile(built) as source, zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as target:
        for item in source.infolist():
            if item.filename == ours:
                target.writestr(f"binaries/linux64/{PYTHONFMU_EXPORT}", source.read(item))
            elif not item.filename.startswith("binaries/win64/"):
                target.writestr(item, source.read(item))
        target.write(shim, ours)


def build_fmu(facility, path, *, drive: str = DEFAULT_DRIVE, outputs=None, rtol: float = 1e-6,
              model_name: str | None = None, input_derivatives: bool | None = None) -> Path:
    """Write an FMI 2.0 co-simulation FMU of ``facility`` under ``drive`` to ``path`` (``.fmu``).

    Parameters
    ----------
    facility : Facility
        The facility (with its specimen, if any), written into the FMU as a facility file.
    path : str or Path
        The FMU file; written whole or not at all.
    drive : "stroke", "servo" or "force"
        Its input (`twin.fmu.INPUTS`): ``reference_acceleration`` [m/s^2] for stroke and servo
        (linear over the step when the master gives its derivative, else followed one
        communication step late, `twin.fmu.stepper`), ``actuator_force`` [N] for force (held
        over the step).
    outputs : sequence of str, optional
        Channel names of `twin.channels.channels` (units there; the FMU's variables carry them
        in their descriptions); default `twin.fmu.default_outputs`.
    rtol : float
        The integrator's relative tolerance [-] (`twin.simulate`'s).
    model_name : str, optional
        The FMU's model name and identifier (a C identifier); default the file's name, ``path``'s
        stem with every other character an underscore.
    input_derivatives : bool, optional
        Whether the FMU takes its input's derivative (``canInterpolateInputs``; the stroke and
        servo drives, 64-bit Linux only: its binary is twin's shim, `shim_library`). Default:
        where the shim is installed, else (with a warning) not; True where it is not installed,
        or for the force drive, is an error; False: pythonfmu's binaries as they are (linux64
        and win64), the input read one step late.

    Returns
    -------
    Path of the FMU. Its parameters are `FMU_PARAMETERS` (``payload_mass`` only with a rigid
    payload). Building needs pythonfmu (``pip install twin[fmu]``).
    """
    try:
        from pythonfmu import FmuBuilder
    except ImportError:
        raise RuntimeError("twin fmu needs pythonfmu: pip install 'twin[fmu]'") from None
    if drive not in DRIVES:
        raise ValueError(f"drive = {drive!r}: expected one of {DRIVES}")
    outputs = default_outputs(facility) if outputs is None else list(outputs)
    if not outputs:
        raise ValueError("outputs: name at least one channel")
    if len(set(outputs)) != len(outputs):
        raise ValueError(f"outputs: {outputs} names a channel twice")
    input_name = INPUTS[drive][0]
    if input_name in outputs:
        raise ValueError(f"outputs: {input_name!r} is the {drive} drive's input; an FMU variable has one name")
    path = Path(path)
    if path.suffix != ".fmu":
        raise ValueError(f"{path}: an FMU's file name ends in .fmu")
    if model_name is None:
        model_name = re.sub(r"\W", "_", path.stem, flags=re.ASCII)
        model_name = model_name if re.match(r"[A-Za-z_]", model_name) else f"twin_{model_name}"
    if not re.fullmatch(r"[A-Za-z_]\w*", model_name, flags=re.ASCII):
        raise ValueError(f"model_name = {model_name!r}: must be a C identifier (letters, digits, _)")
    shim = shim_library() if input_derivatives is not False and drive != "force" else None
    if input_derivatives and shim is None:
        raise ValueError("input_derivatives: the force drive holds its input, it takes no derivative" if drive == "force"
                         else "input_derivatives: twin's FMU shim is not installed (64-bit Linux, a C compiler when "
                              "twin was installed)")
    TwinStepper(facility, drive, outputs, rtol=rtol)  # refuses what the FMU could not run, before writing
    if input_derivatives is None and shim is None and drive != "force":
        warnings.warn("twin's FMU shim is not installed: the FMU takes no input derivatives and follows "
                      f"{input_name} one communication step late", stacklevel=2)
    settings = {"drive": drive, "outputs": outputs, "rtol": float(rtol), "model_name": model_name,
                "payload_mass": None if facility.payload is None else facility.payload.mass}
    with tempfile.TemporaryDirectory(prefix="twin_fmu_") as tmp:
        folder = Path(tmp) / MODEL_FOLDER
        folder.mkdir()
        write_facility(facility, folder / "facility.toml")
        (folder / "settings.json").write_text(json.dumps(settings, indent=2), encoding="utf-8")
        script = Path(tmp) / "twin_fmu.py"
        script.write_text(_SCRIPT.format(folder=MODEL_FOLDER), encoding="utf-8")
        built = FmuBuilder.build_FMU(script, dest=Path(tmp) / "out", project_files=[folder],
                                     canHandleVariableCommunicationStepSize="false",
                                     canInterpolateInputs="true" if shim else "false")
        if shim:
            _with_shim(built, Path(tmp) / "shimmed.fmu", model_name, shim)
            built = Path(tmp) / "shimmed.fmu"
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, partial = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.close(fd)
        try:
            os.replace(built, partial)
            os.chmod(partial, 0o644)
            os.replace(partial, path)
        except BaseException:
            Path(partial).unlink(missing_ok=True)
            raise
    return path
