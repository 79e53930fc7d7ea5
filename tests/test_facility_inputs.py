"""Facilities as users give them: URDFs with a specimen's joints on the table, bundled facilities
by name, and a corpus of malformed URDFs and parameter sets that must each be a FacilityError
naming the file (or ``from_parameters``), the element or argument, and the value.
"""
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from twin import Facility, FacilityError, Limits
from twin.cli import load_facility, main
from twin.dynamics import SLIDE_INDEX, TABLE_JOINT
from twin.facility import bundled_facilities, bundled_model
from conftest import joint, link, two_storey, with_extra

BUNDLED_TOML = Path(str(bundled_model("eucentre.toml")))
BUNDLED_URDF = Path(str(bundled_model("urdf/eucentre.urdf")))
MODELS = Path(__file__).resolve().parents[1] / "models"


def facility_of(urdf_text, tmp_path) -> Facility:
    """The bundled TOML with ``urdf_text`` as its URDF, read from files."""
    urdf_path = tmp_path / "facility.urdf"
    urdf_path.write_text(urdf_text)
    return Facility.from_files(urdf_path, BUNDLED_TOML)


def test_eucentre_is_unchanged(eucentre):
    assert (eucentre.model.nq, eucentre.model.nv, eucentre.model.njoints) == (5, 4, 3)
    assert (eucentre.reaction_mass_mass, eucentre.table_mass, eucentre.total_mass) == (2178e3, 125e3, 2303e3)
    assert [eucentre.model.names[j] for j in range(1, 3)] == ["soil", "slide"]


# --------------------------------------------------------------------------- extra joints

def test_two_storey_frame_builds_with_the_masses_in_its_joints(tmp_path, eucentre):
    ma, mb = 8000.0, 5000.0
    facility = facility_of(two_storey(ma, mb), tmp_path)
    model = facility.model
    assert (model.nq, model.nv) == (7, 6)
    assert [model.joints[j].shortname() for j in range(1, model.njoints)] == \
        ["JointModelPlanar", "JointModelPX", "JointModelPX", "JointModelPX"]
    # the table keeps meaning the table body and the specimen fixed to it; the storeys add to the total
    assert (facility.table_mass, facility.payload) == (eucentre.table_mass, eucentre.payload)
    np.testing.assert_array_equal(facility.table_offset, eucentre.table_offset)
    assert facility.total_mass == eucentre.total_mass + ma + mb
    # the slide's limits are read at its own indices, not at the last joint's (whose limits are 1 m)
    assert model.idx_vs[TABLE_JOINT] == SLIDE_INDEX
    assert model.upperPositionLimit[model.idx_qs[TABLE_JOINT]] == facility.limits.stroke
    # an independent route: the mass matrix over (slide, drift_a, drift_b) of three x translations
    # in series is sums of the masses they carry (exact sums of a few floats)
    M = pin.crba(model, model.createData(), pin.neutral(model))[SLIDE_INDEX:, SLIDE_INDEX:]
    m_table = eucentre.table_mass
    expected = np.array([[m_table + ma + mb, ma + mb, mb], [ma + mb, ma + mb, mb], [mb, mb, mb]])
    np.testing.assert_allclose(M, expected, rtol=1e-14)


def test_accelerations_take_every_coordinate(tmp_path):
    facility = facility_of(two_storey(), tmp_path)
    with pytest.raises(ValueError, match=r"^q: expected 6 values \(one per Q1, Q2, Q3, Q4, Q5, Q6\), got shape \(4,\)"):
        facility.accelerations(np.zeros(4), np.zeros(4))
    assert facility.accelerations(np.zeros(6), np.zeros(6)).shape == (6,)


