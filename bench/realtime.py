"""Real-time factor of the twin: the 40 s EUCENTRE run with the bundled El Centro record.

    python bench/realtime.py [--repeat 5]

Pinned to one core. Reports, per drive (stroke, force, and the closed servo loop with its
controller at 1024 Hz) and kernel, measured side by side in one run: the
median wall time over the repeats, the real-time factor (simulated seconds per wall second),
the right-hand-side evaluations, the wall time per evaluation, and the compiled kernel's
speed-up over the Python one. `bench/readme.py` puts the same measurement in the README.
"""
import argparse
import os
import statistics
import time

import twin

DRIVES = ("stroke", "force", "servo")
KERNELS = ("python", "compiled")


def median_wall(facility, record, drive, kernel, t_end, repeat):
    walls = []
    for _ in range(repeat):
        started = time.perf_counter()
        result = twin.simulate(facility, record, drive=drive, t_end=t_end, kernel=kernel)
        walls.append(time.perf_counter() - started)
    return statistics.median(walls), result.stats["rhs_evaluations"]


def pin_one_core():
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})


def measure(facility, record, t_end, repeat):
    """Rows ``{"drive", "kernel", "wall_s", "evaluations"}``: per drive, the Python kernel then
    the compiled one, measured side by side."""
    rows = []
    for drive in DRIVES:
        for kernel in KERNELS:
            wall, evaluations = median_wall(facility, record, drive, kernel, t_end, repeat)
            rows.append({"drive": drive, "kernel": kernel, "wall_s": wall, "evaluations": evaluations})
    return rows


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--t-end", type=float, default=40.0)
    args = parser.parse_args()
    pin_one_core()
    facility = twin.Facility.eucentre()
    record = twin.el_centro()
    print(f"{facility.name}, {record.name}, {args.t_end:g} s, rtol 1e-6, one core, "
          f"median of {args.repeat}")
    print(f"{'drive':<8}{'kernel':<10}{'wall [s]':>10}{'real-time x':>13}{'rhs evals':>11}"
          f"{'us / rhs':>10}{'speed-up':>10}")
    walls = {}
    for row in measure(facility, record, args.t_end, args.repeat):
        drive, kernel, wall, evaluations = row["drive"], row["kernel"], row["wall_s"], row["evaluations"]
        walls[kernel] = wall
        speedup = f"{walls['python'] / wall:>9.1f}x" if kernel == "compiled" else ""
        print(f"{drive:<8}{kernel:<10}{wall:>10.3f}{args.t_end / wall:>13.1f}{evaluations:>11d}"
              f"{1e6 * wall / evaluations:>10.2f}{speedup:>10}")


if __name__ == "__main__":
    main()
