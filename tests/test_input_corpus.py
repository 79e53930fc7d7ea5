"""A corpus of malformed inputs: specimen files, `[servo]` tables, measurement CSVs and CLI
options. Each is refused with exit 2 (the CLI) or the API's exception, a message naming the
file and the field, row, column or option with the offending value, no traceback and nothing
written; or, where a user expects it to read (a BOM, CRLF, ``;``, trailing commas), it gives
the numbers of the clean file."""
import math
import re
from pathlib import Path

import numpy as np
import pytest

import twin
from conftest import record_head
from twin.cli import main
from twin.errors import FacilityError
from twin.measurements import MeasurementError, read_measurements
from twin.records import RecordError, at2_text, read_record
from twin.specimens import read_specimen

MODELS = Path(__file__).resolve().parent.parent / "models"
FRAME = (MODELS / "specimens" / "three_storey_frame.toml").read_text()
EUCENTRE = (MODELS / "eucentre.toml").read_text().replace(
    'urdf = "urdf/eucentre.urdf"', f'urdf = "{(MODELS / "urdf" / "eucentre.urdf").as_posix()}"')
LNEC = (MODELS / "lnec_st1d.toml").read_text()  # a rigid foundation: no URDF, a linear valve, its gain in V/cm


def run_cli(argv, capsys):
    """``twin argv`` in-process: (exit code, stderr); argparse's refusals exit through SystemExit."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exit_:
        code = exit_.code
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return code, err


def assert_refused(code, err, *fragments):
    assert code == 2, err
    for fragment in fragments:
        assert fragment in err, f"{fragment!r} not in {err!r}"


def assert_nothing_in(folder):
    folder = Path(folder)
    assert not folder.exists() or not any(folder.iterdir()), sorted(folder.iterdir())


def assert_file_refused(path, read, error, fragments, argv, capsys):
    """``read(path)`` raises ``error`` naming the file and ``fragments``; so does the command
    ``twin argv`` (its --out, the last argument, left empty)."""
    with pytest.raises(error) as raised:
        read(path)
    message = str(raised.value)
    assert str(path) in message and all(f in message for f in fragments), message
    code, err = run_cli(argv, capsys)
    assert_refused(code, err, str(path), *fragments)
    assert_nothing_in(argv[-1])


@pytest.fixture(scope="module")
def short_record(tmp_path_factory):
    """A 2 s head of El Centro as an AT2 file."""
    path = tmp_path_factory.mktemp("record") / "short.AT2"
    path.write_text(at2_text(record_head(2.0)))
    return path


# --------------------------------------------------------------------------- specimen files

def frame(old, new):
    assert old in FRAME, old
    return FRAME.replace(old, new)


PIER = """[specimen]
kind = "cantilever"
mass = { value = 20e3, unit = "kg" }
height = { value = 4.0, unit = "m" }
stiffness = { value = 5e8, unit = "N m/rad" }
damping_ratio = { value = 0.02, unit = "-" }
"""

SPECIMENS = {
    "no specimen table": ("[structure]\nkind = 'shear_frame'\n", ("no [specimen] table",)),
    "specimen not a table": ("specimen = 3\n", ("[specimen]",)),
    "unknown kind": (frame('kind = "shear_frame"', 'kind = "tower"'), ("specimen.kind", "'tower'")),
    "missing kind": (frame('kind = "shear_frame"\n', ""), ("specimen.kind", "None")),
    "missing masses": (frame('masses = { value = [20e3, 20e3, 15e3], unit = "kg" }\n', ""), ("specimen.masses",)),
    "missing damping": (frame('damping_ratio = { value = 0.02, unit = "-" }\n', ""), ("specimen.damping_ratio",)),
    "extra key": (frame("[specimen.hysteresis]", 'colour = "red"\n[specimen.hysteresis]'), ("specimen.colour",)),
    "typo of a key": (frame("stiffnesses =", "stifnesses ="), ("specimen.stifnesses",)),
    "masses in tonnes": (frame('15e3], unit = "kg"', '15e3], unit = "t"'), ("specimen.masses.unit", "'t'", "'kg'")),
    "stiffness a mass": (frame('2.0e7], unit = "N/m"', '2.0e7], unit = "kg"'), ("specimen.stiffnesses.unit", "'kg'")),
    "heights in mm": (frame('9.0], unit = "m"', '9.0], unit = "mm"'), ("specimen.heights.unit", "'mm'")),
    "no unit": (frame('value = 0.02, unit = "-"', "value = 0.02"), ("specimen.damping_ratio.unit", "None")),
    "bare number": (frame('damping_ratio = { value = 0.02, unit = "-" }', "damping_ratio = 0.02"),
                    ("specimen.damping_ratio", "'value'")),
    "no value": (frame('damping_ratio = { value = 0.02, unit = "-" }', 'damping_ratio = { unit = "-" }'),
                 ("specimen.damping_ratio", "'value'")),
    "text masses": (frame("[20e3, 20e3, 15e3]", '"heavy"'), ("[specimen] masses =", "'heavy'")),
    "text in masses": (frame("[20e3, 20e3, 15e3]", '[20e3, "x", 15e3]'), ("[specimen] masses =", "'x'")),
    "text damping": (frame("value = 0.02", 'value = "0.02"'), ("[specimen] damping_ratio =", "'0.02'")),
    "boolean damping": (frame("value = 0.02", "value = true"), ("[specimen] damping_ratio =", "True")),
    "nan mass": (frame("[20e3, 20e3, 15e3]", "[20e3, nan, 15e3]"), ("[specimen] masses =", "nan")),
    "inf stiffness": (frame("[3.0e7, 2.5e7, 2.0e7]", "[3.0e7, inf, 2.0e7]"), ("[specimen] stiffnesses =", "inf")),
    "negative mass": (frame("[20e3, 20e3, 15e3]", "[20e3, -20e3, 15e3]"), ("[specimen] masses =", "-20000.0")),
    "zero mass": (frame("[20e3, 20e3, 15e3]", "[20e3, 0.0, 15e3]"), ("[specimen] masses =", "0.0")),
    # beyond MAX_SPECIMEN_MASS the static equilibrium was lost ("residual 9.81e+300 N"), no file named
    "mass 1e300": (frame("[20e3, 20e3, 15e3]", "[20e3, 1e300, 15e3]"), ("[specimen] masses =", "1e+300", "1e+08 kg")),
    # the mass matrix's Cholesky factor failed ("Matrix is not positive definite"), no field named
    "mass 1e-300": (frame("[20e3, 20e3, 15e3]", "[20e3, 1e-300, 15e3]"), ("[specimen] masses =", "1e-300", "too far")),
    "pier mass 1e300": (PIER.replace("value = 20e3", "value = 1e300"), ("[specimen] mass = 1e+300", "1e+08 kg")),
    # read without a word: a 0.006 Hz frame (kN/mm typed as N/m) drifting 0.34 m at rest, a 9 km frame
    "stiffnesses in kN/mm": (frame("[3.0e7, 2.5e7, 2.0e7]", "[30.0, 25.0, 20.0]"),
                             ("[specimen] masses and stiffnesses", "below 0.01 Hz")),
    "heights in mm as m": (frame("[3.0, 6.0, 9.0]", "[3000.0, 6000.0, 9000.0]"), ("[specimen] heights =", "9000.0")),
    "pier height in mm": (PIER.replace("value = 4.0", "value = 4000.0"), ("[specimen] height = 4000.0", "100 m")),
    "zero stiffness": (frame("[3.0e7, 2.5e7, 2.0e7]", "[3.0e7, 0, 2.0e7]"), ("[specimen] stiffnesses =", "0")),
    "negative stiffness": (frame("[3.0e7, 2.5e7, 2.0e7]", "[3.0e7, -2.5e7, 2.0e7]"), ("[specimen] stiffnesses =",)),
    "zero height": (frame("[3.0, 6.0, 9.0]", "[0.0, 6.0, 9.0]"), ("[specimen] heights =", "0.0")),
    "negative height": (frame("[3.0, 6.0, 9.0]", "[-3.0, 6.0, 9.0]"), ("[specimen] heights =", "-3.0")),
    "heights not increasing": (frame("[3.0, 6.0, 9.0]", "[3.0, 9.0, 6.0]"), ("[specimen] heights =", "increasing")),
    "damping one": (frame("value = 0.02", "value = 1.0"), ("[specimen] damping_ratio =", "1.0", "[0, 1)")),
    "damping negative": (frame("value = 0.02", "value = -0.05"), ("[specimen] damping_ratio =", "-0.05")),
    "damping in percent": (frame("value = 0.02", "value = 2.0"), ("[specimen] damping_ratio =", "2.0")),
    "lengths differ": (frame("[3.0e7, 2.5e7, 2.0e7]", "[3.0e7, 2.5e7]"), ("[specimen] 3 masses and 2 stiffnesses",)),
    "heights short": (frame("[3.0, 6.0, 9.0]", "[3.0, 6.0]"), ("[specimen] heights =",)),
    "empty masses": (frame("[20e3, 20e3, 15e3]", "[]"), ("[specimen] masses =", "[]")),
    "nested masses": (frame("[20e3, 20e3, 15e3]", "[[20e3], [20e3], [15e3]]"), ("[specimen] masses =",)),
    "bouc-wen alpha 2": (frame("alpha = { value = 0.1", "alpha = { value = 2.0"),
                         ("[specimen.hysteresis] alpha =", "2.0")),
    "bouc-wen n 0.5": (frame("n = { value = 1.0", "n = { value = 0.5"), ("[specimen.hysteresis] n =", "0.5")),
    "bouc-wen A negative": (frame("A = { value = 1.0", "A = { value = -1.0"), ("[specimen.hysteresis] A =", "-1.0")),
    "bouc-wen beta nan": (frame("beta = { value = 25.0", "beta = { value = nan"), ("[specimen.hysteresis] beta =", "nan")),
    # read; the run then refused "the spring on 'storey_1'" naming the facility, not this file
    "bouc-wen beta 1e300": (frame("beta = { value = 25.0", "beta = { value = 1e300"),
                            ("[specimen.hysteresis]", "yield displacement", "1e-06")),
    "bouc-wen grows": (frame("beta = { value = 25.0", "beta = { value = -30.0"), ("[specimen.hysteresis] beta + gamma",)),
    "bouc-wen unit": (frame('gamma = { value = 25.0, unit = "1/m^n"', 'gamma = { value = 25.0, unit = "1/m"'),
                      ("specimen.hysteresis.gamma.unit", "'1/m'")),
    "bouc-wen typo": (frame("gamma =", "gama ="), ("specimen.hysteresis.gama",)),
    "typo in a quantity's table": (frame('damping_ratio = { value = 0.02, unit = "-" }',
                                         'damping_ratio = { value = 0.02, unit = "-", soruce = "test" }'),
                                   ("specimen.damping_ratio.soruce",)),
    "unit given twice": (frame('heights = { value = [3.0, 6.0, 9.0], unit = "m" }',
                               'heights = { value = [3.0, 6.0, 9.0], unit = "m", units = "mm" }'),
                         ("specimen.heights.units",)),
    "typo in a bouc-wen quantity": (frame('A = { value = 1.0, unit = "-" }', 'A = { value = 1.0, unit = "-", x = 1 }'),
                                    ("specimen.hysteresis.A.x",)),
    "source a number": (frame('source = "estimate: an illustrative frame sized for the 60 t payload\'s mass"',
                              "source = 3"), ("specimen.source", "3")),
    "bouc-wen missing beta": (frame('beta = { value = 25.0, unit = "1/m^n" }\n', ""), ("specimen.hysteresis.beta",)),
    "bouc-wen not a table": (FRAME.split("[specimen.hysteresis]")[0] + "hysteresis = 3\n", ("specimen.hysteresis", "3")),
    "toml syntax": (frame("masses = {", "masses = {{"), ("malformed TOML",)),
    "unclosed array": (frame("[20e3, 20e3, 15e3]", "[20e3, 20e3"), ("malformed TOML",)),
    "empty file": ("", ("no [specimen] table",)),
    "a table beside [specimen]": (FRAME + "\n[specimn]\nkind = 'cantilever'\n", ("'specimn'",)),
    "hysteresis outside [specimen]": (frame("[specimen.hysteresis]", "[hysteresis]"), ("'hysteresis'",)),
    "not utf-8": (b"[specimen]\nkind = \"shear\xff\xfe\"\n", ("UTF-8",)),
    "pier negative height": (PIER.replace("value = 4.0", "value = -4.0"), ("[specimen] height = -4.0",)),
    "pier missing stiffness": (PIER.replace('stiffness = { value = 5e8, unit = "N m/rad" }\n', ""),
                               ("specimen.stiffness",)),
    "pier stiffness in N/m": (PIER.replace('unit = "N m/rad"', 'unit = "N/m"'), ("specimen.stiffness.unit", "'N/m'")),
    "pier frame's key": (PIER + 'masses = { value = [1.0], unit = "kg" }\n', ("specimen.masses",)),
}


def write(path, text):
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


@pytest.mark.parametrize("case", SPECIMENS)
def test_specimen_file_refused(case, tmp_path, capsys):
    text, fragments = SPECIMENS[case]
    path = write(tmp_path / "specimen.toml", text)
    assert_file_refused(path, read_specimen, FacilityError, fragments,
                        ["simulate", "--specimen", path, "--t-end", "0.1", "--quiet", "--out", tmp_path / "out"], capsys)


@pytest.mark.parametrize("command", ["modes", "check"])  # check named no file
def test_pier_that_cannot_stand_refused(command, tmp_path, capsys, short_record):
    path = write(tmp_path / "pier.toml", PIER.replace("value = 5e8", "value = 5e5"))
    extra = ["--record", short_record, "--no-search"] if command == "check" else []
    code, err = run_cli([command, "--specimen", path, *extra], capsys)
    assert_refused(code, err, str(path), "stiffness", "500000.0", "P-Delta")


@pytest.mark.parametrize("where", ["missing", "directory"])
def test_specimen_path_refused(where, tmp_path, capsys):
    path = tmp_path / "frame.toml"
    if where == "directory":
        path.mkdir()
    with pytest.raises(FacilityError, match=re.escape(str(path))):
        read_specimen(path)
    code, err = run_cli(["modes", "--specimen", path], capsys)
    assert_refused(code, err, str(path), "cannot read")


READ_AS_CLEAN = {"CRLF": lambda text: text.replace("\n", "\r\n"),
                 "BOM": lambda text: "\ufeff" + text,  # Windows editors' UTF-8
                 "BOM and CRLF": lambda text: "\ufeff" + text.replace("\n", "\r\n"),
                 "trailing blanks": lambda text: text.replace("\n", "  \t\n")}


@pytest.mark.parametrize("case", READ_AS_CLEAN)
def test_specimen_file_that_reads_is_the_bundled_frame(case, tmp_path):
    """CRLF line ends, a UTF-8 byte order mark, trailing blanks read as the bundled file (the
    negative control of the refusals)."""
    path = write(tmp_path / "frame.toml", READ_AS_CLEAN[case](FRAME))
    assert read_specimen(path) == read_specimen(MODELS / "specimens" / "three_storey_frame.toml")


# --------------------------------------------------------------------------- [servo] tables

def servo_file(tmp_path, field=None, *, value=None, unit=None, drop=False, rename=None, text=None):
    """The bundled EUCENTRE facility file with its [servo.field] changed, written to tmp_path."""
    body = EUCENTRE if text is None else text
    if field is not None:
        block = re.compile(rf'\[servo\.{field}\]\nvalue = (?P<value>[^\n]*)\nunit = (?P<unit>[^\n]*)\n'
                           r'(?P<source>source = [^\n]*\n)?')
        found = block.search(body)
        assert found, field
        if drop:
            new = ""
        else:
            new = (f"[servo.{rename or field}]\nvalue = {found['value'] if value is None else value}\n"
                   f"unit = {found['unit'] if unit is None else unit}\n{found['source'] or ''}")
        body = body[:found.start()] + new + body[found.end():]
    return write(tmp_path / "facility.toml", body)


GAINS = "".join(f"[servo.{name}]\nvalue = {value}\nunit = \"{unit}\"\n" for name, value, unit in (
    ("displacement_gain", 2.0, "1/m"), ("velocity_gain", 0.1, "s/m"), ("acceleration_gain", 0.0, "s^2/m"),
    ("velocity_feedforward", 0.5, "s/m"), ("acceleration_feedforward", 0.0, "s^2/m"),
    ("jerk_feedforward", 0.0, "s^3/m"), ("pressure_gain", 0.0, "1/Pa")))

SERVOS = {
    "supply missing": (dict(field="supply_pressure", drop=True), ("servo.supply_pressure", "missing")),
    "area missing": (dict(field="piston_area", drop=True), ("servo.piston_area", "missing")),
    "rated flow missing": (dict(field="rated_flow", drop=True), ("servo.rated_flow",)),
    "supply in MPa": (dict(field="supply_pressure", unit='"MPa"'), ("servo.supply_pressure.unit", "'MPa'", "'Pa'")),
    "area in m": (dict(field="piston_area", unit='"m"'), ("servo.piston_area.unit", "'m'", "'m^2'")),
    "rate in kHz": (dict(field="controller_rate", unit='"kHz"'), ("servo.controller_rate.unit", "'kHz'")),
    "delay in ms": (dict(field="valve_delay", unit='"ms"'), ("servo.valve_delay.unit", "'ms'")),
    "flow a volume": (dict(field="rated_flow", unit='"m^3"'), ("servo.rated_flow.unit", "'m^3'")),
    "no unit": (dict(field="bulk_modulus", unit='""'), ("servo.bulk_modulus.unit", "''")),
    "text supply": (dict(field="supply_pressure", value='"21 MPa"'), ("servo.supply_pressure.value", "'21 MPa'")),
    "boolean damping": (dict(field="valve_damping", value="true"), ("servo.valve_damping.value", "True")),
    "nan bulk": (dict(field="bulk_modulus", value="nan"), ("servo.bulk_modulus.value", "nan")),
    "inf flow": (dict(field="rated_flow", value="inf"), ("servo.rated_flow.value", "inf")),
    "negative area": (dict(field="piston_area", value="-0.105"), ("servo.piston_area.value", "-0.105")),
    "negative leakage": (dict(field="leakage", value="-1e-11"), ("servo.leakage.value", "-1e-11")),
    "negative friction": (dict(field="coulomb_friction", value="-2e3"), ("servo.coulomb_friction.value", "-2000")),
    "zero area": (dict(field="piston_area", value="0.0"), ("piston_area", "0.0", "> 0")),
    "zero bulk": (dict(field="bulk_modulus", value="0"), ("bulk_modulus", "0", "> 0")),
    "zero half stroke": (dict(field="half_stroke", value="0.0"), ("half_stroke", "0.0")),
    "zero rate": (dict(field="controller_rate", value="0.0"), ("controller_rate", "0.0")),
    "zero valve frequency": (dict(field="valve_frequency", value="0.0"), ("valve_frequency", "0.0")),
    "rate 10 MHz": (dict(field="controller_rate", value="1e7"), ("controller_rate", "10000000.0", "Hz")),
    "valve past Nyquist": (dict(field="valve_frequency", value="600.0"), ("valve_frequency", "600.0", "Nyquist")),
    "return above supply": (dict(field="return_pressure", value="25e6"), ("return_pressure", "25000000.0",
                                                                         "supply_pressure")),
    "return equals supply": (dict(field="return_pressure", value="21e6"), ("return_pressure", "21000000.0")),
    "delay of many periods": (dict(field="valve_delay", value="0.5"), ("valve_delay", "0.5", "periods")),
    "flow compensation 0.5": (dict(field="flow_compensation", value="0.5"), ("flow_compensation", "0.5")),
    "cavitation above supply": (dict(field="cavitation_pressure", value="30e6"), ("cavitation_pressure", "30000000.0",
                                                                                  "supply_pressure")),
    "high-pass past Nyquist": (dict(field="pressure_highpass", value="600.0"), ("pressure_highpass", "600.0")),
    # these five were read, then failed in scipy ("array must not contain infs or NaNs"), in the
    # integrator ("more than 100000 steps") or ran without a word (a 1000 m piston, a ratio of 70)
    "friction velocity 1e-300": (dict(field="friction_velocity", value="1e-300"), ("friction_velocity", "1e-300")),
    "friction beyond the stall force": (dict(field="coulomb_friction", value="1e12"),
                                        ("coulomb_friction", "1000000000000.0", "stall force")),
    "leakage of a valve's flow": (dict(field="leakage", value="1.0"), ("leakage", "1.0", "no-load flow")),
    "valve damping in percent": (dict(field="valve_damping", value="70.0"), ("valve_damping", "70.0")),
    "half stroke in mm": (dict(field="half_stroke", value="500.0"), ("servo.half_stroke", "500.0", "limits.stroke")),
    "typo suply": (dict(field="supply_pressure", rename="suply_pressure"), ("servo.suply_pressure",)),
    "typo in a quantity": (dict(text=EUCENTRE.replace('[servo.leakage]\nvalue = 1.0e-11\nunit = "m^3/(s Pa)"\n',
                                                      '[servo.leakage]\nvalue = 1.0e-11\nunits = "m^3/(s Pa)"\n')),
                           ("servo.leakage.units",)),
    "gains partly given": (dict(text=EUCENTRE + GAINS.split("[servo.acceleration_gain]")[0]),
                           ("acceleration_gain", "all seven gains")),
    "gain negative": (dict(text=EUCENTRE + GAINS.replace("value = 2.0", "value = -2.0")),
                      ("servo.displacement_gain.value", "-2.0")),
    # a gain's unit may be any of its dimension (1/mm, V/cm: converted), not another dimension's
    "gain unit": (dict(text=EUCENTRE + GAINS.replace('"1/m"', '"1/s"')), ("servo.displacement_gain.unit", "'1/s'")),
    # a controller that does not feed the stroke back: the table stayed at rest, every limit passing
    "displacement gain zero": (dict(text=EUCENTRE + '[servo.displacement_gain]\nvalue = 0.0\nunit = "1/m"\n'),
                               ("servo.displacement_gain.value", "0.0", "> 0")),
    "linear valve's gain zero": (dict(text=LNEC.replace("value = 1.2993", "value = 0")),
                                 ("servo.displacement_gain.value", "0.0", "> 0")),
    "servo not a table": (dict(text=EUCENTRE.split("[servo.supply_pressure]")[0].replace(
        "\n[gravity]", 'servo = "moog"\n[gravity]')), ("servo", "'moog'")),
    "servo value not a table": (dict(text=EUCENTRE.replace('[servo.leakage]\nvalue = 1.0e-11\nunit = "m^3/(s Pa)"\n'
                                                           'source = "', 'servo.leakage = 3\n[other]\ns = "')),
                                ("unknown field", "'other'")),
    "typo at the top": (dict(text=EUCENTRE.replace('name = "', 'nme = "', 1)), ("'nme'",)),
    "servo source a number": (dict(text=re.sub(r'(unit = "m\^3/\(s Pa\)"\n)source = "[^\n]*"', r'\1source = 3',
                                               EUCENTRE, count=1)), ("servo.leakage.source", "3", "string")),
    "typo in actuator": (dict(text=EUCENTRE.replace("[actuator.oil_column_damping]", "[actuator.oil_colum_damping]")),
                         ("actuator.oil_colum_damping",)),
    "typo in limits": (dict(text=EUCENTRE.replace("[limits.velocity]", "[limits.velocty]")), ("limits.velocty",)),
    "typo in a sensor": (dict(text=EUCENTRE.replace("[sensors.A]\n", "[sensors.A]\nz = 1.0\n")), ("sensors.A.z",)),
    # read: its table_acc_x replaced the table's in response.csv, or its name split the CSV's columns
    # read without a word: g = 981 ran (a static actuator force of -2.25e5 N), a sensor 11.5 km away
    "gravity in cm/s^2": (dict(text=EUCENTRE.replace("[gravity]\nvalue = 9.81\n", "[gravity]\nvalue = 981.0\n")),
                          ("gravity.value", "981.0", "9.76")),
    "a sensor in mm": (dict(text=EUCENTRE.replace("[sensors.A]\nlabel = \"up-opposed\"\nx = 11.5\n",
                                                  "[sensors.A]\nlabel = \"up-opposed\"\nx = 11500.0\n")),
                       ("sensors.A", "11500.0", "100 m")),
    "a sensor named table": (dict(text=EUCENTRE.replace("[sensors.D]", "[sensors.table]")), ("'table'", "sensors")),
    "a sensor name with a comma": (dict(text=EUCENTRE.replace("[sensors.D]", '[sensors."D,E"]')), ("'D,E'",)),
    "typo in a spring": (dict(text=EUCENTRE.replace("[[soil.springs]]\n", "[[soil.springs]]\nkk = [1]\n", 1)),
                         ("soil.springs[0].kk",)),
    "typo in soil": (dict(text=EUCENTRE.replace("[[soil.springs]]", "[[soil.spring]]")), ("soil.spring",)),
}


@pytest.mark.parametrize("case", SERVOS)
def test_servo_table_refused(case, tmp_path, capsys):
    edit, fragments = SERVOS[case]
    path = servo_file(tmp_path, **edit)
    with pytest.raises(FacilityError) as error:
        twin.Facility.from_files(None, path)
    message = str(error.value)
    assert str(path) in message and all(f in message for f in fragments), message
    code, err = run_cli(["modes", "--facility", path, "--drive", "servo"], capsys)
    assert_refused(code, err, str(path), *fragments)


@pytest.mark.parametrize("name, case", [("eucentre", None), ("eucentre", "BOM and CRLF"), ("lnec_st1d", "BOM"),
                                        ("lnec_st1d", "trailing blanks")])
def test_servo_table_that_reads_is_the_bundled_one(name, case, tmp_path):
    """The negative control: the copy (with the absolute URDF path; with a BOM, CRLF line ends,
    trailing blanks) reads as the bundled facility."""
    text = {"eucentre": EUCENTRE, "lnec_st1d": LNEC}[name]
    copy = twin.Facility.from_files(None, servo_file(tmp_path, text=text if case is None else READ_AS_CLEAN[case](text)))
    assert copy.servo == twin.Facility.bundled(name).servo


def test_servo_drive_needs_a_servo_table(tmp_path, capsys):
    path = servo_file(tmp_path, text=EUCENTRE.split("# The closed-loop drive")[0])
    out = tmp_path / "out"
    code, err = run_cli(["simulate", "--facility", path, "--drive", "servo", "--t-end", "0.1", "--out", out,
                         "--quiet"], capsys)
    assert_refused(code, err, "servo")
    assert_nothing_in(out)


# --------------------------------------------------------------------------- measurement CSVs

CLEAN = "t [s],Q4 [mm],A_acc_x [m/s^2]\n" + "".join(f"{0.01 * k:.2f},{k % 7},{0.1 * (k % 5):.1f}\n"
                                                   for k in range(100))


def csv_rows(*rows, header="t [s],Q4 [mm],A_acc_x [m/s^2]"):
    return "\n".join([header, *rows]) + "\n"


MEASUREMENTS = {
    "header without units": (CLEAN.replace("t [s],Q4 [mm],A_acc_x [m/s^2]", "t [s],Q4,A_acc_x [m/s^2]"),
                             ("column 'Q4'", "no unit")),
    "time without unit": (CLEAN.replace("t [s]", "t"), ("column 't'", "no unit")),
    "unknown unit": (CLEAN.replace("Q4 [mm]", "Q4 [furlong]"), ("column 'Q4'", "'furlong'")),
    "wrong dimension": (CLEAN.replace("Q4 [mm]", "Q4 [m/s]"), ("column 'Q4'", "'m/s'", "length")),
    "time in metres": (CLEAN.replace("t [s]", "t [m]"), ("column 't'", "'m'")),
    "acceleration in m": (CLEAN.replace("A_acc_x [m/s^2]", "A_acc_x [m]"), ("column 'A_acc_x'", "'m'")),
    "duplicate column": (CLEAN.replace("A_acc_x [m/s^2]", "Q4 [m]"), ("'Q4'", "twice")),
    "no time column": (CLEAN.replace("t [s]", "u [s]"), ("no time column",)),
    "two time columns": (CLEAN.replace("A_acc_x [m/s^2]", "time [s]"), ("'time'", "time")),
    "empty column name": (CLEAN.replace("A_acc_x [m/s^2]", "[m/s^2]"), ("column 3", "no name")),
    "uneven steps": (csv_rows("0,1,2", "0.01,1,2", "0.03,1,2", "0.04,1,2"), ("row 3", "uneven", "0.03")),
    # two blank lines above the header and a comment among the rows: "line 7" named the cell of line 9
    "lines above the header": ("\n\n" + csv_rows("0,1,2", "# paused", "0.01,1,2", "0.02,1,x", "0.03,1,2"),
                               ("row 3 (line 7)", "'x'")),
    "uneven below a comment": (csv_rows("0,1,2", "# paused", "0.01,1,2", "0.03,1,2", "0.04,1,2"),
                               ("row 3 (line 5)", "uneven")),
    # read, then the filter diverged ("the predicted channels are not all finite"), no file named
    "an acceleration of 1e308": (CLEAN.replace("\n0.05,5,0.0\n", "\n0.05,5,1e308\n"),
                                 ("channel 'A_acc_x', sample 5", "1e+308", "+-490.3")),
    "1e308 g, past a double": (CLEAN.replace("A_acc_x [m/s^2]", "A_acc_x [g]")
                               .replace("\n0.05,5,0.0\n", "\n0.05,5,1e308\n"), ("channel 'A_acc_x', sample 5", "inf")),
    "non-increasing": (csv_rows("0,1,2", "0.01,1,2", "0.01,1,2", "0.02,1,2"), ("row 3", "0.01", "increase")),
    "decreasing": (csv_rows("0.02,1,2", "0.01,1,2", "0,1,2"), ("row 2", "increase")),
    "missing time": (csv_rows("0,1,2", ",1,2", "0.02,1,2"), ("row 2", "time is missing")),
    "nan time": (csv_rows("0,1,2", "nan,1,2", "0.02,1,2"), ("row 2", "time")),
    "text in a cell": (csv_rows("0,1,2", "0.01,abc,2", "0.02,1,2"), ("row 2", "column 'Q4 [mm]'", "'abc'")),
    "decimal comma": (csv_rows("0;1,5;2", "0,01;1;2", header="t [s];Q4 [mm];A_acc_x [m/s^2]"),
                      ("row 1", "'1,5'")),
    "inf in a cell": (csv_rows("0,1,2", "0.01,inf,2", "0.02,1,2"), ("row 2", "column 'Q4 [mm]'", "'inf'")),
    "short row": (csv_rows("0,1,2", "0.01,1", "0.02,1,2"), ("row 2", "2 values", "3 columns")),
    "long row": (csv_rows("0,1,2", "0.01,1,2,3", "0.02,1,2"), ("row 2", "4 values")),
    "empty file": ("", ("empty file",)),
    "blank lines only": ("\n\n\n", ("empty file",)),
    "only a header": (csv_rows(), ("no data rows",)),
    "one row": (csv_rows("0,1,2"), ("2 rows", "1")),
    "all-NaN column": (csv_rows("0,nan,2", "0.01,,2", "0.02,nan,2"), ("column 'Q4'", "no values")),
    "unclosed bracket": (CLEAN.replace("Q4 [mm]", "Q4 [mm"), ("'Q4 [mm'",)),
    "not utf-8": (b"t [s],Q4 [\xb5m]\n0,1\n0.01,2\n", ("UTF-8",)),
    "binary": (b"\x00\x01\x02\x03PK\x03\x04", ("measurement",)),
}


@pytest.mark.parametrize("case", MEASUREMENTS)
def test_measurement_csv_refused(case, tmp_path, capsys, short_record):
    text, fragments = MEASUREMENTS[case]
    path = write(tmp_path / "measured.csv", text)
    assert_file_refused(path, read_measurements, MeasurementError, fragments,
                        ["estimate", path, "--record", short_record, "--out", tmp_path / "out"], capsys)


@pytest.mark.parametrize("case, text, fragments", [
    ("times past the record", "".join(f"{100 + 0.01 * k:.2f},0.0\n" for k in range(50)),
     ("100.0-100.5 s", "record 0.0-2.0 s", "no overlap")),
    ("times before the record", "".join(f"{-10 + 0.01 * k:.2f},0.0\n" for k in range(50)),
     ("-10.0--9.5 s", "record 0.0-2.0 s", "no overlap")),
    ("a column that is no channel", "".join(f"{0.01 * k:.2f},0.0\n" for k in range(50)),
     ("A_acc_z",)),
    # times in ms under "t [s]": one sample in the tuning's 5 s window ("need >= 2 times, got shape (1,)")
    ("times in ms read as s", "".join(f"{10 * k},0.0\n" for k in range(50)),
     ("sampled every 10 s", "0.0 and 10.0 s", "ms read as s")),
])
def test_measurements_the_estimate_refuses(case, text, fragments, tmp_path, capsys, short_record):
    column = "A_acc_z [m/s^2]" if "channel" in case else "Q4 [m]"
    path = write(tmp_path / "measured.csv", f"t [s],{column}\n{text}")
    out = tmp_path / "out"
    code, err = run_cli(["estimate", path, "--record", short_record, "--out", out], capsys)
    assert_refused(code, err, str(path), *fragments)
    assert_nothing_in(out)


@pytest.mark.parametrize("case, transform", [
    ("BOM", lambda text: "\ufeff" + text),
    ("CRLF", lambda text: text.replace("\n", "\r\n")),
    ("semicolons", lambda text: text.replace(",", ";")),
    ("tabs", lambda text: text.replace(",", "\t")),
    ("trailing commas", lambda text: text.replace("\n", ",\n")),
    ("spaces after commas", lambda text: text.replace(",", ", ")),
    ("quoted cells", lambda text: "".join(",".join(f'"{c}"' for c in line.split(",")) + "\n"
                                          for line in text.splitlines())),
    ("comment and blank lines", lambda text: text.replace("\n", "\n# a note\n\n", 1)),
    ("BOM, CRLF and trailing commas", lambda text: "\ufeff" + text.replace("\n", ",\r\n")),
])
def test_measurement_csv_variants_read_as_the_clean_file(case, transform, tmp_path):
    clean = read_measurements(write(tmp_path / "clean.csv", CLEAN))
    variant = read_measurements(write(tmp_path / "variant.csv", transform(CLEAN)))
    np.testing.assert_array_equal(variant.t, clean.t)
    assert variant.names == clean.names == ("Q4", "A_acc_x") and variant.units == clean.units
    for name in clean.names:
        np.testing.assert_array_equal(variant.channels[name], clean.channels[name])
    assert clean.channels["Q4"][3] == 3e-3 and clean.t[99] == pytest.approx(0.99, abs=1e-15)  # mm -> m


LAB_MAP = '[channels.LVDT]\nchannel = "Q4"\nunit = "mm"\ngain = 2.0\n\n[channels.ACC]\nchannel = "A_acc_x"\nunit = "g"\n'
LAB = "Time [s],LVDT [V],ACC [V]\n" + "".join(f"{0.01 * k:.2f},{k % 7},{0.01 * (k % 5):.2f}\n" for k in range(100))

MAPPED = {  # a lab's CSV through a channel map (twin.channel_maps), as without a map
    "only a header": ("Time [s],LVDT [V],ACC [V]\n", ("no data rows",)),
    "one row": ("Time [s],LVDT [V],ACC [V]\n0,1,2\n", ("'Time'", "1 sample(s)", ">= 2")),
    "all-NaN channel": ("Time [s],LVDT [V],ACC [V]\n" + "".join(f"{0.01 * k:.2f},{k % 7},{'nan' if k % 2 else ''}\n"
                                                                 for k in range(100)), ("channel 'ACC'", "no values")),
}


@pytest.mark.parametrize("case", MAPPED)
def test_mapped_csv_refused(case, tmp_path, capsys, short_record):
    text, fragments = MAPPED[case]
    path, channel_map = write(tmp_path / "lab.csv", text), write(tmp_path / "map.toml", LAB_MAP)
    assert_file_refused(path, lambda p: read_measurements(p, map=channel_map), MeasurementError, fragments,
                        ["estimate", path, "--map", channel_map, "--record", short_record, "--out", tmp_path / "out"],
                        capsys)


def test_mapped_csv_with_a_bom_reads_as_the_clean_one(tmp_path):
    """The negative control: a BOM on the map and CRLF line ends on the CSV change no number; the
    map's calibration is the one applied (2 mm per V; g)."""
    clean = read_measurements(write(tmp_path / "lab.csv", LAB), map=write(tmp_path / "map.toml", LAB_MAP))
    variant = read_measurements(write(tmp_path / "lab2.csv", LAB.replace("\n", "\r\n")),
                                map=write(tmp_path / "map2.toml", "\ufeff" + LAB_MAP))
    for name in ("Q4", "A_acc_x"):
        np.testing.assert_array_equal(variant.channels[name], clean.channels[name])
    assert clean.channels["Q4"][3] == 2 * 3e-3 and clean.channels["A_acc_x"][2] == 0.02 * 9.80665