def test_rocking_block_on_a_revolute_joint(tmp_path):
    m, h, izz = 12000.0, 1.5, 9000.0  # block's mass [kg], centre of mass above the pivot [m], inertia [kg m^2]
    # rpy free: a half turn about x flips the joint frame, so axis 0 0 1 is the world's -z (still planar)
    urdf = with_extra(link("block", m, com=f"0 {-h} 0", inertia=(izz, izz, izz)),
                      joint("rocking", "revolute", "table", "block", xyz="1.0 0.5 0", rpy="3.141592653589793 0 0",
                            axis="0 0 1"))
    facility = facility_of(urdf, tmp_path)
    model = facility.model
    assert (model.nq, model.nv, model.joints[3].shortname()) == (6, 5, "JointModelRZ")
    # about the pivot: I + m h^2 (parallel axes)
    M = pin.crba(model, model.createData(), pin.neutral(model))
    assert M[4, 4] == pytest.approx(izz + m * h * h, rel=1e-12)


def test_a_prismatic_joint_turned_in_the_plane_builds(tmp_path):
    # rpy a quarter turn about z: the local axis 1 0 0 is the world's y, in the plane XY
    urdf = with_extra(link("mass"), joint("lift", "prismatic", "table", "mass", rpy="0 0 1.5707963267948966"))
    model = facility_of(urdf, tmp_path).model
    M = pin.crba(model, model.createData(), pin.neutral(model))
    assert M[1, 4] == pytest.approx(1000.0, rel=1e-12)  # the lifted mass couples with the world-y Q2
    assert M[0, 4] == pytest.approx(0.0, abs=1e-9)  # ... and not with Q1


