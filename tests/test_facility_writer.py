"""`twin.facility.write_facility`: a facility written as a facility file reads back (through the
independent route of `Facility.from_files`, the loader) as the same facility, field by field and
in Pinocchio's model, bit for bit, and runs the same; the originals' sources are kept; what the
file cannot say is refused, naming the field, with nothing written."""
import math
import re
from pathlib import Path

import numpy as np
import pytest

import twin
from twin.analysis.calibration import soil_variant, specimen_variant
from twin.facility import facility_file_writers, write_facility
from twin.files import read_toml, write_together
from twin.specimens import read_specimen, with_payload_mass

from conftest import record_head

MODELS = Path(__file__).resolve().parents[1] / "models"
FRAME = MODELS / "specimens" / "three_storey_frame.toml"


def same_element(a, b) -> bool:
    def same(x, y):
        return np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y

    return type(a) is type(b) and all(same(getattr(a, k), getattr(b, k)) for k in a.__dataclass_fields__)


def assert_same_facility(a, b):
    """Every field of the two facilities, and their Pinocchio models, equal exactly."""
    assert (a.name, a.urdf, a.oil_column_stiffness, a.oil_column_damping, a.gravity) == \
        (b.name, b.urdf, b.oil_column_stiffness, b.oil_column_damping, b.gravity)
    for kind in ("springs", "dashpots"):
        x, y = getattr(a, kind), getattr(b, kind)
        for field in ("position", "angle", "coefficient"):
            assert np.array_equal(getattr(x, field), getattr(y, field)), (kind, field)
    assert dict(a.sensors) == dict(b.sensors) and a.limits == b.limits and a.payload == b.payload
    assert a.structure == b.structure and a.servo == b.servo
    assert len(a.joint_elements) == len(b.joint_elements) and all(map(same_element, a.joint_elements, b.joint_elements))
    ma, mb = a.model, b.model
    assert (ma.njoints, ma.nq, ma.nv, list(ma.names)) == (mb.njoints, mb.nq, mb.nv, list(mb.names))
    for j in range(ma.njoints):
        ia, ib = ma.inertias[j], mb.inertias[j]
        assert ia.mass == ib.mass and np.array_equal(ia.lever, ib.lever) and np.array_equal(ia.inertia, ib.inertia)
        assert np.array_equal(ma.jointPlacements[j].homogeneous, mb.jointPlacements[j].homogeneous)
    for limit in ("lowerPositionLimit", "upperPositionLimit", "velocityLimit", "effortLimit"):
        assert np.array_equal(getattr(ma, limit), getattr(mb, limit))
    assert np.array_equal(ma.gravity.vector, mb.gravity.vector)
    assert [f.name for f in ma.frames] == [f.name for f in mb.frames]
    for fa, fb in zip(ma.frames, mb.frames):
        assert np.array_equal(fa.placement.homogeneous, fb.placement.homogeneous) and fa.inertia.mass == fb.inertia.mass


def round_trip(facility, folder, name="facility"):
    path = write_facility(facility, folder / f"{name}.toml")
    assert path == folder / f"{name}.toml" and (folder / f"{name}.urdf").exists()
    back = twin.Facility.from_files(None, path)
    assert_same_facility(facility, back)
    return back, read_toml(path, "written file")


@pytest.fixture(scope="module")
def frame_facility():
    return twin.Facility.eucentre().with_specimen(read_specimen(FRAME))


def sources_and_values(config):
    """dotted key -> (value, source) of every table with a source in a facility file."""
    out = {}

    def walk(node, where):
        if isinstance(node, dict):
            if "source" in node:
                out[where] = ({k: v for k, v in node.items() if k != "source"}, node["source"])
            for key, value in node.items():
                walk(value, f"{where}.{key}" if where else key)
        elif isinstance(node, list):
            for i, value in enumerate(node):
                walk(value, f"{where}[{i}]")

    walk(config, "")
    return out