# files the readers take that an analysis cannot use: refused naming the file (and what it lacks)
ANALYSIS_REFUSALS = {
    "estimate: too few samples": ("t [s],Q4 [mm]\n" + "".join(f"{0.01 * k:.2f},{k}\n" for k in range(5)),
     ["estimate", "FILE", "--record", "RECORD", "--out", "OUT"], ("channel 'Q4'", "too few samples")),
    "frf: too few samples": ("t [s],reference_stroke [mm],Q4 [mm]\n0,1,1\n0.01,2,2\n0.02,1,1\n",
     ["frf", "--measured", "FILE"], (">= 32", "(3,)")),
    "frf: band past Nyquist": ("t [s],reference_stroke [mm],Q4 [mm]\n" + "".join(
        f"{0.05 * k:.2f},{(-1) ** k},{k % 3}\n" for k in range(100)), ["frf", "--measured", "FILE", "--f-max", "30"],
     ("30.0", "Nyquist")),
    "frf: a command of zeros": ("t [s],reference_stroke [mm],Q4 [mm]\n" + "".join(
        f"{0.01 * k:.2f},0,{k % 3}\n" for k in range(100)), ["frf", "--measured", "FILE", "--f-max", "10"],
     ("'reference_stroke' is constant", "0.0")),
    "frf: a dead displacement sensor": ("t [s],reference_stroke [mm],Q4 [mm]\n" + "".join(
        f"{0.01 * k:.2f},{(-1) ** k},0\n" for k in range(100)), ["frf", "--measured", "FILE", "--f-max", "10"],
     ("'Q4' is constant", "0.0")),  # was an FRF of zeros, "inf %", exit 0
    "identify: a dead displacement sensor": ("t [s],reference_stroke [mm],Q4 [mm]\n" + "".join(
        f"{0.01 * k:.2f},{(-1) ** k},0\n" for k in range(400)),
        ["identify", "--facility", "lnec_st1d", "--measurements", "FILE", "--parameters", "displacement_gain",
         "--band", "1,10", "--out", "OUT"], ("'Q4' is constant",)),
}