# case: (elements added to the bundled URDF, expected message after "<file>: ")
REFUSED_JOINTS = {
    "continuous": ((link("block"), joint("spin", "continuous", "table", "block", axis="0 0 1")),
                   r"joint 'spin' below the table has type 'continuous' \(Pinocchio gives it two coordinates"),
    "floating below the table": ((link("block"), joint("loose", "floating", "table", "block")),
                                 r"joint 'loose' below the table has type 'floating': expected one of "
                                 r"\['prismatic', 'revolute'\]"),
    "planar below the table": ((link("block"), joint("loose", "planar", "table", "block", axis="0 0 1")),
                               r"joint 'loose' below the table has type 'planar'"),
    "joint on the reaction mass": ((link("crane"), joint("crane_rail", "prismatic", "reaction_mass", "crane")),
                                   r"joint 'crane_rail' \(type 'prismatic', parent link 'reaction_mass'\) does "
                                   r"not descend from the table"),
    "joint on the ground": ((link("crane"), joint("crane_rail", "prismatic", "ground", "crane")),
                            r"joint 'crane_rail' \(type 'prismatic', parent link 'ground'\) does not descend"),
    "prismatic along z": ((link("block"), joint("drift", "prismatic", "table", "block", axis="0 0 1")),
                          r"prismatic joint 'drift' axis = \[0.0, 0.0, 1.0\] is \[0.0, 0.0, 1.0\] in the world: "
                          r"it must lie in the plane XY"),
    "prismatic turned out of the plane": ((link("block"), joint("drift", "prismatic", "table", "block",
                                                                  rpy="1.5707963267948966 0 0", axis="0 1 0")),
                                          r"prismatic joint 'drift' axis = \[0.0, 1.0, 0.0\] is \[0.0, 0.0, 1.0\] "
                                          r"in the world"),
    "revolute about x": ((link("block"), joint("rock", "revolute", "table", "block", axis="1 0 0")),
                         r"revolute joint 'rock' axis = \[1.0, 0.0, 0.0\] is \[1.0, 0.0, 0.0\] in the world: "
                         r"it must be along z"),
    "revolute below a tilted fixed joint": ((link("plate"), link("block"),
                                             joint("tilt", "fixed", "table", "plate", rpy="0 0.5 0", limit=""),
                                             joint("rock", "revolute", "plate", "block", axis="0 0 1")),
                                            r"revolute joint 'rock' axis = \[0.0, 0.0, 1.0\] is \[0.479425538604, "
                                            r"0.0, 0.87758256189\] in the world"),
    "zero axis": ((link("block"), joint("drift", "prismatic", "table", "block", axis="0 0 0")),
                  r"joint 'drift' axis xyz = \[0.0, 0.0, 0.0\]: must be a non-zero vector"),
    "massless storey": (('<link name="block"/>', joint("drift", "prismatic", "table", "block")),
                        r"joint 'drift' moves no mass: its child link 'block' \(with the links fixed to it\) "
                        r"needs an <inertial>"),
    "no limit": ((link("block"), joint("drift", "prismatic", "table", "block", limit="")),
                 r"prismatic joint 'drift' has no <limit>"),
    "limit without velocity": ((link("block"), joint("drift", "prismatic", "table", "block",
                                                       limit='<limit lower="-1" upper="1" effort="1"/>')),
                               r"joint 'drift' <limit> has no velocity"),
    "negative velocity limit": ((link("block"), joint("drift", "prismatic", "table", "block",
                                                       limit='<limit lower="-1" upper="1" velocity="-2" effort="1"/>')),
                                r"joint 'drift' limit velocity = -2.0: must be >= 0"),
    "limits upside down": ((link("block"), joint("drift", "prismatic", "table", "block",
                                                  limit='<limit lower="1" upper="-1" velocity="2" effort="1"/>')),
                           r"joint 'drift' limit lower = 1.0 is above upper = -1.0"),
    "NaN limit": ((link("block"), joint("drift", "prismatic", "table", "block",
                                         limit='<limit lower="nan" upper="1" velocity="2" effort="1"/>')),
                  r"joint 'drift' limit lower = 'nan': expected 1 finite number"),
    "duplicate link": ((link("table"),), r"link name 'table' is used twice"),
    "duplicate joint": ((link("block"), joint("slide", "prismatic", "table", "block")),
                        r"joint name 'slide' is used twice"),
    "link with two parents": ((link("block"), joint("a", "prismatic", "table", "block"),
                               joint("b", "prismatic", "table", "block")),
                              r"link 'block' is the child of two joints, 'a' and 'b'"),
    "unknown child link": ((joint("drift", "prismatic", "table", "nothing"),),
                           r"joint 'drift' child link 'nothing' is not a link of the URDF"),
    "loop": ((link("a"), link("b"), joint("ab", "prismatic", "a", "b"), joint("ba", "prismatic", "b", "a")),
             r"the joints form a loop through link 'a'"),
    "second root": ((link("floating_part"),),
                    r"the links must form one tree whose root is the parent of the planar joint 'soil', "
                    r"'ground'; found root links \['floating_part', 'ground'\]"),
    "NaN in an origin": ((link("block"), joint("drift", "prismatic", "table", "block", xyz="0 nan 0")),
                         r"joint 'drift' origin xyz = '0 nan 0': expected 3 finite numbers"),
    "two numbers in an origin": ((link("block"), joint("drift", "prismatic", "table", "block", xyz="0 1")),
                                 r"joint 'drift' origin xyz = '0 1': expected 3 finite numbers"),
    "infinite mass": ((link("block", mass="inf"), joint("drift", "prismatic", "table", "block")),
                      r"link 'block' mass = inf: must be finite and > 0"),
    "NaN inertia": ((link("block", inertia=(10.0, "nan", 10.0)), joint("drift", "prismatic", "table", "block")),
                    r"link 'block' inertia \(ixx=10.0, iyy=nan, .*\) is not physical"),
    "inf in an inertial origin": ((link("block", com="0 inf 0"), joint("drift", "prismatic", "table", "block")),
                                  r"link 'block' inertial origin xyz = '0 inf 0': expected 3 finite numbers"),
    "link without a name": (("<link/>",), r"a <link> has no name"),
}


@pytest.mark.parametrize("case", REFUSED_JOINTS)
def test_refused_urdf_names_the_file_the_element_and_the_fault(tmp_path, capfd, case):
    elements, message = REFUSED_JOINTS[case]
    with pytest.raises(FacilityError, match=re.escape(str(tmp_path / "facility.urdf")) + ": " + message):
        facility_of(with_extra(*elements), tmp_path)
    assert capfd.readouterr().err == ""  # refused before Pinocchio (whose parser prints to stderr)


