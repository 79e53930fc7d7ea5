"""The bundled LNEC ST1D (models/lnec_st1d.toml, issue 20's second facility): it loads as its
source describes the table (a first-order linear valve, P control in V/cm, the published V_t, a
platen on a rigid foundation), and its closed loop is Tekeste's linear model of it.

The independent route: the file read as plain TOML, its units converted here by hand, and the
closed loop of Tekeste's model (valve ``K_q / (1 + tau s)``, load pressure
``K_q x_v = A x' + k_Pl p_L + V_t / (4 beta) p_L'``, platen ``A p_L = m x'' + c x'``, P law
``k_p (r - x)``) written out: its characteristic polynomial
``(1 + tau s) s (A^2 m s^2 + (A^2 c + k_Pl K_h m) s + A^2 K_h + k_Pl K_h c) + A K_h K_q k_p``
(``K_h = 4 beta A^2 / V_t``), whose roots are the loop's pair and the oil column's, and its
transfer function ``x / r = A K_h K_q k_p / polynomial``. The twin's loop is digital: run at
`FAST_RATE` its zero-order hold lags by half a period, ``w T / 2``, which bounds the difference.
That difference is the hold's alone: it is first order in the period T, so the twin at T and at
2 T extrapolated to T -> 0 (``2 e(T) - e(2 T)``) leaves the hold's next term, of order ``(w T)^2``
(the floor's stand-in the file once had left 30 to 150 times that).
"""
import math
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import twin
from twin.specimens import read_specimen

MODELS = Path(__file__).resolve().parents[1] / "models"
FAST_RATE = 1.0e5  # [Hz] the fastest controller a facility accepts (twin.servo MAX_CONTROLLER_RATE)


def published():
    """The model's numbers from the file as TOML, in SI by hand."""
    config = tomllib.loads((MODELS / "lnec_st1d.toml").read_text(encoding="utf-8"))
    servo = {name: node["value"] for name, node in config["servo"].items()}
    assert config["servo"]["displacement_gain"]["unit"] == "V/cm"
    assert config["foundation"] == "rigid" and config["table"]["mass"]["unit"] == "kg"
    volume = 2.0 * (servo["piston_area"] * servo["half_stroke"] + servo["dead_volume"])
    return dict(A=servo["piston_area"], V_t=volume, beta=servo["bulk_modulus"], K_q=servo["flow_gain"],
                k_pl=servo["leakage"], tau=servo["valve_time_constant"], c=servo["viscous_friction"],
                k_p=servo["displacement_gain"] * 100.0, m=config["table"]["mass"]["value"])


def tekeste(p):
    """Numerator and characteristic polynomial (highest power first) of x / r."""
    A, m, c, k_pl = p["A"], p["m"], p["c"], p["k_pl"]
    K_h = 4.0 * p["beta"] * A * A / p["V_t"]
    numerator = A * K_h * p["K_q"] * p["k_p"]
    polynomial = np.polymul([p["tau"], 1.0, 0.0], [A * A * m, A * A * c + k_pl * K_h * m, A * A * K_h + k_pl * K_h * c])
    polynomial[-1] += numerator
    return numerator, polynomial


def pairs(polynomial):
    """Its complex roots in the upper half-plane, slowest first."""
    return sorted((r for r in np.roots(polynomial) if r.imag > 0), key=abs)


@pytest.fixture(scope="module")
def st1d():
    return twin.Facility.bundled("lnec_st1d")


def digital(st1d, rate):
    return st1d.modified(servo=replace(st1d.servo, controller_rate=rate), note="a near-continuous controller")


@pytest.fixture(scope="module")
def fast(st1d):
    return digital(st1d, FAST_RATE)


@pytest.fixture(scope="module")
def slower(st1d):
    return digital(st1d, FAST_RATE / 2)


def roots_of(facility):
    """The twin's closed-loop roots [rad/s] of the loop's pair and the oil column's."""
    modes = {m.name: m for m in twin.modes(facility, drive="servo")}
    return np.array([modes[name].frequency * 2 * math.pi * complex(-modes[name].damping_ratio,
                                                                   math.sqrt(1 - modes[name].damping_ratio**2))
                     for name in ("stroke", "oil column")])