@pytest.mark.parametrize("case", ANALYSIS_REFUSALS)
def test_measurements_an_analysis_refuses(case, tmp_path, capsys, short_record):
    text, argv, fragments = ANALYSIS_REFUSALS[case]
    path, out = write(tmp_path / "measured.csv", text), tmp_path / "out"
    code, err = run_cli([{"FILE": path, "RECORD": short_record, "OUT": out}.get(a, a) for a in argv], capsys)
    assert_refused(code, err, str(path), *fragments)
    assert_nothing_in(out)


def test_an_estimate_from_the_table_accelerometer(tmp_path, eucentre):
    """table_acc_x is no sensor's channel: the disturbance tuning took every '_acc_' column for a
    sensor's (KeyError 'table', exit 4). The twin's own run, read back from its file, is explained."""
    run = twin.simulate(eucentre, record_head(0.4))
    path = twin.Measurements.from_result(run, ["table_acc_x"], relative_noise=0.01, seed=3).to_csv(tmp_path / "m.csv")
    found = twin.estimate(eucentre, record_head(0.4), read_measurements(path), parameters=["horizontal_stiffness"],
                          smoother=False)
    assert list(found.innovations) == ["table_acc_x"] and found.innovations["table_acc_x"].shape == (41,)
    assert found.model_consistent


