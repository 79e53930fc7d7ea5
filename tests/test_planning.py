"""Tests of twin.planning: the payload variant of a facility, the force-drive scale, plan()
and its largest admissible scale; and the non-uniform soil file models/eucentre_rocking.toml."""
from importlib import resources

import numpy as np
import pytest

import twin
from conftest import record_head
from twin.drive import make_drive
from twin.facility import FacilityError, bundled_model
from twin.planning import Payload, actuator_force_scale, facility_with_payload, plan


@pytest.fixture(scope="module")
def short_record():
    """The first 8 s of El Centro (the strong motion starts at ~1.5 s)."""
    return record_head(8)


def test_the_bundled_payload_rebuilt_from_its_description_is_the_bundled_facility(eucentre):
    # the paper's 60 t block of 2.4 m cubes, 1.2 m centre of mass: the URDF edit must give
    # back the bundled URDF's own masses, inertias and centres of gravity
    variant = facility_with_payload(eucentre, Payload(60e3, 1.2, (2.4, 2.4)))
    assert variant.table_mass == eucentre.table_mass
    assert variant.table_inertia == pytest.approx(eucentre.table_inertia, rel=1e-9)
    np.testing.assert_allclose(variant.table_offset, eucentre.table_offset, rtol=1e-12)
    assert variant.payload == eucentre.payload
    assert variant.spring_sums == eucentre.spring_sums and variant.limits == eucentre.limits


def test_a_new_payload_moves_the_centre_of_gravity_as_the_lever_rule_says(eucentre):
    mass, height, (fx, fz) = 30e3, 2.0, (3.0, 2.0)
    variant = facility_with_payload(eucentre, Payload(mass, height, (fx, fz)))
    table = 65e3
    table_cg_y, plate_y = 2.5, 3.0  # URDF: table CG 2.5 m above the reaction mass's, plate 0.5 m higher
    cg_y = (table * table_cg_y + mass * (plate_y + height)) / (table + mass)
    assert variant.table_mass == table + mass
    assert variant.table_offset[1] == pytest.approx(cg_y, rel=1e-12)
    # parallel axes: table's own 270833.333 + block (fx^2 + (2h)^2) m / 12 + both about the joint CG
    own = 270833.333 + mass * (fx**2 + (2 * height) ** 2) / 12
    steiner = table * (table_cg_y - cg_y) ** 2 + mass * (plate_y + height - cg_y) ** 2
    assert variant.table_inertia == pytest.approx(own + steiner, rel=1e-9)
    assert eucentre.table_mass == 125e3  # the original is untouched


def test_payload_rejects_bad_values():
    with pytest.raises(FacilityError, match="height"):
        Payload(1e3, -1.0)
    with pytest.raises(FacilityError, match=r"footprint\[1\]"):
        Payload(1e3, 1.0, (1.0, 0.0))


def test_facility_without_specimen_link_is_refused():
    bare = twin.Facility.from_parameters(1e6, 1e7, 1e5, 1e5, springs=[(0, -1, 0, 1e9)])
    with pytest.raises(FacilityError, match="specimen"):
        facility_with_payload(bare, Payload(1e3, 1.0))


def test_actuator_force_scale_is_exact_for_the_force_drive(eucentre, short_record):
    # independent route: the drive module's own command at that scale
    scale = actuator_force_scale(eucentre, short_record, 1.5e6)
    drive = make_drive(eucentre, short_record, "force", scale=scale)
    assert np.abs(drive.command).max() == pytest.approx(1.5e6, rel=1e-12)