@pytest.mark.parametrize("name", ["eucentre", "eucentre_rocking"])  # with [servo], without
def test_a_bundled_facility_reads_back_with_its_sources(name, tmp_path):
    facility = twin.Facility.bundled(name)
    back, written = round_trip(facility, tmp_path)
    assert (back.servo is not None) == (name == "eucentre")
    original = read_toml(MODELS / f"{name}.toml", "bundled file")
    theirs, ours = sources_and_values(original), sources_and_values(written)
    assert set(ours) == set(theirs)
    for key, (value, source) in theirs.items():  # the same numbers (as floats) and sources
        assert ours[key][1] == source, key
        assert ours[key][0] == value, key
    assert "written by twin" not in (tmp_path / "facility.toml").read_text().split("\nname =")[1]
    # written again from what was read back: the same text (the sources stay)
    write_facility(back, tmp_path / "again.toml")
    assert (tmp_path / "again.toml").read_text().replace("again.urdf", "facility.urdf").split("\nname =")[1] == \
        (tmp_path / "facility.toml").read_text().split("\nname =")[1]


def test_the_live_twins_facility_soil_variant_with_tilt_and_payload_mass(tmp_path):
    nominal = twin.Facility.eucentre()
    values = {"stiffness_tilt": 0.3, "damping_tilt": -0.2, "vertical_stiffness": 1.1, "horizontal_damping": 0.9,
              "oil_column_damping": 0.8}
    facility = with_payload_mass(soil_variant(nominal, values), 42e3)
    back, written = round_trip(facility, tmp_path)
    assert back.payload.mass == 42e3 and back.table_mass == facility.table_mass
    original = read_toml(MODELS / "eucentre.toml", "bundled file")
    # unchanged values keep their sources; the changed ones say who wrote them, both changes and
    # the original's source
    assert written["gravity"]["source"] == original["gravity"]["source"]
    assert written["soil"]["springs"][0]["source"] == original["soil"]["springs"][0]["source"]
    column = "oil_column_stiffness"
    assert written["actuator"][column]["source"] == original["actuator"][column]["source"]
    for changed in (written["soil"]["springs"][1], written["soil"]["dashpots"][0], written["soil"]["dashpots"][1],
                    written["actuator"]["oil_column_damping"]):
        assert re.match(r"written by twin \S+ from EUCENTRE .*soil_variant.*; then payload mass 42000\.0 kg",
                        changed["source"])
    assert written["soil"]["springs"][1]["source"].endswith(original["soil"]["springs"][1]["source"])
    assert written["sensors"]["A"]["source"] == original["sensors"]["A"]["source"]
    # the URDF is the changed one, beside the file
    assert (tmp_path / "facility.urdf").read_text() == facility.urdf != nominal.urdf


def test_a_two_body_facility_from_parameters(tmp_path):
    facility = twin.Facility.from_parameters(3e5, 2e7, 6e4, 1e5, (0.5, 1.5), springs=[(-3.0, -1.0, 0.0, 1e8),
                                             (3.0, -2.0, math.pi / 2, 2e8), (1.0, -2.0, 1.2345, 5e7)],
                                             dashpots=[(0.0, -1.0, 0.0, 1e6)], oil_column_stiffness=1e8,
                                             sensors={"top": (1.0, 2.0), "B_2": (-1.0, 0.5)},
                                             name='a "two-body" table ü')
    _, written = round_trip(facility, tmp_path)
    assert written["gravity"]["source"].endswith("from a \"two-body\" table ü: generated by Facility.from_parameters")
    assert written["soil"]["springs"][0]["angle_deg"][1] == 90.0


def test_frame_and_pier_specimens(frame_facility, tmp_path):
    back, written = round_trip(frame_facility, tmp_path, "frame")
    assert back.payload is None and back.structure.hysteresis is not None
    assert written["specimen"]["kind"] == "shear_frame"
    # the URDF beside it is the one the frame is mounted on: a massless 'specimen' link
    assert "floor_1" not in (tmp_path / "frame.urdf").read_text()
    variant = specimen_variant(frame_facility, {"specimen_stiffness": 0.8, "specimen_damping_ratio": 0.03,
                                                "vertical_stiffness": 1.2})
    round_trip(variant, tmp_path, "variant")
    pier = twin.Facility.eucentre().with_specimen(twin.Cantilever(3e4, 4.0, 5e7, 0.05, inertia=2e4,
                                                                  hysteresis=twin.BoucWen(0.05, 2.0, 300.0, 100.0)))
    round_trip(pier, tmp_path, "pier")