@pytest.mark.parametrize("where", ["missing", "directory"])
def test_measurement_path_refused(where, tmp_path, capsys, short_record):
    path = tmp_path / "measured.csv"
    if where == "directory":
        path.mkdir()
    with pytest.raises(MeasurementError, match=re.escape(str(path))):
        read_measurements(path)
    code, err = run_cli(["estimate", path, "--record", short_record, "--out", tmp_path / "out"], capsys)
    assert_refused(code, err, str(path))


# --------------------------------------------------------------------------- CLI options

@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    path = tmp_path_factory.mktemp("measured") / "measured.csv"
    path.write_text("t [s],Q4 [m]\n" + "".join(f"{0.01 * k:.2f},0.0\n" for k in range(50)))
    return path


def _record_files(folder):
    text = at2_text(record_head(2.0))
    lines = text.splitlines(keepends=True)
    files = {
        "empty": "",
        "garbage": "this is not a record\nat all\n",
        "binary": b"\x89PNG\r\n\x1a\n\x00\x00",
        "bad units": "".join(lines[:2]) + "ACCELERATION TIME SERIES IN UNITS OF MM\n" + "".join(lines[3:]),
        "npts mismatch": "".join(lines[:3]) + re.sub(r"NPTS=\s*\d+", "NPTS= 9999", lines[3]) + "".join(lines[4:]),
        "bad dt": "".join(lines[:3]) + re.sub(r"DT=\s*[0-9.]+", "DT= -0.01", lines[3]) + "".join(lines[4:]),
        "text value": "".join(lines[:5]) + "0.1 abc 0.2\n" + "".join(lines[6:]),
        "nan value": "".join(lines[:5]) + "0.1 nan 0.2\n" + "".join(lines[6:]),
    }
    return {name: write(folder / f"{name.replace(' ', '_')}.AT2", body) for name, body in files.items()}