# case: (regex in the bundled URDF, replacement, expected message after "<file>: ")
REFUSED_EDITS = {
    "planar axis not z": (r'<axis xyz="0 0 1"/>', '<axis xyz="1 0 0"/>',
                          r"planar joint 'soil' axis = \[1.0, 0.0, 0.0\]: must be 0 0 1"),
    "planar joint without axis (URDF's default x)": (r'<axis xyz="0 0 1"/>', "",
                                                      r"planar joint 'soil' axis = \[1.0, 0.0, 0.0\]"),
    "slide turned": (r'(xyz="3.0 2.5 0") rpy="0 0 0"', r'\1 rpy="0 0 0.1"',
                     r"joint 'slide' origin rpy = \[0.0, 0.0, 0.1\]: must be 0 0 0"),
    "slide without limit": (r'<limit lower="-0.5".*?/>', "", r"prismatic joint 'slide' has no <limit>"),
    "negative effort": (r'effort="2207250.0"', 'effort="-1"', r"joint 'slide' limit effort = -1.0: must be >= 0"),
    "root element": (r"<robot name=\"eucentre\">(.*)</robot>", r"<model>\1</model>",
                     r"the URDF's root element is <model>, expected <robot>"),
    "planar joint on the table": (r'<parent link="ground"/>', '<parent link="specimen"/>',
                                  r"the joints form a loop through link 'reaction_mass'"),
}


@pytest.mark.parametrize("case", REFUSED_EDITS)
def test_refused_edit_of_the_bundled_urdf(tmp_path, capfd, case):
    old, new, message = REFUSED_EDITS[case]
    text = BUNDLED_URDF.read_text()
    assert len(re.findall(old, text, flags=re.S)) == 1, old
    with pytest.raises(FacilityError, match=re.escape(str(tmp_path / "facility.urdf")) + ": " + message):
        facility_of(re.sub(old, new, text, flags=re.S), tmp_path)
    assert capfd.readouterr().err == ""


# --------------------------------------------------------------------------- from_parameters

GOOD = dict(reaction_mass_mass=2e6, reaction_mass_inertia=1e8, table_mass=1e5, table_inertia=3e5,
            table_offset=(3.0, 2.5), springs=[(0.0, -2.0, np.pi / 2, 1e9)],
            dashpots=[(0.0, -2.0, 0.0, 1e7)], oil_column_stiffness=5e8, oil_column_damping=1e6,
            sensors={"A": (11.5, 2.0)}, limits=Limits(stroke=0.5))