def stroke_per_stroke(facility, f):
    """Q4 per reference stroke at ``f`` [Hz] (``r'' = a_ref``)."""
    s = 2j * math.pi * f
    return twin.frequency_response(facility, f, drive="servo", output="stroke").of("stroke") * s * s


F = np.array([0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 30.0])  # [Hz]


def test_the_file_reads_as_the_published_model(st1d):
    p, servo = published(), st1d.servo
    assert servo.valve_order == 1 and servo.command_unit == "V" and servo.control_law == "displacement"
    assert servo.gains.displacement == pytest.approx(129.93, rel=1e-12)  # 1.2993 V/cm
    assert 2.0 * servo.mid_volume == pytest.approx(0.002659, rel=1e-12)  # the published V_t
    assert servo.oil_column_stiffness == pytest.approx(st1d.oil_column_stiffness, rel=1e-9)  # the open-loop k4
    assert p["m"] == 1975.1
    assert st1d.foundation == "rigid" and st1d.table_mass == pytest.approx(1975.1, rel=1e-12)


def test_the_oil_column_and_the_loop_are_tekestes(fast):
    numerator, polynomial = tekeste(published())
    roots = pairs(polynomial)
    assert len(roots) == 2  # two pairs: the loop (valve and integrator) and the oil column
    loop, oil = roots
    modes = {m.name: m for m in twin.modes(fast, drive="servo")}
    for name, root in (("stroke", loop), ("oil column", oil)):
        bound = 2.0 * abs(root) / (2.0 * FAST_RATE)  # twice the hold's lag w T / 2 [rad]
        assert modes[name].frequency == pytest.approx(abs(root) / (2 * math.pi), rel=bound), name
        assert modes[name].damping_ratio == pytest.approx(-root.real / abs(root), abs=bound), name
    # the numbers the docs quote (docs/guides/second_table.md), from the hand calculation
    assert abs(oil) / (2 * math.pi) == pytest.approx(23.71, abs=0.01) and abs(loop) / (2 * math.pi) == pytest.approx(
        4.63, abs=0.01)


def test_the_frf_is_tekestes_transfer_function(fast):
    numerator, polynomial = tekeste(published())
    expected = numerator / np.polyval(polynomial, 2j * math.pi * F)
    bound = 2.0 * (2 * math.pi * F[-1]) / (2.0 * FAST_RATE)
    assert np.abs(stroke_per_stroke(fast, F) / expected - 1.0).max() < bound


def test_the_difference_is_the_controllers_hold_alone(fast, slower):
    numerator, polynomial = tekeste(published())
    expected_roots = np.array(pairs(polynomial))
    expected_frf = numerator / np.polyval(polynomial, 2j * math.pi * F)
    period = 1.0 / FAST_RATE
    for omega, at_t, at_2t in ((np.abs(expected_roots), roots_of(fast) / expected_roots - 1.0,
                                roots_of(slower) / expected_roots - 1.0),
                               (2 * math.pi * F, stroke_per_stroke(fast, F) / expected_frf - 1.0,
                                stroke_per_stroke(slower, F) / expected_frf - 1.0)):
        assert np.all(np.abs(2.0 * at_t - at_2t) < (omega * period) ** 2)


def test_the_specimen_has_its_published_modes():
    frame = read_specimen(MODELS / "specimens" / "lnec_two_storey.toml")
    omega, _ = frame.fixed_base_modes()
    assert omega / (2 * math.pi) == pytest.approx([4.0, 10.0], rel=1e-8)
    assert tuple(frame.masses) == (2000.0, 2000.0)


def test_the_recordings_specimen_has_its_identified_modes():
    # ResultadosIdent_RandTestW1.xls, gain 1: n4sid modes 0.40058 Hz (5.20526 %), 3.02644 Hz
    # (0.68896 %), and the stiffnesses its authors fitted to them; the frequencies are printed to
    # 5 decimals: +- 5e-6 Hz
    frame = read_specimen(MODELS / "specimens" / "lnec_isolated_2dof.toml")
    omega, _ = frame.fixed_base_modes()
    assert omega / (2 * math.pi) == pytest.approx([0.40058, 3.02644], rel=0, abs=5e-6)
    assert tuple(frame.modal_damping_ratios()) == (0.0520526, 0.0068896)