RECORD_FRAGMENTS = {"empty": ("empty",), "garbage": (), "binary": (), "bad units": ("line 3", "'MM'"),
                    "npts mismatch": ("9999",), "bad dt": ("line 4", "DT"), "text value": ("'abc'",),
                    "nan value": ("line 6",)}


@pytest.mark.parametrize("case", RECORD_FRAGMENTS)
def test_record_file_refused(case, tmp_path, capsys):
    path = _record_files(tmp_path)[case]
    with pytest.raises(RecordError) as error:
        read_record(path)
    assert str(path) in str(error.value) and all(f in str(error.value) for f in RECORD_FRAGMENTS[case])
    out = tmp_path / "out"
    code, err = run_cli(["simulate", "--record", path, "--out", out, "--quiet"], capsys)
    assert_refused(code, err, str(path), *RECORD_FRAGMENTS[case])
    assert_nothing_in(out)


def options(tmp_path, short_record, measured):
    """(argv, fragments) of each refused option; OUT is tmp_path / "out"."""
    out = tmp_path / "out"
    run = ["simulate", "--record", short_record, "--quiet", "--out", out]
    est = ["estimate", measured, "--record", short_record, "--out", out]
    a_file = tmp_path / "a_file.txt"
    return {
        "scale negative": (run + ["--scale", "-1"], ("--scale", "-1")),
        "scale zero": (run + ["--scale", "0"], ("--scale", "0")),
        "scale nan": (run + ["--scale", "nan"], ("--scale", "nan")),
        "scale inf": (run + ["--scale", "inf"], ("--scale", "inf")),
        "scale text": (run + ["--scale", "big"], ("--scale", "'big'")),
        "t-end zero": (run + ["--t-end", "0"], ("--t-end", "0")),
        "t-end negative": (run + ["--t-end", "-3"], ("--t-end", "-3")),
        "t-end nan": (run + ["--t-end", "nan"], ("--t-end", "nan")),
        "t-end 1e9": (run + ["--t-end", "1e9"], ("t_end", "1000000000.0", "past the record's end")),  # MemoryError
        "t-end below a step": (run + ["--t-end", "1e-6"], ("t_end", "1e-06", "dt = 0.01 s")),
        "rtol zero": (run + ["--rtol", "0"], ("--rtol", "0")),
        "rtol negative": (run + ["--rtol=-1e-6"], ("--rtol", "-1e-6")),
        "rtol one": (run + ["--rtol", "1"], ("--rtol", "1")),
        "rtol nan": (run + ["--rtol", "nan"], ("--rtol", "nan")),
        "rtol below the double's precision": (run + ["--rtol", "1e-300"], ("--rtol", "1e-300")),  # was exit 3
        "map without command": (run + ["--map", a_file], ("--map", "--command")),
        "skip without compare": (run + ["--skip", "1"], ("--skip", "--compare")),
        "skip 0 without compare": (run + ["--skip", "0"], ("--skip", "--compare")),  # the default's value, given
        "unknown drive": (run + ["--drive", "hydraulic"], ("--drive", "'hydraulic'")),
        "unknown kernel": (run + ["--kernel", "gpu"], ("--kernel", "'gpu'")),
        "facility file missing": (run + ["--facility", tmp_path / "nowhere.toml"], ("nowhere.toml",)),
        "facility unknown name": (run + ["--facility", "pavia"], ("'pavia'", "eucentre")),
        "facility a directory": (run + ["--facility", tmp_path], (str(tmp_path),)),
        "facility file missing without .toml": (run + ["--facility", tmp_path / "eucentre"],
                                                (str(tmp_path / "eucentre"), "cannot read")),
        "record missing": (run + ["--record", tmp_path / "nowhere.AT2"], ("nowhere.AT2", "no such file")),
        "record a directory": (run + ["--record", tmp_path], (str(tmp_path), "directory")),
        "specimen missing": (run + ["--specimen", tmp_path / "frame.toml"], ("frame.toml",)),
        "out an existing file": (["simulate", "--record", short_record, "--quiet", "--out", a_file],
                                 ("--out", str(a_file), "not a folder")),
        "out below a file": (["simulate", "--record", short_record, "--quiet", "--out", a_file / "run"],
                             ("--out", str(a_file / "run"))),
        "check mass negative": (["check", "--record", short_record, "--mass", "-5", "--no-search"],
                                ("mass", "-5")),
        "check mass zero": (["check", "--record", short_record, "--mass", "0", "--no-search"], ("mass", "0")),
        "check mass 1e300": (["check", "--record", short_record, "--mass", "1e300", "--no-search"],
                             ("--mass", "1e+300", "1e+08 kg")),
        # a 100 km payload passed every check (its overturning moment not monotonic in the height)
        "check height 1e5": (["check", "--record", short_record, "--mass", "6e4", "--height", "1e5", "--no-search"],
                             ("--height", "height = 100000.0", "100 m")),
        "check mass and specimen": (["check", "--record", short_record, "--mass", "1e4", "--specimen",
                                     MODELS / "specimens" / "three_storey_frame.toml"], ("--mass", "--specimen")),
        "check mass nan": (["check", "--record", short_record, "--mass", "nan", "--no-search"], ("mass", "nan")),
        "check height negative": (["check", "--record", short_record, "--mass", "1e4", "--height", "-1",
                                   "--no-search"], ("height", "-1")),
        "check footprint zero": (["check", "--record", short_record, "--mass", "1e4", "--footprint", "0", "2",
                                  "--no-search"], ("footprint", "0")),
        "check footprint one number": (["check", "--record", short_record, "--mass", "1e4", "--footprint", "2"],
                                       ("--footprint",)),
        "check height without mass": (["check", "--record", short_record, "--height", "2", "--no-search"],
                                      ("--height", "--mass")),
        "check drift limit without specimen": (["check", "--record", short_record, "--drift-limit", "0.01",
                                                "--no-search"], ("--drift-limit", "--specimen")),
        "check drift limit negative": (["check", "--record", short_record, "--specimen",
                                        MODELS / "specimens" / "three_storey_frame.toml", "--drift-limit", "-0.01",
                                        "--no-search"], ("--drift-limit", "-0.01")),
        "frf unknown output": (["frf", "--output", "Q9", "--points", "3"], ("'Q9'",)),
        "frf f-min above f-max": (["frf", "--f-min", "10", "--f-max", "1"], ("--f-min", "10")),
        "frf one point": (["frf", "--points", "1"], ("--points", "1")),
        "frf f-max nan": (["frf", "--f-max", "nan"], ("--f-max", "nan")),
        "frf 1e11 points": (["frf", "--points", "100000000000"], ("--points", "100000000000")),  # was a MemoryError
        "frf map without measured": (["frf", "--map", a_file, "--points", "3"], ("--map", "--measured")),
        "frf output with measured": (["frf", "--measured", measured, "--output", "Q1"], ("--output", "--measured")),
        "frf default output named with measured": (["frf", "--measured", measured, "--output", "table_acceleration"],
                                                   ("--output", "--measured")),
        "estimate unknown parameter": (est + ["--parameters", "horizontal_stifness"], ("'horizontal_stifness'",)),
        "estimate no parameter": (est + ["--parameters", ","], ("--parameters",)),
        "estimate a parameter twice": (est + ["--parameters", "horizontal_stiffness,horizontal_stiffness"],
                                       ("--parameters", "horizontal_stiffness")),
        "estimate scale zero": (est + ["--scale", "0"], ("--scale", "0")),
        "estimate servo drive": (est + ["--drive", "servo"], ("servo",)),
        "estimate the file twice": (["estimate", measured, "--measurements", measured, "--record", short_record,
                                     "--out", out], ("--measurements",)),
        "estimate no file": (["estimate", "--record", short_record, "--out", out], ("--measurements",)),
        "estimate measurements missing": (["estimate", tmp_path / "nowhere.csv", "--record", short_record,
                                           "--out", out], ("nowhere.csv",)),
        "compensate no iteration": (["compensate", "--record", short_record, "--max-iterations", "0", "--out", out,
                                     "--no-plots"], ("--max-iterations", "0")),
        "compensate tol negative": (["compensate", "--record", short_record, "--tol", "-0.1", "--out", out,
                                     "--no-plots"], ("--tol", "-0.1")),
        "compensate gain zero": (["compensate", "--record", short_record, "--gain", "0", "--out", out,
                                  "--no-plots"], ("--gain", "0")),
        "compensate scale nan": (["compensate", "--record", short_record, "--scale", "nan", "--out", out,
                                  "--no-plots"], ("--scale", "nan")),
        "fmu below a file": (["fmu", a_file / "x.fmu"], ("OUT.fmu", str(a_file), "not a folder")),  # was errno 17
        "view html below a file": (["view", "--html", a_file / "view.html"], ("--html", str(a_file), "not a folder")),
        "view html a folder": (["view", "--html", tmp_path], ("--html", str(tmp_path), "folder")),
        "view t-end negative": (["view", "--animate", "--t-end", "-1", "--html", tmp_path / "v.html"],
                                ("--t-end", "-1")),
        "view duration negative": (["view", "--duration", "-5"], ("--duration", "-5")),
        "view exaggeration nan": (["view", "--exaggeration", "nan", "--html", tmp_path / "v.html"],
                                  ("--exaggeration", "nan")),
        "modes servo without servo": (["modes", "--drive", "servo", "--facility", tmp_path / "facility.toml"],
                                      ("servo",)),
        "live follows a folder": (["live", "--follow", tmp_path, "--out", out, "--idle-timeout", "1"],
                                  (str(tmp_path), "folder")),  # was errno 21, the session's files left in OUT
        # the session's files were written, then the dashboard could not listen
        "live http on no host": (["live", "--follow", measured, "--http", "999.1.1.1:80", "--out", out,
                                  "--idle-timeout", "1", "--no-forecast"], ("--http", "999.1.1.1")),
        "live noise of no channel": (["live", "--follow", measured, "--noise", "Q9=0.1", "--out", out,
                                      "--idle-timeout", "1", "--no-forecast"], ("noise", "'Q9'")),  # was ignored
        "compensate both iteration budgets": (["compensate", "--record", short_record, "--max-iterations", "1",
                                               "--iterations", "3", "--out", out, "--no-plots"],
                                              ("--iterations", "--max-iterations")),  # the last one won
        "unknown command": (["simulat"], ("'simulat'",)),
        "unknown option": (run + ["--sacle", "2"], ("--sacle",)),
    }