BAD_PARAMETERS = {
    "row of three": (dict(springs=[(0, -2, 0, 1e9), (0, -2, 1e9)]),
                     r"springs\[1\] = \(0, -2, 1000000000.0\): expected 4 numbers \(x \[m\], y \[m\], "
                     r"angle \[rad\], k \[N/m\]\)"),
    "row of five": (dict(dashpots=[(0, -2, 0, 1e7, 1)]),
                    r"dashpots\[0\] = \(0, -2, 0, 10000000.0, 1\): expected 4 numbers .*c \[N s/m\]\)"),
    "text in a row": (dict(springs=[(0, "-2", 0, 1e9)]), r"springs\[0\] = \(0, '-2', 0, 1000000000.0\): expected"),
    "a row that is a number": (dict(springs=[1e9]), r"springs\[0\] = 1000000000.0: expected 4 numbers"),
    "a dict row": (dict(dashpots=[{"x": 0}]), r"dashpots\[0\] = \{'x': 0\}: expected 4 numbers"),
    "elements not a sequence": (dict(springs=5), r"springs = 5: expected a sequence of rows"),
    "NaN angle": (dict(springs=[(0, -2, float("nan"), 1e9)]),
                  r"springs\[0\] = \(0.0, -2.0, nan, 1000000000.0\): values must be finite"),
    "infinite position": (dict(dashpots=[(float("inf"), -2, 0, 1e7)]),
                          r"dashpots\[0\] = \(inf, -2.0, 0.0, 10000000.0\): values must be finite"),
    "NaN offset": (dict(table_offset=(float("nan"), 2.5)),
                   r"table_offset = \(nan, 2.5\): expected \(x, y\), two finite numbers \[m\]"),
    "offset of three": (dict(table_offset=(3.0, 2.5, 0.0)), r"table_offset = \(3.0, 2.5, 0.0\): expected \(x, y\)"),
    "offset as text": (dict(table_offset="3 2.5"), r"table_offset = '3 2.5': expected \(x, y\)"),
    "mass as text": (dict(reaction_mass_mass="2e6"), r"reaction_mass_mass = '2e6' must be a number \[kg\]"),
    "mass None": (dict(table_mass=None), r"table_mass = None must be a number \[kg\]"),
    "mass True": (dict(reaction_mass_mass=True), r"reaction_mass_mass = True must be a number \[kg\]"),
    "inertia inf": (dict(reaction_mass_inertia=float("inf")),
                    r"reaction_mass_inertia = inf must be finite and > 0"),
    "sensor NaN": (dict(sensors={"A": (float("nan"), 2.0)}),
                   r"sensors\['A'\] = \(nan, 2.0\): expected \(x, y\), two finite numbers"),
    "sensors a list": (dict(sensors=[(1.0, 2.0)]), r"sensors = \[\(1.0, 2.0\)\]: expected a mapping"),
    "sensor name": (dict(sensors={3: (1.0, 2.0)}), r"sensors: name 3 must be a str"),
    "stiffness as text": (dict(oil_column_stiffness="5e8"),
                          r"oil_column_stiffness = '5e8' must be a number \[N/m\]"),
    "gravity None": (dict(gravity=None), r"gravity = None must be a number \[m/s\^2\]"),
    "negative gravity": (dict(gravity=-9.81), r"gravity = -9.81 must be finite and >= 0"),
    "NaN damping": (dict(oil_column_damping=float("nan")), r"oil_column_damping = nan must be finite and >= 0"),
    "negative limit": (dict(limits=Limits(stroke=-0.5)), r"limits.stroke = -0.5 must be a finite number >= 0 \[m\]"),
    "limit as text": (dict(limits=Limits(velocity="fast")), r"limits.velocity = 'fast' must be a finite number"),
    "limits a dict": (dict(limits={"stroke": 0.5}), r"limits = \{'stroke': 0.5\} must be a twin.Limits"),
    "name a number": (dict(name=3), r"name = 3 must be a str"),
}


@pytest.mark.parametrize("case", BAD_PARAMETERS)
def test_bad_parameters_are_named_with_their_value(case):
    changes, message = BAD_PARAMETERS[case]
    with pytest.raises(FacilityError, match=r"^from_parameters: " + message):
        Facility.from_parameters(**{**GOOD, **changes})


def test_good_parameters_build_with_the_given_numbers():
    facility = Facility.from_parameters(**GOOD)
    assert (facility.reaction_mass_mass, facility.table_mass, facility.oil_column_stiffness) == (2e6, 1e5, 5e8)
    assert facility.sensors["A"].position == (11.5, 2.0) and facility.limits.stroke == 0.5
    np.testing.assert_array_equal(facility.table_offset, (3.0, 2.5))
    # rows as a NumPy array and integer numbers are numbers too
    same = Facility.from_parameters(**{**GOOD, "springs": np.array(GOOD["springs"]),
                                       "reaction_mass_mass": 2_000_000})
    assert same.spring_sums == facility.spring_sums and same.reaction_mass_mass == 2e6


