"""The energy audit of every run: the balance closes to the integrator's tolerance, and an
audit that lost a term would not.

The balance (T + V)(t) - (T + V)(0) = W_g + W_a - D is a second route to the same motion: T and
gravity's potential come from Pinocchio's energy algorithms at the samples, V in closed form,
W_a and D from the kernels' quadrature of the powers along their steps. Its residual is the
integration error: measured 5e-7 (stroke drive) and 5.6e-6 (force drive) of the largest energy
flow on EUCENTRE at rtol 1e-6, falling with rtol.
"""
import numpy as np
import pytest

import twin
from conftest import record_head
from test_kernel import storey_facility


@pytest.fixture(scope="module")
def el_centro_runs(eucentre):
    return {drive: twin.simulate(eucentre, twin.el_centro(), drive=drive) for drive in ("stroke", "force")}


@pytest.mark.parametrize("drive", ["stroke", "force"])
def test_balance_closes_on_el_centro(el_centro_runs, drive):
    audit = el_centro_runs[drive].energy
    assert audit.closes
    # integration error, not a loose tolerance: 3.6-10 times the measured share of the largest flow
    assert audit.max_residual < {"stroke": 5e-6, "force": 2e-5}[drive] * audit.scale
    # the soil's dashpots dissipate what the actuator puts in, to within what is left moving
    assert audit.soil_dashpots[-1] > 0.9 * audit.actuator_work[-1] > 0
    assert np.all(np.diff(audit.soil_dashpots) >= -1e-9 * audit.scale)  # dissipation never returns


def test_residual_falls_with_the_tolerance(eucentre):
    record = record_head(6.0)
    residuals = [twin.simulate(eucentre, record, rtol=rtol).energy for rtol in (1e-5, 1e-8)]
    loose, tight = (a.max_residual / a.scale for a in residuals)
    assert tight < 1e-2 * loose  # fifth order: ~1000x for 1000x in rtol


def test_an_audit_missing_a_term_does_not_close(el_centro_runs):
    result = el_centro_runs["stroke"]
    audit = result.energy
    # the same run with the dashpots' dissipation left out of the audit
    energy = np.column_stack([audit.actuator_work, 0 * audit.soil_dashpots, audit.joint_dashpots,
                              audit.hysteresis] + [np.zeros_like(audit.hysteresis)] * 5)
    mechanical = np.column_stack([audit.kinetic, -audit.gravity_work])
    broken = twin.energy.energy_audit(result.facility, result.q, energy, mechanical, 1e-6)
    assert not broken.closes and broken.max_residual > 0.5 * audit.soil_dashpots[-1]


def test_joint_elements_and_hysteresis_close_too(eucentre):
    result = twin.simulate(storey_facility(eucentre), twin.el_centro(), drive="force", t_end=6.0)
    audit = result.energy
    assert audit.closes and audit.max_residual < 2e-5 * audit.scale
    assert audit.joint_dashpots[-1] > 0 and audit.hysteresis[-1] > 0


def test_a_balance_that_does_not_close_warns_and_is_flagged(eucentre, monkeypatch):
    monkeypatch.setattr(twin.energy, "ENERGY_TOLERANCE", 0.0)
    monkeypatch.setattr(twin.energy, "ROUND_OFF", 0.0)
    with pytest.warns(RuntimeWarning, match="energy balance of this run does not close"):
        result = twin.simulate(eucentre, record_head(1.0))
    summary = result.summary()["energy"]
    assert summary["closes"] is False and summary["max_residual_J"] > 0


def test_histories_that_are_not_an_integration_carry_no_audit(eucentre, capsys):
    """`Result.of_run` without the kernels' powers: ``energy`` is None, and the summary and the
    text say there is no audit instead of one that does not close."""
    import dataclasses

    from twin.drive import make_drive
    from twin.energy import NO_AUDIT, audit_text
    from twin.results import Result

    record = record_head(0.5)
    run = twin.simulate(eucentre, record)
    assert run.energy is not None and run.summary()["energy"]["closes"]
    rebuilt = Result.of_run(eucentre, record, make_drive(eucentre, record), scale=1.0, t=run.t, q=run.q, qd=run.qd,
                            qdd=run.qdd, actuator_force=run.actuator_force, equilibrium=run.equilibrium,
                            internal=run.internal, stats={"rtol": 1e-6})
    assert rebuilt.energy is None and rebuilt.summary()["energy"] == NO_AUDIT == "no energy audit (not an integration)"
    assert audit_text(rebuilt.energy) == NO_AUDIT and audit_text(run.energy) == run.energy.format()
    np.testing.assert_array_equal(rebuilt.table_acceleration, run.table_acceleration)
    assert dataclasses.replace(run, energy=None).summary()["energy"] == NO_AUDIT


def test_old_specimen_names_warn_and_name_the_new_ones(eucentre):
    with pytest.warns(DeprecationWarning, match="use Facility.payload"):
        assert eucentre.specimen == eucentre.payload
    assert isinstance(eucentre.payload, twin.PayloadInertia) and twin.Specimen is twin.PayloadInertia
    run = twin.simulate(eucentre, record_head(0.1))
    with pytest.warns(DeprecationWarning, match="use Result.specimen_response"):
        assert run.specimen is run.specimen_response is None