OPTION_CASES = list(options(Path("/x"), Path("/r"), Path("/m")))


@pytest.mark.parametrize("case", OPTION_CASES)
def test_cli_option_refused(case, tmp_path, capsys, short_record, measured):
    write(tmp_path / "a_file.txt", "x")
    servo_file(tmp_path, text=EUCENTRE.split("# The closed-loop drive")[0])
    argv, fragments = options(tmp_path, short_record, measured)[case]
    code, err = run_cli(argv, capsys)
    assert_refused(code, err, *[str(f) for f in fragments])
    assert_nothing_in(tmp_path / "out")
    assert not (tmp_path / "v.html").exists()


@pytest.mark.parametrize("argv", [["simulate", "--t-end", "0.1", "--quiet", "--out", ""],
                                  ["estimate", "MEASURED", "--out", " "], ["view", "--html", ""]],
                         ids=["simulate --out ''", "estimate --out ' '", "view --html ''"])
def test_an_empty_path_is_refused(argv, tmp_path, capsys, monkeypatch, measured):
    """An unset variable's empty --out wrote into the current folder (--html "": the viewer served)."""
    monkeypatch.chdir(tmp_path)
    code, err = run_cli([measured if a == "MEASURED" else a for a in argv], capsys)
    assert_refused(code, err, argv[-2], "empty path")
    assert_nothing_in(tmp_path)