@pytest.mark.parametrize("drive", ["stroke", "force"])
def test_plan_finds_the_largest_admissible_scale(eucentre, short_record, drive):
    result = plan(eucentre, short_record, drive=drive, scale=1.0)
    names = [d.name for d in result.demands]
    assert names[:5] == ["stroke", "velocity", "acceleration", "actuator_force", "overturning_moment"]
    assert all(d.passed is None for d in result.demands[5:])  # reaction mass: no limit stated
    # checked on a fresh run at the answer, through Result.limit_checks: the governing demand
    # sits within plan's tolerance (1e-3) below its capacity, every other one is inside
    run = twin.simulate(eucentre, short_record, drive=drive, scale=result.max_scale)
    ratios = {c.name: c.demand / c.capacity for c in run.limit_checks()}
    assert max(ratios.values()) <= 1.0
    assert ratios[result.governing] == pytest.approx(1.0, abs=1e-3)
    assert result.runs <= 4  # near-linear: the proportional guess is nearly exact
    # and the reported demands are those of the requested scale
    base = twin.simulate(eucentre, short_record, drive=drive, scale=1.0)
    assert result.demands[0].demand == pytest.approx(np.abs(base.q[:, 3]).max(), rel=1e-12)
    text = result.format()
    assert "largest admissible scale" in text and result.governing in text and "no limit" in text


def test_stroke_demand_is_linear_in_scale(eucentre, short_record):
    # the reference stroke is linear in the scale, and the table follows it: doubling the
    # scale doubles the stroke demand to the response's nonlinearity (Q3 ~ 1e-5) and the tiny
    # static offset of Q4 at the equilibrium
    one = plan(eucentre, short_record, scale=1.0, find_max_scale=False)
    two = plan(eucentre, short_record, scale=2.0, find_max_scale=False)
    assert two.demands[0].demand == pytest.approx(2 * one.demands[0].demand, rel=1e-3)
    assert one.max_scale is None and one.runs == 1


def test_rocking_soil_keeps_the_lumped_averages_and_adds_only_k23():
    with resources.as_file(bundled_model("eucentre_rocking.toml")) as path:
        rocking = twin.Facility.from_files(None, path)
    uniform = twin.Facility.eucentre()
    for sums in ("spring_sums", "dashpot_sums"):
        a = getattr(rocking, sums).lumped_matrix()
        b = getattr(uniform, sums).lumped_matrix()
        changed = np.zeros((3, 3), dtype=bool)
        changed[1, 2] = changed[2, 1] = True
        np.testing.assert_allclose(a[~changed], b[~changed], rtol=1e-12, atol=1e-6 * abs(b).max())
        # the first moment sum k_v x_v of w(x) = 1 + 0.5 x / 11 m on twelve bays x = -11..11 m:
        # (K_v / 12) (0.5 / 11) sum x^2, K_v the vertical total, sum x^2 = 572 m^2
        vertical = getattr(uniform, "springs" if sums == "spring_sums" else "dashpots")
        total = vertical.coefficient[np.isclose(vertical.angle, np.pi / 2)].sum()
        assert a[1, 2] == pytest.approx(total / 12 * 0.5 / 11 * 572.0, rel=1e-12)
    for elements in ("springs", "dashpots"):
        for kind in (0.0, np.pi / 2):
            pick = lambda f: getattr(f, elements).coefficient[np.isclose(getattr(f, elements).angle, kind)]
            assert pick(rocking).sum() == pytest.approx(pick(uniform).sum(), rel=1e-12)


def test_plan_takes_the_shared_budget_and_tolerance_names(eucentre, short_record):
    with pytest.warns(DeprecationWarning, match="tolerance= is deprecated; use tol="):
        with pytest.raises(ValueError, match=r"plan: tol = 0.7 must be in \(0, 0.5\)"):
            twin.plan(eucentre, short_record, tolerance=0.7)
    with pytest.raises(ValueError, match="plan: max_iterations = 0 must be an integer >= 1"):
        twin.plan(eucentre, short_record, max_iterations=0)
    with pytest.warns(DeprecationWarning, match="max_runs= is deprecated; use max_iterations="):
        with pytest.raises(ValueError, match="plan: max_iterations = 0"):
            twin.plan(eucentre, short_record, max_runs=0)
