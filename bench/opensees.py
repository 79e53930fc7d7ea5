"""A yielding one-storey frame on the EUCENTRE table against OpenSees (issue 12's second bar).

    python bench/opensees.py [--record FILE.AT2] [--scale S] [--dt 0.002]

Needs `pip install openseespy` (and Debian's libblas3 and liblapack3, which its library links).
The twin runs the frame on the table (stroke drive, the record resampled to ``--dt``); OpenSees
then runs the storey alone on a fixed base, a zeroLength element with uniaxialMaterial BoucWen
and Viscous in parallel, driven by the twin's own base motion along the stroke, a_b - Q3'' h +
g sin(Q3) (the table top's absolute acceleration, the reaction mass's rocking, the tilt under
gravity), by Newmark's average acceleration at a quarter of the sample interval. Reports the
drift difference over the peak drift.
"""
import argparse
from pathlib import Path

import numpy as np
import openseespy.opensees as ops

import twin
from twin.records import resample

SHARED = Path(__file__).resolve().parents[2] / "shared" / "records"


def opensees_drift(t, ground, mass, stiffness, damping, law, substeps=4):
    """Drift of the storey [m] at ``t`` under the base acceleration ``ground`` [m/s^2]."""
    ops.wipe()
    ops.model("basic", "-ndm", 1, "-ndf", 1)
    ops.node(1, 0.0)
    ops.node(2, 0.0, "-mass", mass)
    ops.fix(1, 1)
    # BoucWen(alpha, ko, n, gamma, beta, Ao, deltaA, deltaNu, deltaEta): no degradation
    ops.uniaxialMaterial("BoucWen", 1, law.alpha, stiffness, law.n, law.gamma, law.beta, law.A, 0.0, 0.0, 0.0)
    ops.uniaxialMaterial("Viscous", 2, damping, 1.0)
    ops.uniaxialMaterial("Parallel", 3, 1, 2)
    ops.element("zeroLength", 1, 1, 2, "-mat", 3, "-dir", 1)
    dt = float(t[1] - t[0])
    ops.timeSeries("Path", 1, "-dt", dt, "-values", *ground.tolist())
    ops.pattern("UniformExcitation", 1, 1, "-accel", 1)
    ops.constraints("Plain")
    ops.numberer("Plain")
    ops.system("BandGeneral")
    ops.test("NormDispIncr", 1e-12, 50)
    ops.algorithm("Newton")
    ops.integrator("Newmark", 0.5, 0.25)
    ops.analysis("Transient")
    drift = np.zeros(t.size)
    for i in range(1, t.size):
        if ops.analyze(substeps, dt / substeps) != 0:
            raise RuntimeError(f"OpenSees failed at t = {t[i]:.4g} s")
        drift[i] = ops.nodeDisp(2, 1)
    return drift


def main():
    parser = argparse.ArgumentParser()
    default = SHARED / "RSN753_LOMAP_CLS000-hor1.AT2"
    parser.add_argument("--record", default=str(default) if default.exists() else None)
    parser.add_argument("--scale", type=float, default=1.0)
    parser.add_argument("--dt", type=float, default=0.002)
    args = parser.parse_args()
    record = twin.el_centro() if args.record is None else twin.read_record(args.record)
    record = resample(record, args.dt)
    law = twin.BoucWen(alpha=0.05, n=1.0, beta=40.0, gamma=10.0)  # yields at 2 cm
    frame = twin.ShearFrame(masses=[40e3], stiffnesses=[2e7], damping_ratio=0.02, heights=[3.0], hysteresis=law)
    facility = twin.Facility.eucentre().with_specimen(frame)
    result = twin.simulate(facility, record, scale=args.scale)
    s = result.specimen_response
    ground = s.base_acceleration - result.qdd[:, 2] * frame.heights[0] + facility.gravity * np.sin(result.q[:, 2])
    damping = frame.damping_matrix()[0, 0]
    reference = opensees_drift(result.t, ground, frame.masses[0], frame.stiffnesses[0], damping, law)
    drift = s.drift[:, 0] - s.drift[0, 0]
    peak = np.abs(reference).max()
    print(f"{record.name} x{args.scale:g}, dt {args.dt:g} s: peak drift twin {np.abs(drift).max() * 1e3:.2f} mm, "
          f"OpenSees {peak * 1e3:.2f} mm (yield {1e3 * (law.A / (law.beta + law.gamma)) ** (1 / law.n):.1f} mm); "
          f"max difference {np.abs(drift - reference).max() / peak:.2%} of the peak")


if __name__ == "__main__":
    main()
