"""Drive-signal iteration against issue 13's bar, on records that are not in this repository.

    python bench/compensation.py [--records DIR] [--max-iterations 8] [--drive servo]

EUCENTRE (`twin.Facility.eucentre()`, the 60 t payload), the servo drive by default. Records:
every PEER ``.AT2`` file in ``--records`` (default ``/work/shared/records`` when it exists;
the bundled El Centro is skipped there, the bar is for other records) and a synthetic
high-frequency record (`synthetic_high_frequency`: band-limited noise 5-40 Hz at 2 ms under a
build-up/strong-motion/decay envelope, PGA 0.6 g). For each: the compensation's history, the
final peak ratio, the largest growth of the error from one iteration to the next, the replay
of ``.drive_signal`` through `twin.simulate` with its default processing, and the wall time. The bar:
NRMSE <= 0.05, peak ratio in [0.97, 1.03] within ``--max-iterations``, growth <= 10 %, replay
reproducing, <= 30 s.
"""
import argparse
import time
from pathlib import Path

import numpy as np

import twin
from twin.analysis.compensation import band_limited_noise

DEFAULT_RECORDS = Path("/work/shared/records")


def synthetic_high_frequency(*, dt=0.002, duration=20.0, band=(5.0, 40.0), pga=0.6 * twin.records.G, seed=7):
    """Band-limited noise under a Saragoni-Hart-like envelope t^2 e^(-t) shape, scaled to ``pga``."""
    noise = band_limited_noise(dt, duration, band, 1.0, seed=seed)
    t = noise.t
    envelope = (t / 3.0) ** 2 * np.exp(2.0 * (1.0 - t / 3.0))
    envelope = np.where(t < 3.0, envelope, np.exp(-(t - 3.0) / 5.0) * np.minimum(1.0, (duration - t) / 2.0))
    acc = noise.acc * envelope
    return twin.Record(dt, acc * pga / np.abs(acc).max(), name=f"synthetic {band[0]:g}-{band[1]:g} Hz, PGA {pga:.3g} m/s^2",
                       source="bench/compensation.py synthetic_high_frequency")


def measure(facility, record, *, drive, max_iterations):
    started = time.perf_counter()
    comp = twin.compensate(facility, record, drive=drive, max_iterations=max_iterations)
    elapsed = time.perf_counter() - started
    target = twin.reference_motion(record).acc
    replay = twin.simulate(facility, comp.drive_signal, drive=drive)
    achieved = replay.table_acceleration[:, 0]
    h = comp.history
    growth = float(np.max(h[1:] / h[:-1], initial=0.0))
    return dict(name=record.name, history=h, peak=float(np.abs(achieved).max() / np.abs(target).max()),
                replay=twin.tracking.tracking_of(achieved, target, record.dt).nrmse, final=float(h[comp.best]), growth=growth, time=elapsed,
                iterations=len(h) - 1)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=Path, default=DEFAULT_RECORDS)
    parser.add_argument("--max-iterations", type=int, default=8)
    parser.add_argument("--drive", default="servo", choices=("servo", "stroke", "force"))
    args = parser.parse_args(argv)
    facility = twin.Facility.eucentre()
    records = [twin.read_record(p) for p in sorted(args.records.glob("*.AT2"))
               if p.name != twin.records.EL_CENTRO_FILE] if args.records.is_dir() else []
    records.append(synthetic_high_frequency())
    passed = True
    for record in records:
        m = measure(facility, record, drive=args.drive, max_iterations=args.max_iterations)
        ok = (m["final"] <= 0.05 and 0.97 <= m["peak"] <= 1.03 and m["growth"] <= 1.10
              and abs(m["replay"] - m["final"]) <= 1e-6 + 1e-3 * m["final"] and m["time"] <= 30)
        passed &= ok
        print(f"{m['name'][:60]}\n  history {np.array2string(m['history'], precision=4)}\n"
              f"  final NRMSE {m['final']:.4f} after {m['iterations']} iterations, replay {m['replay']:.4f}, "
              f"peak ratio {m['peak']:.4f}, largest growth x{m['growth']:.3f}, {m['time']:.1f} s: "
              f"{'PASS' if ok else 'FAIL'}")
    return 0 if passed else 1


if __name__ == "__main__":
    raise SystemExit(main())
