"""Ground-motion records: reading them (`twin.records.readers`) and processing them into the
reference motion the drives follow (`twin.records.processing`), their response spectra
(`twin.records.spectra`), and writing them (`twin.records.writers`). Every public name of the
four is importable from here.
"""
from .processing import (
    BASELINES,
    ReferenceMotion,
    bandpass,
    baseline_correct,
    command_reference,
    integrate,
    integrate_transfer,
    reference_motion,
    resample,
    scaled_to_pga,
)
from .readers import (
    DEFAULT_RECORD_NOTE,
    EL_CENTRO_FILE,
    G,
    MAX_GROUND_ACCELERATION,
    MIN_RECORD_DT,
    Record,
    RecordError,
    el_centro,
    read_record,
)
from .spectra import SPECTRUM_DAMPING, response_spectrum
from .writers import at2_text, csv_text, write_at2, write_csv

__all__ = [
    "BASELINES", "SPECTRUM_DAMPING", "DEFAULT_RECORD_NOTE", "EL_CENTRO_FILE", "G", "MAX_GROUND_ACCELERATION",
    "MIN_RECORD_DT", "Record", "RecordError", "ReferenceMotion", "bandpass", "baseline_correct", "command_reference",
    "el_centro", "integrate", "integrate_transfer", "read_record", "reference_motion", "resample", "response_spectrum",
    "scaled_to_pga", "at2_text", "csv_text", "write_at2", "write_csv",
]
