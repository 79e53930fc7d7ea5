"""Real-time factor of the compiled kernel with a flexible specimen on the EUCENTRE table.

    python bench/specimens.py [--repeat 5]

The bundled three-storey frame (models/specimens/three_storey_frame.toml, yielding storeys) and
its linear twin, on El Centro at its 10 ms samples and resampled to 2 ms; median wall time of a
whole `twin.simulate` on one core.
"""
import argparse
import os
import statistics
import time

import twin
from twin.facility import bundled_model
from twin.records import resample


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    frame = twin.specimens.read_specimen(bundled_model("specimens/three_storey_frame.toml"))
    linear = twin.ShearFrame(masses=frame.masses, stiffnesses=frame.stiffnesses, damping_ratio=frame.damping_ratio,
                             heights=frame.heights)
    record = twin.el_centro()
    print(f"{'specimen':<16}{'record dt [s]':>14}{'wall [s]':>10}{'real-time x':>13}{'rhs evals':>11}")
    for label, specimen in (("3 storeys", linear), ("3 yielding", frame)):
        facility = twin.Facility.eucentre().with_specimen(specimen)
        for rec in (record, resample(record, 0.002)):
            walls = []
            for _ in range(args.repeat):
                started = time.perf_counter()
                result = twin.simulate(facility, rec)
                walls.append(time.perf_counter() - started)
            wall = statistics.median(walls)
            print(f"{label:<16}{rec.dt:>14g}{wall:>10.3f}{rec.duration / wall:>13.0f}{result.stats['rhs_evaluations']:>11d}")


if __name__ == "__main__":
    main()