def test_identify_reads_through_a_channel_map(tmp_path, capsys):
    """--map on identify as on every command that reads measurements (it was an unknown option):
    the map is applied, its lab channel looked up in the file and refused, naming both."""
    lab = write(tmp_path / "lab.csv", LAB)
    channel_map = write(tmp_path / "map.toml", LAB_MAP.replace("[channels.LVDT]", "[channels.LVDT_2]"))
    out = tmp_path / "out"
    code, err = run_cli(["identify", "--measurements", lab, "--map", channel_map, "--parameters", "displacement_gain",
                         "--out", out], capsys)
    assert_refused(code, err, str(lab), str(channel_map), "'LVDT_2'")
    assert_nothing_in(out)


def test_a_refused_run_leaves_earlier_results_untouched(tmp_path, capsys, short_record):
    out = tmp_path / "out"
    out.mkdir()
    (out / "response.csv").write_text("earlier run\n")
    bad = write(tmp_path / "frame.toml", frame("value = 0.02", "value = 1.5"))
    code, err = run_cli(["simulate", "--record", short_record, "--specimen", bad, "--out", out, "--quiet"], capsys)
    assert_refused(code, err, str(bad), "damping_ratio")
    assert sorted(p.name for p in out.iterdir()) == ["response.csv"]
    assert (out / "response.csv").read_text() == "earlier run\n"


def test_a_valid_short_run_is_written(tmp_path, capsys, short_record):
    """The negative control of the option cases: the same command line with good values runs, a
    --t-end past the record's 2 s included (the drive holds: the free decay, `twin.simulate`)."""
    out = tmp_path / "out"
    code, _ = run_cli(["simulate", "--record", short_record, "--t-end", "2.5", "--scale", "0.5", "--out", out,
                       "--quiet", "--kernel", "compiled"], capsys)
    assert code == 0 and (out / "response.csv").is_file()
    assert math.isclose(float((out / "response.csv").read_text().splitlines()[-1].split(",")[0]), 2.5)
