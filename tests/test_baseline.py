"""Records as users give them: ``baseline=None`` drives with the record exactly as given, against an
independent reference (the rigid-body Lagrange model of `twin.analytic.rigid_body`, SymPy-derived,
no Pinocchio) driven by the raw record; and the drives refuse what they cannot do."""
import numpy as np
import pytest

import twin
from conftest import record_head
from twin.analytic import TwoBodyParameters, integrate, rigid_body

# The twin at its default rtol 1e-6 against a reference at rtol 1e-11 (DOP853): the twin's own
# integration error, measured 0.86e-6 of the peak (Q1), 0.69e-6 (Q3), 0.63e-6 (Q4) on the whole
# El Centro record, the same on its first 10 s (used here: the reference's pure-Python right-hand
# side costs ~0.45 s of CPU per second of record); the baseline correction alone changes the
# response by 1.5e-5 of the peak on the whole record, 5e-3 on 15 s, 5e-2 on 10 s (measured), so
# a run that still corrected the record fails by far more than the 5x asserted.
BAR = 1e-6


@pytest.fixture(scope="module")
def raw_reference(eucentre):
    record = record_head(10.0)
    params = TwoBodyParameters.from_facility(eucentre)
    force = eucentre.table_mass * record.acc  # the force drive's F = m_II a(t), linear between samples

    def accelerations(t, q, qd):
        return rigid_body.accelerations(params, q, qd, float(np.interp(t, record.t, force)))

    q_eq = twin.static_equilibrium(eucentre)
    scale = np.array([1e-6, 1e-6, 1e-7, 1e-4, 1e-4, 1e-4, 1e-5, 1e-2])
    q, _, _ = integrate(accelerations, record.t, q_eq, np.zeros(4), rtol=1e-11, atol=1e-11 * scale)
    return record, q, q_eq


def errors(result, reference, q_eq):
    peak = np.abs(reference - q_eq).max(axis=0)
    return np.abs(result.q - reference).max(axis=0)[[0, 2, 3]] / peak[[0, 2, 3]]


def test_force_drive_with_the_raw_record_matches_the_reference(eucentre, raw_reference):
    record, reference, q_eq = raw_reference
    raw = twin.simulate(eucentre, record, drive="force", baseline=None)
    np.testing.assert_array_less(errors(raw, reference, q_eq), BAR)
    assert np.array_equal(raw.reference_acceleration, record.acc)
    corrected = twin.simulate(eucentre, record, drive="force")
    assert errors(corrected, reference, q_eq).max() > 5 * BAR


def test_stroke_drive_with_a_mean_stroke(eucentre):
    # a constant acceleration: the reference stroke a t^2 / 2 as given, not detrended
    record = twin.Record(dt=0.01, acc=np.full(201, 0.05), name="ramp")
    raw = twin.simulate(eucentre, record, baseline=None)
    np.testing.assert_allclose(raw.reference_stroke, 0.5 * 0.05 * record.t ** 2, rtol=1e-12, atol=1e-15)
    assert raw.q[-1, 3] == pytest.approx(0.5 * 0.05 * 2.0 ** 2, rel=0.02)
    assert abs(twin.simulate(eucentre, record).reference_stroke[-1]) < 1e-9  # the correction ends at rest


def test_stroke_drive_needs_an_oil_column(eucentre):
    loose = eucentre.modified(oil_column_stiffness=0.0, note="no oil column")
    with pytest.raises(ValueError, match=r"drive = 'stroke': .* has oil_column_stiffness = 0.0 N/m; the stroke "
                                         r"drive needs > 0 \(the oil column is what connects the piston to the table\)"):
        twin.simulate(loose, record_head(1.0))
    assert np.isfinite(twin.simulate(loose, record_head(0.5), drive="force").q).all()


def test_a_scale_beyond_any_ground_motion_is_refused(eucentre):
    with pytest.raises(twin.RecordError, match=r"^scale = 200.0: Imperial Valley-02.* scaled reaches 550.7 m/s\^2 "
                                               r"\(56.2 g\), beyond any ground motion \(at most 50 g\)"):
        twin.simulate(eucentre, twin.el_centro(), scale=200.0)


def test_an_unknown_baseline_is_refused(eucentre):
    with pytest.raises(ValueError, match=r"baseline='linear' must be one of 'polynomial', None"):
        twin.simulate(eucentre, record_head(1.0), baseline="linear")
