"""Ground-motion records: reading them (`twin.records.readers`) and processing them into the
reference motion the drives follow (`twin.records.processing`). Every public name of both is
importable from here.
"""
from .processing import (
    BASELINES,
    ReferenceMotion,
    bandpass,
    baseline_correct,
    integrate,
    reference_motion,
    resample,
    response_spectrum,
    scaled_to_pga,
)
from .readers import (
    DEFAULT_RECORD_NOTE,
    EL_CENTRO_FILE,
    G,
    MAX_GROUND_ACCELERATION,
    Record,
    RecordError,
    el_centro,
    read_record,
)

__all__ = [
    "BASELINES", "DEFAULT_RECORD_NOTE", "EL_CENTRO_FILE", "G", "MAX_GROUND_ACCELERATION", "Record",
    "RecordError", "ReferenceMotion", "bandpass", "baseline_correct", "el_centro", "integrate",
    "read_record", "reference_motion", "resample", "response_spectrum", "scaled_to_pga",
]