def test_the_written_facility_runs_the_same(frame_facility, tmp_path):
    record = record_head(1.5)
    variant = with_payload_mass(soil_variant(twin.Facility.eucentre(), {"stiffness_tilt": 0.4}), 3e4)
    for name, facility in (("variant", variant), ("frame", frame_facility)):
        back = twin.Facility.from_files(None, write_facility(facility, tmp_path / f"{name}.toml"))
        first, second = twin.simulate(facility, record, scale=3.0), twin.simulate(back, record, scale=3.0)
        for key, (values, _) in first.channels().items():
            assert np.array_equal(values, second.channels()[key][0]), (name, key)


def unreachable_angle() -> float:
    """An angle [rad] that no float in degrees maps to under math.radians (searched +-64 ulps
    about math.degrees of it)."""
    for k in range(1000):
        angle = 0.3 + 1e-3 * k
        low = high = math.degrees(angle)
        candidates = [low]
        for _ in range(64):
            low, high = math.nextafter(low, -math.inf), math.nextafter(high, math.inf)
            candidates += [low, high]
        if all(math.radians(c) != angle for c in candidates):
            return angle
    raise AssertionError("no unreachable angle found")


def two_body(**changes):
    base = dict(springs=[(0.0, -1.0, 0.0, 1e8)], dashpots=[], name="small")
    base.update(changes)
    return twin.Facility.from_parameters(3e5, 2e7, 6e4, 1e5, (0.0, 1.0), **base)


def refused_cases():
    eucentre = twin.Facility.eucentre()
    law = twin.BoucWen(0.1, 1.0, 25.0, 25.0)
    frame = twin.ShearFrame((1e4, 1e4), (2e7, 2e7), 0.02, hysteresis=(law, twin.BoucWen(0.2, 1.0, 25.0, 25.0)))
    gains = twin.ServoGains(displacement=2.0, velocity=0.0, acceleration=0.0, pressure=-1e-9)
    pier = eucentre.with_specimen(twin.Cantilever(3e4, 4.0, 5e7, 0.05))
    return {
        "joint_elements": eucentre.modified(joint_elements=(twin.JointSpringDashpot("slide", 1e6),), note="a spring"),
        r"springs\[1\]: angle": two_body(springs=[(0.0, -1.0, 0.0, 1e8), (2.0, -2.0, unreachable_angle(), 1e8)]),
        "servo.pressure_gain": eucentre.modified(servo=eucentre.servo.with_gains(gains), note="gains"),
        "limits.stroke": two_body(limits=twin.Limits(stroke=0.5)),
        "specimen.hysteresis": eucentre.with_specimen(frame),
        r"structure\b": pier.modified(urdf=pier.urdf.replace('rpy="0 0 0"', 'rpy="0 0 0" ', 1),
                                      note="the same URDF in another text"),
    }


@pytest.mark.parametrize("field", list(refused_cases()))
def test_what_the_file_cannot_say_is_refused_with_nothing_written(field, tmp_path):
    facility = refused_cases()[field]
    with pytest.raises(twin.FacilityError, match=rf"write_facility {re.escape(str(tmp_path))}.*{field}"):
        write_facility(facility, tmp_path / "out" / "facility.toml")
    assert not (tmp_path / "out").exists()


def test_both_files_or_neither(tmp_path):
    writers = facility_file_writers(twin.Facility.eucentre(), tmp_path / "facility.toml")
    assert list(writers) == [tmp_path / "facility.toml", tmp_path / "facility.urdf"]

    def broken(f):
        raise OSError("disk full")

    with pytest.raises(OSError):
        write_together({**writers, tmp_path / "facility.urdf": broken})
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(twin.FacilityError, match="ends in .urdf"):
        write_facility(twin.Facility.eucentre(), tmp_path / "facility.urdf")