@pytest.mark.parametrize("section, pattern", [
    ("sensors", r"\[sensors\.[A-D]\].*?(?=\n\[limits)"),
    ("soil", r"\[\[soil\.springs\]\].*?(?=# Sensor points)"),
    ("limits", r"\[limits\..*"),
])
def test_a_section_that_is_not_a_table(tmp_path, section, pattern):
    # e.g. `soil = 5` must not load as a facility without soil
    toml_path = tmp_path / "eucentre.toml"
    text = BUNDLED_TOML.read_text().replace('urdf = "urdf/eucentre.urdf"', f'urdf = "{BUNDLED_URDF}"\n{section} = 5')
    toml_path.write_text(re.sub(pattern, "", text, flags=re.S))
    with pytest.raises(FacilityError, match=re.escape(str(toml_path)) + rf": field '{section}' = 5 must be a table"):
        Facility.from_files(None, toml_path)


def test_files_that_are_not_text(tmp_path):
    toml_path, urdf_path = tmp_path / "binary.toml", tmp_path / "binary.urdf"
    toml_path.write_bytes(b'name = "\xff\xfe"\n')
    urdf_path.write_bytes(b'<robot name="\xff"/>')
    with pytest.raises(FacilityError, match=re.escape(f"{toml_path}: not a UTF-8 text file (byte 8), so not TOML")):
        Facility.from_files(None, toml_path)
    with pytest.raises(FacilityError, match=re.escape(f"{urdf_path}: not a UTF-8 text file (byte 13), so not a URDF")):
        Facility.from_files(urdf_path, BUNDLED_TOML)
    with pytest.raises(FacilityError, match=re.escape(f"{tmp_path}: cannot read the URDF file (Is a directory)")):
        Facility.from_files(tmp_path, BUNDLED_TOML)


# --------------------------------------------------------------------------- bundled facilities

def test_every_models_toml_is_a_bundled_facility():
    names = sorted(path.stem for path in MODELS.glob("*.toml"))
    assert names == bundled_facilities() and {"eucentre", "eucentre_rocking"} <= set(names)
    for name in names:
        facility = Facility.bundled(name)
        assert facility.sources["config"].endswith(f"{name}.toml")


def test_eucentre_is_the_bundled_one():
    a, b = Facility.eucentre(), Facility.from_files(None, BUNDLED_TOML)
    assert a.urdf == b.urdf and a.spring_sums == b.spring_sums and a.sources == b.sources


def test_bundled_models_are_the_checkouts_files():
    # from an install (twin.models) or a source checkout (models/): the same files either way
    assert BUNDLED_TOML.is_file() and BUNDLED_TOML.name == "eucentre.toml"
    assert BUNDLED_TOML.read_bytes() == (MODELS / "eucentre.toml").read_bytes()
    assert BUNDLED_URDF.read_bytes() == (MODELS / "urdf" / "eucentre.urdf").read_bytes()


def test_unknown_bundled_name_lists_the_available_ones():
    with pytest.raises(FacilityError, match=r"^no bundled facility 'pavia': the bundled ones are "
                                            r"eucentre, eucentre_rocking"):
        Facility.bundled("pavia")


def test_cli_loads_a_facility_by_name_or_path():
    assert load_facility("eucentre_rocking").name == Facility.bundled("eucentre_rocking").name
    assert load_facility(str(BUNDLED_TOML)).spring_sums == Facility.eucentre().spring_sums
    with pytest.raises(FacilityError, match=r"no bundled facility 'rocking': the bundled ones are eucentre, "):
        load_facility("rocking")


def test_cli_simulates_the_rocking_facility(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--facility", "eucentre_rocking", "--t-end", "0.2", "--out", str(out), "--quiet"]) == 0
    assert "non-uniform soil" in capsys.readouterr().out
    assert (out / "summary.json").is_file()


def test_cli_reports_an_unknown_facility_name(tmp_path, capsys):
    assert main(["simulate", "--facility", "rocking", "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "no bundled facility 'rocking': the bundled ones are eucentre, eucentre_rocking" in capsys.readouterr().err
